//! The thesis's tracking (chapter 5.3.4), kept as the reference the
//! predictive tracker is measured against.
//!
//! Nearest neighbour from a constant-velocity prediction, all joints at
//! once (nearest pairs first, so a joint unseen for a while cannot take a
//! point another joint explains better), each limb joint held to the
//! learned length of its segment +- 5 cm, threeway candidates first and
//! twoway as a fallback, the last known position when nothing fits; a
//! limb that reappears after being hidden is found again by its segment
//! length from its parent joint; a point one twin of a left/right pair took
//! while the other went without, but nearer the other's prediction, is left
//! unassigned rather than swapped, and the shoulders are checked against
//! the chest.

use nalgebra::{Point3, Vector3};

use super::bookkeeping::Bookkeeping;
use super::pose::{anatomical, plausible, uncross_shoulders};
use super::{TrackConfig, TrackStep};
use mimikry_body::{Joint, JointMap, SEGMENTS, SegmentLengths};

/// Tracking state of the 13 joints.
#[derive(Debug, Clone)]
pub struct NearestTracker {
    config: TrackConfig,
    book: Bookkeeping,
    velocity: JointMap<Vector3<f64>>,
}

impl NearestTracker {
    /// Starts tracking from a matched (or re-acquired) pose.
    pub fn new(
        config: TrackConfig,
        skeleton: SegmentLengths,
        pose: JointMap<Point3<f64>>,
    ) -> NearestTracker {
        NearestTracker {
            config,
            book: Bookkeeping::new(skeleton, pose),
            velocity: JointMap::splat(Vector3::zeros()),
        }
    }

    /// Continues after re-acquisition, keeping the learned skeleton.
    pub fn resume(&mut self, pose: JointMap<Option<Point3<f64>>>) {
        self.book.resume(&pose);
        self.velocity = JointMap::splat(Vector3::zeros());
    }

    /// The learned lengths.
    pub fn skeleton(&self) -> &SegmentLengths {
        &self.book.skeleton
    }

    /// Last known positions.
    pub fn positions(&self) -> &JointMap<Point3<f64>> {
        &self.book.positions
    }

    fn predicted(&self, j: Joint) -> Point3<f64> {
        // Constant velocity, damped while the joint is unseen.
        let damp = 0.7f64.powi(self.book.missing[j].min(20) as i32);
        self.book.positions[j] + self.velocity[j] * damp
    }

    fn gate(&self, j: Joint) -> f64 {
        // A joint unseen for a while may be far from where it was. Limbs
        // move a lot and their segment length keeps a wide search honest;
        // the torso moves less and has no such anchor, so its gate grows less.
        let missing = f64::from(self.book.missing[j].min(10));
        if j.is_torso() {
            self.config.max_step_torso_m * (1.0 + 0.25 * missing.min(4.0))
        } else {
            self.config.max_step_limb_m * (1.0 + missing)
        }
    }

    /// Whether candidate `c` fits joint `j`'s segments: to its limb parent
    /// (if the parent is unseen this frame, to its prediction, more
    /// loosely, by at most half the segment) and to every other assigned
    /// joint it shares a learned segment with (rigid ones within the
    /// tolerance, the spine and hips within three times that).
    fn fits_segments(
        &self,
        j: Joint,
        c: &Point3<f64>,
        assigned: &JointMap<Option<Point3<f64>>>,
    ) -> bool {
        let tol = self.config.segment_tolerance_m;
        // The parent's wide gate loosens this, but never so far that the
        // parent's own marker (where it is predicted) would fit: a foot
        // does not take its unseen knee's point.
        if let Some(p) = j.limb_parent()
            && let (None, Some((len, _))) = (assigned[p], self.book.skeleton.length(j, p))
            && ((c - self.predicted(p)).norm() - len).abs() > tol + self.gate(p).min(0.5 * len)
        {
            return false;
        }
        SEGMENTS
            .iter()
            .zip(self.book.skeleton.lengths)
            .all(|(s, len)| {
                let other = if s.a == j {
                    s.b
                } else if s.b == j {
                    s.a
                } else {
                    return true;
                };
                let Some(o) = assigned[other] else {
                    return true;
                };
                let t = if s.rigid { tol } else { 3.0 * tol };
                ((c - o).norm() - len).abs() <= t
            })
    }

    /// Tracks one frame.
    pub fn step(&mut self, threeway: &[Point3<f64>], twoway: &[Point3<f64>]) -> TrackStep {
        let mut assigned: JointMap<Option<Point3<f64>>> = JointMap::splat(None);
        let mut taken3 = vec![false; threeway.len()];
        let mut taken2 = vec![false; twoway.len()];
        // Threeway candidates for every joint at once, nearest first, so a
        // joint that has been unseen (with a wide gate) cannot take a point
        // that another joint's prediction explains better.
        self.assign(threeway, &mut taken3, &mut assigned, None);
        self.drop_broken_segments(&mut assigned, threeway, &mut taken3);
        // Twoway points only for what is still missing, close to the prediction.
        self.assign(
            twoway,
            &mut taken2,
            &mut assigned,
            Some(self.config.twoway_gate_m),
        );
        self.drop_broken_segments(&mut assigned, twoway, &mut taken2);
        uncross_shoulders(&mut assigned);
        self.check_twins(&mut assigned);
        let mut measured = JointMap::splat(false);
        for j in Joint::ALL {
            match assigned[j] {
                Some(p) => {
                    let v = p - self.book.positions[j];
                    // Velocity per frame, only from consecutive sightings.
                    self.velocity[j] = if self.book.missing[j] == 0 {
                        v
                    } else {
                        Vector3::zeros()
                    };
                    self.book.seen(j, p);
                    measured[j] = true;
                }
                None => self.book.missing[j] += 1,
            }
        }
        // Labels that stopped making sense (after the actor left the volume
        // and came back turned round, say) are not kept: a few implausible
        // frames in a row count as lost, and re-acquisition starts over.
        let plausible = self.plausible_pose(&measured);
        self.book.end_frame(&measured, plausible);
        TrackStep {
            positions: self.book.positions,
            measured,
            lost: self.book.lost(self.config.lost_after_frames),
        }
    }

    fn plausible_pose(&self, measured: &JointMap<bool>) -> bool {
        let pose: JointMap<Option<Point3<f64>>> =
            JointMap::from_fn(|j| measured[j].then_some(self.book.positions[j]));
        plausible(
            &pose,
            &self.book.skeleton,
            2.0 * self.config.segment_tolerance_m,
        )
    }

    /// Greedy global nearest-neighbour assignment of the unassigned joints.
    fn assign(
        &self,
        cands: &[Point3<f64>],
        taken: &mut [bool],
        assigned: &mut JointMap<Option<Point3<f64>>>,
        gate_override: Option<f64>,
    ) {
        let mut options: Vec<(f64, Joint, usize)> = Vec::new();
        for (j, done) in assigned.iter() {
            if done.is_some() {
                continue;
            }
            let pred = self.predicted(j);
            let gate = match gate_override {
                Some(g) if self.book.missing[j] == 0 => g,
                _ => self.gate(j),
            };
            for (ci, c) in cands.iter().enumerate() {
                if taken[ci] {
                    continue;
                }
                let d = (c - pred).norm();
                if d <= gate
                    && (self.book.missing[j] == 0 || anatomical(j, c, &self.book.positions))
                {
                    options.push((d, j, ci));
                }
            }
        }
        options.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        for (_, j, ci) in options {
            if assigned[j].is_none() && !taken[ci] && self.fits_segments(j, &cands[ci], assigned) {
                assigned[j] = Some(cands[ci]);
                taken[ci] = true;
            }
        }
    }

    /// Unassigns a limb joint whose segment to its (assigned) parent is off
    /// by more than the tolerance, from the hands and feet inwards.
    fn drop_broken_segments(
        &self,
        assigned: &mut JointMap<Option<Point3<f64>>>,
        cands: &[Point3<f64>],
        taken: &mut [bool],
    ) {
        for j in [
            Joint::LeftHand,
            Joint::RightHand,
            Joint::LeftFoot,
            Joint::RightFoot,
            Joint::LeftElbow,
            Joint::RightElbow,
        ] {
            let (Some(c), Some(p)) = (assigned[j], j.limb_parent()) else {
                continue;
            };
            let Some(anchor) = assigned[p] else { continue };
            let Some((len, _)) = self.book.skeleton.length(j, p) else {
                continue;
            };
            if ((c - anchor).norm() - len).abs() > self.config.segment_tolerance_m {
                assigned[j] = None;
                if let Some(ci) = cands.iter().position(|x| *x == c) {
                    taken[ci] = false;
                }
            }
        }
    }

    /// A point taken by one joint of a left/right pair while its twin went
    /// without, but lying nearer the twin's prediction, is the twin's:
    /// leave both unmeasured rather than swap them.
    fn check_twins(&self, assigned: &mut JointMap<Option<Point3<f64>>>) {
        let pairs = [
            (Joint::LeftShoulder, Joint::RightShoulder),
            (Joint::LeftElbow, Joint::RightElbow),
            (Joint::LeftHand, Joint::RightHand),
            (Joint::LeftKnee, Joint::RightKnee),
            (Joint::LeftFoot, Joint::RightFoot),
        ];
        for (l, r) in pairs {
            for (a, b) in [(l, r), (r, l)] {
                if let (Some(c), None) = (assigned[a], assigned[b])
                    && (c - self.predicted(b)).norm() < (c - self.predicted(a)).norm()
                {
                    assigned[a] = None;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Standing, facing +y, metres.
    fn standing() -> JointMap<Point3<f64>> {
        let mut p = JointMap::splat(Point3::origin());
        p[Joint::Head] = Point3::new(0.0, 0.0, 1.75);
        p[Joint::Chest] = Point3::new(0.0, 0.08, 1.40);
        p[Joint::Hip] = Point3::new(0.0, 0.0, 0.95);
        p[Joint::LeftShoulder] = Point3::new(-0.20, 0.0, 1.45);
        p[Joint::LeftElbow] = Point3::new(-0.25, 0.0, 1.15);
        p[Joint::LeftHand] = Point3::new(-0.28, 0.0, 0.90);
        p[Joint::RightShoulder] = Point3::new(0.20, 0.0, 1.45);
        p[Joint::RightElbow] = Point3::new(0.25, 0.0, 1.15);
        p[Joint::RightHand] = Point3::new(0.28, 0.0, 0.90);
        p[Joint::LeftKnee] = Point3::new(-0.10, 0.02, 0.50);
        p[Joint::LeftFoot] = Point3::new(-0.10, 0.0, 0.08);
        p[Joint::RightKnee] = Point3::new(0.10, 0.02, 0.50);
        p[Joint::RightFoot] = Point3::new(0.10, 0.0, 0.08);
        p
    }

    fn tracker() -> NearestTracker {
        let pose = standing();
        NearestTracker::new(
            TrackConfig::default(),
            SegmentLengths::from_pose(&pose),
            pose,
        )
    }

    fn without(pose: &JointMap<Point3<f64>>, gone: &[Joint]) -> Vec<Point3<f64>> {
        Joint::ALL
            .into_iter()
            .filter(|j| !gone.contains(j))
            .map(|j| pose[j])
            .collect()
    }

    #[test]
    fn an_unseen_knee_does_not_take_a_chance_meeting_at_hip_height() {
        let mut t = tracker();
        let pose = standing();
        for _ in 0..8 {
            let step = t.step(&without(&pose, &[Joint::RightKnee]), &[]);
            assert!(!step.measured[Joint::RightKnee]);
        }
        // Hip and foot unseen this frame, a ghost beside the hip at the
        // thigh's length from the knee's last place.
        let mut points = without(&pose, &[Joint::RightKnee, Joint::Hip, Joint::RightFoot]);
        points.push(Point3::new(0.30, 0.25, 1.0));
        let step = t.step(&points, &[]);
        assert!(
            !step.measured[Joint::RightKnee],
            "{:?}",
            step.positions[Joint::RightKnee]
        );
        // Its own marker back: taken.
        let step = t.step(standing().as_array(), &[]);
        assert!(step.measured[Joint::RightKnee]);
        assert!((step.positions[Joint::RightKnee] - pose[Joint::RightKnee]).norm() < 1e-9);
    }
}
