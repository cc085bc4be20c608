//! The capture volume: floor grid, the floor target's outline and axes,
//! lights, and an orbit / pan / zoom camera (Z up, as the world is).

use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;
use bevy_egui::input::egui_wants_any_pointer_input;

/// The floor target: 12 x 9 squares of 121 mm; the world origin is its first
/// inner corner, X along its 11 inner corners, Y along its 8.
pub const TARGET_SQUARE_M: f32 = 0.121;
/// Squares along X and Y.
pub const TARGET_SQUARES: [u32; 2] = [12, 9];

/// Where the default view looks: the middle of the target at chest height.
pub const VOLUME_CENTRE: Vec3 = Vec3::new(0.605, 0.4235, 0.9);

/// An orbiting camera: yaw about Z, pitch above the floor, distance to the
/// focus.
#[derive(Debug, Clone, Copy, PartialEq, Component)]
pub struct OrbitCamera {
    /// The point looked at, world metres.
    pub focus: Vec3,
    /// Angle about Z, radians.
    pub yaw: f32,
    /// Angle above the XY plane, radians.
    pub pitch: f32,
    /// Distance from the focus, metres.
    pub distance: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        OrbitCamera {
            focus: VOLUME_CENTRE,
            yaw: -1.25,
            pitch: 0.38,
            distance: 6.5,
        }
    }
}

impl OrbitCamera {
    /// The camera's transform.
    pub fn transform(&self) -> Transform {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let eye = self.focus + Vec3::new(cp * cy, cp * sy, sp) * self.distance;
        Transform::from_translation(eye).looking_at(self.focus, Vec3::Z)
    }

    /// Turns by a mouse drag of `delta` logical pixels.
    pub fn orbit(&mut self, delta: Vec2) {
        self.yaw -= delta.x * 0.008;
        self.pitch = (self.pitch + delta.y * 0.008).clamp(-1.45, 1.45);
    }

    /// Moves the focus by a drag of `delta` logical pixels, in the view plane.
    pub fn pan(&mut self, delta: Vec2) {
        let t = self.transform();
        let scale = self.distance * 0.0015;
        self.focus += (-t.right() * delta.x + t.up() * delta.y) * scale;
    }

    /// Zooms by `lines` scroll lines (positive: closer).
    pub fn zoom(&mut self, lines: f32) {
        self.distance = (self.distance * (1.0 - lines * 0.1)).clamp(0.5, 60.0);
    }
}

/// Asks the view to return to its default camera.
#[derive(Debug, Clone, Copy, Message)]
pub struct ResetView;

/// The floor, the target and the camera.
#[derive(Debug)]
pub struct ScenePlugin;

impl Plugin for ScenePlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<ResetView>()
            .insert_resource(ClearColor(Color::srgb(0.11, 0.12, 0.14)))
            .insert_resource(GlobalAmbientLight {
                color: Color::WHITE,
                brightness: 400.0,
                affects_lightmapped_meshes: true,
            })
            .add_systems(Startup, setup)
            .add_systems(
                Update,
                (
                    orbit_input.run_if(not(egui_wants_any_pointer_input)),
                    reset_view,
                    apply_orbit,
                    draw_floor,
                )
                    .chain(),
            );
    }
}

fn setup(mut commands: Commands) {
    let orbit = OrbitCamera::default();
    // No tonemapping: the rig and layer colours stay the colours the panel
    // and the documentation name.
    commands.spawn((
        Camera3d::default(),
        bevy::core_pipeline::tonemapping::Tonemapping::None,
        orbit.transform(),
        orbit,
    ));
    commands.spawn((
        DirectionalLight {
            illuminance: 6000.0,
            shadow_maps_enabled: false,
            ..default()
        },
        Transform::from_xyz(2.0, -3.0, 6.0).looking_at(Vec3::ZERO, Vec3::Z),
    ));
}

/// Left drag orbits, right or middle drag pans, the wheel zooms; only when
/// the pointer is not over a panel.
fn orbit_input(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    mut cameras: Query<&mut OrbitCamera>,
) {
    for mut c in &mut cameras {
        if buttons.pressed(MouseButton::Left) {
            c.orbit(motion.delta);
        }
        if buttons.pressed(MouseButton::Right) || buttons.pressed(MouseButton::Middle) {
            c.pan(motion.delta);
        }
        if scroll.delta.y != 0.0 {
            let lines = match scroll.unit {
                bevy::input::mouse::MouseScrollUnit::Line => scroll.delta.y,
                bevy::input::mouse::MouseScrollUnit::Pixel => scroll.delta.y / 40.0,
            };
            c.zoom(lines);
        }
    }
}

fn reset_view(mut resets: MessageReader<ResetView>, mut cameras: Query<&mut OrbitCamera>) {
    if resets.read().count() > 0 {
        for mut c in &mut cameras {
            *c = OrbitCamera::default();
        }
    }
}

fn apply_orbit(mut cameras: Query<(&OrbitCamera, &mut Transform), Changed<OrbitCamera>>) {
    for (c, mut t) in &mut cameras {
        *t = c.transform();
    }
}

/// A 1 m grid over 8 x 8 m, the target's outline with its inner-corner
/// grid, and the world axes at the origin.
fn draw_floor(mut gizmos: Gizmos) {
    let grid_centre = Vec3::new(VOLUME_CENTRE.x, VOLUME_CENTRE.y, 0.0);
    gizmos.grid(
        Isometry3d::from_translation(grid_centre),
        UVec2::new(8, 8),
        Vec2::splat(1.0),
        Color::srgba(0.6, 0.6, 0.65, 0.35),
    );
    let s = TARGET_SQUARE_M;
    let [nx, ny] = TARGET_SQUARES;
    let (x0, y0) = (-s, -s);
    let (x1, y1) = (x0 + nx as f32 * s, y0 + ny as f32 * s);
    let z = 0.001;
    let target = Color::srgb(0.95, 0.95, 0.95);
    gizmos.linestrip(
        [
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
            Vec3::new(x0, y0, z),
        ],
        target,
    );
    let inner = Color::srgba(0.9, 0.9, 0.9, 0.25);
    for i in 1..nx {
        let x = x0 + i as f32 * s;
        gizmos.line(Vec3::new(x, y0, z), Vec3::new(x, y1, z), inner);
    }
    for j in 1..ny {
        let y = y0 + j as f32 * s;
        gizmos.line(Vec3::new(x0, y, z), Vec3::new(x1, y, z), inner);
    }
    gizmos.arrow(Vec3::ZERO, Vec3::X * 0.5, Color::srgb(0.9, 0.2, 0.2));
    gizmos.arrow(Vec3::ZERO, Vec3::Y * 0.5, Color::srgb(0.2, 0.85, 0.2));
    gizmos.arrow(Vec3::ZERO, Vec3::Z * 0.5, Color::srgb(0.25, 0.4, 1.0));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_orbit_camera_looks_at_its_focus_from_its_distance() {
        let mut c = OrbitCamera::default();
        for _ in 0..3 {
            let t = c.transform();
            assert!((t.translation.distance(c.focus) - c.distance).abs() < 1e-4);
            assert!(t.forward().dot((c.focus - t.translation).normalize()) > 0.9999);
            c.orbit(Vec2::new(40.0, 500.0));
            c.zoom(3.0);
            c.pan(Vec2::new(10.0, -5.0));
        }
        assert!(c.pitch <= 1.45, "pitch is clamped short of the pole");
        c.zoom(-1000.0);
        assert_eq!(c.distance, 60.0);
    }
}
