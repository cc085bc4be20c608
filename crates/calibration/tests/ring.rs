//! Wand calibration of the virtual studio's rings against the truth: a 60 s
//! wave at 60 Hz, 0.2 px noise, the L-frame seen for 2 s before it.

mod common;

use common::{
    assert_at_the_noise_floor, errors, inputs, l_frame_views, print_report, wave_samples,
};
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{Report, SolveOptions, Wand, WorldFrame, solve};
use mimikry_geometry::builtin_rig;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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
