//! Wand samples of free-running cameras: every camera's views brought to
//! one instant.
//!
//! Triggered cameras see the wand at the same instant in the same frame;
//! free-running ones do not (each its own phase, each row of a rolling
//! shutter its own instant), and at 1 m/s a wand moves 8 mm in half a
//! frame at 60 Hz. So each camera's frames are taken with when they were
//! exposed (one clock for every camera: the beholder's, the spotters'
//! offsets removed), the wand identified in each, and every marker's pixel
//! interpolated, between the two consecutive frames of that camera whose
//! row times bracket the instant, to instants spaced by the frame period.
//! Linear interpolation: the wand's own acceleration is what it leaves
//! (a * T^2 / 8: 0.35 mm at 10 m/s^2 and 60 Hz).

use mimikry_geometry::{DistortedPx, Intrinsics};
use nalgebra::Vector2;

use crate::wand::{IdentifyOptions, Rejections, WandSample, WandView, identify};
use crate::{CalibrationError, Wand};

/// One camera frame's blobs with when it was exposed.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedBlobs {
    /// The camera's index in the calibration's camera list.
    pub camera: usize,
    /// The blobs, distorted pixels, any order.
    pub blobs_px: Vec<DistortedPx>,
    /// Mid-exposure of the first row, seconds on the common clock.
    pub first_row_s: f64,
    /// Rolling-shutter readout: the last row starts this long after the
    /// first, seconds (0: a global shutter).
    pub readout_s: f64,
    /// Rows of the frame, pixels.
    pub rows_px: u32,
}

impl TimedBlobs {
    /// When the row of `px` was exposed (mid-exposure), seconds.
    pub fn time_of(&self, px: &DistortedPx) -> f64 {
        let rows = f64::from(self.rows_px.max(1));
        self.first_row_s + (px.y / rows).clamp(0.0, 1.0) * self.readout_s
    }
}

/// One camera's identified view with each marker's instant.
struct Seen {
    pixels: Vec<DistortedPx>,
    times_s: Vec<f64>,
}

/// One camera frame: its first row's instant and the wand, if identified.
type Frame = (f64, Option<Seen>);

/// Wand samples at instants `1 / rate_hz` apart from free-running
/// cameras' `frames` (any order, any camera): each marker of a camera's
/// view at an instant interpolated between that camera's two consecutive
/// frames whose exposures of that marker bracket it (frames at most 1.5
/// periods apart, the wand identified in both); an instant is a sample
/// where two or more cameras have a view. Views are undistorted with
/// `intrinsics[camera]`.
pub fn aligned_samples(
    intrinsics: &[Intrinsics],
    frames: &[TimedBlobs],
    wand: &Wand,
    options: &IdentifyOptions,
    rate_hz: f64,
) -> Result<(Vec<WandSample>, Rejections), CalibrationError> {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(CalibrationError::Input {
            reason: format!("{rate_hz} Hz is not a frame rate"),
        });
    }
    let period_s = 1.0 / rate_hz;
    let mut rejections = Rejections::default();
    // Per camera, its frames in time order (a frame without the wand
    // leaves a gap: no view is interpolated across it).
    let mut cameras: Vec<Vec<Frame>> = (0..intrinsics.len()).map(|_| Vec::new()).collect();
    let mut order: Vec<&TimedBlobs> = frames.iter().collect();
    order.sort_by(|a, b| a.first_row_s.total_cmp(&b.first_row_s));
    let (mut first_s, mut last_s) = (f64::INFINITY, f64::NEG_INFINITY);
    for f in order {
        let Some(k) = intrinsics.get(f.camera) else {
            return Err(CalibrationError::Input {
                reason: format!("a frame of camera {} of {}", f.camera, intrinsics.len()),
            });
        };
        if !f.first_row_s.is_finite() || !f.readout_s.is_finite() {
            return Err(CalibrationError::Input {
                reason: format!("a frame of camera {} exposed at no finite time", f.camera),
            });
        }
        let seen = if f.blobs_px.is_empty() {
            None
        } else {
            match identify(f.camera, k, &f.blobs_px, wand, options) {
                Ok(view) => {
                    let times_s: Vec<f64> = view.pixels.iter().map(|p| f.time_of(p)).collect();
                    first_s = first_s.min(f.first_row_s);
                    last_s = last_s.max(f.first_row_s);
                    Some(Seen {
                        pixels: view.pixels,
                        times_s,
                    })
                }
                Err(r) => {
                    rejections.count(r);
                    None
                }
            }
        };
        cameras[f.camera].push((f.first_row_s, seen));
    }
    let mut samples = Vec::new();
    if first_s > last_s {
        return Ok((samples, rejections));
    }
    // Each camera's last frame that started at or before the instant
    // (instants only go forward).
    let mut cursor = vec![0usize; cameras.len()];
    let count = ((last_s - first_s) / period_s).floor() as usize + 1;
    for i in 0..count {
        let t = first_s + i as f64 * period_s;
        let mut sample = WandSample::default();
        for (c, frames) in cameras.iter().enumerate() {
            while cursor[c] + 1 < frames.len() && frames[cursor[c] + 1].0 <= t {
                cursor[c] += 1;
            }
            if let Some(view) = view_at(c, &intrinsics[c], frames, cursor[c], t, period_s) {
                sample.views.push(view);
            }
        }
        if sample.views.len() >= 2 {
            samples.push(sample);
        } else {
            rejections.too_few_views += 1;
        }
    }
    Ok((samples, rejections))
}

/// Camera `camera`'s view at `t` from its `frames`, frame `at` the last to
/// start at or before `t`: each marker between the two consecutive frames
/// whose exposures of it bracket `t` (`at - 1` and `at`, or `at` and
/// `at + 1`: a marker's row is exposed after its frame's first); `None`
/// where one of them lacks the wand or they lie too far apart.
fn view_at(
    camera: usize,
    intrinsics: &Intrinsics,
    frames: &[Frame],
    at: usize,
    t: f64,
    period_s: f64,
) -> Option<WandView> {
    let markers = frames.get(at)?.1.as_ref().map(|s| s.pixels.len())?;
    let mut pixels = Vec::with_capacity(markers);
    let mut normalized = Vec::with_capacity(markers);
    for k in 0..markers {
        let bracket = [at.checked_sub(1), Some(at)]
            .into_iter()
            .flatten()
            .find_map(|j| {
                let (a, b) = (frames.get(j)?.1.as_ref()?, frames.get(j + 1)?.1.as_ref()?);
                let (ta, tb) = (a.times_s[k], b.times_s[k]);
                (ta <= t && t <= tb && tb - ta <= 1.5 * period_s).then_some((a, b, ta, tb))
            });
        let (a, b, ta, tb) = bracket?;
        let w = if tb > ta { (t - ta) / (tb - ta) } else { 0.0 };
        let px = DistortedPx {
            x: a.pixels[k].x + w * (b.pixels[k].x - a.pixels[k].x),
            y: a.pixels[k].y + w * (b.pixels[k].y - a.pixels[k].y),
        };
        let n = intrinsics.undistort(px).ok()?;
        pixels.push(px);
        normalized.push(Vector2::new(n.x, n.y));
    }
    Some(WandView {
        camera,
        pixels,
        normalized,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lens() -> Intrinsics {
        Intrinsics {
            width_px: 1640,
            height_px: 1232,
            fx: 1330.0,
            fy: 1330.0,
            cx: 820.0,
            cy: 616.0,
            distortion: [0.0; 5],
        }
    }

    /// A wand of pixels sliding right at `speed` px/s, seen by a camera whose
    /// frames start at `phase_s`.
    fn frames(camera: usize, phase_s: f64, speed: f64, readout_s: f64) -> Vec<TimedBlobs> {
        (0..30)
            .map(|j| {
                let first_row_s = phase_s + j as f64 / 60.0;
                // Markers on rows 300, 500, 900 (0, 150 and 500 mm apart
                // along a vertical wand, 0.4 px a mm).
                let blobs_px = [300.0, 360.0, 500.0]
                    .iter()
                    .map(|y: &f64| {
                        let t = first_row_s + y / 1232.0 * readout_s;
                        DistortedPx {
                            x: 400.0 + speed * t,
                            y: *y,
                        }
                    })
                    .collect();
                TimedBlobs {
                    camera,
                    blobs_px,
                    first_row_s,
                    readout_s,
                    rows_px: 1232,
                }
            })
            .collect()
    }

    #[test]
    fn each_camera_is_brought_to_the_instant_by_its_rows_times() {
        let wand = Wand::default_three();
        let mut all = frames(0, 0.003, 600.0, 0.0233);
        all.extend(frames(1, 0.011, 600.0, 0.0));
        let intrinsics = [lens(), lens()];
        let (samples, rejections) =
            aligned_samples(&intrinsics, &all, &wand, &IdentifyOptions::default(), 60.0)
                .expect("samples");
        assert!(
            samples.len() >= 28,
            "{} samples, {rejections:?}",
            samples.len()
        );
        // At each instant both cameras see the wand where it was then:
        // the same x (the wand slides by 10 px a frame).
        for s in &samples {
            let [a, b] = [&s.views[0], &s.views[1]];
            for k in 0..3 {
                assert!(
                    (a.pixels[k].x - b.pixels[k].x).abs() < 1e-9,
                    "{:?} against {:?}",
                    a.pixels,
                    b.pixels
                );
            }
        }
    }

    #[test]
    fn no_view_is_made_across_a_frame_without_the_wand_or_out_of_bad_input() {
        let wand = Wand::default_three();
        let mut all = frames(0, 0.003, 600.0, 0.0);
        // Camera 0 loses the wand in its frame 10.
        all[10].blobs_px.pop();
        all.extend(frames(1, 0.011, 600.0, 0.0));
        let intrinsics = [lens(), lens()];
        let (samples, rejections) =
            aligned_samples(&intrinsics, &all, &wand, &IdentifyOptions::default(), 60.0)
                .expect("samples");
        assert_eq!(rejections.blob_count, 1);
        // The instants between camera 0's frames 9 and 11 have one view.
        assert!(rejections.too_few_views >= 2, "{rejections:?}");
        assert!(
            samples.len() >= 25,
            "{} samples, {rejections:?}",
            samples.len()
        );
        all[0].camera = 5;
        assert!(
            aligned_samples(&intrinsics, &all, &wand, &IdentifyOptions::default(), 60.0).is_err()
        );
        assert!(
            aligned_samples(&intrinsics, &[], &wand, &IdentifyOptions::default(), 0.0).is_err()
        );
    }
}
