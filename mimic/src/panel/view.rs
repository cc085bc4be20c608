//! The main window's view section: rigs, debug layers, the camera.

use bevy_egui::egui;

use super::{Main, egui_colour};
use crate::config::RigChoice;
use crate::scene::ResetView;

/// Rigs, debug layers and the camera.
pub(super) fn view_section(ui: &mut egui::Ui, u: &mut Main) {
    ui.strong("View");
    ui.horizontal(|ui| {
        let mut choice = u.shown.0;
        ui.selectable_value(&mut choice, RigChoice::Simple, "simple");
        ui.selectable_value(&mut choice, RigChoice::Complex, "complex");
        ui.selectable_value(&mut choice, RigChoice::Both, "both");
        if choice != u.shown.0 {
            u.shown.0 = choice;
        }
    });
    let mut layers = *u.layers;
    ui.horizontal(|ui| {
        ui.checkbox(&mut layers.rays, "rays");
        ui.checkbox(&mut layers.intersections, "intersections");
        ui.checkbox(&mut layers.cameras, "cameras");
    });
    if layers != *u.layers {
        *u.layers = layers;
    }
    if u.layers.intersections {
        ui.horizontal(|ui| {
            ui.colored_label(egui_colour(crate::layers::THREEWAY), "threeway");
            ui.colored_label(egui_colour(crate::layers::TWOWAY), "twoway");
        });
    }
    if ui.button("Reset view").clicked() {
        u.reset.write(ResetView);
    }
}
