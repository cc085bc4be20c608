//! Rig files (TOML, millimetres and degrees) and the built-in rigs.

use std::collections::HashSet;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::{Camera, GeometryError, Intrinsics};

/// Centre of the capture area in the world frame, metres: the middle of the
/// floor target (11 x 8 inner corners of 121 mm, origin at its first corner).
pub const STUDIO_CENTRE_M: [f64; 2] = [0.605, 0.4235];

/// Names accepted by [`builtin_rig`] (with the `builtin:` prefix in files and flags).
pub const BUILTIN_RIGS: [&str; 3] = ["ring4", "ring6", "ring8"];

/// One `[[camera]]` table of a rig file. Millimetres and degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Unique camera name.
    pub name: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
    /// Camera centre in the world frame, millimetres.
    pub position: [f64; 3],
    /// A point the optical axis passes through, millimetres.
    pub look_at: [f64; 3],
    /// Rotation about the optical axis, degrees (default 0: image x horizontal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_deg: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    camera: Vec<CameraSpec>,
}

/// A set of calibrated cameras.
#[derive(Debug, Clone)]
pub struct Rig {
    /// Where it came from (a path or `builtin:NAME`).
    pub source_name: String,
    specs: Vec<CameraSpec>,
    cameras: Vec<Camera>,
}

impl CameraSpec {
    fn to_camera(&self, context: &str) -> Result<Camera, GeometryError> {
        let intrinsics = Intrinsics {
            width_px: self.width,
            height_px: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            distortion: self.distortion,
        };
        intrinsics.validate(context)?;
        let bad = |key, reason: String| GeometryError::InvalidValue {
            context: context.to_string(),
            key,
            reason,
        };
        if self.position.iter().any(|v| !v.is_finite()) {
            return Err(bad("position", "coordinates must be finite".into()));
        }
        if self.look_at.iter().any(|v| !v.is_finite()) {
            return Err(bad("look_at", "coordinates must be finite".into()));
        }
        let roll = self.roll_deg.unwrap_or(0.0);
        if !roll.is_finite() {
            return Err(bad("roll_deg", format!("must be finite, got {roll}")));
        }
        let mm = |v: [f64; 3]| Point3::new(v[0] / 1000.0, v[1] / 1000.0, v[2] / 1000.0);
        Camera::looking_at(
            self.name.clone(),
            intrinsics,
            mm(self.position),
            mm(self.look_at),
            roll.to_radians(),
        )
        .ok_or_else(|| bad("look_at", "must differ from position".into()))
    }
}

impl Rig {
    /// Builds a rig from camera tables; `source_name` names it in errors.
    pub fn from_specs(source_name: &str, specs: Vec<CameraSpec>) -> Result<Rig, GeometryError> {
        if specs.is_empty() {
            return Err(GeometryError::Rig {
                source_name: source_name.to_string(),
                reason: "no [[camera]] tables".into(),
            });
        }
        let mut names = HashSet::new();
        let mut cameras = Vec::with_capacity(specs.len());
        for (i, spec) in specs.iter().enumerate() {
            let context = format!("rig {source_name}: camera {} ({:?})", i + 1, spec.name);
            if spec.name.trim().is_empty() {
                return Err(GeometryError::InvalidValue {
                    context,
                    key: "name",
                    reason: "must not be empty".into(),
                });
            }
            if !names.insert(spec.name.clone()) {
                return Err(GeometryError::InvalidValue {
                    context,
                    key: "name",
                    reason: "another camera has the same name".into(),
                });
            }
            cameras.push(spec.to_camera(&context)?);
        }
        Ok(Rig {
            source_name: source_name.to_string(),
            specs,
            cameras,
        })
    }

    /// Parses rig TOML text.
    pub fn from_toml_str(source_name: &str, text: &str) -> Result<Rig, GeometryError> {
        let file: RigFile = toml::from_str(text).map_err(|e| GeometryError::Rig {
            source_name: source_name.to_string(),
            reason: e.to_string().trim_end().replace('\n', " "),
        })?;
        Rig::from_specs(source_name, file.camera)
    }

    /// Loads `builtin:NAME` or a rig file path.
    pub fn load(source: &str) -> Result<Rig, GeometryError> {
        if let Some(name) = source.strip_prefix("builtin:") {
            return builtin_rig(name);
        }
        let text = std::fs::read_to_string(source).map_err(|e| GeometryError::Rig {
            source_name: source.to_string(),
            reason: e.to_string(),
        })?;
        Rig::from_toml_str(source, &text)
    }

    /// The rig as TOML in the rig-file layout.
    pub fn to_toml(&self) -> String {
        let file = RigFile {
            camera: self.specs.clone(),
        };
        // Serialising plain numbers and strings cannot fail.
        toml::to_string(&file).unwrap_or_default()
    }

    /// The cameras, in file order.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// The camera tables as given.
    pub fn specs(&self) -> &[CameraSpec] {
        &self.specs
    }

    /// The camera called `name`.
    pub fn camera(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name)
    }
}

/// A built-in rig: `ring4`, `ring6` (the thesis studio) or `ring8`.
///
/// NoIR v2 cameras in the thesis's 1640x1232 binned mode (fx = fy = 1355 px,
/// mild distortion typical of the lens), evenly spaced on a circle of 3 m
/// radius around [`STUDIO_CENTRE_M`], 2.2 m high, looking at the centre 1 m
/// above the floor. Principal points differ a little per camera, as real ones do.
/// `ringN` with any N from 3 to 32 is the same ring with N cameras (the
/// large studios of the latency tests).
pub fn builtin_rig(name: &str) -> Result<Rig, GeometryError> {
    let count = name
        .strip_prefix("ring")
        .and_then(|n| n.parse::<u32>().ok())
        .filter(|n| (3..=32).contains(n));
    let Some(count) = count else {
        return Err(GeometryError::Rig {
            source_name: format!("builtin:{name}"),
            reason: format!(
                "no such built-in rig (known: {}, or ringN for 3..32 cameras)",
                BUILTIN_RIGS.map(|r| format!("builtin:{r}")).join(", ")
            ),
        });
    };
    ring_rig(&format!("builtin:{name}"), count)
}

/// A ring of `count` cameras like the built-in rigs (used for larger
/// studios in benches and tests).
pub fn ring_rig(source_name: &str, count: u32) -> Result<Rig, GeometryError> {
    let radius_mm = 3000.0;
    let centre = [STUDIO_CENTRE_M[0] * 1000.0, STUDIO_CENTRE_M[1] * 1000.0];
    let specs = (0..count)
        .map(|i| {
            let angle = std::f64::consts::TAU * f64::from(i) / f64::from(count) + 0.3;
            let jitter = f64::from(i) * 1.7;
            CameraSpec {
                name: format!("cam{}", i + 1),
                width: 1640,
                height: 1232,
                fx: 1355.0,
                fy: 1355.0,
                cx: 819.5 + 4.0 * jitter.sin(),
                cy: 615.5 + 3.0 * jitter.cos(),
                distortion: [0.14, -0.32, 0.0006, -0.0004, 0.18],
                position: [
                    centre[0] + radius_mm * angle.cos(),
                    centre[1] + radius_mm * angle.sin(),
                    2200.0,
                ],
                look_at: [centre[0], centre[1], 1000.0],
                roll_deg: None,
            }
        })
        .collect();
    Rig::from_specs(source_name, specs)
}
