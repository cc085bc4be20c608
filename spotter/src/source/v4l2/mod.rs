//! `v4l2:/dev/videoN`: Video4Linux2 capture through the `v4l` crate.
//!
//! Serves any V4L2 capture device that streams grey (GREY, Y10, Y16), YUV
//! (YUYV, NV12, YU12: the luma plane is the grey frame) or Motion-JPEG
//! ([`luma`]): UVC webcams, the PS3 Eye, the legacy Pi camera driver. The
//! format is the config's or, with `auto`, the first of those the device
//! offers; size and rate come from the config (the driver may round them;
//! the spotter logs what it got). Exposure and gain are set through named
//! V4L2 controls, and a control the device lacks or refuses is an error
//! naming it.
//!
//! Memory-mapped buffers (3 by default, as the thesis). A capture takes the
//! newest filled buffer, never the oldest of a queue of stale ones; with
//! none filled it waits a quarter of a frame period, then gives the last
//! frame again (counted), until no buffer came for two frame periods and
//! 100 ms: a stall. A device that stops delivering or fails is closed, and opened again on the next capture (at once, then
//! with a growing pause up to 5 s while it keeps failing), so an unplugged
//! camera comes back by itself. Missed frames are counted from the buffers'
//! sequence numbers; the buffers' timestamps (`CLOCK_MONOTONIC`) are the
//! frames' times, taken at the start of exposure or at the end of the frame
//! as the driver's flags say ([`stamp`]).

pub mod luma;
pub mod stamp;

use std::collections::BTreeMap;
use std::time::Duration;

pub use luma::{LumaError, PixelFormat, extract_luma};

use super::freshness::{self, Backoff, Freshness};
use super::{CameraCounters, CaptureRequest, FrameSource, FrameTime, GreyView, SourceError};

/// Settings of the `v4l2:` source.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct V4l2Settings {
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Pixel format asked of the driver; `AUTO`: the first the device
    /// offers of GREY, Y16, Y10, YUYV, NV12, YU12, MJPEG.
    pub pixel_format: PixelFormat,
    /// Frames per second asked of the driver.
    pub fps: u32,
    /// Exposure time, microseconds (sent to "Exposure Time, Absolute" in
    /// V4L2's 100 µs units with "Auto Exposure" set to manual); unset
    /// leaves the driver's exposure alone.
    pub exposure_us: Option<u32>,
    /// More controls by their V4L2 names (as `v4l2-ctl -l` or `spotter
    /// probe` lists them, case and punctuation aside), set in this order
    /// after the exposure: e.g. `gain = 20`, `exposure = 120` (the PS3
    /// Eye's own units), `auto_exposure = 1`.
    pub controls: BTreeMap<String, i64>,
    /// Memory-mapped buffers.
    pub buffers: u32,
    /// The sensor's rolling-shutter readout (the last row's start after
    /// the first's), microseconds; 0: a global shutter, or not known. The
    /// beholder times each ray by its row with it, and a driver stamping
    /// the end of the frame is brought back by it to the first row.
    pub readout_us: u32,
}

impl Default for V4l2Settings {
    /// The thesis's mode: 1640x1232 at 40 fps, the device's first readable
    /// format, 3 buffers, driver exposure.
    fn default() -> Self {
        V4l2Settings {
            width: 1640,
            height: 1232,
            pixel_format: PixelFormat::Auto,
            fps: 40,
            exposure_us: None,
            controls: BTreeMap::new(),
            buffers: 3,
            readout_us: 0,
        }
    }
}

impl V4l2Settings {
    /// The longest wait for a frame: two frame periods and 100 ms.
    pub fn stall_timeout(&self) -> Duration {
        freshness::stall_timeout(f64::from(self.fps.max(1)))
    }
}

/// V4L2's exposure control, 100 µs units.
const V4L2_CID_EXPOSURE_ABSOLUTE: u32 = 0x009a_0902;
/// V4L2's auto exposure control (1 = manual).
const V4L2_CID_EXPOSURE_AUTO: u32 = 0x009a_0901;
/// poll(2)'s "data to read".
const POLLIN: i16 = 1;

/// A control name without case, spaces or punctuation ("Exposure Time,
/// Absolute" = "exposure_time_absolute").
fn control_key(name: &str) -> String {
    name.chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

/// The format to ask for: the configured one, or with `auto` the first of
/// [`luma::AUTO_ORDER`] among `offered` (four-character codes).
pub fn choose_format(wanted: PixelFormat, offered: &[[u8; 4]]) -> Option<PixelFormat> {
    if wanted != PixelFormat::Auto {
        return Some(wanted);
    }
    luma::AUTO_ORDER
        .into_iter()
        .find(|f| f.fourcc().is_some_and(|c| offered.contains(&c)))
}

/// An open, streaming device.
struct Live {
    stream: v4l::io::mmap::Stream<'static>,
    // Kept open for as long as the stream runs.
    _device: v4l::Device,
    format: PixelFormat,
    width: u32,
    height: u32,
    stride: u32,
    started: bool,
    last_sequence: Option<u32>,
}

/// A V4L2 camera.
pub struct V4l2Source {
    device_path: String,
    settings: V4l2Settings,
    live: Option<Live>,
    width: u32,
    height: u32,
    format: PixelFormat,
    frame: Vec<u8>,
    time: Option<FrameTime>,
    backoff: Backoff,
    counters: CameraCounters,
    /// When the last new frame was taken (since the device was opened).
    freshness: Freshness,
    /// The warning that the driver's stamps are not on CLOCK_MONOTONIC
    /// was logged (once).
    unstamped_told: bool,
}

impl std::fmt::Debug for V4l2Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Source")
            .field("device", &self.device_path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("format", &self.format)
            .finish_non_exhaustive()
    }
}

fn open_live(device: &str, settings: &V4l2Settings) -> Result<Live, SourceError> {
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
    let offered: Vec<[u8; 4]> = Capture::enum_formats(&dev)
        .unwrap_or_default()
        .iter()
        .map(|f| f.fourcc.repr)
        .collect();
    let format = choose_format(settings.pixel_format, &offered).ok_or_else(|| {
        let names: Vec<String> = offered
            .iter()
            .map(|c| String::from_utf8_lossy(c).into_owned())
            .collect();
        err(format!(
            "offers none of the formats the spotter reads (it offers {}; a Raspberry Pi \
             camera's raw node? use the rpicam: source)",
            if names.is_empty() {
                "nothing".into()
            } else {
                names.join(", ")
            }
        ))
    })?;
    let fourcc = format.fourcc().unwrap_or(*b"GREY");
    let want = v4l::Format::new(settings.width, settings.height, v4l::FourCC::new(&fourcc));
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
    set_controls(&dev, settings).map_err(err)?;
    let mut stream = v4l::io::mmap::Stream::with_buffers(
        &dev,
        v4l::buffer::Type::VideoCapture,
        settings.buffers.max(1),
    )
    .map_err(|e| err(format!("cannot start streaming (device busy?): {e}")))?;
    // The first frame may take a while (the camera starting).
    stream.set_timeout(Duration::from_secs(3));
    tracing::info!(device, width = got.width, height = got.height, fourcc = %got.fourcc, "camera streaming");
    Ok(Live {
        stream,
        _device: dev,
        format,
        width: got.width,
        height: got.height,
        stride: got.stride,
        started: false,
        last_sequence: None,
    })
}

/// Exposure and the named controls; an error names the control.
fn set_controls(dev: &v4l::Device, settings: &V4l2Settings) -> Result<(), String> {
    use v4l::control::{Control, Value};
    let described = dev.query_controls().unwrap_or_default();
    let known = || {
        described
            .iter()
            .map(|d| d.name.clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut controls: Vec<(String, u32, i64)> = Vec::new();
    if let Some(us) = settings.exposure_us {
        controls.push(("Auto Exposure".into(), V4L2_CID_EXPOSURE_AUTO, 1));
        controls.push((
            "Exposure Time, Absolute".into(),
            V4L2_CID_EXPOSURE_ABSOLUTE,
            i64::from(us.div_ceil(100).max(1)),
        ));
    }
    for (name, value) in &settings.controls {
        let key = control_key(name);
        let Some(d) = described.iter().find(|d| control_key(&d.name) == key) else {
            return Err(format!("has no control {name:?} (it has: {})", known()));
        };
        controls.push((d.name.clone(), d.id, *value));
    }
    for (name, id, value) in controls {
        dev.set_control(Control {
            id,
            value: Value::Integer(value),
        })
        .map_err(|e| {
            format!(
                "control {name:?} refused {value}: {e} (it has: {})",
                known()
            )
        })?;
    }
    Ok(())
}

impl V4l2Source {
    /// Opens `device`, sets format, rate and controls, and starts streaming.
    pub fn open(device: &str, settings: &V4l2Settings) -> Result<V4l2Source, SourceError> {
        let live = open_live(device, settings)?;
        Ok(V4l2Source {
            device_path: device.to_string(),
            settings: settings.clone(),
            width: live.width,
            height: live.height,
            format: live.format,
            live: Some(live),
            frame: Vec::new(),
            time: None,
            backoff: Backoff::default(),
            counters: CameraCounters::default(),
            freshness: Freshness::default(),
            unstamped_told: false,
        })
    }

    fn err(&self, reason: String) -> SourceError {
        SourceError::Device {
            device: self.device_path.clone(),
            reason,
        }
    }

    /// Closes the device after `why`; the next capture opens it again.
    fn fail(&mut self, why: String) -> SourceError {
        self.live = None;
        let pause = self.backoff.failed();
        self.err(format!(
            "{why}; opening it again in {:.2} s",
            pause.as_secs_f64()
        ))
    }

    /// Takes the newest filled buffer into `self.frame` (or keeps the
    /// last frame when none came, short of a stall).
    fn take_newest(&mut self) -> Result<(), String> {
        use v4l::io::traits::CaptureStream;
        let rate_hz = f64::from(self.settings.fps.max(1));
        let short_ms = (freshness::short_wait(rate_hz).as_millis() as i32).max(1);
        let Some(live) = self.live.as_mut() else {
            return Err("not open".into());
        };
        if live.started {
            // Wait here, not in the stream: a timeout leaves it as it was.
            let ready = live
                .stream
                .handle()
                .poll(POLLIN, short_ms)
                .map_err(|e| format!("cannot wait for a frame: {e}"))?;
            if ready == 0 {
                self.freshness.no_new_frame(rate_hz)?;
                self.counters.repeated_frames += 1;
                return Ok(());
            }
        }
        let mut taken = 0;
        loop {
            let (buf, meta) = live
                .stream
                .next()
                .map_err(|e| format!("capture failed: {e}"))?;
            live.started = true;
            self.freshness.new_frame();
            taken += 1;
            let used = (meta.bytesused as usize).min(buf.len());
            let data = if used > 0 { &buf[..used] } else { buf };
            extract_luma(
                live.format,
                data,
                live.width as usize,
                live.height as usize,
                live.stride as usize,
                &mut self.frame,
            )
            .map_err(|e| e.to_string())?;
            if let Some(last) = live.last_sequence {
                self.counters.missed_frames +=
                    u64::from(meta.sequence.wrapping_sub(last).saturating_sub(1).min(1000));
            }
            live.last_sequence = Some(meta.sequence);
            // time_t: 64 bits on the spotter's targets (aarch64, x86-64).
            let (sec, usec): (i64, i64) = (meta.timestamp.sec, meta.timestamp.usec);
            let stamp_ns = sec * 1_000_000_000 + usec * 1000;
            let source = stamp::stamp_source(meta.flags.bits());
            if source.is_none() && !self.unstamped_told {
                self.unstamped_told = true;
                tracing::warn!(
                    device = %self.device_path,
                    flags = format_args!("{:#x}", meta.flags.bits()),
                    "the driver does not stamp its buffers on CLOCK_MONOTONIC: frames go \
                     without exposure times (the beholder takes them as seen at the trigger)"
                );
            }
            let first_row_ns = source.map(|source| {
                stamp::start_of_frame_ns(
                    stamp_ns,
                    source,
                    self.settings.exposure_us,
                    self.settings.readout_us,
                )
            });
            self.time = Some(FrameTime {
                sensor_unix_ns: first_row_ns.and_then(monotonic_to_unix_ns),
                exposure_us: self.settings.exposure_us,
                readout_us: Some(self.settings.readout_us),
                sequence: Some(u64::from(meta.sequence)),
                ..FrameTime::default()
            });
            // A newer buffer already filled: this one is stale.
            if live.stream.handle().poll(POLLIN, 0).unwrap_or(0) == 0 || taken >= 8 {
                break;
            }
            self.counters.replaced_frames += 1;
        }
        Ok(())
    }
}

/// A `CLOCK_MONOTONIC` instant in nanoseconds as Unix-epoch nanoseconds.
fn monotonic_to_unix_ns(monotonic_ns: i64) -> Option<u64> {
    if monotonic_ns <= 0 {
        return None;
    }
    let now = nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC).ok()?;
    let now_ns = now.tv_sec() * 1_000_000_000 + now.tv_nsec();
    let unix = i128::from(mimikry_daemon::unix_ns()) - i128::from(now_ns - monotonic_ns);
    u64::try_from(unix).ok()
}

impl FrameSource for V4l2Source {
    fn describe(&self) -> String {
        format!(
            "v4l2:{} {}x{} {:?}",
            self.device_path, self.width, self.height, self.format
        )
    }

    fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    fn capture(&mut self, _request: &CaptureRequest) -> Result<GreyView<'_>, SourceError> {
        if self.live.is_none() {
            if let Some(left) = self.backoff.wait_left() {
                return Err(self.err(format!(
                    "camera closed; opening it again in {:.2} s",
                    left.as_secs_f64()
                )));
            }
            self.counters.restarts += 1;
            match open_live(&self.device_path, &self.settings) {
                Ok(live) if (live.width, live.height) == (self.width, self.height) => {
                    self.live = Some(live);
                    self.freshness.restarted();
                }
                Ok(live) => {
                    let why = format!(
                        "came back with {}x{} frames instead of {}x{}",
                        live.width, live.height, self.width, self.height
                    );
                    return Err(self.fail(why));
                }
                Err(e) => {
                    let why = e.to_string();
                    return Err(self.fail(why));
                }
            }
        }
        match self.take_newest() {
            Ok(()) => {
                self.backoff.succeeded();
                Ok(GreyView {
                    width: self.width,
                    height: self.height,
                    data: &self.frame,
                })
            }
            Err(why) => Err(self.fail(why)),
        }
    }

    fn frame_time(&self) -> Option<FrameTime> {
        self.time.clone()
    }

    fn camera_counters(&self) -> CameraCounters {
        self.counters
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_takes_the_best_format_offered() {
        // A PS3 Eye: YUYV only.
        assert_eq!(
            choose_format(PixelFormat::Auto, &[*b"YUYV"]),
            Some(PixelFormat::Yuyv)
        );
        // A UVC webcam: MJPEG and YUYV; YUYV needs no decode.
        assert_eq!(
            choose_format(PixelFormat::Auto, &[*b"MJPG", *b"YUYV"]),
            Some(PixelFormat::Yuyv)
        );
        // A monochrome industrial camera.
        assert_eq!(
            choose_format(PixelFormat::Auto, &[*b"Y10 ", *b"GREY"]),
            Some(PixelFormat::Grey)
        );
        // A Pi camera's unicam node: Bayer only.
        assert_eq!(
            choose_format(PixelFormat::Auto, &[*b"pRAA", *b"RG10"]),
            None
        );
        // A named format is asked for as it is.
        assert_eq!(
            choose_format(PixelFormat::Mjpeg, &[*b"YUYV"]),
            Some(PixelFormat::Mjpeg)
        );
    }

    #[test]
    fn control_names_match_as_v4l2_ctl_writes_them() {
        assert_eq!(
            control_key("Exposure Time, Absolute"),
            "exposuretimeabsolute"
        );
        assert_eq!(
            control_key("exposure_time_absolute"),
            "exposuretimeabsolute"
        );
        assert_eq!(control_key("Gain"), control_key("gain"));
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
        assert!(e.to_string().contains("offers none of the formats"), "{e}");
        let named = V4l2Settings {
            pixel_format: PixelFormat::Grey,
            ..V4l2Settings::default()
        };
        let e = V4l2Source::open(f.path().to_str().unwrap(), &named).unwrap_err();
        assert!(e.to_string().contains("cannot set the format"), "{e}");
    }
}
