//! `v4l2:/dev/videoN`: Video4Linux2 capture through the `v4l` crate.
//!
//! Serves any V4L2 capture device that streams GREY (the thesis's mode on
//! the Pi camera through the legacy `bcm2835-v4l2` driver), YUYV, NV12 or
//! YU12: the luma plane is the grey frame, so ordinary UVC webcams work
//! too. Memory-mapped buffers (3 by default, as the thesis). The format,
//! frame rate and exposure come from the configuration; the driver may
//! round them, and the spotter logs what it got.

use super::{CaptureRequest, FrameSource, GreyView, SourceError};

/// Pixel formats the spotter can take the grey image from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum PixelFormat {
    /// 8-bit grey (the Pi camera's mode in the thesis).
    Grey,
    /// Packed 4:2:2, Y0 U Y1 V (most UVC webcams, the PS3 Eye).
    Yuyv,
    /// Planar 4:2:0, Y plane then interleaved UV.
    Nv12,
    /// Planar 4:2:0, Y, U, V planes (I420).
    Yu12,
}

impl PixelFormat {
    /// The V4L2 four-character code.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Grey => *b"GREY",
            PixelFormat::Yuyv => *b"YUYV",
            PixelFormat::Nv12 => *b"NV12",
            PixelFormat::Yu12 => *b"YU12",
        }
    }

    /// Bytes of one frame of `width` x `height` with rows `stride` bytes
    /// apart (the luma row stride).
    pub fn frame_bytes(self, stride: usize, height: usize) -> usize {
        match self {
            PixelFormat::Grey | PixelFormat::Yuyv => stride * height,
            PixelFormat::Nv12 | PixelFormat::Yu12 => stride * height * 3 / 2,
        }
    }
}

/// Why a buffer is not a frame of the expected layout.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{format:?} frame of {width}x{height} (stride {stride}) needs {needed} bytes, got {got}")]
pub struct LumaError {
    /// The pixel format.
    pub format: PixelFormat,
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row stride, bytes.
    pub stride: usize,
    /// Bytes needed.
    pub needed: usize,
    /// Bytes in the buffer.
    pub got: usize,
}

/// Copies the luma (grey) plane of `buf` into `out` (width x height bytes).
pub fn extract_luma(
    format: PixelFormat,
    buf: &[u8],
    width: usize,
    height: usize,
    stride: usize,
    out: &mut Vec<u8>,
) -> Result<(), LumaError> {
    let min_stride = match format {
        PixelFormat::Yuyv => width * 2,
        _ => width,
    };
    let stride = stride.max(min_stride);
    // The last row need not be padded to the full stride.
    let needed = match format {
        PixelFormat::Grey | PixelFormat::Nv12 | PixelFormat::Yu12 => {
            stride * height.saturating_sub(1) + width
        }
        PixelFormat::Yuyv => stride * height.saturating_sub(1) + width * 2,
    };
    if buf.len() < needed || width == 0 || height == 0 {
        return Err(LumaError {
            format,
            width,
            height,
            stride,
            needed,
            got: buf.len(),
        });
    }
    out.clear();
    out.reserve(width * height);
    for y in 0..height {
        let row = &buf[y * stride..];
        match format {
            PixelFormat::Grey | PixelFormat::Nv12 | PixelFormat::Yu12 => {
                out.extend_from_slice(&row[..width]);
            }
            PixelFormat::Yuyv => out.extend(row[..width * 2].iter().step_by(2)),
        }
    }
    Ok(())
}

/// Settings of the `v4l2:` source.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4l2Settings {
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Pixel format asked of the driver.
    pub pixel_format: PixelFormat,
    /// Frames per second asked of the driver.
    pub fps: u32,
    /// Exposure time, microseconds (sent in V4L2's 100 µs units with auto
    /// exposure off); unset leaves the driver's exposure alone.
    pub exposure_us: Option<u32>,
    /// Memory-mapped buffers.
    pub buffers: u32,
}

impl Default for V4l2Settings {
    /// The thesis's mode: 1640x1232 GREY at 40 fps, 3 buffers, driver exposure.
    fn default() -> Self {
        V4l2Settings {
            width: 1640,
            height: 1232,
            pixel_format: PixelFormat::Grey,
            fps: 40,
            exposure_us: None,
            buffers: 3,
        }
    }
}

/// V4L2's exposure control, 100 µs units.
const V4L2_CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// V4L2's auto exposure control (1 = manual).
const V4L2_CID_EXPOSURE_AUTO: u32 = 0x009a_0901;

/// A V4L2 camera.
pub struct V4l2Source {
    device_path: String,
    settings: V4l2Settings,
    width: u32,
    height: u32,
    stride: u32,
    stream: v4l::io::mmap::Stream<'static>,
    // Kept open for as long as the stream runs.
    _device: v4l::Device,
    frame: Vec<u8>,
}

impl std::fmt::Debug for V4l2Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Source")
            .field("device", &self.device_path)
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

impl V4l2Source {
    /// Opens `device`, sets format, rate and exposure, and starts streaming.
    pub fn open(device: &str, settings: &V4l2Settings) -> Result<V4l2Source, SourceError> {
        use v4l::video::Capture;
        let err = |reason: String| SourceError::Device {
            device: device.to_string(),
            reason,
        };
        if !std::path::Path::new(device).exists() {
            return Err(err(
                "no such device (is the camera connected and its driver loaded?)".into(),
            ));
        }
        let dev = v4l::Device::with_path(device).map_err(|e| err(format!("cannot open: {e}")))?;
        let want = v4l::Format::new(
            settings.width,
            settings.height,
            v4l::FourCC::new(&settings.pixel_format.fourcc()),
        );
        let got = dev.set_format(&want).map_err(|e| {
            err(format!(
                "cannot set the format (busy or not a capture device?): {e}"
            ))
        })?;
        if got.fourcc != want.fourcc {
            return Err(err(format!(
                "the driver offers {} instead of {}",
                got.fourcc, want.fourcc
            )));
        }
        if (got.width, got.height) != (settings.width, settings.height) {
            tracing::warn!(
                device,
                asked = %format!("{}x{}", settings.width, settings.height),
                got = %format!("{}x{}", got.width, got.height),
                "the driver changed the frame size"
            );
        }
        if let Err(e) = dev.set_params(&v4l::video::capture::Parameters::with_fps(settings.fps)) {
            tracing::warn!(device, error = %e, "cannot set the frame rate");
        }
        if let Some(us) = settings.exposure_us {
            let controls = vec![
                v4l::control::Control {
                    id: V4L2_CID_EXPOSURE_AUTO,
                    value: v4l::control::Value::Integer(1),
                },
                v4l::control::Control {
                    id: V4L2_CID_EXPOSURE_ABSOLUTE,
                    value: v4l::control::Value::Integer(i64::from(us.div_ceil(100).max(1))),
                },
            ];
            for c in controls {
                let id = c.id;
                if let Err(e) = dev.set_control(c) {
                    tracing::warn!(device, control = id, error = %e, "cannot set exposure");
                }
            }
        }
        let stream = v4l::io::mmap::Stream::with_buffers(
            &dev,
            v4l::buffer::Type::VideoCapture,
            settings.buffers.max(1),
        )
        .map_err(|e| err(format!("cannot start streaming (device busy?): {e}")))?;
        tracing::info!(device, width = got.width, height = got.height, fourcc = %got.fourcc, "camera streaming");
        Ok(V4l2Source {
            device_path: device.to_string(),
            settings: settings.clone(),
            width: got.width,
            height: got.height,
            stride: got.stride,
            stream,
            _device: dev,
            frame: Vec::new(),
        })
    }
}

impl FrameSource for V4l2Source {
    fn describe(&self) -> String {
        format!(
            "v4l2:{} {}x{} {:?}",
            self.device_path, self.width, self.height, self.settings.pixel_format
        )
    }

    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn capture(&mut self, _request: &CaptureRequest) -> Result<GreyView<'_>, SourceError> {
        use v4l::io::traits::CaptureStream;
        let (buf, _meta) = self.stream.next().map_err(|e| SourceError::Device {
            device: self.device_path.clone(),
            reason: format!("capture failed: {e}"),
        })?;
        extract_luma(
            self.settings.pixel_format,
            buf,
            self.width as usize,
            self.height as usize,
            self.stride as usize,
            &mut self.frame,
        )
        .map_err(|e| SourceError::Device {
            device: self.device_path.clone(),
            reason: e.to_string(),
        })?;
        Ok(GreyView {
            width: self.width,
            height: self.height,
            data: &self.frame,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn luma_of_every_format() {
        let mut out = Vec::new();
        // 4x2 grey with 6-byte stride.
        let grey = [1, 2, 3, 4, 0, 0, 5, 6, 7, 8];
        extract_luma(PixelFormat::Grey, &grey, 4, 2, 6, &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 4, 5, 6, 7, 8]);
        // YUYV: Y0 U Y1 V.
        let yuyv = [1, 99, 2, 98, 3, 97, 4, 96, 5, 99, 6, 98, 7, 97, 8, 96];
        extract_luma(PixelFormat::Yuyv, &yuyv, 4, 2, 8, &mut out).unwrap();
        assert_eq!(out, [1, 2, 3, 4, 5, 6, 7, 8]);
        // NV12 / YU12: the Y plane comes first.
        let mut planar = vec![1, 2, 3, 4, 5, 6, 7, 8];
        planar.extend([128; 4]);
        for f in [PixelFormat::Nv12, PixelFormat::Yu12] {
            extract_luma(f, &planar, 4, 2, 4, &mut out).unwrap();
            assert_eq!(out, [1, 2, 3, 4, 5, 6, 7, 8]);
            assert_eq!(f.frame_bytes(4, 2), 12);
        }
    }

    #[test]
    fn short_buffers_are_an_error() {
        let mut out = Vec::new();
        let e = extract_luma(PixelFormat::Yuyv, &[0; 10], 4, 2, 8, &mut out).unwrap_err();
        assert_eq!((e.needed, e.got), (16, 10));
        assert!(extract_luma(PixelFormat::Grey, &[], 0, 0, 0, &mut out).is_err());
    }

    #[test]
    fn a_missing_device_is_a_clear_error() {
        let e =
            V4l2Source::open("/dev/video-mimikry-missing", &V4l2Settings::default()).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("/dev/video-mimikry-missing") && text.contains("no such device"),
            "{text}"
        );
    }

    #[test]
    fn a_file_that_is_no_camera_is_a_clear_error() {
        let f = tempfile::NamedTempFile::new().unwrap();
        let e = V4l2Source::open(f.path().to_str().unwrap(), &V4l2Settings::default()).unwrap_err();
        assert!(e.to_string().contains("cannot set the format"), "{e}");
    }
}
