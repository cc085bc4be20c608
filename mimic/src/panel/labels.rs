//! Camera names beside their frusta.

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};

use super::egui_colour;
use crate::layers::{DebugLayers, camera_colour};
use crate::scene::OrbitCamera;
use crate::view::SystemView;

/// What the labels read.
#[derive(bevy::ecs::system::SystemParam)]
pub(super) struct Labels<'w, 's> {
    layers: Res<'w, DebugLayers>,
    view: Res<'w, SystemView>,
    cameras: Query<'w, 's, (&'static Camera, &'static GlobalTransform), With<OrbitCamera>>,
}

/// Camera names beside their frusta.
pub(super) fn camera_labels(mut contexts: EguiContexts, u: Labels) -> Result {
    if !u.layers.cameras {
        return Ok(());
    }
    let Ok((camera, transform)) = u.cameras.single() else {
        return Ok(());
    };
    let ctx = contexts.ctx_mut()?;
    let painter = ctx.layer_painter(egui::LayerId::new(
        egui::Order::Background,
        egui::Id::new("camera-labels"),
    ));
    for (id, f) in &u.view.cameras {
        let Ok(p) = camera.world_to_viewport(transform, f.centre_m) else {
            continue;
        };
        painter.text(
            egui::pos2(p.x, p.y - 12.0),
            egui::Align2::CENTER_BOTTOM,
            &f.name,
            egui::FontId::proportional(13.0),
            egui_colour(camera_colour(*id)),
        );
    }
    Ok(())
}
