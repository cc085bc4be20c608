//! The main window's spotter table.

use bevy_egui::egui;
use mimikry_protocol::CounterName;

use super::{Main, egui_colour};
use crate::layers::camera_colour;
use crate::view::SystemView;

/// One row of the table, as text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Row {
    /// The spotter's id.
    pub id: u16,
    /// Its name, or its id before its Hello.
    pub name: String,
    /// Its state, "offline" when the beholder says so, "?" before a Status,
    /// with ", camera failing" while its camera does not deliver and
    /// ", moved" while the beholder holds its camera for moved.
    pub state: String,
    /// The spotter's own words (shown on hover).
    pub message: Option<String>,
    /// "yes", "no" or "" before a Status; then frames per second, blobs per
    /// frame, dropped frames, the pose's reprojection error in pixels and
    /// the 99th percentile of its delivery time (trigger to rays at the
    /// beholder, milliseconds; "-" before the beholder says) and its
    /// clock's offset from the beholder's (milliseconds, "-" likewise),
    /// and how long before the last trigger its newest frame was seen
    /// (milliseconds; "-" for a camera that does not say when it exposed),
    /// and how far its rays pass the tracked markers (the median,
    /// millimetres; "-" while not tracking) with the correction the
    /// beholder applies to them, if it re-solved the camera.
    pub cells: [String; 9],
}

/// The table's columns.
pub(crate) const COLUMNS: [&str; 11] = [
    "id",
    "state",
    "pose",
    "fps",
    "blobs",
    "dropped",
    "rms px",
    "delivery ms",
    "clock ms",
    "frame age ms",
    "rays mm",
];

/// Every spotter: state, calibration, rate, blobs, drops, pose error,
/// delivery time, clock offset, the age of its newest frame at the last
/// trigger (cameras that say when they exposed), its rays' residual and
/// correction (continuous calibration), at
/// `now_s` (a spotter unheard of for `timeout_s` is offline until the
/// beholder says).
pub(crate) fn rows(view: &SystemView, now_s: f64, timeout_s: f64) -> Vec<Row> {
    view.spotters
        .iter()
        .map(|(id, s)| {
            let online = view.spotter_online(*id, now_s, timeout_s);
            let offline = || "offline".to_string();
            let name = s.name.clone().unwrap_or_else(|| format!("{id}"));
            let delivery = view
                .beholder
                .as_ref()
                .and_then(|b| b.counter(CounterName::SpotterDeliveryUs(*id)))
                .map_or("-".into(), |us| format!("{:.1}", us as f64 / 1000.0));
            let clock = view
                .beholder
                .as_ref()
                .and_then(|b| b.signed_counter(CounterName::SpotterClockOffsetUs(*id)))
                .map_or("-".into(), |us| format!("{:+.2}", us as f64 / 1000.0));
            let age = view
                .beholder
                .as_ref()
                .and_then(|b| b.signed_counter(CounterName::SpotterFrameAgeUs(*id)))
                .map_or("-".into(), |us| format!("{:.1}", us as f64 / 1000.0));
            let beholder_says = |name| view.beholder.as_ref().and_then(|b| b.counter(name));
            let moved = beholder_says(CounterName::SpotterMoved(*id)) == Some(1);
            let rays = rays_cell(
                beholder_says(CounterName::SpotterResidualUm(*id)),
                beholder_says(CounterName::SpotterCorrectionMdeg(*id)),
                beholder_says(CounterName::SpotterCorrectionUm(*id)),
            );
            match &s.status {
                Some(st) => Row {
                    id: *id,
                    name,
                    state: if !online {
                        offline()
                    } else if s.counter(CounterName::CameraFailing) == Some(1) {
                        // A camera that stopped delivering is what to see first.
                        format!("{}, camera failing", st.state)
                    } else if moved {
                        format!("{}, moved", st.state)
                    } else {
                        st.state.clone()
                    },
                    message: st.message.clone(),
                    cells: [
                        if st.calibrated { "yes" } else { "no" }.into(),
                        format!("{:.0}", st.frame_rate_hz),
                        format!("{:.1}", st.blobs_per_frame),
                        format!("{}", s.counter(CounterName::DroppedFrames).unwrap_or(0)),
                        st.reprojection_rms_px
                            .map_or("-".into(), |r| format!("{r:.2}")),
                        delivery,
                        clock,
                        age,
                        rays,
                    ],
                },
                None => Row {
                    id: *id,
                    name,
                    state: if online { "?".into() } else { offline() },
                    message: None,
                    cells: Default::default(),
                },
            }
        })
        .collect()
}

/// The residual (micrometres) and the correction (millidegrees,
/// micrometres) as the "rays mm" cell: "0.45", "0.47, corrected 0.50 deg
/// 10.1 mm", "-".
fn rays_cell(residual_um: Option<u64>, mdeg: Option<u64>, um: Option<u64>) -> String {
    let residual = residual_um.map_or("-".into(), |r| format!("{:.2}", r as f64 / 1000.0));
    match (mdeg.unwrap_or(0), um.unwrap_or(0)) {
        (0, 0) => residual,
        (mdeg, um) => format!(
            "{residual}, corrected {:.2} deg {:.1} mm",
            mdeg as f64 / 1000.0,
            um as f64 / 1000.0
        ),
    }
}

/// The table.
pub(super) fn spotters_section(ui: &mut egui::Ui, u: &Main) {
    ui.strong("Spotters");
    if u.view.spotters.is_empty() {
        ui.small("none heard of yet");
        return;
    }
    let now = u.time.elapsed_secs_f64();
    let timeout = u.settings.0.network.disconnected_after_ms / 1000.0;
    egui::Grid::new("spotters").striped(true).show(ui, |ui| {
        for h in COLUMNS {
            ui.small(h);
        }
        ui.end_row();
        for row in rows(&u.view, now, timeout) {
            ui.colored_label(egui_colour(camera_colour(row.id)), row.name);
            let r = ui.label(row.state);
            // The spotter's own words, on hover: they can be long.
            if let Some(m) = &row.message {
                r.on_hover_text(m);
            }
            for cell in row.cells {
                ui.label(cell);
            }
            ui.end_row();
        }
    });
}
