//! Hidden limbs, lost and resumed tracking, a camera that dies.

use mimikry_body::{Joint, SegmentLengths as Skeleton};
use mimikry_protocol::TrackingState;
use mimikry_sim::Placement;

use super::harness::*;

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
