//! A skeleton solved from the 13 joints: root at the hip; hip -> chest ->
//! head; chest -> shoulders -> elbows -> hands; hip -> knees -> feet.
//!
//! The 13 markers sit on the skin, not at the joint centres: the shoulder
//! marker on top of the shoulder, the one hip marker in front of the
//! pelvis. So the arms and legs hang from joint centres, nodes of their own
//! (`left_shoulder_centre`, `left_hip`, ...) fixed in the chest's or the
//! pelvis's frame; [`Skeleton::fitted`] finds them from a take as the points
//! the elbow and the knee keep a constant distance from (a least-squares
//! sphere fit, the functional joint centre of gait labs); without a take
//! they sit at the markers. The shoulder markers hang rigidly from the chest.
//! A hidden torso marker is filled in from the other three (the torso is
//! rigid); a hidden elbow or knee from its hand or foot (two-bone IK).
//!
//! Offsets come from the rest pose (the matched T-pose). Every aiming node
//! turns its bone straight at the measured child each frame, so forward
//! kinematics gives every joint's direction exactly and only the bone
//! lengths are fixed. The hip (upright: one hip marker cannot show the
//! pelvis tilting; turned across the shoulders) and the chest (up to the
//! head, across the shoulders) carry a full orientation that the bones
//! below inherit, so the body's twist reads naturally in an animation tool.
//! The spine bends about a pivot fitted like the joint centres.

use mimikry_protocol::{JOINT_NAMES, joint};
use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, UnitQuaternion, Vector3, Vector4};

use crate::ExportError;

/// How a node's orientation is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// The hip: upright, turned across the shoulders (one hip marker shows
    /// no tilt of the pelvis).
    Pelvis,
    /// The chest: up to the head, across the shoulders.
    Thorax,
    /// Aimed at joint `.0` (the smallest turn from where the parent points it).
    Aim(usize),
    /// Keeps its parent's orientation (hands, feet, head, shoulder markers).
    Leaf,
}

/// Where a node sits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// At one of the 13 joints (markers).
    Joint(usize),
    /// At joint centre `.0` of [`CENTRES`].
    Centre(usize),
}

/// One node of the hierarchy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Node {
    /// BVH joint name.
    pub name: &'static str,
    /// Parent node (None for the root).
    pub parent: Option<usize>,
    /// Where it sits.
    pub at: Anchor,
    /// How its orientation is found.
    pub rule: Rule,
}

const fn node(name: &'static str, parent: Option<usize>, at: Anchor, rule: Rule) -> Node {
    Node {
        name,
        parent,
        at,
        rule,
    }
}

const fn j(joint: usize) -> Anchor {
    Anchor::Joint(joint)
}

/// A joint centre: which node's frame holds it, which joint swings about it,
/// and the marker it sits at without a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Centre {
    /// The node whose orientation carries it (chest or hip).
    pub frame_node: usize,
    /// The joint that keeps a constant distance from it.
    pub swinging: usize,
    /// Where it is without a fit.
    pub marker: usize,
}

/// Shoulders (in the chest's frame), hips and the spine's pivot (in the
/// pelvis's frame).
pub const CENTRES: [Centre; 5] = [
    Centre {
        frame_node: 2,
        swinging: joint::LEFT_ELBOW,
        marker: joint::LEFT_SHOULDER,
    },
    Centre {
        frame_node: 2,
        swinging: joint::RIGHT_ELBOW,
        marker: joint::RIGHT_SHOULDER,
    },
    Centre {
        frame_node: 0,
        swinging: joint::LEFT_KNEE,
        marker: joint::HIP,
    },
    Centre {
        frame_node: 0,
        swinging: joint::RIGHT_KNEE,
        marker: joint::HIP,
    },
    Centre {
        frame_node: 0,
        swinging: joint::CHEST,
        marker: joint::HIP,
    },
];

/// The hierarchy, parents before children (depth first, BVH order).
pub const NODES: [Node; 19] = [
    node("hip", None, j(joint::HIP), Rule::Pelvis),
    node("spine", Some(0), Anchor::Centre(4), Rule::Aim(joint::CHEST)),
    node("chest", Some(1), j(joint::CHEST), Rule::Thorax),
    node("neck", Some(2), j(joint::CHEST), Rule::Aim(joint::HEAD)),
    node("head", Some(3), j(joint::HEAD), Rule::Leaf),
    node(
        "left_shoulder",
        Some(2),
        j(joint::LEFT_SHOULDER),
        Rule::Leaf,
    ),
    node(
        "left_shoulder_centre",
        Some(2),
        Anchor::Centre(0),
        Rule::Aim(joint::LEFT_ELBOW),
    ),
    node(
        "left_elbow",
        Some(6),
        j(joint::LEFT_ELBOW),
        Rule::Aim(joint::LEFT_HAND),
    ),
    node("left_hand", Some(7), j(joint::LEFT_HAND), Rule::Leaf),
    node(
        "right_shoulder",
        Some(2),
        j(joint::RIGHT_SHOULDER),
        Rule::Leaf,
    ),
    node(
        "right_shoulder_centre",
        Some(2),
        Anchor::Centre(1),
        Rule::Aim(joint::RIGHT_ELBOW),
    ),
    node(
        "right_elbow",
        Some(10),
        j(joint::RIGHT_ELBOW),
        Rule::Aim(joint::RIGHT_HAND),
    ),
    node("right_hand", Some(11), j(joint::RIGHT_HAND), Rule::Leaf),
    node(
        "left_hip",
        Some(0),
        Anchor::Centre(2),
        Rule::Aim(joint::LEFT_KNEE),
    ),
    node(
        "left_knee",
        Some(13),
        j(joint::LEFT_KNEE),
        Rule::Aim(joint::LEFT_FOOT),
    ),
    node("left_foot", Some(14), j(joint::LEFT_FOOT), Rule::Leaf),
    node(
        "right_hip",
        Some(0),
        Anchor::Centre(3),
        Rule::Aim(joint::RIGHT_KNEE),
    ),
    node(
        "right_knee",
        Some(16),
        j(joint::RIGHT_KNEE),
        Rule::Aim(joint::RIGHT_FOOT),
    ),
    node("right_foot", Some(17), j(joint::RIGHT_FOOT), Rule::Leaf),
];

/// 13 joint positions, metres, world frame (Z up), docs/design.md's order.
pub type Pose = [Point3<f64>; 13];

/// A frame's joints: None where the joint was not measured.
pub type Partial = [Option<Point3<f64>>; 13];

/// The joints of a frame that were measured in it.
pub fn measured(joints: &[mimikry_protocol::JointSample; 13]) -> Partial {
    joints.map(|j| j.measured.then(|| Point3::from(j.position_m)))
}

/// All 13 joints, if every one was measured.
pub fn complete(frame: &Partial) -> Option<Pose> {
    frame
        .iter()
        .all(Option::is_some)
        .then(|| frame.map(|p| p.unwrap_or_else(Point3::origin)))
}

/// An orthonormal frame with Z along `up` and X along `across` made
/// perpendicular to it; None when they are parallel or zero.
fn frame(up: Vector3<f64>, across: Vector3<f64>) -> Option<Matrix3<f64>> {
    let z = up.try_normalize(1e-9)?;
    let x = (across - z * across.dot(&z)).try_normalize(1e-9)?;
    let y = z.cross(&x);
    Some(Matrix3::from_columns(&[x, y, z]))
}

fn pelvis_frame(p: &Partial) -> Option<Matrix3<f64>> {
    frame(
        Vector3::z(),
        p[joint::LEFT_SHOULDER]? - p[joint::RIGHT_SHOULDER]?,
    )
}

/// The frame of node `frame_node` (0 pelvis, 2 thorax) and its origin.
fn segment_frame(frame_node: usize, p: &Partial) -> Option<(Matrix3<f64>, Point3<f64>)> {
    if frame_node == 0 {
        Some((pelvis_frame(p)?, p[joint::HIP]?))
    } else {
        Some((thorax_frame(p)?, p[joint::CHEST]?))
    }
}

/// How far a joint must swing for its centre to be fitted (10 degrees from
/// its mean direction).
const MIN_SWING_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The centre a joint swings about, from its places `points` in the
/// parent's frame; `near` (the marker the centre replaces) decides where
/// along the axis a swing in one plane leaves it (any point of that axis
/// keeps the same distance from the whole arc). None when the points do not
/// pin a centre down: too few, too little swing, not a sphere.
fn fit_centre(points: &[Vector3<f64>], near: &Vector3<f64>) -> Option<Vector3<f64>> {
    if points.len() < 30 {
        return None;
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, q| a + q) / n;
    let cov = points.iter().fold(Matrix3::zeros(), |a, q| {
        a + (q - mean) * (q - mean).transpose()
    }) / n;
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (low, high) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[2]]);
    if high.max(0.0).sqrt() < 0.02 {
        return None; // it hardly moved
    }
    let centre = if low.max(0.0).sqrt() < 0.005 {
        // A swing in one plane: a circle in that plane, then along its axis
        // to the point nearest `near`.
        let normal: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
        let e1: Vector3<f64> = eig.eigenvectors.column(order[2]).into();
        let e2 = normal.cross(&e1);
        let mut ata = Matrix3::zeros();
        let mut atb = Vector3::zeros();
        for q in points {
            let (x, y) = ((q - mean).dot(&e1), (q - mean).dot(&e2));
            let row = Vector3::new(2.0 * x, 2.0 * y, 1.0);
            ata += row * row.transpose();
            atb += row * (x * x + y * y);
        }
        let sol = ata.try_inverse()? * atb;
        let in_plane = mean + e1 * sol[0] + e2 * sol[1];
        in_plane + normal * (near - in_plane).dot(&normal)
    } else {
        // |q - c|^2 = r^2  <=>  2 q.c + (r^2 - |c|^2) = |q|^2, linear in (c, k).
        let mut ata = Matrix4::zeros();
        let mut atb = Vector4::zeros();
        for q in points {
            let row = Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0);
            ata += row * row.transpose();
            atb += row * q.norm_squared();
        }
        let x = ata.try_inverse()? * atb;
        Vector3::new(x[0], x[1], x[2])
    };
    let radii: Vec<f64> = points.iter().map(|q| (q - centre).norm()).collect();
    let r = radii.iter().sum::<f64>() / n;
    let rms = (radii.iter().map(|d| (d - r).powi(2)).sum::<f64>() / n).sqrt();
    let dir_mean = points
        .iter()
        .filter_map(|q| (q - centre).try_normalize(1e-9))
        .fold(Vector3::zeros(), |a, d| a + d)
        .try_normalize(1e-9)?;
    let spread = points
        .iter()
        .filter_map(|q| (q - centre).try_normalize(1e-9))
        .map(|d| d.dot(&dir_mean).clamp(-1.0, 1.0).acos())
        .fold(0.0, f64::max);
    let ok = centre.iter().all(|v| v.is_finite())
        && (0.1..1.0).contains(&r)
        && rms < 0.01
        && spread > MIN_SWING_RAD;
    ok.then_some(centre)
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
    /// Each node's place in the rest pose, metres.
    rest_at: [Point3<f64>; 19],
    rest: Pose,
    rest_pelvis: Matrix3<f64>,
    rest_thorax: Matrix3<f64>,
    /// Which joint centres came from a fit.
    pub fitted_centres: [bool; 5],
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
    /// The skeleton of `rest` (the matched T-pose), joint centres at the
    /// markers.
    pub fn new(rest: &Pose) -> Result<Skeleton, ExportError> {
        Skeleton::with_centres(rest, [None; 5])
    }

    /// The skeleton of `rest` with joint centres fitted to `frames` (a
    /// take): each centre is the point, fixed in its chest or pelvis frame,
    /// that its elbow, knee or chest keeps a constant distance from. A centre the
    /// take cannot pin down (too few frames, too little motion) stays at
    /// its marker.
    pub fn fitted(rest: &Pose, frames: &[Partial]) -> Result<Skeleton, ExportError> {
        let centres = CENTRES.map(|c| {
            let mut local = Vec::new();
            let mut near = Vector3::zeros();
            for f in frames {
                let Some((m, o)) = segment_frame(c.frame_node, f) else {
                    continue;
                };
                let (Some(swinging), Some(marker)) = (f[c.swinging], f[c.marker]) else {
                    continue;
                };
                local.push(m.transpose() * (swinging - o));
                near += m.transpose() * (marker - o);
            }
            let near = near / local.len().max(1) as f64;
            fit_centre(&local, &near)
        });
        Skeleton::with_centres(rest, centres)
    }

    fn with_centres(
        rest: &Pose,
        centres_local: [Option<Vector3<f64>>; 5],
    ) -> Result<Skeleton, ExportError> {
        let bad = |parent, child| ExportError::DegenerateRest { parent, child };
        let all = rest.map(Some);
        let rest_pelvis = pelvis_frame(&all).ok_or(bad("hip", "left_shoulder"))?;
        let rest_thorax = thorax_frame(&all).ok_or(bad("chest", "head"))?;
        let centre_at = |k: usize| -> Point3<f64> {
            let c = CENTRES[k];
            match centres_local[k] {
                Some(local) => {
                    let (m, o) = if c.frame_node == 0 {
                        (rest_pelvis, rest[joint::HIP])
                    } else {
                        (rest_thorax, rest[joint::CHEST])
                    };
                    o + m * local
                }
                None => rest[c.marker],
            }
        };
        let rest_at: [Point3<f64>; 19] = std::array::from_fn(|i| match NODES[i].at {
            Anchor::Joint(jt) => rest[jt],
            Anchor::Centre(k) => centre_at(k),
        });
        for (i, n) in NODES.iter().enumerate() {
            if let Rule::Aim(child) = n.rule
                && (rest[child] - rest_at[i]).norm() < 1e-6
            {
                return Err(bad(n.name, JOINT_NAMES[child]));
            }
        }
        let offsets = std::array::from_fn(|i| match NODES[i].parent {
            Some(p) => rest_at[i] - rest_at[p],
            None => Vector3::zeros(),
        });
        Ok(Skeleton {
            offsets,
            rest_at,
            rest: *rest,
            rest_pelvis,
            rest_thorax,
            fitted_centres: centres_local.map(|c| c.is_some()),
        })
    }

    /// Solves one frame. A hidden elbow or knee whose hand or foot was
    /// measured is placed by two-bone inverse kinematics (bending as last
    /// frame). Where a rotation cannot be found otherwise (a joint it needs
    /// was not measured, or the spine lies along the shoulder line) the node
    /// keeps its rotation relative to its parent from `previous`; an
    /// unmeasured hip keeps the previous root position.
    pub fn solve(&self, pose: &Partial, previous: Option<&Solved>) -> Solved {
        let filled = self.fill_torso(pose);
        let pose = &filled;
        let mut global = [UnitQuaternion::identity(); 19];
        let mut local = [UnitQuaternion::identity(); 19];
        let root_m = pose[joint::HIP]
            .or(previous.map(|s| s.root_m))
            .unwrap_or(self.rest[joint::HIP]);
        // Where each node is this frame (forward kinematics so far): bones
        // aim from there, so a fixed length never bends a direction.
        let mut at = [root_m; 19];
        // Last frame's joints, worked out only if a hidden joint needs them.
        let mut before: Option<Option<Pose>> = None;
        for (i, n) in NODES.iter().enumerate() {
            let parent = n.parent.map_or(UnitQuaternion::identity(), |p| global[p]);
            if let Some(p) = n.parent {
                at[i] = at[p] + parent * self.offsets[i];
            }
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
                    let rest_dir = self.rest[child] - self.rest_at[i];
                    let target = pose[child].or_else(|| {
                        let last = before.get_or_insert_with(|| previous.map(|s| self.forward(s)));
                        self.two_bone(i, child, pose, &at[i], last.as_ref())
                    });
                    match target {
                        Some(c) if (c - at[i]).norm() > 1e-9 => {
                            Some(swing(&(parent * rest_dir), &(c - at[i])) * parent)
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
        Solved { root_m, local }
    }

    /// The torso's markers (chest, head, shoulders) move together: one of
    /// them hidden while the other three are seen is put where the rest
    /// pose's torso, fitted to those three (Kabsch), has it.
    fn fill_torso(&self, pose: &Partial) -> Partial {
        const TORSO: [usize; 4] = [
            joint::CHEST,
            joint::HEAD,
            joint::LEFT_SHOULDER,
            joint::RIGHT_SHOULDER,
        ];
        let mut out = *pose;
        let missing: Vec<usize> = TORSO
            .iter()
            .copied()
            .filter(|&t| pose[t].is_none())
            .collect();
        let [hidden] = missing[..] else {
            return out;
        };
        let seen: Vec<usize> = TORSO.iter().copied().filter(|&t| t != hidden).collect();
        let centroid = |pts: &[Point3<f64>]| {
            pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len() as f64
        };
        let rest: Vec<Point3<f64>> = seen.iter().map(|&t| self.rest[t]).collect();
        let now: Vec<Point3<f64>> = seen.iter().filter_map(|&t| pose[t]).collect();
        let (cr, cn) = (centroid(&rest), centroid(&now));
        let mut h = Matrix3::zeros();
        for (r, n) in rest.iter().zip(&now) {
            h += (r.coords - cr) * (n.coords - cn).transpose();
        }
        let svd = h.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return out;
        };
        let mut d = Matrix3::identity();
        if (v_t.transpose() * u.transpose()).determinant() < 0.0 {
            d[(2, 2)] = -1.0;
        }
        let r = v_t.transpose() * d * u.transpose();
        out[hidden] = Some(Point3::from(r * (self.rest[hidden].coords - cr) + cn));
        out
    }

    /// Where hidden joint `child` (aimed at from node `i`, at `start`) must
    /// be for its own measured child to be reached: two-bone inverse
    /// kinematics, bending in the plane the limb bent in last frame.
    fn two_bone(
        &self,
        i: usize,
        child: usize,
        pose: &Partial,
        start: &Point3<f64>,
        before: Option<&Pose>,
    ) -> Option<Point3<f64>> {
        let mid = NODES
            .iter()
            .position(|n| n.parent == Some(i) && n.at == Anchor::Joint(child))?;
        let Rule::Aim(end_joint) = NODES[mid].rule else {
            return None;
        };
        let end = NODES
            .iter()
            .position(|n| n.parent == Some(mid) && n.at == Anchor::Joint(end_joint))?;
        let target = pose[end_joint]?;
        let (l1, l2) = (self.offsets[mid].norm(), self.offsets[end].norm());
        let to = target - start;
        let d = to.norm().clamp(1e-6, l1 + l2 - 1e-9);
        let u = to.try_normalize(1e-9)?;
        let bend = before.map_or(Vector3::z(), |b| b[child] - start);
        let v = (bend - u * bend.dot(&u)).try_normalize(1e-9)?;
        let a = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
        let h = (l1 * l1 - a * a).max(0.0).sqrt();
        Some(start + u * a + v * h)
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
            // The spine, neck and chest nodes share their joint's place.
            if let Anchor::Joint(jt) = n.at {
                pose[jt] = at[i];
            }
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

    #[test]
    fn fitted_centres_follow_a_marker_above_the_joint() {
        // A shoulder marker 6 cm above the true shoulder joint; the elbow
        // swings about the joint: the fit finds the joint, and forward
        // kinematics then keeps every arm joint.
        let rest = tpose();
        let joint_centre = rest[joint::LEFT_SHOULDER] - Vector3::new(0.0, 0.0, 0.06);
        let upper = (rest[joint::LEFT_ELBOW] - joint_centre).norm();
        let fore = (rest[joint::LEFT_HAND] - rest[joint::LEFT_ELBOW]).norm();
        let mut frames: Vec<Partial> = Vec::new();
        for k in 0..120 {
            let a = f64::from(k) / 120.0 * 2.0;
            let b = f64::from(k % 17) / 17.0 - 0.5;
            let dir = Vector3::new(b.sin() * a.cos(), a.cos() * b.cos(), -a.sin()).normalize();
            let mut p = rest;
            p[joint::LEFT_ELBOW] = joint_centre + dir * upper;
            p[joint::LEFT_HAND] = p[joint::LEFT_ELBOW] + dir * fore;
            frames.push(p.map(Some));
        }
        let sk = Skeleton::fitted(&rest, &frames).unwrap();
        assert!(sk.fitted_centres[0], "left shoulder centre fitted");
        let mut previous = None;
        for f in &frames {
            let s = sk.solve(f, previous.as_ref());
            let back = sk.forward(&s);
            for jt in [joint::LEFT_SHOULDER, joint::LEFT_ELBOW, joint::LEFT_HAND] {
                let e = (back[jt] - f[jt].unwrap()).norm();
                assert!(e < 1e-6, "{}: {e}", JOINT_NAMES[jt]);
            }
            previous = Some(s);
        }
    }
}
