//! The shutdown confirmation.

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};
use mimikry_protocol::CommandAction;

use super::{PanelState, send};
use crate::commands::SendCommand;

/// What the confirmation reads and changes.
#[derive(bevy::ecs::system::SystemParam)]
pub(super) struct Shutdown<'w> {
    state: ResMut<'w, PanelState>,
    send: MessageWriter<'w, SendCommand>,
}

/// The shutdown confirmation.
pub(super) fn shutdown_window(mut contexts: EguiContexts, mut u: Shutdown) -> Result {
    let u = &mut u;
    if !u.state.confirm_shutdown {
        return Ok(());
    }
    let ctx = contexts.ctx_mut()?.clone();
    let ctx = &ctx;
    egui::Window::new("Shut down?")
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
        .show(ctx, |ui| {
            ui.label("This stops the beholder and every spotter.");
            ui.horizontal(|ui| {
                if ui.button("Shut down").clicked() {
                    send(&mut u.send, 0, CommandAction::Shutdown);
                    u.state.confirm_shutdown = false;
                }
                if ui.button("Cancel").clicked() {
                    u.state.confirm_shutdown = false;
                }
            });
        });
    Ok(())
}
