//! The built-in mannequin: a humanoid skeleton in a T-pose (Z up, facing
//! -Y, 1.75 m tall) and a skinned mesh of capsules around its bones, so the
//! complex rig works without any asset.

use bevy::asset::RenderAssetUsages;
use bevy::math::{Affine3A, Quat, Vec3};
use bevy::mesh::{Indices, Mesh, MeshBuilder, Meshable, PrimitiveTopology, VertexAttributeValues};
use bevy::prelude::{Capsule3d, Sphere};

use crate::retarget::{RestBone, RestSkeleton, RetargetError, Role};

/// One bone of the mannequin: role, parent role, head position in the rest
/// pose (metres), and the radius of its capsule.
struct Spec {
    role: Role,
    parent: Option<Role>,
    head_m: [f32; 3],
    radius_m: f32,
}

const fn spec(role: Role, parent: Option<Role>, head_m: [f32; 3], radius_m: f32) -> Spec {
    Spec {
        role,
        parent,
        head_m,
        radius_m,
    }
}

/// The person's left is +X (they face -Y).
const SPECS: [Spec; 17] = [
    spec(Role::Hips, None, [0.0, 0.0, 0.95], 0.13),
    spec(Role::Spine, Some(Role::Hips), [0.0, 0.0, 1.05], 0.12),
    spec(Role::Chest, Some(Role::Spine), [0.0, 0.0, 1.22], 0.14),
    spec(Role::Neck, Some(Role::Chest), [0.0, 0.0, 1.45], 0.05),
    spec(Role::Head, Some(Role::Neck), [0.0, 0.0, 1.55], 0.1),
    spec(
        Role::LeftUpperArm,
        Some(Role::Chest),
        [0.18, 0.0, 1.42],
        0.05,
    ),
    spec(
        Role::LeftLowerArm,
        Some(Role::LeftUpperArm),
        [0.46, 0.0, 1.42],
        0.04,
    ),
    spec(
        Role::LeftHand,
        Some(Role::LeftLowerArm),
        [0.72, 0.0, 1.42],
        0.035,
    ),
    spec(
        Role::RightUpperArm,
        Some(Role::Chest),
        [-0.18, 0.0, 1.42],
        0.05,
    ),
    spec(
        Role::RightLowerArm,
        Some(Role::RightUpperArm),
        [-0.46, 0.0, 1.42],
        0.04,
    ),
    spec(
        Role::RightHand,
        Some(Role::RightLowerArm),
        [-0.72, 0.0, 1.42],
        0.035,
    ),
    spec(Role::LeftUpperLeg, Some(Role::Hips), [0.1, 0.0, 0.92], 0.07),
    spec(
        Role::LeftLowerLeg,
        Some(Role::LeftUpperLeg),
        [0.1, 0.0, 0.5],
        0.055,
    ),
    spec(
        Role::LeftFoot,
        Some(Role::LeftLowerLeg),
        [0.1, 0.0, 0.08],
        0.04,
    ),
    spec(
        Role::RightUpperLeg,
        Some(Role::Hips),
        [-0.1, 0.0, 0.92],
        0.07,
    ),
    spec(
        Role::RightLowerLeg,
        Some(Role::RightUpperLeg),
        [-0.1, 0.0, 0.5],
        0.055,
    ),
    spec(
        Role::RightFoot,
        Some(Role::RightLowerLeg),
        [-0.1, 0.0, 0.08],
        0.04,
    ),
];

/// Where each bone's capsule ends: its first child's head (the spine for
/// the hips, the neck for the chest), or a point of its own for the end bones.
fn tail(i: usize) -> Vec3 {
    let s = &SPECS[i];
    let head = Vec3::from(s.head_m);
    match s.role {
        Role::Head => Vec3::new(0.0, 0.0, 1.75),
        Role::LeftHand => head + Vec3::new(0.16, 0.0, 0.0),
        Role::RightHand => head - Vec3::new(0.16, 0.0, 0.0),
        Role::LeftFoot | Role::RightFoot => head + Vec3::new(0.0, -0.18, -0.04),
        _ => SPECS
            .iter()
            .find(|c| c.parent == Some(s.role))
            .map_or(head, |c| Vec3::from(c.head_m)),
    }
}

fn index_of(role: Role) -> Option<usize> {
    SPECS.iter().position(|s| s.role == role)
}

/// The mannequin's bones in the rest pose (identity rotations).
pub fn rest_bones() -> Vec<RestBone> {
    SPECS
        .iter()
        .map(|s| {
            let head = Vec3::from(s.head_m);
            let (parent, translation) = match s.parent.and_then(index_of) {
                Some(p) => (Some(p), head - Vec3::from(SPECS[p].head_m)),
                None => (None, head),
            };
            RestBone {
                parent,
                translation,
                rotation: Quat::IDENTITY,
                scale: Vec3::ONE,
                role: Some(s.role),
            }
        })
        .collect()
}

/// The mannequin's skeleton, ready to drive.
pub fn rest_skeleton() -> Result<RestSkeleton, RetargetError> {
    RestSkeleton::new(rest_bones())
}

/// The inverse bind poses of the mesh (one per bone, in [`rest_bones`]' order).
pub fn inverse_bindposes(skeleton: &RestSkeleton) -> Vec<bevy::math::Mat4> {
    skeleton
        .rest_world()
        .iter()
        .map(|a: &Affine3A| bevy::math::Mat4::from(a.inverse()))
        .collect()
}

/// The skinned mesh: a capsule around every bone (a sphere for the head),
/// each vertex bound to its bone alone.
pub fn mesh() -> Mesh {
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut normals: Vec<[f32; 3]> = Vec::new();
    let mut joints: Vec<[u16; 4]> = Vec::new();
    let mut weights: Vec<[f32; 4]> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    for (i, s) in SPECS.iter().enumerate() {
        let head = Vec3::from(s.head_m);
        let end = tail(i);
        let axis = end - head;
        let part = if s.role == Role::Head {
            Sphere::new(s.radius_m).mesh().uv(16, 12)
        } else {
            let length = (axis.length() - 2.0 * s.radius_m).max(0.01);
            Capsule3d::new(s.radius_m, length)
                .mesh()
                .rings(2)
                .longitudes(12)
                .latitudes(6)
                .build()
        };
        // Capsules are built along +Y around the origin.
        let rotation = Quat::from_rotation_arc(Vec3::Y, axis.try_normalize().unwrap_or(Vec3::Y));
        let centre = (head + end) * 0.5;
        let base = positions.len() as u32;
        let (Some(VertexAttributeValues::Float32x3(p)), Some(VertexAttributeValues::Float32x3(n))) = (
            part.attribute(Mesh::ATTRIBUTE_POSITION),
            part.attribute(Mesh::ATTRIBUTE_NORMAL),
        ) else {
            continue;
        };
        for (p, n) in p.iter().zip(n) {
            positions.push((rotation * Vec3::from(*p) + centre).into());
            normals.push((rotation * Vec3::from(*n)).into());
            joints.push([i as u16, 0, 0, 0]);
            weights.push([1.0, 0.0, 0.0, 0.0]);
        }
        match part.indices() {
            Some(Indices::U16(v)) => indices.extend(v.iter().map(|x| base + u32::from(*x))),
            Some(Indices::U32(v)) => indices.extend(v.iter().map(|x| base + x)),
            None => {}
        }
    }
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, normals)
    .with_inserted_attribute(
        Mesh::ATTRIBUTE_JOINT_INDEX,
        VertexAttributeValues::Uint16x4(joints),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_JOINT_WEIGHT, weights)
    .with_inserted_indices(Indices::U32(indices))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_binds_every_vertex_to_a_bone_of_the_skeleton() {
        let m = mesh();
        let Some(VertexAttributeValues::Uint16x4(j)) = m.attribute(Mesh::ATTRIBUTE_JOINT_INDEX)
        else {
            panic!("joint indices missing");
        };
        assert!(!j.is_empty());
        assert!(j.iter().all(|j| usize::from(j[0]) < SPECS.len()));
        for s in &SPECS {
            let i = index_of(s.role).unwrap_or(usize::MAX);
            assert!(
                j.iter().any(|j| usize::from(j[0]) == i),
                "{:?} has no vertices",
                s.role
            );
        }
        let skeleton = rest_skeleton().expect("complete");
        assert_eq!(inverse_bindposes(&skeleton).len(), SPECS.len());
        // Standing on the floor, 1.75 m tall.
        let Some(VertexAttributeValues::Float32x3(p)) = m.attribute(Mesh::ATTRIBUTE_POSITION)
        else {
            panic!("positions missing");
        };
        let top = p.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
        let bottom = p.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
        assert!(
            (top - 1.85).abs() < 0.12 && bottom.abs() < 0.08,
            "{bottom}..{top}"
        );
    }
}
