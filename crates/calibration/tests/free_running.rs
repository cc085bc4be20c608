//! Wand calibration with free-running cameras: each camera of ring6 at its
//! own phase (and the Pi v2's rolling shutter), the wave's samples taken
//! as the frames came (grouped by frame number, as if triggered) against
//! brought to common instants by their rows' exposure times
//! (`aligned_samples`).

mod common;

use common::{NOISE_PX, errors, inputs, l_frame_views, print_report};
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{
    IdentifyOptions, SolveOptions, TimedBlobs, Wand, WandSample, WorldFrame, aligned_samples,
    samples_from_blobs, solve,
};
use mimikry_geometry::{DistortedPx, Rig, builtin_rig};
use mimikry_sim::timing::{CameraTiming, free_running};
use mimikry_sim::wand::{WandFrame, WandWave};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The frames grouped by each camera's frame number, as a triggered rig's.
fn by_frame_number(rig: &Rig, frames: &[WandFrame]) -> Vec<WandSample> {
    let count = frames.iter().map(|f| f.index + 1).max().unwrap_or(0) as usize;
    let mut instants: Vec<Vec<Option<Vec<DistortedPx>>>> =
        vec![vec![None; rig.cameras().len()]; count];
    for f in frames {
        instants[f.index as usize][f.camera] = Some(f.blobs_px.clone());
    }
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    samples_from_blobs(
        &intrinsics,
        instants,
        &Wand::default_three(),
        &IdentifyOptions::default(),
    )
    .0
}

/// The frames brought to common instants by their rows' times.
fn aligned(rig: &Rig, timings: &[CameraTiming], frames: &[WandFrame]) -> Vec<WandSample> {
    let timed: Vec<TimedBlobs> = frames
        .iter()
        .map(|f| {
            let timing = &timings[f.camera];
            TimedBlobs {
                camera: f.camera,
                blobs_px: f.blobs_px.clone(),
                first_row_s: f.start_s + timing.exposure_s / 2.0,
                readout_s: timing.readout_s,
                rows_px: rig.cameras()[f.camera].intrinsics.height_px,
            }
        })
        .collect();
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    let (samples, rejections) = aligned_samples(
        &intrinsics,
        &timed,
        &Wand::default_three(),
        &IdentifyOptions::default(),
        timings[0].rate_hz,
    )
    .expect("aligned samples");
    println!("aligned: {} samples, {rejections:?}", samples.len());
    samples
}

/// Solves ring6 from `samples` (lenses held: the true ones) and returns
/// the worst pose error (mm, degrees).
fn calibrate(rig: &Rig, samples: &[WandSample], rng: &mut ChaCha8Rng) -> (f64, f64) {
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame_views(rig, 120, rng),
    };
    let mut options = SolveOptions::default();
    options.bundle.refine_lens = None;
    let calibration = solve(
        &inputs(rig),
        samples,
        &Wand::default_three(),
        &world,
        &options,
    )
    .expect("calibrated");
    print_report(&calibration.report);
    errors(rig, &calibration.world_from_camera)
}

#[test]
fn free_running_cameras_calibrate_as_triggered_ones_once_their_views_share_an_instant() {
    let rig = builtin_rig("ring6").expect("ring6");
    // The Pi v2 at 40 Hz (its 1640x1232 mode's most) with its rolling
    // shutter, and global-shutter cameras at 60 Hz; each camera its own
    // phase within a frame period.
    for (preset, rate_hz, seed) in [("pi-v2", 40.0, 5), ("global-shutter", 60.0, 6)] {
        let timings =
            free_running(preset, rig.cameras().len(), rate_hz, 0.0, 0.0, seed).expect("timings");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let frames = WandWave::default().timed_blobs(&rig, &timings, 60.0, NOISE_PX, &mut rng);
        let naive = by_frame_number(&rig, &frames);
        let timed = aligned(&rig, &timings, &frames);
        println!("{preset} at {rate_hz} Hz, grouped by frame number:");
        let (naive_mm, naive_deg) = calibrate(&rig, &naive, &mut rng);
        println!("{preset} at {rate_hz} Hz, aligned:");
        let (mm, deg) = calibrate(&rig, &timed, &mut rng);
        println!(
            "{preset} at {rate_hz} Hz: by frame number {naive_mm:.3} mm, {naive_deg:.4} deg; \
             aligned {mm:.3} mm, {deg:.4} deg"
        );
        assert!(
            mm <= 1.0 && deg <= 0.01,
            "{preset}: aligned {mm:.3} mm, {deg:.4} deg"
        );
        // Measured: Pi v2 9.75 mm, 0.141 deg by frame number, 0.42 mm,
        // 0.0053 deg aligned; global shutter 1.08 mm, 0.019 deg and 0.19 mm,
        // 0.0029 deg.
        assert!(
            mm < 0.5 * naive_mm,
            "{preset}: aligned {mm:.3} mm against {naive_mm:.3} by frame number"
        );
    }
}
