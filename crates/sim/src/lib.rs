//! The virtual studio.
//!
//! A [`Motion`] moves an actor with 13 markers (procedural motions, BVH clips
//! with a marker map, or joints CSV files); a [`mimikry_geometry::Rig`] of
//! cameras watches it. From them this crate makes what real spotters would:
//! ray recordings ([`rays`]), a wand wave and an L-frame ([`wand`]), grey
//! camera frames and floor-target images ([`render`]), each with its ground
//! truth; a camera knocked or drifting after its pose was taken ([`bump`]). Deterministic for a seed; no
//! clocks, sockets or threads.

#![forbid(unsafe_code)]

pub mod body;
pub mod bump;
pub mod bvh;
mod detect;
pub mod joints_csv;
pub mod lenses;
pub mod motion;
pub mod occlusion;
pub mod rays;
pub mod render;
pub mod score;
pub mod skin;
pub mod timing;
pub mod wand;

use nalgebra::Point3;

pub use motion::{Motion, MotionOptions, Placement};

/// The 13 markers of one frame in the world frame, metres: marker `i` is
/// joint `Joint::ALL[i]` (the wire's order); the studio numbers its markers
/// (detections, ghosts, occlusion) by that index. [`JointMap::from`] turns
/// them into a map by joint.
pub type Markers = [Point3<f64>; JOINT_COUNT];

pub use mimikry_body::{Joint, JointMap};
use mimikry_protocol::JOINT_COUNT;

/// Marker sphere radius (2 cm spheres), metres.
pub const MARKER_RADIUS_M: f64 = 0.01;

/// Errors of the virtual studio.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// An input file or option is wrong.
    #[error("{what}: {reason}")]
    Input {
        /// The file or option.
        what: String,
        /// What is wrong.
        reason: String,
    },
    /// A camera model error.
    #[error(transparent)]
    Geometry(#[from] mimikry_geometry::GeometryError),
    /// Writing a recording failed.
    #[error(transparent)]
    Recording(#[from] mimikry_recording::RecordingError),
    /// Writing an output file failed.
    #[error("{path}: {reason}")]
    Output {
        /// The file.
        path: String,
        /// What failed.
        reason: String,
    },
}
