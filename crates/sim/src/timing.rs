//! Time in the virtual studio: cameras that run free at their own rate and
//! phase, expose each row at its own instant (rolling shutter), and stamp
//! their frames on their own clock.
//!
//! Frame `k` of a camera starts exposing its first row at
//! `phase_s + k / rate_hz` on the true clock; row `r` of `height` rows
//! starts `r * readout_s / height` later and is exposed for `exposure_s`,
//! so a marker imaged on row `r` is seen, to first order (its smear is
//! symmetric about it), where it was at mid-exposure of that row:
//! `start + r * readout_s / height + exposure_s / 2`. The spotter stamps
//! the frame with the start on its own clock: `true * (1 + drift) +
//! offset`, plus jitter. The ideal triggered camera of the first studio is
//! [`CameraTiming::triggered`]: every camera exposes every row at the
//! trigger's instant.

use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use mimikry_geometry::{Camera, DistortedPx};

use crate::detect::{
    Detection, RayOptions, apparent_radius_px, ghost, observed_px, visible_markers,
};
use crate::occlusion::Body;
use crate::{Motion, SimError};

/// The Raspberry Pi camera v2's (Sony IMX219) rolling-shutter readout in
/// its 1640x1232 2x2-binned mode, seconds. Linux's driver
/// (drivers/media/i2c/imx219.c) runs the sensor at 182.4 Mpixel/s (a 456
/// MHz link, two lanes, 10 bits a pixel) with a line length of 3448 pixels
/// (`IMX219_PPL_DEFAULT`): 18.9 µs a line, and the mode's 1232 lines are
/// read in 23.3 ms, most of the frame at its fastest (1232 lines plus the
/// 32-line minimum blanking: 41.8 fps).
pub const PI_V2_1640X1232_READOUT_S: f64 = 1232.0 * 3448.0 / 182.4e6;

/// How one camera's frames are timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraTiming {
    /// Frames per second of the free-running sensor.
    pub rate_hz: f64,
    /// When frame 0 starts exposing its first row, true seconds.
    pub phase_s: f64,
    /// Exposure of each row, seconds.
    pub exposure_s: f64,
    /// Rolling-shutter readout: the last row starts this long after the
    /// first, seconds (0: global shutter).
    pub readout_s: f64,
    /// The spotter's clock minus the true clock at true time 0, seconds.
    pub clock_offset_s: f64,
    /// The spotter clock's rate error, parts per million.
    pub drift_ppm: f64,
    /// Jitter of the frame's time stamp, seconds (standard deviation).
    pub stamp_jitter_s: f64,
}

impl CameraTiming {
    /// The ideal triggered camera: every row exposed at the frame's instant,
    /// a perfect clock.
    pub fn triggered(rate_hz: f64) -> CameraTiming {
        CameraTiming {
            rate_hz,
            phase_s: 0.0,
            exposure_s: 0.0,
            readout_s: 0.0,
            clock_offset_s: 0.0,
            drift_ppm: 0.0,
            stamp_jitter_s: 0.0,
        }
    }

    /// A Raspberry Pi camera v2 in its 1640x1232 mode at `rate_hz` (at most
    /// 41), free-running from `phase_s`: rolling shutter
    /// ([`PI_V2_1640X1232_READOUT_S`]), 1 ms exposure (bright IR markers).
    pub fn pi_v2(rate_hz: f64, phase_s: f64) -> CameraTiming {
        CameraTiming {
            phase_s,
            exposure_s: 0.001,
            readout_s: PI_V2_1640X1232_READOUT_S,
            ..CameraTiming::triggered(rate_hz)
        }
    }

    /// A global-shutter camera at `rate_hz`, free-running from `phase_s`,
    /// 1 ms exposure.
    pub fn global_shutter(rate_hz: f64, phase_s: f64) -> CameraTiming {
        CameraTiming {
            phase_s,
            exposure_s: 0.001,
            ..CameraTiming::triggered(rate_hz)
        }
    }

    /// When frame `k` starts exposing its first row, true seconds.
    pub fn frame_start_s(&self, k: u64) -> f64 {
        self.phase_s + k as f64 / self.rate_hz
    }

    /// The mid-exposure instant of `row` (of `height` rows) in the frame
    /// that starts at `start_s`.
    pub fn row_time_s(&self, start_s: f64, row: f64, height: f64) -> f64 {
        start_s + row.clamp(0.0, height) / height.max(1.0) * self.readout_s + self.exposure_s / 2.0
    }

    /// The true instant `true_s` on this camera's clock (without jitter).
    pub fn on_camera_clock_s(&self, true_s: f64) -> f64 {
        true_s * (1.0 + self.drift_ppm * 1e-6) + self.clock_offset_s
    }
}

/// The presets by name, as `--timing` takes them.
pub const PRESETS: [&str; 3] = ["triggered", "pi-v2", "global-shutter"];

/// Free-running cameras for a rig of `cameras`: preset `preset` (one of
/// [`PRESETS`]) at `rate_hz`, each with a random phase within a frame
/// period, a random clock offset within +-`max_offset_s` and a random
/// drift within +-`drift_ppm`, from `seed`. `triggered` gives the ideal
/// triggered cameras (no phase, offset or drift).
pub fn free_running(
    preset: &str,
    cameras: usize,
    rate_hz: f64,
    max_offset_s: f64,
    drift_ppm: f64,
    seed: u64,
) -> Result<Vec<CameraTiming>, SimError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(SimError::Input {
            what: "camera rate".into(),
            reason: format!("{rate_hz} Hz is not a frame rate"),
        });
    }
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed ^ 0x7469_6d65);
    let mut spread = |half: f64| {
        if half > 0.0 {
            rand::Rng::random_range(&mut rng, -half..half)
        } else {
            0.0
        }
    };
    (0..cameras)
        .map(|_| {
            let phase_s = (spread(0.5 / rate_hz) + 0.5 / rate_hz).max(0.0);
            let base = match preset {
                "triggered" => return Ok(CameraTiming::triggered(rate_hz)),
                "pi-v2" => CameraTiming::pi_v2(rate_hz, phase_s),
                "global-shutter" => CameraTiming::global_shutter(rate_hz, phase_s),
                other => {
                    return Err(SimError::Input {
                        what: "timing".into(),
                        reason: format!("{other:?} is not one of {}", PRESETS.join(", ")),
                    });
                }
            };
            if base.readout_s + base.exposure_s >= 1.0 / rate_hz {
                return Err(SimError::Input {
                    what: "camera rate".into(),
                    reason: format!(
                        "{preset} reads its rows out in {:.1} ms: at most {:.0} frames a second, not {rate_hz}",
                        base.readout_s * 1e3,
                        (1.0 / (base.readout_s + base.exposure_s)).floor()
                    ),
                });
            }
            Ok(CameraTiming {
                clock_offset_s: spread(max_offset_s),
                drift_ppm: spread(drift_ppm),
                ..base
            })
        })
        .collect()
}

/// Frame `k`'s markers as a rolling shutter images them, for rendering:
/// each marker `camera` sees where it was at its own row's mid-exposure,
/// the others at mid-readout; and the occluding body at mid-readout.
pub fn markers_as_exposed(
    camera: &Camera,
    motion: &Motion,
    timing: &CameraTiming,
    k: u64,
) -> Result<(crate::Markers, Body), SimError> {
    let height = f64::from(camera.intrinsics.height_px);
    let start_s = timing.frame_start_s(k);
    let middle = motion.markers_at_time(timing.row_time_s(start_s, height / 2.0, height));
    let mut markers = middle;
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(k);
    let seen = detect_timed(camera, motion, timing, k, &RayOptions::default(), &mut rng)?;
    for d in &seen.detections {
        if let Some(i) = d.detection.marker {
            markers[i] = motion.markers_at_time(d.seen_s)[i];
        }
    }
    Ok((markers, Body::from_markers(&middle)))
}

/// One detection with the true instant its marker was seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedDetection {
    /// The detection.
    pub detection: Detection,
    /// Mid-exposure of its row, true seconds.
    pub seen_s: f64,
}

/// One free-running camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedFrame {
    /// The camera's frame number.
    pub index: u64,
    /// When its first row started exposing, true seconds.
    pub start_s: f64,
    /// The same instant as the spotter stamps it (its clock, with jitter),
    /// seconds.
    pub stamp_s: f64,
    /// When the last row's exposure ended (the frame is complete), true
    /// seconds.
    pub complete_s: f64,
    /// The markers found and the ghosts (`marker` `None`), in random order.
    pub detections: Vec<TimedDetection>,
}

/// Frame `k` of `camera` timed by `timing`, watching `motion` (its time 0
/// is true time 0): each visible marker where it was at mid-exposure of
/// its own row, with the pixel noise, dropouts and ghosts of `options`.
pub fn detect_timed(
    camera: &Camera,
    motion: &Motion,
    timing: &CameraTiming,
    k: u64,
    options: &RayOptions,
    rng: &mut ChaCha8Rng,
) -> Result<TimedFrame, SimError> {
    let noise = Normal::new(0.0, options.noise_px.max(0.0)).map_err(|e| SimError::Input {
        what: "--noise-px".into(),
        reason: e.to_string(),
    })?;
    let height = f64::from(camera.intrinsics.height_px);
    let start_s = timing.frame_start_s(k);
    // Who hides whom, from the pose in the middle of the readout.
    let middle = motion.markers_at_time(timing.row_time_s(start_s, height / 2.0, height));
    let body = Body::from_markers(&middle);
    let mut detections = Vec::new();
    for (i, first_px, _) in visible_markers(camera, &middle, &body) {
        // The row a marker is seen on depends on when it is seen: a few
        // fixed-point steps (a row moves by well under a pixel per step).
        let mut px: DistortedPx = first_px;
        let mut seen_s = timing.row_time_s(start_s, px.y, height);
        for _ in 0..3 {
            let Some(p) = camera.project_point(&motion.markers_at_time(seen_s)[i]) else {
                break;
            };
            px = p;
            seen_s = timing.row_time_s(start_s, px.y, height);
        }
        let Some(noisy) = observed_px(camera, px, options, &noise, rng) else {
            continue;
        };
        let depth = camera
            .camera_from_world_point(&motion.markers_at_time(seen_s)[i])
            .z;
        detections.push(TimedDetection {
            detection: Detection {
                distorted_px: noisy,
                ray: camera.ray_in_world(noisy)?,
                marker: Some(i),
                radius_px: apparent_radius_px(camera, depth),
            },
            seen_s,
        });
    }
    // Ghosts (`options.ghosts`), each seen at its row's time.
    for _ in 0..options.ghosts {
        let detection = ghost(camera, rng)?;
        let seen_s = timing.row_time_s(start_s, detection.distorted_px.y, height);
        detections.push(TimedDetection { detection, seen_s });
    }
    rand::seq::SliceRandom::shuffle(detections.as_mut_slice(), rng);
    let jitter = Normal::new(0.0, timing.stamp_jitter_s.max(0.0))
        .map_err(|e| SimError::Input {
            what: "stamp jitter".into(),
            reason: e.to_string(),
        })?
        .sample(rng);
    Ok(TimedFrame {
        index: k,
        start_s,
        stamp_s: timing.on_camera_clock_s(start_s) + jitter,
        complete_s: start_s + timing.readout_s + timing.exposure_s,
        detections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::rng_for;
    use crate::{Joint, MotionOptions};
    use mimikry_geometry::Rig;

    #[test]
    fn the_pi_v2_readout_is_most_of_its_frame() {
        let r = PI_V2_1640X1232_READOUT_S;
        assert!((r - 0.02329).abs() < 1e-4, "{r}");
        assert!(r < 1.0 / 41.0);
    }

    #[test]
    fn a_triggered_camera_sees_every_marker_at_the_frame_instant() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let motion = Motion::load("builtin:wave", None, MotionOptions::default()).unwrap();
        let timing = CameraTiming::triggered(60.0);
        let f = detect_timed(
            &rig.cameras()[0],
            &motion,
            &timing,
            90,
            &RayOptions::default(),
            &mut rng_for(1, 90, 0),
        )
        .unwrap();
        assert!(f.detections.len() >= 10);
        assert!(f.detections.iter().all(|d| d.seen_s == 1.5));
        assert_eq!((f.start_s, f.stamp_s, f.complete_s), (1.5, 1.5, 1.5));
    }

    #[test]
    fn a_free_running_camera_sees_the_ghosts_asked_for_at_their_rows_times() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let camera = &rig.cameras()[0];
        let motion = Motion::load("builtin:wave", None, MotionOptions::default()).unwrap();
        let timing = CameraTiming::pi_v2(40.0, 0.004);
        let frame = |ghosts| {
            let options = RayOptions {
                ghosts,
                ..RayOptions::default()
            };
            detect_timed(
                camera,
                &motion,
                &timing,
                100,
                &options,
                &mut rng_for(1, 100, 0),
            )
            .unwrap()
        };
        let clean = frame(0);
        let haunted = frame(3);
        let ghosts: Vec<_> = haunted
            .detections
            .iter()
            .filter(|d| d.detection.marker.is_none())
            .collect();
        assert_eq!(ghosts.len(), 3);
        assert!(
            clean
                .detections
                .iter()
                .all(|d| d.detection.marker.is_some())
        );
        assert_eq!(haunted.detections.len(), clean.detections.len() + 3);
        let height = f64::from(camera.intrinsics.height_px);
        for g in ghosts {
            let row_s = timing.row_time_s(haunted.start_s, g.detection.distorted_px.y, height);
            assert_eq!(g.seen_s, row_s);
            assert!(camera.intrinsics.contains(g.detection.distorted_px));
        }
    }

    #[test]
    fn a_rolling_shutter_sees_each_marker_at_its_row_time() {
        let rig = Rig::load("builtin:ring6").unwrap();
        let camera = &rig.cameras()[0];
        let motion = Motion::load("builtin:wave", None, MotionOptions::default()).unwrap();
        let timing = CameraTiming {
            clock_offset_s: 0.02,
            drift_ppm: 50.0,
            ..CameraTiming::pi_v2(40.0, 0.004)
        };
        let f = detect_timed(
            camera,
            &motion,
            &timing,
            100,
            &RayOptions::default(),
            &mut rng_for(1, 100, 0),
        )
        .unwrap();
        let height = f64::from(camera.intrinsics.height_px);
        assert_eq!(f.start_s, 0.004 + 2.5);
        assert!((f.stamp_s - (2.504 * (1.0 + 50e-6) + 0.02)).abs() < 1e-12);
        assert!(f.detections.len() >= 10);
        for d in &f.detections {
            let px = d.detection.distorted_px;
            let expected = f.start_s + px.y / height * timing.readout_s + 0.0005;
            assert!(
                (d.seen_s - expected).abs() < 1e-6,
                "{} {expected}",
                d.seen_s
            );
            // The pixel is where the marker was at that instant.
            let i = d.detection.marker.unwrap();
            let truth = camera
                .project_point(&motion.markers_at_time(d.seen_s)[i])
                .unwrap();
            assert!((truth.x - px.x).hypot(truth.y - px.y) < 1e-3);
        }
        // The head (top of the picture) is seen before the feet.
        let seen = |j| {
            f.detections
                .iter()
                .find(|d| d.detection.marker == Some(j))
                .map(|d| d.seen_s)
        };
        if let (Some(head), Some(foot)) = (seen(Joint::Head.index()), seen(Joint::LeftFoot.index()))
        {
            assert!(head < foot, "{head} {foot}");
        }
    }
}
