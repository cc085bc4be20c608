//! The mimic's configuration (TOML, every key optional).

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::retarget::Role;

/// Why the configuration cannot be used (the daemons' one type: file, key, reason).
pub use mimikry_daemon::ConfigError;

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MimicConfig {
    /// Where the beholder is.
    pub network: NetworkConfig,
    /// What the 3D view shows at start.
    pub view: ViewConfig,
    /// The complex rig's model.
    pub model: ModelConfig,
    /// Camera preview settings the panel starts with.
    pub images: ImagesConfig,
}

/// `[network]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// The beholder's control socket (the mimic's commands go here).
    pub control: String,
    /// The beholder's output socket (joints, debug data, status, images).
    pub output: String,
    /// Nothing received for this long: disconnected, milliseconds.
    pub disconnected_after_ms: f64,
    /// Wait this long for a command's acknowledgement, milliseconds.
    pub ack_timeout_ms: f64,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            control: "tcp://127.0.0.1:7003".into(),
            output: "tcp://127.0.0.1:7004".into(),
            disconnected_after_ms: 2500.0,
            ack_timeout_ms: 3000.0,
        }
    }
}

/// Which rig the view shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RigChoice {
    /// 13 spheres and coloured lines (the thesis's simple rig).
    Simple,
    /// The skinned humanoid.
    Complex,
    /// Both at once.
    #[default]
    Both,
}

/// `[view]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewConfig {
    /// Simple, complex or both rigs.
    pub rig: RigChoice,
    /// Window width, logical pixels.
    pub window_width: u32,
    /// Window height, logical pixels.
    pub window_height: u32,
    /// Seconds of history in the plots.
    pub plot_seconds: f64,
    /// Debug layer: the frame's rays.
    pub rays: bool,
    /// Debug layer: threeway and twoway intersections.
    pub intersections: bool,
    /// Debug layer: camera frusta.
    pub cameras: bool,
}

impl Default for ViewConfig {
    fn default() -> Self {
        ViewConfig {
            rig: RigChoice::Both,
            window_width: 1280,
            window_height: 800,
            plot_seconds: 10.0,
            rays: false,
            intersections: false,
            cameras: true,
        }
    }
}

/// `[model]`: the complex rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// A glTF / GLB humanoid (Y up, as glTF defines); empty: the built-in
    /// mannequin.
    pub gltf: String,
    /// Bone names of the model for each role (default: Mixamo's names).
    pub bones: BTreeMap<Role, String>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            gltf: String::new(),
            bones: Role::ALL
                .iter()
                .map(|r| (*r, r.mixamo_name().to_string()))
                .collect(),
        }
    }
}

/// What the previews show at start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PreviewMode {
    /// No previews.
    #[default]
    Off,
    /// Grey camera frames.
    Grey,
    /// Binarised frames.
    Binarised,
}

impl From<PreviewMode> for mimikry_protocol::ImageMode {
    fn from(m: PreviewMode) -> Self {
        match m {
            PreviewMode::Off => mimikry_protocol::ImageMode::Off,
            PreviewMode::Grey => mimikry_protocol::ImageMode::Grey,
            PreviewMode::Binarised => mimikry_protocol::ImageMode::Binarised,
        }
    }
}

/// `[images]`: the camera previews the mimic asks the spotters for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImagesConfig {
    /// Off, grey or binarised at start.
    pub mode: PreviewMode,
    /// JPEG quality, 1..100.
    pub jpeg_quality: u8,
    /// Most previews per second and camera.
    pub max_rate_hz: f32,
    /// Downscale factor, 1..16.
    pub downscale: u8,
}

impl Default for ImagesConfig {
    fn default() -> Self {
        ImagesConfig {
            mode: PreviewMode::Off,
            jpeg_quality: 50,
            max_rate_hz: 5.0,
            downscale: 4,
        }
    }
}

impl MimicConfig {
    /// Reads and checks a configuration file.
    pub fn load(path: &Path) -> Result<MimicConfig, ConfigError> {
        let cfg: MimicConfig = mimikry_daemon::load_toml(path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// Parses and checks configuration text; `name` says where it came from.
    pub fn parse(name: &str, text: &str) -> Result<MimicConfig, ConfigError> {
        let path = Path::new(name);
        let cfg: MimicConfig = mimikry_daemon::parse_toml(path, text)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let invalid = |key, reason: String| ConfigError::invalid(path, key, reason);
        for (key, v) in [
            (
                "network.disconnected_after_ms",
                self.network.disconnected_after_ms,
            ),
            ("network.ack_timeout_ms", self.network.ack_timeout_ms),
            ("view.plot_seconds", self.view.plot_seconds),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(key, format!("must be a positive number, not {v}")));
            }
        }
        for (key, v) in [
            ("network.control", &self.network.control),
            ("network.output", &self.network.output),
        ] {
            if !v.contains("://") {
                return Err(invalid(
                    key,
                    format!("{v:?} is not a ZeroMQ endpoint such as tcp://127.0.0.1:7003"),
                ));
            }
        }
        if !(1..=100).contains(&self.images.jpeg_quality) {
            return Err(invalid(
                "images.jpeg_quality",
                format!("must be 1..100, not {}", self.images.jpeg_quality),
            ));
        }
        if !(1..=16).contains(&self.images.downscale) {
            return Err(invalid(
                "images.downscale",
                format!("must be 1..16, not {}", self.images.downscale),
            ));
        }
        if !(self.images.max_rate_hz.is_finite() && self.images.max_rate_hz > 0.0) {
            return Err(invalid(
                "images.max_rate_hz",
                format!("must be positive, not {}", self.images.max_rate_hz),
            ));
        }
        if self.view.window_width < 320 || self.view.window_height < 240 {
            return Err(invalid(
                "view.window_width",
                "the window must be at least 320 x 240".into(),
            ));
        }
        Ok(())
    }

    /// The default configuration as commented TOML (`print-default-config`).
    pub fn default_toml() -> String {
        let body = toml::to_string_pretty(&MimicConfig::default()).unwrap_or_default();
        format!(
            "# Mimikry mimic configuration. Every key is optional; these are the defaults.\n\
             # Units: milliseconds (_ms), seconds (_seconds), hertz (_hz), logical pixels.\n\
             # [network] control / output: the beholder's control_bind and output_bind.\n\
             # [view] rig: \"simple\", \"complex\" or \"both\"; rays / intersections / cameras:\n\
             # the debug layers at start (the beholder sends nothing for a layer that is off).\n\
             # [images] mode: \"off\", \"grey\" or \"binarised\" at start.\n\
             # [model] gltf: a glTF humanoid (empty: the built-in mannequin);\n\
             # [model.bones]: the model's bone name for each role.\n\n{body}"
        )
    }
}

/// Control and output endpoints for `--beholder tcp://HOST[:PORT]`: without a
/// port the configured ports stay; with one, it is the control socket and
/// the output is the next port (as in the beholder's default configuration).
pub fn beholder_endpoints(
    beholder: &str,
    network: &NetworkConfig,
) -> Result<(String, String), String> {
    let rest = beholder.strip_prefix("tcp://").ok_or_else(|| {
        format!("--beholder {beholder:?}: expected tcp://HOST or tcp://HOST:PORT")
    })?;
    let port_of = |endpoint: &str| {
        endpoint
            .rsplit_once(':')
            .and_then(|(_, p)| p.parse::<u16>().ok())
    };
    match rest.rsplit_once(':') {
        Some((host, port)) if !host.is_empty() => {
            let port: u16 = port
                .parse()
                .map_err(|_| format!("--beholder {beholder:?}: {port:?} is not a port"))?;
            let next = port
                .checked_add(1)
                .ok_or_else(|| format!("--beholder {beholder:?}: no port follows {port}"))?;
            Ok((
                format!("tcp://{host}:{port}"),
                format!("tcp://{host}:{next}"),
            ))
        }
        _ if !rest.is_empty() => {
            let control = port_of(&network.control).unwrap_or(7003);
            let output = port_of(&network.output).unwrap_or(7004);
            Ok((
                format!("tcp://{rest}:{control}"),
                format!("tcp://{rest}:{output}"),
            ))
        }
        _ => Err(format!("--beholder {beholder:?}: no host")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_round_trips_through_its_own_text() {
        let text = MimicConfig::default_toml();
        let cfg = MimicConfig::parse("default", &text).expect("default parses");
        assert_eq!(cfg, MimicConfig::default());
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key() {
        let err = MimicConfig::parse("m.toml", "[view]\nrgi = \"simple\"\n").unwrap_err();
        assert!(
            err.to_string().contains("m.toml") && err.to_string().contains("rgi"),
            "{err}"
        );
        let err = MimicConfig::parse("m.toml", "[images]\njpeg_quality = 0\n").unwrap_err();
        assert!(err.to_string().contains("images.jpeg_quality"), "{err}");
        let err = MimicConfig::parse("m.toml", "[network]\noutput = \"localhost\"\n").unwrap_err();
        assert!(err.to_string().contains("network.output"), "{err}");
        let err = MimicConfig::parse("m.toml", "[model.bones]\ntail = \"x\"\n").unwrap_err();
        assert!(err.to_string().contains("tail"), "{err}");
    }

    #[test]
    fn beholder_address_gives_both_endpoints() {
        let n = NetworkConfig::default();
        assert_eq!(
            beholder_endpoints("tcp://10.0.0.5:8003", &n).unwrap(),
            ("tcp://10.0.0.5:8003".into(), "tcp://10.0.0.5:8004".into())
        );
        assert_eq!(
            beholder_endpoints("tcp://studio", &n).unwrap(),
            ("tcp://studio:7003".into(), "tcp://studio:7004".into())
        );
        assert!(beholder_endpoints("10.0.0.5:7003", &n).is_err());
        assert!(beholder_endpoints("tcp://host:http", &n).is_err());
    }
}
