//! The "Wand calibration" window: start, each camera's coverage as a heat
//! map over its image while the beholder collects, its views, stop and
//! solve, the result with its grade, accept (the poses saved and sent to
//! the spotters) or discard. The beholder does the work; the window sends
//! the steps and draws its `WandProgress`. The settings are the
//! beholder's `[wand]` (a step carries none): the L-frame's marker height
//! (`l_frame_height_mm`) is told in the progress's message at Start.

use bevy::ecs::system::SystemParam;
use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};
use mimikry_calibration::Grade;
use mimikry_protocol::{CommandAction, WandCamera, WandPhase, WandProgress, WandStep};

use super::{PanelState, outcome_label, send};
use crate::AppMode;
use crate::commands::{CommandLog, SendCommand};
use crate::view::SystemView;

/// Width of one camera's heat map, points.
const MAP_WIDTH: f32 = 144.0;

/// What the window reads and changes.
#[derive(SystemParam)]
pub(super) struct WandUi<'w> {
    mode: Res<'w, State<AppMode>>,
    view: Res<'w, SystemView>,
    log: Res<'w, CommandLog>,
    state: ResMut<'w, PanelState>,
    send: MessageWriter<'w, SendCommand>,
}

/// The steps, in the window's order.
pub(crate) const STEPS: [(WandStep, &str); 4] = [
    (WandStep::Start, "Start"),
    (WandStep::Stop, "Stop and solve"),
    (WandStep::Accept, "Accept"),
    (WandStep::Discard, "Discard"),
];

/// Which of [`STEPS`] make sense when the calibration stands at `phase`
/// (`None`: none has run).
pub(crate) fn steps_enabled(phase: Option<WandPhase>) -> [bool; 4] {
    use WandPhase::*;
    match phase {
        None | Some(Accepted | Discarded) => [true, false, false, false],
        Some(Collecting) => [false, true, false, true],
        Some(Solved) => [true, false, true, true],
        Some(Failed) => [true, false, false, true],
    }
}

/// Whether a calibration is under way (the window stays open).
fn running(progress: Option<&WandProgress>) -> bool {
    progress.is_some_and(|p| {
        matches!(
            p.phase,
            WandPhase::Collecting | WandPhase::Solved | WandPhase::Failed
        )
    })
}

/// The colour of a coverage cell holding `count` of a map whose fullest
/// cell holds `max`: dark grey for none, then purple through orange to
/// pale yellow (by the square root, so that a few samples show).
pub fn heat_colour(count: u32, max: u32) -> egui::Color32 {
    if count == 0 || max == 0 {
        return egui::Color32::from_rgb(40, 40, 46);
    }
    const STOPS: [[f32; 3]; 4] = [
        [70.0, 20.0, 120.0],
        [200.0, 40.0, 110.0],
        [250.0, 140.0, 30.0],
        [255.0, 240.0, 120.0],
    ];
    let t = (count as f32 / max as f32).sqrt().clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f32;
    let c = |k: usize| (STOPS[i][k] + (STOPS[i + 1][k] - STOPS[i][k]) * f).round() as u8;
    egui::Color32::from_rgb(c(0), c(1), c(2))
}

/// The camera's line under its map.
pub(crate) fn camera_line(c: &WandCamera) -> String {
    let mut line = format!("{}: {} views", name(c), c.views);
    if let Some(rms) = c.reprojection_rms_px {
        line.push_str(&format!(", {rms:.2} px"));
    }
    if let Some(n) = c.samples_used {
        line.push_str(&format!(", {n} samples"));
    }
    if let Some(mm) = c.moved_mm {
        line.push_str(&format!(", moved {mm:.1} mm"));
    }
    line
}

fn name(c: &WandCamera) -> String {
    if c.name.is_empty() {
        format!("spotter {}", c.spotter_id)
    } else {
        c.name.clone()
    }
}

/// The result's line: grade and figures.
pub(crate) fn result_line(p: &WandProgress) -> Option<String> {
    let grade = p.grade.as_ref()?;
    let length = p
        .wand_length_rms_mm
        .map_or("a single marker (no length)".to_string(), |mm| {
            format!("wand length RMS {mm:.2} mm")
        });
    Some(format!(
        "{grade}: mean ray error {:.2} mm, {length}, {} samples",
        p.mean_ray_error_mm.unwrap_or(f32::NAN),
        p.samples_used.unwrap_or(0)
    ))
}

/// The window, top centre; open from the controls, and by itself while
/// a calibration runs.
pub(super) fn wand_window(mut contexts: EguiContexts, mut u: WandUi) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    let running = running(u.view.wand.as_ref());
    if !(u.state.wand_open || running) {
        return Ok(());
    }
    let mut open = true;
    let mut window = egui::Window::new("Wand calibration")
        .anchor(egui::Align2::CENTER_TOP, egui::vec2(0.0, 6.0))
        .default_width(3.0 * (MAP_WIDTH + 12.0))
        .resizable(false);
    if !running {
        window = window.open(&mut open);
    }
    window.show(&ctx, |ui| contents(ui, &mut u));
    if !open {
        u.state.wand_open = false;
    }
    Ok(())
}

fn contents(ui: &mut egui::Ui, u: &mut WandUi) {
    let live = *u.mode.get() == AppMode::Live;
    let progress = u.view.wand.clone();
    let enabled = steps_enabled(progress.as_ref().map(|p| p.phase));
    ui.add_enabled_ui(live, |ui| {
        ui.horizontal(|ui| {
            for ((step, label), on) in STEPS.into_iter().zip(enabled) {
                if ui.add_enabled(on, egui::Button::new(label)).clicked() {
                    send(&mut u.send, 0, CommandAction::WandCalibration { step });
                }
            }
        });
    });
    // The newest step sent, and whether the beholder acknowledged it.
    if let Some(last) = u
        .log
        .entries
        .iter()
        .rev()
        .find(|e| e.label.starts_with("wand calibration: "))
    {
        let label = last.label.clone();
        ui.horizontal(|ui| {
            ui.small(&label);
            outcome_label(ui, &u.log, &label);
        });
    }
    let Some(p) = progress else {
        ui.label(
            "Lay the L-frame on the floor, press Start, keep it still for two seconds, \
             take it away and wave the wand through the whole volume for 30 to 60 s.",
        );
        ui.small(
            "The floor is taken the beholder's [wand] l_frame_height_mm below the L-frame's \
             marker centres (a marker's radius plus the frame's thickness; 0: their plane); \
             the beholder tells its value at Start.",
        );
        return;
    };
    ui.label(format!(
        "{} — {:.0} s collected",
        phase_name(p.phase),
        p.collected_s
    ));
    if let Some(m) = &p.message {
        ui.small(m);
    }
    if let Some(line) = result_line(&p) {
        ui.strong(line);
        ui.small(grades_text());
    }
    egui::Grid::new("wand_maps")
        .spacing(egui::vec2(12.0, 6.0))
        .show(ui, |ui| {
            for (n, c) in p.cameras.iter().enumerate() {
                ui.vertical(|ui| {
                    heat_map(ui, c);
                    ui.small(camera_line(c));
                });
                if n % 3 == 2 {
                    ui.end_row();
                }
            }
        });
}

fn phase_name(phase: WandPhase) -> &'static str {
    match phase {
        WandPhase::Collecting => "collecting",
        WandPhase::Solved => "solved",
        WandPhase::Failed => "failed",
        WandPhase::Accepted => "accepted",
        WandPhase::Discarded => "discarded",
    }
}

/// The grades' thresholds, best first.
pub(crate) fn grades_text() -> String {
    let mut parts: Vec<String> = Grade::THRESHOLDS
        .iter()
        .map(|(g, ray, wand)| format!("{g:?} <= {ray} / {wand}"))
        .collect();
    parts.push("else Poor".into());
    format!(
        "grades (mean ray error mm / wand length RMS mm): {}",
        parts.join(", ")
    )
}

/// One camera's coverage drawn over the shape of its image.
fn heat_map(ui: &mut egui::Ui, c: &WandCamera) {
    let (cols, rows) = (usize::from(c.coverage_cols), usize::from(c.coverage_rows));
    let aspect = if c.width_px > 0 {
        c.height_px as f32 / c.width_px as f32
    } else {
        0.75
    };
    let size = egui::vec2(MAP_WIDTH, MAP_WIDTH * aspect);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    if cols == 0 || rows == 0 || c.coverage.len() != cols * rows {
        painter.rect_filled(rect, 0.0, heat_colour(0, 0));
        return;
    }
    let max = c.coverage.iter().copied().max().unwrap_or(0);
    let cell = egui::vec2(size.x / cols as f32, size.y / rows as f32);
    for (i, count) in c.coverage.iter().enumerate() {
        let min = rect.min + egui::vec2((i % cols) as f32 * cell.x, (i / cols) as f32 * cell.y);
        painter.rect_filled(
            egui::Rect::from_min_size(min, cell),
            0.0,
            heat_colour(*count, max),
        );
    }
}
