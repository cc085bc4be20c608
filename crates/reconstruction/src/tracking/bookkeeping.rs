//! What both point trackers keep besides their motion models, in one
//! place: each joint's last measured position and how many frames it has
//! been unseen, the frames without enough of the torso and the implausible
//! frames in a row that make tracking lost, and the learned segment lengths
//! followed while the pose is plausible.

use mimikry_body::{Joint, JointMap, SEGMENTS, SegmentLengths};
use nalgebra::Point3;

use super::enough_seen;

/// How far each learned length moves towards the measured one per
/// plausible frame in which both its ends are measured (markers sit on
/// skin and move a little against the bones).
const LENGTH_FOLLOW_RATE: f64 = 0.02;

/// Implausible frames in a row after which tracking is lost.
const MAX_IMPLAUSIBLE_FRAMES: u32 = 3;

/// The trackers' shared bookkeeping.
#[derive(Debug, Clone)]
pub(crate) struct Bookkeeping {
    /// Learned lengths.
    pub skeleton: SegmentLengths,
    /// Last measured positions.
    pub positions: JointMap<Point3<f64>>,
    /// Frames since each joint was last measured.
    pub missing: JointMap<u32>,
    torso_missing: u32,
    implausible: u32,
}

impl Bookkeeping {
    /// From a matched (or re-acquired) whole pose.
    pub fn new(skeleton: SegmentLengths, pose: JointMap<Point3<f64>>) -> Bookkeeping {
        Bookkeeping {
            skeleton,
            positions: pose,
            missing: JointMap::splat(0),
            torso_missing: 0,
            implausible: 0,
        }
    }

    /// After re-acquisition: the joints of `pose` measured, the others at
    /// least one frame unseen, the loss counts started again.
    pub fn resume(&mut self, pose: &JointMap<Option<Point3<f64>>>) {
        for (j, known) in pose.iter() {
            if let Some(p) = *known {
                self.positions[j] = p;
                self.missing[j] = 0;
            } else {
                self.missing[j] = self.missing[j].max(1);
            }
        }
        self.torso_missing = 0;
        self.implausible = 0;
    }

    /// One joint measured at `p` this frame.
    pub fn seen(&mut self, j: Joint, p: Point3<f64>) {
        self.positions[j] = p;
        self.missing[j] = 0;
    }

    /// The end of a frame whose labels measured `measured` and whose pose
    /// was `plausible`: the loss counts, and the lengths followed while
    /// plausible.
    pub fn end_frame(&mut self, measured: &JointMap<bool>, plausible: bool) {
        if enough_seen(measured) {
            self.torso_missing = 0;
        } else {
            self.torso_missing += 1;
        }
        if plausible {
            self.implausible = 0;
            for (k, s) in SEGMENTS.iter().enumerate() {
                if measured[s.a] && measured[s.b] {
                    let d = (self.positions[s.a] - self.positions[s.b]).norm();
                    self.skeleton.lengths[k] += LENGTH_FOLLOW_RATE * (d - self.skeleton.lengths[k]);
                }
            }
        } else {
            self.implausible += 1;
        }
    }

    /// Tracking failed: the torso unseen for more than `lost_after_frames`
    /// frames, or the pose implausible for more than three in a row.
    pub fn lost(&self, lost_after_frames: u32) -> bool {
        self.torso_missing > lost_after_frames || self.implausible > MAX_IMPLAUSIBLE_FRAMES
    }
}
