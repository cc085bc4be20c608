//! Mimikry's reconstruction and labelling, as a pure library: no sockets,
//! threads or clocks. Time and frames are arguments, so every step is
//! deterministic and testable against the virtual studio's truth.
//!
//! - [`assembly`]: frames assembled by frame number from the spotters' rays.
//! - [`intersect`]: threeway and twoway points (reference and production).
//! - [`matching`]: model matching from the T-pose.
//! - [`temporal`]: free-running cameras' rays brought to one instant.
//! - [`tracking`]: the point trackers, re-acquisition from any pose.
//! - [`labelling`]: the [`Labeller`]s, which say which point is which joint.
//! - [`Processor`]: a frame's rays intersected and handed to the labeller.

#![forbid(unsafe_code)]

pub mod alignment;
pub mod assembly;
pub mod clock;
pub mod intersect;
pub mod labelling;
pub mod matching;
pub mod temporal;
pub mod tracking;

use mimikry_body::SegmentLengths;
use mimikry_protocol::{JOINT_COUNT, JointSample, TrackingState};

pub use intersect::{IntersectConfig, Intersections, Method, Point, PointEstimate, RayObs};
pub use labelling::{LabelFrame, Labeller, LabellerKind, Labels};
pub use matching::{MatchConfig, MatchFailure, StartPose};
pub use tracking::{TrackConfig, Tracker};

/// Everything the processor can be told (the `[processing]` part of the
/// beholder's config).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessorConfig {
    /// Intersection thresholds.
    pub intersect: IntersectConfig,
    /// Model matching thresholds.
    pub matching: MatchConfig,
    /// Tracking thresholds.
    pub tracking: TrackConfig,
}

/// One frame's result.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOutput {
    /// The beholder frame number.
    pub frame: u64,
    /// State after this frame.
    pub state: TrackingState,
    /// The 13 joints.
    pub joints: [JointSample; JOINT_COUNT],
    /// The frame's intersections.
    pub intersections: Intersections,
    /// Why matching failed this frame, while matching.
    pub match_failure: Option<MatchFailure>,
}

/// A frame's rays intersected into points and labelled by the configured
/// [`Labeller`].
#[derive(Debug)]
pub struct Processor {
    config: ProcessorConfig,
    method: Method,
    labeller: Box<dyn Labeller>,
    frame_period_s: f64,
}

impl Processor {
    /// A processor in the Idle state, with the labeller `config` names.
    pub fn new(config: ProcessorConfig, method: Method) -> Processor {
        Processor::with_frame_period(config, method, 1.0 / 60.0)
    }

    /// Frames come at `rate_hz` (default 60 Hz): the trackers' motion
    /// models work in seconds. The labeller is made anew, in the Idle state.
    pub fn with_frame_rate_hz(self, rate_hz: f64) -> Processor {
        if rate_hz.is_finite() && rate_hz > 0.0 {
            Processor::with_frame_period(self.config, self.method, 1.0 / rate_hz)
        } else {
            self
        }
    }

    fn with_frame_period(
        config: ProcessorConfig,
        method: Method,
        frame_period_s: f64,
    ) -> Processor {
        let label = labelling::LabelConfig {
            matching: config.matching,
            tracking: config.tracking,
        };
        Processor {
            config,
            method,
            labeller: labelling::labeller(label, frame_period_s),
            frame_period_s,
        }
    }

    /// The current state.
    pub fn state(&self) -> TrackingState {
        self.labeller.state()
    }

    /// The mimic's "match model": look for the T-pose (forgets the skeleton).
    pub fn start_matching(&mut self) {
        self.labeller.start_matching();
    }

    /// Resumes with a skeleton learned before (saved by an earlier run, the
    /// actor anywhere in any pose): re-acquired without a T-pose
    /// ([`Labeller::resume_with_skeleton`]).
    pub fn resume_with_skeleton(&mut self, skeleton: SegmentLengths) {
        self.labeller.resume_with_skeleton(skeleton);
    }

    /// Back to Idle (e.g. a spotter lost its calibration).
    pub fn set_idle(&mut self) {
        self.labeller.set_idle();
    }

    /// The learned skeleton, once matched (the trackers follow its slow
    /// changes).
    pub fn skeleton(&self) -> Option<&SegmentLengths> {
        self.labeller.skeleton()
    }

    /// How many skeletons were learned from a T-pose so far: a new one is
    /// another actor's, or the same actor matched again.
    pub fn skeletons_learned(&self) -> u64 {
        self.labeller.skeletons_learned()
    }

    /// Processes one assembled frame; its instant is taken as the frame
    /// number times the frame period.
    pub fn process(&mut self, frame: u64, rays: &[RayObs]) -> FrameOutput {
        let time_s = frame as f64 * self.frame_period_s;
        self.process_at(frame, time_s, rays)
    }

    /// Processes one assembled frame that describes the instant `time_s`
    /// (seconds, any origin, increasing).
    pub fn process_at(&mut self, frame: u64, time_s: f64, rays: &[RayObs]) -> FrameOutput {
        let intersections = intersect::intersect(rays, &self.config.intersect, self.method);
        let labels = self.labeller.label(&LabelFrame {
            frame,
            time_s,
            intersections: &intersections,
        });
        let joints = labels
            .joints
            .map(|j| match j.position_m {
                Some(p) => JointSample {
                    position_m: [p.x, p.y, p.z],
                    measured: j.measured,
                    known: true,
                },
                None => JointSample {
                    position_m: [0.0; 3],
                    measured: false,
                    known: false,
                },
            })
            .into_array();
        FrameOutput {
            frame,
            state: labels.state,
            joints,
            intersections,
            match_failure: labels.match_failure,
        }
    }
}
