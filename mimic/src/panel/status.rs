//! The main window's first section: connection, tracking state and the
//! instruction for the actor.

use bevy_egui::egui;
use mimikry_protocol::{AlignMode, CounterName, TrackingState};

use super::Main;
use crate::{AppMode, Connection};

/// Connection, tracking state and the instruction for the actor.
pub(super) fn status_section(ui: &mut egui::Ui, u: &Main) {
    match u.mode.get() {
        AppMode::Live => {
            let (text, colour) = match u.connection.get() {
                Connection::Connected => ("connected", egui::Color32::LIGHT_GREEN),
                Connection::Disconnected => ("disconnected", egui::Color32::from_rgb(255, 90, 90)),
            };
            ui.horizontal(|ui| {
                ui.label("beholder");
                ui.colored_label(colour, text);
            });
            ui.small(&u.settings.0.network.control);
            let (dropped, bad) = (u.view.link_dropped, u.view.link_bad);
            if dropped + bad > 0 {
                ui.small(format!("{dropped} messages dropped, {bad} bad"));
            }
        }
        AppMode::Replay => {
            if let Some(take) = &u.take {
                let name = take.path.file_name().map_or_else(
                    || take.path.display().to_string(),
                    |n| n.to_string_lossy().to_string(),
                );
                ui.label(format!("replay: {name}"))
                    .on_hover_text(take.path.display().to_string());
                if let Some(e) = &take.error {
                    ui.colored_label(egui::Color32::from_rgb(255, 90, 90), e);
                }
                if let Some(n) = &take.note {
                    ui.colored_label(egui::Color32::from_rgb(255, 170, 60), n);
                }
            }
        }
    }
    let state = u.view.tracking_state();
    let (name, colour) = match state {
        TrackingState::Idle => ("idle", egui::Color32::LIGHT_GRAY),
        TrackingState::Matching => ("matching", egui::Color32::from_rgb(255, 210, 80)),
        TrackingState::Tracking => ("tracking", egui::Color32::LIGHT_GREEN),
        TrackingState::Lost => ("lost", egui::Color32::from_rgb(255, 90, 90)),
    };
    ui.horizontal(|ui| {
        ui.label("state");
        ui.colored_label(colour, egui::RichText::new(name).strong());
        if let Some((frame, _)) = &u.view.joints {
            ui.small(format!("frame {frame}"));
        }
    });
    let calibrated = u.view.beholder.as_ref().map(|b| b.calibrated);
    let instruction = instruction(state, calibrated);
    if let Some(text) = instruction {
        ui.label(egui::RichText::new(text).italics());
    }
    if let Some(b) = &u.view.beholder {
        ui.small(format!(
            "{:.0} frames/s, {} of {} spotters online",
            b.frame_rate_hz,
            b.counter(CounterName::SpottersOnline).unwrap_or(0),
            b.counter(CounterName::SpottersKnown).unwrap_or(0)
        ));
        if let Some(us) = b.counter(CounterName::FrameDeadlineUs) {
            ui.small(format!(
                "a frame waits up to {:.1} ms for a late spotter",
                us as f64 / 1000.0
            ));
        }
        if let Some(text) = alignment_line(b) {
            ui.small(text);
        }
        if let Some(m) = &b.message {
            ui.small(m);
        }
    }
}

/// The temporal alignment's mode and how far behind the trigger the joints
/// describe, from the beholder's Status.
pub(crate) fn alignment_line(b: &mimikry_protocol::Status) -> Option<String> {
    let mode = match AlignMode::from_code(b.counter(CounterName::AlignmentMode)?) {
        Some(AlignMode::Off) => return Some("cameras aligned in time: off".into()),
        Some(AlignMode::LowLatency) => "low latency",
        Some(AlignMode::Accurate) => "accurate",
        None => "?",
    };
    let ms = b.counter(CounterName::AlignmentDelayUs).unwrap_or(0) as f64 / 1000.0;
    Some(format!(
        "cameras aligned in time: {mode}, the joints {ms:.1} ms behind the trigger"
    ))
}

/// What the actor or the operator should do next, in `state`, with the
/// beholder calibrated or not (`None`: not heard of).
pub(crate) fn instruction(state: TrackingState, calibrated: Option<bool>) -> Option<&'static str> {
    match state {
        TrackingState::Matching | TrackingState::Lost => {
            Some("Stand in a T-pose facing any direction.")
        }
        TrackingState::Idle if calibrated == Some(false) => {
            Some("Lay the floor target down and press \"Estimate pose\".")
        }
        TrackingState::Idle => Some("Press \"Match model\" when the actor is in the volume."),
        TrackingState::Tracking => None,
    }
}
