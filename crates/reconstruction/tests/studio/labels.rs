//! Accuracy and labels: the built-in, procedural and real motions, six and
//! four cameras.

use mimikry_body::Joint;
use mimikry_geometry::Rig;
use mimikry_reconstruction::LabellerKind;

use super::harness::*;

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
