//! Model matching from the T-pose (thesis chapter 5.3.3), threeway points only.

use nalgebra::{Point3, Vector3};

use mimikry_body::{Joint, JointMap};

/// How far above the lowest marker a foot may be, metres.
const FEET_NEAR_LOWEST_M: f64 = 0.15;

/// Thresholds of the matching (the thesis's, with the stance and the arms
/// widened to how people stand).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchConfig {
    /// The pose the actor stands in to be matched.
    pub pose: StartPose,
    /// Largest height difference of a left/right pair (feet, knees, shoulders), metres.
    pub pair_height_tolerance_m: f64,
    /// Feet distance, metres (the thesis: 25 cm, DIN 33402's 95th
    /// percentile of adults; people stand from narrow to wide).
    pub feet_min_m: f64,
    /// Feet distance, metres (the thesis: 50 cm).
    pub feet_max_m: f64,
    /// Radius of the body cylinder between the feet, metres; at least half
    /// the feet's distance, so the knees of a wide stance are inside.
    pub cylinder_radius_m: f64,
    /// Highest knee, metres.
    pub knee_max_height_m: f64,
    /// Largest angle between a pair's axis (or an arm segment) and the feet axis, degrees.
    pub axis_tolerance_deg: f64,
    /// How far an arm hangs below horizontal in the T-pose, degrees (at
    /// most; up to `arm_slack_deg` above it is fine).
    pub tpose_arm_down_max_deg: f64,
    /// How far the arms hang below horizontal in the A-pose, degrees.
    pub apose_arm_down_deg: [f64; 2],
    /// Slack on every arm segment's slope, degrees: elbows are never quite
    /// straight, so the forearm hangs more or less than the upper arm.
    pub arm_slack_deg: f64,
}

/// The pose the actor stands in while the model is matched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartPose {
    /// Arms out sideways, up to `tpose_arm_down_max_deg` below horizontal.
    TPose,
    /// Arms out sideways and down, `apose_arm_down_deg` below horizontal.
    APose,
}

impl Default for MatchConfig {
    /// The thesis's steps and tolerances, with stances of 20 to 80 cm and
    /// arms within 25 degrees of horizontal as people stand a T-pose
    /// (feet 18 to 82 cm apart: 20 to 80 cm with a margin for the markers).
    fn default() -> Self {
        MatchConfig {
            pose: StartPose::TPose,
            pair_height_tolerance_m: 0.05,
            feet_min_m: 0.18,
            feet_max_m: 0.82,
            cylinder_radius_m: 0.25,
            knee_max_height_m: 0.60,
            axis_tolerance_deg: 30.0,
            tpose_arm_down_max_deg: 25.0,
            apose_arm_down_deg: [30.0, 50.0],
            arm_slack_deg: 15.0,
        }
    }
}

impl MatchConfig {
    /// The slopes an arm segment may have, degrees below horizontal.
    fn arm_down_range_deg(&self) -> (f64, f64) {
        let (lo, hi) = match self.pose {
            StartPose::TPose => (0.0, self.tpose_arm_down_max_deg),
            StartPose::APose => (self.apose_arm_down_deg[0], self.apose_arm_down_deg[1]),
        };
        (lo - self.arm_slack_deg, hi + self.arm_slack_deg)
    }
}

/// Why matching did not succeed this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchFailure {
    /// No pair of points like two feet.
    NoFeet,
    /// The two lowest markers are level, like feet, but too close together
    /// or too far apart.
    Stance {
        /// Their distance, millimetres.
        apart_mm: u32,
    },
    /// Nothing in the cylinder above the feet.
    NoHead,
    /// No pair of points like two knees.
    NoKnees,
    /// No shoulders with elbows and hands.
    NoArms,
    /// No chest between shoulders and knees.
    NoChest,
    /// No hip between chest and knees.
    NoHip,
    /// The left/right test was ambiguous.
    Sides,
    /// Fewer than 13 markers are seen by three cameras or more, and no
    /// T-pose is found with those seen by two.
    TooFewSeen {
        /// Markers seen by three cameras or more (threeway points).
        threeway: u8,
    },
    /// A T-pose is there only with joint `joint` (docs/design.md's order)
    /// from two cameras' rays, and its segments do not match their twins
    /// on the other side: likely a chance meeting of two rays.
    Unconfirmed {
        /// The joint's index.
        joint: u8,
    },
}

impl MatchFailure {
    /// A plain explanation for the user.
    pub fn explain(self) -> String {
        match self {
            MatchFailure::Stance { apart_mm } => {
                return format!(
                    "feet {} cm apart: stand with them 20 to 80 cm apart",
                    (apart_mm as f64 / 10.0).round()
                );
            }
            MatchFailure::TooFewSeen { threeway } => {
                return format!(
                    "only {threeway} of the 13 markers are seen by three cameras or more, \
                     and no T-pose is found with those seen by two"
                );
            }
            MatchFailure::Unconfirmed { joint } => {
                let name = mimikry_protocol::JOINT_NAMES
                    .get(usize::from(joint))
                    .map_or("a joint".to_string(), |n| n.replace('_', " "));
                return format!(
                    "{name} is seen by two cameras only and does not match the other side"
                );
            }
            MatchFailure::NoFeet => "no two feet 18 to 82 cm apart on the floor",
            MatchFailure::NoHead => "no head above the feet",
            MatchFailure::NoKnees => "no pair of knees",
            MatchFailure::NoArms => "arms not stretched out sideways",
            MatchFailure::NoChest => "no chest marker between shoulders and knees",
            MatchFailure::NoHip => "no hip marker between chest and knees",
            MatchFailure::Sides => "left and right could not be told apart",
        }
        .into()
    }
}

/// Angle between two lines (direction-agnostic), degrees, in the floor plane.
fn axis_angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let a = Vector3::new(a.x, a.y, 0.0);
    let b = Vector3::new(b.x, b.y, 0.0);
    let (na, nb) = (a.norm(), b.norm());
    if na < 1e-9 || nb < 1e-9 {
        return 90.0;
    }
    (a.dot(&b).abs() / (na * nb))
        .clamp(0.0, 1.0)
        .acos()
        .to_degrees()
}

/// Signed area of triangle (c, f, s) seen from above (Z up): positive when s
/// is on the left of the direction c -> f.
pub fn signed_area(c: &Point3<f64>, f: &Point3<f64>, s: &Point3<f64>) -> f64 {
    let u = f - c;
    let v = s - c;
    0.5 * (u.x * v.y - u.y * v.x)
}

/// Matches threeway points to the 13 joints from a T-pose. Returns the
/// index of the point for each joint, in the order of the joint names.
pub fn match_tpose(
    points: &[Point3<f64>],
    cfg: &MatchConfig,
) -> Result<JointMap<usize>, MatchFailure> {
    let n = points.len();
    let z = |i: usize| points[i].z;
    let mut by_height: Vec<usize> = (0..n).collect();
    by_height.sort_by(|&a, &b| z(a).total_cmp(&z(b)));
    // 1. Feet: the lowest pair at about the same height, 25..50 cm apart.
    let mut feet = None;
    let mut best = f64::INFINITY;
    let lowest = by_height.first().map_or(0.0, |&i| z(i));
    for (x, &i) in by_height.iter().enumerate() {
        // Any pair with i as its lower point sums to at least 2 z(i); and
        // feet stand on the floor, near the lowest marker (no elbow and
        // hand at one height pass for feet).
        if 2.0 * z(i) > best || z(i) > lowest + FEET_NEAR_LOWEST_M {
            break;
        }
        for &j in &by_height[x + 1..] {
            if z(j) - z(i) > cfg.pair_height_tolerance_m {
                break;
            }
            let d = (points[i] - points[j]).norm();
            if d >= cfg.feet_min_m && d <= cfg.feet_max_m && z(i) + z(j) < best {
                best = z(i) + z(j);
                feet = Some((i, j));
            }
        }
    }
    let Some((f1, f2)) = feet else {
        // Say how far apart the feet are when the two lowest markers are
        // level like feet.
        return Err(match by_height[..] {
            [a, b, ..] if z(b) - z(a) <= cfg.pair_height_tolerance_m => MatchFailure::Stance {
                apart_mm: ((points[a] - points[b]).norm() * 1000.0).round() as u32,
            },
            _ => MatchFailure::NoFeet,
        });
    };
    let feet_axis = points[f2] - points[f1];
    let centre = Point3::from((points[f1].coords + points[f2].coords) / 2.0);
    let radius = cfg.cylinder_radius_m.max(0.5 * feet_axis.norm());
    let in_cylinder = |i: usize| {
        let p = points[i];
        (p.x - centre.x).hypot(p.y - centre.y) <= radius && i != f1 && i != f2
    };
    let feet_top = z(f1).max(z(f2));
    // 2. Head: the highest point in the cylinder.
    let head = by_height
        .iter()
        .rev()
        .copied()
        .find(|&i| in_cylinder(i) && z(i) > feet_top)
        .ok_or(MatchFailure::NoHead)?;
    let mut taken = vec![false; n];
    for i in [f1, f2, head] {
        taken[i] = true;
    }
    let pair_like = |i: usize, j: usize| {
        (z(i) - z(j)).abs() <= cfg.pair_height_tolerance_m
            && axis_angle_deg(&(points[j] - points[i]), &feet_axis) <= cfg.axis_tolerance_deg
    };
    // 3. Knees: the lowest pair in the cylinder above the feet, at most 60 cm high.
    let knee_cands: Vec<usize> = by_height
        .iter()
        .copied()
        .filter(|&i| {
            in_cylinder(i) && !taken[i] && z(i) > feet_top && z(i) <= cfg.knee_max_height_m
        })
        .collect();
    let mut knees = None;
    'k: for (x, &i) in knee_cands.iter().enumerate() {
        for &j in &knee_cands[x + 1..] {
            if pair_like(i, j) {
                knees = Some((i, j));
                break 'k;
            }
        }
    }
    let (k1, k2) = knees.ok_or(MatchFailure::NoKnees)?;
    taken[k1] = true;
    taken[k2] = true;
    let knee_top = z(k1).max(z(k2));
    // 4. Shoulders, elbows, hands together; only if all six are found.
    let shoulder_cands: Vec<usize> = by_height
        .iter()
        .rev()
        .copied()
        .filter(|&i| in_cylinder(i) && !taken[i] && z(i) > knee_top)
        .collect();
    let (down_min, down_max) = cfg.arm_down_range_deg();
    let slope_fits = |from: usize, to: usize| {
        let v = points[to] - points[from];
        let down_deg = (-v.z).atan2(v.x.hypot(v.y)).to_degrees();
        (down_min..=down_max).contains(&down_deg)
    };
    let arm_step =
        |from: usize, away: Vector3<f64>, taken: &[bool], exclude: &[usize]| -> Option<usize> {
            (0..n)
                .filter(|&j| !taken[j] && !exclude.contains(&j))
                .filter(|&j| slope_fits(from, j))
                .filter(|&j| {
                    let v = points[j] - points[from];
                    v.dot(&away) > 0.0 && axis_angle_deg(&v, &feet_axis) <= cfg.axis_tolerance_deg
                })
                .min_by(|&a, &b| {
                    (points[a] - points[from])
                        .norm()
                        .total_cmp(&(points[b] - points[from]).norm())
                })
        };
    let mut arms = None;
    'arms: for (x, &s1) in shoulder_cands.iter().enumerate() {
        for &s2 in &shoulder_cands[x + 1..] {
            if !pair_like(s1, s2) {
                continue;
            }
            let out1 = points[s1] - points[s2];
            let out2 = -out1;
            let Some(e1) = arm_step(s1, out1, &taken, &[s1, s2]) else {
                continue;
            };
            let Some(e2) = arm_step(s2, out2, &taken, &[s1, s2, e1]) else {
                continue;
            };
            let Some(h1) = arm_step(e1, points[e1] - points[s1], &taken, &[s1, s2, e1, e2]) else {
                continue;
            };
            let Some(h2) = arm_step(e2, points[e2] - points[s2], &taken, &[s1, s2, e1, e2, h1])
            else {
                continue;
            };
            arms = Some([s1, e1, h1, s2, e2, h2]);
            break 'arms;
        }
    }
    let [s1, e1, h1, s2, e2, h2] = arms.ok_or(MatchFailure::NoArms)?;
    for i in [s1, e1, h1, s2, e2, h2] {
        taken[i] = true;
    }
    let shoulder_low = z(s1).min(z(s2));
    // 5. Chest below the shoulders and above the knees; hip below the chest.
    let chest = by_height
        .iter()
        .rev()
        .copied()
        .find(|&i| in_cylinder(i) && !taken[i] && z(i) < shoulder_low && z(i) > knee_top)
        .ok_or(MatchFailure::NoChest)?;
    taken[chest] = true;
    let hip = by_height
        .iter()
        .rev()
        .copied()
        .find(|&i| in_cylinder(i) && !taken[i] && z(i) < z(chest) && z(i) > knee_top)
        .ok_or(MatchFailure::NoHip)?;
    // 6. Left and right from the signed area, seen from above, with a point
    // in front of the chest.
    let c = points[chest];
    let fwd = ((c - points[s1]) + (c - points[s2])).normalize();
    let f = c + fwd;
    let side = |i: usize| signed_area(&c, &f, &points[i]);
    let order = |a: usize, b: usize| -> Result<(usize, usize), MatchFailure> {
        let (sa, sb) = (side(a), side(b));
        if sa > 0.0 && sb < 0.0 {
            Ok((a, b))
        } else if sb > 0.0 && sa < 0.0 {
            Ok((b, a))
        } else {
            Err(MatchFailure::Sides)
        }
    };
    let (ls, rs) = order(s1, s2)?;
    let ((le, lh), (re, rh)) = if ls == s1 {
        ((e1, h1), (e2, h2))
    } else {
        ((e2, h2), (e1, h1))
    };
    // Elbows and hands follow their shoulder, but must pass the test too.
    order(le, re)?;
    order(lh, rh)?;
    let (lk, rk) = order(k1, k2)?;
    let (lf, rf) = order(f1, f2)?;
    let mut out = JointMap::splat(0usize);
    out[Joint::Head] = head;
    out[Joint::Chest] = chest;
    out[Joint::Hip] = hip;
    out[Joint::LeftShoulder] = ls;
    out[Joint::LeftElbow] = le;
    out[Joint::LeftHand] = lh;
    out[Joint::RightShoulder] = rs;
    out[Joint::RightElbow] = re;
    out[Joint::RightHand] = rh;
    out[Joint::LeftKnee] = lk;
    out[Joint::LeftFoot] = lf;
    out[Joint::RightKnee] = rk;
    out[Joint::RightFoot] = rf;
    Ok(out)
}

/// The first joint flagged in `check` whose segments are not as long as
/// their twins' on the body's other side (within `tolerance_m`), if any: a
/// T-pose is symmetric, a chance meeting of rays taken for a joint is not.
/// A joint without a twin (head, chest, hip) must sit on the body's
/// midline: as far from the left shoulder as from the right.
pub fn first_unconfirmed(
    pose: &JointMap<Point3<f64>>,
    check: &JointMap<bool>,
    tolerance_m: f64,
) -> Option<Joint> {
    let d = |a: Joint, b: Joint| (pose[a] - pose[b]).norm();
    // Each side's segments, left then right.
    let pairs = [
        (
            (Joint::LeftShoulder, Joint::Chest),
            (Joint::RightShoulder, Joint::Chest),
        ),
        (
            (Joint::LeftShoulder, Joint::LeftElbow),
            (Joint::RightShoulder, Joint::RightElbow),
        ),
        (
            (Joint::LeftElbow, Joint::LeftHand),
            (Joint::RightElbow, Joint::RightHand),
        ),
        (
            (Joint::LeftKnee, Joint::Hip),
            (Joint::RightKnee, Joint::Hip),
        ),
        (
            (Joint::LeftKnee, Joint::LeftFoot),
            (Joint::RightKnee, Joint::RightFoot),
        ),
    ];
    Joint::ALL.into_iter().filter(|&j| check[j]).find(|&j| {
        let on = |(a, b): (Joint, Joint)| a == j || b == j;
        let pair_off = pairs
            .iter()
            .any(|&(l, r)| (on(l) || on(r)) && (d(l.0, l.1) - d(r.0, r.1)).abs() > tolerance_m);
        let off_midline = matches!(j, Joint::Head | Joint::Chest | Joint::Hip)
            && (d(j, Joint::LeftShoulder) - d(j, Joint::RightShoulder)).abs() > tolerance_m;
        pair_off || off_midline
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_sim::body::BodyPose;

    #[test]
    fn a_t_pose_is_confirmed_and_a_chance_point_is_not() {
        let pose = JointMap::from(BodyPose::tpose().markers(1.75));
        let all = JointMap::splat(true);
        assert_eq!(first_unconfirmed(&pose, &all, 0.05), None);
        // A left hand 10 cm beyond the real one: its forearm is longer
        // than the right one.
        let mut wrong = pose;
        wrong[Joint::LeftHand] +=
            (pose[Joint::LeftHand] - pose[Joint::LeftElbow]).normalize() * 0.1;
        let mut only = JointMap::splat(false);
        only[Joint::LeftHand] = true;
        assert_eq!(
            first_unconfirmed(&wrong, &only, 0.05),
            Some(Joint::LeftHand)
        );
        // Checked only where it matters: the right knee's segments do not
        // involve the left hand.
        only = JointMap::splat(false);
        only[Joint::RightKnee] = true;
        assert_eq!(first_unconfirmed(&wrong, &only, 0.05), None);
        // A hip 10 cm to one side of the midline.
        let mut hip = pose;
        hip[Joint::Hip] +=
            (pose[Joint::LeftShoulder] - pose[Joint::RightShoulder]).normalize() * 0.1;
        only = JointMap::splat(false);
        only[Joint::Hip] = true;
        assert_eq!(first_unconfirmed(&hip, &only, 0.05), Some(Joint::Hip));
        assert_eq!(
            MatchFailure::Unconfirmed {
                joint: Joint::LeftHand.index() as u8
            }
            .explain(),
            "left hand is seen by two cameras only and does not match the other side"
        );
    }
}
