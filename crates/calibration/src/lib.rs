//! Wand calibration: every camera's pose solved together from a wand waved
//! through the volume.
//!
//! The spotters' 2D detections of a rigid wand (markers in a line at known,
//! asymmetric distances) go in, per camera and per sample; out come the
//! cameras' poses in the world frame and a [`Report`] with the figures
//! professionals grade a calibration by. The steps, one module each:
//!
//! 1. [`wand`]: the wand's markers found and ordered in one camera's blobs
//!    (undistorted with that camera's intrinsics); [`timed`]: free-running
//!    cameras' views brought to common instants by their rows' exposure
//!    times;
//! 2. [`initial`]: initial poses from the cameras' pairwise essential
//!    matrices, chained through the camera graph (the pair sharing most
//!    samples first), scaled by the wand's length; or the poses a caller
//!    already has (the floor target's);
//! 3. [`bundle`]: sparse bundle adjustment of every camera pose and every
//!    wand sample (Levenberg-Marquardt on the reduced camera system, Huber
//!    loss, outlier views rejected and the solve repeated);
//! 4. [`world`]: the world frame from an L-frame of three markers on the
//!    floor, or from the poses the floor target gave;
//! 5. [`report`]: per camera samples, image coverage and reprojection RMS;
//!    overall the mean ray error, the wand-length error and a grade.
//!
//! Beside it, [`continuous`]: while tracking, each camera's rays held
//! against the tracked markers, a knocked or drifting camera noticed and
//! its correction solved from them.
//!
//! Pure: no clocks, threads or files; the caller reads the recording and
//! writes the pose files.

#![forbid(unsafe_code)]

pub mod bundle;
pub mod continuous;
pub mod initial;
mod projection;
pub mod recorded;
pub mod report;
mod solve;
pub mod timed;
pub mod wand;
mod wand_pose;
pub mod world;

pub use report::{CameraReport, Grade, Report};
pub use solve::{Calibration, CameraInput, SolveOptions, WorldFrame, solve};
pub use timed::{TimedBlobs, aligned_samples};
pub use wand::{IdentifyOptions, Rejections, Wand, WandSample, WandView, samples_from_blobs};

/// Errors of the wand calibration.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CalibrationError {
    /// The wand's description is unusable.
    #[error("wand: {reason}")]
    Wand {
        /// What is wrong.
        reason: String,
    },
    /// A camera shares too few samples with the others to be placed.
    #[error(
        "camera {camera:?} shares at most {shared} wand samples with the cameras placed so far (needs {needed})"
    )]
    Unconnected {
        /// The camera's name.
        camera: String,
        /// The most samples it shares with a placed camera.
        shared: usize,
        /// How many are needed.
        needed: usize,
    },
    /// The relative pose of two cameras could not be found.
    #[error("cameras {a:?} and {b:?}: {reason}")]
    RelativePose {
        /// One camera's name.
        a: String,
        /// The other camera's name.
        b: String,
        /// Why.
        reason: String,
    },
    /// The bundle adjustment's linear system could not be solved.
    #[error("bundle adjustment: {reason}")]
    Solve {
        /// Why.
        reason: String,
    },
    /// The world frame could not be found.
    #[error("world frame: {reason}")]
    World {
        /// Why.
        reason: String,
    },
    /// An input refers to something that does not exist.
    #[error("input: {reason}")]
    Input {
        /// What is wrong.
        reason: String,
    },
}
