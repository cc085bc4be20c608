//! The spotter's configuration (TOML). Every key has a default; unknown keys
//! are errors.

use std::path::{Path, PathBuf};

use mimikry_detection::DetectConfig;
use serde::{Deserialize, Serialize};

use crate::source::v4l2::V4l2Settings;
use crate::source::{RpicamSettings, SimSettings};

/// Where the beholder is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// PUSH: rays, Hello, Status and previews to the beholder's spotters socket.
    pub rays_connect: String,
    /// SUB: the beholder's triggers and commands.
    pub commands_connect: String,
    /// Largest accepted message payload, bytes.
    pub max_payload_bytes: u32,
}

impl Default for NetworkConfig {
    /// A beholder on this machine, ports 7001 and 7002.
    fn default() -> Self {
        NetworkConfig {
            rays_connect: "tcp://127.0.0.1:7001".into(),
            commands_connect: "tcp://127.0.0.1:7002".into(),
            max_payload_bytes: 1024 * 1024,
        }
    }
}

/// The LED board.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LedConfig {
    /// `bright-pi` or `none` (a camera without the board).
    pub kind: String,
    /// I2C bus of the Bright Pi.
    pub i2c_bus: String,
    /// Dim level of every LED, 0..=50; unset leaves the board's value.
    pub dim: Option<u8>,
    /// Gain, 0..=15; unset leaves the board's value.
    pub gain: Option<u8>,
}

impl Default for LedConfig {
    /// A Bright Pi on /dev/i2c-1, dim and gain as the board has them.
    fn default() -> Self {
        LedConfig {
            kind: "bright-pi".into(),
            i2c_bus: "/dev/i2c-1".into(),
            dim: None,
            gain: None,
        }
    }
}

/// Pose estimation on the floor target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// Inner corners, `COLSxROWS`.
    pub board: String,
    /// Square side, millimetres.
    pub square_mm: f64,
    /// Where an estimated pose is saved (load it next time with `--pose`);
    /// empty: `NAME.pose.toml` in the working directory.
    pub save_to: PathBuf,
}

impl Default for PoseConfig {
    /// The floor target (11x8 inner corners of 121 mm), saved to `NAME.pose.toml`.
    fn default() -> Self {
        PoseConfig {
            board: "11x8".into(),
            square_mm: 121.0,
            save_to: PathBuf::new(),
        }
    }
}

/// The spotter's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpotterConfig {
    /// This spotter's id on the wire, 1..=65535 (0 means "all").
    pub id: u16,
    /// Human-readable name (sent in Hello).
    pub name: String,
    /// `rpicam:` (or `rpicam:N`), `v4l2:/dev/videoN`, `sim:` (or
    /// `sim:CAMERA`), `sim-rays:` (or `sim-rays:CAMERA`),
    /// `file:FRAMES.mrec|DIR|GLOB`.
    pub source: String,
    /// ROS camera_info YAML; empty: the source's own (only `sim:` has one).
    pub intrinsics: PathBuf,
    /// Frame recordings go here (the network never chooses a path).
    pub recording_directory: PathBuf,
    /// The beholder's sockets.
    pub network: NetworkConfig,
    /// LEDs.
    pub leds: LedConfig,
    /// Pose estimation.
    pub pose: PoseConfig,
    /// Marker detection (threshold 1..=255, areas in pixels).
    pub detect: DetectConfig,
    /// The `rpicam:` source (Raspberry Pi cameras through rpicam-vid).
    pub rpicam: RpicamSettings,
    /// The `v4l2:` source.
    pub v4l2: V4l2Settings,
    /// The `sim:` source.
    pub sim: SimSettings,
}

impl Default for SpotterConfig {
    /// Spotter 1 on the virtual studio's `cam1`, beholder on this machine.
    fn default() -> Self {
        SpotterConfig {
            id: 1,
            name: "cam1".into(),
            source: "sim:".into(),
            intrinsics: PathBuf::new(),
            recording_directory: PathBuf::from("recordings"),
            network: NetworkConfig::default(),
            leds: LedConfig::default(),
            pose: PoseConfig::default(),
            detect: DetectConfig::default(),
            rpicam: RpicamSettings::default(),
            v4l2: V4l2Settings::default(),
            sim: SimSettings::default(),
        }
    }
}

/// A configuration problem (the daemons' one type: file, key, reason).
pub use mimikry_daemon::ConfigError;

impl SpotterConfig {
    /// Where an estimated pose is saved.
    pub fn pose_path(&self) -> PathBuf {
        if self.pose.save_to.as_os_str().is_empty() {
            PathBuf::from(format!("{}.pose.toml", self.name))
        } else {
            self.pose.save_to.clone()
        }
    }

    /// Where a lens sent with a pose is saved: the configured camera_info
    /// file, or (the source's own lens) `<name>.yaml` beside the pose file.
    pub fn lens_path(&self) -> PathBuf {
        if self.intrinsics.as_os_str().is_empty() {
            self.pose_path()
                .with_file_name(format!("{}.yaml", self.name))
        } else {
            self.intrinsics.clone()
        }
    }

    /// The defaults as commented TOML (`spotter print-default-config`).
    pub fn default_toml() -> String {
        let body = toml::to_string(&SpotterConfig::default()).unwrap_or_default();
        format!(
            "# Mimikry spotter configuration. Every key is optional; these are the defaults.\n\
             # Units: pixels (_px, detect.*_area_px), millimetres (_mm), microseconds (_us).\n\
             # source: rpicam: | rpicam:N | v4l2:/dev/videoN | sim: | sim:CAMERA | sim-rays: | sim-rays:CAMERA | file:FRAMES.mrec | file:DIR | file:GLOB\n\
             # leds.kind: bright-pi | none. v4l2.pixel_format: AUTO | GREY | Y16 | Y10 | YUYV | NV12 | YU12 | MJPEG.\n\
             # v4l2.controls: V4L2 controls by name, e.g. gain = 20 (spotter probe lists them).\n\
             # Optional keys not shown: leds.dim (0..=50), leds.gain (0..=15), v4l2.exposure_us.\n\n{body}"
        )
    }

    /// Loads a config file.
    pub fn load(path: &Path) -> Result<SpotterConfig, ConfigError> {
        let config: SpotterConfig = mimikry_daemon::load_toml(path)?;
        config.validate(path)?;
        Ok(config)
    }

    /// Checks the values.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let bad = |key, reason: String| {
            Err(ConfigError::Invalid {
                path: path.to_path_buf(),
                key,
                reason,
            })
        };
        if self.id == 0 {
            return bad("id", "0 means \"all spotters\"; use 1..=65535".into());
        }
        if !matches!(self.leds.kind.as_str(), "bright-pi" | "none") {
            return bad(
                "leds.kind",
                format!(
                    "expected \"bright-pi\" or \"none\", got {:?}",
                    self.leds.kind
                ),
            );
        }
        if self.leds.dim.is_some_and(|d| d > crate::leds::MAX_DIM) {
            return bad("leds.dim", "must be 0..=50".into());
        }
        if self.leds.gain.is_some_and(|g| g > crate::leds::MAX_GAIN) {
            return bad("leds.gain", "must be 0..=15".into());
        }
        if let Err(e) = crate::calib::BoardSpec::parse(&self.pose.board, self.pose.square_mm) {
            return bad("pose.board", e.to_string());
        }
        let d = &self.detect;
        let range = mimikry_protocol::THRESHOLD_RANGE;
        if !range.contains(&d.threshold) {
            return bad(
                "detect.threshold",
                format!(
                    "must be {}..={} (0 makes every pixel a blob), got {}",
                    range.start(),
                    range.end(),
                    d.threshold
                ),
            );
        }
        if d.min_area_px == 0 || d.min_area_px > d.max_area_px {
            return bad(
                "detect.min_area_px",
                format!(
                    "need 1 <= min_area_px <= max_area_px, got {}..{}",
                    d.min_area_px, d.max_area_px
                ),
            );
        }
        if !(d.group_distance_px.is_finite() && d.group_distance_px >= 0.0) {
            return bad("detect.group_distance_px", "must be >= 0".into());
        }
        if self.network.max_payload_bytes == 0
            || self.network.max_payload_bytes > mimikry_protocol::HARD_MAX_PAYLOAD_BYTES
        {
            return bad(
                "network.max_payload_bytes",
                format!("must be 1..={}", mimikry_protocol::HARD_MAX_PAYLOAD_BYTES),
            );
        }
        if self.v4l2.width == 0 || self.v4l2.height == 0 || self.v4l2.fps == 0 {
            return bad("v4l2", "width, height and fps must be positive".into());
        }
        let r = &self.rpicam;
        if r.program.is_empty() {
            return bad("rpicam.program", "needs the program to run".into());
        }
        if r.width == 0
            || r.height == 0
            || !r.width.is_multiple_of(2)
            || !r.height.is_multiple_of(2)
        {
            return bad(
                "rpicam",
                format!(
                    "width and height must be even and positive, got {}x{}",
                    r.width, r.height
                ),
            );
        }
        if r.stride != 0 && r.stride < r.width {
            return bad(
                "rpicam.stride",
                format!("0 (find it) or at least the width {}", r.width),
            );
        }
        for (key, v) in [
            ("rpicam.framerate_hz", r.framerate_hz),
            ("rpicam.analogue_gain", r.analogue_gain),
            ("rpicam.start_timeout_s", r.start_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("must be positive, got {v}"));
            }
        }
        if r.exposure_us == 0 {
            return bad("rpicam.exposure_us", "must be positive".into());
        }
        if !(self.sim.fps.is_finite() && self.sim.fps > 0.0) {
            return bad("sim.fps", format!("must be positive, got {}", self.sim.fps));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_round_trips() {
        let text = SpotterConfig::default_toml();
        let back: SpotterConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, SpotterConfig::default());
        back.validate(Path::new("default")).unwrap();
    }

    #[test]
    fn unknown_and_bad_keys_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.toml");
        std::fs::write(&path, "idd = 3\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("idd") && e.contains("s.toml"), "{e}");
        std::fs::write(&path, "id = 0\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("key `id`"), "{e}");
        std::fs::write(&path, "[leds]\nkind = \"neon\"\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("leds.kind"), "{e}");
        std::fs::write(&path, "[v4l2]\npixel_format = \"MJPG\"\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("MJPG"), "{e}");
        std::fs::write(&path, "[rpicam]\nframerate_hz = 0.0\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("rpicam.framerate_hz"), "{e}");
        std::fs::write(&path, "[rpicam]\nwidth = 1641\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("1641x1232"), "{e}");
        std::fs::write(&path, "[detect]\nthreshold = 300\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("threshold"), "{e}");
        std::fs::write(&path, "[detect]\nthreshold = 0\n").unwrap();
        let e = SpotterConfig::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("detect.threshold") && e.contains("1..=255"),
            "{e}"
        );
    }
}
