//! Wand calibration of the virtual studio's rings against the truth: a 60 s
//! wave at 60 Hz, 0.2 px noise, the L-frame seen for 2 s before it.

use mimikry_calibration::bundle::LensPrior;
use mimikry_calibration::recorded;
use mimikry_calibration::report::triangulation_figures;
use mimikry_calibration::world::{LFrame, LFrameView};
use mimikry_calibration::{
    CameraInput, IdentifyOptions, Report, SolveOptions, Wand, WandSample, WorldFrame,
    samples_from_blobs, solve,
};
use mimikry_geometry::{DistortedPx, Intrinsics, Rig, builtin_rig};
use mimikry_sim::lenses::lens_difference;
use mimikry_sim::wand::{WandWave, l_frame_markers, observe};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const NOISE_PX: f64 = 0.2;

fn wave_samples(rig: &Rig, seconds: f64, rate_hz: f64, rng: &mut ChaCha8Rng) -> Vec<WandSample> {
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    wave_samples_believed(rig, &intrinsics, seconds, rate_hz, rng)
}

/// A wave seen through `rig`'s lenses, undistorted with `believed` ones.
fn wave_samples_believed(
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
fn l_frame_views(rig: &Rig, frames: usize, rng: &mut ChaCha8Rng) -> Vec<LFrameView> {
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    l_frame_views_believed(rig, &intrinsics, frames, rng)
}

/// The L-frame seen through `rig`'s lenses, undistorted with `believed` ones.
fn l_frame_views_believed(
    rig: &Rig,
    believed: &[Intrinsics],
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<LFrameView> {
    let markers = l_frame_markers();
    let mut sums: Vec<Option<Vec<DistortedPx>>> = vec![None; rig.cameras().len()];
    for _ in 0..frames {
        for (sum, seen) in sums.iter_mut().zip(observe(rig, &markers, NOISE_PX, rng)) {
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

fn inputs(rig: &Rig) -> Vec<CameraInput> {
    rig.cameras()
        .iter()
        .map(|c| CameraInput::new(c.name.clone(), c.intrinsics))
        .collect()
}

/// The worst camera centre error (mm) and orientation error (deg).
fn errors(rig: &Rig, world_from_camera: &[Isometry3<f64>]) -> (f64, f64) {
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

fn print_report(report: &Report) {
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
fn assert_at_the_noise_floor(rig: &Rig, samples: &[WandSample], report: &Report) {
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

#[test]
fn ring6_from_the_wand_alone_puts_every_camera_within_a_millimetre_and_a_hundredth_of_a_degree() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let l_frame = l_frame_views(&rig, 120, &mut rng);
    let samples = wave_samples(&rig, 60.0, 60.0, &mut rng);
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame,
    };
    let calibration = solve(
        &inputs(&rig),
        &samples,
        &Wand::default_three(),
        &world,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    let (centre_mm, angle_deg) = errors(&rig, &calibration.world_from_camera);
    assert!(
        centre_mm <= 1.0,
        "worst camera centre {centre_mm:.3} mm from the truth"
    );
    assert!(
        angle_deg <= 0.01,
        "worst orientation {angle_deg:.5} deg from the truth"
    );
    assert_at_the_noise_floor(&rig, &samples, &calibration.report);
    assert!(
        calibration
            .report
            .cameras
            .iter()
            .all(|c| c.samples_used > 1000 && c.coverage > 0.3)
    );
    let text = calibration.report.to_toml().expect("toml");
    assert_eq!(
        Report::from_toml("report.toml", &text).expect("read back"),
        calibration.report
    );
}

#[test]
fn wrongly_ordered_wands_and_stray_blobs_are_dropped_as_outliers() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let l_frame = l_frame_views(&rig, 120, &mut rng);
    let mut samples = wave_samples(&rig, 30.0, 60.0, &mut rng);
    // One view in 25 reversed (a camera that took the wand's ends the wrong
    // way round), one in 40 with a marker moved by 15 px (a reflection).
    let mut spoiled = Vec::new();
    for (i, s) in samples.iter_mut().enumerate() {
        let Some(v) = s.views.first_mut() else {
            continue;
        };
        if i % 25 == 0 {
            v.normalized.reverse();
            v.pixels.reverse();
            spoiled.push(i);
        } else if i % 40 == 1 {
            v.normalized[1].x += 15.0 / 1355.0;
            v.pixels[1].x += 15.0;
            spoiled.push(i);
        }
    }
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame,
    };
    let calibration = solve(
        &inputs(&rig),
        &samples,
        &Wand::default_three(),
        &world,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    let missed: Vec<usize> = spoiled
        .iter()
        .copied()
        .filter(|&s| calibration.kept[s][0])
        .collect();
    assert!(
        missed.is_empty(),
        "spoiled views kept in samples {missed:?}"
    );
    let clean_views: usize = samples.iter().map(|s| s.views.len()).sum::<usize>() - spoiled.len();
    let clean_dropped = calibration.kept.iter().flatten().filter(|k| !**k).count() - spoiled.len();
    println!(
        "{} spoiled views dropped, {clean_dropped} of {clean_views} clean ones",
        spoiled.len()
    );
    assert!(
        clean_dropped * 100 < clean_views,
        "{clean_dropped} of {clean_views} clean views dropped"
    );
    let (centre_mm, angle_deg) = errors(&rig, &calibration.world_from_camera);
    assert!(
        centre_mm <= 1.5 && angle_deg <= 0.015,
        "{centre_mm:.3} mm, {angle_deg:.5} deg"
    );
}

#[test]
fn floor_target_poses_start_the_solve_and_set_the_world_frame() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(28);
    let samples = wave_samples(&rig, 30.0, 60.0, &mut rng);
    // The floor target's poses, each off by about 10 mm and 0.3 deg, as a
    // single-camera solvePnP leaves them.
    let mut cameras = inputs(&rig);
    let mut previous_centres_mm = Vec::new();
    for (i, (input, camera)) in cameras.iter_mut().zip(rig.cameras()).enumerate() {
        let a = i as f64 * 2.1;
        let offset = Vector3::new(a.cos(), a.sin(), 0.5 * (a * 0.7).cos()) * 0.01;
        let turn = UnitQuaternion::from_scaled_axis(Vector3::new(a.sin(), a.cos(), 0.3) * 0.005);
        let truth = camera.world_from_camera();
        let target = Isometry3::from_parts(
            Translation3::from(truth.translation.vector + offset),
            turn * truth.rotation,
        );
        previous_centres_mm.push(1000.0 * offset.norm());
        input.floor_target_world_from_camera = Some(target);
        input.previous_world_from_camera = Some(target);
    }
    let calibration = solve(
        &cameras,
        &samples,
        &Wand::default_three(),
        &WorldFrame::FloorTarget,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    assert_eq!(calibration.report.world_frame, "floor_target");
    // The cameras agree with each other as well as from the wand alone; the
    // frame is the floor target's, so the centres carry its mean error only.
    assert_at_the_noise_floor(&rig, &samples, &calibration.report);
    let (centre_mm, _) = errors(&rig, &calibration.world_from_camera);
    assert!(centre_mm <= 8.0, "{centre_mm:.3} mm");
    for (c, offset_mm) in calibration.report.cameras.iter().zip(&previous_centres_mm) {
        let moved = c.moved_from_previous_mm.expect("a previous pose");
        assert!(
            (moved - offset_mm).abs() < 8.0,
            "{}: moved {moved:.2} mm, offset {offset_mm:.2} mm",
            c.name
        );
    }
}

#[test]
fn sixteen_cameras_and_3600_samples_at_the_noise_floor() {
    let rig = mimikry_geometry::ring_rig("ring16", 16).expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let l_frame = l_frame_views(&rig, 120, &mut rng);
    let mut samples = wave_samples(&rig, 66.0, 60.0, &mut rng);
    samples.truncate(3600);
    assert_eq!(samples.len(), 3600);
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame,
    };
    let started = std::time::Instant::now();
    let calibration = solve(
        &inputs(&rig),
        &samples,
        &Wand::default_three(),
        &world,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    // Measured, not asserted (the bench `calibration` times it optimised).
    println!(
        "solved in {:.2} s (test profile)",
        started.elapsed().as_secs_f64()
    );
    print_report(&calibration.report);
    assert_at_the_noise_floor(&rig, &samples, &calibration.report);
    let (centre_mm, angle_deg) = errors(&rig, &calibration.world_from_camera);
    assert!(
        centre_mm <= 1.0 && angle_deg <= 0.01,
        "{centre_mm:.3} mm, {angle_deg:.5} deg"
    );
}

#[test]
fn cameras_that_cannot_see_the_floor_target_are_calibrated_with_the_others() {
    // Two of six cameras have no floor-target pose (the target was outside
    // their view); the other four's set the world frame.
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(29);
    let samples = wave_samples(&rig, 60.0, 60.0, &mut rng);
    let mut cameras = inputs(&rig);
    for (i, (input, camera)) in cameras.iter_mut().zip(rig.cameras()).enumerate() {
        if i != 1 && i != 4 {
            input.floor_target_world_from_camera = Some(*camera.world_from_camera());
        }
    }
    let calibration = solve(
        &cameras,
        &samples,
        &Wand::default_three(),
        &WorldFrame::FloorTarget,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    assert_at_the_noise_floor(&rig, &samples, &calibration.report);
    let (centre_mm, angle_deg) = errors(&rig, &calibration.world_from_camera);
    assert!(
        centre_mm <= 1.0 && angle_deg <= 0.01,
        "{centre_mm:.3} mm, {angle_deg:.5} deg"
    );
}

#[test]
fn without_a_world_frame_the_first_camera_is_the_origin() {
    let rig = builtin_rig("ring4").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    let samples = wave_samples(&rig, 20.0, 60.0, &mut rng);
    let calibration = solve(
        &inputs(&rig),
        &samples,
        &Wand::default_three(),
        &WorldFrame::FirstCamera,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    assert_eq!(calibration.report.world_frame, "first_camera");
    let first = calibration.world_from_camera[0];
    assert!(
        first.translation.vector.norm() < 1e-9 && first.rotation.angle() < 1e-9,
        "{first}"
    );
    let truth_first = rig.cameras()[0].world_from_camera().inverse();
    for (camera, found) in rig.cameras().iter().zip(&calibration.world_from_camera) {
        let truth = truth_first * camera.world_from_camera();
        let centre_mm = 1000.0 * (found.translation.vector - truth.translation.vector).norm();
        assert!(centre_mm < 1.0, "{}: {centre_mm:.3} mm", camera.name);
    }
}

/// Each lens as a chessboard calibration leaves it: off by about what
/// `spotter calibrate-intrinsics` is off in `tests/tests/lenses.rs` (0.01
/// to 0.034 % focal length, up to 0.3 px principal point) and a little in
/// k1 and k2.
fn estimated(rig: &Rig, rng: &mut ChaCha8Rng) -> Vec<Intrinsics> {
    use rand_distr::{Distribution, Normal};
    let unit = Normal::<f64>::new(0.0, 1.0).expect("a normal distribution");
    rig.cameras()
        .iter()
        .map(|c| {
            let mut k = c.intrinsics;
            let mut draw = |sigma: f64| sigma * unit.sample(rng).clamp(-2.0, 2.0);
            let focal = 1.0 + draw(0.0002);
            k.fx *= focal;
            k.fy *= focal;
            k.cx += draw(0.2);
            k.cy += draw(0.2);
            k.distortion[0] += draw(0.001);
            k.distortion[1] += draw(0.003);
            k
        })
        .collect()
}

/// How far lenses are from the truth: the largest focal error (percent)
/// and principal point error (pixels).
fn lens_errors(truth: &Rig, lenses: &[Intrinsics]) -> (f64, f64) {
    truth
        .cameras()
        .iter()
        .zip(lenses)
        .fold((0.0f64, 0.0f64), |(f, p), (c, k)| {
            (
                f.max(100.0 * (k.fx / c.intrinsics.fx - 1.0).abs()),
                p.max((k.cx - c.intrinsics.cx).hypot(k.cy - c.intrinsics.cy)),
            )
        })
}

#[test]
fn estimated_lenses_refined_in_the_adjustment_bring_the_cameras_closer_to_the_truth() {
    let truth = mimikry_sim::lenses::spread_lenses(
        &builtin_rig("ring6").expect("rig"),
        &mimikry_sim::lenses::LensSpread::PI_NOIR_V2,
        7,
    )
    .expect("lenses");
    let mut rng = ChaCha8Rng::seed_from_u64(27);
    let believed = estimated(&truth, &mut rng);
    let l_frame = l_frame_views_believed(&truth, &believed, 120, &mut rng);
    let samples = wave_samples_believed(&truth, &believed, 60.0, 60.0, &mut rng);
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame,
    };
    let inputs: Vec<CameraInput> = truth
        .cameras()
        .iter()
        .zip(&believed)
        .map(|(c, k)| CameraInput::new(c.name.clone(), *k))
        .collect();
    let mut poses = Vec::new();
    let mut lenses = Vec::new();
    for refine in [None, Some(LensPrior::default())] {
        let mut options = SolveOptions::default();
        options.bundle.refine_lens = refine;
        let calibration =
            solve(&inputs, &samples, &Wand::default_three(), &world, &options).expect("calibrated");
        println!("lenses refined: {}", refine.is_some());
        print_report(&calibration.report);
        for ((c, given), found) in truth
            .cameras()
            .iter()
            .zip(&believed)
            .zip(&calibration.intrinsics)
        {
            println!(
                "  {}: given {}; solved {}",
                c.name,
                lens_difference(&c.intrinsics, given),
                lens_difference(&c.intrinsics, found)
            );
        }
        assert_eq!(
            calibration.report.cameras[0].focal_change_percent.is_some(),
            refine.is_some()
        );
        poses.push(errors(&truth, &calibration.world_from_camera));
        lenses.push(lens_errors(&truth, &calibration.intrinsics));
    }
    let given = lens_errors(&truth, &believed);
    let [(held_mm, held_deg), (mm, deg)] = [poses[0], poses[1]];
    println!(
        "poses: lenses held {held_mm:.3} mm, {held_deg:.5} deg; refined {mm:.3} mm, {deg:.5} deg"
    );
    println!(
        "lenses, worst: given {:.4} % focal, {:.3} px principal point; refined {:.4} %, {:.3} px",
        given.0, given.1, lenses[1].0, lenses[1].1
    );
    // Measured: held 1.82 mm, 0.0185 deg; refined 0.56 mm, 0.0109 deg
    // (the 0.01 deg is the true lenses' figure, 0.005 here).
    assert!(
        mm <= 1.0 && deg <= 0.012,
        "refined: {mm:.3} mm, {deg:.5} deg"
    );
    assert!(
        mm <= 0.5 * held_mm && deg <= 0.7 * held_deg,
        "refined {mm:.3} mm, {deg:.5} deg against held {held_mm:.3} mm, {held_deg:.5} deg"
    );
    assert!(
        lenses[1].1 < given.1,
        "principal point: refined {:.3} px, given {:.3}",
        lenses[1].1,
        given.1
    );
}
