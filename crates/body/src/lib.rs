//! The body, as a pure library: the 13 joints as a type ([`Joint`]) and a
//! value per joint ([`JointMap`]), the body's tree and the segments whose
//! lengths are learned ([`tree`]), the lengths themselves
//! ([`SegmentLengths`]), and the skeleton solved from the joints with its
//! forward kinematics ([`skeleton`]). Reconstruction, export, the virtual
//! studio and the mimic all take the body from here, so the tree is written
//! once.

#![forbid(unsafe_code)]

mod joint;
pub mod lengths;
pub mod skeleton;
pub mod tree;

pub use joint::{Joint, JointMap, Side};
pub use lengths::SegmentLengths;
pub use skeleton::{Observed, Partial, Pose, Skeleton, Solved};
pub use tree::{POST_ORDER, SEGMENT_COUNT, SEGMENTS, Segment};

/// Why a body cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BodyError {
    /// The rest pose has a segment of no length.
    #[error("segment {parent} -> {child} has no length in the rest pose")]
    DegenerateRest {
        /// The parent node.
        parent: &'static str,
        /// The child joint.
        child: &'static str,
    },
}
