//! The main window's command log.

use bevy_egui::egui;

use super::{Main, outcome_label};

/// The last commands and what became of them.
pub(super) fn commands_section(ui: &mut egui::Ui, u: &Main) {
    egui::CollapsingHeader::new("Commands")
        .default_open(false)
        .show(ui, |ui| {
            for e in u.log.entries.iter().rev().take(10) {
                ui.horizontal(|ui| {
                    ui.small(&e.label);
                    outcome_label(ui, &u.log, &e.label);
                });
            }
        });
}
