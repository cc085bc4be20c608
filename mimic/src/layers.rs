//! Debug layers: the frame's rays (a colour per camera), its threeway and
//! twoway intersections, and the camera frusta. Each is switched on the
//! beholder too (a DebugData command), so nothing is sent while it is off.

use bevy::prelude::*;
use mimikry_protocol::CommandAction;

use crate::commands::SendCommand;
use crate::view::SystemView;

/// Which debug layers are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Resource)]
pub struct DebugLayers {
    /// The frame's rays.
    pub rays: bool,
    /// Threeway and twoway points.
    pub intersections: bool,
    /// Camera frusta.
    pub cameras: bool,
}

impl DebugLayers {
    /// The command that asks the beholder for these layers.
    pub fn command(&self) -> CommandAction {
        CommandAction::DebugData {
            rays: self.rays,
            intersections: self.intersections,
            cameras: self.cameras,
        }
    }
}

/// A distinct colour for camera `id` (eight hues, then lighter repeats).
pub fn camera_colour(id: u16) -> Color {
    const HUES: [f32; 8] = [200.0, 45.0, 280.0, 120.0, 0.0, 170.0, 320.0, 90.0];
    let i = usize::from(id.saturating_sub(1));
    let lightness = if (i / HUES.len()).is_multiple_of(2) {
        0.6
    } else {
        0.78
    };
    Color::hsl(HUES[i % HUES.len()], 0.85, lightness)
}

/// Colour of threeway points.
pub const THREEWAY: Color = Color::srgb(0.2, 1.0, 0.35);
/// Colour of twoway points.
pub const TWOWAY: Color = Color::srgb(1.0, 0.85, 0.1);

/// Rays, intersections, frusta.
#[derive(Debug)]
pub struct LayersPlugin;

impl Plugin for LayersPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, (ask_for_layers, draw_layers).chain());
    }
}

/// Sends the DebugData command whenever the layers change.
pub fn ask_for_layers(layers: Res<DebugLayers>, mut send: MessageWriter<SendCommand>) {
    if layers.is_changed() && !layers.is_added() {
        send.write(SendCommand {
            spotter_id: 0,
            action: layers.command(),
        });
    }
}

fn draw_layers(layers: Res<DebugLayers>, view: Res<SystemView>, mut gizmos: Gizmos) {
    if let Some(debug) = &view.debug {
        if layers.rays {
            for r in &debug.rays {
                let o = Vec3::from_array(r.ray.origin_m.map(|v| v as f32));
                let d = Vec3::from_array(r.ray.direction.map(|v| v as f32));
                // Long enough to cross the volume from any camera.
                gizmos.line(o, o + d * 6.0, camera_colour(r.spotter_id).with_alpha(0.35));
            }
        }
        if layers.intersections {
            for (points, colour, radius) in [
                (&debug.threeway, THREEWAY, 0.02),
                (&debug.twoway, TWOWAY, 0.015),
            ] {
                for p in points {
                    let at = Vec3::from_array(p.position_m.map(|v| v as f32));
                    gizmos.sphere(Isometry3d::from_translation(at), radius, colour);
                }
            }
        }
    }
    if layers.cameras {
        for (id, f) in &view.cameras {
            let colour = camera_colour(*id);
            let c = f.corners(0.35);
            for corner in c {
                gizmos.line(f.centre_m, corner, colour);
            }
            gizmos.linestrip([c[0], c[1], c[2], c[3], c[0]], colour);
            // The image's top edge, so "up" in the image is visible.
            let top = (c[0] + c[1]) * 0.5;
            let up = (c[0] - c[3]).normalize_or_zero() * 0.06;
            gizmos.line(top, top + up, colour);
        }
    }
}
