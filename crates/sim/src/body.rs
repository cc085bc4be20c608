//! The procedural actor: a small kinematic humanoid whose 13 markers sit where
//! a suit puts them, and the built-in motions that drive it.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::{Point3, Rotation3, Vector3};

use crate::Markers;

/// Angles of one leg, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegPose {
    /// Sideways away from the body.
    pub abduction: f64,
    /// Thigh forward.
    pub flexion: f64,
    /// Knee bend (shin backward relative to the thigh).
    pub knee: f64,
}

/// Angles of one arm, radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmPose {
    /// Sideways up from hanging (pi/2 = horizontal, the T-pose).
    pub abduction: f64,
    /// Forward.
    pub flexion: f64,
    /// Elbow bend forward.
    pub elbow_flexion: f64,
    /// Elbow bend upward in the frontal plane.
    pub elbow_frontal: f64,
}

/// A full body pose in the actor's own frame (x forward, y left, z up), placed
/// on the floor at `root_m` facing `yaw`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Pelvis position on the floor plane, metres.
    pub root_m: [f64; 2],
    /// Facing direction, radians from world +X.
    pub yaw: f64,
    /// How far the pelvis drops below standing height, metres (scaled).
    pub pelvis_drop: f64,
    /// Forward lean of the torso, radians.
    pub torso_pitch: f64,
    /// Left, right.
    pub legs: [LegPose; 2],
    /// Left, right.
    pub arms: [ArmPose; 2],
}

/// Body measures for a 1.75 m adult (scaled by height / 1.75).
mod dims {
    pub const PELVIS_H: f64 = 0.93;
    pub const HIP_HALF_WIDTH: f64 = 0.09;
    pub const THIGH: f64 = 0.43;
    pub const SHIN: f64 = 0.42;
    pub const SHOULDER_UP: f64 = 0.50;
    pub const SHOULDER_HALF_WIDTH: f64 = 0.19;
    pub const UPPER_ARM: f64 = 0.29;
    pub const FOREARM: f64 = 0.27;
    pub const CHEST_UP: f64 = 0.33;
    pub const CHEST_FORWARD: f64 = 0.12;
    pub const HIP_FORWARD: f64 = 0.11;
    pub const HEAD_UP: f64 = 0.81;
    pub const KNEE_FORWARD: f64 = 0.05;
    pub const FOOT_FORWARD: f64 = 0.05;
    pub const SHOULDER_TOP: f64 = 0.04;
}

impl BodyPose {
    /// The T-pose: arms horizontal, feet about 30 cm apart.
    pub fn tpose() -> Self {
        let leg = LegPose {
            abduction: 4f64.to_radians(),
            ..LegPose::default()
        };
        let arm = ArmPose {
            abduction: FRAC_PI_2,
            ..ArmPose::default()
        };
        BodyPose {
            root_m: [0.0, 0.0],
            yaw: 0.0,
            pelvis_drop: 0.0,
            torso_pitch: 0.0,
            legs: [leg; 2],
            arms: [arm; 2],
        }
    }

    /// Linear blend from `self` (w = 0) to `other` (w = 1).
    pub fn lerp(&self, other: &BodyPose, w: f64) -> BodyPose {
        let l = |a: f64, b: f64| a + (b - a) * w;
        let leg = |a: &LegPose, b: &LegPose| LegPose {
            abduction: l(a.abduction, b.abduction),
            flexion: l(a.flexion, b.flexion),
            knee: l(a.knee, b.knee),
        };
        let arm = |a: &ArmPose, b: &ArmPose| ArmPose {
            abduction: l(a.abduction, b.abduction),
            flexion: l(a.flexion, b.flexion),
            elbow_flexion: l(a.elbow_flexion, b.elbow_flexion),
            elbow_frontal: l(a.elbow_frontal, b.elbow_frontal),
        };
        let mut dyaw = (other.yaw - self.yaw) % TAU;
        if dyaw > PI {
            dyaw -= TAU;
        } else if dyaw < -PI {
            dyaw += TAU;
        }
        BodyPose {
            root_m: [
                l(self.root_m[0], other.root_m[0]),
                l(self.root_m[1], other.root_m[1]),
            ],
            yaw: self.yaw + dyaw * w,
            pelvis_drop: l(self.pelvis_drop, other.pelvis_drop),
            torso_pitch: l(self.torso_pitch, other.torso_pitch),
            legs: [
                leg(&self.legs[0], &other.legs[0]),
                leg(&self.legs[1], &other.legs[1]),
            ],
            arms: [
                arm(&self.arms[0], &other.arms[0]),
                arm(&self.arms[1], &other.arms[1]),
            ],
        }
    }

    /// The 13 markers in the world frame for a body of `height_m`.
    pub fn markers(&self, height_m: f64) -> Markers {
        use dims::*;
        let s = height_m / 1.75;
        let rot_x = |a: f64| Rotation3::from_axis_angle(&Vector3::x_axis(), a);
        let rot_y = |a: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), a);
        let down = Vector3::new(0.0, 0.0, -1.0);
        let pelvis = Point3::new(0.0, 0.0, (PELVIS_H - self.pelvis_drop) * s);
        let torso = rot_y(self.torso_pitch);
        let on_torso = |x: f64, y: f64, z: f64| pelvis + torso * Vector3::new(x, y, z) * s;

        let mut local = [Point3::origin(); 13];
        local[0] = on_torso(0.02, 0.0, HEAD_UP);
        local[1] = on_torso(CHEST_FORWARD, 0.0, CHEST_UP);
        local[2] = pelvis + Vector3::new(HIP_FORWARD, 0.0, 0.0) * s;
        for (side, sigma) in [(0usize, 1.0f64), (1, -1.0)] {
            // Arms: markers 3..5 (left), 6..8 (right).
            let a = &self.arms[side];
            let shoulder = on_torso(0.0, sigma * SHOULDER_HALF_WIDTH, SHOULDER_UP);
            let upper = torso * rot_y(-a.flexion) * rot_x(sigma * a.abduction) * down;
            let fore = torso
                * rot_y(-(a.flexion + a.elbow_flexion))
                * rot_x(sigma * (a.abduction + a.elbow_frontal))
                * down;
            let elbow = shoulder + upper * UPPER_ARM * s;
            let hand = elbow + fore * FOREARM * s;
            let base = 3 + 3 * side;
            local[base] = shoulder + torso * Vector3::z() * SHOULDER_TOP * s;
            local[base + 1] = elbow;
            local[base + 2] = hand;
            // Legs: markers 9, 10 (left), 11, 12 (right).
            let g = &self.legs[side];
            let hip_joint = pelvis + Vector3::new(0.0, sigma * HIP_HALF_WIDTH, 0.0) * s;
            let thigh = rot_y(-g.flexion) * rot_x(sigma * g.abduction) * down;
            let shin = rot_y(-(g.flexion - g.knee)) * rot_x(sigma * g.abduction) * down;
            let knee = hip_joint + thigh * THIGH * s;
            let ankle = knee + shin * SHIN * s;
            let base = 9 + 2 * side;
            local[base] = knee + Vector3::x() * KNEE_FORWARD * s;
            local[base + 1] = ankle + Vector3::x() * FOOT_FORWARD * s;
        }
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw);
        let root = Vector3::new(self.root_m[0], self.root_m[1], 0.0);
        local.map(|p| Point3::from(yaw * p.coords + root))
    }
}

/// The built-in procedural motions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Procedural {
    /// Standing in the T-pose.
    TPose,
    /// Walking a circle of 0.6 m radius.
    Walk,
    /// Waving with the right arm.
    Wave,
    /// Squatting every 3 s.
    Squat,
    /// Turning on the spot, one turn per 6 s.
    Turn,
    /// Front kicks, left and right in turn every second, the foot up to
    /// hip height at up to 7 m/s, arms in a guard.
    Kick,
    /// Jumps of 35 cm every 1.6 s: a crouch, the push-off, the flight with
    /// the arms swinging up, a landing crouch.
    Jump,
    /// Spinning on the spot, one turn per second, arms out (hands at
    /// about 5 m/s).
    Spin,
    /// Deep crouches every 4 s: the pelvis 55 cm down, the torso leaning
    /// 45 degrees, the arms forward.
    Crouch,
    /// Arms reaching forward and crossing in front of the chest, every
    /// 1.5 s (each hand passes the other's side).
    Cross,
    /// The right hand behind the back for 3 s of every 5 (out of the
    /// front cameras' sight), then hanging at the side.
    Behind,
}

impl Procedural {
    /// Every built-in motion with its name.
    pub const ALL: [(&'static str, Procedural); 11] = [
        ("tpose", Procedural::TPose),
        ("walk", Procedural::Walk),
        ("wave", Procedural::Wave),
        ("squat", Procedural::Squat),
        ("turn", Procedural::Turn),
        ("kick", Procedural::Kick),
        ("jump", Procedural::Jump),
        ("spin", Procedural::Spin),
        ("crouch", Procedural::Crouch),
        ("cross", Procedural::Cross),
        ("behind", Procedural::Behind),
    ];

    /// The pose `tau` seconds into the motion (after the T-pose lead-in).
    pub fn pose(self, tau: f64) -> BodyPose {
        let mut p = BodyPose::tpose();
        match self {
            Procedural::TPose => {}
            Procedural::Walk => {
                let radius = 0.6;
                let speed = 0.9;
                let w = speed / radius;
                // Circle centred on the actor's left, starting at the origin facing +X.
                let angle = w * tau;
                p.root_m = [radius * angle.sin(), radius * (1.0 - angle.cos())];
                p.yaw = angle;
                let phase = TAU * 0.9 * tau;
                for side in 0..2 {
                    let leg_phase = phase + if side == 0 { 0.0 } else { PI };
                    let (s, c) = leg_phase.sin_cos();
                    p.legs[side] = LegPose {
                        abduction: 3f64.to_radians(),
                        flexion: 22f64.to_radians() * s,
                        knee: 35f64.to_radians() * c.max(0.0) + 5f64.to_radians(),
                    };
                    p.arms[side] = ArmPose {
                        abduction: 12f64.to_radians(),
                        flexion: -20f64.to_radians() * s,
                        elbow_flexion: 20f64.to_radians(),
                        elbow_frontal: 0.0,
                    };
                }
                p.pelvis_drop = 0.015 * (1.0 - (2.0 * phase).cos());
            }
            Procedural::Wave => {
                p.arms[0] = ArmPose {
                    abduction: 10f64.to_radians(),
                    elbow_flexion: 10f64.to_radians(),
                    ..ArmPose::default()
                };
                p.arms[1] = ArmPose {
                    abduction: 100f64.to_radians(),
                    flexion: 10f64.to_radians(),
                    elbow_flexion: 0.0,
                    elbow_frontal: (60.0 + 25.0 * (TAU * 1.2 * tau).sin()).to_radians(),
                };
            }
            Procedural::Squat => {
                let d = 0.5 * (1.0 - (TAU * tau / 3.0).cos());
                let phi = 55f64.to_radians() * d;
                for leg in &mut p.legs {
                    leg.flexion = phi;
                    leg.knee = 2.0 * phi;
                }
                p.pelvis_drop = (dims::THIGH + dims::SHIN) * (1.0 - phi.cos());
                p.torso_pitch = 30f64.to_radians() * d;
                for arm in &mut p.arms {
                    arm.abduction = FRAC_PI_2 * (1.0 - d);
                    arm.flexion = 80f64.to_radians() * d;
                }
            }
            Procedural::Turn => {
                p.yaw = TAU * tau / 6.0;
                for arm in &mut p.arms {
                    arm.abduction = 75f64.to_radians();
                }
                let step = (TAU * tau).sin();
                p.legs[0].flexion = 8f64.to_radians() * step.max(0.0);
                p.legs[0].knee = 16f64.to_radians() * step.max(0.0);
                p.legs[1].flexion = 8f64.to_radians() * (-step).max(0.0);
                p.legs[1].knee = 16f64.to_radians() * (-step).max(0.0);
            }
            Procedural::Kick => kick(&mut p, tau),
            Procedural::Jump => jump(&mut p, tau),
            Procedural::Spin => {
                p.yaw = TAU * tau;
                for arm in &mut p.arms {
                    arm.abduction = 80f64.to_radians();
                    arm.elbow_flexion = 10f64.to_radians();
                }
                // Small steps to turn on.
                let step = (2.0 * TAU * tau).sin();
                p.legs[0].flexion = 10f64.to_radians() * step.max(0.0);
                p.legs[0].knee = 20f64.to_radians() * step.max(0.0);
                p.legs[1].flexion = 10f64.to_radians() * (-step).max(0.0);
                p.legs[1].knee = 20f64.to_radians() * (-step).max(0.0);
            }
            Procedural::Crouch => {
                let d = 0.5 * (1.0 - (TAU * tau / 4.0).cos());
                let phi = 70f64.to_radians() * d;
                for leg in &mut p.legs {
                    leg.abduction = 8f64.to_radians();
                    leg.flexion = phi;
                    leg.knee = 2.0 * phi;
                }
                p.pelvis_drop = (dims::THIGH + dims::SHIN) * (1.0 - phi.cos());
                p.torso_pitch = 45f64.to_radians() * d;
                for arm in &mut p.arms {
                    arm.abduction = FRAC_PI_2 * (1.0 - d) + 15f64.to_radians() * d;
                    arm.flexion = 90f64.to_radians() * d;
                }
            }
            Procedural::Cross => {
                let d = 0.5 * (1.0 - (TAU * tau / 1.5).cos());
                for (side, arm) in p.arms.iter_mut().enumerate() {
                    // The left arm above the right as they cross.
                    let lift = if side == 0 { 8.0 } else { -4.0 };
                    *arm = ArmPose {
                        abduction: (25.0 - 60.0 * d).to_radians(),
                        flexion: (85.0 + lift * d).to_radians(),
                        elbow_flexion: 15f64.to_radians(),
                        elbow_frontal: 0.0,
                    };
                }
            }
            Procedural::Behind => {
                // 0 at the side, 1 behind the back; 0.5 s to move.
                let x = tau % 5.0;
                let d = smooth_ramp(x / 0.5) * (1.0 - smooth_ramp((x - 3.0) / 0.5));
                p.arms[0] = ArmPose {
                    abduction: 10f64.to_radians(),
                    elbow_flexion: 10f64.to_radians(),
                    ..ArmPose::default()
                };
                p.arms[1] = ArmPose {
                    abduction: 10f64.to_radians(),
                    flexion: -35f64.to_radians() * d,
                    elbow_flexion: (10.0 - 40.0 * d).to_radians(),
                    elbow_frontal: -80f64.to_radians() * d,
                };
            }
        }
        p
    }
}

/// 0 below 0, 1 above 1, smooth between.
fn smooth_ramp(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A front kick's leg, `u` (0..1) through it: the knee
/// chambered on the way up and down, straight at the top.
fn kick_leg(u: f64) -> LegPose {
    let lift = (PI * u).sin().powi(2);
    LegPose {
        abduction: 3f64.to_radians(),
        flexion: 95f64.to_radians() * lift,
        knee: 90f64.to_radians() * (TAU * u).sin().powi(2),
    }
}

fn kick(p: &mut BodyPose, tau: f64) {
    let guard = ArmPose {
        abduction: 25f64.to_radians(),
        flexion: 50f64.to_radians(),
        elbow_flexion: 100f64.to_radians(),
        elbow_frontal: 0.0,
    };
    p.arms = [guard; 2];
    // Each second: 0.6 s of kick (from rest, the foot at up to 7 m/s),
    // then standing.
    let side = (tau.floor() as usize) % 2;
    let u = (tau % 1.0) / 0.6;
    if u < 1.0 {
        p.legs[side] = kick_leg(u);
        p.torso_pitch = -10f64.to_radians() * (PI * u).sin().powi(2);
    }
}

/// A jump as a body does it, velocities continuous: a crouch, a push-off
/// of constant acceleration (13 m/s^2) to the take-off speed, the
/// ballistic flight (35 cm high), a landing that brakes as hard, and
/// standing up again; the arms swing up through the push-off and down
/// through the landing.
fn jump(p: &mut BodyPose, tau: f64) {
    const G: f64 = 9.81;
    const HEIGHT_M: f64 = 0.35;
    const CROUCH_S: f64 = 0.35;
    const PUSH_S: f64 = 0.2;
    const PERIOD_S: f64 = 1.6;
    let v0 = (2.0 * G * HEIGHT_M).sqrt();
    let depth_m = 0.5 * v0 * PUSH_S;
    let flight_s = 2.0 * v0 / G;
    let accel = v0 / PUSH_S;
    let t = tau % PERIOD_S;
    let (t1, t2, t3) = (CROUCH_S, CROUCH_S + PUSH_S, CROUCH_S + PUSH_S + flight_s);
    let t4 = t3 + PUSH_S;
    // Pelvis drop below standing (negative in the air), metres.
    let drop = if t < t1 {
        depth_m * smooth_ramp(t / CROUCH_S)
    } else if t < t2 {
        depth_m - 0.5 * accel * (t - t1).powi(2)
    } else if t < t3 {
        let u = t - t2;
        -(v0 * u - 0.5 * G * u * u)
    } else if t < t4 {
        let u = t - t3;
        v0 * u - 0.5 * accel * u * u
    } else {
        depth_m * (1.0 - smooth_ramp((t - t4) / (PERIOD_S - t4)))
    };
    let thigh_shin = dims::THIGH + dims::SHIN;
    let phi = (1.0 - drop.max(0.0) / thigh_shin).acos();
    for leg in &mut p.legs {
        leg.flexion = phi;
        leg.knee = 2.0 * phi;
    }
    p.pelvis_drop = drop;
    p.torso_pitch = 25f64.to_radians() * (drop.max(0.0) / depth_m);
    let swing = smooth_ramp((t - t1) / (t2 + 0.5 * flight_s - t1))
        * (1.0 - smooth_ramp((t - (t2 + 0.5 * flight_s)) / (t4 - t2 - 0.5 * flight_s)));
    for arm in &mut p.arms {
        arm.abduction = (20.0 + 130.0 * swing).to_radians();
        arm.flexion = 20f64.to_radians();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Joint;

    /// The markers `tau` seconds into `motion`, in the actor's own frame
    /// (x forward, y left) when it faces +X at the origin.
    fn at(motion: Procedural, tau: f64) -> Markers {
        motion.pose(tau).markers(1.75)
    }

    fn over(motion: Procedural, f: impl Fn(f64, &Markers) -> f64) -> (f64, f64) {
        (0..1000)
            .map(|k| {
                let tau = k as f64 * 0.01;
                f(tau, &at(motion, tau))
            })
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    }

    #[test]
    fn the_hard_motions_do_what_they_say() {
        for (name, m) in Procedural::ALL {
            // Nothing goes under the floor.
            let (lowest, _) = over(m, |_, p| {
                p.iter().map(|q| q.z).fold(f64::INFINITY, f64::min)
            });
            assert!(lowest > 0.0, "{name}: a marker {lowest} m under the floor");
        }
        // The kicking foot at hip height.
        let (_, foot) = over(Procedural::Kick, |_, p| {
            p[Joint::LeftFoot.index()]
                .z
                .max(p[Joint::RightFoot.index()].z)
        });
        assert!(foot > 0.75, "kick: foot up to {foot} m");
        // Both feet 30 cm off the floor in the flight.
        let (_, feet) = over(Procedural::Jump, |_, p| {
            p[Joint::LeftFoot.index()]
                .z
                .min(p[Joint::RightFoot.index()].z)
        });
        assert!(feet > 0.08 + 0.3, "jump: feet up to {feet} m");
        // Hands at 5 m/s.
        let (_, speed) = over(Procedural::Spin, |tau, p| {
            (at(Procedural::Spin, tau + 0.001)[Joint::LeftHand.index()]
                - p[Joint::LeftHand.index()])
            .norm()
                / 0.001
        });
        assert!(speed > 4.5, "spin: hand at {speed} m/s");
        // The pelvis 50 cm down.
        let (hip, _) = over(Procedural::Crouch, |_, p| p[Joint::Hip.index()].z);
        assert!(hip < 0.45, "crouch: hip down to {hip} m");
        // Each hand past the other's side.
        let (crossed, _) = over(Procedural::Cross, |_, p| {
            p[Joint::LeftHand.index()].y - p[Joint::RightHand.index()].y
        });
        assert!(
            crossed < -0.1,
            "cross: left hand {crossed} m left of the right"
        );
        // The right hand behind the back, near the middle.
        let p = at(Procedural::Behind, 1.5);
        assert!(
            p[Joint::RightHand.index()].x < p[Joint::Hip.index()].x - 0.15,
            "behind: {:?}",
            p[Joint::RightHand.index()]
        );
        assert!(
            p[Joint::RightHand.index()].y.abs() < 0.15,
            "behind: {:?}",
            p[Joint::RightHand.index()]
        );
        let p = at(Procedural::Behind, 4.0);
        assert!(
            p[Joint::RightHand.index()].x > p[Joint::Hip.index()].x - 0.12,
            "behind, out: {:?}",
            p[Joint::RightHand.index()]
        );
    }
}
