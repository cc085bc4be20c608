//! The message the beholder's Status carries for the user, and matching's
//! part in it.

use mimikry_protocol::TrackingState;
use mimikry_reconstruction::FrameOutput;

use super::Core;

/// The message the Status carries for the user.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Notice {
    /// Matching waits for the actor.
    MatchPrompt,
    /// Matching says what it misses ("no pair of knees").
    Matching(String),
    /// Re-acquiring the actor with the skeleton an earlier run saved.
    Resuming,
    /// Tracking waits for every spotter's pose.
    WaitingForCalibration,
    /// A recording started, ended badly or could not start.
    Recording(String),
    /// The skeleton's file could not be read or written.
    Skeleton(String),
    /// A camera moved, was re-solved or could not be (continuous
    /// calibration).
    Camera(String),
}

impl Notice {
    /// The text in the Status.
    pub fn text(&self) -> String {
        match self {
            Notice::MatchPrompt => "stand in a T-pose facing any direction".into(),
            Notice::Matching(what) => format!("matching: {what}"),
            Notice::Resuming => {
                "looking for the actor of the saved skeleton (a T-pose matches anew)".into()
            }
            Notice::WaitingForCalibration => "waiting for every spotter to be calibrated".into(),
            Notice::Recording(text) | Notice::Skeleton(text) | Notice::Camera(text) => text.clone(),
        }
    }

    /// Whether matching wrote it (and may replace or clear it).
    pub(super) fn is_matching(&self) -> bool {
        matches!(
            self,
            Notice::MatchPrompt | Notice::Matching(_) | Notice::Resuming
        )
    }
}

impl Core {
    /// While the actor stands for matching, the notice says what the
    /// matcher misses; once matched, it is cleared. Another notice (a
    /// recording under way, say) is not overwritten.
    pub(super) fn matching_notice(&mut self, output: &FrameOutput) {
        let ours = self.notice.as_ref().is_some_and(Notice::is_matching);
        if let Some(f) = output.match_failure {
            if self.notice.is_none() || ours {
                self.notice = Some(Notice::Matching(f.explain()));
            }
        } else if output.state == TrackingState::Tracking && ours {
            self.notice = None;
        }
    }
}
