//! The body as capsules between joints, so a torso hides the markers behind it.
//!
//! The capsules are built from the 13 markers alone, so every motion source
//! (procedural, BVH, CSV) occludes the same way. Markers sit on the body's
//! surface; a marker is hidden from a camera when the line of sight, starting
//! a little off the marker (it may touch its own limb), passes through a capsule.

use nalgebra::{Point3, Vector3};

use crate::{Joint, Markers};

/// A capsule: all points within `radius_m` of the segment `a`..`b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// Segment start, metres.
    pub a: Point3<f64>,
    /// Segment end, metres.
    pub b: Point3<f64>,
    /// Radius, metres.
    pub radius_m: f64,
}

/// Distance along the line of sight skipped next to the marker, metres.
const CLEARANCE_M: f64 = 0.04;

/// The body's occluders for one frame.
#[derive(Debug, Clone)]
pub struct Body {
    /// The capsules.
    pub capsules: Vec<Capsule>,
}

/// `a`..`b` shortened by `ta` at `a` and `tb` at `b` (never past the middle).
fn inset(a: Point3<f64>, b: Point3<f64>, ta: f64, tb: f64) -> (Point3<f64>, Point3<f64>) {
    let d = b - a;
    let len = d.norm();
    if len < 1e-9 {
        return (a, b);
    }
    let u = d / len;
    let ta = ta.min(len * 0.45);
    let tb = tb.min(len * 0.45);
    (a + u * ta, b - u * tb)
}

impl Body {
    /// Capsules for the torso, head, upper and lower arms and legs.
    pub fn from_markers(m: &Markers) -> Body {
        let left = m[Joint::LeftShoulder.index()] - m[Joint::RightShoulder.index()];
        let left_h = Vector3::new(left.x, left.y, 0.0);
        let left_u = if left_h.norm() > 1e-6 {
            left_h.normalize()
        } else {
            Vector3::y()
        };
        let forward = left_u.cross(&Vector3::z());
        let mid_shoulder = Point3::from(
            (m[Joint::LeftShoulder.index()].coords + m[Joint::RightShoulder.index()].coords) / 2.0,
        );
        // The hip and chest markers sit in front of the body's axis.
        let pelvis = m[Joint::Hip.index()] - forward * 0.11;
        let neck = mid_shoulder - Vector3::z() * 0.10;
        let mut capsules = vec![
            // Torso, and a second, wider one across the shoulders.
            Capsule {
                a: pelvis + Vector3::z() * 0.05,
                b: neck - Vector3::z() * 0.05,
                radius_m: 0.10,
            },
            Capsule {
                a: neck - left_u * 0.08 - Vector3::z() * 0.10,
                b: neck + left_u * 0.08 - Vector3::z() * 0.10,
                radius_m: 0.09,
            },
            // Head.
            Capsule {
                a: m[Joint::Head.index()] - Vector3::z() * 0.18,
                b: m[Joint::Head.index()] - Vector3::z() * 0.10,
                radius_m: 0.08,
            },
        ];
        // Arms: the markers sit on the elbow and wrist, near the axis, so the
        // capsules stop short of them; a sight line within about 20 degrees
        // of the arm's axis is hidden by the arm, as it is on a real arm.
        let limbs = [
            (
                Joint::LeftShoulder.index(),
                Joint::LeftElbow.index(),
                0.04,
                0.10,
            ),
            (
                Joint::LeftElbow.index(),
                Joint::LeftHand.index(),
                0.035,
                0.09,
            ),
            (
                Joint::RightShoulder.index(),
                Joint::RightElbow.index(),
                0.04,
                0.10,
            ),
            (
                Joint::RightElbow.index(),
                Joint::RightHand.index(),
                0.035,
                0.09,
            ),
        ];
        for (from, to, r, gap) in limbs {
            let (a, b) = inset(m[from], m[to], gap, gap);
            capsules.push(Capsule { a, b, radius_m: r });
        }
        // Legs: thighs from the hip joints (beside the pelvis) to the knee
        // joints, shins from there to the ankles; knee and foot markers sit
        // about 5 cm in front of those joints.
        for (knee, foot, side) in [
            (Joint::LeftKnee.index(), Joint::LeftFoot.index(), 1.0),
            (Joint::RightKnee.index(), Joint::RightFoot.index(), -1.0),
        ] {
            let hip_joint = pelvis + left_u * (0.09 * side) - Vector3::z() * 0.05;
            let knee_joint = m[knee] - forward * 0.05;
            let ankle = m[foot] - forward * 0.05;
            // The thigh narrows towards the knee: stop it 4 cm above the joint.
            let (a, b) = inset(hip_joint, knee_joint, 0.0, 0.04);
            capsules.push(Capsule {
                a,
                b,
                radius_m: 0.06,
            });
            let (a, b) = inset(knee_joint, ankle, 0.0, 0.03);
            capsules.push(Capsule {
                a,
                b,
                radius_m: 0.045,
            });
        }
        Body { capsules }
    }

    /// Whether the line of sight from `marker` to `eye` passes through the body.
    pub fn hides(&self, marker: &Point3<f64>, eye: &Point3<f64>) -> bool {
        let d = eye - marker;
        let len = d.norm();
        if len <= CLEARANCE_M {
            return false;
        }
        let start = marker + d * (CLEARANCE_M / len);
        self.capsules
            .iter()
            .any(|c| segment_distance(&start, eye, &c.a, &c.b) < c.radius_m)
    }
}

/// Shortest distance between segments p0..p1 and q0..q1.
pub fn segment_distance(
    p0: &Point3<f64>,
    p1: &Point3<f64>,
    q0: &Point3<f64>,
    q1: &Point3<f64>,
) -> f64 {
    let u = p1 - p0;
    let v = q1 - q0;
    let w = p0 - q0;
    let a = u.dot(&u);
    let b = u.dot(&v);
    let c = v.dot(&v);
    let d = u.dot(&w);
    let e = v.dot(&w);
    let denom = a * c - b * b;
    let (mut s, mut t);
    if denom < 1e-12 * a.max(1e-12) * c.max(1e-12) {
        s = 0.0;
        t = if c > 1e-12 {
            (e / c).clamp(0.0, 1.0)
        } else {
            0.0
        };
    } else {
        s = ((b * e - c * d) / denom).clamp(0.0, 1.0);
        t = if c > 1e-12 {
            ((b * s + e) / c).clamp(0.0, 1.0)
        } else {
            0.0
        };
    }
    // Re-clamp s for the clamped t.
    if a > 1e-12 {
        s = ((t * b - d) / a).clamp(0.0, 1.0);
    }
    if c > 1e-12 {
        t = ((b * s + e) / c).clamp(0.0, 1.0);
    }
    ((p0 + u * s) - (q0 + v * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distances() {
        let o = Point3::origin();
        let d = segment_distance(
            &o,
            &Point3::new(1.0, 0.0, 0.0),
            &Point3::new(0.5, 1.0, -1.0),
            &Point3::new(0.5, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
        let d = segment_distance(
            &o,
            &Point3::new(1.0, 0.0, 0.0),
            &Point3::new(2.0, 0.0, 0.0),
            &Point3::new(3.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_torso_hides_the_chest_from_behind_only() {
        let m = crate::body::BodyPose::tpose().markers(1.75);
        let body = Body::from_markers(&m);
        let chest = m[Joint::Chest.index()];
        assert!(
            !body.hides(&chest, &Point3::new(3.0, 0.0, 2.2)),
            "seen from the front"
        );
        assert!(
            body.hides(&chest, &Point3::new(-3.0, 0.0, 2.2)),
            "hidden from behind"
        );
        let knee = m[Joint::LeftKnee.index()];
        assert!(!body.hides(&knee, &Point3::new(3.0, 0.5, 2.2)));
        assert!(body.hides(&knee, &Point3::new(-3.0, -0.5, 0.5)));
    }
}
