//! Model tracking (thesis chapter 5.3.4) and re-acquisition from any pose.
//!
//! Nearest neighbour from a constant-velocity prediction, all joints at
//! once (nearest pairs first, so a joint unseen for a while cannot take a
//! point another joint explains better), each limb joint held to the
//! learned length of its segment +- 5 cm, threeway candidates first and
//! twoway as a fallback, the last known position when nothing fits.
//! Beyond the thesis: the segment lengths are learned at matching time and
//! follow slow changes; a limb that reappears after being hidden is found
//! again by its segment length from its parent joint; a pose that stops
//! making sense counts as lost; [`reacquire`] then assigns all joints from
//! the current points by the learned skeleton, so no new T-pose is needed;
//! a point one twin of a left/right pair took while the other went without,
//! but nearer the other's prediction, is left unassigned rather than
//! swapped, and the shoulders are checked against the chest.

use nalgebra::{Point3, Vector3};

use crate::joint::*;
use crate::matching::signed_area;

/// Tracking thresholds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackConfig {
    /// Largest move of a torso joint (head, chest, hip, shoulders) per frame
    /// beyond the prediction, metres (thesis: about 10 cm).
    pub max_step_torso_m: f64,
    /// Largest move of a limb joint (elbows, hands, knees, feet) per frame
    /// beyond the prediction, metres.
    pub max_step_limb_m: f64,
    /// Tolerance on the learned segment lengths, metres (thesis: 5 cm).
    pub segment_tolerance_m: f64,
    /// Twoway candidates must lie this close to the prediction, metres.
    pub twoway_gate_m: f64,
    /// Tracking fails when fewer than two of the five torso joints (head,
    /// chest, hip, shoulders), or fewer than 7 joints in all, have a
    /// candidate for this many frames.
    pub lost_after_frames: u32,
}

impl Default for TrackConfig {
    /// 10 cm torso, 20 cm limbs, 5 cm segments, 4 cm for twoway points,
    /// lost after 10 frames without a torso.
    fn default() -> Self {
        TrackConfig {
            max_step_torso_m: 0.10,
            max_step_limb_m: 0.20,
            segment_tolerance_m: 0.05,
            twoway_gate_m: 0.04,
            lost_after_frames: 10,
        }
    }
}

/// The segments whose lengths are learned; `rigid` ones are the thesis's
/// fixed distances (marker to marker on one bone), the others only guide
/// re-acquisition with a wider tolerance.
pub const SEGMENTS: [(usize, usize, bool); 13] = [
    (LEFT_SHOULDER, LEFT_ELBOW, true),
    (LEFT_ELBOW, LEFT_HAND, true),
    (RIGHT_SHOULDER, RIGHT_ELBOW, true),
    (RIGHT_ELBOW, RIGHT_HAND, true),
    (LEFT_KNEE, LEFT_FOOT, true),
    (RIGHT_KNEE, RIGHT_FOOT, true),
    (LEFT_SHOULDER, RIGHT_SHOULDER, false),
    (CHEST, LEFT_SHOULDER, true),
    (CHEST, RIGHT_SHOULDER, true),
    (HEAD, CHEST, false),
    (CHEST, HIP, false),
    (HIP, LEFT_KNEE, false),
    (HIP, RIGHT_KNEE, false),
];

/// The actor's learned segment lengths, metres, in the order of [`SEGMENTS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skeleton {
    /// Lengths.
    pub lengths: [f64; 13],
}

impl Skeleton {
    /// Measures the segments of a matched pose.
    pub fn from_pose(p: &[Point3<f64>; 13]) -> Skeleton {
        Skeleton {
            lengths: SEGMENTS.map(|(a, b, _)| (p[a] - p[b]).norm()),
        }
    }

    /// The learned length between joints `a` and `b`, if it is a segment.
    pub fn length(&self, a: usize, b: usize) -> Option<(f64, bool)> {
        SEGMENTS
            .iter()
            .zip(self.lengths)
            .find(|((x, y, _), _)| (*x == a && *y == b) || (*x == b && *y == a))
            .map(|((_, _, rigid), l)| (l, *rigid))
    }
}

/// The parent a limb joint is held to (its segment length), if any.
fn parent(j: usize) -> Option<usize> {
    match j {
        LEFT_ELBOW => Some(LEFT_SHOULDER),
        LEFT_HAND => Some(LEFT_ELBOW),
        RIGHT_ELBOW => Some(RIGHT_SHOULDER),
        RIGHT_HAND => Some(RIGHT_ELBOW),
        LEFT_FOOT => Some(LEFT_KNEE),
        RIGHT_FOOT => Some(RIGHT_KNEE),
        _ => None,
    }
}

fn is_torso(j: usize) -> bool {
    matches!(j, HEAD | CHEST | HIP | LEFT_SHOULDER | RIGHT_SHOULDER)
}

/// Tracking state of the 13 joints.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackConfig,
    /// Learned lengths.
    pub skeleton: Skeleton,
    positions: [Point3<f64>; 13],
    velocity: [Vector3<f64>; 13],
    missing: [u32; 13],
    torso_missing: u32,
    implausible: u32,
}

/// One frame's tracking result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackStep {
    /// Positions (measured this frame or last known), metres.
    pub positions: [Point3<f64>; 13],
    /// Measured this frame.
    pub measured: [bool; 13],
    /// The torso has been missing too long: tracking failed.
    pub lost: bool,
}

impl Tracker {
    /// Starts tracking from a matched (or re-acquired) pose.
    pub fn new(config: TrackConfig, skeleton: Skeleton, pose: [Point3<f64>; 13]) -> Tracker {
        Tracker {
            config,
            skeleton,
            positions: pose,
            velocity: [Vector3::zeros(); 13],
            missing: [0; 13],
            torso_missing: 0,
            implausible: 0,
        }
    }

    /// Continues after re-acquisition, keeping the learned skeleton.
    pub fn resume(&mut self, pose: [Option<Point3<f64>>; 13]) {
        for (j, known) in pose.iter().enumerate() {
            if let Some(p) = *known {
                self.positions[j] = p;
                self.missing[j] = 0;
            } else {
                self.missing[j] = self.missing[j].max(1);
            }
            self.velocity[j] = Vector3::zeros();
        }
        self.torso_missing = 0;
        self.implausible = 0;
    }

    /// Last known positions.
    pub fn positions(&self) -> &[Point3<f64>; 13] {
        &self.positions
    }

    fn predicted(&self, j: usize) -> Point3<f64> {
        // Constant velocity, damped while the joint is unseen.
        let damp = 0.7f64.powi(self.missing[j].min(20) as i32);
        self.positions[j] + self.velocity[j] * damp
    }

    fn gate(&self, j: usize) -> f64 {
        // A joint unseen for a while may be far from where it was. Limbs
        // move a lot and their segment length keeps a wide search honest;
        // the torso moves less and has no such anchor, so its gate grows less.
        let missing = f64::from(self.missing[j].min(10));
        if is_torso(j) {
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
        j: usize,
        c: &Point3<f64>,
        assigned: &[Option<Point3<f64>>; 13],
    ) -> bool {
        let tol = self.config.segment_tolerance_m;
        // The parent's wide gate loosens this, but never so far that the
        // parent's own marker (where it is predicted) would fit: a foot
        // does not take its unseen knee's point.
        if let Some(p) = parent(j)
            && let (None, Some((len, _))) = (assigned[p], self.skeleton.length(j, p))
            && ((c - self.predicted(p)).norm() - len).abs() > tol + self.gate(p).min(0.5 * len)
        {
            return false;
        }
        SEGMENTS
            .iter()
            .zip(self.skeleton.lengths)
            .all(|(&(a, b, rigid), len)| {
                let other = if a == j {
                    b
                } else if b == j {
                    a
                } else {
                    return true;
                };
                let Some(o) = assigned[other] else {
                    return true;
                };
                let t = if rigid { tol } else { 3.0 * tol };
                ((c - o).norm() - len).abs() <= t
            })
    }

    /// Tracks one frame.
    pub fn step(&mut self, threeway: &[Point3<f64>], twoway: &[Point3<f64>]) -> TrackStep {
        let mut assigned: [Option<Point3<f64>>; 13] = [None; 13];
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
        self.check_shoulder_sides(&mut assigned);
        self.check_twins(&mut assigned);
        let mut measured = [false; 13];
        for j in 0..13 {
            match assigned[j] {
                Some(p) => {
                    let v = p - self.positions[j];
                    // Velocity per frame, only from consecutive sightings.
                    self.velocity[j] = if self.missing[j] == 0 {
                        v
                    } else {
                        Vector3::zeros()
                    };
                    self.positions[j] = p;
                    self.missing[j] = 0;
                    measured[j] = true;
                }
                None => self.missing[j] += 1,
            }
        }
        let torso_seen = [HEAD, CHEST, HIP, LEFT_SHOULDER, RIGHT_SHOULDER]
            .iter()
            .filter(|&&j| measured[j])
            .count();
        // Too little to hold the labels on: fewer than two torso joints, or
        // fewer than half of all joints.
        let seen = measured.iter().filter(|m| **m).count();
        if torso_seen >= 2 && seen >= 7 {
            self.torso_missing = 0;
        } else {
            self.torso_missing += 1;
        }
        // Labels that stopped making sense (after the actor left the volume
        // and came back turned round, say) are not kept: a few implausible
        // frames in a row count as lost, and re-acquisition starts over.
        if self.plausible_pose(&measured) {
            self.implausible = 0;
            self.adapt_lengths(&measured);
        } else {
            self.implausible += 1;
        }
        TrackStep {
            positions: self.positions,
            measured,
            lost: self.torso_missing > self.config.lost_after_frames || self.implausible > 3,
        }
    }

    fn plausible_pose(&self, measured: &[bool; 13]) -> bool {
        let pose: [Option<Point3<f64>>; 13] =
            std::array::from_fn(|j| measured[j].then_some(self.positions[j]));
        plausible(&pose, &self.skeleton, 2.0 * self.config.segment_tolerance_m)
    }

    /// Whether the last step's labels agree with `pose` (every joint within
    /// 3 cm of it).
    pub fn agrees_with_pose(&self, pose: &[Option<Point3<f64>>; 13]) -> bool {
        (0..13).all(|j| pose[j].is_none_or(|p| (p - self.positions[j]).norm() < 0.03))
    }

    /// Rough anatomy for joints searched with a wide gate: feet below their
    /// knee, knees below the hip (as [`plausible`] holds a whole pose to; a
    /// chance meeting of rays at hip height is no knee).
    fn plausible(&self, j: usize, c: &Point3<f64>) -> bool {
        let above = |other: usize| self.positions[other].z;
        match j {
            LEFT_FOOT => c.z < above(LEFT_KNEE) + 0.10,
            RIGHT_FOOT => c.z < above(RIGHT_KNEE) + 0.10,
            LEFT_KNEE | RIGHT_KNEE => c.z < above(HIP),
            _ => true,
        }
    }

    /// Greedy global nearest-neighbour assignment of the unassigned joints.
    fn assign(
        &self,
        cands: &[Point3<f64>],
        taken: &mut [bool],
        assigned: &mut [Option<Point3<f64>>; 13],
        gate_override: Option<f64>,
    ) {
        let mut options: Vec<(f64, usize, usize)> = Vec::new();
        for (j, done) in assigned.iter().enumerate() {
            if done.is_some() {
                continue;
            }
            let pred = self.predicted(j);
            let gate = match gate_override {
                Some(g) if self.missing[j] == 0 => g,
                _ => self.gate(j),
            };
            for (ci, c) in cands.iter().enumerate() {
                if taken[ci] {
                    continue;
                }
                let d = (c - pred).norm();
                if d <= gate && (self.missing[j] == 0 || self.plausible(j, c)) {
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
        assigned: &mut [Option<Point3<f64>>; 13],
        cands: &[Point3<f64>],
        taken: &mut [bool],
    ) {
        for j in [
            LEFT_HAND,
            RIGHT_HAND,
            LEFT_FOOT,
            RIGHT_FOOT,
            LEFT_ELBOW,
            RIGHT_ELBOW,
        ] {
            let (Some(c), Some(p)) = (assigned[j], parent(j)) else {
                continue;
            };
            let Some(anchor) = assigned[p] else { continue };
            let Some((len, _)) = self.skeleton.length(j, p) else {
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
    fn check_twins(&self, assigned: &mut [Option<Point3<f64>>; 13]) {
        let pairs = [
            (LEFT_SHOULDER, RIGHT_SHOULDER),
            (LEFT_ELBOW, RIGHT_ELBOW),
            (LEFT_HAND, RIGHT_HAND),
            (LEFT_KNEE, RIGHT_KNEE),
            (LEFT_FOOT, RIGHT_FOOT),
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

    /// Follows slow changes of the rigid segments (markers sit on skin and
    /// move a little against the bones): while both ends are measured in a
    /// plausible pose, each length moves 2 % towards the measured one.
    fn adapt_lengths(&mut self, measured: &[bool; 13]) {
        for (k, &(a, b, _)) in SEGMENTS.iter().enumerate() {
            if measured[a] && measured[b] {
                let d = (self.positions[a] - self.positions[b]).norm();
                self.skeleton.lengths[k] += 0.02 * (d - self.skeleton.lengths[k]);
            }
        }
    }

    /// The chest sits in front of the shoulder line: the left shoulder must
    /// be on the left of the forward direction. Swap a crossed pair.
    fn check_shoulder_sides(&self, assigned: &mut [Option<Point3<f64>>; 13]) {
        // Only with the chest seen this frame: a stale chest can lie behind
        // shoulders that moved on.
        let (Some(chest), Some(l), Some(r)) = (
            assigned[CHEST],
            assigned[LEFT_SHOULDER],
            assigned[RIGHT_SHOULDER],
        ) else {
            return;
        };
        let fwd = (chest - l) + (chest - r);
        if fwd.norm() < 1e-6 {
            return;
        }
        let f = chest + fwd.normalize();
        if signed_area(&chest, &f, &l) < 0.0 && signed_area(&chest, &f, &r) > 0.0 {
            assigned[LEFT_SHOULDER] = Some(r);
            assigned[RIGHT_SHOULDER] = Some(l);
        }
    }
}

/// Checks the known joints of `pose` against the learned segment lengths
/// (rigid ones within `tolerance_m`, the others within three times that)
/// and an upright body: head above chest and shoulders, chest and shoulders
/// above the hip, hip above the knees, knees above the feet, the left
/// shoulder left of the chest's forward direction, knees and feet on the
/// side of their shoulder.
pub fn plausible(pose: &[Option<Point3<f64>>; 13], skeleton: &Skeleton, tolerance_m: f64) -> bool {
    let segments_ok = SEGMENTS
        .iter()
        .zip(skeleton.lengths)
        .all(|(&(a, b, rigid), len)| match (pose[a], pose[b]) {
            (Some(pa), Some(pb)) => {
                let t = if rigid {
                    tolerance_m
                } else {
                    3.0 * tolerance_m
                };
                ((pa - pb).norm() - len).abs() <= t
            }
            _ => true,
        });
    let above = |hi: usize, lo: usize, slack: f64| match (pose[hi], pose[lo]) {
        (Some(h), Some(l)) => h.z + slack > l.z,
        _ => true,
    };
    let upright = above(HEAD, CHEST, 0.0)
        && above(HEAD, LEFT_SHOULDER, 0.0)
        && above(HEAD, RIGHT_SHOULDER, 0.0)
        && above(LEFT_SHOULDER, HIP, 0.0)
        && above(RIGHT_SHOULDER, HIP, 0.0)
        && above(CHEST, HIP, 0.0)
        && above(HIP, LEFT_KNEE, 0.0)
        && above(HIP, RIGHT_KNEE, 0.0)
        && above(LEFT_KNEE, LEFT_FOOT, 0.05)
        && above(RIGHT_KNEE, RIGHT_FOOT, 0.05);
    // Knees and feet on the side of their shoulder (compared pairwise, so a
    // leg crossing the midline briefly is fine).
    let legs = match (pose[LEFT_SHOULDER], pose[RIGHT_SHOULDER]) {
        (Some(ls), Some(rs)) => {
            let left = ls - rs;
            let left = Vector3::new(left.x, left.y, 0.0);
            [(LEFT_KNEE, RIGHT_KNEE), (LEFT_FOOT, RIGHT_FOOT)]
                .iter()
                .all(|&(l, r)| match (pose[l], pose[r]) {
                    (Some(pl), Some(pr)) => (pl - pr).dot(&left) > -0.05,
                    _ => true,
                })
        }
        _ => true,
    };
    let sides = match (pose[CHEST], pose[LEFT_SHOULDER], pose[RIGHT_SHOULDER]) {
        (Some(c), Some(ls), Some(rs)) => {
            let fwd = (c - ls) + (c - rs);
            fwd.norm() < 1e-6 || {
                let f = c + fwd.normalize();
                signed_area(&c, &f, &ls) > signed_area(&c, &f, &rs)
            }
        }
        _ => true,
    };
    segments_ok && upright && sides && legs
}

/// Re-acquires the joints from any pose: the assignment of the current
/// threeway points that best fits the learned skeleton, with left and right
/// from the chest's forward point. Needs the whole torso (head, chest, hip,
/// shoulders) and at least 11 joints, every segment as learned.
pub fn reacquire(
    points: &[Point3<f64>],
    skeleton: &Skeleton,
    tolerance_m: f64,
) -> Option<[Option<Point3<f64>>; 13]> {
    let n = points.len();
    let len = |a: usize, b: usize| skeleton.length(a, b).map_or(0.0, |(l, _)| l);
    // Rigid segments within the tolerance, the others within three times it.
    let fits = |i: usize, j: usize, a: usize, b: usize, extra: f64| {
        let rigid = skeleton.length(a, b).is_none_or(|(_, r)| r);
        let tol = if rigid {
            tolerance_m
        } else {
            3.0 * tolerance_m
        };
        ((points[i] - points[j]).norm() - len(a, b)).abs() <= tol + extra
    };
    let mut best: Option<(f64, [Option<usize>; 13])> = None;
    for c in 0..n {
        for s1 in 0..n {
            if s1 == c || !fits(c, s1, CHEST, LEFT_SHOULDER, 0.0) {
                continue;
            }
            for s2 in s1 + 1..n {
                if s2 == c
                    || !fits(c, s2, CHEST, RIGHT_SHOULDER, 0.0)
                    || !fits(s1, s2, LEFT_SHOULDER, RIGHT_SHOULDER, 0.0)
                {
                    continue;
                }
                // Shoulders above the chest, chest in front of the shoulder line.
                let pc = points[c];
                let fwd = (pc - points[s1]) + (pc - points[s2]);
                if fwd.norm() < 1e-6 {
                    continue;
                }
                let f = pc + fwd.normalize();
                let (a1, a2) = (
                    signed_area(&pc, &f, &points[s1]),
                    signed_area(&pc, &f, &points[s2]),
                );
                let (ls, rs) = if a1 > 0.0 && a2 < 0.0 {
                    (s1, s2)
                } else if a2 > 0.0 && a1 < 0.0 {
                    (s2, s1)
                } else {
                    continue;
                };
                let mut a: [Option<usize>; 13] = [None; 13];
                a[CHEST] = Some(c);
                a[LEFT_SHOULDER] = Some(ls);
                a[RIGHT_SHOULDER] = Some(rs);
                let mut err = 0.0;
                let used = |a: &[Option<usize>; 13], i: usize| a.contains(&Some(i));
                // Each further joint: the free point that best fits its
                // segment to an assigned joint.
                let steps: [(usize, usize, f64); 10] = [
                    (HEAD, CHEST, 0.0),
                    (HIP, CHEST, 0.0),
                    (LEFT_ELBOW, LEFT_SHOULDER, 0.0),
                    (RIGHT_ELBOW, RIGHT_SHOULDER, 0.0),
                    (LEFT_HAND, LEFT_ELBOW, 0.0),
                    (RIGHT_HAND, RIGHT_ELBOW, 0.0),
                    (LEFT_KNEE, HIP, 0.0),
                    (RIGHT_KNEE, HIP, 0.0),
                    (LEFT_FOOT, LEFT_KNEE, 0.0),
                    (RIGHT_FOOT, RIGHT_KNEE, 0.0),
                ];
                for (j, from, extra) in steps {
                    let Some(fi) = a[from] else { continue };
                    let cand = (0..n)
                        .filter(|&i| !used(&a, i) && fits(i, fi, j, from, extra))
                        .filter(|&i| match j {
                            HEAD => points[i].z > pc.z,
                            HIP => points[i].z < pc.z,
                            LEFT_KNEE | RIGHT_KNEE | LEFT_FOOT | RIGHT_FOOT => {
                                points[i].z < pc.z - 0.3
                            }
                            _ => true,
                        })
                        .filter(|&i| {
                            // Elbows, hands, knees and feet on their own side.
                            let s = signed_area(&pc, &f, &points[i]);
                            match j {
                                LEFT_KNEE | LEFT_FOOT => s > -0.02,
                                RIGHT_KNEE | RIGHT_FOOT => s < 0.02,
                                _ => true,
                            }
                        })
                        .min_by(|&x, &y| {
                            let ex = ((points[x] - points[fi]).norm() - len(j, from)).abs();
                            let ey = ((points[y] - points[fi]).norm() - len(j, from)).abs();
                            ex.total_cmp(&ey)
                        });
                    if let Some(i) = cand {
                        err += ((points[i] - points[fi]).norm() - len(j, from)).powi(2);
                        a[j] = Some(i);
                    }
                }
                let found = a.iter().filter(|x| x.is_some()).count();
                // The whole torso and at least 11 joints, and every segment
                // between found joints as learned.
                if a[HIP].is_none() || a[HEAD].is_none() || found < 11 {
                    continue;
                }
                let pose = a.map(|i| i.map(|i| points[i]));
                if !plausible(&pose, skeleton, tolerance_m) {
                    continue;
                }
                // More joints first, then the smaller length error.
                let score = (13 - found) as f64 + err;
                if best.as_ref().is_none_or(|(s, _)| score < *s) {
                    best = Some((score, a));
                }
            }
        }
    }
    best.map(|(_, a)| a.map(|i| i.map(|i| points[i])))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Standing, facing +y, metres.
    fn standing() -> [Point3<f64>; 13] {
        let mut p = [Point3::origin(); 13];
        p[HEAD] = Point3::new(0.0, 0.0, 1.75);
        p[CHEST] = Point3::new(0.0, 0.08, 1.40);
        p[HIP] = Point3::new(0.0, 0.0, 0.95);
        p[LEFT_SHOULDER] = Point3::new(-0.20, 0.0, 1.45);
        p[LEFT_ELBOW] = Point3::new(-0.25, 0.0, 1.15);
        p[LEFT_HAND] = Point3::new(-0.28, 0.0, 0.90);
        p[RIGHT_SHOULDER] = Point3::new(0.20, 0.0, 1.45);
        p[RIGHT_ELBOW] = Point3::new(0.25, 0.0, 1.15);
        p[RIGHT_HAND] = Point3::new(0.28, 0.0, 0.90);
        p[LEFT_KNEE] = Point3::new(-0.10, 0.02, 0.50);
        p[LEFT_FOOT] = Point3::new(-0.10, 0.0, 0.08);
        p[RIGHT_KNEE] = Point3::new(0.10, 0.02, 0.50);
        p[RIGHT_FOOT] = Point3::new(0.10, 0.0, 0.08);
        p
    }

    fn tracker() -> Tracker {
        let pose = standing();
        Tracker::new(TrackConfig::default(), Skeleton::from_pose(&pose), pose)
    }

    fn without(pose: &[Point3<f64>; 13], gone: &[usize]) -> Vec<Point3<f64>> {
        (0..13)
            .filter(|j| !gone.contains(j))
            .map(|j| pose[j])
            .collect()
    }

    #[test]
    fn an_unseen_knee_does_not_take_a_chance_meeting_at_hip_height() {
        let mut t = tracker();
        let pose = standing();
        for _ in 0..8 {
            let step = t.step(&without(&pose, &[RIGHT_KNEE]), &[]);
            assert!(!step.measured[RIGHT_KNEE]);
        }
        // Hip and foot unseen this frame, a ghost beside the hip at the
        // thigh's length from the knee's last place.
        let mut points = without(&pose, &[RIGHT_KNEE, HIP, RIGHT_FOOT]);
        points.push(Point3::new(0.30, 0.25, 1.0));
        let step = t.step(&points, &[]);
        assert!(
            !step.measured[RIGHT_KNEE],
            "{:?}",
            step.positions[RIGHT_KNEE]
        );
        // Its own marker back: taken.
        let step = t.step(&standing(), &[]);
        assert!(step.measured[RIGHT_KNEE]);
        assert!((step.positions[RIGHT_KNEE] - pose[RIGHT_KNEE]).norm() < 1e-9);
    }
}
