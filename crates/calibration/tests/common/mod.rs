//! What the calibration's tests share: the virtual studio's wave and
//! L-frame seen through a rig, the inputs, the errors against the truth,
//! the report printed and held against the noise floor.

#![allow(dead_code, reason = "each test binary uses its own part")]

use mimikry_calibration::recorded;
use mimikry_calibration::report::triangulation_figures;
use mimikry_calibration::world::LFrameView;
use mimikry_calibration::{
    CameraInput, IdentifyOptions, Report, Wand, WandSample, samples_from_blobs,
};
use mimikry_geometry::{DistortedPx, Intrinsics, Rig};
use mimikry_sim::wand::{WandWave, l_frame_markers, l_frame_markers_at, observe};
use nalgebra::Isometry3;
use rand_chacha::ChaCha8Rng;

pub const NOISE_PX: f64 = 0.2;

pub fn wave_samples(
    rig: &Rig,
    seconds: f64,
    rate_hz: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<WandSample> {
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    wave_samples_believed(rig, &intrinsics, seconds, rate_hz, rng)
}

/// A wave seen through `rig`'s lenses, undistorted with `believed` ones.
pub fn wave_samples_believed(
    rig: &Rig,
    believed: &[Intrinsics],
    seconds: f64,
    rate_hz: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<WandSample> {
    let blobs = WandWave::default().blobs(rig, seconds, rate_hz, NOISE_PX, rng);
    let (samples, rejections) = samples_from_blobs(
        believed,
        blobs,
        &Wand::default_three(),
        &IdentifyOptions::default(),
    );
    println!("{} samples; rejected {rejections:?}", samples.len());
    samples
}

/// Each camera's view of the L-frame, its blobs averaged over `frames` frames.
pub fn l_frame_views(rig: &Rig, frames: usize, rng: &mut ChaCha8Rng) -> Vec<LFrameView> {
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    l_frame_views_believed(rig, &intrinsics, frames, rng)
}

/// The L-frame seen through `rig`'s lenses, undistorted with `believed` ones.
pub fn l_frame_views_believed(
    rig: &Rig,
    believed: &[Intrinsics],
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<LFrameView> {
    l_frame_views_of(rig, believed, &l_frame_markers(), frames, rng)
}

/// [`l_frame_views`] of an L-frame whose marker centres sit `height_m`
/// above the floor.
pub fn l_frame_views_at(
    rig: &Rig,
    height_m: f64,
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<LFrameView> {
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    l_frame_views_of(rig, &intrinsics, &l_frame_markers_at(height_m), frames, rng)
}

/// `markers` seen through `rig`'s lenses, their blobs averaged over
/// `frames` frames, undistorted with `believed` ones.
fn l_frame_views_of(
    rig: &Rig,
    believed: &[Intrinsics],
    markers: &[nalgebra::Point3<f64>],
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<LFrameView> {
    let mut sums: Vec<Option<Vec<DistortedPx>>> = vec![None; rig.cameras().len()];
    for _ in 0..frames {
        for (sum, seen) in sums.iter_mut().zip(observe(rig, markers, NOISE_PX, rng)) {
            let Some(seen) = seen else { continue };
            let total = sum.get_or_insert_with(|| vec![DistortedPx { x: 0.0, y: 0.0 }; seen.len()]);
            for (t, p) in total.iter_mut().zip(&seen) {
                t.x += p.x / frames as f64;
                t.y += p.y / frames as f64;
            }
        }
    }
    recorded::l_frame_views(believed, &sums)
}

pub fn inputs(rig: &Rig) -> Vec<CameraInput> {
    rig.cameras()
        .iter()
        .map(|c| CameraInput::new(c.name.clone(), c.intrinsics))
        .collect()
}

/// The worst camera centre error (mm) and orientation error (deg).
pub fn errors(rig: &Rig, world_from_camera: &[Isometry3<f64>]) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for (camera, found) in rig.cameras().iter().zip(world_from_camera) {
        let truth = camera.world_from_camera();
        let centre_mm = 1000.0 * (found.translation.vector - truth.translation.vector).norm();
        let angle_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
        println!(
            "{}: centre {centre_mm:.3} mm, orientation {angle_deg:.5} deg",
            camera.name
        );
        worst = (worst.0.max(centre_mm), worst.1.max(angle_deg));
    }
    worst
}

pub fn print_report(report: &Report) {
    println!(
        "grade {:?}: mean ray error {:.3} mm, wand length {:.3} mm RMS (mean {:.4}), reprojection {:.3} px RMS, {} of {} samples, {} iterations in {} rounds, L-frame arms {:?} mm",
        report.grade,
        report.mean_ray_error_mm,
        report.wand_length_rms_mm,
        report.wand_length_mean_error_mm,
        report.reprojection_rms_px,
        report.samples_used,
        report.samples,
        report.iterations,
        report.rounds,
        report.l_frame_arms_mm
    );
    for c in &report.cameras {
        println!(
            "  {}: {} samples, {} dropped, coverage {:.2}, {:.3} px RMS",
            c.name, c.samples_used, c.views_dropped, c.coverage, c.reprojection_rms_px
        );
    }
}

/// The report's wand and ray figures against the noise floor: the same
/// figures from the true poses. Asserts the calibration adds at most 3 % to
/// either and its scale error is below 0.05 mm.
pub fn assert_at_the_noise_floor(rig: &Rig, samples: &[WandSample], report: &Report) {
    let truth: Vec<Isometry3<f64>> = rig
        .cameras()
        .iter()
        .map(|c| c.world_from_camera().inverse())
        .collect();
    let floor = triangulation_figures(&truth, samples, None, &Wand::default_three());
    println!(
        "true poses: mean ray error {:.3} mm, wand length {:.3} mm RMS, mean {:.4} mm",
        floor.mean_ray_error_mm, floor.wand_length_rms_mm, floor.wand_length_mean_error_mm
    );
    assert!(
        report.wand_length_rms_mm <= 1.03 * floor.wand_length_rms_mm,
        "wand length {:.3} mm RMS, the true poses {:.3}",
        report.wand_length_rms_mm,
        floor.wand_length_rms_mm
    );
    assert!(
        report.mean_ray_error_mm <= 1.03 * floor.mean_ray_error_mm,
        "mean ray error {:.3} mm, the true poses {:.3}",
        report.mean_ray_error_mm,
        floor.mean_ray_error_mm
    );
    assert!(
        report.wand_length_mean_error_mm.abs() <= 0.05,
        "the wand comes out {:.4} mm long on average",
        report.wand_length_mean_error_mm
    );
}
