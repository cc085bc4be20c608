//! Whole-pose checks and re-acquisition from any pose with the learned
//! skeleton, shared by both trackers.

use nalgebra::{Point3, Vector3};

use super::{SEGMENTS, Skeleton};
use crate::joint::*;
use crate::matching::signed_area;

/// Whether every segment between known joints of `pose` has its learned
/// length, rigid ones within `tolerance_m`, the others within three times
/// that.
pub fn segments_fit(
    pose: &[Option<Point3<f64>>; 13],
    skeleton: &Skeleton,
    tolerance_m: f64,
) -> bool {
    SEGMENTS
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
        })
}

/// Checks the known joints of `pose` against the learned segment lengths
/// (rigid ones within `tolerance_m`, the others within three times that)
/// and an upright body: head above chest and shoulders, chest and shoulders
/// above the hip, hip above the knees, knees above the feet, the left
/// shoulder left of the chest's forward direction, knees and feet on the
/// side of their shoulder.
pub fn plausible(pose: &[Option<Point3<f64>>; 13], skeleton: &Skeleton, tolerance_m: f64) -> bool {
    implausibility(pose, skeleton, tolerance_m).is_none()
}

/// Which check of [`plausible`] `pose` fails first, if any, in words.
pub fn implausibility(
    pose: &[Option<Point3<f64>>; 13],
    skeleton: &Skeleton,
    tolerance_m: f64,
) -> Option<&'static str> {
    let segments_ok = segments_fit(pose, skeleton, tolerance_m);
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
pub fn uncross_shoulders(assigned: &mut [Option<Point3<f64>>; 13]) {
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

/// Rough anatomy for joint `j` searched with a wide gate (unseen for a
/// while) at `c`, the others last at `positions`: feet below their knee,
/// knees below the hip (a chance meeting of rays at hip height is no knee).
pub(crate) fn anatomical(j: usize, c: &Point3<f64>, positions: &[Point3<f64>; 13]) -> bool {
    let z = |other: usize| positions[other].z;
    match j {
        LEFT_FOOT => c.z < z(LEFT_KNEE) + 0.10,
        RIGHT_FOOT => c.z < z(RIGHT_KNEE) + 0.10,
        LEFT_KNEE | RIGHT_KNEE => c.z < z(HIP),
        _ => true,
    }
}
