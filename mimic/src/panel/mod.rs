//! The egui panels: the main window (connection and tracking state, the
//! controls, the view, the spotters, plots, the command log: one file per
//! section), the camera images, the shutdown confirmation and the camera
//! labels, each its own system. The replay's timeline and export windows
//! belong to [`crate::replay`]. Every button goes out as a [`SendCommand`]
//! and shows whether it was acknowledged.

mod commands;
mod controls;
mod images;
mod labels;
mod plots;
mod shutdown;
mod spotters;
mod status;
#[cfg(test)]
mod tests;
mod view;
pub mod wand;

use std::collections::BTreeMap;

use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use mimikry_protocol::CommandAction;

use crate::commands::{CommandLog, Outcome, SendCommand};
use crate::layers::DebugLayers;
use crate::replay::ReplayTake;
use crate::rigs::ShownRigs;
use crate::scene::ResetView;
use crate::view::SystemView;
use crate::{AppMode, Connection, Settings};

/// What the panels remember between frames.
#[derive(Resource, Default)]
pub struct PanelState {
    /// Threshold to send, 0..255.
    pub threshold: u8,
    /// Spotter the per-spotter commands go to (0 = all).
    pub target: u16,
    /// The camera image shown large.
    pub enlarged: Option<u16>,
    /// The shutdown confirmation is open.
    pub confirm_shutdown: bool,
    /// The wand calibration window is open (it also is while one runs).
    pub wand_open: bool,
    textures: BTreeMap<u16, (u64, egui::TextureHandle)>,
}

impl std::fmt::Debug for PanelState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PanelState")
            .field("target", &self.target)
            .field("enlarged", &self.enlarged)
            .finish_non_exhaustive()
    }
}

/// The panels.
#[derive(Debug)]
pub struct PanelPlugin;

impl Plugin for PanelPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(PanelState {
            threshold: 160,
            ..PanelState::default()
        })
        .add_systems(
            EguiPrimaryContextPass,
            (
                main_window,
                images::images_window.run_if(in_state(AppMode::Live)),
                wand::wand_window.run_if(in_state(AppMode::Live)),
                shutdown::shutdown_window,
                labels::camera_labels,
            )
                .chain(),
        );
    }
}

/// What the main window's sections read and change.
#[derive(bevy::ecs::system::SystemParam)]
struct Main<'w> {
    time: Res<'w, Time<Real>>,
    mode: Res<'w, State<AppMode>>,
    connection: Res<'w, State<Connection>>,
    settings: Res<'w, Settings>,
    view: Res<'w, SystemView>,
    log: Res<'w, CommandLog>,
    layers: ResMut<'w, DebugLayers>,
    shown: ResMut<'w, ShownRigs>,
    state: ResMut<'w, PanelState>,
    send: MessageWriter<'w, SendCommand>,
    reset: MessageWriter<'w, ResetView>,
    take: Option<Res<'w, ReplayTake>>,
}

/// The main window, top left.
fn main_window(mut contexts: EguiContexts, mut u: Main) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    // Windows rather than panels: egui knows exactly where they are, so
    // the pointer over them never moves the 3D view.
    let height = ctx.content_rect().height() - 90.0;
    egui::Window::new("Mimikry")
        .anchor(egui::Align2::LEFT_TOP, egui::vec2(6.0, 6.0))
        .default_width(300.0)
        .auto_sized()
        .show(&ctx, |ui| {
            ui.set_width(290.0);
            egui::ScrollArea::vertical()
                .max_height(height.max(100.0))
                .show(ui, |ui| {
                    status::status_section(ui, &u);
                    ui.separator();
                    controls::controls_section(ui, &mut u);
                    ui.separator();
                    view::view_section(ui, &mut u);
                    ui.separator();
                    spotters::spotters_section(ui, &u);
                    ui.separator();
                    plots::plots_section(ui, &u);
                    ui.separator();
                    commands::commands_section(ui, &u);
                });
        });
    Ok(())
}

/// Sends a command (0: every spotter).
fn send(writer: &mut MessageWriter<SendCommand>, spotter_id: u16, action: CommandAction) {
    writer.write(SendCommand { spotter_id, action });
}

/// A command's outcome as a small coloured label.
fn outcome_label(ui: &mut egui::Ui, log: &CommandLog, label: &str) {
    let Some(e) = log.last_labelled(label) else {
        return;
    };
    let (text, colour) = match &e.outcome {
        Outcome::Pending => ("sent…".to_string(), egui::Color32::LIGHT_GRAY),
        Outcome::Acked => (
            format!("acknowledged ({})", e.acks.len()),
            egui::Color32::LIGHT_GREEN,
        ),
        Outcome::NoAck => (
            "no acknowledgement".to_string(),
            egui::Color32::from_rgb(255, 170, 60),
        ),
        Outcome::Failed(r) => (r.clone(), egui::Color32::from_rgb(255, 90, 90)),
    };
    ui.colored_label(colour, text);
}

/// A Bevy colour for egui.
pub(crate) fn egui_colour(c: Color) -> egui::Color32 {
    let s = c.to_srgba();
    egui::Color32::from_rgb(
        (s.red * 255.0) as u8,
        (s.green * 255.0) as u8,
        (s.blue * 255.0) as u8,
    )
}
