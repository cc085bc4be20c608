//! What several system tests share (a module of each, not a test of its own).

use mimikry_sim::{Motion, MotionOptions};

/// The take of the `Studio`'s spotters: the walk at the trigger rate
/// `rate_hz` after 3 s of T-pose (as `Studio` writes their config).
pub fn walk(rate_hz: f64) -> Motion {
    Motion::load(
        "builtin:walk",
        None,
        MotionOptions {
            fps: rate_hz,
            tpose_frames: (rate_hz * 3.0) as u32,
            ..MotionOptions::default()
        },
    )
    .expect("the walk")
}
