//! `--screenshot FILE.png --exit-after-frames N`: for tests and the
//! documentation. In replay mode frames count from when the recording is
//! loaded, so the picture shows the take, not the loading screen.

use std::path::PathBuf;

use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured};

use crate::replay::ReplayTake;

/// Screenshot and exit.
#[derive(Debug)]
pub struct CapturePlugin {
    /// Where to save the screenshot (PNG).
    pub screenshot: Option<PathBuf>,
    /// Frames to draw before the screenshot / exit.
    pub exit_after_frames: Option<u32>,
}

#[derive(Debug, Resource)]
struct CapturePlan {
    screenshot: Option<PathBuf>,
    after: u32,
    counted: u32,
    taken: bool,
}

impl Plugin for CapturePlugin {
    fn build(&self, app: &mut App) {
        if self.screenshot.is_none() && self.exit_after_frames.is_none() {
            return;
        }
        app.insert_resource(CapturePlan {
            screenshot: self.screenshot.clone(),
            after: self.exit_after_frames.unwrap_or(60),
            counted: 0,
            taken: false,
        })
        .add_systems(Last, count_frames);
    }
}

fn count_frames(
    mut commands: Commands,
    mut plan: ResMut<CapturePlan>,
    take: Option<Res<ReplayTake>>,
    mut exit: MessageWriter<AppExit>,
) {
    if plan.taken {
        return;
    }
    if take.is_some_and(|t| !t.loaded) {
        return;
    }
    plan.counted += 1;
    if plan.counted < plan.after {
        return;
    }
    plan.taken = true;
    let Some(path) = plan.screenshot.clone() else {
        exit.write(AppExit::Success);
        return;
    };
    commands
        .spawn(Screenshot::primary_window())
        .observe(move |shot: On<ScreenshotCaptured>, mut exit: MessageWriter<AppExit>| {
            let saved = shot
                .image
                .clone()
                .try_into_dynamic()
                .map_err(|e| e.to_string())
                .and_then(|img| img.to_rgb8().save(&path).map_err(|e| e.to_string()));
            match saved {
                Ok(()) => {
                    tracing::info!(path = %path.display(), "screenshot saved");
                    exit.write(AppExit::Success);
                }
                Err(e) => {
                    tracing::error!(path = %path.display(), error = %e, "cannot save the screenshot");
                    exit.write(AppExit::error());
                }
            }
        });
}
