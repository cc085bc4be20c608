//! One frame's labels chosen as a whole: every joint takes one candidate
//! point or "not seen", so that the sum of the joints' own costs (distance
//! from their predictions) and of the segments' costs (each segment's
//! length against the learned one) is least, and no point goes to two
//! joints.
//!
//! The segments form a tree rooted at the chest (head, hip and shoulders
//! on the chest, elbows on shoulders, hands on elbows, knees on the hip,
//! feet on knees), so the least-cost labels without the one-point-one-joint
//! rule come out of one pass of dynamic programming from the hands and feet
//! inwards. The rule is then kept by branch and bound: where two joints
//! took the same point, one branch forbids it to the first, the other to
//! the second; the unconstrained optimum of a branch bounds everything
//! below it, so a branch that cannot beat the best labels found is cut.

use mimikry_body::{Joint, JointMap, POST_ORDER};

/// Branches explored at most before the best labels found are taken.
const MAX_BRANCHES: usize = 64;

/// One joint's options: candidate points with their own costs; "not seen"
/// is always an option, at `miss_cost`.
#[derive(Debug, Clone, Default)]
pub struct JointOptions {
    /// (point index, cost).
    pub candidates: Vec<(usize, f64)>,
    /// The cost of "not seen".
    pub miss_cost: f64,
}

impl JointOptions {
    /// The point of option `o` (`None` for the last option, "not seen").
    fn point(&self, o: usize) -> Option<usize> {
        self.candidates.get(o).map(|c| c.0)
    }

    fn cost(&self, o: usize) -> f64 {
        self.candidates.get(o).map_or(self.miss_cost, |c| c.1)
    }

    fn len(&self) -> usize {
        self.candidates.len() + 1
    }
}

/// The least-cost labels: a point index (or `None`) for every joint, and
/// their total cost. `segment_cost(child, child_point, parent_point)` is a
/// segment's cost, `None` where the two cannot be joint and parent (it must
/// allow a child that is not seen).
pub fn solve(
    options: &JointMap<JointOptions>,
    segment_cost: impl Fn(Joint, Option<usize>, Option<usize>) -> Option<f64>,
) -> (JointMap<Option<usize>>, f64) {
    // The segments' costs once per frame: pair[child][parent option][child option].
    let pair: JointMap<Vec<Vec<Option<f64>>>> = JointMap::from_fn(|c| match c.parent() {
        None => Vec::new(),
        Some(p) => (0..options[p].len())
            .map(|po| {
                (0..options[c].len())
                    .map(|co| segment_cost(c, options[c].point(co), options[p].point(po)))
                    .collect()
            })
            .collect(),
    });
    let mut banned: Vec<(Joint, usize)> = Vec::new();
    let mut best: Option<(JointMap<Option<usize>>, f64)> = None;
    let mut branches = 0;
    branch(options, &pair, &mut banned, &mut best, &mut branches);
    best.unwrap_or((JointMap::splat(None), f64::INFINITY))
}

fn branch(
    options: &JointMap<JointOptions>,
    pair: &JointMap<Vec<Vec<Option<f64>>>>,
    banned: &mut Vec<(Joint, usize)>,
    best: &mut Option<(JointMap<Option<usize>>, f64)>,
    branches: &mut usize,
) {
    *branches += 1;
    let (labels, cost) = relaxed(options, pair, banned);
    if best.as_ref().is_some_and(|(_, b)| cost >= *b) {
        return;
    }
    let conflict = Joint::ALL.into_iter().find_map(|a| {
        let pa = labels[a]?;
        Joint::ALL[a.index() + 1..]
            .iter()
            .copied()
            .find(|&b| labels[b] == Some(pa))
            .map(|b| (a, b, pa))
    });
    let Some((a, b, point)) = conflict else {
        *best = Some((labels, cost));
        return;
    };
    if *branches >= MAX_BRANCHES {
        // Out of branches with nothing found: every shared point to none
        // of the joints that share it, rather than to several.
        if best.is_none() {
            let mut fixed = labels;
            for j in Joint::ALL {
                if let Some(p) = labels[j]
                    && labels.values().filter(|&&l| l == Some(p)).count() > 1
                {
                    fixed[j] = None;
                }
            }
            *best = Some((fixed, f64::INFINITY));
        }
        return;
    }
    for j in [a, b] {
        banned.push((j, point));
        branch(options, pair, banned, best, branches);
        banned.pop();
    }
}

/// The least-cost labels without the one-point-one-joint rule (a lower
/// bound of every labelling that keeps it), with the `banned` (joint,
/// point) pairs left out.
fn relaxed(
    options: &JointMap<JointOptions>,
    pair: &JointMap<Vec<Vec<Option<f64>>>>,
    banned: &[(Joint, usize)],
) -> (JointMap<Option<usize>>, f64) {
    // total[j][o]: the least cost of j's subtree with j at option o.
    // below[c][po] and pick[c][po]: the least cost of child c's subtree and
    // segment under its parent's option po, and the child's option for it.
    let mut total: JointMap<Vec<f64>> = JointMap::from_fn(|_| Vec::new());
    let mut below: JointMap<Vec<f64>> = JointMap::from_fn(|_| Vec::new());
    let mut pick: JointMap<Vec<usize>> = JointMap::from_fn(|_| Vec::new());
    for &j in &POST_ORDER {
        let children = j.children();
        let mut t: Vec<f64> = (0..options[j].len())
            .map(|o| match options[j].point(o) {
                Some(p) if banned.contains(&(j, p)) => f64::INFINITY,
                _ => options[j].cost(o),
            })
            .collect();
        for c in children {
            for (o, to) in t.iter_mut().enumerate() {
                *to += below[c][o];
            }
        }
        if j.parent().is_some() {
            let miss = options[j].len() - 1;
            let (costs, picks): (Vec<f64>, Vec<usize>) = pair[j]
                .iter()
                .map(|row| {
                    row.iter()
                        .enumerate()
                        .filter_map(|(co, seg)| seg.map(|s| (s + t[co], co)))
                        .min_by(|x, y| x.0.total_cmp(&y.0))
                        .map_or((f64::INFINITY, miss), |(c, co)| (c, co))
                })
                .unzip();
            below[j] = costs;
            pick[j] = picks;
        }
        total[j] = t;
    }
    let root_o = (0..options[Joint::Chest].len())
        .min_by(|&x, &y| total[Joint::Chest][x].total_cmp(&total[Joint::Chest][y]))
        .unwrap_or(options[Joint::Chest].len() - 1);
    let cost = total[Joint::Chest][root_o];
    let mut chosen = JointMap::splat(0usize);
    chosen[Joint::Chest] = root_o;
    for &j in POST_ORDER.iter().rev() {
        if let Some(p) = j.parent() {
            chosen[j] = pick[j][chosen[p]];
        }
    }
    (JointMap::from_fn(|j| options[j].point(chosen[j])), cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Options where every joint sees only "its" point `j` at cost 0 and
    /// point 99 (a shared one) at `shared_cost`.
    fn options(shared_cost: f64) -> JointMap<JointOptions> {
        JointMap::from_fn(|j| JointOptions {
            candidates: vec![(j.index(), 0.0), (99, shared_cost)],
            miss_cost: 10.0,
        })
    }

    #[test]
    fn each_joint_takes_its_cheapest_point_when_nothing_conflicts() {
        let (labels, cost) = solve(&options(5.0), |_, _, _| Some(0.0));
        assert_eq!(labels, JointMap::from_fn(|j| Some(j.index())));
        assert_eq!(cost, 0.0);
    }

    #[test]
    fn a_point_goes_to_one_joint_only() {
        // Both hands want point 99 most; the cheaper labelling gives it to
        // one and the other takes "not seen" or its own point.
        let mut o = options(5.0);
        o[Joint::LeftHand].candidates = vec![(99, 0.0)];
        o[Joint::RightHand].candidates = vec![(99, 1.0), (8, 3.0)];
        let (labels, cost) = solve(&o, |_, _, _| Some(0.0));
        assert_eq!(labels[Joint::LeftHand], Some(99));
        assert_eq!(labels[Joint::RightHand], Some(8));
        assert_eq!(cost, 3.0);
        // Each point once.
        let mut used: Vec<usize> = labels.values().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        assert_eq!(used.len(), labels.values().flatten().count());
    }

    #[test]
    fn segments_decide_between_two_close_points() {
        // The left hand's prediction is nearer point 99, but only point 5
        // fits the segment to the left elbow (point 4).
        let mut o = options(5.0);
        o[Joint::LeftHand].candidates = vec![(99, 0.5), (5, 2.0)];
        let seg = |c: Joint, cp: Option<usize>, pp: Option<usize>| match (c, cp, pp) {
            (Joint::LeftHand, Some(99), Some(4)) => None,
            _ => Some(0.0),
        };
        let (labels, _) = solve(&o, seg);
        assert_eq!(labels[Joint::LeftHand], Some(5));
        assert_eq!(labels[Joint::LeftElbow], Some(4));
    }

    #[test]
    fn not_seen_wins_where_every_point_costs_more() {
        let mut o = options(5.0);
        o[Joint::Head].candidates = vec![(0, 50.0)];
        let (labels, cost) = solve(&o, |_, _, _| Some(0.0));
        assert_eq!(labels[Joint::Head], None);
        assert_eq!(cost, 10.0);
    }

    #[test]
    fn matches_an_exhaustive_search_on_small_random_problems() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            // Joints 0..13, points 0..5, two options each at most: small
            // enough to enumerate.
            let o: JointMap<JointOptions> = JointMap::from_fn(|_| JointOptions {
                candidates: (0..rng.random_range(0..2))
                    .map(|_| (rng.random_range(0..5), rng.random_range(0.0..4.0)))
                    .collect(),
                miss_cost: rng.random_range(1.0..6.0),
            });
            let seg_table: Vec<f64> = (0..13 * 6 * 6)
                .map(|_| rng.random_range(0.0..2.0))
                .collect();
            let seg = |c: Joint, cp: Option<usize>, pp: Option<usize>| {
                let k = c.index() * 36 + cp.map_or(5, |x| x) * 6 + pp.map_or(5, |x| x);
                (seg_table[k] < 1.8 || cp.is_none()).then_some(seg_table[k])
            };
            let (labels, cost) = solve(&o, seg);
            // Exhaustive.
            let mut best = f64::INFINITY;
            let sizes: Vec<usize> = o.values().map(JointOptions::len).collect();
            let mut idx = JointMap::splat(0usize);
            loop {
                let pts: JointMap<Option<usize>> = JointMap::from_fn(|j| o[j].point(idx[j]));
                let mut used: Vec<usize> = pts.values().flatten().copied().collect();
                let n = used.len();
                used.sort_unstable();
                used.dedup();
                if used.len() == n {
                    let mut c: f64 = Joint::ALL.into_iter().map(|j| o[j].cost(idx[j])).sum();
                    for j in Joint::ALL {
                        if let Some(p) = j.parent() {
                            c += seg(j, pts[j], pts[p]).unwrap_or(f64::INFINITY);
                        }
                    }
                    best = best.min(c);
                }
                let mut k = 0;
                while k < 13 {
                    let jk = Joint::ALL[k];
                    idx[jk] += 1;
                    if idx[jk] < sizes[k] {
                        break;
                    }
                    idx[jk] = 0;
                    k += 1;
                }
                if k == 13 {
                    break;
                }
            }
            assert!(
                (cost - best).abs() < 1e-9,
                "solve {cost} exhaustive {best} {labels:?}"
            );
        }
    }
}
