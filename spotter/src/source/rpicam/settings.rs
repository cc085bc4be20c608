//! What the `rpicam:` source asks of rpicam-vid: the configuration and the
//! command line made from it.

use std::time::Duration;

/// Settings of the `rpicam:` source.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RpicamSettings {
    /// The program and its first arguments; the source adds its own after
    /// them (tests put a stand-in here).
    pub program: Vec<String>,
    /// Frame width, pixels (the ISP scales the sensor mode to it).
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// Luma row stride, bytes; 0 finds it on the first frame.
    pub stride: u32,
    /// Frames per second (fixed; rpicam-vid's `--framerate`).
    pub framerate_hz: f64,
    /// Sensor mode `W:H:bit-depth:packing` (rpicam-vid's `--mode`, e.g.
    /// the IMX219's 2x2-binned `1640:1232:10:P`); empty: rpicam-vid picks.
    pub mode: String,
    /// Exposure time, microseconds (fixed: auto exposure off).
    pub exposure_us: u32,
    /// Analogue gain, a factor (fixed).
    pub analogue_gain: f64,
    /// The sensor's rolling-shutter readout in this mode (the last row's
    /// start after the first's), microseconds: the beholder times each
    /// ray by its row with it. The IMX219 (camera v2) at 1640x1232 reads
    /// 1232 lines of 3448 pixels at 182.4 Mpixel/s: 23290 (Linux's
    /// imx219.c); 0 for a global shutter (IMX296). Other sensors and
    /// modes: rows x line length / pixel rate from their driver.
    pub readout_us: u32,
    /// How long the first frame may take after the tool starts, seconds.
    pub start_timeout_s: f64,
    /// More arguments, last on the command line (e.g. `--hflip`,
    /// `--tuning-file`).
    pub extra_args: Vec<String>,
}

impl Default for RpicamSettings {
    /// The thesis's mode on the camera v2 (IMX219): 1640x1232 from the
    /// binned sensor mode at 40 fps, 2 ms exposure, gain 2.
    fn default() -> Self {
        RpicamSettings {
            program: vec!["rpicam-vid".into()],
            width: 1640,
            height: 1232,
            stride: 0,
            framerate_hz: 40.0,
            mode: "1640:1232:10:P".into(),
            exposure_us: 2000,
            analogue_gain: 2.0,
            readout_us: 23290,
            start_timeout_s: 5.0,
            extra_args: Vec::new(),
        }
    }
}

impl RpicamSettings {
    /// The arguments after `program` for camera `camera`.
    pub fn args(&self, camera: u32) -> Vec<String> {
        let mut args: Vec<String> = [
            "--camera",
            &camera.to_string(),
            "--codec",
            "yuv420",
            "--output",
            "-",
            "--metadata",
            "-",
            "--metadata-format",
            "txt",
            "--flush",
            "--nopreview",
            "--timeout",
            "0",
            "--width",
            &self.width.to_string(),
            "--height",
            &self.height.to_string(),
            "--framerate",
            &self.framerate_hz.to_string(),
            "--shutter",
            &format!("{}us", self.exposure_us),
            "--gain",
            &self.analogue_gain.to_string(),
            "--awbgains",
            "1,1",
            "--denoise",
            "off",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if !self.mode.is_empty() {
            args.extend(["--mode".to_string(), self.mode.clone()]);
        }
        args.extend(self.extra_args.iter().cloned());
        args
    }

    /// The whole command line, for logs and `spotter probe`.
    pub fn command_line(&self, camera: u32) -> String {
        self.program
            .iter()
            .cloned()
            .chain(self.args(camera))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// The longest wait for a frame once the camera runs: two frame periods
    /// and 100 ms.
    pub fn stall_timeout(&self) -> Duration {
        crate::source::freshness::stall_timeout(self.framerate_hz)
    }
}
