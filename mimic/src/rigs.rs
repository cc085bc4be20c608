//! The two rigs. Simple: 13 spheres and the thesis's coloured lines (left
//! hand -> right hand through elbows and shoulders, head -> hip, left foot
//! -> hip -> right foot); a joint not measured this frame (placed by the
//! body around it, or last known) is a small grey sphere. Complex: a skinned humanoid (the built-in mannequin or
//! a glTF model) whose bones take their rotations from the markers
//! ([`crate::retarget`]).

use bevy::gizmos::config::{GizmoConfigGroup, GizmoConfigStore};
use bevy::mesh::skinning::{SkinnedMesh, SkinnedMeshInverseBindposes};
use bevy::prelude::*;
use bevy::world_serialization::{WorldAssetRoot, WorldInstanceReady};
use mimikry_body::{Joint, JointMap, Side};

use crate::config::{ModelConfig, RigChoice};
use crate::mannequin;
use crate::retarget::{RestBone, RestSkeleton, Role};
use crate::view::SystemView;

/// Which rigs are shown (switchable in the panel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Resource)]
pub struct ShownRigs(pub RigChoice);

impl ShownRigs {
    /// Whether the spheres and lines are shown.
    pub fn simple(&self) -> bool {
        matches!(self.0, RigChoice::Simple | RigChoice::Both)
    }

    /// Whether the humanoid is shown.
    pub fn complex(&self) -> bool {
        matches!(self.0, RigChoice::Complex | RigChoice::Both)
    }
}

/// One sphere of the simple rig.
#[derive(Debug, Clone, Copy, Component)]
pub struct JointSphere(pub Joint);

/// How a joint sphere looks this frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Component)]
pub enum JointLook {
    /// Never assigned: hidden.
    Unknown,
    /// Measured this frame.
    Measured,
    /// Only the last known position.
    LastKnown,
}

/// The simple rig's line colours: arms, spine, legs.
pub const ARM_COLOUR: Color = Color::srgb(1.0, 0.55, 0.0);
/// Head -> chest -> hip.
pub const SPINE_COLOUR: Color = Color::srgb(0.0, 0.85, 1.0);
/// Left foot -> hip -> right foot.
pub const LEG_COLOUR: Color = Color::srgb(1.0, 0.1, 0.75);

/// The lines of the simple rig, as chains of joints.
pub const CHAINS: [(&[Joint], Color); 3] = [
    (
        &[
            Joint::LeftHand,
            Joint::LeftElbow,
            Joint::LeftShoulder,
            Joint::RightShoulder,
            Joint::RightElbow,
            Joint::RightHand,
        ],
        ARM_COLOUR,
    ),
    (&[Joint::Head, Joint::Chest, Joint::Hip], SPINE_COLOUR),
    (
        &[
            Joint::LeftFoot,
            Joint::LeftKnee,
            Joint::Hip,
            Joint::RightKnee,
            Joint::RightFoot,
        ],
        LEG_COLOUR,
    ),
];

/// Materials of the joint spheres.
#[derive(Debug, Clone, Resource)]
pub struct RigMaterials {
    /// Measured joints on the left, the middle and the right.
    pub measured: [Handle<StandardMaterial>; 3],
    /// Joints only last known.
    pub last_known: Handle<StandardMaterial>,
}

/// The simple rig's lines, drawn wider than the other gizmos.
#[derive(Debug, Default, Reflect, GizmoConfigGroup)]
pub struct RigLines;

/// Both rigs.
#[derive(Debug)]
pub struct RigsPlugin {
    /// Which rigs to show at start.
    pub choice: RigChoice,
    /// The complex rig's model.
    pub model: ModelConfig,
}

/// The complex rig's model, for the start-up system.
#[derive(Debug, Clone, Resource)]
struct ModelChoice(ModelConfig);

impl Plugin for RigsPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(ShownRigs(self.choice))
            .insert_resource(ModelChoice(self.model.clone()))
            .init_gizmo_group::<RigLines>()
            .add_systems(
                Startup,
                (spawn_simple_rig, spawn_complex_rig, widen_rig_lines),
            )
            .add_systems(
                Update,
                (
                    update_simple_rig,
                    draw_simple_rig,
                    pose_complex_rig,
                    show_complex_rig,
                ),
            );
    }
}

fn widen_rig_lines(mut store: ResMut<GizmoConfigStore>) {
    let (config, _) = store.config_mut::<RigLines>();
    config.line.width = 5.0;
    // In front of everything: the skeleton shows through the mannequin.
    config.depth_bias = -1.0;
}

/// Which side a joint is on: 0 left, 1 middle, 2 right.
fn side(j: Joint) -> usize {
    match j.side() {
        Side::Left => 0,
        Side::Centre => 1,
        Side::Right => 2,
    }
}

/// The 13 spheres, hidden until their joint is known.
pub fn spawn_simple_rig(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
) {
    let lit = |c: Color| StandardMaterial {
        base_color: c,
        emissive: c.to_linear() * 0.6,
        ..default()
    };
    let rig = RigMaterials {
        measured: [
            materials.add(lit(Color::srgb(0.3, 0.6, 1.0))),
            materials.add(lit(Color::srgb(0.95, 0.95, 0.95))),
            materials.add(lit(Color::srgb(1.0, 0.35, 0.3))),
        ],
        last_known: materials.add(StandardMaterial {
            base_color: Color::srgba(0.5, 0.5, 0.5, 0.45),
            alpha_mode: AlphaMode::Blend,
            ..default()
        }),
    };
    let sphere = meshes.add(Sphere::new(0.035).mesh().uv(16, 10));
    for j in Joint::ALL {
        commands.spawn((
            JointSphere(j),
            JointLook::Unknown,
            Mesh3d(sphere.clone()),
            MeshMaterial3d(rig.measured[side(j)].clone()),
            Transform::default(),
            Visibility::Hidden,
        ));
    }
    commands.insert_resource(rig);
}

/// Moves the spheres to the last frame's joints and gives each the look of
/// its flag.
pub fn update_simple_rig(
    view: Res<SystemView>,
    shown: Res<ShownRigs>,
    materials: Option<Res<RigMaterials>>,
    mut spheres: Query<(
        &JointSphere,
        &mut Transform,
        &mut Visibility,
        &mut JointLook,
        &mut MeshMaterial3d<StandardMaterial>,
    )>,
) {
    let Some(materials) = materials else { return };
    if !view.is_changed() && !shown.is_changed() {
        return;
    }
    let joints = view.joints.as_ref().map(|(_, j)| JointMap::from(j.joints));
    for (JointSphere(i), mut t, mut vis, mut look, mut material) in &mut spheres {
        let sample = joints.map(|j| j[*i]);
        let new_look = match sample {
            Some(s) if s.known && s.measured => JointLook::Measured,
            Some(s) if s.known => JointLook::LastKnown,
            _ => JointLook::Unknown,
        };
        if let Some(s) = sample {
            t.translation = Vec3::from_array(s.position_m.map(|v| v as f32));
        }
        t.scale = Vec3::splat(if new_look == JointLook::LastKnown {
            0.7
        } else {
            1.0
        });
        let visible = shown.simple() && new_look != JointLook::Unknown;
        *vis = if visible {
            Visibility::Visible
        } else {
            Visibility::Hidden
        };
        if *look != new_look {
            material.0 = match new_look {
                JointLook::LastKnown => materials.last_known.clone(),
                _ => materials.measured[side(*i)].clone(),
            };
            *look = new_look;
        }
    }
}

fn draw_simple_rig(view: Res<SystemView>, shown: Res<ShownRigs>, mut gizmos: Gizmos<RigLines>) {
    if !shown.simple() {
        return;
    }
    let Some((_, j)) = &view.joints else { return };
    let joints = JointMap::from(j.joints);
    for (chain, colour) in CHAINS {
        for pair in chain.windows(2) {
            let (a, b) = (joints[pair[0]], joints[pair[1]]);
            if !(a.known && b.known) {
                continue;
            }
            let pa = Vec3::from_array(a.position_m.map(|v| v as f32));
            let pb = Vec3::from_array(b.position_m.map(|v| v as f32));
            let c = if a.measured && b.measured {
                colour
            } else {
                colour.with_alpha(0.35)
            };
            gizmos.line(pa, pb, c);
        }
    }
}

/// A humanoid driven by the markers.
#[derive(Debug, Component)]
pub struct DrivenRig {
    /// The bone entities, in the skeleton's order.
    pub bones: Vec<Entity>,
    /// The rest pose.
    pub skeleton: RestSkeleton,
    /// Rotation of the model's space into the world (Y up -> Z up for glTF).
    pub base_rotation: Quat,
    /// Model-to-actor scale, fixed at the first frame with a torso.
    pub scale: Option<f32>,
}

/// The root entity of the complex rig.
#[derive(Debug, Clone, Copy, Component)]
pub struct ComplexRigRoot;

fn spawn_complex_rig(
    mut commands: Commands,
    model: Res<ModelChoice>,
    assets: Option<Res<AssetServer>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    mut bindposes: ResMut<Assets<SkinnedMeshInverseBindposes>>,
) {
    if !model.0.gltf.is_empty() {
        let Some(assets) = assets else { return };
        let file = std::path::Path::new(&model.0.gltf)
            .file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default();
        let handle = assets.load(GltfAssetLabel::Scene(0).from_asset(file));
        let bones = model.0.bones.clone();
        commands
            .spawn((
                ComplexRigRoot,
                Transform::from_rotation(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)),
                Visibility::Hidden,
                WorldAssetRoot(handle),
            ))
            .observe(move |ready: On<WorldInstanceReady>, mut commands: Commands, children: Query<&Children>, nodes: Query<(&Transform, Option<&Name>)>| {
                match gltf_rig(ready.entity, &children, &nodes, &bones) {
                    Ok(rig) => {
                        tracing::info!(bones = rig.bones.len(), "glTF humanoid ready");
                        commands.entity(ready.entity).insert(rig);
                    }
                    Err(e) => tracing::error!(error = %e, "the glTF model cannot be driven; the complex rig stays still"),
                }
            });
        return;
    }
    let Ok(skeleton) = mannequin::rest_skeleton() else {
        return;
    };
    let root = commands
        .spawn((ComplexRigRoot, Transform::default(), Visibility::Hidden))
        .id();
    let mut entities: Vec<Entity> = Vec::new();
    for b in skeleton.bones() {
        let parent = b.parent.map_or(root, |p| entities[p]);
        let e = commands
            .spawn((
                Transform {
                    translation: b.translation,
                    rotation: b.rotation,
                    scale: b.scale,
                },
                Visibility::Inherited,
                ChildOf(parent),
            ))
            .id();
        entities.push(e);
    }
    let inverse = bindposes.add(SkinnedMeshInverseBindposes::from(
        mannequin::inverse_bindposes(&skeleton),
    ));
    commands.spawn((
        Mesh3d(meshes.add(mannequin::mesh())),
        // Opaque: the simple rig's lines are drawn in front of it
        // (`widen_rig_lines`), which blending would tint.
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.62, 0.58, 0.54),
            perceptual_roughness: 0.7,
            ..default()
        })),
        SkinnedMesh {
            inverse_bindposes: inverse,
            joints: entities.clone(),
        },
        Transform::default(),
        Visibility::Inherited,
        ChildOf(root),
    ));
    commands.entity(root).insert(DrivenRig {
        bones: entities,
        skeleton,
        base_rotation: Quat::IDENTITY,
        scale: None,
    });
}

/// Finds the humanoid's bones in a loaded glTF scene by name.
fn gltf_rig(
    root: Entity,
    children: &Query<&Children>,
    nodes: &Query<(&Transform, Option<&Name>)>,
    names: &std::collections::BTreeMap<Role, String>,
) -> Result<DrivenRig, String> {
    let normal = |s: &str| s.to_lowercase().replace([':', '_', ' ', '.'], "");
    // Breadth first, so parents come before children.
    let mut order: Vec<(Entity, Option<usize>)> = Vec::new();
    let mut queue: std::collections::VecDeque<(Entity, Option<usize>)> = children
        .get(root)
        .map(|c| c.iter().map(|e| (e, None)).collect())
        .unwrap_or_default();
    while let Some((e, parent)) = queue.pop_front() {
        let index = order.len();
        order.push((e, parent));
        if let Ok(c) = children.get(e) {
            queue.extend(c.iter().map(|child| (child, Some(index))));
        }
    }
    let mut bones = Vec::new();
    let mut entities = Vec::new();
    for (e, parent) in &order {
        let Ok((t, name)) = nodes.get(*e) else {
            continue;
        };
        let role = name.and_then(|n| {
            names
                .iter()
                .find(|(_, want)| want.as_str() == n.as_str())
                .or_else(|| {
                    names
                        .iter()
                        .find(|(_, want)| normal(want) == normal(n.as_str()))
                })
                .map(|(r, _)| *r)
        });
        bones.push(RestBone {
            parent: *parent,
            translation: t.translation,
            rotation: t.rotation,
            scale: t.scale,
            role,
        });
        entities.push(*e);
    }
    let skeleton = RestSkeleton::new(bones).map_err(|e| e.to_string())?;
    Ok(DrivenRig {
        bones: entities,
        skeleton,
        base_rotation: Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
        scale: None,
    })
}

/// Poses every driven rig from the last frame's joints.
pub fn pose_complex_rig(
    view: Res<SystemView>,
    shown: Res<ShownRigs>,
    mut rigs: Query<(&mut DrivenRig, &mut Transform), Without<JointSphere>>,
    mut bones: Query<&mut Transform, (Without<DrivenRig>, Without<JointSphere>)>,
) {
    if !view.is_changed() || !shown.complex() {
        return;
    }
    let Some((_, j)) = &view.joints else { return };
    let world: JointMap<Option<Vec3>> = JointMap::from(j.joints).map(|s| {
        s.known
            .then(|| Vec3::from_array(s.position_m.map(|v| v as f32)))
    });
    for (mut rig, mut root) in &mut rigs {
        if rig.scale.is_none()
            && let (Some(hip), Some(l), Some(r)) = (
                world[Joint::Hip],
                world[Joint::LeftShoulder],
                world[Joint::RightShoulder],
            )
        {
            let actor = ((l + r) * 0.5 - hip).length();
            let model = rig.skeleton.torso_length();
            if model > 1e-6 {
                rig.scale = Some((actor / model).clamp(0.001, 1000.0));
            }
        }
        let Some(scale) = rig.scale else { continue };
        *root = Transform {
            translation: Vec3::ZERO,
            rotation: rig.base_rotation,
            scale: Vec3::splat(scale),
        };
        let to_rig = root.to_matrix().inverse();
        let markers = world.map(|p| p.map(|p| to_rig.transform_point3(p)));
        let Some(posed) = rig.skeleton.solve(&markers) else {
            continue;
        };
        for (i, e) in rig.bones.iter().enumerate() {
            if let Ok(mut t) = bones.get_mut(*e) {
                t.rotation = posed.rotations[i];
                if i == posed.hips {
                    t.translation = posed.hips_translation;
                }
            }
        }
    }
}

fn show_complex_rig(
    view: Res<SystemView>,
    shown: Res<ShownRigs>,
    mut roots: Query<(&mut Visibility, Option<&DrivenRig>), With<ComplexRigRoot>>,
) {
    for (mut vis, rig) in &mut roots {
        let posed = rig.is_some_and(|r| r.scale.is_some()) && view.joints.is_some();
        let want = if shown.complex() && posed {
            Visibility::Visible
        } else {
            Visibility::Hidden
        };
        if *vis != want {
            *vis = want;
        }
    }
}
