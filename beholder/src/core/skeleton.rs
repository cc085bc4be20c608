//! The skeleton learned at a match: handed out to be saved (at once, and
//! again as the trackers adapt it), and resumed with after a restart.

use std::time::Duration;

use mimikry_body::SegmentLengths;

use super::{Core, Effect, Notice};

/// An adapted skeleton that moved by more than this (metres) ...
const ADAPTED_M: f64 = 0.002;
/// ... is saved again at most this often.
const RESAVE_EVERY: Duration = Duration::from_secs(10);

impl Core {
    /// Resumes with a skeleton an earlier run saved: the actor is
    /// re-acquired from any pose ([`mimikry_reconstruction::Processor::resume_with_skeleton`]).
    pub fn resume_with_skeleton(&mut self, skeleton: SegmentLengths, at: Duration) {
        self.processor.resume_with_skeleton(skeleton);
        self.skeleton_saved = Some((skeleton, at));
        self.notice = Some(Notice::Resuming);
    }

    /// The skeleton is handed out to be saved when one was learned from a
    /// T-pose (`matched`), and, as the trackers follow slow changes of it,
    /// when it moved by more than [`ADAPTED_M`] in a segment and the last
    /// save is [`RESAVE_EVERY`] old.
    pub(super) fn save_skeleton(&mut self, matched: bool, at: Duration, out: &mut Vec<Effect>) {
        let Some(&skeleton) = self.processor.skeleton() else {
            return;
        };
        let save = match self.skeleton_saved {
            None => true,
            Some((saved, saved_at)) => {
                let moved_m = saved
                    .lengths
                    .iter()
                    .zip(skeleton.lengths)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                matched || (moved_m > ADAPTED_M && at.saturating_sub(saved_at) >= RESAVE_EVERY)
            }
        };
        if save {
            self.skeleton_saved = Some((skeleton, at));
            out.push(Effect::SaveSkeleton(skeleton));
        }
    }
}
