//! The egui panels: connection and tracking state, the spotters, the
//! controls (pose, matching, threshold, recording, shutdown), debug layers,
//! camera images, plots, and in replay mode the timeline and the export
//! dialog. One function per panel; every button goes out as a
//! [`SendCommand`] and shows whether it was acknowledged.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};
use egui_plot::{Line, Plot, PlotPoints};
use mimikry_protocol::{CommandAction, ImageMode, RecordingKind, TrackingState};

use crate::commands::{CommandLog, Outcome, SendCommand};
use crate::config::RigChoice;
use crate::layers::{DebugLayers, camera_colour};
use crate::link::Link;
use crate::replay::{ExportJob, ReplayClock, ReplayTake};
use crate::rigs::ShownRigs;
use crate::scene::{OrbitCamera, ResetView};
use crate::view::{Preview, SystemView};
use crate::{AppMode, Connection, Settings};
use mimikry_protocol::CounterName;

/// What the panels remember between frames.
#[derive(Resource)]
pub struct PanelState {
    /// Threshold to send, 0..255.
    pub threshold: u8,
    /// Spotter the per-spotter commands go to (0 = all).
    pub target: u16,
    /// Preview mode to ask for.
    pub image_mode: ImageMode,
    /// JPEG quality to ask for.
    pub jpeg_quality: u8,
    /// Preview rate to ask for, Hz.
    pub image_rate_hz: f32,
    /// Preview downscale to ask for.
    pub downscale: u8,
    /// The camera image shown large.
    pub enlarged: Option<u16>,
    /// The shutdown confirmation is open.
    pub confirm_shutdown: bool,
    textures: BTreeMap<u16, (u64, egui::TextureHandle)>,
}

impl std::fmt::Debug for PanelState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PanelState")
            .field("target", &self.target)
            .field("image_mode", &self.image_mode)
            .field("enlarged", &self.enlarged)
            .finish_non_exhaustive()
    }
}

impl PanelState {
    /// The ImageStream command for the current settings.
    pub fn image_command(&self) -> CommandAction {
        CommandAction::ImageStream {
            mode: self.image_mode,
            jpeg_quality: self.jpeg_quality,
            max_rate_hz: self.image_rate_hz,
            downscale: self.downscale,
        }
    }

    fn new(settings: &Settings) -> PanelState {
        let i = &settings.0.images;
        PanelState {
            threshold: 160,
            target: 0,
            image_mode: i.mode.into(),
            jpeg_quality: i.jpeg_quality,
            image_rate_hz: i.max_rate_hz,
            downscale: i.downscale,
            enlarged: None,
            confirm_shutdown: false,
            textures: BTreeMap::new(),
        }
    }
}

/// The panels.
#[derive(Debug)]
pub struct PanelPlugin;

impl Plugin for PanelPlugin {
    fn build(&self, app: &mut App) {
        let settings = app
            .world()
            .get_resource::<Settings>()
            .cloned()
            .unwrap_or(Settings(crate::config::MimicConfig::default()));
        app.insert_resource(PanelState::new(&settings))
            .add_systems(EguiPrimaryContextPass, ui);
    }
}

/// The resources every panel may read or change.
#[derive(bevy::ecs::system::SystemParam)]
struct Ui<'w, 's> {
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
    link: Option<Res<'w, Link>>,
    take: Option<Res<'w, ReplayTake>>,
    clock: Option<ResMut<'w, ReplayClock>>,
    export: Option<ResMut<'w, ExportJob>>,
    cameras: Query<'w, 's, (&'static Camera, &'static GlobalTransform), With<OrbitCamera>>,
}

fn ui(mut contexts: EguiContexts, mut u: Ui) -> Result {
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
                    status_panel(ui, &mut u);
                    ui.separator();
                    controls_panel(ui, &mut u);
                    ui.separator();
                    view_panel(ui, &mut u);
                    ui.separator();
                    spotters_panel(ui, &u);
                    ui.separator();
                    plots_panel(ui, &u);
                    ui.separator();
                    commands_panel(ui, &u);
                });
        });
    if *u.mode.get() == AppMode::Live {
        images_panel(&ctx, &mut u);
    }
    if u.take.is_some() {
        timeline_panel(&ctx, &mut u);
        export_window(&ctx, &mut u);
    }
    shutdown_window(&ctx, &mut u);
    camera_labels(&ctx, &u);
    Ok(())
}

fn send(u: &mut Ui, spotter_id: u16, action: CommandAction) {
    u.send.write(SendCommand { spotter_id, action });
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

/// Connection, tracking state and the instruction for the actor.
fn status_panel(ui: &mut egui::Ui, u: &mut Ui) {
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
            if let Some(link) = &u.link {
                let dropped = link.dropped.load(Ordering::Relaxed);
                let bad = link.bad.load(Ordering::Relaxed);
                if dropped + bad > 0 {
                    ui.small(format!("{dropped} messages dropped, {bad} bad"));
                }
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
    let instruction = match state {
        TrackingState::Matching | TrackingState::Lost => {
            Some("Stand in a T-pose facing any direction.")
        }
        TrackingState::Idle if u.view.beholder.as_ref().is_some_and(|b| !b.calibrated) => {
            Some("Lay the floor target down and press \"Estimate pose\".")
        }
        TrackingState::Idle => Some("Press \"Match model\" when the actor is in the volume."),
        TrackingState::Tracking => None,
    };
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
        if let Some(m) = &b.message {
            ui.small(m);
        }
    }
}

/// Pose estimation, matching, threshold, recording, shutdown.
fn controls_panel(ui: &mut egui::Ui, u: &mut Ui) {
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
                send(u, target, CommandAction::EstimatePose);
            }
            outcome_label(
                ui,
                &u.log,
                &crate::commands::label(&CommandAction::EstimatePose, target),
            );
        });
        ui.horizontal(|ui| {
            if ui.button("Match model").clicked() {
                send(u, 0, CommandAction::MatchModel);
            }
            outcome_label(ui, &u.log, "match model");
        });
        ui.horizontal(|ui| {
            ui.add(egui::Slider::new(&mut u.state.threshold, 1..=255).text("threshold"));
            let threshold = u.state.threshold;
            if ui.button("Set").clicked() {
                send(u, target, CommandAction::SetThreshold { threshold });
            }
        });
        for (what, name) in [
            (RecordingKind::Rays, "rays"),
            (RecordingKind::Frames, "frames"),
        ] {
            ui.horizontal(|ui| {
                ui.label(format!("record {name}"));
                if ui.button("Start").clicked() {
                    send(u, 0, CommandAction::StartRecording { what });
                }
                if ui.button("Stop").clicked() {
                    send(u, 0, CommandAction::StopRecording { what });
                }
            });
        }
        recording_status(ui, u);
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

/// What the beholder and spotters say about their recordings.
fn recording_status(ui: &mut egui::Ui, u: &Ui) {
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

/// Rigs, debug layers and the camera.
fn view_panel(ui: &mut egui::Ui, u: &mut Ui) {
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

fn egui_colour(c: Color) -> egui::Color32 {
    let s = c.to_srgba();
    egui::Color32::from_rgb(
        (s.red * 255.0) as u8,
        (s.green * 255.0) as u8,
        (s.blue * 255.0) as u8,
    )
}

/// Every spotter: state, calibration, rate, blobs, drops, pose error.
fn spotters_panel(ui: &mut egui::Ui, u: &Ui) {
    ui.strong("Spotters");
    if u.view.spotters.is_empty() {
        ui.small("none heard of yet");
        return;
    }
    let now = u.time.elapsed_secs_f64();
    let timeout = u.settings.0.network.disconnected_after_ms / 1000.0;
    egui::Grid::new("spotters").striped(true).show(ui, |ui| {
        for h in ["id", "state", "pose", "fps", "blobs", "dropped", "rms px"] {
            ui.small(h);
        }
        ui.end_row();
        for (id, s) in &u.view.spotters {
            let online = u.view.spotter_online(*id, now, timeout);
            let name = s.name.clone().unwrap_or_else(|| format!("{id}"));
            ui.colored_label(egui_colour(camera_colour(*id)), name);
            match &s.status {
                Some(st) => {
                    let state = if online { st.state.as_str() } else { "offline" };
                    let r = ui.label(state);
                    // The spotter's own words, on hover: they can be long.
                    if let Some(m) = &st.message {
                        r.on_hover_text(m);
                    }
                    ui.label(if st.calibrated { "yes" } else { "no" });
                    ui.label(format!("{:.0}", st.frame_rate_hz));
                    ui.label(format!("{:.1}", st.blobs_per_frame));
                    ui.label(format!(
                        "{}",
                        s.counter(CounterName::DroppedFrames).unwrap_or(0)
                    ));
                    ui.label(
                        st.reprojection_rms_px
                            .map_or("-".into(), |r| format!("{r:.2}")),
                    );
                }
                None => {
                    ui.label(if online { "?" } else { "offline" });
                }
            }
            ui.end_row();
        }
    });
}

/// Frame rate, latency and markers over the last seconds.
fn plots_panel(ui: &mut egui::Ui, u: &Ui) {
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

/// The last commands and what became of them.
fn commands_panel(ui: &mut egui::Ui, u: &Ui) {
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

/// Camera previews: settings, thumbnails, one enlarged with its blobs.
fn images_panel(ctx: &egui::Context, u: &mut Ui) {
    egui::Window::new("Camera images")
        .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-6.0, 6.0))
        .default_width(220.0)
        .resizable(false)
        .show(ctx, |ui| {
            let mut changed = false;
            ui.horizontal(|ui| {
                for (m, name) in [
                    (ImageMode::Off, "off"),
                    (ImageMode::Grey, "grey"),
                    (ImageMode::Binarised, "binarised"),
                ] {
                    changed |= ui
                        .selectable_value(&mut u.state.image_mode, m, name)
                        .changed();
                }
            });
            changed |= ui
                .add(egui::Slider::new(&mut u.state.jpeg_quality, 1..=100).text("quality"))
                .drag_stopped();
            changed |= ui
                .add(egui::Slider::new(&mut u.state.downscale, 1..=8).text("downscale"))
                .drag_stopped();
            if changed {
                let action = u.state.image_command();
                send(u, u.state.target, action);
            }
            let ids: Vec<u16> = u.view.spotters.keys().copied().collect();
            egui::ScrollArea::vertical()
                .max_height(ctx.content_rect().height() - 160.0)
                .show(ui, |ui| {
                    egui::Grid::new("thumbnails").show(ui, |ui| {
                        for (n, id) in ids.iter().enumerate() {
                            let Some(tex) = texture(ctx, u, *id) else {
                                continue;
                            };
                            let size = tex.size_vec2();
                            let w = 104.0;
                            let shown = egui::vec2(w, w * size.y / size.x.max(1.0));
                            ui.vertical(|ui| {
                                let r = ui.add(
                                    egui::Image::new((tex.id(), shown)).sense(egui::Sense::click()),
                                );
                                overlay_blobs(ui, &r.rect, u, *id);
                                let name = u.view.spotters.get(id).and_then(|s| s.name.clone());
                                ui.small(name.unwrap_or_else(|| format!("spotter {id}")));
                                if r.on_hover_text("click to enlarge").clicked() {
                                    u.state.enlarged = Some(*id);
                                }
                            });
                            if n % 2 == 1 {
                                ui.end_row();
                            }
                        }
                    });
                });
        });
    if let Some(id) = u.state.enlarged {
        let mut open = true;
        egui::Window::new(format!("spotter {id}"))
            .open(&mut open)
            .show(ctx, |ui| {
                if let Some(tex) = texture(ctx, u, id) {
                    let size = tex.size_vec2();
                    let w = 640.0_f32.min(ctx.content_rect().width() * 0.6);
                    let r = ui.add(egui::Image::new((
                        tex.id(),
                        egui::vec2(w, w * size.y / size.x.max(1.0)),
                    )));
                    overlay_blobs(ui, &r.rect, u, id);
                }
            });
        if !open {
            u.state.enlarged = None;
        }
    }
}

/// The preview of spotter `id` as a texture, uploaded again only when a new
/// one arrived.
fn texture(ctx: &egui::Context, u: &mut Ui, id: u16) -> Option<egui::TextureHandle> {
    let s = u.view.spotters.get(&id)?;
    let p: &Preview = s.preview.as_ref()?;
    let generation = s.preview_generation;
    if let Some((g, tex)) = u.state.textures.get(&id)
        && *g == generation
    {
        return Some(tex.clone());
    }
    let image = egui::ColorImage::from_gray([p.width_px as usize, p.height_px as usize], &p.grey);
    let tex = match u.state.textures.remove(&id) {
        Some((_, mut tex)) => {
            tex.set(image, egui::TextureOptions::LINEAR);
            tex
        }
        None => ctx.load_texture(format!("spotter-{id}"), image, egui::TextureOptions::LINEAR),
    };
    u.state.textures.insert(id, (generation, tex.clone()));
    Some(tex)
}

/// Circles where the spotter found blobs (their pixels are of the full
/// camera image; the preview may be scaled down).
fn overlay_blobs(ui: &egui::Ui, rect: &egui::Rect, u: &Ui, id: u16) {
    let Some(s) = u.view.spotters.get(&id) else {
        return;
    };
    let Some(p) = &s.preview else { return };
    let full_w = u
        .view
        .cameras
        .get(&id)
        .map_or(p.width_px as f32 * f32::from(u.state.downscale), |c| {
            c.size_px[0] as f32
        });
    let scale = rect.width() / full_w.max(1.0);
    let painter = ui.painter_at(*rect);
    for b in &p.blobs_px {
        let at = rect.min + egui::vec2((b[0] + 0.5) * scale, (b[1] + 0.5) * scale);
        painter.circle_stroke(
            at,
            4.0,
            egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 60, 60)),
        );
    }
}

/// Play / pause / step, the timeline and the speed (replay mode).
fn timeline_panel(ctx: &egui::Context, u: &mut Ui) {
    let (Some(take), Some(clock)) = (u.take.as_ref(), u.clock.as_mut()) else {
        return;
    };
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
                        let (tracked, _) = crate::replay::tracked(take);
                        ui.small(format!("{} frames, {tracked} tracked", take.frames.len()));
                    }
                }
            });
        });
}

/// The export dialog (replay mode): CSV, C3D and BVH with a progress bar.
fn export_window(ctx: &egui::Context, u: &mut Ui) {
    let (Some(take), Some(job)) = (u.take.as_ref(), u.export.as_mut()) else {
        return;
    };
    egui::Window::new("Export")
        .default_open(false)
        .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-8.0, 8.0))
        .show(ctx, |ui| {
            if job.csv.is_empty() && job.c3d.is_empty() && job.bvh.is_empty() {
                job.suggest(&take.path);
            }
            let job = &mut **job;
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

/// The shutdown confirmation.
fn shutdown_window(ctx: &egui::Context, u: &mut Ui) {
    if !u.state.confirm_shutdown {
        return;
    }
    egui::Window::new("Shut down?")
        .collapsible(false)
        .resizable(false)
        .anchor(egui::Align2::CENTER_CENTER, egui::vec2(0.0, 0.0))
        .show(ctx, |ui| {
            ui.label("This stops the beholder and every spotter.");
            ui.horizontal(|ui| {
                if ui.button("Shut down").clicked() {
                    send(u, 0, CommandAction::Shutdown);
                    u.state.confirm_shutdown = false;
                }
                if ui.button("Cancel").clicked() {
                    u.state.confirm_shutdown = false;
                }
            });
        });
}

/// Camera names beside their frusta.
fn camera_labels(ctx: &egui::Context, u: &Ui) {
    if !u.layers.cameras {
        return;
    }
    let Ok((camera, transform)) = u.cameras.single() else {
        return;
    };
    let painter = ctx.layer_painter(egui::LayerId::new(
        egui::Order::Background,
        egui::Id::new("camera-labels"),
    ));
    for (id, f) in &u.view.cameras {
        let Ok(p) = camera.world_to_viewport(transform, f.centre_m) else {
            continue;
        };
        painter.text(
            egui::pos2(p.x, p.y - 12.0),
            egui::Align2::CENTER_BOTTOM,
            &f.name,
            egui::FontId::proportional(13.0),
            egui_colour(camera_colour(*id)),
        );
    }
}
