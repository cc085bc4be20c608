//! Frame sources: one trait, four kinds, one file each (`v4l2:` in
//! [`v4l2`], `sim:` and `sim-rays:` in [`sim`], `file:` in [`file`]). The
//! rest of the spotter sees only [`FrameSource`].

use mimikry_geometry::Intrinsics;

use crate::leds::Lighting;

pub mod file;
pub mod sim;
pub mod v4l2;

pub use file::{FileSource, image_paths, read_grey_image};
pub use sim::{SimSettings, SimSource};

/// Why a frame could not be had.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The source spec is not `v4l2:DEVICE`, `sim:` or `file:PATH`.
    #[error("source {spec:?}: expected v4l2:/dev/videoN, sim: or file:FRAMES.mrec|DIR|GLOB")]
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
    /// The lights that are on: white while estimating the pose (the floor
    /// target is what the camera should see), IR while detecting.
    pub lighting: Lighting,
}

/// An IR-lit capture of `frame` (the sources' tests).
#[cfg(test)]
pub(crate) fn ir(frame: u64) -> CaptureRequest {
    CaptureRequest {
        frame,
        lighting: Lighting::Ir,
    }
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
) -> Result<Box<dyn FrameSource>, SourceError> {
    if let Some(device) = spec.strip_prefix("v4l2:") {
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
        let e = open_err("file:/nonexistent/*.pgm");
        assert!(e.to_string().contains("no image files"), "{e}");
    }
}
