//! The stage between frame assembly and processing: each assembled frame's
//! rays brought to one output instant on the beholder's clock.
//!
//! The beholder triggers at its own rate; a free-running camera answers a
//! trigger with its newest frame, exposed up to a frame period (plus its
//! readout) before. Each spotter's frame comes with its [`Exposure`] on the
//! spotter's clock; its clock offset (from [`crate::clock::Clocks`]) brings
//! it to the beholder's, and the [`Aligner`] brings every ray to the
//! output instant by its row's own time. A spotter whose camera does not
//! say when it exposed (old recordings, `file:` and the triggered virtual
//! cameras) counts as exposed at the trigger's instant, as before.
//!
//! The output instant, per [`AlignMode`]:
//! - `accurate`: late enough that every camera has a frame after it, so
//!   each ray is interpolated between two frames: the trigger minus the
//!   largest lag of a camera's newest first row behind the trigger,
//!   followed at once when it grows and let down by
//!   [`DELAY_DECAY_S`] a frame when it shrinks (a camera's lag is a
//!   sawtooth between its completion latency and that plus its frame
//!   period; the instants stay evenly spaced). With triggered cameras the
//!   lag is nil and the instant is the trigger's.
//! - `low-latency`: the freshest camera's newest first row (its lag behind
//!   the trigger, smoothed the same way): no waiting for the other
//!   cameras, whose rays are extrapolated from their last two frames to it.
//!   Extrapolating every camera to the trigger itself was measured first,
//!   on the replay test's scenes: 0.9 to 4.2 mm RMS, the Pi v2's kick and
//!   CMU take 13.9 and 14.4 mm; this way 0.5 to 1.6 mm (on the CMU take
//!   with 60 Hz global-shutter cameras 18.9 mm either way: a mislabel).
//! - `off`: the rays as they came, at the trigger's instant (the first
//!   studio's assumption that every camera saw the trigger's instant).

use std::collections::BTreeMap;

use nalgebra::Point3;

use crate::RayObs;
use crate::assembly::AssembledFrame;
use crate::temporal::{AlignConfig, Aligner, TimedRays};
pub use mimikry_protocol::AlignMode;
use mimikry_protocol::Exposure;

/// How fast the accurate mode's delay comes down, seconds a frame (3 ms a
/// second at 60 Hz: slow against the instants' spacing, so they stay
/// evenly spaced).
pub const DELAY_DECAY_S: f64 = 0.00005;

/// The longest the accurate mode waits behind the trigger, seconds.
pub const MAX_DELAY_S: f64 = 0.25;

/// A camera whose newest frame is older than this behind the trigger does
/// not hold the accurate mode's instant back, seconds.
const STALE_S: f64 = 0.5;

/// One frame's rays at its output instant.
#[derive(Debug, Clone, PartialEq)]
pub struct AlignedFrame {
    /// The rays, brought to `instant_unix_ns`.
    pub rays: Vec<RayObs>,
    /// The instant they describe, beholder clock, nanoseconds since the
    /// Unix epoch.
    pub instant_unix_ns: u64,
}

/// The alignment stage's state.
#[derive(Debug, Clone)]
pub struct Alignment {
    mode: AlignMode,
    aligner: Aligner,
    origin_ns: Option<u64>,
    delay_s: f64,
    frame_ages_s: BTreeMap<u16, f64>,
    /// Each spotter's last frame as stamped (its own clock): a frame given
    /// again is known by its stamp, not by its start on the beholder's
    /// clock, which moves with every new offset estimate.
    last_stamp_ns: BTreeMap<u16, u64>,
}

impl Alignment {
    /// A stage in `mode`.
    pub fn new(mode: AlignMode, config: AlignConfig) -> Alignment {
        Alignment {
            mode,
            aligner: Aligner::new(config),
            origin_ns: None,
            delay_s: 0.0,
            frame_ages_s: BTreeMap::new(),
            last_stamp_ns: BTreeMap::new(),
        }
    }

    /// The mode.
    pub fn mode(&self) -> AlignMode {
        self.mode
    }

    /// Changes the mode (takes effect with the next frame).
    pub fn set_mode(&mut self, mode: AlignMode) {
        self.mode = mode;
        self.delay_s = 0.0;
    }

    /// How far the output instant is behind the trigger now, seconds.
    pub fn delay_s(&self) -> f64 {
        self.delay_s
    }

    /// How long before the last trigger each timed camera's newest frame
    /// was seen (its first row's mid-exposure), seconds.
    pub fn frame_ages_s(&self) -> &BTreeMap<u16, f64> {
        &self.frame_ages_s
    }

    /// A spotter went offline.
    pub fn forget(&mut self, spotter_id: u16) {
        self.aligner.forget(spotter_id);
        self.frame_ages_s.remove(&spotter_id);
        self.last_stamp_ns.remove(&spotter_id);
    }

    /// `frame`'s rays at its output instant. `trigger_unix_ns` is its
    /// trigger on the beholder's clock; `offset_ns` each spotter's clock
    /// minus the beholder's (`None`: not known yet, taken as 0).
    pub fn align(
        &mut self,
        frame: &AssembledFrame,
        trigger_unix_ns: u64,
        offset_ns: impl Fn(u16) -> Option<i64>,
    ) -> AlignedFrame {
        if self.mode == AlignMode::Off || frame.exposures.is_empty() {
            return AlignedFrame {
                rays: frame.rays.clone(),
                instant_unix_ns: trigger_unix_ns,
            };
        }
        let origin = *self.origin_ns.get_or_insert(trigger_unix_ns);
        let seconds = |ns: i128| (ns - i128::from(origin)) as f64 * 1e-9;
        let trigger_s = seconds(i128::from(trigger_unix_ns));
        let mut by_spotter: BTreeMap<u16, Vec<&RayObs>> = BTreeMap::new();
        for r in &frame.rays {
            by_spotter.entry(r.spotter_id).or_default().push(r);
        }
        for &id in &frame.reported {
            let rays = by_spotter.remove(&id).unwrap_or_default();
            let origin_m = rays.first().map_or_else(Point3::origin, |r| r.origin_m);
            let timed = match frame.exposures.get(&id) {
                Some(e) => {
                    let stamp = e.exposure.start_unix_ns;
                    if self.last_stamp_ns.insert(id, stamp) == Some(stamp) {
                        continue;
                    }
                    let start = i128::from(e.exposure.start_unix_ns)
                        - i128::from(offset_ns(id).unwrap_or(0));
                    timed_rays(id, seconds(start), &e.exposure, origin_m, &rays, &e.rows_px)
                }
                None => TimedRays {
                    spotter_id: id,
                    start_s: trigger_s,
                    exposure_s: 0.0,
                    readout_s: 0.0,
                    height_px: 1,
                    origin_m,
                    rays: rays.iter().map(|r| (r.direction, 0.0)).collect(),
                },
            };
            // An older frame is refused: nothing new.
            self.aligner.push(timed);
        }
        self.frame_ages_s = self
            .aligner
            .newest_first_rows()
            .filter(|(id, _)| frame.exposures.contains_key(id))
            .map(|(id, t)| (id, trigger_s - t))
            .collect();
        let instant_s = match self.mode {
            AlignMode::Off => {
                self.delay_s = 0.0;
                trigger_s
            }
            AlignMode::LowLatency | AlignMode::Accurate => {
                // Only the cameras in this frame: a spotter that did not
                // deliver in time (its newest frame ever older) must not
                // hold everyone's instant back.
                let lags = self
                    .aligner
                    .newest_first_rows()
                    .filter(|(id, _)| frame.reported.contains(id))
                    .map(|(_, t)| trigger_s - t)
                    .filter(|lag| *lag <= STALE_S);
                let lag = if self.mode == AlignMode::Accurate {
                    lags.fold(0.0, f64::max)
                } else {
                    lags.fold(f64::INFINITY, f64::min).min(MAX_DELAY_S)
                };
                self.delay_s = lag
                    .max(self.delay_s - DELAY_DECAY_S)
                    .clamp(0.0, MAX_DELAY_S);
                trigger_s - self.delay_s
            }
        };
        let instant_ns = i128::from(origin) + (instant_s * 1e9).round() as i128;
        AlignedFrame {
            rays: self.aligner.rays_at(instant_s),
            instant_unix_ns: u64::try_from(instant_ns.max(0)).unwrap_or(0),
        }
    }
}

fn timed_rays(
    spotter_id: u16,
    start_s: f64,
    e: &Exposure,
    origin_m: Point3<f64>,
    rays: &[&RayObs],
    rows_px: &[f64],
) -> TimedRays {
    TimedRays {
        spotter_id,
        start_s,
        exposure_s: f64::from(e.exposure_ns) * 1e-9,
        readout_s: f64::from(e.readout_ns) * 1e-9,
        height_px: e.rows_px.max(1),
        origin_m,
        rays: rays
            .iter()
            .zip(rows_px)
            .map(|(r, row)| (r.direction, *row))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assembly::FrameExposure;
    use nalgebra::{Unit, Vector3};
    use std::collections::BTreeSet;

    const ORIGIN_NS: u64 = 1_700_000_000_000_000_000;

    /// A camera at the origin looking along +z at one blob moving in x at
    /// 0.5 (image-plane units) a second, seen on row `row` of 1000; frame
    /// `k` of the camera starts at `phase_s + k / rate_hz`, 16 ms readout,
    /// stamped on a clock `offset_s` ahead.
    fn camera_frame(
        id: u16,
        k: u64,
        rate_hz: f64,
        phase_s: f64,
        offset_s: f64,
        row: f64,
    ) -> (RayObs, FrameExposure) {
        let start_s = phase_s + k as f64 / rate_hz;
        let seen_s = start_s + row / 1000.0 * 0.016 + 0.0005;
        let ray = RayObs {
            spotter_id: id,
            origin_m: Point3::origin(),
            direction: Unit::new_normalize(Vector3::new(0.5 * seen_s, 0.0, 1.0)),
        };
        let exposure = Exposure {
            start_unix_ns: ORIGIN_NS + ((start_s + offset_s) * 1e9).round() as u64,
            exposure_ns: 1_000_000,
            readout_ns: 16_000_000,
            rows_px: 1000,
            camera_frame: k,
        };
        (
            ray,
            FrameExposure {
                exposure,
                rows_px: vec![row],
            },
        )
    }

    /// Three spotters at 60 Hz with their own phases and clock offsets,
    /// triggered at 60 Hz: each trigger gets every camera's newest frame
    /// complete 5 ms before it.
    fn run(mode: AlignMode) -> Vec<(f64, Vec<f64>)> {
        let cams = [(1u16, 0.003, 0.020), (2, 0.009, -0.015), (3, 0.014, 0.0)];
        let mut stage = Alignment::new(mode, AlignConfig::default());
        let mut out = Vec::new();
        for n in 10..60u64 {
            let trigger_s = n as f64 / 60.0;
            let mut frame = AssembledFrame {
                frame: n,
                rays: Vec::new(),
                reported: BTreeSet::new(),
                complete: true,
                exposures: BTreeMap::new(),
            };
            for &(id, phase, offset) in &cams {
                // Newest frame whose last row was done 5 ms before.
                let k = ((trigger_s - 0.005 - 0.017 - phase) * 60.0).floor() as u64;
                let (ray, e) = camera_frame(id, k, 60.0, phase, offset, 500.0);
                frame.rays.push(ray);
                frame.reported.insert(id);
                frame.exposures.insert(id, e);
            }
            let trigger_ns = ORIGIN_NS + (trigger_s * 1e9).round() as u64;
            let offsets = |id: u16| cams.iter().find(|c| c.0 == id).map(|c| (c.2 * 1e9) as i64);
            let a = stage.align(&frame, trigger_ns, offsets);
            let instant_s = (a.instant_unix_ns - ORIGIN_NS) as f64 * 1e-9;
            let xs = a
                .rays
                .iter()
                .map(|r| r.direction.x / r.direction.z)
                .collect();
            out.push((instant_s, xs));
        }
        out
    }

    #[test]
    fn accurate_mode_brings_every_camera_to_one_instant_behind_the_trigger() {
        let frames = run(AlignMode::Accurate);
        // After the first frames, every camera's ray is where the blob was
        // at the instant, and the instants are evenly spaced.
        for w in frames[5..].windows(2) {
            let dt = w[1].0 - w[0].0;
            assert!((dt - 1.0 / 60.0).abs() < 1e-4, "{dt}");
        }
        for (t, xs) in &frames[5..] {
            assert_eq!(xs.len(), 3, "{t}");
            for x in xs {
                assert!((x - 0.5 * t).abs() < 1e-5, "{t}: {x} {}", 0.5 * t);
            }
        }
        // Behind the trigger by less than a frame period plus readout.
        let (t, _) = frames[30];
        let trigger_s = 40.0 / 60.0;
        assert!(trigger_s - t > 0.02 && trigger_s - t < 0.045, "{t}");
    }

    #[test]
    fn a_frame_given_again_is_not_taken_for_a_new_one_when_the_offset_moves() {
        // One camera at 40 Hz, triggers at 60 Hz: every third trigger gets
        // the frame the one before got, and the offset estimate moves by a
        // microsecond between them.
        let mut stage = Alignment::new(AlignMode::Accurate, AlignConfig::default());
        for n in 10..40u64 {
            let trigger_s = n as f64 / 60.0;
            let k = ((trigger_s - 0.02) * 40.0).floor() as u64;
            let (ray, e) = camera_frame(1, k, 40.0, 0.0, 0.0, 500.0);
            let frame = AssembledFrame {
                frame: n,
                rays: vec![ray],
                reported: BTreeSet::from([1]),
                complete: true,
                exposures: BTreeMap::from([(1, e)]),
            };
            let wobble_ns = if n % 2 == 0 { 1000 } else { -1000 };
            let a = stage.align(&frame, ORIGIN_NS + (trigger_s * 1e9).round() as u64, |_| {
                Some(wobble_ns)
            });
            if n >= 15 {
                let t = (a.instant_unix_ns - ORIGIN_NS) as f64 * 1e-9;
                assert_eq!(a.rays.len(), 1, "trigger {n}");
                let x = a.rays[0].direction.x / a.rays[0].direction.z;
                assert!((x - 0.5 * t).abs() < 1e-5, "{n}: {x} {}", 0.5 * t);
            }
        }
    }

    #[test]
    fn low_latency_mode_takes_the_freshest_cameras_instant() {
        let frames = run(AlignMode::LowLatency);
        let accurate = run(AlignMode::Accurate);
        for (n, ((t, xs), (t_accurate, _))) in frames.iter().zip(&accurate).enumerate().skip(3) {
            // Behind the trigger by the freshest camera's lag (its readout,
            // exposure and 5 ms), ahead of the accurate mode's instant.
            let behind_s = (n as f64 + 10.0) / 60.0 - t;
            assert!(
                (0.0225..0.0225 + 1.0 / 60.0).contains(&behind_s),
                "{behind_s}"
            );
            assert!(t > t_accurate, "{t} {t_accurate}");
            assert_eq!(xs.len(), 3);
            for x in xs {
                // The blob moves steadily in the camera's image plane; the
                // line is extrapolated in the plane facing the newest ray,
                // whose perspective bends it by a few 1e-4 of the angle
                // off the axis (1e-4 rad at 0.4 rad: 0.25 mm at 2.5 m).
                assert!((x - 0.5 * t).abs() < 4e-4 * x.abs().max(0.1), "{t}: {x}");
            }
        }
    }

    #[test]
    fn off_and_untimed_frames_pass_the_rays_through() {
        let frames = run(AlignMode::Off);
        for (n, (t, xs)) in frames.iter().enumerate() {
            assert!((t - (n as f64 + 10.0) / 60.0).abs() < 1e-6);
            // As they came: each camera's at its own instant.
            assert_eq!(xs.len(), 3);
            assert!(xs.iter().any(|x| (x - 0.5 * t).abs() > 1e-3));
        }
        let mut stage = Alignment::new(AlignMode::Accurate, AlignConfig::default());
        let (ray, _) = camera_frame(1, 3, 60.0, 0.0, 0.0, 10.0);
        let frame = AssembledFrame {
            frame: 1,
            rays: vec![ray],
            reported: BTreeSet::from([1]),
            complete: true,
            exposures: BTreeMap::new(),
        };
        let a = stage.align(&frame, ORIGIN_NS, |_| None);
        assert_eq!((a.rays, a.instant_unix_ns), (frame.rays, ORIGIN_NS));
    }
}
