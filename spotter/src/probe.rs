//! `spotter probe`: the cameras this machine has (libcamera through
//! `rpicam-vid --list-cameras`, and every V4L2 node with its formats, sizes,
//! rates and exposure/gain controls), which source the configuration would
//! use and why, and what a few frames of it show (rate, the jitter of their
//! intervals, brightness, blobs). The report to paste into a bug report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mimikry_detection::{DetectConfig, Detector};

use crate::leds::Lighting;
use crate::source::{CaptureRequest, FrameSource, GreyView};

/// One format of a V4L2 device: its sizes, each with its frame rates.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Format {
    /// Four-character code, e.g. `GREY`, `YUYV`, `MJPG`, `pRAA`.
    pub fourcc: String,
    /// The driver's description.
    pub description: String,
    /// Sizes (width, height, pixels) and their rates (frames per second).
    pub sizes: Vec<(u32, u32, Vec<f64>)>,
}

/// A V4L2 node as the probe saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct V4l2Device {
    /// `/dev/videoN`.
    pub path: PathBuf,
    /// Driver (e.g. `uvcvideo`, `unicam`, `rp1-cfe`, `bcm2835-isp`).
    pub driver: String,
    /// The device's name.
    pub card: String,
    /// Whether it captures video.
    pub capture: bool,
    /// Its formats.
    pub formats: Vec<V4l2Format>,
    /// Names of its exposure and gain controls.
    pub controls: Vec<String>,
    /// Why it could not be read, if it could not.
    pub error: Option<String>,
}

/// The formats the `v4l2:` source reads.
const READABLE: [&str; 4] = ["GREY", "YUYV", "NV12", "YU12"];

impl V4l2Device {
    /// The first format the `v4l2:` source can read, if any.
    pub fn readable_format(&self) -> Option<&V4l2Format> {
        READABLE
            .iter()
            .find_map(|f| self.formats.iter().find(|g| g.fourcc == *f))
    }

    /// A Raspberry Pi camera's raw node (Bayer only: use `rpicam:`).
    pub fn is_pi_raw_node(&self) -> bool {
        matches!(self.driver.as_str(), "unicam" | "rp1-cfe") && self.readable_format().is_none()
    }
}

/// Every `/dev/video*` node under `dev` (sorted by number).
pub fn list_v4l2(dev: &Path) -> Vec<V4l2Device> {
    let Ok(entries) = std::fs::read_dir(dev) else {
        return Vec::new();
    };
    let mut paths: Vec<(u32, PathBuf)> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            let n = name.strip_prefix("video")?.parse().ok()?;
            Some((n, e.path()))
        })
        .collect();
    paths.sort();
    paths.into_iter().map(|(_, p)| describe_v4l2(&p)).collect()
}

fn describe_v4l2(path: &Path) -> V4l2Device {
    use v4l::video::Capture;
    let mut device = V4l2Device {
        path: path.to_path_buf(),
        driver: String::new(),
        card: String::new(),
        capture: false,
        formats: Vec::new(),
        controls: Vec::new(),
        error: None,
    };
    let dev = match v4l::Device::with_path(path) {
        Ok(d) => d,
        Err(e) => {
            device.error = Some(format!("cannot open: {e}"));
            return device;
        }
    };
    match dev.query_caps() {
        Ok(caps) => {
            device.driver = caps.driver;
            device.card = caps.card;
            device.capture = caps
                .capabilities
                .contains(v4l::capability::Flags::VIDEO_CAPTURE);
        }
        Err(e) => {
            device.error = Some(format!("not a V4L2 device: {e}"));
            return device;
        }
    }
    if !device.capture {
        return device;
    }
    for f in Capture::enum_formats(&dev).unwrap_or_default() {
        let mut sizes = Vec::new();
        for s in Capture::enum_framesizes(&dev, f.fourcc).unwrap_or_default() {
            for d in s.size.to_discrete() {
                let rates = Capture::enum_frameintervals(&dev, f.fourcc, d.width, d.height)
                    .unwrap_or_default()
                    .iter()
                    .filter_map(|i| match &i.interval {
                        v4l::frameinterval::FrameIntervalEnum::Discrete(r) if r.numerator > 0 => {
                            Some(f64::from(r.denominator) / f64::from(r.numerator))
                        }
                        _ => None,
                    })
                    .collect();
                sizes.push((d.width, d.height, rates));
            }
        }
        device.formats.push(V4l2Format {
            fourcc: f.fourcc.str().unwrap_or("????").to_string(),
            description: f.description,
            sizes,
        });
    }
    device.controls = dev
        .query_controls()
        .unwrap_or_default()
        .into_iter()
        .filter(|c| {
            let n = c.name.to_lowercase();
            n.contains("exposure") || n.contains("gain")
        })
        .map(|c| format!("{} ({}..={})", c.name, c.minimum, c.maximum))
        .collect();
    device
}

/// What `PROGRAM --list-cameras` prints (`None`: the tool cannot run).
pub fn list_libcamera(program: &str) -> Option<String> {
    let out = std::process::Command::new(program)
        .arg("--list-cameras")
        .stdin(std::process::Stdio::null())
        .output()
        .ok()?;
    let mut text = String::from_utf8_lossy(&out.stdout).to_string();
    text.push_str(&String::from_utf8_lossy(&out.stderr));
    Some(text)
}

/// The source to use on this machine, and why.
pub fn recommend(libcamera: Option<&str>, devices: &[V4l2Device]) -> (String, String) {
    if let Some(text) = libcamera
        && text.contains("0 : ")
    {
        return (
            "rpicam:".into(),
            "libcamera lists a camera (a Raspberry Pi camera module: rpicam-vid drives it)".into(),
        );
    }
    if let Some(d) = devices.iter().find(|d| d.readable_format().is_some()) {
        let f = d
            .readable_format()
            .map(|f| f.fourcc.clone())
            .unwrap_or_default();
        return (
            format!("v4l2:{}", d.path.display()),
            format!(
                "{} ({}) streams {f}, which the v4l2: source reads",
                d.card, d.driver
            ),
        );
    }
    if devices.iter().any(V4l2Device::is_pi_raw_node) {
        return (
            "rpicam:".into(),
            "a Pi camera's raw node is there but libcamera lists no camera: install \
             rpicam-apps-lite and check the camera overlay (deploy/README.md)"
                .into(),
        );
    }
    (
        "sim:".into(),
        "no camera found: the virtual studio is what runs here".into(),
    )
}

/// What a few frames of a source showed.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Frames captured.
    pub frames: u32,
    /// Captures that failed, and the first failure's text.
    pub errors: u32,
    /// The first failure.
    pub first_error: Option<String>,
    /// From the start of the probe to the first frame.
    pub first_frame: Option<Duration>,
    /// Frames per second over the sample.
    pub rate_hz: f64,
    /// Standard deviation of the frame intervals, milliseconds.
    pub jitter_ms: f64,
    /// Whether the intervals are the camera's own timestamps (else the
    /// instants the frames arrived).
    pub camera_timestamps: bool,
    /// Mean and largest grey level.
    pub brightness: (f64, u8),
    /// Blobs found per frame, on average.
    pub blobs_per_frame: f64,
    /// Marker detection per frame on this machine, milliseconds (mean).
    pub detect_ms: f64,
}

/// The camera's timestamp of the frame last captured, if it has one.
fn source_stamp(source: &dyn FrameSource) -> Option<u64> {
    source.frame_time().and_then(|t| t.sensor_unix_ns)
}

/// Captures up to `frames` frames (for at most `limit`) and measures them.
pub fn sample(
    source: &mut dyn FrameSource,
    started: Instant,
    frames: u32,
    limit: Duration,
    detect: &DetectConfig,
) -> Sample {
    let mut detector = Detector::new();
    let mut s = Sample {
        frames: 0,
        errors: 0,
        first_error: None,
        first_frame: None,
        rate_hz: 0.0,
        jitter_ms: 0.0,
        camera_timestamps: false,
        brightness: (0.0, 0),
        blobs_per_frame: 0.0,
        detect_ms: 0.0,
    };
    let mut detect_s = 0.0;
    let mut stamps_s = Vec::new();
    let mut arrivals_s = Vec::new();
    let (mut sum, mut count, mut max, mut blobs) = (0u64, 0u64, 0u8, 0usize);
    let until = Instant::now() + limit;
    let mut index = 0;
    let mut last_stamp = None;
    let mut frame = Vec::new();
    while s.frames < frames && Instant::now() < until {
        index += 1;
        let request = CaptureRequest {
            frame: index,
            trigger_unix_ns: 0,
            lighting: Lighting::Ir,
        };
        // The frame is copied out (a memcpy, far cheaper than detection) so
        // that its timestamp can be read before it is measured.
        let size = match source.capture(&request) {
            Ok(f) => {
                frame.clear();
                frame.extend_from_slice(f.data);
                (f.width, f.height)
            }
            Err(e) => {
                s.errors += 1;
                if s.first_error.is_none() {
                    s.first_error = Some(e.to_string());
                }
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
        };
        // A free-running camera gives its last frame again until a new one
        // comes: not a frame of the sample, and not detected again.
        let stamp = source_stamp(source);
        if stamp.is_some() && stamp == last_stamp {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        }
        last_stamp = stamp;
        let f = GreyView {
            width: size.0,
            height: size.1,
            data: &frame,
        };
        let t0 = Instant::now();
        let n = detector.detect(&f, detect).map(|b| b.len()).unwrap_or(0);
        let detect_s_frame = t0.elapsed().as_secs_f64();
        // What the frame shows: (sum, pixels, max, blobs, detection s).
        let measured = (
            f.data.iter().map(|&v| u64::from(v)).sum::<u64>(),
            f.data.len() as u64,
            f.data.iter().copied().max().unwrap_or(0),
            n,
            detect_s_frame,
        );
        let at = started.elapsed();
        if s.first_frame.is_none() {
            s.first_frame = Some(at);
        }
        arrivals_s.push(at.as_secs_f64());
        sum += measured.0;
        count += measured.1;
        max = max.max(measured.2);
        blobs += measured.3;
        detect_s += measured.4;
        s.frames += 1;
        if let Some(ns) = stamp {
            stamps_s.push(ns as f64 * 1e-9);
        }
    }
    s.camera_timestamps = stamps_s.len() == s.frames as usize && s.frames >= 2;
    let times = if s.camera_timestamps {
        &stamps_s
    } else {
        &arrivals_s
    };
    if times.len() >= 2 {
        let dts: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let mean = dts.iter().sum::<f64>() / dts.len() as f64;
        let var = dts.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / dts.len() as f64;
        s.rate_hz = if mean > 0.0 { 1.0 / mean } else { 0.0 };
        s.jitter_ms = var.sqrt() * 1e3;
    }
    if count > 0 {
        s.brightness = (sum as f64 / count as f64, max);
        s.blobs_per_frame = blobs as f64 / f64::from(s.frames.max(1));
        s.detect_ms = detect_s * 1e3 / f64::from(s.frames.max(1));
    }
    s
}

/// The report's text.
pub fn report(
    libcamera: Option<&str>,
    devices: &[V4l2Device],
    configured: &str,
    configured_why: &str,
    opened: Result<(&str, &Sample), &str>,
) -> String {
    let mut t = String::new();
    let _ = writeln!(t, "libcamera (rpicam-vid --list-cameras):");
    match libcamera {
        Some(text) => {
            for line in text.lines().filter(|l| !l.trim().is_empty()) {
                let _ = writeln!(t, "  {line}");
            }
        }
        None => {
            let _ = writeln!(t, "  rpicam-vid is not installed");
        }
    }
    let _ = writeln!(t, "V4L2:");
    if devices.is_empty() {
        let _ = writeln!(t, "  no /dev/video* nodes");
    }
    for d in devices {
        let _ = write!(t, "  {}: ", d.path.display());
        if let Some(e) = &d.error {
            let _ = writeln!(t, "{e}");
            continue;
        }
        let kind = if d.capture { "capture" } else { "no capture" };
        let _ = writeln!(t, "{} ({}), {kind}", d.card, d.driver);
        for f in &d.formats {
            let sizes: Vec<String> = f
                .sizes
                .iter()
                .take(8)
                .map(|(w, h, r)| {
                    let rates: Vec<String> = r.iter().map(|v| format!("{v:.0}")).collect();
                    format!("{w}x{h}@{}", rates.join("/"))
                })
                .collect();
            let _ = writeln!(
                t,
                "    {} {}: {}",
                f.fourcc,
                f.description,
                if sizes.is_empty() {
                    "sizes not listed".into()
                } else {
                    sizes.join(" ")
                }
            );
        }
        if !d.controls.is_empty() {
            let _ = writeln!(t, "    controls: {}", d.controls.join(", "));
        }
        if d.is_pi_raw_node() {
            let _ = writeln!(
                t,
                "    a Pi camera's raw Bayer node: use the rpicam: source"
            );
        }
    }
    let (recommended, why) = recommend(libcamera, devices);
    let _ = writeln!(t, "recommended source: {recommended} ({why})");
    let _ = writeln!(t, "source used: {configured} ({configured_why})");
    match opened {
        Ok((describe, s)) => {
            let _ = writeln!(t, "opened: {describe}");
            let first = s.first_frame.map_or("none".to_string(), |d| {
                format!("{:.0} ms", d.as_secs_f64() * 1e3)
            });
            let clock = if s.camera_timestamps {
                "camera timestamps"
            } else {
                "arrival times"
            };
            let _ = writeln!(
                t,
                "frames: {} in the sample, first after {first}, {:.1} fps, interval jitter {:.2} ms ({clock})",
                s.frames, s.rate_hz, s.jitter_ms
            );
            let _ = writeln!(
                t,
                "brightness: mean {:.1}, max {}; blobs per frame {:.1}, detected in {:.2} ms a frame",
                s.brightness.0, s.brightness.1, s.blobs_per_frame, s.detect_ms
            );
            if s.errors > 0 {
                let _ = writeln!(
                    t,
                    "failed captures: {} (first: {})",
                    s.errors,
                    s.first_error.as_deref().unwrap_or("")
                );
            }
        }
        Err(e) => {
            let _ = writeln!(t, "cannot open it: {e}");
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    fn device(driver: &str, fourccs: &[&str]) -> V4l2Device {
        V4l2Device {
            path: PathBuf::from("/dev/video0"),
            driver: driver.into(),
            card: "cam".into(),
            capture: true,
            formats: fourccs
                .iter()
                .map(|f| V4l2Format {
                    fourcc: (*f).into(),
                    description: String::new(),
                    sizes: vec![(640, 480, vec![60.0])],
                })
                .collect(),
            controls: Vec::new(),
            error: None,
        }
    }

    #[test]
    fn the_recommendation_fits_what_is_there() {
        let listed = "Available cameras\n-----------------\n0 : imx219 [3280x2464 10-bit RGGB] (/base/soc/i2c0mux/i2c@1/imx219@10)\n";
        assert_eq!(recommend(Some(listed), &[]).0, "rpicam:");
        // A Bookworm Pi without rpicam-apps: only the unicam node's Bayer formats.
        let raw = device("unicam", &["pRAA", "RG10"]);
        let (spec, why) = recommend(Some("No cameras available!"), std::slice::from_ref(&raw));
        assert_eq!(spec, "rpicam:");
        assert!(why.contains("rpicam-apps-lite"), "{why}");
        assert!(raw.is_pi_raw_node());
        // A PS3 Eye or a webcam.
        let eye = device("ov534", &["YUYV"]);
        assert_eq!(recommend(None, &[raw, eye]).0, "v4l2:/dev/video0");
        assert_eq!(recommend(None, &[]).0, "sim:");
    }

    #[test]
    fn a_report_names_every_part() {
        let s = Sample {
            frames: 30,
            errors: 1,
            first_error: Some("rpicam:0: camera starting".into()),
            first_frame: Some(Duration::from_millis(850)),
            rate_hz: 40.0,
            jitter_ms: 0.05,
            camera_timestamps: true,
            brightness: (16.5, 240),
            blobs_per_frame: 3.0,
            detect_ms: 1.25,
        };
        let text = report(
            None,
            &[device("uvcvideo", &["MJPG", "YUYV"])],
            "rpicam:",
            "from the config",
            Ok(("rpicam:0 1640x1232", &s)),
        );
        for needle in [
            "rpicam-vid is not installed",
            "YUYV",
            "640x480@60",
            "recommended source: v4l2:/dev/video0",
            "first after 850 ms, 40.0 fps, interval jitter 0.05 ms (camera timestamps)",
            "blobs per frame 3.0, detected in 1.25 ms a frame",
            "failed captures: 1",
        ] {
            assert!(text.contains(needle), "{needle:?} not in\n{text}");
        }
    }
}
