//! Reconstruction and labelling against the virtual studio's truth.
//!
//! Every scenario: builtin:ring6, pixel noise 0.2 px, the actor starting in
//! a T-pose; the processor starts matching at the first frame. Labels are
//! right in a frame when every joint measured that frame lies within 30 mm
//! of its own true joint (a swapped or mislabelled joint is far from it).

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use mimikry_body::{Joint, SegmentLengths as Skeleton};
use mimikry_geometry::Rig;
use mimikry_protocol::TrackingState;
use mimikry_reconstruction::intersect::{self, IntersectConfig, Method, PointEstimate};
use mimikry_reconstruction::{LabellerKind, Processor, ProcessorConfig, RayObs};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for};
use mimikry_sim::{Motion, MotionOptions, Placement};

const CMU_CLIP: &str = "/usr/share/assimp/models/BVH/01_01.bvh";
/// A real boxing take (100 Hz, hands up to 8 m/s), the Biovision skeleton.
const BOXING_CLIP: &str = "/usr/share/assimp/models/BVH/Boxing_Toes.bvh";

#[derive(Clone)]
struct Scenario {
    motion: &'static str,
    /// The camera rig.
    rig: Rig,
    place: Placement,
    scale: f64,
    /// Output frame rate, frames per second.
    fps: f64,
    frames: Option<u64>,
    rays: RayOptions,
    /// Markers hidden from every camera in frames [from, to).
    hide: Option<(Vec<usize>, u64, u64)>,
    /// A camera (index into the rig) that sees nothing in frames [from, to).
    dead: Option<(usize, u64, u64)>,
    /// The processor's configuration (the tracker among it).
    config: ProcessorConfig,
    /// The first frame processed.
    from_frame: u64,
    /// A skeleton saved by an earlier run: resumed with it instead of
    /// matching.
    saved: Option<Skeleton>,
}

impl Scenario {
    fn new(motion: &'static str) -> Scenario {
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
type FrameLog = (
    u64,
    TrackingState,
    [bool; 13],
    [f64; 13],
    bool,
    [Option<usize>; 13],
);

#[derive(Debug, Default)]
struct Stats {
    errors_m: Vec<f64>,
    frames: u64,
    tracked: u64,
    all_right: u64,
    /// Tracked frames in the cylinder with every joint, the hidden ones
    /// included, within 30 mm of its truth (the rule for a frame
    /// right).
    whole_body_right: u64,
    /// Per hidden joint-frame (tracked, in the cylinder, not measured):
    /// its distance from the truth, metres.
    hidden_errors_m: Vec<f64>,
    swaps: u64,
    matched_at: Option<u64>,
    measured_joints: u64,
    /// Joint-frames (tracked, in the cylinder) whose marker two cameras or
    /// more saw, and of those the ones reported as measured.
    seen_twice: u64,
    seen_twice_measured: u64,
    /// Per frame: (frame, state, measured flags, per-joint error).
    log: Vec<FrameLog>,
    /// The first frames' reasons matching failed.
    match_failures: Vec<String>,
    /// The skeleton at the end, and when tracking started.
    skeleton: Option<Skeleton>,
    first_skeleton: Option<Skeleton>,
}

impl Stats {
    fn rms_mm(&self) -> f64 {
        (self.errors_m.iter().map(|e| e * e).sum::<f64>() / self.errors_m.len() as f64).sqrt() * 1e3
    }
    fn percentile_mm(&self, q: f64) -> f64 {
        let mut v = self.errors_m.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize] * 1e3
    }
    fn max_mm(&self) -> f64 {
        self.errors_m.iter().copied().fold(0.0, f64::max) * 1e3
    }
    /// The share of joints seen by two cameras or more that the tracker
    /// reported as measured: a tracker that declines hard joints is low.
    fn measured_share(&self) -> f64 {
        self.seen_twice_measured as f64 / self.seen_twice.max(1) as f64
    }
    fn right_fraction(&self) -> f64 {
        self.all_right as f64 / self.tracked.max(1) as f64
    }
    /// The share of tracked frames whose 13 joints, hidden or not, all lie
    /// within 30 mm of the truth.
    fn whole_body_fraction(&self) -> f64 {
        self.whole_body_right as f64 / self.tracked.max(1) as f64
    }
    /// Hidden joints' error at quantile `q`, millimetres (NaN if none).
    fn hidden_mm(&self, q: f64) -> f64 {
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
    fn first_wrong_frames(&self, count: usize) -> String {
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
    fn hidden_by_joint(&self) -> String {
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
    fn summary(&self) -> String {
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
fn frame_rays(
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

fn run(s: &Scenario) -> Stats {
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

fn assert_accuracy(name: &str, st: &Stats) {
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
fn whole_body_floor(name: &str) -> f64 {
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
const MEASURED_SHARE: f64 = 0.99;

#[test]
fn builtin_motions_meet_the_accuracy_targets() {
    for motion in [
        "builtin:tpose",
        "builtin:walk",
        "builtin:wave",
        "builtin:squat",
        "builtin:turn",
    ] {
        assert_accuracy(motion, &run(&Scenario::new(motion)));
    }
}

#[test]
fn cmu_clip_meets_the_accuracy_targets() {
    assert_accuracy("cmu 01_01", &run(&Scenario::new(CMU_CLIP)));
}

#[test]
fn boxing_clip_at_100_and_60_hz() {
    // The CMU boxing take (hands up to 8 m/s), not used to develop the
    // tracker's first version, at its own 100 Hz and resampled to 60 Hz.
    // Scored over every frame in the cylinder (a tracker that gives up is
    // not let off): labels all right in a frame, left/right swaps.
    // Measured (deterministic, any machine): predictive 90.6 % at 100 Hz
    // (125 swaps) and 95.1 % at 60 Hz (21 swaps), every frame tracked; by
    // the body issue's rule (all 13 joints, the hidden ones placed by the
    // body, within 30 mm) 47.8 % at either rate (42.7 and 42.3 % with the
    // hidden joints where they were last measured), printed, not held;
    // before hidden joints were held to their segments 83.6 % (594 swaps)
    // and 93.2 %; the thesis's nearest neighbour beside it 24.0 % and
    // 82.7 % (it loses the actor). Asserted: predictive at 88 % or more,
    // tracking 95 % of the frames, and ahead of the nearest neighbour. The
    // target (99.9 %, no swaps) is not reached: at 100 Hz the share swings
    // between about 78 % and 93 % with small changes of the tracker's
    // constants (the remaining wrong spells follow the hip, hidden from
    // every camera for a second while the chest is hidden too: its
    // estimate drifts along the body's depth, which the segments to chest
    // and knees leave open, and the legs are then labelled under a wrong
    // hip), so this test also guards the constants.
    for fps in [100.0, 60.0] {
        let mut s = Scenario::new(BOXING_CLIP);
        s.fps = fps;
        let name = format!("boxing at {fps} Hz");
        let mut nearest = s.clone();
        nearest.config.tracking.labeller = LabellerKind::Nearest;
        let reference = run(&nearest);
        println!(
            "{name} (nearest neighbour, reference): {}",
            reference.summary()
        );
        let st = run(&s);
        println!("{name} (predictive): {}", st.summary());
        println!(
            "{name} (predictive), hidden joints: {}",
            st.hidden_by_joint()
        );
        let right_of_all = |st: &Stats| st.all_right as f64 / st.frames.max(1) as f64;
        println!(
            "{name}: labels right in {:.4} of all frames (nearest neighbour {:.4})",
            right_of_all(&st),
            right_of_all(&reference)
        );
        assert!(
            st.matched_at.is_some_and(|k| k < 2 * fps as u64),
            "{name}: matching did not succeed in the T-pose: {}",
            st.summary()
        );
        assert!(
            st.tracked as f64 >= 0.95 * st.frames as f64,
            "{name}: lost tracking: {}",
            st.summary()
        );
        assert!(
            right_of_all(&st) >= 0.88 && right_of_all(&st) > right_of_all(&reference),
            "{name}: labels right in {:.4} of all frames (nearest neighbour {:.4}); first wrong frames: {}",
            right_of_all(&st),
            right_of_all(&reference),
            st.first_wrong_frames(12)
        );
        // Of the joints seen by two cameras or more, measured: 0.948 at
        // 100 Hz, 0.984 at 60 Hz (the thesis's nearest neighbour 0.797 and
        // 0.978).
        assert!(
            st.measured_share() >= 0.93,
            "{name}: {:.4} of the joints seen twice measured",
            st.measured_share()
        );
    }
}

#[test]
fn matching_works_for_any_facing_and_body_size() {
    for yaw in (0..360).step_by(30) {
        for scale in [1.5 / 1.75, 1.0, 2.0 / 1.75] {
            let mut s = Scenario::new("builtin:tpose");
            s.place.yaw_deg = f64::from(yaw);
            s.scale = scale;
            s.frames = Some(20);
            let st = run(&s);
            assert!(
                st.matched_at.is_some(),
                "yaw {yaw} scale {scale}: no match: {}",
                st.summary()
            );
            assert_eq!(
                st.all_right,
                st.tracked,
                "yaw {yaw} scale {scale}: {}",
                st.summary()
            );
        }
    }
}

/// The skeleton a run of `first`'s T-pose and first second of motion
/// learned (a run that is then stopped, as a beholder is).
fn learned_skeleton(mut first: Scenario) -> Skeleton {
    first.frames = Some(120);
    run(&first).skeleton.expect("matched and learned")
}

#[test]
fn a_saved_skeleton_resumes_tracking_anywhere_without_a_t_pose() {
    // The skeleton one run learned from the actor's T-pose and its first
    // second of motion, given to a new processor (a restarted beholder)
    // while the actor is in the middle of a motion, far from any T-pose.
    let learned = |motion| learned_skeleton(Scenario::new(motion));
    let saved = learned("builtin:walk");
    for (motion, from_frame) in [
        ("builtin:walk", 250),
        ("builtin:walk", 400),
        ("builtin:walk", 550),
        ("builtin:wave", 500),
        ("builtin:kick", 300),
        ("builtin:spin", 300),
        ("builtin:cross", 400),
        ("builtin:turn", 450),
        ("builtin:squat", 300),
        (CMU_CLIP, 900),
    ] {
        let saved = learned(motion);
        let mut s = Scenario::new(motion);
        s.from_frame = from_frame;
        s.saved = Some(saved);
        let st = run(&s);
        let name = format!("{motion} resumed at frame {from_frame}");
        println!("{name}: {}", st.summary());
        // The first frame where every marker is seen, by two cameras or
        // more: measured at most 7 frames.
        assert!(
            st.matched_at.is_some_and(|k| k <= from_frame + 15),
            "{name}: not tracking within 0.25 s: {}",
            st.summary()
        );
        assert!(
            st.right_fraction() >= 0.999 && st.swaps == 0,
            "{name}: {}; first wrong frames: {}",
            st.summary(),
            st.first_wrong_frames(8)
        );
        // Resumed with the saved skeleton, not learned anew from a pose
        // taken for a T-pose.
        assert_eq!(st.first_skeleton, Some(saved), "{name}");
    }
    // Another actor (2.00 m instead of 1.75) in a T-pose does not fit the
    // saved skeleton: matched and learned anew.
    let mut other = Scenario::new("builtin:walk");
    other.scale = 2.0 / 1.75;
    other.frames = Some(240);
    other.saved = Some(saved);
    let st = run(&other);
    println!("another actor: {}", st.summary());
    assert!(
        st.matched_at.is_some_and(|k| k < 90) && st.right_fraction() >= 0.999,
        "another actor: {}",
        st.summary()
    );
    assert!(
        st.first_skeleton.is_some_and(
            |k| k.lengths.iter().sum::<f64>() > 1.1 * saved.lengths.iter().sum::<f64>()
        ),
        "another actor's skeleton learned: {:?} vs {:?}",
        st.first_skeleton,
        saved
    );
}

#[test]
fn robust_to_dropouts_and_ghosts() {
    for motion in [
        "builtin:walk",
        "builtin:wave",
        "builtin:squat",
        "builtin:turn",
        CMU_CLIP,
    ] {
        let mut s = Scenario::new(motion);
        s.rays.dropout = 0.05;
        s.rays.ghosts = 2;
        s.rays.seed = 11;
        let st = run(&s);
        println!("{motion} with dropouts and ghosts: {}", st.summary());
        assert!(st.matched_at.is_some(), "{motion}: {}", st.summary());
        // Measured (deterministic): at least 99.58 % (the squat; the CMU
        // clip 99.84 %, the others 100 %), 0.9991 of the joints seen twice
        // measured.
        let right = st.all_right as f64 / (st.frames - st.matched_at.unwrap()) as f64;
        assert!(
            right >= 0.993,
            "{motion}: labels right in {right:.4} of frames: {}",
            st.summary()
        );
        assert_eq!(st.swaps, 0, "{motion}");
        assert!(
            st.measured_share() >= MEASURED_SHARE,
            "{motion}: {:.4} of the joints seen twice measured",
            st.measured_share()
        );
    }
}

#[test]
fn a_limb_hidden_for_two_seconds_is_labelled_again_within_three_frames() {
    // Elbow and hand, or knee and foot, hidden from every camera for 2 s
    // (120 frames) while the actor moves on. Measured: labelled again in
    // the first frame it is seen (0 frames late) in every case below.
    let arm = vec![Joint::RightElbow.index(), Joint::RightHand.index()];
    let leg = vec![Joint::LeftKnee.index(), Joint::LeftFoot.index()];
    for (motion, limb) in [
        ("builtin:wave", &arm),
        ("builtin:cross", &arm),
        ("builtin:spin", &arm),
        ("builtin:walk", &leg),
        ("builtin:kick", &leg),
        ("builtin:turn", &leg),
    ] {
        let mut s = Scenario::new(motion);
        let (from, to) = (200, 320);
        s.hide = Some((limb.clone(), from, to));
        s.frames = Some(480);
        let st = run(&s);
        let name = format!("{motion}, joints {limb:?} hidden");
        println!("{name}: {}", st.summary());
        let (end, mid) = (limb[1], limb[0]);
        for (k, state, measured, _, _, _) in &st.log[from as usize..to as usize] {
            assert_eq!(*state, TrackingState::Tracking, "{name}: frame {k}");
            assert!(
                !measured[end],
                "{name}: frame {k}: measured while hidden; {}",
                st.first_wrong_frames(8)
            );
        }
        let back = st.log[to as usize..]
            .iter()
            .position(|(_, _, m, e, _, _)| m[end] && m[mid] && e[end] < 0.03 && e[mid] < 0.03)
            .expect("the limb is tracked again");
        println!("{name}: labelled again {back} frames after reappearing");
        println!("{name}, hidden joints: {}", st.hidden_by_joint());
        // While hidden the limb is placed by the body: where it moves with
        // the torso (an arm in the spin, a leg in the turn) it stays on its
        // joints (measured: median 1.5 and 5.7 mm; reported where last
        // measured, before, 798 and 159 mm); a waving arm or a walking
        // leg, which move on their own, nothing without a camera follows.
        if let Some(limit_mm) = match motion {
            "builtin:spin" => Some(5.0),
            "builtin:turn" => Some(15.0),
            _ => None,
        } {
            assert!(
                st.hidden_mm(0.5) <= limit_mm,
                "{name}: hidden joints' median error {:.1} mm (limit {limit_mm} mm): {}",
                st.hidden_mm(0.5),
                st.hidden_by_joint()
            );
        }
        assert!(
            back <= 3,
            "{name}: labelled again {back} frames after reappearing"
        );
        assert!(
            st.right_fraction() >= 0.999 && st.swaps == 0,
            "{name}: {}; {}",
            st.summary(),
            st.first_wrong_frames(6)
        );
    }
}

#[test]
fn reacquires_after_losing_the_torso_without_a_t_pose() {
    // Hide everything for 20 frames in the middle of the walk: tracking is
    // lost, then re-acquired from the walking pose.
    let mut s = Scenario::new("builtin:walk");
    s.hide = Some(((0..13).collect(), 300, 320));
    s.frames = Some(500);
    let st = run(&s);
    println!("torso lost: {}", st.summary());
    assert!(
        st.log[300..330].iter().any(|l| l.1 == TrackingState::Lost),
        "tracking should fail"
    );
    let back = st.log[320..]
        .iter()
        .position(|l| l.1 == TrackingState::Tracking)
        .expect("re-acquired");
    assert!(back <= 5, "re-acquired {back} frames after reappearing");
    assert!(
        st.log[320 + back..]
            .iter()
            .all(|l| l.1 == TrackingState::Tracking)
    );
    assert!(
        st.right_fraction() >= 0.999 && st.swaps == 0,
        "{}",
        st.summary()
    );
}

/// Whether every ray of `p` belongs to another of `points`: a chance
/// meeting of rays that other points already explain.
fn explained(p: &mintersect::Point, points: &[mintersect::Point]) -> bool {
    p.rays
        .iter()
        .all(|r| points.iter().any(|q| q != p && q.rays.contains(r)))
}

use mimikry_reconstruction::intersect as mintersect;

#[test]
fn labels_stay_right_when_one_camera_of_six_dies() {
    // One camera of ring6 sees nothing (a spotter killed) from frame 200 on,
    // or for the walk also from frame 100, as the actor starts walking: a
    // 120 degree hole in the ring, the legs often seen by two cameras only.
    // Every camera in turn; the walk centred in the studio and from the
    // default placement (its circle partly outside the cylinder, scored
    // inside), the other built-in motions and the CMU clip. Measured worst:
    // 99.58 % of frames with all labels right (single frames where a foot
    // seen by two cameras takes a chance meeting of rays), no swaps, every
    // frame in the cylinder tracked; asserted at 99.5 %.
    let mut cases: Vec<(&str, Option<Placement>, u64)> = Vec::new();
    for from in [100, 200] {
        cases.push(("builtin:walk", None, from));
        cases.push(("builtin:walk", Some(Placement::default()), from));
    }
    for m in ["builtin:wave", "builtin:squat", "builtin:turn", CMU_CLIP] {
        cases.push((m, None, 200));
    }
    for cam in 0..6 {
        for &(motion, place, from) in &cases {
            let mut s = Scenario::new(motion);
            if let Some(p) = place {
                s.place = p;
            }
            s.dead = Some((cam, from, u64::MAX));
            let st = run(&s);
            let name = format!(
                "camera {} dead from frame {from}, {motion} at {:?}",
                cam + 1,
                s.place
            );
            println!("{name}: {}", st.summary());
            assert!(
                st.right_fraction() >= 0.995 && st.swaps == 0,
                "{name}: {}; first wrong frames: {}",
                st.summary(),
                st.first_wrong_frames(12)
            );
            let matched = st.matched_at.unwrap_or(0);
            let gaps = st
                .log
                .iter()
                .filter(|l| l.0 > matched && l.4 && l.1 != TrackingState::Tracking)
                .count();
            assert_eq!(gaps, 0, "{name}: frames in the cylinder not tracked");
        }
    }
}

#[test]
fn production_finds_the_same_points_as_the_reference() {
    // Every 3rd frame of the built-in motions and the CMU clip, with 5 %
    // dropouts and ghosts, seen by ring6; the walk and the wave also by 12
    // and 16 cameras. The production's points are the reference's, except
    // that it need not report a point whose every ray belongs to other
    // points (the reference finds those by testing every pair).
    for (rig, motion, ghosts) in [
        ("builtin:ring6", "builtin:walk", 0),
        ("builtin:ring6", "builtin:squat", 2),
        ("builtin:ring6", "builtin:wave", 5),
        ("builtin:ring6", CMU_CLIP, 2),
        ("builtin:ring12", "builtin:walk", 2),
        ("builtin:ring16", "builtin:wave", 3),
    ] {
        let rig_name = rig;
        let rig = Rig::load(rig).unwrap();
        let mut s = Scenario::new(motion);
        s.rays.ghosts = ghosts;
        s.rays.dropout = 0.05;
        let m = Motion::load(
            motion,
            None,
            MotionOptions {
                place: s.place,
                ..MotionOptions::default()
            },
        )
        .unwrap();
        let (mut frames, mut points, mut twoway, mut left_out) = (0, 0, 0, 0);
        for k in (0..600).step_by(3) {
            let (rays, _, _) = frame_rays(&rig, &m, k, &s);
            let cfg = IntersectConfig::default();
            let a = intersect::intersect(&rays, &cfg, Method::Reference);
            let b = intersect::intersect(&rays, &cfg, Method::Production);
            let only = |x: &[mintersect::Point], y: &[mintersect::Point]| {
                x.iter()
                    .filter(|p| !y.contains(p))
                    .cloned()
                    .collect::<Vec<_>>()
            };
            let missing = only(&a.threeway, &b.threeway);
            let extra = only(&b.threeway, &a.threeway);
            let unexplained: Vec<_> = missing
                .iter()
                .filter(|p| !explained(p, &a.threeway))
                .collect();
            assert!(
                extra.is_empty() && unexplained.is_empty() && a.twoway == b.twoway,
                "{rig_name} {motion} frame {k}: threeway only in the reference {missing:?}, \
                 only in production {extra:?}; twoway only in the reference {:?}, only in \
                 production {:?}",
                only(&a.twoway, &b.twoway),
                only(&b.twoway, &a.twoway),
            );
            // (The CMU clip walks out of the studio and back.)
            frames += usize::from(!a.threeway.is_empty());
            points += a.threeway.len();
            twoway += a.twoway.len();
            left_out += missing.len();
        }
        assert!(
            frames >= 150,
            "{rig_name} {motion}: points in only {frames} frames"
        );
        println!(
            "{rig_name} {motion}: {frames} frames with points, {points} threeway and {twoway} twoway points; \
             left out by production: {left_out} made only of other points' rays"
        );
    }
}

#[test]
fn least_squares_beats_the_centroid() {
    // Measured on the walk: the thesis's centroid of pairwise midpoints
    // against the least-squares point of all rays.
    let rig = Rig::load("builtin:ring6").unwrap();
    let s = Scenario::new("builtin:walk");
    let m = Motion::load(
        s.motion,
        None,
        MotionOptions {
            place: s.place,
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let mut errs = [Vec::new(), Vec::new()];
    for k in (0..600).step_by(3) {
        let (rays, truth, _) = frame_rays(&rig, &m, k, &s);
        for (slot, estimate) in [
            (0, PointEstimate::Centroid),
            (1, PointEstimate::LeastSquares),
        ] {
            let cfg = IntersectConfig {
                estimate,
                ..IntersectConfig::default()
            };
            // Errors of the points that belong to a marker (false
            // intersections far from every marker are not a matter of
            // position estimation).
            for p in intersect::intersect(&rays, &cfg, Method::Production).threeway {
                let e = truth
                    .iter()
                    .map(|t| (t - p.position_m).norm())
                    .fold(f64::INFINITY, f64::min);
                if e < 0.02 {
                    errs[slot].push(e);
                }
            }
        }
    }
    let rms = |v: &Vec<f64>| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt() * 1e3;
    println!(
        "threeway point error: centroid rms {:.3} mm, least squares rms {:.3} mm",
        rms(&errs[0]),
        rms(&errs[1])
    );
    assert!(rms(&errs[1]) < rms(&errs[0]));
    assert!(rms(&errs[1]) < 0.8);
}

/// A room of four walls 4.4 m apart, a camera high in each corner with a
/// wide-angle lens (about 100 degrees across, strong barrel distortion, as
/// a Pi camera module 3 wide or a USB webcam's), looking at the middle.
fn corner_room() -> Rig {
    use mimikry_geometry::{CameraSpec, STUDIO_CENTRE_M};
    let c = [STUDIO_CENTRE_M[0] * 1e3, STUDIO_CENTRE_M[1] * 1e3];
    let specs = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
        .iter()
        .enumerate()
        .map(|(i, (sx, sy))| CameraSpec {
            name: format!("corner{}", i + 1),
            width: 1280,
            height: 720,
            fx: 540.0,
            fy: 540.0,
            cx: 640.0 + 3.0 * i as f64,
            cy: 360.0 - 2.0 * i as f64,
            distortion: [-0.28, 0.09, 0.0, 0.0, -0.012],
            position: [c[0] + sx * 2200.0, c[1] + sy * 2200.0, 2500.0],
            look_at: [c[0], c[1], 900.0],
            roll_deg: None,
        })
        .collect();
    Rig::from_specs("corner room", specs).unwrap()
}

#[test]
fn four_cameras_match_and_track() {
    // Four cameras see many markers with two only: matching takes twoway
    // points the T-pose's symmetry confirms (before, neither room ever
    // started tracking). Measured (deterministic): ring4 100 % on every
    // built-in motion, CMU 01_01 99.35 % (a foot on the other foot's point
    // in 4 frames, 1 swap); the corner room 100 % on the built-in motions
    // but the squat (99.86 %, a ghost for a foot in one frame), CMU 01_01
    // 99.51 %, RMS 1.7 to 1.8 mm (wide lenses, 3.1 m from the actor).
    // Asserted: matched in the T-pose, 99.5 % (no swap) on the built-in
    // motions, 99 % (at most 2 swaps) on CMU 01_01.
    for (room, rig) in [
        ("ring4", Rig::load("builtin:ring4").unwrap()),
        ("corner room", corner_room()),
    ] {
        for motion in [
            "builtin:tpose",
            "builtin:walk",
            "builtin:wave",
            "builtin:squat",
            "builtin:turn",
            CMU_CLIP,
        ] {
            let mut s = Scenario::new(motion);
            s.rig = rig.clone();
            let st = run(&s);
            let name = format!("{room} {motion}");
            println!("{name}: {}", st.summary());
            assert!(
                st.matched_at.is_some_and(|k| k < 90),
                "{name}: not matched in the T-pose: {}; {:?}",
                st.summary(),
                st.match_failures
            );
            assert!(
                st.tracked as f64
                    >= 0.95 * (st.frames - st.matched_at.unwrap_or(0).min(st.frames)) as f64,
                "{name}: lost tracking: {}",
                st.summary()
            );
            let (least, swaps) = if motion == CMU_CLIP {
                (0.99, 2)
            } else {
                (0.995, 0)
            };
            assert!(
                st.right_fraction() >= least && st.swaps <= swaps,
                "{name}: labels right in {:.4} of tracked frames, {} swaps; first wrong frames: {}",
                st.right_fraction(),
                st.swaps,
                st.first_wrong_frames(8)
            );
            // The 99th percentile, which a single mislabelled frame leaves
            // alone: measured ring4 1.36 to 1.47 mm, the corner room 3.99
            // to 4.63 mm (RMS 1.74 to 1.82 where every label is right).
            let p99 = if room == "ring4" { 2.2 } else { 7.0 };
            assert!(
                st.percentile_mm(0.99) <= p99,
                "{name}: p99 {:.3} mm",
                st.percentile_mm(0.99)
            );
            assert!(
                st.measured_share() >= MEASURED_SHARE,
                "{name}: {:.4} of the joints seen twice measured",
                st.measured_share()
            );
        }
    }
}

/// Procedural motions written to break naive trackers (`mimikry-sim`'s
/// body.rs): front kicks (the foot at up to 7 m/s), jumps of 35 cm, a spin
/// of one turn a second (hands at 5 m/s), deep crouches (pelvis 55 cm
/// down), arms crossing in front of the chest, a hand behind the back.
const HARD_MOTIONS: [&str; 6] = [
    "builtin:kick",
    "builtin:jump",
    "builtin:spin",
    "builtin:crouch",
    "builtin:cross",
    "builtin:behind",
];

#[test]
fn hard_motions_at_100_and_60_hz() {
    // Measured (deterministic): 100 % right, no swap, every frame tracked,
    // RMS 0.52 to 0.67 mm, max <= 6.4 mm, at both rates; the nearest
    // neighbour beside it the same here; with 5 % dropouts and 2 ghosts
    // per camera also 100 % and no swap. Asserted: the numbers
    // (assert_accuracy, coverage 99 %; with dropouts and ghosts 99.5 %, no
    // swap), except the crossing arms' p99 (2.36 mm at 100 Hz, 2.55 at
    // 60 Hz: hands within centimetres of each other), asserted at 3 mm.
    // These motions do not break the tracker; the real boxing clip does
    // (boxing_clip_at_100_and_60_hz).
    for motion in HARD_MOTIONS {
        for fps in [100.0, 60.0] {
            let mut s = Scenario::new(motion);
            s.fps = fps;
            let mut nearest = s.clone();
            nearest.config.tracking.labeller = LabellerKind::Nearest;
            let reference = run(&nearest);
            println!(
                "{motion} at {fps} Hz (nearest neighbour, reference): {}",
                reference.summary()
            );
            let mut ghosts = s.clone();
            ghosts.rays.dropout = 0.05;
            ghosts.rays.ghosts = 2;
            ghosts.rays.seed = 11;
            let with_ghosts = run(&ghosts);
            println!(
                "{motion} at {fps} Hz with dropouts and ghosts: {}",
                with_ghosts.summary()
            );
            let name = format!("{motion} at {fps} Hz");
            assert!(
                with_ghosts.right_fraction() >= 0.995 && with_ghosts.swaps == 0,
                "{name} with dropouts and ghosts: {}",
                with_ghosts.summary()
            );
            let st = run(&s);
            if motion == "builtin:cross" {
                println!("{name}: {}", st.summary());
                assert!(st.percentile_mm(0.99) <= 3.0, "{name}: {}", st.summary());
                assert!(
                    st.right_fraction() >= 0.999 && st.swaps == 0,
                    "{name}: {}",
                    st.summary()
                );
            } else {
                assert_accuracy(&name, &st);
            }
            assert!(
                st.tracked as f64 >= 0.99 * st.frames as f64,
                "{name}: coverage: {}",
                st.summary()
            );
        }
    }
}

#[test]
fn matching_says_which_markers_it_misses() {
    // The left hand hidden from every camera: the matcher cannot start and
    // says how many markers three cameras see.
    let mut s = Scenario::new("builtin:tpose");
    s.hide = Some((vec![Joint::LeftHand.index()], 0, 1000));
    s.frames = Some(20);
    let st = run(&s);
    assert_eq!(st.matched_at, None, "{}", st.summary());
    assert!(
        st.match_failures
            .first()
            .is_some_and(|f| f.contains("only 12 of the 13 markers are seen by three cameras")),
        "{:?}",
        st.match_failures
    );
}

#[test]
fn resuming_anywhere_in_the_walk_labels_every_frame_right() {
    // A restart can come at any instant: resumed from every sixth frame of
    // the walk, at the studio's centre and on its circle, 200 frames each,
    // every tracked frame (inside the cylinder or not) with every measured
    // joint within 3 cm of its own truth.
    for place in [Placement::default(), Scenario::new("builtin:walk").place] {
        let mut first = Scenario::new("builtin:walk");
        first.place = place;
        let saved = learned_skeleton(first);
        for from in (100..700).step_by(6) {
            let mut s = Scenario::new("builtin:walk");
            s.place = place;
            s.from_frame = from;
            s.frames = Some(from + 200);
            s.saved = Some(saved);
            let st = run(&s);
            let wrong: Vec<String> = st
                .log
                .iter()
                .filter(|l| l.1 == TrackingState::Tracking)
                .filter_map(|l| {
                    let bad: Vec<String> = (0..13)
                        .filter(|&j| l.2[j] && l.3[j] > 0.03)
                        .map(|j| format!("{j}:{:.0}", l.3[j] * 1e3))
                        .collect();
                    (!bad.is_empty()).then(|| format!("{} {bad:?}", l.0))
                })
                .collect();
            assert!(
                st.matched_at.is_some_and(|k| k <= from + 30) && wrong.is_empty(),
                "{place:?}, resumed at {from}: first tracked {:?}, wrong frames {wrong:?}",
                st.matched_at
            );
        }
    }
}
