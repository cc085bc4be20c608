//! The main window's controls: pose estimation, matching, threshold,
//! recording and shutdown.

use bevy_egui::egui;
use mimikry_protocol::{AlignMode, CommandAction, CounterName, RecordingKind};

use super::{Main, outcome_label, send};
use crate::AppMode;

/// Pose estimation, matching, threshold, recording, shutdown.
pub(super) fn controls_section(ui: &mut egui::Ui, u: &mut Main) {
    ui.strong("Controls");
    let live = *u.mode.get() == AppMode::Live;
    let ids: Vec<u16> = u.view.spotters.keys().copied().collect();
    ui.horizontal(|ui| {
        ui.label("spotter");
        let name = |id: u16| {
            if id == 0 {
                "all".to_string()
            } else {
                format!("{id}")
            }
        };
        egui::ComboBox::from_id_salt("target")
            .selected_text(name(u.state.target))
            .show_ui(ui, |ui| {
                ui.selectable_value(&mut u.state.target, 0, "all");
                for id in &ids {
                    ui.selectable_value(&mut u.state.target, *id, name(*id));
                }
            });
    });
    ui.add_enabled_ui(live, |ui| {
        let target = u.state.target;
        ui.horizontal(|ui| {
            if ui.button("Estimate pose").clicked() {
                send(&mut u.send, target, CommandAction::EstimatePose);
            }
            outcome_label(
                ui,
                &u.log,
                &crate::commands::label(&CommandAction::EstimatePose, target),
            );
        });
        ui.horizontal(|ui| {
            if ui.button("Match model").clicked() {
                send(&mut u.send, 0, CommandAction::MatchModel);
            }
            outcome_label(ui, &u.log, "match model");
        });
        ui.horizontal(|ui| {
            ui.add(egui::Slider::new(&mut u.state.threshold, 1..=255).text("threshold"));
            let threshold = u.state.threshold;
            if ui.button("Set").clicked() {
                send(
                    &mut u.send,
                    target,
                    CommandAction::SetThreshold { threshold },
                );
            }
        });
        for (what, name) in [
            (RecordingKind::Rays, "rays"),
            (RecordingKind::Frames, "frames"),
        ] {
            ui.horizontal(|ui| {
                ui.label(format!("record {name}"));
                if ui.button("Start").clicked() {
                    send(&mut u.send, 0, CommandAction::StartRecording { what });
                }
                if ui.button("Stop").clicked() {
                    send(&mut u.send, 0, CommandAction::StopRecording { what });
                }
            });
        }
        recording_status(ui, u);
        alignment_control(ui, u);
        if ui.button("Wand calibration…").clicked() {
            u.state.wand_open = true;
        }
        if ui
            .button(
                egui::RichText::new("Shut down the system…")
                    .color(egui::Color32::from_rgb(255, 120, 120)),
            )
            .clicked()
        {
            u.state.confirm_shutdown = true;
        }
    });
    if !live {
        ui.small("Commands need a live system; the debug layers work in a replay.");
    }
}

/// How the beholder aligns free-running cameras: accurate (interpolated,
/// the joints one camera frame behind), low latency (extrapolated) or off.
fn alignment_control(ui: &mut egui::Ui, u: &mut Main) {
    let current = u
        .view
        .beholder
        .as_ref()
        .and_then(|b| b.counter(CounterName::AlignmentMode));
    ui.horizontal(|ui| {
        ui.label("align cameras");
        for mode in [AlignMode::Accurate, AlignMode::LowLatency, AlignMode::Off] {
            if ui
                .selectable_label(current == Some(mode.code()), mode.name())
                .clicked()
            {
                send(&mut u.send, 0, CommandAction::SetAlignment { mode });
            }
        }
    });
}

/// What the beholder and spotters say about their recordings.
fn recording_status(ui: &mut egui::Ui, u: &Main) {
    if let Some(b) = &u.view.beholder
        && let Some(bytes) = b.counter(CounterName::RecordingBytes)
    {
        let what = b.message.as_deref().unwrap_or("recording rays");
        let secs = b.counter(CounterName::RecordingMs).unwrap_or(0) as f64 / 1000.0;
        ui.small(format!("{what}: {secs:.0} s, {:.1} MB", bytes as f64 / 1e6));
    }
    for (id, s) in &u.view.spotters {
        if let (Some(frames), Some(st)) = (s.counter(CounterName::RecordedFrames), &s.status) {
            ui.small(format!(
                "spotter {id}: {} ({frames} frames)",
                st.message.as_deref().unwrap_or("recording frames")
            ));
        }
    }
}
