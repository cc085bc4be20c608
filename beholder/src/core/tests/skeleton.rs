//! The skeleton learned at a match is handed to the shell to save at once
//! (and again as the trackers adapt it, at most every 10 s); a core resumed
//! with it tracks the actor from any pose, no T-pose.

use mimikry_geometry::Rig;
use mimikry_protocol::Ray;
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for};
use mimikry_sim::{Motion, MotionOptions};

use super::*;

/// Frames `frames` of `motion` seen by ring6's six spotters (60 Hz), fed
/// to `c` as trigger numbers from `first_trigger` on; every effect, and the
/// state after each frame.
fn run(
    c: &mut Core,
    motion: &Motion,
    frames: std::ops::Range<u64>,
    first_trigger: u64,
) -> (Vec<Effect>, Vec<TrackingState>) {
    let rig = Rig::load("builtin:ring6").unwrap();
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    let mut effects = Vec::new();
    let mut states = Vec::new();
    for (n, k) in frames.enumerate() {
        let frame = first_trigger + n as u64;
        let at = Duration::from_nanos(frame * 16_666_667);
        c.trigger_sent(frame, at, 1, vec![], &mut effects);
        let markers = motion.markers_at_frame(k);
        let body = Body::from_markers(&markers);
        for (i, cam) in rig.cameras().iter().enumerate() {
            let id = i as u16 + 1;
            let mut rng = rng_for(3, k + 1, i);
            let mut env = rays(id, 1, frame);
            if let Message::Rays(r) = &mut env.message {
                r.rays = detect(cam, &markers, &body, &options, &mut rng)
                    .unwrap()
                    .iter()
                    .map(|d| Ray {
                        origin_m: d.ray.origin_m.into(),
                        direction: d.ray.direction.into_inner().into(),
                        distorted_px: [d.distorted_px.x as f32, d.distorted_px.y as f32],
                        area_px: 9,
                        mean_intensity: 200.0,
                    })
                    .collect();
            }
            effects.extend(feed(c, env, b"r", at + MS));
        }
        effects.extend(poll(c, at + 2 * MS));
        states.push(c.tracking_state());
    }
    (effects, states)
}

fn calibrated_core(match_now: bool) -> Core {
    let mut c = Core::new(BeholderConfig::default(), EPOCH, match_now);
    for id in 1..=6 {
        feed(&mut c, hello(id, true), b"h", Duration::ZERO);
    }
    c
}

fn saved(effects: &[Effect]) -> Vec<mimikry_body::SegmentLengths> {
    effects
        .iter()
        .filter_map(|e| match e {
            Effect::SaveSkeleton(s) => Some(*s),
            _ => None,
        })
        .collect()
}

/// A core that matches `actor`'s T-pose, tracks them and saves the
/// skeleton it learned: the one skeleton saved.
fn learned_from_t_pose(actor: &Motion) -> mimikry_body::SegmentLengths {
    let mut first = calibrated_core(true);
    let (effects, states) = run(&mut first, actor, 0..40, 1);
    assert_eq!(states.last(), Some(&TrackingState::Tracking));
    let skeletons = saved(&effects);
    assert_eq!(skeletons.len(), 1, "saved once: {skeletons:?}");
    skeletons[0]
}

#[test]
fn a_learned_skeleton_is_saved_at_the_match_and_a_resumed_core_tracks_without_a_t_pose() {
    let walk = Motion::load("builtin:walk", None, MotionOptions::default()).unwrap();
    let skeleton = learned_from_t_pose(&walk);

    // Restarted mid-walk, far from the T-pose: re-acquired within a second
    // (the first frame where three cameras see every marker as the
    // skeleton has them), then tracked; the skeleton not saved again; the
    // notice said and cleared.
    let mut second = calibrated_core(true);
    second.resume_with_skeleton(skeleton, Duration::ZERO);
    assert_eq!(second.tracking_state(), TrackingState::Lost);
    assert_eq!(second.notice(), Some(&Notice::Resuming));
    let (effects, states) = run(&mut second, &walk, 400..460, 1);
    let first = states.iter().position(|s| *s == TrackingState::Tracking);
    assert!(first.is_some_and(|k| k < 40), "{states:?}");
    assert!(
        states[first.unwrap()..]
            .iter()
            .all(|s| *s == TrackingState::Tracking)
    );
    assert!(saved(&effects).is_empty());
    assert_eq!(second.notice(), None);

    // Asked to match again, it learns and saves the new skeleton.
    command(&mut second, 3, CommandAction::MatchModel, MS);
    let (effects, _) = run(&mut second, &walk, 0..40, 100);
    assert_eq!(saved(&effects).len(), 1);
}

#[test]
fn a_saved_skeleton_of_another_actor_is_never_tracked_and_their_t_pose_matches_anew() {
    let first_actor = Motion::load("builtin:walk", None, MotionOptions::default()).unwrap();
    let saved_first = learned_from_t_pose(&first_actor);

    // A restarted beholder holds the first actor's skeleton (1.75 m); a
    // shorter or a taller actor walks in (1.61, 1.66, 1.85 and 2.0 m):
    // never tracked with it (before, the two shorter ones were while
    // walking, at labels that fitted the skeleton, and the 1.85 m one from
    // their T-pose), the notice says what the beholder looks for and how to
    // match anew. Actors within 4 % of its height (1.70, 1.82 m) are taken
    // for its actor, their lengths then followed by the trackers.
    for scale in [0.92, 0.95, 1.06, 8.0 / 7.0] {
        let options = MotionOptions {
            scale,
            ..MotionOptions::default()
        };
        let second_actor = Motion::load("builtin:walk", None, options).unwrap();
        let mut second = calibrated_core(true);
        second.resume_with_skeleton(saved_first, Duration::ZERO);
        let (effects, states) = run(&mut second, &second_actor, 400..520, 1);
        assert!(
            states.iter().all(|s| *s == TrackingState::Lost),
            "scale {scale}: {} learned: {states:?}",
            saved(&effects).len()
        );
        assert!(saved(&effects).is_empty(), "scale {scale}");
        assert_eq!(second.notice(), Some(&Notice::Resuming), "scale {scale}");
        assert!(Notice::Resuming.text().contains("a T-pose matches anew"));

        // Their T-pose is matched and their own skeleton learned and saved.
        let (effects, states) = run(&mut second, &second_actor, 0..40, 200);
        assert_eq!(
            states.last(),
            Some(&TrackingState::Tracking),
            "scale {scale}"
        );
        let learned = saved(&effects);
        assert_eq!(learned.len(), 1, "scale {scale}: {learned:?}");
        let ratio: Vec<f64> = learned[0]
            .lengths
            .iter()
            .zip(saved_first.lengths)
            .map(|(b, a)| b / a)
            .collect();
        assert!(
            ratio.iter().all(|r| (r - scale).abs() < 0.03),
            "scale {scale}: the second actor's lengths over the first's: {ratio:?}"
        );
        assert_eq!(second.notice(), None, "scale {scale}");
    }
}
