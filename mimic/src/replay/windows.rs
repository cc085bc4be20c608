//! The replay's windows: the timeline (play, pause, step, speed, loop) and
//! the export dialog.

use std::sync::atomic::Ordering;

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};

use super::{ExportJob, ReplayClock, ReplayTake};

/// Draws the timeline and the export dialog.
pub(super) fn replay_windows(
    mut contexts: EguiContexts,
    take: Res<ReplayTake>,
    mut clock: ResMut<ReplayClock>,
    mut job: ResMut<ExportJob>,
) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    timeline_window(&ctx, &take, &mut clock);
    export_window(&ctx, &take, &mut job);
    Ok(())
}

/// Play / pause / step, the timeline and the speed (replay mode).
fn timeline_window(ctx: &egui::Context, take: &ReplayTake, clock: &mut ReplayClock) {
    egui::Window::new("Timeline")
        .title_bar(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_BOTTOM, egui::vec2(0.0, -6.0))
        .show(ctx, |ui| {
            ui.horizontal(|ui| {
                if ui
                    .button(if clock.playing {
                        "⏸ pause"
                    } else {
                        "▶ play"
                    })
                    .clicked()
                {
                    if !clock.playing && clock.position_s >= take.duration_s() {
                        clock.position_s = 0.0;
                    }
                    clock.playing = !clock.playing;
                }
                if ui.button("◀ step").clicked() {
                    clock.step(take, -1);
                }
                if ui.button("step ▶").clicked() {
                    clock.step(take, 1);
                }
                ui.add(
                    egui::Slider::new(&mut clock.speed, 0.1..=4.0)
                        .logarithmic(true)
                        .text("speed"),
                );
                ui.checkbox(&mut clock.looping, "loop");
                let end = take.duration_s().max(1e-3);
                let mut p = clock.position_s;
                let slider = ui.add(
                    egui::Slider::new(&mut p, 0.0..=end)
                        .show_value(false)
                        .text(format!("{:.2} / {:.2} s", clock.position_s, end)),
                );
                if slider.changed() {
                    clock.position_s = p;
                    clock.playing = false;
                }
                match take.progress() {
                    Some(p) if p < 1.0 => {
                        ui.add(
                            egui::ProgressBar::new(p)
                                .text("loading")
                                .desired_width(120.0),
                        );
                    }
                    None if !take.loaded => {
                        ui.spinner();
                        ui.small(format!("loading, {} frames", take.frames.len()));
                    }
                    _ => {
                        let (tracked, _) = super::tracked(take);
                        ui.small(format!("{} frames, {tracked} tracked", take.frames.len()));
                    }
                }
            });
        });
}

/// The export dialog (replay mode): CSV, C3D and BVH with a progress bar.
fn export_window(ctx: &egui::Context, take: &ReplayTake, job: &mut ExportJob) {
    egui::Window::new("Export")
        .default_open(false)
        .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-8.0, 8.0))
        .show(ctx, |ui| {
            if job.csv.is_empty() && job.c3d.is_empty() && job.bvh.is_empty() {
                job.suggest(&take.path);
            }
            egui::Grid::new("export").show(ui, |ui| {
                for (name, path) in [
                    ("joints CSV", &mut job.csv),
                    ("C3D", &mut job.c3d),
                    ("BVH", &mut job.bvh),
                ] {
                    ui.label(name);
                    ui.text_edit_singleline(path);
                    ui.end_row();
                }
            });
            ui.small("Empty: not written. C3D in millimetres, BVH in centimetres.");
            let ready = take.loaded && !take.frames.is_empty() && !job.running;
            if ui.add_enabled(ready, egui::Button::new("Export")).clicked() {
                job.start(take);
            }
            if !take.loaded {
                ui.small("waiting for the recording to load");
            }
            if job.running {
                let p = job.progress.load(Ordering::Relaxed) as f32 / 1000.0;
                ui.add(egui::ProgressBar::new(p).show_percentage());
            }
            job.poll();
            match &job.last {
                Some(Ok(text)) => {
                    ui.colored_label(egui::Color32::LIGHT_GREEN, text);
                }
                Some(Err(e)) => {
                    ui.colored_label(egui::Color32::from_rgb(255, 90, 90), e);
                }
                None => {}
            }
        });
}
