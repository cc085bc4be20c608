//! A wand waved through the volume, and an L-frame on the floor: what a wand
//! calibration records.
//!
//! The wave is deterministic: the wand's middle follows a Lissajous curve
//! through the volume (incommensurate periods, so a minute covers it), its
//! direction turns through every orientation a hand gives it (from lying
//! flat to upright), and now and then it is hidden (turned away, carried
//! behind the body) for about half a second.

use std::path::Path;

use mimikry_geometry::{Camera, DistortedPx, Rig, STUDIO_CENTRE_M};
use mimikry_protocol::{Envelope, encode};
use mimikry_recording::{Content, FileHeader, Writer};
use nalgebra::{Point3, Vector3};
use rand::Rng;
use rand::seq::SliceRandom;
use rand_distr::{Distribution, Normal};

use crate::SimError;
use crate::detect::{Detection, apparent_radius_px, rng_for};
use crate::rays::{
    SIM_EPOCH_UNIX_NS, exposed_rays, newest_frame, one_per_camera, timing_metadata,
    trigger_envelope, triggered_rays, write_hellos,
};
use crate::timing::CameraTiming;

/// The wave's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct WandWave {
    /// The markers' offsets along the wand, metres (the first at 0).
    pub offsets_m: Vec<f64>,
    /// Half the volume's extent along x and y around the studio centre, metres.
    pub half_width_m: f64,
    /// Lowest and highest height of the wand's middle, metres.
    pub height_range_m: (f64, f64),
}

impl Default for WandWave {
    fn default() -> Self {
        WandWave {
            offsets_m: vec![0.0, 0.15, 0.5],
            half_width_m: 1.3,
            height_range_m: (0.25, 1.95),
        }
    }
}

/// Period of one hidden stretch and how long it lasts, seconds.
const HIDDEN_EVERY_S: f64 = 9.7;
const HIDDEN_FOR_S: f64 = 0.5;

impl WandWave {
    /// Whether the wand is hidden at `t_s`.
    pub fn hidden_at(&self, t_s: f64) -> bool {
        (t_s + 3.0).rem_euclid(HIDDEN_EVERY_S) < HIDDEN_FOR_S
    }

    /// The markers at `t_s` in the world frame, metres (also while hidden).
    pub fn markers_at(&self, t_s: f64) -> Vec<Point3<f64>> {
        let tau = std::f64::consts::TAU;
        let (low, high) = self.height_range_m;
        let middle = Point3::new(
            STUDIO_CENTRE_M[0] + self.half_width_m * (tau * t_s / 14.1 + 0.4).sin(),
            STUDIO_CENTRE_M[1] + self.half_width_m * (tau * t_s / 18.7 + 1.1).sin(),
            (low + high) / 2.0 + (high - low) / 2.0 * (tau * t_s / 8.9).sin(),
        );
        let yaw = tau * t_s / 11.3 + 0.7 * (tau * t_s / 3.1).sin();
        let pitch = 1.2 * (tau * t_s / 6.7 + 0.3).sin();
        let direction = Vector3::new(
            yaw.cos() * pitch.cos(),
            yaw.sin() * pitch.cos(),
            pitch.sin(),
        );
        let length = self.offsets_m.last().copied().unwrap_or(0.0);
        self.offsets_m
            .iter()
            .map(|s| middle + direction * (s - length / 2.0))
            .collect()
    }
}

impl WandWave {
    /// What each camera of `rig` detects of the wave sampled at `rate_hz`
    /// for `seconds` ([`observe`]): per instant, per camera; nothing while
    /// the wand is hidden.
    pub fn blobs(
        &self,
        rig: &Rig,
        seconds: f64,
        rate_hz: f64,
        noise_px: f64,
        rng: &mut impl Rng,
    ) -> Vec<Vec<Option<Vec<DistortedPx>>>> {
        let frames = (seconds * rate_hz).round().max(0.0) as u64;
        (0..frames)
            .map(|i| {
                let t_s = i as f64 / rate_hz;
                if self.hidden_at(t_s) {
                    vec![None; rig.cameras().len()]
                } else {
                    observe(rig, &self.markers_at(t_s), noise_px, rng)
                }
            })
            .collect()
    }
}

/// The L-frame's marker centres: the corner at the origin, one 1 m along +x,
/// one 0.5 m along +y (what the world frame is defined by), their centres
/// on the floor's plane.
pub fn l_frame_markers() -> [Point3<f64>; 3] {
    [
        Point3::origin(),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, 0.5, 0.0),
    ]
}

/// [`l_frame_markers`] with their centres `height_m` above the floor (a
/// real frame's: a marker's radius plus the frame's thickness).
pub fn l_frame_markers_at(height_m: f64) -> [Point3<f64>; 3] {
    l_frame_markers().map(|p| p + Vector3::z() * height_m)
}

/// Blobs closer than this merge into one in a real detector, pixels.
pub const MERGE_PX: f64 = 6.0;

/// What each camera of `rig` detects of `points`: their distorted pixels
/// with Gaussian noise of `noise_px` per axis, or `None` where a point is
/// behind the camera or off its image, or two points are too close to be
/// told apart ([`MERGE_PX`]).
pub fn observe(
    rig: &Rig,
    points: &[Point3<f64>],
    noise_px: f64,
    rng: &mut impl Rng,
) -> Vec<Option<Vec<DistortedPx>>> {
    rig.cameras()
        .iter()
        .map(|camera| observe_camera(camera, points, noise_px, rng))
        .collect()
}

/// What one camera detects of `points` ([`observe`]).
pub fn observe_camera(
    camera: &Camera,
    points: &[Point3<f64>],
    noise_px: f64,
    rng: &mut impl Rng,
) -> Option<Vec<DistortedPx>> {
    // A sigma that is not a finite, non-negative number means no noise.
    let noise = Normal::new(0.0, noise_px.max(0.0)).ok();
    let jitter = |rng: &mut _| noise.as_ref().map_or(0.0, |n| n.sample(rng));
    let pixels = camera
        .project_world_to_distorted_px(points)
        .into_iter()
        .map(|px| px.filter(|p| camera.intrinsics.contains(*p)))
        .collect::<Option<Vec<_>>>()?;
    for (i, a) in pixels.iter().enumerate() {
        if pixels[i + 1..]
            .iter()
            .any(|b| (a.x - b.x).hypot(a.y - b.y) < MERGE_PX)
        {
            return None;
        }
    }
    Some(
        pixels
            .into_iter()
            .map(|p| DistortedPx {
                x: p.x + jitter(rng),
                y: p.y + jitter(rng),
            })
            .collect(),
    )
}

/// One free-running camera frame of the wave.
#[derive(Debug, Clone, PartialEq)]
pub struct WandFrame {
    /// The camera's index in the rig.
    pub camera: usize,
    /// The camera's frame number.
    pub index: u64,
    /// When its first row started exposing, true seconds.
    pub start_s: f64,
    /// The wand's markers, each where it was at mid-exposure of its own
    /// row (empty: the wand hidden, or not wholly in view).
    pub blobs_px: Vec<DistortedPx>,
}

impl WandWave {
    /// The markers at `t_s`, none while the wand is hidden.
    fn seen_at(&self, t_s: f64) -> Vec<Point3<f64>> {
        if self.hidden_at(t_s) {
            Vec::new()
        } else {
            self.markers_at(t_s)
        }
    }

    /// What free-running cameras (`timings[camera]`, from true time 0 for
    /// `seconds`) detect of the wave: each camera's frames in order, the
    /// markers seen at their rows' instants (a rolling shutter).
    pub fn timed_blobs(
        &self,
        rig: &Rig,
        timings: &[CameraTiming],
        seconds: f64,
        noise_px: f64,
        rng: &mut impl Rng,
    ) -> Vec<WandFrame> {
        let mut out = Vec::new();
        for (c, (camera, timing)) in rig.cameras().iter().zip(timings).enumerate() {
            let mut index = 0;
            loop {
                let start_s = timing.frame_start_s(index);
                if start_s > seconds {
                    break;
                }
                let points = as_exposed(camera, timing, start_s, |t| self.seen_at(t));
                out.push(WandFrame {
                    camera: c,
                    index,
                    start_s,
                    blobs_px: observe_camera(camera, &points, noise_px, rng).unwrap_or_default(),
                });
                index += 1;
            }
        }
        out
    }
}

/// The points `at` gives for each instant, each where it was when its row
/// of the frame starting at `start_s` was exposed (a few fixed-point steps
/// from mid-readout: a row moves by well under a pixel a step); none if
/// `at` gives none at one of those instants.
fn as_exposed(
    camera: &Camera,
    timing: &CameraTiming,
    start_s: f64,
    at: impl Fn(f64) -> Vec<Point3<f64>>,
) -> Vec<Point3<f64>> {
    let height = f64::from(camera.intrinsics.height_px);
    let mut points = at(timing.row_time_s(start_s, height / 2.0, height));
    for _ in 0..3 {
        let rows = camera.project_world_to_distorted_px(&points);
        let mut next = Vec::with_capacity(points.len());
        for (k, px) in rows.iter().enumerate() {
            let row = px.map_or(height / 2.0, |p| p.y);
            match at(timing.row_time_s(start_s, row, height)).get(k) {
                Some(p) => next.push(*p),
                None => return Vec::new(),
            }
        }
        points = next;
    }
    points
}

/// A wand calibration's recording: the L-frame alone, a pause, the wave.
#[derive(Debug, Clone, PartialEq)]
pub struct WandRecording {
    /// The wave.
    pub wave: WandWave,
    /// How long the L-frame lies there before the wave, seconds.
    pub l_frame_s: f64,
    /// The L-frame's marker centres above the floor, metres (0: their
    /// centres on the floor's plane, as the calibration takes by default).
    pub l_frame_height_m: f64,
    /// Nothing in view between (the L-frame taken away), seconds.
    pub pause_s: f64,
    /// How long the wand is waved, seconds.
    pub wave_s: f64,
    /// Frames per second (every camera triggered).
    pub rate_hz: f64,
    /// Gaussian pixel noise per axis, pixels.
    pub noise_px: f64,
    /// Random seed.
    pub seed: u64,
    /// Free-running cameras' timings, one a camera in rig order (`None`:
    /// every camera triggered, exposing every row at the trigger's
    /// instant). Each trigger then takes a camera's newest complete frame
    /// with its exposure, stamped on the spotter's clock.
    pub timings: Option<Vec<CameraTiming>>,
}

impl WandRecording {
    /// What lies in view at true time `t_s` of the take (the L-frame, then
    /// nothing, then the wave).
    fn scene_at(&self, t_s: f64) -> Vec<Point3<f64>> {
        if t_s < self.l_frame_s {
            l_frame_markers_at(self.l_frame_height_m).to_vec()
        } else if t_s < self.l_frame_s + self.pause_s {
            Vec::new()
        } else {
            self.wave.seen_at(t_s - self.l_frame_s - self.pause_s)
        }
    }
}

impl Default for WandRecording {
    fn default() -> Self {
        WandRecording {
            wave: WandWave::default(),
            l_frame_s: 2.0,
            l_frame_height_m: 0.0,
            pause_s: 1.0,
            wave_s: 60.0,
            rate_hz: 60.0,
            noise_px: 0.2,
            seed: 1,
            timings: None,
        }
    }
}

/// Writes `recording` as the rig's spotters would send it (a Hello each,
/// then per frame a Trigger and each camera's Rays, their distorted pixels
/// with noise, in random order); the truth is the rig (in the metadata).
/// Returns the frames written.
pub fn write_wand_recording(
    rig: &Rig,
    recording: &WandRecording,
    out: &Path,
) -> Result<u64, SimError> {
    let output_err = |reason: String| SimError::Output {
        path: out.display().to_string(),
        reason,
    };
    if !(recording.rate_hz.is_finite() && recording.rate_hz > 0.0) {
        return Err(SimError::Input {
            what: "wand recording rate".into(),
            reason: format!("must be positive, got {} Hz", recording.rate_hz),
        });
    }
    let h = recording.l_frame_height_m;
    if !(h.is_finite() && (0.0..=0.5).contains(&h)) {
        return Err(SimError::Input {
            what: "L-frame height".into(),
            reason: format!(
                "its marker centres must be 0 to 500 mm above the floor, got {} mm",
                h * 1000.0
            ),
        });
    }
    let metadata = format!(
        "producer = \"mimikry-sim wand {}\"\nfps = {}\nl_frame_s = {}\nl_frame_height_mm = {}\npause_s = {}\n\
         wave_s = {}\nnoise_px = {}\nseed = {}\nwand_mm = {:?}\n# spotter id n is camera n of the rig, in order\n\
         rig = '''\n{}'''\n",
        env!("CARGO_PKG_VERSION"),
        recording.rate_hz,
        recording.l_frame_s,
        recording.l_frame_height_m * 1000.0,
        recording.pause_s,
        recording.wave_s,
        recording.noise_px,
        recording.seed,
        recording
            .wave
            .offsets_m
            .iter()
            .map(|m| m * 1000.0)
            .collect::<Vec<_>>(),
        rig.to_toml(),
    );
    let metadata = match &recording.timings {
        None => metadata,
        Some(ts) => {
            one_per_camera("camera timings", ts.len(), rig)?;
            format!("{metadata}{}", timing_metadata(ts))
        }
    };
    let mut writer = Writer::create(
        out,
        &FileHeader {
            content: Content::Rays,
            metadata,
        },
    )?;
    write_hellos(&mut writer, rig, recording.seed, out)?;
    let frames = ((recording.l_frame_s + recording.pause_s + recording.wave_s) * recording.rate_hz)
        .round() as u64;
    let l_frame_frames = (recording.l_frame_s * recording.rate_hz).round() as u64;
    let wave_from = ((recording.l_frame_s + recording.pause_s) * recording.rate_hz).round() as u64;
    for k in 0..frames {
        let frame = k + 1;
        let trigger_ns =
            SIM_EPOCH_UNIX_NS + 1_000_000_000 + (k as f64 / recording.rate_hz * 1e9).round() as u64;
        let trigger = trigger_envelope(frame, recording.seed, trigger_ns);
        writer.append(
            trigger_ns,
            &encode(&trigger).map_err(|e| output_err(e.to_string()))?,
        )?;
        let points: Vec<Point3<f64>> = if k < l_frame_frames {
            l_frame_markers_at(recording.l_frame_height_m).to_vec()
        } else if k >= wave_from {
            let t_s = (k - wave_from) as f64 / recording.rate_hz;
            if recording.wave.hidden_at(t_s) {
                Vec::new()
            } else {
                recording.wave.markers_at(t_s)
            }
        } else {
            Vec::new()
        };
        if let Some(timings) = &recording.timings {
            let t_s = k as f64 / recording.rate_hz;
            for (i, (cam, timing)) in rig.cameras().iter().zip(timings).enumerate() {
                let Some(env) = timed_wand_rays(cam, i, timing, recording, t_s, frame)? else {
                    continue;
                };
                writer.append(
                    trigger_ns + 3_200_000,
                    &encode(&env).map_err(|e| output_err(e.to_string()))?,
                )?;
            }
            continue;
        }
        // A camera that cannot see every point sends none (as `observe`).
        let seen = observe(
            rig,
            &points,
            recording.noise_px,
            &mut rng_for(recording.seed, frame, usize::MAX),
        );
        for (i, (cam, seen)) in rig.cameras().iter().zip(seen).enumerate() {
            let id = (i + 1) as u16;
            let mut rng = rng_for(recording.seed, frame, i);
            let mut detections = detections_of(cam, seen.unwrap_or_default(), &points)?;
            detections.shuffle(&mut rng);
            let env = triggered_rays(id, frame, recording.seed, trigger_ns, &detections);
            writer.append(
                trigger_ns + 3_200_000,
                &encode(&env).map_err(|e| output_err(e.to_string()))?,
            )?;
        }
    }
    Ok(frames)
}

/// The detections of the pixels `seen` of `points` (a blob's size from
/// its point's depth), in their order.
fn detections_of(
    cam: &Camera,
    seen: Vec<DistortedPx>,
    points: &[Point3<f64>],
) -> Result<Vec<Detection>, SimError> {
    seen.into_iter()
        .zip(points)
        .map(|(px, p)| {
            Ok(Detection {
                distorted_px: px,
                ray: cam.ray_in_world(px)?,
                marker: None,
                radius_px: apparent_radius_px(cam, cam.camera_from_world_point(p).z),
            })
        })
        .collect()
}

/// The Rays message of free-running camera `cam` (rig camera `i`) for the
/// trigger at true time `t_s` of frame `frame`: its newest complete frame,
/// each point where it was at its row's instant (`None` before its first).
fn timed_wand_rays(
    cam: &Camera,
    i: usize,
    timing: &CameraTiming,
    recording: &WandRecording,
    t_s: f64,
    frame: u64,
) -> Result<Option<Envelope>, SimError> {
    let Some(k) = newest_frame(timing, t_s) else {
        return Ok(None);
    };
    let id = (i + 1) as u16;
    let start_s = timing.frame_start_s(k);
    let points = as_exposed(cam, timing, start_s, |t| recording.scene_at(t));
    // The same camera frame gives the same blobs, whatever trigger takes it.
    let mut rng = rng_for(recording.seed ^ 0x7761_6e64, k + 1, i);
    let seen = observe_camera(cam, &points, recording.noise_px, &mut rng).unwrap_or_default();
    let mut detections = detections_of(cam, seen, &points)?;
    detections.shuffle(&mut rng);
    Ok(Some(exposed_rays(
        cam,
        id,
        timing,
        t_s,
        frame,
        recording.seed,
        k,
        timing.on_camera_clock_s(start_s),
        &detections,
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wave_keeps_the_wand_rigid_inside_the_volume_and_hides_it_now_and_then() {
        let wave = WandWave::default();
        let mut hidden = 0;
        let frames = 60 * 60;
        for i in 0..frames {
            let t = f64::from(i) / 60.0;
            let m = wave.markers_at(t);
            assert!(((m[2] - m[0]).norm() - 0.5).abs() < 1e-12);
            assert!(((m[1] - m[0]).norm() - 0.15).abs() < 1e-12);
            assert!(m.iter().all(|p| p.z > 0.0 && p.z < 2.3), "{m:?} at {t} s");
            hidden += usize::from(wave.hidden_at(t));
        }
        let share = hidden as f64 / f64::from(frames);
        assert!((0.03..0.08).contains(&share), "hidden {share}");
    }

    #[test]
    fn the_l_frame_lies_at_its_height_first_and_a_bad_height_is_refused() {
        let raised = WandRecording {
            l_frame_height_m: 0.025,
            ..Default::default()
        };
        let seen = raised.scene_at(0.5);
        assert_eq!(seen.len(), 3);
        for (p, floor) in seen.iter().zip(l_frame_markers()) {
            assert!((p - floor - Vector3::new(0.0, 0.0, 0.025)).norm() < 1e-12);
        }
        let rig = mimikry_geometry::builtin_rig("ring4").expect("ring4");
        let dir = tempfile::tempdir().expect("a temporary directory");
        for bad in [-0.001, f64::NAN, 0.6] {
            let recording = WandRecording {
                l_frame_height_m: bad,
                ..Default::default()
            };
            let e = write_wand_recording(&rig, &recording, &dir.path().join("never.mrec"))
                .expect_err("refused")
                .to_string();
            assert!(e.contains("L-frame height"), "{e}");
        }
    }
}
