//! Where the body puts the joints no camera measured this frame.
//!
//! The labels are chosen from the predictions ([`PredictiveTracker::step`]);
//! afterwards each hidden joint is placed from this frame's measured joints,
//! so what a client receives for it follows the body instead of staying
//! where the joint was last seen:
//! - a hidden torso joint where the rest of the torso puts it (the torso
//!   model, [`TorsoModel::place`](crate::tracking::torso::TorsoModel::place));
//! - a hidden limb joint carried by its parent (measured, or placed before
//!   it: the tree from the chest out) with the offset it last had from it
//!   in the torso's frame, turned as the torso has turned since (a spinning
//!   actor's hidden arm turns with the body, a crouching one's bends
//!   forward with it). The torso's frame is the shoulders' with a measured
//!   hip, else with a measured chest, else the shoulder line's turn about
//!   the vertical alone ([`FRAMES`]): a frame through a placed hip would
//!   turn with the hip's error and swing the legs by it;
//! - either then held to its learned segments to the measured joints around
//!   it ([`consistency::refine`]: an elbow between its shoulder and its
//!   hand, on the side its motion had it).
//!
//! The filters are not touched: the labels are the same without it.
//! Measured on the studio's takes (ring6, 0.2 px), the hidden joints'
//! median error against their reported last measured place before: the
//! spin with an arm hidden 2 s 798 -> 1.5 mm, the jump 50 -> 3 mm, the CMU
//! walk 103 -> 58 mm; `crates/reconstruction/tests/studio/` prints every
//! take's figures and holds them.

use mimikry_body::{Joint, JointMap, POST_ORDER, SEGMENTS};
use nalgebra::{Matrix3, Point3, Vector3};

use super::PredictiveTracker;
use crate::tracking::consistency::{self, SegmentTo};
use crate::tracking::torso;

/// A shoulder line shorter than this (seen from above) has no direction,
/// metres.
const MIN_SHOULDER_WIDTH_M: f64 = 0.02;

/// The frames a limb's offset is kept in, the first whose joints are
/// measured being used: the shoulders with the hip, the shoulders with the
/// chest (the torso's whole orientation: a hidden arm bends forward with
/// the body), and the shoulder line upright (its turn about the vertical
/// only; from placed shoulders too).
const FRAMES: usize = 3;

/// Each limb joint's offset from its tree parent in each of the [`FRAMES`]
/// when both were last measured, metres.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LimbOffsets {
    in_frame_m: JointMap<[Option<Vector3<f64>>; FRAMES]>,
}

impl LimbOffsets {
    /// Nothing learned yet (a limb then moves with its parent in the
    /// world frame).
    pub fn new() -> LimbOffsets {
        LimbOffsets {
            in_frame_m: JointMap::splat([None; FRAMES]),
        }
    }
}

/// The [`FRAMES`] this frame (world from frame), each where its joints are
/// measured (the upright one from placed shoulders as well).
fn torso_frames(
    at: &JointMap<Point3<f64>>,
    measured: &JointMap<bool>,
) -> [Option<Matrix3<f64>>; FRAMES] {
    let (l, r) = (Joint::LeftShoulder, Joint::RightShoulder);
    let shoulders = measured[l] && measured[r];
    let through = |third: Joint| {
        if !(shoulders && measured[third]) {
            return None;
        }
        let [e1, e2, e3] = torso::frame(&at[l], &at[r], &at[third])?;
        Some(Matrix3::from_columns(&[e1, e2, e3]))
    };
    let upright = || {
        let mut across = at[r] - at[l];
        across.z = 0.0;
        if across.norm() < MIN_SHOULDER_WIDTH_M {
            return None;
        }
        let e1 = across.normalize();
        let e3 = Vector3::z();
        Some(Matrix3::from_columns(&[e1, e3.cross(&e1), e3]))
    };
    [through(Joint::Hip), through(Joint::Chest), upright()]
}

impl PredictiveTracker {
    /// Every joint this frame: the `measured` ones where they were
    /// measured, the others where the body puts them; learns the limbs'
    /// offsets from the measured ones.
    pub(super) fn placed_by_body(&mut self, measured: &JointMap<bool>) -> JointMap<Point3<f64>> {
        let known: JointMap<Option<Point3<f64>>> =
            JointMap::from_fn(|j| measured[j].then_some(self.book.positions[j]));
        let mut at = JointMap::from_fn(|j| known[j].unwrap_or(self.filters[j].position_m));
        for j in Joint::TORSO {
            if !measured[j] {
                let prior = self
                    .torso
                    .place(j, &known)
                    .unwrap_or(self.filters[j].position_m);
                at[j] = self.held_to_segments(j, prior, measured);
            }
        }
        let frames = torso_frames(&at, measured);
        for j in POST_ORDER.iter().rev().copied() {
            let Some(parent) = j.parent().filter(|_| !j.is_torso()) else {
                continue;
            };
            if measured[j] {
                if measured[parent] {
                    let world = at[j] - at[parent];
                    for (kept, r) in self.limbs.in_frame_m[j].iter_mut().zip(&frames) {
                        if let Some(r) = r {
                            *kept = Some(r.transpose() * world);
                        }
                    }
                }
                continue;
            }
            let offset = self.limbs.in_frame_m[j]
                .iter()
                .zip(&frames)
                .find_map(|(local, r)| Some(r.as_ref()? * local.as_ref()?))
                .unwrap_or(self.offset_from_parent_m[j]);
            at[j] = self.held_to_segments(j, at[parent] + offset, measured);
        }
        at
    }

    /// `prior` for hidden joint `j` (as sure as its filter's prediction)
    /// moved to where its learned segments to its measured neighbours put
    /// it.
    fn held_to_segments(
        &self,
        j: Joint,
        prior: Point3<f64>,
        measured: &JointMap<bool>,
    ) -> Point3<f64> {
        let segments: Vec<SegmentTo> = SEGMENTS
            .iter()
            .zip(self.book.skeleton.lengths)
            .filter_map(|(s, len)| {
                let other = if s.a == j {
                    s.b
                } else if s.b == j {
                    s.a
                } else {
                    return None;
                };
                if !measured[other] {
                    return None;
                }
                let child = if s.a.parent() == Some(s.b) { s.a } else { s.b };
                let (sigma, _) = self.segment_spread(child, len, s.rigid);
                Some(SegmentTo {
                    at_m: self.book.positions[other],
                    length_m: len,
                    sigma_m: sigma,
                })
            })
            .collect();
        let prior_sigma = self.filters[j].innovation_var(0.0).sqrt();
        consistency::refine(prior, prior_sigma, &segments)
    }
}
