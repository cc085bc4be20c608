//! A single waved marker instead of the rigid wand (the low-cost
//! community's one LED): no length in the samples, so the L-frame or the
//! floor target's poses give the scale.

mod common;

use common::{NOISE_PX, errors, inputs, l_frame_views, l_frame_views_at, print_report};
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{
    CalibrationError, IdentifyOptions, SolveOptions, Wand, WandSample, WorldFrame,
    samples_from_blobs, solve,
};
use mimikry_geometry::{Rig, builtin_rig};
use mimikry_sim::wand::WandWave;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A 60 s wave of one marker at 60 Hz through `rig`.
fn single_wave(rig: &Rig, rng: &mut ChaCha8Rng) -> Vec<WandSample> {
    let wave = WandWave {
        offsets_m: vec![0.0],
        ..WandWave::default()
    };
    let blobs = wave.blobs(rig, 60.0, 60.0, NOISE_PX, rng);
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    let (samples, rejections) = samples_from_blobs(
        &intrinsics,
        blobs,
        &Wand::single(),
        &IdentifyOptions::default(),
    );
    println!("{} samples; rejected {rejections:?}", samples.len());
    samples
}

#[test]
fn a_single_waved_marker_and_the_l_frame_calibrate_the_ring() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(33);
    let l_frame = l_frame_views(&rig, 120, &mut rng);
    let samples = single_wave(&rig, &mut rng);
    let calibration = solve(
        &inputs(&rig),
        &samples,
        &Wand::single(),
        &WorldFrame::LFrame {
            frame: LFrame::default(),
            views: l_frame,
        },
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    let (mm, deg) = errors(&rig, &calibration.world_from_camera);
    println!("single marker, L-frame: worst camera {mm:.3} mm, {deg:.5} deg");
    // Measured 0.36 mm, 0.0083 deg (the rigid wand, ring.rs: 0.14 to 0.20).
    assert!(mm <= 1.0 && deg <= 0.01, "{mm:.3} mm, {deg:.5} deg");
    let arms = calibration
        .report
        .l_frame_arms_mm
        .expect("the L-frame's arms");
    assert!(
        (arms[0] - 1000.0).abs() < 1.0 && (arms[1] - 500.0).abs() < 1.0,
        "{arms:?}"
    );
}

#[test]
fn an_l_frame_whose_markers_sit_25_mm_up_told_its_height_puts_the_floor_at_z_0() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(35);
    let l_frame = l_frame_views_at(&rig, 0.025, 120, &mut rng);
    let samples = single_wave(&rig, &mut rng);
    let solve_with = |height_m: f64| {
        solve(
            &inputs(&rig),
            &samples,
            &Wand::single(),
            &WorldFrame::LFrame {
                frame: LFrame {
                    height_m,
                    ..LFrame::default()
                },
                views: l_frame.clone(),
            },
            &SolveOptions::default(),
        )
        .expect("calibrated")
    };
    let told = solve_with(0.025);
    let (mm, deg) = errors(&rig, &told.world_from_camera);
    // Measured 0.43 mm, 0.0074 deg; not told, 24.67 to 25.27 mm low.
    println!("told 25 mm: worst camera {mm:.3} mm, {deg:.5} deg");
    assert!(mm <= 1.0 && deg <= 0.01, "{mm:.3} mm, {deg:.5} deg");
    assert_eq!(told.report.l_frame_height_mm, Some(25.0));
    // Not told, the markers' centres are taken as the floor: every camera
    // 25 mm low, nothing else changed.
    let not_told = solve_with(0.0);
    for ((camera, low), up) in rig
        .cameras()
        .iter()
        .zip(&not_told.world_from_camera)
        .zip(&told.world_from_camera)
    {
        let off = 1000.0 * (low.translation.vector - camera.world_from_camera().translation.vector);
        println!(
            "not told: {} off by ({:.3}, {:.3}, {:.3}) mm",
            camera.name, off.x, off.y, off.z
        );
        assert!(
            (off.z + 25.0).abs() <= 1.0 && off.xy().norm() <= 1.0,
            "{off:?}"
        );
        let shift = 1000.0 * (up.translation.vector - low.translation.vector);
        assert!(
            (shift - nalgebra::Vector3::new(0.0, 0.0, 25.0)).norm() < 1e-6,
            "{shift:?}"
        );
        assert!(up.rotation.angle_to(&low.rotation) < 1e-9);
    }
    // A bad height is refused before anything is solved.
    for bad in [-0.001, f64::NAN, 0.6] {
        let e = solve(
            &inputs(&rig),
            &samples,
            &Wand::single(),
            &WorldFrame::LFrame {
                frame: LFrame {
                    height_m: bad,
                    ..LFrame::default()
                },
                views: l_frame.clone(),
            },
            &SolveOptions::default(),
        )
        .expect_err("refused");
        assert!(matches!(e, CalibrationError::Input { .. }), "{e}");
        assert!(e.to_string().contains("mm above the floor"), "{e}");
    }
}

#[test]
fn a_single_waved_marker_takes_its_scale_from_the_floor_targets_poses() {
    let rig = builtin_rig("ring6").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(34);
    let samples = single_wave(&rig, &mut rng);
    let mut cameras = inputs(&rig);
    // Four of the six have a floor-target pose (as solvePnP leaves them,
    // a millimetre off).
    for (i, (input, camera)) in cameras.iter_mut().zip(rig.cameras()).enumerate() {
        if i != 1 && i != 4 {
            let mut pose = *camera.world_from_camera();
            pose.translation.vector.x += 0.001 * (i as f64 - 2.5).signum();
            input.floor_target_world_from_camera = Some(pose);
        }
    }
    let calibration = solve(
        &cameras,
        &samples,
        &Wand::single(),
        &WorldFrame::FloorTarget,
        &SolveOptions::default(),
    )
    .expect("calibrated");
    print_report(&calibration.report);
    let (mm, deg) = errors(&rig, &calibration.world_from_camera);
    println!("single marker, floor target: worst camera {mm:.3} mm, {deg:.5} deg");
    // Measured 0.56 mm, 0.0121 deg: the frame and the scale carry the
    // floor-target poses' millimetre (four centres set the orientation).
    assert!(mm <= 2.0 && deg <= 0.02, "{mm:.3} mm, {deg:.5} deg");
}

#[test]
fn a_single_marker_without_a_world_frame_is_refused_with_the_reason() {
    let rig = builtin_rig("ring4").expect("rig");
    let mut rng = ChaCha8Rng::seed_from_u64(35);
    let samples = single_wave(&rig, &mut rng);
    let err = solve(
        &inputs(&rig),
        &samples,
        &Wand::single(),
        &WorldFrame::FirstCamera,
        &SolveOptions::default(),
    )
    .expect_err("no scale");
    assert!(matches!(err, CalibrationError::World { .. }), "{err}");
    assert!(err.to_string().contains("L-frame"), "{err}");
}
