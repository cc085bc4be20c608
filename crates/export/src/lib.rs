//! Captures into the user's tools, as a pure library (text and bytes out,
//! no files or sockets): [`c3d`] writes the labelled points as C3D; [`bvh`]
//! writes a BVH motion of the body's skeleton ([`mimikry_body::skeleton`])
//! solved from the 13 joints; [`vmc`] makes the VMC protocol's OSC packets.

#![forbid(unsafe_code)]

pub mod bvh;
pub mod c3d;
pub mod vmc;

use mimikry_body::BodyError;

/// Why a take cannot be exported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// No frame has all 13 joints known.
    #[error("no frame has all 13 joints known: nothing to export")]
    NoCompleteFrame,
    /// A C3D file holds 1..=65535 frames.
    #[error("{frames} frames: a C3D file holds 1 to 65535")]
    FrameCount {
        /// Frames given.
        frames: usize,
    },
    /// The frame rate is not a positive number.
    #[error("frame rate {fps} is not a positive number of frames per second")]
    FrameRate {
        /// What was given.
        fps: f64,
    },
    /// The skeleton cannot be made (the rest pose has a segment of no
    /// length).
    #[error(transparent)]
    Body(#[from] BodyError),
}
