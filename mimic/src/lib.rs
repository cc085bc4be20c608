//! The mimic: Mimikry's Bevy visualiser and control panel.
//!
//! One plugin per feature: [`link::LinkPlugin`] (the live connection),
//! [`replay::ReplayPlugin`] (recordings), [`scene::ScenePlugin`] (floor,
//! target, orbit camera), [`rigs::RigsPlugin`] (simple and complex rig),
//! [`layers::LayersPlugin`] (rays, intersections, frusta),
//! [`panel::PanelPlugin`] (the egui panels, camera images and plots) and
//! [`capture::CapturePlugin`] (`--screenshot`). States: [`AppMode`] (live or
//! replay), [`Connection`] (to the beholder) and [`Phase`] (the tracking
//! state). The algorithms it needs (retargeting the humanoid, the mannequin)
//! are plain functions in [`retarget`] and [`mannequin`].

#![forbid(unsafe_code)]

pub mod capture;
pub mod commands;
pub mod config;
pub mod layers;
pub mod link;
pub mod mannequin;
pub mod panel;
pub mod replay;
pub mod retarget;
pub mod rigs;
pub mod scene;
pub mod view;

#[cfg(test)]
mod tests;

use std::path::PathBuf;

/// The Bevy this crate is built on (for tests and tools that use its types).
pub use bevy;

use bevy::prelude::*;
use mimikry_protocol::TrackingState;

use crate::commands::{CommandLog, SendCommand};
use crate::config::MimicConfig;
use crate::view::SystemView;

/// Live against a beholder, or a recording played back.
#[derive(States, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum AppMode {
    /// Connected to a running beholder.
    #[default]
    Live,
    /// Playing a recording.
    Replay,
}

/// The connection to the beholder (live mode).
#[derive(States, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Connection {
    /// Nothing heard for a while.
    #[default]
    Disconnected,
    /// Messages arrive.
    Connected,
}

/// The system's phase: the beholder's tracking state.
#[derive(States, Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Phase {
    /// Waiting for calibrated spotters.
    #[default]
    Idle,
    /// Looking for the T-pose.
    Matching,
    /// Tracking.
    Tracking,
    /// Tracking lost, re-acquiring.
    Lost,
}

impl From<TrackingState> for Phase {
    fn from(s: TrackingState) -> Phase {
        match s {
            TrackingState::Idle => Phase::Idle,
            TrackingState::Matching => Phase::Matching,
            TrackingState::Tracking => Phase::Tracking,
            TrackingState::Lost => Phase::Lost,
        }
    }
}

/// What the mimic was started with.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The configuration.
    pub config: MimicConfig,
    /// Play this recording instead of connecting.
    pub replay: Option<PathBuf>,
    /// Save a screenshot here after `exit_after_frames` frames, then exit.
    pub screenshot: Option<PathBuf>,
    /// Exit after this many frames (in replay mode: counted from when the
    /// recording is loaded).
    pub exit_after_frames: Option<u32>,
}

/// The configuration the plugins read.
#[derive(Debug, Clone, Resource)]
pub struct Settings(pub MimicConfig);

/// The camera previews the user asked for: the images window sets them,
/// the link asks for them again after a reconnect.
#[derive(Debug, Clone, Copy, PartialEq, Resource)]
pub struct PreviewRequest {
    /// Off, grey or binarised.
    pub mode: mimikry_protocol::ImageMode,
    /// JPEG quality, 1..=100.
    pub jpeg_quality: u8,
    /// Most previews a second, Hz.
    pub max_rate_hz: f32,
    /// Each side divided by this.
    pub downscale: u8,
    /// The spotter asked (0: every spotter).
    pub spotter_id: u16,
}

impl PreviewRequest {
    /// The configured previews, for every spotter.
    pub fn configured(config: &MimicConfig) -> PreviewRequest {
        let i = &config.images;
        PreviewRequest {
            mode: i.mode.into(),
            jpeg_quality: i.jpeg_quality,
            max_rate_hz: i.max_rate_hz,
            downscale: i.downscale,
            spotter_id: 0,
        }
    }

    /// The ImageStream command that asks for them.
    pub fn command(&self) -> mimikry_protocol::CommandAction {
        mimikry_protocol::CommandAction::ImageStream {
            mode: self.mode,
            jpeg_quality: self.jpeg_quality,
            max_rate_hz: self.max_rate_hz,
            downscale: self.downscale,
        }
    }
}

/// The state shared by every feature: the view of the system, the command
/// log, the states and the command message. Needs no rendering, so tests
/// run it on `MinimalPlugins`.
#[derive(Debug, Default)]
pub struct CorePlugin {
    /// The configuration.
    pub config: MimicConfig,
    /// The mode to start in.
    pub mode: AppMode,
}

impl Plugin for CorePlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<bevy::state::app::StatesPlugin>() {
            app.add_plugins(bevy::state::app::StatesPlugin);
        }
        app.insert_resource(Settings(self.config.clone()))
            .insert_resource(PreviewRequest::configured(&self.config))
            .insert_resource(SystemView {
                keep_s: self.config.view.plot_seconds,
                ..SystemView::default()
            })
            .insert_resource(CommandLog::new(self.config.network.ack_timeout_ms / 1000.0))
            .insert_resource(layers::DebugLayers {
                rays: self.config.view.rays,
                intersections: self.config.view.intersections,
                cameras: self.config.view.cameras,
            })
            .insert_state(self.mode)
            .init_state::<Connection>()
            .init_state::<Phase>()
            .add_message::<SendCommand>()
            .add_systems(PreUpdate, follow_phase);
    }
}

/// The phase follows the last frame's tracking state.
fn follow_phase(
    view: Res<SystemView>,
    phase: Res<State<Phase>>,
    mut next: ResMut<NextState<Phase>>,
) {
    let p = Phase::from(view.tracking_state());
    if *phase.get() != p {
        next.set(p);
    }
}

/// The whole application for `options`.
pub fn app(options: Options) -> App {
    let cfg = options.config.clone();
    let mut app = App::new();
    let mut asset = AssetPlugin::default();
    // A glTF model is loaded from its own directory.
    let model = std::path::Path::new(&cfg.model.gltf);
    if !cfg.model.gltf.is_empty()
        && let Some(dir) = model.parent()
    {
        asset.file_path = dir.display().to_string();
    }
    let title = match &options.replay {
        Some(p) => format!("Mimikry mimic: {}", p.display()),
        None => format!("Mimikry mimic: {}", cfg.network.control),
    };
    app.add_plugins(
        DefaultPlugins
            .set(WindowPlugin {
                primary_window: Some(Window {
                    title,
                    resolution: (cfg.view.window_width, cfg.view.window_height).into(),
                    ..default()
                }),
                ..default()
            })
            .set(asset)
            // Logging is set up by the binary (tracing-subscriber).
            .disable::<bevy::log::LogPlugin>(),
    );
    let mode = if options.replay.is_some() {
        AppMode::Replay
    } else {
        AppMode::Live
    };
    app.add_plugins(CorePlugin {
        config: cfg.clone(),
        mode,
    });
    match &options.replay {
        Some(path) => {
            app.add_plugins(replay::ReplayPlugin { path: path.clone() });
        }
        None => {
            app.add_plugins(link::LinkPlugin {
                control: cfg.network.control.clone(),
                output: cfg.network.output.clone(),
                disconnected_after_s: cfg.network.disconnected_after_ms / 1000.0,
            });
        }
    }
    app.add_plugins((
        bevy_egui::EguiPlugin::default(),
        scene::ScenePlugin,
        rigs::RigsPlugin {
            choice: cfg.view.rig,
            model: cfg.model.clone(),
        },
        layers::LayersPlugin,
        panel::PanelPlugin,
        capture::CapturePlugin {
            screenshot: options.screenshot.clone(),
            exit_after_frames: options.exit_after_frames,
        },
    ));
    app
}
