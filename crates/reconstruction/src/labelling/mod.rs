//! Labelling: which point is which joint, frame by frame.
//!
//! A [`Labeller`] takes one frame's points (threeway and twoway, each with
//! the rays it was made of) and the frame's instant, and says where each of
//! the 13 joints is, whether it was measured this frame or only carried on
//! (placed by the body around it, or last known), and the state (Idle,
//! Matching, Tracking, Lost). The [`Processor`](crate::Processor) intersects the rays and hands
//! the points to the labeller chosen by [`LabellerKind`]:
//! - [`LabellerKind::Predictive`] (the default) and [`LabellerKind::Nearest`]
//!   (the thesis's nearest neighbour, the reference): both in
//!   [`TrackingLabeller`], the thesis's state machine around a point
//!   tracker with the segment lengths learned from the T-pose.

pub(crate) mod kind;
mod tracking;

use mimikry_body::{JointMap, SegmentLengths};
use mimikry_protocol::TrackingState;
use nalgebra::Point3;

use crate::intersect::Intersections;
use crate::matching::{MatchConfig, MatchFailure};
use crate::tracking::TrackConfig;
pub use kind::LabellerKind;
pub use tracking::TrackingLabeller;

/// What a labeller is told: the matching and tracking thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelConfig {
    /// Model matching from the T-pose.
    pub matching: MatchConfig,
    /// Tracking, including which labeller.
    pub tracking: TrackConfig,
}

/// One frame as a labeller sees it.
#[derive(Debug, Clone, Copy)]
pub struct LabelFrame<'a> {
    /// The beholder's frame number.
    pub frame: u64,
    /// The instant the frame describes, seconds (any origin, increasing).
    /// Today's trackers step at their fixed frame period and do not read it.
    pub time_s: f64,
    /// The frame's points, each with its rays.
    pub intersections: &'a Intersections,
}

/// One joint as labelled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelledJoint {
    /// Where it is, metres, world frame: measured this frame, or carried on
    /// (placed by the body around it, or last known); `None` while it is
    /// unknown.
    pub position_m: Option<Point3<f64>>,
    /// Measured this frame (else carried on).
    pub measured: bool,
}

/// One frame's labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Labels {
    /// The 13 joints.
    pub joints: JointMap<LabelledJoint>,
    /// The state after this frame.
    pub state: TrackingState,
    /// Why matching failed this frame, while matching.
    pub match_failure: Option<MatchFailure>,
}

/// Labels each frame's points as the 13 joints.
pub trait Labeller: std::fmt::Debug + Send {
    /// Labels one frame.
    fn label(&mut self, frame: &LabelFrame<'_>) -> Labels;

    /// The current state.
    fn state(&self) -> TrackingState;

    /// The mimic's "match model": look for the T-pose (forgets the
    /// skeleton).
    fn start_matching(&mut self);

    /// Resumes with a skeleton learned before (saved by an earlier run, the
    /// actor anywhere in any pose), without a T-pose.
    fn resume_with_skeleton(&mut self, skeleton: SegmentLengths);

    /// Back to Idle (e.g. a spotter lost its calibration).
    fn set_idle(&mut self);

    /// The learned skeleton, once matched.
    fn skeleton(&self) -> Option<&SegmentLengths>;

    /// How many skeletons were learned from a T-pose so far: a new one is
    /// another actor's, or the same actor matched again.
    fn skeletons_learned(&self) -> u64;
}

/// The labeller `config` names; frames come `frame_period_s` apart.
pub fn labeller(config: LabelConfig, frame_period_s: f64) -> Box<dyn Labeller> {
    match config.tracking.labeller {
        LabellerKind::Predictive | LabellerKind::Nearest => {
            Box::new(TrackingLabeller::new(config, frame_period_s))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_go_both_ways_and_a_wrong_one_says_the_right_ones() {
        for (kind, name) in LabellerKind::ALL {
            assert_eq!(kind.name(), name);
            assert_eq!(name.parse::<LabellerKind>(), Ok(kind));
        }
        let e = "skeletal".parse::<LabellerKind>().unwrap_err();
        assert!(
            e.contains("skeletal") && e.contains("predictive, nearest"),
            "{e}"
        );
    }
}
