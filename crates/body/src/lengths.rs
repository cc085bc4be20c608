//! The actor's segment lengths, learned from the matched T-pose.

use nalgebra::Point3;

use crate::tree::{SEGMENT_COUNT, SEGMENTS};
use crate::{Joint, JointMap};

/// The actor's learned segment lengths, metres, in the order of
/// [`SEGMENTS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentLengths {
    /// Lengths.
    pub lengths: [f64; SEGMENT_COUNT],
}

impl SegmentLengths {
    /// Measures the segments of a matched pose.
    pub fn from_pose(p: &JointMap<Point3<f64>>) -> SegmentLengths {
        SegmentLengths {
            lengths: SEGMENTS.map(|s| (p[s.a] - p[s.b]).norm()),
        }
    }

    /// The learned length between joints `a` and `b` and whether the
    /// segment is rigid, if it is a segment.
    pub fn length(&self, a: Joint, b: Joint) -> Option<(f64, bool)> {
        SEGMENTS
            .iter()
            .zip(self.lengths)
            .find(|(s, _)| s.joins(a, b))
            .map(|(s, l)| (l, s.rigid))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_are_found_either_way_round() {
        let pose = JointMap::from_fn(|j| Point3::new(j.index() as f64, 0.0, 0.0));
        let s = SegmentLengths::from_pose(&pose);
        assert_eq!(
            s.length(Joint::LeftElbow, Joint::LeftShoulder),
            Some((1.0, true))
        );
        assert_eq!(s.length(Joint::Hip, Joint::RightKnee), Some((9.0, false)));
        assert_eq!(s.length(Joint::Head, Joint::RightFoot), None);
    }
}
