//! A skeleton solved from the 13 joints: root at the hip; hip -> chest ->
//! head; chest -> shoulders -> elbows -> hands; hip -> knees -> feet.
//!
//! Segment offsets come from a rest pose (the matched T-pose). Every bone is
//! aimed exactly at its child each frame (a joint with several children gets
//! one zero-length aiming joint per child: `spine`, `neck`, `*_collar`,
//! `*_hip`), so forward kinematics reproduces every joint's direction from
//! its parent and only the segment lengths are the rest pose's. The hip and
//! the chest also carry a full orientation (up along the spine, across the
//! shoulders / knees), which the aiming joints below them inherit, so the
//! twist of the body reads naturally in an animation tool.

use mimikry_protocol::{JOINT_NAMES, joint};
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

use crate::ExportError;

/// How a node's orientation is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// The hip: up to the chest, across the shoulders and knees.
    Pelvis,
    /// The chest: up to the head, across the shoulders.
    Thorax,
    /// Aimed at joint `.0` (the smallest turn from where the parent points it).
    Aim(usize),
    /// Keeps its parent's orientation (hands, feet, head).
    Leaf,
}

/// One node of the BVH hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    /// BVH joint name.
    pub name: &'static str,
    /// Parent node (None for the root).
    pub parent: Option<usize>,
    /// Which of the 13 joints it sits at.
    pub at: usize,
    /// How its orientation is found.
    pub rule: Rule,
}

const fn node(name: &'static str, parent: Option<usize>, at: usize, rule: Rule) -> Node {
    Node {
        name,
        parent,
        at,
        rule,
    }
}

/// The hierarchy, parents before children (depth first, BVH order).
pub const NODES: [Node; 19] = [
    node("hip", None, joint::HIP, Rule::Pelvis),
    node("spine", Some(0), joint::HIP, Rule::Aim(joint::CHEST)),
    node("chest", Some(1), joint::CHEST, Rule::Thorax),
    node("neck", Some(2), joint::CHEST, Rule::Aim(joint::HEAD)),
    node("head", Some(3), joint::HEAD, Rule::Leaf),
    node(
        "left_collar",
        Some(2),
        joint::CHEST,
        Rule::Aim(joint::LEFT_SHOULDER),
    ),
    node(
        "left_shoulder",
        Some(5),
        joint::LEFT_SHOULDER,
        Rule::Aim(joint::LEFT_ELBOW),
    ),
    node(
        "left_elbow",
        Some(6),
        joint::LEFT_ELBOW,
        Rule::Aim(joint::LEFT_HAND),
    ),
    node("left_hand", Some(7), joint::LEFT_HAND, Rule::Leaf),
    node(
        "right_collar",
        Some(2),
        joint::CHEST,
        Rule::Aim(joint::RIGHT_SHOULDER),
    ),
    node(
        "right_shoulder",
        Some(9),
        joint::RIGHT_SHOULDER,
        Rule::Aim(joint::RIGHT_ELBOW),
    ),
    node(
        "right_elbow",
        Some(10),
        joint::RIGHT_ELBOW,
        Rule::Aim(joint::RIGHT_HAND),
    ),
    node("right_hand", Some(11), joint::RIGHT_HAND, Rule::Leaf),
    node("left_hip", Some(0), joint::HIP, Rule::Aim(joint::LEFT_KNEE)),
    node(
        "left_knee",
        Some(13),
        joint::LEFT_KNEE,
        Rule::Aim(joint::LEFT_FOOT),
    ),
    node("left_foot", Some(14), joint::LEFT_FOOT, Rule::Leaf),
    node(
        "right_hip",
        Some(0),
        joint::HIP,
        Rule::Aim(joint::RIGHT_KNEE),
    ),
    node(
        "right_knee",
        Some(16),
        joint::RIGHT_KNEE,
        Rule::Aim(joint::RIGHT_FOOT),
    ),
    node("right_foot", Some(17), joint::RIGHT_FOOT, Rule::Leaf),
];

/// 13 joint positions, metres, world frame (Z up), DESIGN.md's order.
pub type Pose = [Point3<f64>; 13];

/// A frame's joints: None where the joint was not measured.
pub type Partial = [Option<Point3<f64>>; 13];

/// An orthonormal frame with Z along `up` and X along `across` made
/// perpendicular to it; None when they are parallel or zero.
fn frame(up: Vector3<f64>, across: Vector3<f64>) -> Option<Matrix3<f64>> {
    let z = up.try_normalize(1e-9)?;
    let x = (across - z * across.dot(&z)).try_normalize(1e-9)?;
    let y = z.cross(&x);
    Some(Matrix3::from_columns(&[x, y, z]))
}

fn pelvis_frame(p: &Partial) -> Option<Matrix3<f64>> {
    let across = (p[joint::LEFT_SHOULDER]? - p[joint::RIGHT_SHOULDER]?)
        + (p[joint::LEFT_KNEE]? - p[joint::RIGHT_KNEE]?);
    frame(p[joint::CHEST]? - p[joint::HIP]?, across)
}

fn thorax_frame(p: &Partial) -> Option<Matrix3<f64>> {
    frame(
        p[joint::HEAD]? - p[joint::CHEST]?,
        p[joint::LEFT_SHOULDER]? - p[joint::RIGHT_SHOULDER]?,
    )
}

/// The smallest rotation turning direction `a` into direction `b`.
fn swing(a: &Vector3<f64>, b: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(a, b).unwrap_or_else(|| {
        // Opposite directions: half a turn about any perpendicular axis.
        let axis = a
            .cross(&Vector3::x())
            .try_normalize(1e-9)
            .unwrap_or(Vector3::y());
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), std::f64::consts::PI)
    })
}

/// The solved skeleton: rest offsets and the rest pose's frames.
#[derive(Debug, Clone)]
pub struct Skeleton {
    /// Each node's offset from its parent in the rest pose, metres, world axes.
    pub offsets: [Vector3<f64>; 19],
    rest: Pose,
    rest_pelvis: Matrix3<f64>,
    rest_thorax: Matrix3<f64>,
}

/// One frame's solution.
#[derive(Debug, Clone, PartialEq)]
pub struct Solved {
    /// The root's position, metres, world frame.
    pub root_m: Point3<f64>,
    /// Each node's rotation relative to its parent (the root's relative to
    /// the world), world axes.
    pub local: [UnitQuaternion<f64>; 19],
}

impl Skeleton {
    /// The skeleton of `rest` (the matched T-pose).
    pub fn new(rest: &Pose) -> Result<Skeleton, ExportError> {
        for n in NODES.iter().skip(1) {
            if let Rule::Aim(child) = n.rule
                && (rest[child] - rest[n.at]).norm() < 1e-6
            {
                return Err(ExportError::DegenerateRest {
                    parent: JOINT_NAMES[n.at],
                    child: JOINT_NAMES[child],
                });
            }
        }
        let offsets = std::array::from_fn(|i| match NODES[i].parent {
            Some(p) => rest[NODES[i].at] - rest[NODES[p].at],
            None => Vector3::zeros(),
        });
        let bad = |parent, child| ExportError::DegenerateRest { parent, child };
        let all = rest.map(Some);
        Ok(Skeleton {
            offsets,
            rest: *rest,
            rest_pelvis: pelvis_frame(&all).ok_or(bad("hip", "chest"))?,
            rest_thorax: thorax_frame(&all).ok_or(bad("chest", "head"))?,
        })
    }

    /// Solves one frame. Where a rotation cannot be found this frame (a
    /// joint it needs was not measured, or the spine lies along the shoulder
    /// line) the node keeps its rotation relative to its parent from
    /// `previous`; an unmeasured hip keeps the previous root position.
    pub fn solve(&self, pose: &Partial, previous: Option<&Solved>) -> Solved {
        let mut global = [UnitQuaternion::identity(); 19];
        let mut local = [UnitQuaternion::identity(); 19];
        for (i, n) in NODES.iter().enumerate() {
            let parent = n.parent.map_or(UnitQuaternion::identity(), |p| global[p]);
            let from_frames = |now: Option<Matrix3<f64>>, rest: &Matrix3<f64>| {
                now.map(|m| {
                    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                        m * rest.transpose(),
                    ))
                })
            };
            let g = match n.rule {
                Rule::Pelvis => from_frames(pelvis_frame(pose), &self.rest_pelvis),
                Rule::Thorax => from_frames(thorax_frame(pose), &self.rest_thorax),
                Rule::Aim(child) => {
                    let rest_dir = self.rest[child] - self.rest[n.at];
                    match (pose[child], pose[n.at]) {
                        (Some(c), Some(a)) if (c - a).norm() > 1e-9 => {
                            Some(swing(&(parent * rest_dir), &(c - a)) * parent)
                        }
                        _ => None,
                    }
                }
                Rule::Leaf => Some(parent),
            };
            global[i] = g.unwrap_or_else(|| {
                // Undefined this frame: keep last frame's turn relative to the parent.
                parent * previous.map_or(UnitQuaternion::identity(), |s| s.local[i])
            });
            local[i] = parent.inverse() * global[i];
        }
        let root_m = pose[joint::HIP]
            .or(previous.map(|s| s.root_m))
            .unwrap_or(self.rest[joint::HIP]);
        Solved { root_m, local }
    }

    /// Forward kinematics: the 13 joint positions of a solved frame.
    pub fn forward(&self, s: &Solved) -> Pose {
        let mut global = [UnitQuaternion::identity(); 19];
        let mut at = [Point3::origin(); 19];
        for (i, n) in NODES.iter().enumerate() {
            match n.parent {
                None => {
                    global[i] = s.local[i];
                    at[i] = s.root_m;
                }
                Some(p) => {
                    global[i] = global[p] * s.local[i];
                    at[i] = at[p] + global[p] * self.offsets[i];
                }
            }
        }
        let mut pose = [Point3::origin(); 13];
        for (i, n) in NODES.iter().enumerate() {
            pose[n.at] = at[i];
        }
        pose
    }
}

/// A 1.75 m T-pose facing +X (left along +Y), for the crate's tests.
#[cfg(test)]
pub(crate) fn test_tpose() -> Pose {
    let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
    [
        p(0.0, 0.0, 1.70),
        p(0.0, 0.0, 1.40),
        p(0.0, 0.0, 1.00),
        p(0.0, 0.20, 1.45),
        p(0.0, 0.50, 1.45),
        p(0.0, 0.75, 1.45),
        p(0.0, -0.20, 1.45),
        p(0.0, -0.50, 1.45),
        p(0.0, -0.75, 1.45),
        p(0.0, 0.10, 0.50),
        p(0.0, 0.10, 0.05),
        p(0.0, -0.10, 0.50),
        p(0.0, -0.10, 0.05),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tpose() -> Pose {
        test_tpose()
    }

    #[test]
    fn forward_kinematics_reproduces_a_moved_pose_with_rest_lengths() {
        let rest = tpose();
        let sk = Skeleton::new(&rest).unwrap();
        // Turn the whole body, raise the left arm, bend the right knee.
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 1.1);
        let mut pose = rest.map(|q| Point3::from(turn * q.coords) + Vector3::new(0.3, -0.2, 0.0));
        pose[joint::LEFT_ELBOW] = pose[joint::LEFT_SHOULDER] + Vector3::new(0.0, 0.0, 0.30);
        pose[joint::LEFT_HAND] = pose[joint::LEFT_ELBOW] + Vector3::new(0.25, 0.0, 0.0);
        pose[joint::RIGHT_FOOT] = pose[joint::RIGHT_KNEE] + Vector3::new(-0.45, 0.0, 0.0);
        let s = sk.solve(&pose.map(Some), None);
        let back = sk.forward(&s);
        for j in 0..13 {
            let e = (back[j] - pose[j]).norm();
            assert!(e < 1e-9, "{}: {e}", JOINT_NAMES[j]);
        }
        // The rest pose solves to no rotation at all.
        let s0 = sk.solve(&rest.map(Some), None);
        for q in s0.local {
            assert!(q.angle() < 1e-9);
        }
    }

    #[test]
    fn an_unmeasured_limb_keeps_its_last_bend() {
        let rest = tpose();
        let sk = Skeleton::new(&rest).unwrap();
        let mut pose = rest;
        pose[joint::RIGHT_HAND] = pose[joint::RIGHT_ELBOW] + Vector3::new(0.0, 0.0, 0.25);
        let first = sk.solve(&pose.map(Some), None);
        let mut partial = pose.map(Some);
        partial[joint::RIGHT_HAND] = None;
        let second = sk.solve(&partial, Some(&first));
        let back = sk.forward(&second);
        assert!((back[joint::RIGHT_HAND] - pose[joint::RIGHT_HAND]).norm() < 1e-9);
    }

    #[test]
    fn a_collapsed_rest_pose_is_an_error() {
        let mut rest = tpose();
        rest[joint::LEFT_HAND] = rest[joint::LEFT_ELBOW];
        assert!(matches!(
            Skeleton::new(&rest),
            Err(ExportError::DegenerateRest {
                parent: "left_elbow",
                child: "left_hand"
            })
        ));
    }
}
