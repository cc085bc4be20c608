//! The skeleton solved from the 13 joints, for the exports (BVH, VMC) and
//! whoever wants a body that moves as bones do: root at the hip; hip ->
//! chest -> head; chest -> shoulders -> elbows -> hands; hip -> knees ->
//! feet. Its hierarchy of 19 nodes is in [`NODES`] (the BVH joints), the
//! joint centres in [`CENTRES`].
//!
//! The 13 markers sit on the skin, not at the joint centres: the shoulder
//! marker on top of the shoulder, the one hip marker in front of the
//! pelvis. So the arms and legs hang from joint centres, nodes of their own
//! (`left_shoulder_centre`, `left_hip`, ...) fixed in the chest's or the
//! pelvis's frame; [`Skeleton::fitted`] finds them from a take as the points
//! the elbow and the knee keep a constant distance from (a least-squares
//! sphere fit, the functional joint centre of gait labs); without a take
//! they sit at the markers. The shoulder markers hang rigidly from the chest.
//! A hidden torso marker is filled in from the other three (the torso is
//! rigid); a hidden elbow or knee from its hand or foot (two-bone IK).
//!
//! Offsets come from the rest pose (the matched T-pose). Every aiming node
//! turns its bone straight at the measured child each frame, so forward
//! kinematics gives every joint's direction exactly and only the bone
//! lengths are fixed. The hip (upright: one hip marker cannot show the
//! pelvis tilting; turned across the shoulders) and the chest (up to the
//! head, across the shoulders) carry a full orientation that the bones
//! below inherit, so the body's twist reads naturally in an animation tool.
//! The spine bends about a pivot fitted like the joint centres.

mod centres;
mod hierarchy;
mod observed;

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

use self::centres::{fit_centre, pelvis_frame, segment_frame, thorax_frame};
pub use self::hierarchy::{Anchor, CENTRES, Centre, NODES, Node, Rule};
pub use self::observed::Observed;
use crate::{BodyError, Joint, JointMap};

/// The 13 joint positions, metres, world frame (Z up).
pub type Pose = JointMap<Point3<f64>>;

/// A frame's joints: None where the joint was not measured.
pub type Partial = JointMap<Option<Point3<f64>>>;

/// The smallest rotation turning direction `a` into direction `b`.
fn swing(a: &Vector3<f64>, b: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(a, b).unwrap_or_else(|| {
        // Opposite directions: half a turn about any perpendicular axis.
        let axis = a
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::y());
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), std::f64::consts::PI)
    })
}

/// The solved skeleton: rest offsets and the rest pose's frames.
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Each node's offset from its parent in the rest pose, metres, world axes.
    pub offsets: [Vector3<f64>; 19],
    /// Each node's place in the rest pose, metres.
    rest_at: [Point3<f64>; 19],
    rest: Pose,
    rest_pelvis: Matrix3<f64>,
    rest_thorax: Matrix3<f64>,
    /// Which joint centres came from a fit.
    pub fitted_centres: [bool; 5],
}

/// One frame's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// The root's position, metres, world frame.
    pub root_m: Point3<f64>,
    /// Each node's rotation relative to its parent (the root's relative to
    /// the world), world axes.
    pub local: [UnitQuaternion<f64>; 19],
}

impl Skeleton {
    /// The skeleton of `rest` (the matched T-pose), joint centres at the
    /// markers.
    pub fn new(rest: &Pose) -> Result<Skeleton, BodyError> {
        Skeleton::with_centres(rest, [None; 5])
    }

    /// The skeleton of `rest` with joint centres fitted to `frames` (a
    /// take): each centre is the point, fixed in its chest or pelvis frame,
    /// that its elbow, knee or chest keeps a constant distance from. A centre the
    /// take cannot pin down (too few frames, too little motion) stays at
    /// its marker.
    pub fn fitted(rest: &Pose, frames: &[Partial]) -> Result<Skeleton, BodyError> {
        let centres = CENTRES.map(|c| {
            let mut local = Vec::new();
            let mut near = Vector3::zeros();
            for f in frames {
                let Some((m, o)) = segment_frame(c.frame_node, f) else {
                    continue;
                };
                let (Some(swinging), Some(marker)) = (f[c.swinging], f[c.marker]) else {
                    continue;
                };
                local.push(m.transpose() * (swinging - o));
                near += m.transpose() * (marker - o);
            }
            let near = near / local.len().max(1) as f64;
            fit_centre(&local, &near)
        });
        Skeleton::with_centres(rest, centres)
    }

    fn with_centres(
        rest: &Pose,
        centres_local: [Option<Vector3<f64>>; 5],
    ) -> Result<Skeleton, BodyError> {
        let bad = |parent, child| BodyError::DegenerateRest { parent, child };
        let all = rest.map(Some);
        let rest_pelvis = pelvis_frame(&all).ok_or(bad("hip", "left_shoulder"))?;
        let rest_thorax = thorax_frame(&all).ok_or(bad("chest", "head"))?;
        let centre_at = |k: usize| -> Point3<f64> {
            let c = CENTRES[k];
            match centres_local[k] {
                Some(local) => {
                    let (m, o) = if c.frame_node == 0 {
                        (rest_pelvis, rest[Joint::Hip])
                    } else {
                        (rest_thorax, rest[Joint::Chest])
                    };
                    o + m * local
                }
                None => rest[c.marker],
            }
        };
        let rest_at: [Point3<f64>; 19] = std::array::from_fn(|i| match NODES[i].at {
            Anchor::Joint(jt) => rest[jt],
            Anchor::Centre(k) => centre_at(k),
        });
        for (i, n) in NODES.iter().enumerate() {
            if let Rule::Aim(child) = n.rule
                && (rest[child] - rest_at[i]).norm() < 1e-6
            {
                return Err(bad(n.name, child.name()));
            }
        }
        let offsets = std::array::from_fn(|i| match NODES[i].parent {
            Some(p) => rest_at[i] - rest_at[p],
            None => Vector3::zeros(),
        });
        Ok(Skeleton {
            offsets,
            rest_at,
            rest: *rest,
            rest_pelvis,
            rest_thorax,
            fitted_centres: centres_local.map(|c| c.is_some()),
        })
    }

    /// Solves one frame: every bone aimed at the joints of
    /// [`Observed::aimed_at`]. A hidden elbow or knee whose hand or foot was
    /// measured is placed by two-bone inverse kinematics, bending towards
    /// where the labeller placed it (or, not placed, as last frame). Where a
    /// rotation cannot be found otherwise (a joint it needs is missing, or
    /// the spine lies along the shoulder line) the node keeps its rotation
    /// relative to its parent from `previous`; a missing hip keeps the
    /// previous root position.
    pub fn solve(&self, frame: &Observed, previous: Option<&Solved>) -> Solved {
        let filled = self.fill_torso(&frame.aimed_at());
        let pose = &filled;
        let mut global = [UnitQuaternion::identity(); 19];
        let mut local = [UnitQuaternion::identity(); 19];
        let root_m = pose[Joint::Hip]
            .or(previous.map(|s| s.root_m))
            .unwrap_or(self.rest[Joint::Hip]);
        // Where each node is this frame (forward kinematics so far): bones
        // aim from there, so a fixed length never bends a direction.
        let mut at = [root_m; 19];
        // Last frame's joints, worked out only if a hidden joint needs them.
        let mut before: Option<Option<Pose>> = None;
        for (i, n) in NODES.iter().enumerate() {
            let parent = n.parent.map_or(UnitQuaternion::identity(), |p| global[p]);
            if let Some(p) = n.parent {
                at[i] = at[p] + parent * self.offsets[i];
            }
            let from_frames = |now: Option<Matrix3<f64>>, rest: &Matrix3<f64>| {
                now.map(|m| {
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                        m * rest.transpose(),
                    ))
                })
            };
            let g = match n.rule {
                Rule::Pelvis => from_frames(pelvis_frame(pose), &self.rest_pelvis),
                Rule::Thorax => from_frames(thorax_frame(pose), &self.rest_thorax),
                Rule::Aim(child) => {
                    let rest_dir = self.rest[child] - self.rest_at[i];
                    let target = pose[child].or_else(|| {
                        let bend = frame.placed[child].or_else(|| {
                            let last =
                                before.get_or_insert_with(|| previous.map(|s| self.forward(s)));
                            last.as_ref().map(|b| b[child])
                        });
                        self.two_bone(i, child, pose, &at[i], bend)
                    });
                    match target {
                        Some(c) if (c - at[i]).norm() > 1e-9 => {
                            Some(swing(&(parent * rest_dir), &(c - at[i])) * parent)
                        }
                        _ => None,
                    }
                }
                Rule::Leaf => Some(parent),
            };
            global[i] = g.unwrap_or_else(|| {
                // Undefined this frame: keep last frame's turn relative to the parent.
                parent * previous.map_or(UnitQuaternion::identity(), |s| s.local[i])
            });
            local[i] = parent.inverse() * global[i];
        }
        Solved { root_m, local }
    }

    /// The torso's markers (chest, head, shoulders) move together: one of
    /// them hidden while the other three are seen is put where the rest
    /// pose's torso, fitted to those three (Kabsch), has it.
    fn fill_torso(&self, pose: &Partial) -> Partial {
        const TORSO: [Joint; 4] = [
            Joint::Chest,
            Joint::Head,
            Joint::LeftShoulder,
            Joint::RightShoulder,
        ];
        let mut out = *pose;
        let missing: Vec<Joint> = TORSO
            .iter()
            .copied()
            .filter(|&t| pose[t].is_none())
            .collect();
        let [hidden] = missing[..] else {
            return out;
        };
        let seen: Vec<Joint> = TORSO.iter().copied().filter(|&t| t != hidden).collect();
        let centroid = |pts: &[Point3<f64>]| {
            pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64
        };
        let rest: Vec<Point3<f64>> = seen.iter().map(|&t| self.rest[t]).collect();
        let now: Vec<Point3<f64>> = seen.iter().filter_map(|&t| pose[t]).collect();
        let (cr, cn) = (centroid(&rest), centroid(&now));
        let mut h = Matrix3::zeros();
        for (r, n) in rest.iter().zip(&now) {
            h += (r.coords - cr) * (n.coords - cn).transpose();
        }
        let svd = h.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return out;
        };
        let mut d = Matrix3::identity();
        if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        let r = v_t.transpose() * d * u.transpose();
        out[hidden] = Some(Point3::from(r * (self.rest[hidden].coords - cr) + cn));
        out
    }

    /// Where hidden joint `child` (aimed at from node `i`, at `start`) must
    /// be for its own measured child to be reached: two-bone inverse
    /// kinematics, bending in the plane of `bend` (where the joint is
    /// thought to be: placed by the labeller, or last frame's).
    fn two_bone(
        &self,
        i: usize,
        child: Joint,
        pose: &Partial,
        start: &Point3<f64>,
        bend: Option<Point3<f64>>,
    ) -> Option<Point3<f64>> {
        let mid = NODES
            .iter()
            .position(|n| n.parent == Some(i) && n.at == Anchor::Joint(child))?;
        let Rule::Aim(end_joint) = NODES[mid].rule else {
            return None;
        };
        let end = NODES
            .iter()
            .position(|n| n.parent == Some(mid) && n.at == Anchor::Joint(end_joint))?;
        let target = pose[end_joint]?;
        let (l1, l2) = (self.offsets[mid].norm(), self.offsets[end].norm());
        let to = target - start;
        let d = to.norm().clamp(1e-6, l1 + l2 - 1e-9);
        let u = to.try_normalize(1e-9)?;
        let bend = bend.map_or(Vector3::z(), |b| b - start);
        let v = (bend - u * bend.dot(&u)).try_normalize(1e-9)?;
        let a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
        let h = (l1 * l1 - a * a).max(0.0).sqrt();
        Some(start + u * a + v * h)
    }

    /// Forward kinematics: the 13 joint positions of a solved frame.
    pub fn forward(&self, s: &Solved) -> Pose {
        let mut global = [UnitQuaternion::identity(); 19];
        let mut at = [Point3::origin(); 19];
        for (i, n) in NODES.iter().enumerate() {
            match n.parent {
                None => {
                    global[i] = s.local[i];
                    at[i] = s.root_m;
                }
                Some(p) => {
                    global[i] = global[p] * s.local[i];
                    at[i] = at[p] + global[p] * self.offsets[i];
                }
            }
        }
        let mut pose = JointMap::from_fn(|_| Point3::origin());
        for (i, n) in NODES.iter().enumerate() {
            // The spine, neck and chest nodes share their joint's place.
            if let Anchor::Joint(jt) = n.at {
                pose[jt] = at[i];
            }
        }
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1.75 m T-pose facing +X (left along +Y).
    fn tpose() -> Pose {
        let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
        JointMap::from_fn(|j| match j {
            Joint::Head => p(0.0, 0.0, 1.70),
            Joint::Chest => p(0.0, 0.0, 1.40),
            Joint::Hip => p(0.0, 0.0, 1.00),
            Joint::LeftShoulder => p(0.0, 0.20, 1.45),
            Joint::LeftElbow => p(0.0, 0.50, 1.45),
            Joint::LeftHand => p(0.0, 0.75, 1.45),
            Joint::RightShoulder => p(0.0, -0.20, 1.45),
            Joint::RightElbow => p(0.0, -0.50, 1.45),
            Joint::RightHand => p(0.0, -0.75, 1.45),
            Joint::LeftKnee => p(0.0, 0.10, 0.50),
            Joint::LeftFoot => p(0.0, 0.10, 0.05),
            Joint::RightKnee => p(0.0, -0.10, 0.50),
            Joint::RightFoot => p(0.0, -0.10, 0.05),
        })
    }

    #[test]
    fn forward_kinematics_reproduces_a_moved_pose_with_rest_lengths() {
        let rest = tpose();
        let sk = Skeleton::new(&rest).unwrap();
        // Turn the whole body, raise the left arm, bend the right knee.
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 1.1);
        let mut pose = rest.map(|q| Point3::from(turn * q.coords) + Vector3::new(0.3, -0.2, 0.0));
        pose[Joint::LeftElbow] = pose[Joint::LeftShoulder] + Vector3::new(0.0, 0.0, 0.30);
        pose[Joint::LeftHand] = pose[Joint::LeftElbow] + Vector3::new(0.25, 0.0, 0.0);
        pose[Joint::RightFoot] = pose[Joint::RightKnee] + Vector3::new(-0.45, 0.0, 0.0);
        let s = sk.solve(&Observed::measured(pose.map(Some)), None);
        let back = sk.forward(&s);
        for j in Joint::ALL {
            let e = (back[j] - pose[j]).norm();
            assert!(e < 1e-9, "{j}: {e}");
        }
        // The rest pose solves to no rotation at all.
        let s0 = sk.solve(&Observed::measured(rest.map(Some)), None);
        for q in s0.local {
            assert!(q.angle() < 1e-9);
        }
    }

    #[test]
    fn an_unmeasured_limb_keeps_its_last_bend() {
        let rest = tpose();
        let sk = Skeleton::new(&rest).unwrap();
        let mut pose = rest;
        pose[Joint::RightHand] = pose[Joint::RightElbow] + Vector3::new(0.0, 0.0, 0.25);
        let first = sk.solve(&Observed::measured(pose.map(Some)), None);
        let mut partial = pose.map(Some);
        partial[Joint::RightHand] = None;
        let second = sk.solve(&Observed::measured(partial), Some(&first));
        let back = sk.forward(&second);
        assert!((back[Joint::RightHand] - pose[Joint::RightHand]).norm() < 1e-9);
    }

    #[test]
    fn a_hidden_elbow_bends_towards_where_the_labeller_placed_it() {
        let rest = tpose();
        let sk = Skeleton::new(&rest).unwrap();
        let shoulder = rest[Joint::RightShoulder];
        let (upper, fore) = (0.30f64, 0.25f64);
        // The hand 40 cm out from the shoulder: the elbow is on a circle
        // about that line; last frame it was above it, now it is in front.
        let hand = shoulder + Vector3::new(0.0, -0.40, 0.0);
        let a = (upper * upper - fore * fore + 0.40 * 0.40) / (2.0 * 0.40);
        let h = (upper * upper - a * a).sqrt();
        let elbow_up = shoulder + Vector3::new(0.0, -a, h);
        let elbow_front = shoulder + Vector3::new(h, -a, 0.0);
        let mut pose = rest;
        pose[Joint::RightElbow] = elbow_up;
        pose[Joint::RightHand] = hand;
        let first = sk.solve(&Observed::measured(pose.map(Some)), None);
        let mut hidden = Observed::measured(pose.map(Some));
        hidden.measured[Joint::RightElbow] = None;
        hidden.placed[Joint::RightElbow] = Some(elbow_front);
        let back = sk.forward(&sk.solve(&hidden, Some(&first)));
        assert!((back[Joint::RightHand] - hand).norm() < 1e-9);
        assert!((back[Joint::RightElbow] - elbow_front).norm() < 1e-9);
        // Not placed: as it bent last frame.
        hidden.placed[Joint::RightElbow] = None;
        let back = sk.forward(&sk.solve(&hidden, Some(&first)));
        assert!((back[Joint::RightElbow] - elbow_up).norm() < 1e-9);
    }

    #[test]
    fn a_collapsed_rest_pose_is_an_error() {
        let mut rest = tpose();
        rest[Joint::LeftHand] = rest[Joint::LeftElbow];
        assert!(matches!(
            Skeleton::new(&rest),
            Err(BodyError::DegenerateRest {
                parent: "left_elbow",
                child: "left_hand"
            })
        ));
    }

    #[test]
    fn fitted_centres_follow_a_marker_above_the_joint() {
        // A shoulder marker 6 cm above the true shoulder joint; the elbow
        // swings about the joint: the fit finds the joint, and forward
        // kinematics then keeps every arm joint.
        let rest = tpose();
        let joint_centre = rest[Joint::LeftShoulder] - Vector3::new(0.0, 0.0, 0.06);
        let upper = (rest[Joint::LeftElbow] - joint_centre).norm();
        let fore = (rest[Joint::LeftHand] - rest[Joint::LeftElbow]).norm();
        let mut frames: Vec<Partial> = Vec::new();
        for k in 0..120 {
            let a = f64::from(k) / 120.0 * 2.0;
            let b = f64::from(k % 17) / 17.0 - 0.5;
            let dir = Vector3::new(b.sin() * a.cos(), a.cos() * b.cos(), -a.sin()).normalize();
            let mut p = rest;
            p[Joint::LeftElbow] = joint_centre + dir * upper;
            p[Joint::LeftHand] = p[Joint::LeftElbow] + dir * fore;
            frames.push(p.map(Some));
        }
        let sk = Skeleton::fitted(&rest, &frames).unwrap();
        assert!(sk.fitted_centres[0], "left shoulder centre fitted");
        let mut previous = None;
        for f in &frames {
            let s = sk.solve(&Observed::measured(*f), previous.as_ref());
            let back = sk.forward(&s);
            for jt in [Joint::LeftShoulder, Joint::LeftElbow, Joint::LeftHand] {
                let e = (back[jt] - f[jt].unwrap()).norm();
                assert!(e < 1e-6, "{jt}: {e}");
            }
            previous = Some(s);
        }
    }
}
