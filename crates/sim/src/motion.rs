//! Motions: where the 13 markers are at every frame.

use std::path::Path;

use nalgebra::{Point3, Rotation3, Vector3};

use crate::body::{BodyPose, Procedural};
use crate::bvh::{BvhClip, MarkerMap};
use crate::joints_csv::read_joints_csv;
use crate::skin::Skin;
use crate::{Joint, Markers, SimError};
use mimikry_geometry::STUDIO_CENTRE_M;

/// Where the actor stands at the first frame and which way it faces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Position on the floor, metres.
    pub x_m: f64,
    /// Position on the floor, metres.
    pub y_m: f64,
    /// Facing direction, degrees from world +X towards +Y.
    pub yaw_deg: f64,
}

impl Default for Placement {
    /// The studio centre, facing +X.
    fn default() -> Self {
        Placement {
            x_m: STUDIO_CENTRE_M[0],
            y_m: STUDIO_CENTRE_M[1],
            yaw_deg: 0.0,
        }
    }
}

impl std::str::FromStr for Placement {
    type Err = String;

    /// `x,y,yaw_deg` with x and y in metres.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parts: Vec<f64> = s
            .split(',')
            .map(|p| p.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| format!("expected x,y,yaw_deg (metres, degrees), got {s:?}"))?;
        match parts[..] {
            [x_m, y_m, yaw_deg] if parts.iter().all(|v| v.is_finite()) => {
                Ok(Placement { x_m, y_m, yaw_deg })
            }
            _ => Err(format!("expected x,y,yaw_deg (metres, degrees), got {s:?}")),
        }
    }
}

/// Options that apply to every motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionOptions {
    /// Output frame rate, frames per second.
    pub fps: f64,
    /// Frames of T-pose held before the motion (then a 1 s blend into it).
    pub tpose_frames: u32,
    /// Where the actor stands.
    pub place: Placement,
    /// Body size factor (1.0: a 1.75 m procedural actor, or the clip's own size).
    pub scale: f64,
    /// How the actor wears the markers (shifted off the body's places,
    /// wobbling); none by default.
    pub skin: Skin,
}

impl Default for MotionOptions {
    /// 60 fps, one second of T-pose, studio centre, natural size.
    fn default() -> Self {
        MotionOptions {
            fps: 60.0,
            tpose_frames: 60,
            place: Placement::default(),
            scale: 1.0,
            skin: Skin::default(),
        }
    }
}

#[derive(Debug, Clone)]
enum Source {
    Procedural(Procedural),
    Bvh(Box<BvhClip>),
    Csv(Vec<(f64, Markers)>),
}

/// A motion with its options. `markers_at_frame` is a pure function of the frame.
#[derive(Debug, Clone)]
pub struct Motion {
    source: Source,
    options: MotionOptions,
    /// The raw first frame's root position and facing, for placement.
    reference_root: [f64; 2],
    reference_yaw: f64,
}

/// Seconds of blending from the lead-in T-pose into the motion.
const BLEND_S: f64 = 1.0;
/// Length of a procedural motion after the lead-in, seconds.
const PROCEDURAL_S: f64 = 10.0;

fn smoothstep(w: f64) -> f64 {
    let w = w.clamp(0.0, 1.0);
    w * w * (3.0 - 2.0 * w)
}

/// The actor's facing (radians from +X) from its shoulder line.
pub fn facing_yaw(m: &Markers) -> f64 {
    let left = m[Joint::LeftShoulder.index()] - m[Joint::RightShoulder.index()];
    // forward = left x up = (left.y, -left.x, 0)
    (-left.x).atan2(left.y)
}

impl Motion {
    /// Names of the built-in motions, as `builtin:NAME`.
    pub fn builtin_names() -> Vec<String> {
        Procedural::ALL
            .iter()
            .map(|(n, _)| format!("builtin:{n}"))
            .collect()
    }

    /// Loads `builtin:NAME`, a `.bvh` clip (with `marker_map`, by default
    /// `builtin:cmu` or `builtin:biovision`, whichever the clip's joints
    /// fit) or a joints `.csv` file.
    pub fn load(
        spec: &str,
        marker_map: Option<&str>,
        options: MotionOptions,
    ) -> Result<Motion, SimError> {
        let bad = |what: &str, reason: String| SimError::Input {
            what: what.to_string(),
            reason,
        };
        if !(options.fps.is_finite() && options.fps > 0.0) {
            return Err(bad(
                "--fps",
                format!("must be positive, got {}", options.fps),
            ));
        }
        if !(options.scale.is_finite() && options.scale > 0.1 && options.scale < 10.0) {
            return Err(bad(
                "--scale",
                format!("must be between 0.1 and 10, got {}", options.scale),
            ));
        }
        options
            .skin
            .validate()
            .map_err(|reason| bad("--marker-shift-mm / --wobble-mm", reason))?;
        let source = if let Some(name) = spec.strip_prefix("builtin:") {
            let p = Procedural::ALL
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, p)| *p)
                .ok_or_else(|| {
                    bad(
                        "--motion",
                        format!(
                            "no built-in motion {spec:?} (known: {})",
                            Motion::builtin_names().join(", ")
                        ),
                    )
                })?;
            Source::Procedural(p)
        } else if spec.to_ascii_lowercase().ends_with(".bvh") {
            let clip = match marker_map {
                Some(map) => BvhClip::load(Path::new(spec), &MarkerMap::load(map)?)?,
                // The built-in map whose joints the clip has; the CMU
                // map's error if neither fits.
                None => BvhClip::load(Path::new(spec), &MarkerMap::load("builtin:cmu")?).or_else(
                    |cmu_error| {
                        BvhClip::load(Path::new(spec), &MarkerMap::load("builtin:biovision")?)
                            .map_err(|_| cmu_error)
                    },
                )?,
            };
            Source::Bvh(Box::new(clip))
        } else if spec.to_ascii_lowercase().ends_with(".csv") {
            let rows = read_joints_csv(Path::new(spec))?;
            let mut filled: Vec<(f64, Markers)> = Vec::with_capacity(rows.len());
            // Unknown joints (empty cells) take the nearest known value.
            let mut last: [Option<Point3<f64>>; 13] = [None; 13];
            for row in &rows {
                for (j, v) in row.joints.iter().enumerate() {
                    if v.is_some() {
                        last[j] = *v;
                    }
                }
                filled.push((row.time_s, last.map(|p| p.unwrap_or(Point3::origin()))));
            }
            for j in 0..13 {
                let Some(first) = rows.iter().find_map(|r| r.joints[j]) else {
                    return Err(bad(
                        &format!("joints CSV {spec}"),
                        format!(
                            "joint `{}` is never known",
                            mimikry_protocol::JOINT_NAMES[j]
                        ),
                    ));
                };
                for (row, f) in rows.iter().zip(filled.iter_mut()) {
                    if row.joints[j].is_some() {
                        break;
                    }
                    f.1[j] = first;
                }
            }
            if filled.windows(2).any(|w| w[1].0 <= w[0].0) {
                return Err(bad(
                    &format!("joints CSV {spec}"),
                    "time_s must increase row by row".into(),
                ));
            }
            Source::Csv(filled)
        } else {
            return Err(bad(
                "--motion",
                format!("{spec:?} is neither builtin:NAME, a .bvh clip nor a joints .csv file"),
            ));
        };
        let mut motion = Motion {
            source,
            options,
            reference_root: [0.0, 0.0],
            reference_yaw: 0.0,
        };
        let first = motion.raw_at(0.0);
        motion.reference_root = [first[Joint::Hip.index()].x, first[Joint::Hip.index()].y];
        motion.reference_yaw = facing_yaw(&first);
        Ok(motion)
    }

    /// The options in use.
    pub fn options(&self) -> &MotionOptions {
        &self.options
    }

    fn lead_in_s(&self) -> f64 {
        f64::from(self.options.tpose_frames) / self.options.fps
    }

    /// Frames of the whole motion at the output rate: lead-in, blend, motion.
    pub fn natural_frames(&self) -> u64 {
        let body_s = match &self.source {
            Source::Procedural(_) => BLEND_S + PROCEDURAL_S,
            Source::Bvh(clip) => BLEND_S + clip.frame_count() as f64 * clip.frame_time_s,
            Source::Csv(rows) => rows.last().map_or(0.0, |l| l.0) - rows[0].0,
        };
        ((self.lead_in_s() + body_s) * self.options.fps)
            .floor()
            .max(1.0) as u64
    }

    /// Time of 0-based output frame `index`, seconds.
    pub fn time_of(&self, index: u64) -> f64 {
        index as f64 / self.options.fps
    }

    /// The markers of 0-based output frame `index`, placed and scaled.
    pub fn markers_at_frame(&self, index: u64) -> Markers {
        self.markers_at_time(self.time_of(index))
    }

    /// The markers `t_s` seconds after the first frame (any instant, not
    /// only a frame's), placed and scaled.
    pub fn markers_at_time(&self, t_s: f64) -> Markers {
        let raw = self.raw_at(t_s);
        let o = &self.options;
        let turn = Rotation3::from_axis_angle(
            &Vector3::z_axis(),
            o.place.yaw_deg.to_radians() - self.reference_yaw,
        );
        let origin = Vector3::new(self.reference_root[0], self.reference_root[1], 0.0);
        let target = Vector3::new(o.place.x_m, o.place.y_m, 0.0);
        let placed = raw.map(|p| Point3::from(target + turn * ((p.coords - origin) * o.scale)));
        o.skin.apply(&placed, t_s)
    }

    /// Unplaced markers at time `t` (seconds from the first frame).
    fn raw_at(&self, t: f64) -> Markers {
        let lead = self.lead_in_s();
        match &self.source {
            Source::Procedural(p) => {
                let pose = if t < lead {
                    BodyPose::tpose()
                } else if t < lead + BLEND_S {
                    BodyPose::tpose().lerp(&p.pose(0.0), smoothstep((t - lead) / BLEND_S))
                } else {
                    p.pose(t - lead - BLEND_S)
                };
                pose.markers(1.75)
            }
            Source::Bvh(clip) => {
                let pose = if t < lead {
                    clip.lead_in_pose()
                } else if t < lead + BLEND_S {
                    clip.lead_in_pose()
                        .blend(&clip.frame_pose(0), smoothstep((t - lead) / BLEND_S))
                } else {
                    let f = (t - lead - BLEND_S) / clip.frame_time_s;
                    let i = f.floor() as usize;
                    clip.frame_pose(i)
                        .blend(&clip.frame_pose(i + 1), f - f.floor())
                };
                clip.markers(&pose)
            }
            Source::Csv(rows) => {
                let t0 = rows[0].0;
                let tt = t0 + (t - lead).max(0.0);
                let i = rows.partition_point(|r| r.0 <= tt);
                if i == 0 {
                    rows[0].1
                } else if i >= rows.len() {
                    rows[rows.len() - 1].1
                } else {
                    let (ta, a) = &rows[i - 1];
                    let (tb, b) = &rows[i];
                    let w = (tt - ta) / (tb - ta);
                    std::array::from_fn(|j| a[j] + (b[j] - a[j]) * w)
                }
            }
        }
    }
}
