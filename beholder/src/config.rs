//! The beholder's configuration (TOML). Every key has a default; unknown
//! keys are errors.

use std::path::{Path, PathBuf};

use mimikry_reconstruction::ProcessorConfig;
use serde::{Deserialize, Serialize};

/// The beholder's sockets (ZeroMQ endpoints).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// PULL: rays, Hello and Status from the spotters.
    pub spotters_bind: String,
    /// PUB: triggers and commands to the spotters (they subscribe).
    pub commands_bind: String,
    /// PULL: commands from the mimic and other tools.
    pub control_bind: String,
    /// PUB: joints, debug, status and images to the mimic and any other
    /// consumer (a slow subscriber never stalls the beholder).
    pub output_bind: String,
    /// Largest accepted message payload, bytes.
    pub max_payload_bytes: u32,
    /// Messages a subscriber may lag behind before it loses messages.
    pub output_high_water_mark: i32,
}

impl Default for NetworkConfig {
    /// All interfaces, ports 7001..7004, 8 MiB payloads, 1000 messages of slack.
    fn default() -> Self {
        NetworkConfig {
            spotters_bind: "tcp://*:7001".into(),
            commands_bind: "tcp://*:7002".into(),
            control_bind: "tcp://*:7003".into(),
            output_bind: "tcp://*:7004".into(),
            max_payload_bytes: 8 * 1024 * 1024,
            output_high_water_mark: 1000,
        }
    }
}

/// How long a frame waits for a spotter that has not delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DeadlineMode {
    /// As long as the slowest spotter needs: the 99th percentile of its
    /// delivery times (trigger sent to rays received) over its last 120
    /// frames, plus `deadline_margin_ms`, at most `frame_deadline_ms`.
    #[default]
    Adaptive,
    /// Always `frame_deadline_ms`.
    Fixed,
}

/// Timing of the frame loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingConfig {
    /// Trigger rate, frames per second.
    pub trigger_rate_hz: f64,
    /// How long a frame waits for a spotter that has not delivered:
    /// `"adaptive"` or `"fixed"`. A frame every spotter delivered is
    /// processed at once; at its deadline it is processed with the rays
    /// that arrived (later rays are counted as late).
    pub deadline: DeadlineMode,
    /// The fixed deadline, and the adaptive one's upper bound,
    /// milliseconds after the trigger.
    pub frame_deadline_ms: f64,
    /// Added to the slowest spotter's delivery time by the adaptive
    /// deadline, milliseconds.
    pub deadline_margin_ms: f64,
    /// A calibrated spotter silent for this long is marked offline,
    /// milliseconds (36 frames at 60 Hz; one without a pose, which only
    /// sends its Status once a second, gets at least 3 s).
    pub spotter_timeout_ms: f64,
    /// Status messages per second.
    pub status_rate_hz: f64,
    /// Temporal alignment of free-running cameras' rays (those whose
    /// spotters say when each frame was exposed): `"accurate"` (each ray
    /// interpolated between two frames of its camera, the output instant
    /// up to one camera frame and its readout behind the trigger),
    /// `"low-latency"` (the freshest camera's instant, the others' rays
    /// extrapolated to it) or `"off"`.
    pub alignment: mimikry_reconstruction::alignment::AlignMode,
}

impl Default for TimingConfig {
    /// 60 Hz triggers, an adaptive deadline (2 ms over what the slowest
    /// spotter needs, at most 100 ms), offline after 0.6 s silence, status
    /// once a second.
    fn default() -> Self {
        TimingConfig {
            trigger_rate_hz: 60.0,
            deadline: DeadlineMode::Adaptive,
            frame_deadline_ms: 100.0,
            deadline_margin_ms: 2.0,
            spotter_timeout_ms: 600.0,
            status_rate_hz: 1.0,
            alignment: mimikry_reconstruction::alignment::AlignMode::Accurate,
        }
    }
}

/// Where recordings go.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordingConfig {
    /// Directory for ray recordings (never taken from the network).
    pub directory: PathBuf,
}

impl Default for RecordingConfig {
    /// `recordings` in the working directory.
    fn default() -> Self {
        RecordingConfig {
            directory: PathBuf::from("recordings"),
        }
    }
}

/// Live streaming to other tools.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct StreamingConfig {
    /// VMC protocol (OSC over UDP) receiver, `HOST:PORT` (VSeeFace, Warudo,
    /// VNyan and EVMC4U listen on 39539); empty: off.
    pub vmc_target: String,
}

/// The learned skeleton, kept across restarts.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkeletonConfig {
    /// Where the skeleton (segment lengths) learned at the last match is
    /// saved, and read at start: a restarted beholder re-acquires the actor
    /// with it from any pose, without a T-pose. Empty: not kept.
    pub file: PathBuf,
}

impl Default for SkeletonConfig {
    /// `skeleton.toml` in the working directory.
    fn default() -> Self {
        SkeletonConfig {
            file: PathBuf::from("skeleton.toml"),
        }
    }
}

/// The live wand calibration (the mimic's "Wand calibration" window).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WandConfig {
    /// The wand's marker offsets along it, millimetres (the first 0,
    /// increasing, asymmetric; `[0]`: a single waved marker, the scale then
    /// from the L-frame or the floor target's poses).
    pub markers_mm: Vec<f64>,
    /// The spotters' camera_info YAML files, `<spotter name>.yaml`.
    pub intrinsics_dir: PathBuf,
    /// Where an accepted calibration's `<spotter name>.pose.toml` and
    /// `report.toml` go (the files before it move to `previous/`).
    pub out_dir: PathBuf,
    /// Collecting stops after this long, seconds.
    pub max_seconds: f64,
    /// Refine each lens in the adjustment (accepted: each spotter is sent
    /// its refined lens with its pose); false: the lenses are held.
    pub refine_lens: bool,
    /// The L-frame's marker centres above the floor, millimetres (a
    /// marker's radius plus the frame's thickness under it; 0 to 500): the
    /// world's z = 0 is then the floor under them. 0 takes the centres'
    /// plane as the floor.
    pub l_frame_height_mm: f64,
}

impl Default for WandConfig {
    /// The 0, 150, 500 mm wand; `intrinsics/` and `calibration/` in the
    /// working directory; 120 s at most; the lenses refined; the L-frame's
    /// marker centres taken as the floor's plane.
    fn default() -> Self {
        WandConfig {
            markers_mm: mimikry_calibration::wand::DEFAULT_WAND_MM.to_vec(),
            intrinsics_dir: PathBuf::from("intrinsics"),
            out_dir: PathBuf::from("calibration"),
            max_seconds: 120.0,
            refine_lens: true,
            l_frame_height_mm: 0.0,
        }
    }
}

impl WandConfig {
    /// The wand of `markers_mm`.
    pub fn wand(&self) -> Result<mimikry_calibration::Wand, mimikry_calibration::CalibrationError> {
        mimikry_calibration::Wand::new(self.markers_mm.iter().map(|v| v / 1000.0).collect())
    }

    /// The L-frame: the docs' arms, its markers `l_frame_height_mm` up.
    pub fn l_frame(&self) -> mimikry_calibration::world::LFrame {
        mimikry_calibration::world::LFrame {
            height_m: self.l_frame_height_mm / 1000.0,
            ..Default::default()
        }
    }
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BeholderConfig {
    /// Sockets.
    pub network: NetworkConfig,
    /// Frame loop.
    pub timing: TimingConfig,
    /// Recordings.
    pub recording: RecordingConfig,
    /// Reconstruction, matching and tracking thresholds.
    pub processing: ProcessorConfig,
    /// Live streaming to other tools.
    pub streaming: StreamingConfig,
    /// The learned skeleton across restarts.
    pub skeleton: SkeletonConfig,
    /// Continuous calibration: a knocked or drifting camera noticed and
    /// its correction solved from the tracked markers.
    pub continuous: mimikry_calibration::continuous::WatchOptions,
    /// The live wand calibration.
    pub wand: WandConfig,
}

/// A configuration problem (the daemons' one type: file, key, reason).
pub use mimikry_daemon::ConfigError;

impl BeholderConfig {
    /// The defaults as commented TOML (`beholder print-default-config`).
    pub fn default_toml() -> String {
        let body = toml::to_string(&BeholderConfig::default()).unwrap_or_default();
        format!(
            "# Mimikry beholder configuration. Every key is optional; these are the defaults.\n\
             # Units: milliseconds (_ms), hertz (_hz), metres (_m), millimetres (_mm), degrees (_deg), bytes.\n\
             # [network]: ZeroMQ endpoints; spotters connect to spotters_bind (PUSH) and\n\
             # commands_bind (SUB), the mimic to control_bind (PUSH) and output_bind (SUB).\n\
             # [processing.intersect] estimate: \"least_squares\" or \"centroid\" (the thesis).\n\
             # [streaming] vmc_target: \"HOST:PORT\" of a VMC receiver (OSC over UDP, usually 39539); empty: off.\n\
             # [continuous]: while tracking, a camera whose rays pass the tracked markers by more than\n\
             # refine_residual_mm (median over window_s seconds) is refined: its correction solved from\n\
             # resolve_rays rays matched to the markers (within match_gate_mm); past moved_residual_mm\n\
             # it is reported moved and its rays are left out until then; one whose rays meet no tracked\n\
             # marker over lost_window_s is reported lost (its pose must be estimated again).\n\
             # [wand]: the live wand calibration (mimic's window, `beholder send wand-calibration`):\n\
             # the wand's markers_mm, the spotters' <name>.yaml in intrinsics_dir, the accepted\n\
             # calibration's pose files and report.toml into out_dir; refine_lens: each lens\n\
             # refined in the adjustment and sent to its spotter with its pose; l_frame_height_mm:\n\
             # the L-frame's marker centres above the floor, millimetres (a marker's radius plus the\n\
             # frame's thickness; the world's z = 0 is the floor under them; 0: their plane is the floor).\n\n{body}"
        )
    }

    /// Loads a config file.
    pub fn load(path: &Path) -> Result<BeholderConfig, ConfigError> {
        let config: BeholderConfig = mimikry_daemon::load_toml(path)?;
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
        let t = &self.timing;
        if !(t.trigger_rate_hz.is_finite()
            && t.trigger_rate_hz > 0.0
            && t.trigger_rate_hz <= 1000.0)
        {
            return bad(
                "timing.trigger_rate_hz",
                format!("must be in (0, 1000], got {}", t.trigger_rate_hz),
            );
        }
        if !(t.frame_deadline_ms.is_finite() && t.frame_deadline_ms > 0.0) {
            return bad(
                "timing.frame_deadline_ms",
                format!("must be positive, got {}", t.frame_deadline_ms),
            );
        }
        if !(t.deadline_margin_ms.is_finite() && t.deadline_margin_ms >= 0.0) {
            return bad(
                "timing.deadline_margin_ms",
                format!("must be zero or positive, got {}", t.deadline_margin_ms),
            );
        }
        if !(t.spotter_timeout_ms.is_finite() && t.spotter_timeout_ms > 0.0) {
            return bad(
                "timing.spotter_timeout_ms",
                format!("must be positive, got {}", t.spotter_timeout_ms),
            );
        }
        if !(t.status_rate_hz.is_finite() && t.status_rate_hz > 0.0) {
            return bad(
                "timing.status_rate_hz",
                format!("must be positive, got {}", t.status_rate_hz),
            );
        }
        if self.network.max_payload_bytes == 0
            || self.network.max_payload_bytes > mimikry_protocol::HARD_MAX_PAYLOAD_BYTES
        {
            return bad(
                "network.max_payload_bytes",
                format!("must be 1..={}", mimikry_protocol::HARD_MAX_PAYLOAD_BYTES),
            );
        }
        let vmc = &self.streaming.vmc_target;
        if !vmc.is_empty()
            && let Err(reason) = check_vmc_target(vmc)
        {
            return bad("streaming.vmc_target", reason);
        }
        let c = &self.continuous;
        for (key, v) in [
            ("continuous.window_s", c.window_s),
            ("continuous.refine_residual_mm", c.refine_residual_mm),
            ("continuous.moved_residual_mm", c.moved_residual_mm),
            ("continuous.match_gate_mm", c.match_gate_mm),
            ("continuous.lost_window_s", c.lost_window_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, format!("must be positive, got {v}"));
            }
        }
        if c.resolve_rays < 6 {
            return bad(
                "continuous.resolve_rays",
                format!("must be at least 6, got {}", c.resolve_rays),
            );
        }
        if let Err(e) = self.wand.wand() {
            return bad("wand.markers_mm", e.to_string());
        }
        let m = self.wand.max_seconds;
        if !(m.is_finite() && m > 0.0 && m <= 600.0) {
            return bad("wand.max_seconds", format!("must be in (0, 600], got {m}"));
        }
        if let Err(reason) =
            mimikry_calibration::world::check_l_frame_height_m(self.wand.l_frame_height_mm / 1000.0)
        {
            return bad("wand.l_frame_height_mm", reason);
        }
        let i = &self.processing.intersect;
        for (key, v) in [
            (
                "processing.intersect.threeway_threshold_m",
                i.threeway_threshold_m,
            ),
            (
                "processing.intersect.twoway_threshold_m",
                i.twoway_threshold_m,
            ),
            ("processing.intersect.merge_distance_m", i.merge_distance_m),
        ] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return bad(key, format!("must be between 0 and 1 m, got {v}"));
            }
        }
        Ok(())
    }
}

/// Why `target` is no `HOST:PORT` a UDP socket can send to: the wrong
/// form (no port, a port that is no number), or the right form with a host
/// that does not resolve.
fn check_vmc_target(target: &str) -> Result<(), String> {
    let form = || format!("expected HOST:PORT, got {target:?}");
    let (host, port) = target.rsplit_once(':').ok_or_else(form)?;
    // `[::1]:39539`: the brackets are the form's, not the host's.
    let bare = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    if bare.is_empty() || bare.contains(char::is_whitespace) || port.parse::<u16>().is_err() {
        return Err(form());
    }
    match std::net::ToSocketAddrs::to_socket_addrs(target).map(|mut a| a.next()) {
        Ok(Some(_)) => Ok(()),
        Ok(None) => Err(format!(
            "cannot resolve host {bare:?} (of {target:?}): no address"
        )),
        Err(e) => Err(format!("cannot resolve host {bare:?} (of {target:?}): {e}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_round_trips() {
        let text = BeholderConfig::default_toml();
        let back: BeholderConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, BeholderConfig::default());
    }

    #[test]
    fn a_vmc_target_of_the_wrong_form_or_an_unresolvable_host_says_which() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.toml");
        for form in [
            "nowhere",
            "host:",
            ":39539",
            "host:port",
            "host:70000",
            "[]:1",
        ] {
            std::fs::write(&path, format!("[streaming]\nvmc_target = {form:?}\n")).unwrap();
            let e = BeholderConfig::load(&path).unwrap_err().to_string();
            assert!(
                e.contains("streaming.vmc_target") && e.contains("expected HOST:PORT"),
                "{form}: {e}"
            );
        }
        // The right form, a host no resolver knows (`.invalid` is reserved).
        std::fs::write(
            &path,
            "[streaming]\nvmc_target = \"no-such-host.invalid:39539\"\n",
        )
        .unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("streaming.vmc_target")
                && e.contains("b.toml")
                && e.contains("cannot resolve host \"no-such-host.invalid\"")
                && !e.contains("expected HOST:PORT"),
            "{e}"
        );
        for good in ["127.0.0.1:39539", "[::1]:39539", "localhost:39539"] {
            std::fs::write(&path, format!("[streaming]\nvmc_target = {good:?}\n")).unwrap();
            BeholderConfig::load(&path).unwrap_or_else(|e| panic!("{good}: {e}"));
        }
    }

    #[test]
    fn unknown_and_bad_keys_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.toml");
        std::fs::write(&path, "[timing]\ntrigger_hz = 60\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("trigger_hz") && e.contains("b.toml"), "{e}");
        std::fs::write(&path, "[timing]\ntrigger_rate_hz = -1\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("timing.trigger_rate_hz"), "{e}");
        std::fs::write(&path, "[timing]\ndeadline = \"soon\"\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("soon") && e.contains("b.toml"), "{e}");
        std::fs::write(&path, "[timing]\ndeadline_margin_ms = -1\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("timing.deadline_margin_ms"), "{e}");
        std::fs::write(&path, "[streaming]\nvmc_target = \"nowhere\"\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(
            e.contains("streaming.vmc_target") && e.contains("expected HOST:PORT"),
            "{e}"
        );
        std::fs::write(&path, "[continuous]\nmoved_residual_mm = 0\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("continuous.moved_residual_mm"), "{e}");
        std::fs::write(&path, "[wand]\nmarkers_mm = [0, 250, 500]\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("wand.markers_mm") && e.contains("alike"), "{e}");
        for bad in ["-1", "nan", "600"] {
            std::fs::write(&path, format!("[wand]\nl_frame_height_mm = {bad}\n")).unwrap();
            let e = BeholderConfig::load(&path).unwrap_err().to_string();
            assert!(e.contains("wand.l_frame_height_mm"), "{bad}: {e}");
        }
        std::fs::write(&path, "[wand]\nl_frame_height_mm = 25\n").unwrap();
        let c = BeholderConfig::load(&path).unwrap();
        assert_eq!(c.wand.l_frame().height_m, 0.025);
        std::fs::write(&path, "[processing.intersect]\nestimate = \"median\"\n").unwrap();
        let e = BeholderConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("estimate") || e.contains("median"), "{e}");
    }
}
