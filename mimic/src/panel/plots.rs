//! The main window's plots: frame rate, latency and markers over the last
//! seconds.

use bevy_egui::egui;
use egui_plot::{Line, Plot, PlotPoints};

use super::Main;

/// Frame rate, latency and markers over the last seconds.
pub(super) fn plots_section(ui: &mut egui::Ui, u: &Main) {
    ui.strong("Last seconds");
    let now = u.time.elapsed_secs_f64();
    let h = &u.view.history;
    for (name, series, unit) in [
        ("frame rate", &h.frame_rate_hz, "Hz"),
        ("latency", &h.latency_ms, "ms"),
        ("markers measured", &h.markers, ""),
    ] {
        let Some(last) = series.back() else {
            // A replay has no live frame rate or latency.
            continue;
        };
        ui.small(format!("{name}: {:.1} {unit}", last.value));
        let points: PlotPoints = series.iter().map(|s| [s.t_s - now, s.value]).collect();
        Plot::new(name)
            .height(60.0)
            .width(280.0)
            .show_axes([false, true])
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .include_y(0.0)
            .show(ui, |p| p.line(Line::new(name, points)));
    }
}
