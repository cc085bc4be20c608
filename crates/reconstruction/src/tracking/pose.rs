//! Whole-pose checks and re-acquisition from any pose with the learned
//! skeleton, shared by both trackers.

use nalgebra::{Point3, Vector3};

use mimikry_body::{Joint, JointMap, SEGMENTS, SegmentLengths};

use crate::matching::signed_area;

/// Whether every segment between known joints of `pose` has its learned
/// length, rigid ones within `tolerance_m`, the others within three times
/// that.
pub fn segments_fit(
    pose: &JointMap<Option<Point3<f64>>>,
    skeleton: &SegmentLengths,
    tolerance_m: f64,
) -> bool {
    SEGMENTS
        .iter()
        .zip(skeleton.lengths)
        .all(|(s, len)| match (pose[s.a], pose[s.b]) {
            (Some(pa), Some(pb)) => {
                let t = if s.rigid {
                    tolerance_m
                } else {
                    3.0 * tolerance_m
                };
                ((pa - pb).norm() - len).abs() <= t
            }
            _ => true,
        })
}

/// Checks the known joints of `pose` against the learned segment lengths
/// (rigid ones within `tolerance_m`, the others within three times that)
/// and an upright body: head above chest and shoulders, chest and shoulders
/// above the hip, hip above the knees, knees above the feet, the left
/// shoulder left of the chest's forward direction, knees and feet on the
/// side of their shoulder.
pub fn plausible(
    pose: &JointMap<Option<Point3<f64>>>,
    skeleton: &SegmentLengths,
    tolerance_m: f64,
) -> bool {
    implausibility(pose, skeleton, tolerance_m).is_none()
}

/// Which check of [`plausible`] `pose` fails first, if any, in words.
pub fn implausibility(
    pose: &JointMap<Option<Point3<f64>>>,
    skeleton: &SegmentLengths,
    tolerance_m: f64,
) -> Option<&'static str> {
    let segments_ok = segments_fit(pose, skeleton, tolerance_m);
    let above = |hi: Joint, lo: Joint, slack: f64| match (pose[hi], pose[lo]) {
        (Some(h), Some(l)) => h.z + slack > l.z,
        _ => true,
    };
    let upright = above(Joint::Head, Joint::Chest, 0.0)
        && above(Joint::Head, Joint::LeftShoulder, 0.0)
        && above(Joint::Head, Joint::RightShoulder, 0.0)
        && above(Joint::LeftShoulder, Joint::Hip, 0.0)
        && above(Joint::RightShoulder, Joint::Hip, 0.0)
        && above(Joint::Chest, Joint::Hip, 0.0)
        && above(Joint::Hip, Joint::LeftKnee, 0.0)
        && above(Joint::Hip, Joint::RightKnee, 0.0)
        && above(Joint::LeftKnee, Joint::LeftFoot, 0.05)
        && above(Joint::RightKnee, Joint::RightFoot, 0.05);
    // Knees and feet on the side of their shoulder (compared pairwise, so a
    // leg crossing the midline briefly is fine).
    let legs = match (pose[Joint::LeftShoulder], pose[Joint::RightShoulder]) {
        (Some(ls), Some(rs)) => {
            let left = ls - rs;
            let left = Vector3::new(left.x, left.y, 0.0);
            [
                (Joint::LeftKnee, Joint::RightKnee),
                (Joint::LeftFoot, Joint::RightFoot),
            ]
            .iter()
            .all(|&(l, r)| match (pose[l], pose[r]) {
                (Some(pl), Some(pr)) => (pl - pr).dot(&left) > -0.05,
                _ => true,
            })
        }
        _ => true,
    };
    let sides = match (
        pose[Joint::Chest],
        pose[Joint::LeftShoulder],
        pose[Joint::RightShoulder],
    ) {
        (Some(c), Some(ls), Some(rs)) => {
            let fwd = (c - ls) + (c - rs);
            fwd.norm() < 1e-6 || {
                let f = c + fwd.normalize();
                signed_area(&c, &f, &ls) > signed_area(&c, &f, &rs)
            }
        }
        _ => true,
    };
    if !segments_ok {
        Some("a segment's length")
    } else if !upright {
        Some("not upright")
    } else if !sides {
        Some("shoulders crossed")
    } else if !legs {
        Some("legs crossed")
    } else {
        None
    }
}

/// The chest sits in front of the shoulder line: the left shoulder must be
/// on the left of the forward direction. Swaps a crossed pair (only with
/// the chest seen this frame: a stale chest can lie behind shoulders that
/// moved on).
pub fn uncross_shoulders(assigned: &mut JointMap<Option<Point3<f64>>>) {
    let (Some(chest), Some(l), Some(r)) = (
        assigned[Joint::Chest],
        assigned[Joint::LeftShoulder],
        assigned[Joint::RightShoulder],
    ) else {
        return;
    };
    let fwd = (chest - l) + (chest - r);
    if fwd.norm() < 1e-6 {
        return;
    }
    let f = chest + fwd.normalize();
    if signed_area(&chest, &f, &l) < 0.0 && signed_area(&chest, &f, &r) > 0.0 {
        assigned[Joint::LeftShoulder] = Some(r);
        assigned[Joint::RightShoulder] = Some(l);
    }
}

/// Re-acquires the joints from any pose: the assignment of the current
/// threeway points that best fits the learned skeleton, with left and right
/// from the chest's forward point. Needs the whole torso (head, chest, hip,
/// shoulders) and at least 11 joints, every segment as learned.
pub fn reacquire(
    points: &[Point3<f64>],
    skeleton: &SegmentLengths,
    tolerance_m: f64,
) -> Option<JointMap<Option<Point3<f64>>>> {
    let n = points.len();
    let len = |a: Joint, b: Joint| skeleton.length(a, b).map_or(0.0, |(l, _)| l);
    // Rigid segments within the tolerance, the others within three times it.
    let fits = |i: usize, j: usize, a: Joint, b: Joint, extra: f64| {
        let rigid = skeleton.length(a, b).is_none_or(|(_, r)| r);
        let tol = if rigid {
            tolerance_m
        } else {
            3.0 * tolerance_m
        };
        ((points[i] - points[j]).norm() - len(a, b)).abs() <= tol + extra
    };
    let mut best: Option<(f64, JointMap<Option<usize>>)> = None;
    for c in 0..n {
        for s1 in 0..n {
            if s1 == c || !fits(c, s1, Joint::Chest, Joint::LeftShoulder, 0.0) {
                continue;
            }
            for s2 in s1 + 1..n {
                if s2 == c
                    || !fits(c, s2, Joint::Chest, Joint::RightShoulder, 0.0)
                    || !fits(s1, s2, Joint::LeftShoulder, Joint::RightShoulder, 0.0)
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
                let mut a: JointMap<Option<usize>> = JointMap::splat(None);
                a[Joint::Chest] = Some(c);
                a[Joint::LeftShoulder] = Some(ls);
                a[Joint::RightShoulder] = Some(rs);
                let mut err = 0.0;
                let used =
                    |a: &JointMap<Option<usize>>, i: usize| a.values().any(|&x| x == Some(i));
                // Each further joint: the free point that best fits its
                // segment to an assigned joint.
                let steps: [(Joint, Joint, f64); 10] = [
                    (Joint::Head, Joint::Chest, 0.0),
                    (Joint::Hip, Joint::Chest, 0.0),
                    (Joint::LeftElbow, Joint::LeftShoulder, 0.0),
                    (Joint::RightElbow, Joint::RightShoulder, 0.0),
                    (Joint::LeftHand, Joint::LeftElbow, 0.0),
                    (Joint::RightHand, Joint::RightElbow, 0.0),
                    (Joint::LeftKnee, Joint::Hip, 0.0),
                    (Joint::RightKnee, Joint::Hip, 0.0),
                    (Joint::LeftFoot, Joint::LeftKnee, 0.0),
                    (Joint::RightFoot, Joint::RightKnee, 0.0),
                ];
                for (j, from, extra) in steps {
                    let Some(fi) = a[from] else { continue };
                    let cand = (0..n)
                        .filter(|&i| !used(&a, i) && fits(i, fi, j, from, extra))
                        .filter(|&i| match j {
                            Joint::Head => points[i].z > pc.z,
                            Joint::Hip => points[i].z < pc.z,
                            Joint::LeftKnee
                            | Joint::RightKnee
                            | Joint::LeftFoot
                            | Joint::RightFoot => points[i].z < pc.z - 0.3,
                            _ => true,
                        })
                        .filter(|&i| {
                            // Elbows, hands, knees and feet on their own side.
                            let s = signed_area(&pc, &f, &points[i]);
                            match j {
                                Joint::LeftKnee | Joint::LeftFoot => s > -0.02,
                                Joint::RightKnee | Joint::RightFoot => s < 0.02,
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
                let found = a.count_some();
                // The whole torso and at least 11 joints, and every segment
                // between found joints as learned.
                if a[Joint::Hip].is_none() || a[Joint::Head].is_none() || found < 11 {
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

/// Rough anatomy for joint `j` searched with a wide gate (unseen for a
/// while) at `c`, the others last at `positions`: feet below their knee,
/// knees below the hip (a chance meeting of rays at hip height is no knee).
pub(crate) fn anatomical(j: Joint, c: &Point3<f64>, positions: &JointMap<Point3<f64>>) -> bool {
    let z = |other: Joint| positions[other].z;
    match j {
        Joint::LeftFoot => c.z < z(Joint::LeftKnee) + 0.10,
        Joint::RightFoot => c.z < z(Joint::RightKnee) + 0.10,
        Joint::LeftKnee | Joint::RightKnee => c.z < z(Joint::Hip),
        _ => true,
    }
}
