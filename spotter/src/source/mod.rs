//! Frame sources: one trait, five kinds, one module each (`rpicam:` in
//! [`rpicam`], `v4l2:` in [`v4l2`], `sim:` and `sim-rays:` in [`sim`],
//! `file:` in [`file`]). The rest of the spotter sees only [`FrameSource`].
//! The free-running cameras' rules for answering a trigger (wait, repeat,
//! stall, restart) are in [`freshness`].

use mimikry_geometry::Intrinsics;

use crate::leds::Lighting;

pub mod file;
pub mod freshness;
pub mod rpicam;
pub mod sim;
pub mod v4l2;

pub use file::{FileSource, image_paths, read_grey_image};
pub use rpicam::{RpicamSettings, RpicamSource};
pub use sim::{SimSettings, SimSource};

/// Why a frame could not be had.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The source spec is not `rpicam:[N]`, `v4l2:DEVICE`, `sim:` or `file:PATH`.
    #[error(
        "source {spec:?}: expected rpicam: (or rpicam:N), v4l2:/dev/videoN, sim: or \
         file:FRAMES.mrec|DIR|GLOB"
    )]
    Spec {
        /// What was given.
        spec: String,
    },
    /// The device cannot be used.
    #[error("camera {device}: {reason}")]
    Device {
        /// Device path.
        device: String,
        /// What went wrong.
        reason: String,
    },
    /// The virtual studio could not be set up or render.
    #[error("sim source: {reason}")]
    Sim {
        /// What went wrong.
        reason: String,
    },
    /// A recorded frame or image file is unusable.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What is wrong.
        reason: String,
    },
}

/// What a capture is for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaptureRequest {
    /// The beholder's frame number (from the trigger).
    pub frame: u64,
    /// When the beholder sent the trigger, its clock, nanoseconds since the
    /// Unix epoch (0: no trigger). The virtual studio times its
    /// free-running cameras' frames by it.
    pub trigger_unix_ns: u64,
    /// The lights that are on: white while estimating the pose (the floor
    /// target is what the camera should see), IR while detecting.
    pub lighting: Lighting,
}

/// An IR-lit capture of `frame` (the sources' tests).
#[cfg(test)]
pub(crate) fn ir(frame: u64) -> CaptureRequest {
    CaptureRequest {
        frame,
        trigger_unix_ns: 0,
        lighting: Lighting::Ir,
    }
}

/// When a frame was taken, by the camera's own account.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameTime {
    /// The sensor's start of frame (the first row read out; its exposure
    /// began `exposure_us` earlier), nanoseconds since the Unix epoch on
    /// this spotter's clock.
    pub sensor_unix_ns: Option<u64>,
    /// Exposure time, microseconds.
    pub exposure_us: Option<u32>,
    /// Analogue gain, a factor.
    pub analogue_gain: Option<f32>,
    /// Frame duration, microseconds.
    pub frame_duration_us: Option<u32>,
    /// Rolling-shutter readout, the last row's start after the first's,
    /// microseconds (the source's setting: cameras do not say).
    pub readout_us: Option<u32>,
    /// The camera's frame counter (frames missed included).
    pub sequence: Option<u64>,
}

impl FrameTime {
    /// The Rays message's exposure of a frame of `rows_px` rows (`None`
    /// without a sensor timestamp).
    pub fn exposure(&self, rows_px: u32) -> Option<mimikry_protocol::Exposure> {
        let start_of_frame = self.sensor_unix_ns?;
        let exposure_ns = u64::from(self.exposure_us.unwrap_or(0)) * 1000;
        Some(mimikry_protocol::Exposure {
            start_unix_ns: start_of_frame.saturating_sub(exposure_ns),
            exposure_ns: u32::try_from(exposure_ns).unwrap_or(u32::MAX),
            readout_ns: self.readout_us.unwrap_or(0).saturating_mul(1000),
            rows_px,
            camera_frame: self.sequence.unwrap_or(0),
        })
    }
}

/// What a free-running camera counts of itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CameraCounters {
    /// Frames the camera made that never reached the spotter (from its
    /// timestamps).
    pub missed_frames: u64,
    /// Frames that reached the spotter but were replaced by a newer one
    /// before a trigger took them.
    pub replaced_frames: u64,
    /// Triggers that got the last frame again (no new one had come).
    pub repeated_frames: u64,
    /// Times the camera was restarted after a stall or an exit.
    pub restarts: u64,
}

/// A captured grey frame (the workspace's one image type).
pub use mimikry_geometry::GreyView;

/// A camera, real or not.
pub trait FrameSource: Send {
    /// For logs and errors.
    fn describe(&self) -> String;
    /// Frame size, pixels.
    fn size(&self) -> (u32, u32);
    /// Captures one frame.
    fn capture(&mut self, request: &CaptureRequest) -> Result<GreyView<'_>, SourceError>;
    /// The blobs of the frame `request` asks for, without a frame: only the
    /// ray-level virtual studio (`sim-rays:`) knows them; every other source
    /// returns `None` and is captured and detected.
    fn detections(
        &mut self,
        _request: &CaptureRequest,
    ) -> Option<Result<Vec<mimikry_detection::Blob>, SourceError>> {
        None
    }
    /// When the frame last captured was taken, if the camera says
    /// (`rpicam:` and `v4l2:`).
    fn frame_time(&self) -> Option<FrameTime> {
        None
    }
    /// What a free-running camera counts of itself.
    fn camera_counters(&self) -> CameraCounters {
        CameraCounters::default()
    }
    /// Intrinsics the source knows by itself (the virtual camera's), if any.
    fn known_intrinsics(&self) -> Option<Intrinsics> {
        None
    }
    /// For live intrinsic calibration: the virtual studio moves a board of
    /// `cols` x `rows` inner corners in front of the camera in white-lit
    /// frames. Real cameras see whatever the user holds up; they return false.
    fn show_calibration_board(&mut self, _cols: u32, _rows: u32, _square_mm: f64) -> bool {
        false
    }
}

/// Opens the source `spec` names.
pub fn open_source(
    spec: &str,
    sim: &SimSettings,
    v4l2: &v4l2::V4l2Settings,
    rpicam: &RpicamSettings,
) -> Result<Box<dyn FrameSource>, SourceError> {
    if let Some(camera) = spec.strip_prefix("rpicam:") {
        let index = if camera.is_empty() {
            0
        } else {
            camera.parse().map_err(|_| SourceError::Spec {
                spec: spec.to_string(),
            })?
        };
        Ok(Box::new(RpicamSource::open(index, rpicam)?))
    } else if let Some(device) = spec.strip_prefix("v4l2:") {
        Ok(Box::new(v4l2::V4l2Source::open(device, v4l2)?))
    } else if let Some(camera) = spec.strip_prefix("sim-rays:") {
        let camera = if camera.is_empty() {
            sim.camera.clone()
        } else {
            camera.to_string()
        };
        Ok(Box::new(SimSource::new(&SimSettings {
            camera,
            rays_only: true,
            ..sim.clone()
        })?))
    } else if spec == "sim:" || spec == "sim" {
        Ok(Box::new(SimSource::new(sim)?))
    } else if let Some(camera) = spec.strip_prefix("sim:") {
        Ok(Box::new(SimSource::new(&SimSettings {
            camera: camera.to_string(),
            ..sim.clone()
        })?))
    } else if let Some(path) = spec.strip_prefix("file:") {
        Ok(Box::new(FileSource::open(path)?))
    } else {
        Err(SourceError::Spec {
            spec: spec.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open_err(spec: &str) -> SourceError {
        match open_source(
            spec,
            &SimSettings::default(),
            &v4l2::V4l2Settings::default(),
            &RpicamSettings::default(),
        ) {
            Ok(s) => panic!("{spec} opened as {}", s.describe()),
            Err(e) => e,
        }
    }

    #[test]
    fn bad_specs_are_named() {
        let e = open_err("camera0");
        assert!(e.to_string().contains("\"camera0\""), "{e}");
        let e = open_err("sim:nosuchcam");
        assert!(e.to_string().contains("no camera \"nosuchcam\""), "{e}");
        let e = open_err("rpicam:first");
        assert!(e.to_string().contains("\"rpicam:first\""), "{e}");
        let e = open_err("file:/nonexistent/*.pgm");
        assert!(e.to_string().contains("no image files"), "{e}");
    }
}
