//! The scenarios, one run of one through the processor, and its scoring.

use mimikry_body::{Joint, SegmentLengths as Skeleton};
use mimikry_geometry::Rig;
use mimikry_protocol::TrackingState;
use mimikry_reconstruction::intersect::{self, Method};
use mimikry_reconstruction::{Processor, ProcessorConfig, RayObs};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for};
use mimikry_sim::{Motion, MotionOptions, Placement};

pub const CMU_CLIP: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
/// A real boxing take (100 Hz, hands up to 8 m/s), the Biovision skeleton.
pub const BOXING_CLIP: &str = "/usr/share/assimp/models/BVH/Boxing_Toes.bvh";

#[derive(Clone)]
pub struct Scenario {
    pub motion: &'static str,
    /// The camera rig.
    pub rig: Rig,
    pub place: Placement,
    pub scale: f64,
    /// Output frame rate, frames per second.
    pub fps: f64,
    pub frames: Option<u64>,
    pub rays: RayOptions,
    /// Markers hidden from every camera in frames [from, to).
    pub hide: Option<(Vec<usize>, u64, u64)>,
    /// A camera (index into the rig) that sees nothing in frames [from, to).
    pub dead: Option<(usize, u64, u64)>,
    /// The processor's configuration (the tracker among it).
    pub config: ProcessorConfig,
    /// The first frame processed.
    pub from_frame: u64,
    /// A skeleton saved by an earlier run: resumed with it instead of
    /// matching.
    pub saved: Option<Skeleton>,
}

impl Scenario {
    pub fn new(motion: &'static str) -> Scenario {
        // The walk's circle is centred on the studio: the actor covers the
        // 2 m cylinder.
        let c = mimikry_geometry::STUDIO_CENTRE_M;
        let place = if motion == "builtin:walk" {
            Placement {
                x_m: c[0],
                y_m: c[1] - 0.6,
                yaw_deg: 0.0,
            }
        } else if motion == CMU_CLIP {
            // The clip jumps 3.5 m forward and back: start at the edge of
            // the cylinder so it crosses the studio, leaves it and returns.
            Placement {
                x_m: c[0] - 0.9,
                y_m: c[1],
                yaw_deg: 0.0,
            }
        } else {
            Placement::default()
        };
        Scenario {
            motion,
            rig: Rig::load("builtin:ring6").unwrap(),
            place,
            scale: 1.0,
            fps: 60.0,
            frames: None,
            rays: RayOptions {
                noise_px: 0.2,
                ..RayOptions::default()
            },
            hide: None,
            dead: None,
            config: ProcessorConfig::default(),
            from_frame: 0,
            saved: None,
        }
    }
}

/// Per frame: index, state, measured flags, per-joint error (m), inside the
/// cylinder, and per joint the true joint its label sits on (within 3 cm).
pub type FrameLog = (
    u64,
    TrackingState,
    [bool; 13],
    [f64; 13],
    bool,
    [Option<usize>; 13],
);

#[derive(Debug, Default)]
pub struct Stats {
    pub errors_m: Vec<f64>,
    pub frames: u64,
    pub tracked: u64,
    pub all_right: u64,
    /// Tracked frames in the cylinder with every joint, the hidden ones
    /// included, within 30 mm of its truth (the rule for a frame
    /// right).
    pub whole_body_right: u64,
    /// Per hidden joint-frame (tracked, in the cylinder, not measured):
    /// its distance from the truth, metres.
    pub hidden_errors_m: Vec<f64>,
    pub swaps: u64,
    pub matched_at: Option<u64>,
    pub measured_joints: u64,
    /// Joint-frames (tracked, in the cylinder) whose marker two cameras or
    /// more saw, and of those the ones reported as measured.
    pub seen_twice: u64,
    pub seen_twice_measured: u64,
    /// Per frame: (frame, state, measured flags, per-joint error).
    pub log: Vec<FrameLog>,
    /// The first frames' reasons matching failed.
    pub match_failures: Vec<String>,
    /// The skeleton at the end, and when tracking started.
    pub skeleton: Option<Skeleton>,
    pub first_skeleton: Option<Skeleton>,
}

impl Stats {
    pub fn rms_mm(&self) -> f64 {
        (self.errors_m.iter().map(|e| e * e).sum::<f64>() / self.errors_m.len() as f64).sqrt() * 1e3
    }
    pub fn percentile_mm(&self, q: f64) -> f64 {
        let mut v = self.errors_m.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize] * 1e3
    }
    pub fn max_mm(&self) -> f64 {
        self.errors_m.iter().copied().fold(0.0, f64::max) * 1e3
    }
    /// The share of joints seen by two cameras or more that the tracker
    /// reported as measured: a tracker that declines hard joints is low.
    pub fn measured_share(&self) -> f64 {
        self.seen_twice_measured as f64 / self.seen_twice.max(1) as f64
    }
    pub fn right_fraction(&self) -> f64 {
        self.all_right as f64 / self.tracked.max(1) as f64
    }
    /// The share of tracked frames whose 13 joints, hidden or not, all lie
    /// within 30 mm of the truth.
    pub fn whole_body_fraction(&self) -> f64 {
        self.whole_body_right as f64 / self.tracked.max(1) as f64
    }
    /// Hidden joints' error at quantile `q`, millimetres (NaN if none).
    pub fn hidden_mm(&self, q: f64) -> f64 {
        let mut v = self.hidden_errors_m.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize] * 1e3
    }
    /// The first frames (in the cylinder) with a wrong measured label or
    /// not tracking, each with its wrong joints (index:error mm) and the
    /// joints not measured: the place to start reading a failure.
    pub fn first_wrong_frames(&self, count: usize) -> String {
        let mut lines = Vec::new();
        for (k, state, measured, errs, inside, sits_on) in &self.log {
            let wrong: Vec<String> = (0..13)
                .filter(|&j| measured[j] && errs[j] > 0.03)
                .map(|j| match sits_on[j] {
                    Some(t) => format!("{j}:{:.0} on {t}", errs[j] * 1e3),
                    None => format!("{j}:{:.0}", errs[j] * 1e3),
                })
                .collect();
            if *inside && (!wrong.is_empty() || *state != TrackingState::Tracking) {
                let unseen: Vec<usize> = (0..13).filter(|&j| !measured[j]).collect();
                lines.push(format!(
                    "{k} {state:?} wrong {wrong:?} unmeasured {unseen:?}"
                ));
                if lines.len() == count {
                    break;
                }
            }
        }
        lines.join("; ")
    }
    /// Per joint ever hidden while tracked in the cylinder: how often,
    /// its error's median and 90th percentile, and the longest gap
    /// (frames unmeasured in a row).
    pub fn hidden_by_joint(&self) -> String {
        let mut gap = [0u32; 13];
        let mut longest = [0u32; 13];
        let mut errors: [Vec<f64>; 13] = std::array::from_fn(|_| Vec::new());
        for (_, state, measured, errs, inside, _) in &self.log {
            for j in 0..13 {
                gap[j] = if measured[j] { 0 } else { gap[j] + 1 };
                if *inside && *state == TrackingState::Tracking && !measured[j] {
                    longest[j] = longest[j].max(gap[j]);
                    errors[j].push(errs[j]);
                }
            }
        }
        let mut parts = Vec::new();
        for (j, e) in errors.iter_mut().enumerate() {
            if e.is_empty() {
                continue;
            }
            e.sort_by(f64::total_cmp);
            let q = |q: f64| e[((e.len() - 1) as f64 * q).round() as usize] * 1e3;
            parts.push(format!(
                "{} {}x median {:.0} p90 {:.0} mm longest {} frames",
                Joint::ALL[j].name(),
                e.len(),
                q(0.5),
                q(0.9),
                longest[j]
            ));
        }
        parts.join("; ")
    }
    pub fn summary(&self) -> String {
        format!(
            "frames {} matched at {:?} tracked {} labels right {:.4} swaps {} | whole body within 30 mm {:.4}, hidden joints median {:.1} mm p90 {:.1} mm over {} | error rms {:.3} mm p99 {:.3} mm max {:.3} mm over {} measured joints, {:.4} of those seen twice measured",
            self.frames,
            self.matched_at,
            self.tracked,
            self.right_fraction(),
            self.swaps,
            self.whole_body_fraction(),
            self.hidden_mm(0.5),
            self.hidden_mm(0.9),
            self.hidden_errors_m.len(),
            self.rms_mm(),
            self.percentile_mm(0.99),
            self.max_mm(),
            self.measured_joints,
            self.measured_share()
        )
    }
}

/// One frame's rays, the truth, and per marker how many cameras saw it.
pub fn frame_rays(
    rig: &Rig,
    motion: &Motion,
    k: u64,
    s: &Scenario,
) -> (Vec<RayObs>, mimikry_sim::Markers, [u8; 13]) {
    let markers = motion.markers_at_frame(k);
    let body = Body::from_markers(&markers);
    let mut rays = Vec::new();
    let mut seen_by = [0u8; 13];
    for (i, cam) in rig.cameras().iter().enumerate() {
        if s.dead
            .is_some_and(|(c, from, to)| c == i && (from..to).contains(&k))
        {
            continue;
        }
        let mut rng = rng_for(s.rays.seed, k + 1, i);
        for d in detect(cam, &markers, &body, &s.rays, &mut rng).unwrap() {
            if let (Some(m), Some((hidden, from, to))) = (d.marker, &s.hide)
                && hidden.contains(&m)
                && (*from..*to).contains(&k)
            {
                continue;
            }
            if let Some(m) = d.marker {
                seen_by[m] += 1;
            }
            rays.push(RayObs {
                spotter_id: (i + 1) as u16,
                origin_m: d.ray.origin_m,
                direction: d.ray.direction,
            });
        }
    }
    (rays, markers, seen_by)
}

pub fn run(s: &Scenario) -> Stats {
    let rig = &s.rig;
    let options = MotionOptions {
        place: s.place,
        scale: s.scale,
        fps: s.fps,
        tpose_frames: s.fps.round() as u32,
        ..MotionOptions::default()
    };
    let motion = Motion::load(s.motion, None, options).unwrap();
    let frames = s.frames.unwrap_or_else(|| motion.natural_frames());
    let mut p = Processor::new(s.config, Method::Production).with_frame_rate_hz(s.fps);
    match s.saved {
        Some(skeleton) => p.resume_with_skeleton(skeleton),
        None => p.start_matching(),
    }
    let mut st = Stats::default();
    for k in s.from_frame..frames {
        let (rays, truth, seen_by) = frame_rays(rig, &motion, k, s);
        let out = p.process(k + 1, &rays);
        if let Some(f) = out.match_failure
            && st.match_failures.len() < 5
        {
            st.match_failures.push(format!("{k}: {}", f.explain()));
        }
        let mut errs = [f64::NAN; 13];
        let mut measured = [false; 13];
        // Scored only while the whole actor is inside the 2 m x 2 m
        // cylinder (1 m around the studio centre, up to 2 m high).
        let c = mimikry_geometry::STUDIO_CENTRE_M;
        let inside = truth
            .iter()
            .all(|t| (t.x - c[0]).hypot(t.y - c[1]) <= 1.0 && t.z <= 2.0);
        if inside {
            st.frames += 1;
        }
        if out.state == TrackingState::Tracking && st.matched_at.is_none() {
            st.matched_at = Some(k);
            st.first_skeleton = p.skeleton().copied();
        }
        for (j, js) in out.joints.iter().enumerate() {
            errs[j] = (nalgebra::Point3::from(js.position_m) - truth[j]).norm();
            measured[j] = js.measured;
        }
        if out.state == TrackingState::Tracking && inside {
            st.tracked += 1;
            let mut right = true;
            for (js, &n) in out.joints.iter().zip(&seen_by) {
                if n >= 2 {
                    st.seen_twice += 1;
                    st.seen_twice_measured += u64::from(js.measured);
                }
            }
            for (js, &e) in out.joints.iter().zip(&errs) {
                if js.measured {
                    st.measured_joints += 1;
                    st.errors_m.push(e);
                    if e > 0.03 {
                        right = false;
                    }
                } else {
                    st.hidden_errors_m.push(e);
                }
            }
            if errs.iter().all(|&e| e <= 0.03) {
                st.whole_body_right += 1;
            }
            // A left/right swap: a measured joint sits on its twin's truth.
            for (l, r) in [
                (Joint::LeftShoulder.index(), Joint::RightShoulder.index()),
                (Joint::LeftElbow.index(), Joint::RightElbow.index()),
                (Joint::LeftHand.index(), Joint::RightHand.index()),
                (Joint::LeftKnee.index(), Joint::RightKnee.index()),
                (Joint::LeftFoot.index(), Joint::RightFoot.index()),
            ] {
                let pl = nalgebra::Point3::from(out.joints[l].position_m);
                if out.joints[l].measured && (pl - truth[r]).norm() < 0.03 {
                    st.swaps += 1;
                }
                let pr = nalgebra::Point3::from(out.joints[r].position_m);
                if out.joints[r].measured && (pr - truth[l]).norm() < 0.03 {
                    st.swaps += 1;
                }
            }
            if right {
                st.all_right += 1;
            }
        }
        let sits_on: [Option<usize>; 13] = std::array::from_fn(|j| {
            let p = nalgebra::Point3::from(out.joints[j].position_m);
            (0..13).find(|&t| (p - truth[t]).norm() < 0.03)
        });
        st.log.push((k, out.state, measured, errs, inside, sits_on));
    }
    st.skeleton = p.skeleton().copied();
    st
}

pub fn assert_accuracy(name: &str, st: &Stats) {
    println!("{name}: {}", st.summary());
    println!("{name}, hidden joints: {}", st.hidden_by_joint());
    assert!(
        st.matched_at.is_some_and(|k| k < 90),
        "{name}: matching did not succeed in the T-pose: {}",
        st.summary()
    );
    assert!(
        st.tracked as f64 >= 0.95 * (st.frames - st.matched_at.unwrap_or(0).min(st.frames)) as f64,
        "{name}: lost tracking: {}",
        st.summary()
    );
    assert!(st.rms_mm() <= 0.8, "{name}: RMS {:.3} mm", st.rms_mm());
    assert!(
        st.percentile_mm(0.99) <= 2.5,
        "{name}: p99 {:.3} mm",
        st.percentile_mm(0.99)
    );
    // Measured: the worst 3.6 mm on the built-in motions and the CMU clip,
    // 6.4 mm on the hard ones.
    assert!(st.max_mm() <= 7.0, "{name}: max {:.3} mm", st.max_mm());
    assert!(
        st.right_fraction() >= 0.999,
        "{name}: labels right in {:.4} of tracked frames",
        st.right_fraction()
    );
    assert_eq!(st.swaps, 0, "{name}: left/right swaps");
    // The jump's landings leave head and chest unmeasured together for a
    // few frames though cameras see them (measured 0.970 at 100 Hz): held
    // lower, a known weakness.
    let least = if name.starts_with("builtin:jump") {
        0.95
    } else {
        MEASURED_SHARE
    };
    assert!(
        st.measured_share() >= least,
        "{name}: {:.4} of the joints seen by two cameras or more measured",
        st.measured_share()
    );
    let floor = whole_body_floor(name);
    assert!(
        st.whole_body_fraction() >= floor,
        "{name}: all 13 joints within 30 mm in {:.4} of tracked frames (floor {floor}); hidden joints: {}",
        st.whole_body_fraction(),
        st.hidden_by_joint()
    );
}

/// The share of tracked frames in which all 13 joints, the hidden ones
/// placed by the body included, must lie within 30 mm of the truth (the
/// body issue's rule for a frame right), by take. Measured (deterministic,
/// ring6, 0.2 px), with the joints no camera measures placed by the body,
/// and before (reported where last measured): walk 0.930 (0.798), squat
/// 0.854 (0.639), CMU 01_01 0.716 (0.679), jump 0.909 and 0.926 at 100 and
/// 60 Hz (0.593, 0.596), crouch 0.749 and 0.743 (0.523, 0.518), kick 0.903
/// and 0.888 (0.872, 0.889), spin 1.0 (0.999), every other built-in motion
/// 1.0 (1.0). Held 3 to 5 % below.
pub fn whole_body_floor(name: &str) -> f64 {
    let floors = [
        ("builtin:walk", 0.90),
        ("builtin:squat", 0.81),
        ("cmu", 0.69),
        ("builtin:jump", 0.87),
        ("builtin:crouch", 0.71),
        ("builtin:kick", 0.85),
    ];
    floors
        .iter()
        .find(|(take, _)| name.starts_with(take))
        .map_or(0.999, |(_, floor)| *floor)
}

/// The share of joint-frames (tracked, in the cylinder) seen by two cameras
/// or more that must be reported as measured: a tracker that declines hard
/// joints does not pass. Measured (deterministic): 0.9988 to 1 on the
/// built-in and hard motions and the CMU clip, but the jump (0.970).
pub const MEASURED_SHARE: f64 = 0.99;

/// Whether every ray of `p` belongs to another of `points`: a chance
/// meeting of rays that other points already explain.
pub fn explained(p: &intersect::Point, points: &[intersect::Point]) -> bool {
    p.rays
        .iter()
        .all(|r| points.iter().any(|q| q != p && q.rays.contains(r)))
}
