//! Bone rotations of a humanoid model from the 13 markers (pure: glam only).
//!
//! As the thesis did with Sintel: the torso (hips, spine, chest) turns as the
//! frame of hip and shoulders turns, and the limbs and neck swing, root
//! first, so that each bone points the way its markers do. Rotations are
//! applied recursively: a bone's rotation is found after its parent's, as the
//! smallest turn from where the parent carried it to where its markers point,
//! so the model's own twist of each bone is kept. Works on any model whose
//! rest pose is known (the built-in mannequin or a glTF humanoid), in the
//! rig's own space (the caller converts world markers into it).

use bevy::math::{Affine3A, Mat3, Quat, Vec3};
use mimikry_body::{Joint, JointMap};
use serde::{Deserialize, Serialize};

/// The bones the markers drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Pelvis (the root of the humanoid).
    Hips,
    /// Lower spine.
    Spine,
    /// Upper spine (the shoulders hang from it).
    Chest,
    /// Neck.
    Neck,
    /// Head.
    Head,
    /// Left upper arm.
    LeftUpperArm,
    /// Left forearm.
    LeftLowerArm,
    /// Left hand.
    LeftHand,
    /// Right upper arm.
    RightUpperArm,
    /// Right forearm.
    RightLowerArm,
    /// Right hand.
    RightHand,
    /// Left thigh.
    LeftUpperLeg,
    /// Left shin.
    LeftLowerLeg,
    /// Left foot.
    LeftFoot,
    /// Right thigh.
    RightUpperLeg,
    /// Right shin.
    RightLowerLeg,
    /// Right foot.
    RightFoot,
}

impl Role {
    /// Every role, parents before children.
    pub const ALL: [Role; 17] = [
        Role::Hips,
        Role::Spine,
        Role::Chest,
        Role::Neck,
        Role::Head,
        Role::LeftUpperArm,
        Role::LeftLowerArm,
        Role::LeftHand,
        Role::RightUpperArm,
        Role::RightLowerArm,
        Role::RightHand,
        Role::LeftUpperLeg,
        Role::LeftLowerLeg,
        Role::LeftFoot,
        Role::RightUpperLeg,
        Role::RightLowerLeg,
        Role::RightFoot,
    ];

    /// The bone's name in Mixamo rigs (the default bone map).
    pub fn mixamo_name(self) -> &'static str {
        match self {
            Role::Hips => "mixamorig:Hips",
            Role::Spine => "mixamorig:Spine",
            Role::Chest => "mixamorig:Spine2",
            Role::Neck => "mixamorig:Neck",
            Role::Head => "mixamorig:Head",
            Role::LeftUpperArm => "mixamorig:LeftArm",
            Role::LeftLowerArm => "mixamorig:LeftForeArm",
            Role::LeftHand => "mixamorig:LeftHand",
            Role::RightUpperArm => "mixamorig:RightArm",
            Role::RightLowerArm => "mixamorig:RightForeArm",
            Role::RightHand => "mixamorig:RightHand",
            Role::LeftUpperLeg => "mixamorig:LeftUpLeg",
            Role::LeftLowerLeg => "mixamorig:LeftLeg",
            Role::LeftFoot => "mixamorig:LeftFoot",
            Role::RightUpperLeg => "mixamorig:RightUpLeg",
            Role::RightLowerLeg => "mixamorig:RightLeg",
            Role::RightFoot => "mixamorig:RightFoot",
        }
    }

    /// How the bone is aimed: the bone whose head it points at, and the
    /// markers it points from and to (`None` as `from`: from the bone's own
    /// head, for the thighs, whose joint has no marker).
    fn aim(self) -> Option<(Role, Option<Aim>, Aim)> {
        use Aim::Marker as M;
        Some(match self {
            Role::Neck => (Role::Head, Some(Aim::MidShoulders), M(Joint::Head)),
            Role::LeftUpperArm => (
                Role::LeftLowerArm,
                Some(M(Joint::LeftShoulder)),
                M(Joint::LeftElbow),
            ),
            Role::LeftLowerArm => (
                Role::LeftHand,
                Some(M(Joint::LeftElbow)),
                M(Joint::LeftHand),
            ),
            Role::RightUpperArm => (
                Role::RightLowerArm,
                Some(M(Joint::RightShoulder)),
                M(Joint::RightElbow),
            ),
            Role::RightLowerArm => (
                Role::RightHand,
                Some(M(Joint::RightElbow)),
                M(Joint::RightHand),
            ),
            Role::LeftUpperLeg => (Role::LeftLowerLeg, None, M(Joint::LeftKnee)),
            Role::LeftLowerLeg => (Role::LeftFoot, Some(M(Joint::LeftKnee)), M(Joint::LeftFoot)),
            Role::RightUpperLeg => (Role::RightLowerLeg, None, M(Joint::RightKnee)),
            Role::RightLowerLeg => (
                Role::RightFoot,
                Some(M(Joint::RightKnee)),
                M(Joint::RightFoot),
            ),
            _ => return None,
        })
    }
}

#[derive(Debug, Clone, Copy)]
enum Aim {
    Marker(Joint),
    MidShoulders,
}

/// One node of a model's hierarchy in its rest pose.
#[derive(Debug, Clone, PartialEq)]
pub struct RestBone {
    /// Index of the parent in the skeleton's list (parents come first).
    pub parent: Option<usize>,
    /// Translation relative to the parent.
    pub translation: Vec3,
    /// Rotation relative to the parent.
    pub rotation: Quat,
    /// Scale relative to the parent.
    pub scale: Vec3,
    /// The role the bone plays, if the markers drive it.
    pub role: Option<Role>,
}

/// Why a model cannot be driven.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RetargetError {
    /// A bone the solver needs is not in the model.
    #[error("the model has no bone for {role:?} (check [model.bones])")]
    MissingBone {
        /// The role without a bone.
        role: Role,
    },
    /// The hierarchy lists a child before its parent.
    #[error("bone {index} comes before its parent {parent}")]
    BadOrder {
        /// The bone.
        index: usize,
        /// Its parent.
        parent: usize,
    },
}

/// A model's rest pose, ready to be driven.
#[derive(Debug, Clone)]
pub struct RestSkeleton {
    bones: Vec<RestBone>,
    rest_world: Vec<Affine3A>,
    by_role: [Option<usize>; Role::ALL.len()],
    torso_rest: Quat,
    /// Hips to the middle of the upper arms in the rest pose, rig units.
    torso_length: f32,
}

/// The solved pose: each bone's local rotation, and the hips' local
/// translation.
#[derive(Debug, Clone, PartialEq)]
pub struct Posed {
    /// Local rotation of every bone, in the skeleton's order.
    pub rotations: Vec<Quat>,
    /// Local translation of the hips bone.
    pub hips_translation: Vec3,
    /// Index of the hips bone.
    pub hips: usize,
}

fn role_index(role: Role) -> usize {
    Role::ALL.iter().position(|r| *r == role).unwrap_or(0)
}

/// The rotation taking the world axes to a torso frame: z along `up`, x
/// along `right` (made perpendicular).
fn frame(up: Vec3, right: Vec3) -> Option<Quat> {
    let z = up.try_normalize()?;
    let x = (right - z * right.dot(z)).try_normalize()?;
    let y = z.cross(x);
    Some(Quat::from_mat3(&Mat3::from_cols(x, y, z)).normalize())
}

impl RestSkeleton {
    /// Checks the hierarchy and works out the rest pose's world transforms.
    pub fn new(bones: Vec<RestBone>) -> Result<RestSkeleton, RetargetError> {
        let mut rest_world: Vec<Affine3A> = Vec::with_capacity(bones.len());
        let mut by_role = [None; Role::ALL.len()];
        for (i, b) in bones.iter().enumerate() {
            let local =
                Affine3A::from_scale_rotation_translation(b.scale, b.rotation, b.translation);
            let world = match b.parent {
                Some(p) if p < i => rest_world[p] * local,
                Some(p) => {
                    return Err(RetargetError::BadOrder {
                        index: i,
                        parent: p,
                    });
                }
                None => local,
            };
            rest_world.push(world);
            if let Some(r) = b.role {
                by_role[role_index(r)].get_or_insert(i);
            }
        }
        for r in [
            Role::Hips,
            Role::LeftUpperArm,
            Role::RightUpperArm,
            Role::LeftLowerArm,
            Role::RightLowerArm,
            Role::LeftHand,
            Role::RightHand,
            Role::LeftUpperLeg,
            Role::RightUpperLeg,
            Role::LeftLowerLeg,
            Role::RightLowerLeg,
            Role::LeftFoot,
            Role::RightFoot,
        ] {
            if by_role[role_index(r)].is_none() {
                return Err(RetargetError::MissingBone { role: r });
            }
        }
        let pos = |r: Role| {
            by_role[role_index(r)]
                .map(|i| Vec3::from(rest_world[i].translation))
                .unwrap_or(Vec3::ZERO)
        };
        let mid = (pos(Role::LeftUpperArm) + pos(Role::RightUpperArm)) * 0.5;
        let up = mid - pos(Role::Hips);
        let right = pos(Role::RightUpperArm) - pos(Role::LeftUpperArm);
        let torso_rest = frame(up, right).unwrap_or(Quat::IDENTITY);
        Ok(RestSkeleton {
            bones,
            rest_world,
            by_role,
            torso_rest,
            torso_length: up.length(),
        })
    }

    /// The bones, in order.
    pub fn bones(&self) -> &[RestBone] {
        &self.bones
    }

    /// Rest pose world transform of every bone (rig space).
    pub fn rest_world(&self) -> &[Affine3A] {
        &self.rest_world
    }

    /// The bone playing `role`.
    pub fn bone(&self, role: Role) -> Option<usize> {
        self.by_role[role_index(role)]
    }

    /// Hips to the middle of the upper arms at rest, rig units (to scale the
    /// model to the actor).
    pub fn torso_length(&self) -> f32 {
        self.torso_length
    }

    /// Solves the pose for the markers (rig space; `None` = unknown). Without
    /// hip and both shoulders there is no torso frame and no pose.
    pub fn solve(&self, markers: &JointMap<Option<Vec3>>) -> Option<Posed> {
        let hip = markers[Joint::Hip]?;
        let ls = markers[Joint::LeftShoulder]?;
        let rs = markers[Joint::RightShoulder]?;
        let mid = (ls + rs) * 0.5;
        let torso = frame(mid - hip, rs - ls)? * self.torso_rest.inverse();
        let hips = self.bone(Role::Hips)?;
        let n = self.bones.len();
        let mut world_rot: Vec<Quat> = Vec::with_capacity(n);
        let mut world: Vec<Affine3A> = Vec::with_capacity(n);
        let mut rotations = Vec::with_capacity(n);
        let mut hips_translation = self.bones[hips].translation;
        for (i, b) in self.bones.iter().enumerate() {
            let (parent_rot, parent_world) = match b.parent {
                Some(p) => (world_rot[p], world[p]),
                None => (Quat::IDENTITY, Affine3A::IDENTITY),
            };
            let rest_rot = rotation_of(&self.rest_world[i]);
            let carried = (parent_rot * b.rotation).normalize();
            let w = match b.role {
                Some(Role::Hips | Role::Spine | Role::Chest) => (torso * rest_rot).normalize(),
                Some(role) => match role.aim() {
                    Some((child, from, to)) => {
                        let head = (parent_world
                            * Affine3A::from_scale_rotation_translation(
                                b.scale,
                                carried,
                                b.translation,
                            ))
                        .translation;
                        self.aimed(
                            i,
                            child,
                            carried,
                            rest_rot,
                            from,
                            to,
                            Vec3::from(head),
                            markers,
                            mid,
                        )
                        .unwrap_or(carried)
                    }
                    None => carried,
                },
                None => carried,
            };
            let mut translation = b.translation;
            if i == hips {
                // The hips sit on the hip marker.
                let target = parent_world.inverse().transform_point3(hip);
                translation = target;
                hips_translation = target;
            }
            let local = (parent_rot.inverse() * w).normalize();
            world_rot.push(w);
            world.push(
                parent_world
                    * Affine3A::from_scale_rotation_translation(b.scale, local, translation),
            );
            rotations.push(local);
        }
        Some(Posed {
            rotations,
            hips_translation,
            hips,
        })
    }

    #[expect(
        clippy::too_many_arguments,
        reason = "one bone's aim needs all of them; a struct would only rename them"
    )]
    fn aimed(
        &self,
        i: usize,
        child: Role,
        carried: Quat,
        rest_rot: Quat,
        from: Option<Aim>,
        to: Aim,
        head: Vec3,
        markers: &JointMap<Option<Vec3>>,
        mid: Vec3,
    ) -> Option<Quat> {
        let point = |a: Aim| match a {
            Aim::Marker(j) => markers[j],
            Aim::MidShoulders => Some(mid),
        };
        let c = self.bone(child)?;
        let rest_dir = Vec3::from(self.rest_world[c].translation - self.rest_world[i].translation);
        let carried_dir = (carried * rest_rot.inverse() * rest_dir).try_normalize()?;
        let from = match from {
            Some(a) => point(a)?,
            None => head,
        };
        let target = (point(to)? - from).try_normalize()?;
        Some((Quat::from_rotation_arc(carried_dir, target) * carried).normalize())
    }
}

fn rotation_of(a: &Affine3A) -> Quat {
    let (_, r, _) = a.to_scale_rotation_translation();
    r.normalize()
}

/// World (rig-space) positions of every bone's head for a solved pose.
pub fn forward(skeleton: &RestSkeleton, posed: &Posed) -> Vec<Vec3> {
    let mut world: Vec<Affine3A> = Vec::with_capacity(skeleton.bones.len());
    for (i, b) in skeleton.bones.iter().enumerate() {
        let t = if i == posed.hips {
            posed.hips_translation
        } else {
            b.translation
        };
        let local = Affine3A::from_scale_rotation_translation(b.scale, posed.rotations[i], t);
        let w = match b.parent {
            Some(p) => world[p] * local,
            None => local,
        };
        world.push(w);
    }
    world.iter().map(|w| Vec3::from(w.translation)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mannequin;

    /// A pose of the markers: the mannequin's T-pose turned by `yaw`, with
    /// the left arm raised forward and the right knee bent.
    fn markers(yaw: f32) -> JointMap<Option<Vec3>> {
        let q = Quat::from_rotation_z(yaw);
        let offset = Vec3::new(0.4, -0.2, 0.0);
        let p = |x: f32, y: f32, z: f32| Some(q * Vec3::new(x, y, z) + offset);
        let mut m = JointMap::from_fn(|_| None);
        m[Joint::Head] = p(0.0, 0.0, 1.62);
        m[Joint::Chest] = p(0.0, -0.1, 1.3);
        m[Joint::Hip] = p(0.0, 0.0, 0.95);
        m[Joint::LeftShoulder] = p(0.18, 0.0, 1.42);
        m[Joint::LeftElbow] = p(0.18, -0.28, 1.42);
        m[Joint::LeftHand] = p(0.18, -0.54, 1.5);
        m[Joint::RightShoulder] = p(-0.18, 0.0, 1.42);
        m[Joint::RightElbow] = p(-0.46, 0.0, 1.42);
        m[Joint::RightHand] = p(-0.72, 0.0, 1.2);
        m[Joint::LeftKnee] = p(0.1, 0.0, 0.5);
        m[Joint::LeftFoot] = p(0.1, 0.0, 0.08);
        m[Joint::RightKnee] = p(-0.1, -0.3, 0.6);
        m[Joint::RightFoot] = p(-0.1, -0.2, 0.15);
        m
    }

    fn direction(s: &RestSkeleton, pos: &[Vec3], from: Role, to: Role) -> Vec3 {
        (pos[s.bone(to).unwrap_or(0)] - pos[s.bone(from).unwrap_or(0)]).normalize()
    }

    #[test]
    fn every_bone_points_where_its_markers_do() {
        let skeleton = mannequin::rest_skeleton().expect("mannequin is complete");
        for yaw in [0.0_f32, 0.7, 2.0, -2.8] {
            let m = markers(yaw);
            let posed = skeleton.solve(&m).expect("torso markers are there");
            let pos = forward(&skeleton, &posed);
            let mk = |j: Joint| m[j].unwrap_or(Vec3::ZERO);
            for (from, to, a, b) in [
                (
                    Role::LeftUpperArm,
                    Role::LeftLowerArm,
                    Joint::LeftShoulder,
                    Joint::LeftElbow,
                ),
                (
                    Role::LeftLowerArm,
                    Role::LeftHand,
                    Joint::LeftElbow,
                    Joint::LeftHand,
                ),
                (
                    Role::RightUpperArm,
                    Role::RightLowerArm,
                    Joint::RightShoulder,
                    Joint::RightElbow,
                ),
                (
                    Role::RightLowerArm,
                    Role::RightHand,
                    Joint::RightElbow,
                    Joint::RightHand,
                ),
                (
                    Role::LeftLowerLeg,
                    Role::LeftFoot,
                    Joint::LeftKnee,
                    Joint::LeftFoot,
                ),
                (
                    Role::RightLowerLeg,
                    Role::RightFoot,
                    Joint::RightKnee,
                    Joint::RightFoot,
                ),
            ] {
                let got = direction(&skeleton, &pos, from, to);
                let want = (mk(b) - mk(a)).normalize();
                assert!(
                    got.angle_between(want) < 1e-3,
                    "{from:?} at yaw {yaw}: {got} vs {want}"
                );
            }
            // Thighs aim from the model's hip joint at the knee marker.
            for (thigh, shin, knee) in [
                (Role::LeftUpperLeg, Role::LeftLowerLeg, Joint::LeftKnee),
                (Role::RightUpperLeg, Role::RightLowerLeg, Joint::RightKnee),
            ] {
                let hip_joint = pos[skeleton.bone(thigh).unwrap_or(0)];
                let got = direction(&skeleton, &pos, thigh, shin);
                let want = (mk(knee) - hip_joint).normalize();
                assert!(got.angle_between(want) < 1e-3, "{thigh:?} at yaw {yaw}");
            }
            let hips = pos[skeleton.bone(Role::Hips).unwrap_or(0)];
            assert!(
                hips.distance(mk(Joint::Hip)) < 1e-4,
                "hips on the hip marker"
            );
            // The shoulders line turns with the marker shoulders.
            let got = direction(&skeleton, &pos, Role::LeftUpperArm, Role::RightUpperArm);
            let want = (mk(Joint::RightShoulder) - mk(Joint::LeftShoulder)).normalize();
            assert!(got.angle_between(want) < 1e-3, "shoulders at yaw {yaw}");
        }
    }

    #[test]
    fn no_torso_no_pose_and_a_missing_limb_keeps_the_rest_pose() {
        let skeleton = mannequin::rest_skeleton().expect("mannequin is complete");
        let mut m = markers(0.0);
        m[Joint::LeftShoulder] = None;
        assert!(skeleton.solve(&m).is_none());
        let mut m = markers(0.0);
        m[Joint::LeftHand] = None;
        let posed = skeleton.solve(&m).expect("torso is there");
        let i = skeleton.bone(Role::LeftLowerArm).unwrap_or(0);
        // Carried by the upper arm: no rotation of its own.
        assert!(posed.rotations[i].angle_between(skeleton.bones()[i].rotation) < 1e-5);
    }

    #[test]
    fn models_without_a_needed_bone_are_refused() {
        let mut bones = mannequin::rest_bones();
        for b in &mut bones {
            if b.role == Some(Role::LeftLowerLeg) {
                b.role = None;
            }
        }
        assert_eq!(
            RestSkeleton::new(bones).err(),
            Some(RetargetError::MissingBone {
                role: Role::LeftLowerLeg
            })
        );
    }
}
