//! BVH clips with a marker map: which joint carries each of the 13 markers.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::{Markers, SimError};
use mimikry_protocol::JOINT_NAMES;

/// The marker map shipped for the CMU skeleton (`builtin:cmu`).
pub const CMU_MARKER_MAP: &str = include_str!("../marker-maps/cmu.toml");

/// The marker map shipped for the classic Biovision skeleton
/// (`builtin:biovision`: Hips, Ab, Chest, ...Collar, ...Wrist, ...Ankle;
/// assimp-testmodels' `Boxing_Toes.bvh`).
pub const BIOVISION_MARKER_MAP: &str = include_str!("../marker-maps/biovision.toml");

/// One marker's place on the skeleton.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerPlacement {
    /// The BVH joint that carries it.
    pub joint: String,
    /// Offset in that joint's frame, metres (default: on the joint).
    #[serde(default)]
    pub offset_m: [f64; 3],
}

/// A marker map file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkerMap {
    /// Clip units in one metre (CMU: 17.71667).
    pub units_per_metre: f64,
    /// The clip's up axis: "y" or "z".
    pub up_axis: String,
    /// One entry per joint name of the 13.
    pub markers: BTreeMap<String, MarkerPlacement>,
}

impl MarkerMap {
    /// Loads `builtin:cmu`, `builtin:biovision` or a TOML file.
    pub fn load(source: &str) -> Result<MarkerMap, SimError> {
        let (name, text) = if source == "builtin:cmu" {
            (source.to_string(), CMU_MARKER_MAP.to_string())
        } else if source == "builtin:biovision" {
            (source.to_string(), BIOVISION_MARKER_MAP.to_string())
        } else {
            let text = std::fs::read_to_string(source).map_err(|e| SimError::Input {
                what: format!("marker map {source}"),
                reason: e.to_string(),
            })?;
            (source.to_string(), text)
        };
        let map: MarkerMap = toml::from_str(&text).map_err(|e| SimError::Input {
            what: format!("marker map {name}"),
            reason: e.to_string().trim_end().replace('\n', " "),
        })?;
        let bad = |reason: String| SimError::Input {
            what: format!("marker map {name}"),
            reason,
        };
        if !(map.units_per_metre.is_finite() && map.units_per_metre > 0.0) {
            return Err(bad(format!(
                "key `units_per_metre` must be positive, got {}",
                map.units_per_metre
            )));
        }
        if map.up_axis != "y" && map.up_axis != "z" {
            return Err(bad(format!(
                "key `up_axis` must be \"y\" or \"z\", got {:?}",
                map.up_axis
            )));
        }
        for joint in JOINT_NAMES {
            if !map.markers.contains_key(joint) {
                return Err(bad(format!("[markers] has no entry for `{joint}`")));
            }
        }
        if let Some(extra) = map
            .markers
            .keys()
            .find(|k| !JOINT_NAMES.contains(&k.as_str()))
        {
            return Err(bad(format!(
                "[markers] names unknown joint `{extra}` (known: {})",
                JOINT_NAMES.join(", ")
            )));
        }
        Ok(map)
    }
}

#[derive(Debug, Clone)]
struct Joint {
    name: String,
    parent: Option<usize>,
    offset: Vector3<f64>,
    /// (channel kind, motion column): 0..2 position x y z, 3..5 rotation x y z.
    channels: Vec<(u8, usize)>,
}

/// A BVH clip bound to a marker map.
#[derive(Debug, Clone)]
pub struct BvhClip {
    joints: Vec<Joint>,
    /// Per frame: the channel values.
    frames: Vec<Vec<f64>>,
    /// Seconds per frame.
    pub frame_time_s: f64,
    /// For each of the 13 markers: joint index and offset in clip units.
    markers: [(usize, Vector3<f64>); 13],
    units_per_metre: f64,
    y_up: bool,
}

/// Local rotations and root translation of one frame, clip units.
#[derive(Debug, Clone)]
pub struct SkeletonPose {
    root_translation: Vector3<f64>,
    rotations: Vec<UnitQuaternion<f64>>,
}

impl BvhClip {
    /// Loads a BVH file and binds it to `map`.
    pub fn load(path: &Path, map: &MarkerMap) -> Result<BvhClip, SimError> {
        let what = format!("BVH clip {}", path.display());
        let bad = |reason: String| SimError::Input {
            what: what.clone(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        let bvh =
            bvh_anim::from_str(&with_true_frame_count(&text)).map_err(|e| bad(e.to_string()))?;
        let mut joints = Vec::new();
        for j in bvh.joints() {
            let d = j.data();
            let o = d.offset();
            let channels = d
                .channels()
                .iter()
                .map(|c| {
                    use bvh_anim::ChannelType::*;
                    let kind = match c.channel_type() {
                        PositionX => 0,
                        PositionY => 1,
                        PositionZ => 2,
                        RotationX => 3,
                        RotationY => 4,
                        RotationZ => 5,
                    };
                    (kind, c.motion_index())
                })
                .collect();
            joints.push(Joint {
                name: d.name().to_string(),
                parent: d.parent_index(),
                offset: Vector3::new(f64::from(o.x), f64::from(o.y), f64::from(o.z)),
                channels,
            });
        }
        if joints.is_empty() {
            return Err(bad("the clip has no joints".into()));
        }
        let num_channels = bvh.num_channels();
        let mut frames: Vec<Vec<f64>> = bvh
            .frames()
            .map(|f| {
                f.as_slice()
                    .iter()
                    .take(num_channels)
                    .map(|&v| f64::from(v))
                    .collect()
            })
            .collect();
        // Some converters (the CMU BVH set among them) write the rest pose as
        // frame 0, a jump away from the motion: drop leading rest frames.
        let rotation_columns: Vec<usize> = joints
            .iter()
            .flat_map(|j| j.channels.iter().filter(|(k, _)| *k >= 3).map(|(_, i)| *i))
            .collect();
        while frames.len() > 1 && rotation_columns.iter().all(|&i| frames[0][i].abs() < 1e-9) {
            frames.remove(0);
        }
        if frames.is_empty() {
            return Err(bad("the clip has no frames".into()));
        }
        let frame_time_s = bvh.frame_time().as_secs_f64();
        if frame_time_s <= 0.0 {
            return Err(bad("`Frame Time` must be positive".into()));
        }
        let mut markers = [(0usize, Vector3::zeros()); 13];
        for (i, name) in JOINT_NAMES.iter().enumerate() {
            let placement = &map.markers[*name];
            let index = joints
                .iter()
                .position(|j| j.name == placement.joint)
                .ok_or_else(|| {
                    bad(format!(
                        "the marker map puts `{name}` on joint `{}`, which the clip does not have",
                        placement.joint
                    ))
                })?;
            markers[i] = (
                index,
                Vector3::from(placement.offset_m) * map.units_per_metre,
            );
        }
        Ok(BvhClip {
            joints,
            frames,
            frame_time_s,
            markers,
            units_per_metre: map.units_per_metre,
            y_up: map.up_axis == "y",
        })
    }

    /// Number of motion frames (after dropping leading rest frames).
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// The pose of motion frame `i` (clamped to the clip).
    pub fn frame_pose(&self, i: usize) -> SkeletonPose {
        let values = &self.frames[i.min(self.frames.len() - 1)];
        let mut root_translation = Vector3::zeros();
        let rotations = self
            .joints
            .iter()
            .enumerate()
            .map(|(ji, j)| {
                let mut q = UnitQuaternion::identity();
                for &(kind, col) in &j.channels {
                    let v = values.get(col).copied().unwrap_or(0.0);
                    match kind {
                        0..=2 if ji == 0 => root_translation[kind as usize] = v,
                        3..=5 => {
                            let axis = match kind {
                                3 => Vector3::x_axis(),
                                4 => Vector3::y_axis(),
                                _ => Vector3::z_axis(),
                            };
                            // Channels compose in the order listed.
                            q *= UnitQuaternion::from_axis_angle(&axis, v.to_radians());
                        }
                        _ => {}
                    }
                }
                q
            })
            .collect();
        SkeletonPose {
            root_translation,
            rotations,
        }
    }

    /// A standing T-pose for the lead-in: the skeleton's rest pose (arms out)
    /// with the legs brought in so the feet stand about 30 cm apart, placed
    /// where the first motion frame stands and facing its way.
    pub fn lead_in_pose(&self) -> SkeletonPose {
        let first = self.frame_pose(0);
        let mut pose = SkeletonPose {
            root_translation: first.root_translation,
            rotations: vec![UnitQuaternion::identity(); self.joints.len()],
        };
        // Yaw of the first frame's root about the clip's up axis.
        let up = if self.y_up {
            Vector3::y_axis()
        } else {
            Vector3::z_axis()
        };
        let yaw_axis_fwd = if self.y_up {
            Vector3::z()
        } else {
            Vector3::y()
        };
        let fwd = first.rotations[0] * yaw_axis_fwd;
        let fwd_flat = fwd - up.into_inner() * fwd.dot(&up);
        if fwd_flat.norm() > 1e-6 {
            let yaw = UnitQuaternion::rotation_between(&yaw_axis_fwd, &fwd_flat)
                .unwrap_or_else(UnitQuaternion::identity);
            pose.rotations[0] = yaw;
        }
        // Bring each leg in: rotate the joint above the knee so that the foot
        // lands 15 cm from the body's midline.
        let lateral = Vector3::x();
        let rest = self.rest_positions();
        for (knee_marker, foot_marker, sign) in [(9usize, 10usize, 1.0f64), (11, 12, -1.0)] {
            let knee = self.markers[knee_marker].0;
            let foot = self.markers[foot_marker].0;
            let Some(thigh) = self.joints[knee].parent else {
                continue;
            };
            let v = rest[foot] - rest[thigh];
            let h = rest[thigh].dot(&lateral) - rest[0].dot(&lateral);
            let down = -up.into_inner();
            let len = v.norm();
            if len < 1e-9 {
                continue;
            }
            let target_lateral = sign * 0.15 * self.units_per_metre;
            let phi0 = v.dot(&lateral).atan2(v.dot(&down));
            let phi = ((target_lateral - h) / len).clamp(-0.9, 0.9).asin();
            // The axis about which a positive turn swings "down" toward +X:
            // +Z for Y-up clips (forward +Z), -Y for Z-up clips (forward +Y).
            let axis = if self.y_up {
                Vector3::z_axis()
            } else {
                -Vector3::y_axis()
            };
            pose.rotations[thigh] = UnitQuaternion::from_axis_angle(&axis, phi - phi0);
        }
        // Stand the T-pose on the floor where the first frame's feet are.
        let first_floor = self.lowest_foot(&first);
        let lead_floor = self.lowest_foot(&pose);
        pose.root_translation += up.into_inner() * (first_floor - lead_floor);
        pose
    }

    fn rest_positions(&self) -> Vec<Vector3<f64>> {
        let mut out: Vec<Vector3<f64>> = Vec::with_capacity(self.joints.len());
        for j in &self.joints {
            let p = j.parent.map_or(Vector3::zeros(), |p| out[p]);
            out.push(p + j.offset);
        }
        out
    }

    fn lowest_foot(&self, pose: &SkeletonPose) -> f64 {
        let g = self.globals(pose);
        let up = if self.y_up {
            Vector3::y()
        } else {
            Vector3::z()
        };
        [10usize, 12]
            .iter()
            .map(|&m| {
                let (j, off) = self.markers[m];
                (g[j] * Point3::from(off)).coords.dot(&up)
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn globals(&self, pose: &SkeletonPose) -> Vec<Isometry3<f64>> {
        let mut out: Vec<Isometry3<f64>> = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            let t = if i == 0 {
                j.offset + pose.root_translation
            } else {
                j.offset
            };
            let local = Isometry3::from_parts(Translation3::from(t), pose.rotations[i]);
            let g = match j.parent {
                Some(p) => out[p] * local,
                None => local,
            };
            out.push(g);
        }
        out
    }

    /// The 13 markers of `pose` in the world frame (Z up, metres), before placement.
    pub fn markers(&self, pose: &SkeletonPose) -> Markers {
        let g = self.globals(pose);
        let k = 1.0 / self.units_per_metre;
        std::array::from_fn(|i| {
            let (j, off) = self.markers[i];
            let p = g[j] * Point3::from(off);
            if self.y_up {
                // Y-up to Z-up: a +90 degree turn about X.
                Point3::new(p.x * k, -p.z * k, p.y * k)
            } else {
                Point3::new(p.x * k, p.y * k, p.z * k)
            }
        })
    }
}

/// The clip's text with its `Frames:` header set to the number of motion
/// rows that follow `Frame Time:`, as other readers take it (assimp's
/// `Boxing_Toes.bvh` says 3069 and has 3070 rows, which `bvh_anim` refuses).
fn with_true_frame_count(text: &str) -> std::borrow::Cow<'_, str> {
    let Some(time_at) = text.find("Frame Time:") else {
        return text.into();
    };
    let rows = text[time_at..]
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count();
    let Some(frames_at) = text[..time_at].rfind("Frames:") else {
        return text.into();
    };
    let line_end = text[frames_at..]
        .find('\n')
        .map_or(text.len(), |i| frames_at + i);
    let declared = text[frames_at + "Frames:".len()..line_end].trim();
    if declared.parse::<usize>() == Ok(rows) {
        return text.into();
    }
    format!("{}Frames: {rows}{}", &text[..frames_at], &text[line_end..]).into()
}

impl SkeletonPose {
    /// Blend: slerp of every local rotation, lerp of the root translation.
    pub fn blend(&self, other: &SkeletonPose, w: f64) -> SkeletonPose {
        SkeletonPose {
            root_translation: self.root_translation.lerp(&other.root_translation, w),
            rotations: self
                .rotations
                .iter()
                .zip(&other.rotations)
                .map(|(a, b)| a.slerp(b, w))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLIP: &str = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\nMOTION\nFrames: FRAMES\nFrame Time: 0.01\n0 0 0\n1 0 0\n2 0 0\n";

    #[test]
    fn frames_header_follows_the_rows_that_are_there() {
        for declared in ["2", "3", "4"] {
            let text = CLIP.replace("FRAMES", declared);
            let fixed = with_true_frame_count(&text);
            assert!(fixed.contains("Frames: 3\n"), "{declared}: {fixed}");
            let bvh = bvh_anim::from_str(&fixed).unwrap();
            assert_eq!(bvh.frames().len(), 3);
        }
    }

    #[test]
    fn a_right_header_is_left_alone() {
        let text = CLIP.replace("FRAMES", "3");
        assert!(matches!(
            with_true_frame_count(&text),
            std::borrow::Cow::Borrowed(_)
        ));
        let no_motion = "HIERARCHY\nROOT Hips\n{\n}\n";
        assert_eq!(with_true_frame_count(no_motion), no_motion);
    }

    #[test]
    fn builtin_marker_maps_parse() {
        for name in ["builtin:cmu", "builtin:biovision"] {
            MarkerMap::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}
