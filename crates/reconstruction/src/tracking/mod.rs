//! Model tracking (thesis chapter 5.3.4) and re-acquisition from any pose.
//!
//! Two trackers share the learned skeleton and the whole-pose checks:
//! - [`predictive`] (the default): every joint's motion followed by a
//!   Kalman filter ([`kalman`]), each frame's labels chosen as a whole by
//!   one assignment over all joints and candidate points ([`assign`]),
//!   scored by the distance from each prediction in its own uncertainty and
//!   by the learned segment lengths, "not seen" an allowed answer.
//! - [`nearest`]: the thesis's nearest neighbour with fixed limits, the
//!   reference it is measured against.
//!
//! Both learn the segment lengths at matching time and follow slow
//! changes; a pose that stops making sense counts as lost; [`reacquire`]
//! then assigns all joints from the current points by the learned skeleton,
//! so no new T-pose is needed.

pub mod assign;
mod bookkeeping;
pub mod consistency;
pub mod kalman;
pub mod nearest;
mod pose;
pub mod predictive;
pub mod torso;

use nalgebra::Point3;

use crate::intersect::{Intersections, Point};
use crate::labelling::kind::LabellerKind;
use mimikry_body::{Joint, JointMap, SegmentLengths};
pub use nearest::NearestTracker;
pub use pose::{implausibility, plausible, reacquire};
pub use predictive::PredictiveTracker;

/// Tracking thresholds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// The labeller (`method` in older configs).
    #[serde(alias = "method")]
    pub labeller: LabellerKind,
    /// Nearest neighbour: largest move of a torso joint (head, chest, hip,
    /// shoulders) per frame beyond the prediction, metres (thesis: about 10 cm).
    pub max_step_torso_m: f64,
    /// Nearest neighbour: largest move of a limb joint (elbows, hands,
    /// knees, feet) per frame beyond the prediction, metres.
    pub max_step_limb_m: f64,
    /// Tolerance on the learned segment lengths, metres (thesis: 5 cm).
    pub segment_tolerance_m: f64,
    /// Nearest neighbour: twoway candidates must lie this close to the
    /// prediction, metres.
    pub twoway_gate_m: f64,
    /// Tracking fails when fewer than two of the five torso joints (head,
    /// chest, hip, shoulders), or fewer than 7 joints in all, have a
    /// candidate for this many frames.
    pub lost_after_frames: u32,
    /// Predictive: standard deviation of a torso joint's acceleration,
    /// metres per second squared.
    pub torso_accel_sigma_m_per_s2: f64,
    /// Predictive: standard deviation of an elbow's or knee's acceleration,
    /// metres per second squared.
    pub limb_accel_sigma_m_per_s2: f64,
    /// Predictive: standard deviation of a hand's or foot's acceleration,
    /// metres per second squared (a boxer's punch stops at several hundred).
    pub end_accel_sigma_m_per_s2: f64,
    /// Predictive: a candidate is considered for a joint while it lies
    /// within this many standard deviations of the prediction, or within
    /// `min_gate_m`.
    pub gate_sigmas: f64,
    /// Predictive: the smallest gate, metres.
    pub min_gate_m: f64,
}

impl Default for TrackConfig {
    /// The predictive tracker; 5 cm segments, lost after 10 frames without
    /// a torso; for the nearest neighbour 10 cm torso, 20 cm limbs, 4 cm
    /// for twoway points.
    fn default() -> Self {
        TrackConfig {
            labeller: LabellerKind::Predictive,
            max_step_torso_m: 0.10,
            max_step_limb_m: 0.20,
            segment_tolerance_m: 0.05,
            twoway_gate_m: 0.04,
            lost_after_frames: 10,
            torso_accel_sigma_m_per_s2: 20.0,
            limb_accel_sigma_m_per_s2: 50.0,
            end_accel_sigma_m_per_s2: 100.0,
            gate_sigmas: 5.0,
            min_gate_m: 0.05,
        }
    }
}

/// One frame's tracking result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackStep {
    /// Positions, metres: measured this frame, or for a joint not measured
    /// where the tracker puts it (the predictive tracker: from the body
    /// around it; the nearest neighbour: last known).
    pub positions: JointMap<Point3<f64>>,
    /// Measured this frame.
    pub measured: JointMap<bool>,
    /// The torso has been missing too long: tracking failed.
    pub lost: bool,
}

/// Enough of the actor seen to hold the labels on: at least two torso
/// joints and at least 7 of the 13.
pub(crate) fn enough_seen(measured: &JointMap<bool>) -> bool {
    let torso_seen = Joint::TORSO.iter().filter(|&&j| measured[j]).count();
    torso_seen >= 2 && measured.count() >= 7
}

/// A tracker of either method.
#[derive(Debug, Clone)]
#[expect(
    clippy::large_enum_variant,
    reason = "one tracker per processor, made once per take: its size costs nothing"
)]
pub enum Tracker {
    /// Kalman prediction and one assignment per frame.
    Predictive(PredictiveTracker),
    /// The thesis's nearest neighbour.
    Nearest(NearestTracker),
}

impl Tracker {
    /// Starts tracking from a matched (or re-acquired) pose; frames come
    /// `frame_period_s` apart.
    pub fn new(
        config: TrackConfig,
        skeleton: SegmentLengths,
        pose: JointMap<Point3<f64>>,
        frame_period_s: f64,
    ) -> Tracker {
        match config.labeller {
            LabellerKind::Predictive => Tracker::Predictive(PredictiveTracker::new(
                config,
                skeleton,
                pose,
                frame_period_s,
            )),
            LabellerKind::Nearest => Tracker::Nearest(NearestTracker::new(config, skeleton, pose)),
        }
    }

    /// The learned skeleton.
    pub fn skeleton(&self) -> &SegmentLengths {
        match self {
            Tracker::Predictive(t) => t.skeleton(),
            Tracker::Nearest(t) => t.skeleton(),
        }
    }

    /// Continues after re-acquisition, keeping the learned skeleton.
    pub fn resume(&mut self, pose: JointMap<Option<Point3<f64>>>) {
        match self {
            Tracker::Predictive(t) => t.resume(pose),
            Tracker::Nearest(t) => t.resume(pose),
        }
    }

    /// Last known positions.
    pub fn positions(&self) -> &JointMap<Point3<f64>> {
        match self {
            Tracker::Predictive(t) => t.positions(),
            Tracker::Nearest(t) => t.positions(),
        }
    }

    /// Whether the last step's labels agree with `pose` (every joint within
    /// 3 cm of it).
    pub fn agrees_with_pose(&self, pose: &JointMap<Option<Point3<f64>>>) -> bool {
        let positions = self.positions();
        Joint::ALL
            .into_iter()
            .all(|j| pose[j].is_none_or(|p| (p - positions[j]).norm() < 0.03))
    }

    /// Tracks one frame of intersections.
    pub fn step(&mut self, intersections: &Intersections) -> TrackStep {
        match self {
            Tracker::Predictive(t) => t.step(&intersections.threeway, &intersections.twoway),
            Tracker::Nearest(t) => {
                let positions = |points: &[Point]| -> Vec<Point3<f64>> {
                    points.iter().map(|p| p.position_m).collect()
                };
                t.step(
                    &positions(&intersections.threeway),
                    &positions(&intersections.twoway),
                )
            }
        }
    }
}
