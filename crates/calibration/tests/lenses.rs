//! Wand calibration with lenses as they come: ring6 with the Pi NoIR v2's
//! lens spread, each lens given as a chessboard calibration leaves it, the
//! lenses held against refined in the adjustment, and two of the six
//! cameras that cannot see the floor's markers.

mod common;

use common::{errors, l_frame_views_believed, print_report, wave_samples_believed};
use mimikry_calibration::bundle::LensPrior;
use mimikry_calibration::world::{LFrame, LFrameView};
use mimikry_calibration::{
    Calibration, CameraInput, SolveOptions, Wand, WandSample, WorldFrame, solve,
};
use mimikry_geometry::{Intrinsics, Rig, builtin_rig};
use mimikry_sim::lenses::lens_difference;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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

/// The setting: ring6 with the Pi NoIR v2's lens spread, the lenses
/// as estimated, the L-frame seen by every camera, a 60 s wave at 60 Hz.
struct Setting {
    truth: Rig,
    believed: Vec<Intrinsics>,
    l_frame: Vec<LFrameView>,
    samples: Vec<WandSample>,
    inputs: Vec<CameraInput>,
}

impl Setting {
    fn new(seed: u64) -> Self {
        let truth = mimikry_sim::lenses::spread_lenses(
            &builtin_rig("ring6").expect("rig"),
            &mimikry_sim::lenses::LensSpread::PI_NOIR_V2,
            7,
        )
        .expect("lenses");
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let believed = estimated(&truth, &mut rng);
        let l_frame = l_frame_views_believed(&truth, &believed, 120, &mut rng);
        let samples = wave_samples_believed(&truth, &believed, 60.0, 60.0, &mut rng);
        let inputs = truth
            .cameras()
            .iter()
            .zip(&believed)
            .map(|(c, k)| CameraInput::new(c.name.clone(), *k))
            .collect();
        Self {
            truth,
            believed,
            l_frame,
            samples,
            inputs,
        }
    }

    /// Solved with the lenses refined (the default), in `world`.
    fn solve(&self, inputs: &[CameraInput], world: &WorldFrame) -> Calibration {
        let calibration = solve(
            inputs,
            &self.samples,
            &Wand::default_three(),
            world,
            &SolveOptions::default(),
        )
        .expect("calibrated");
        print_report(&calibration.report);
        assert_eq!(
            calibration.world_from_camera.len(),
            self.truth.cameras().len()
        );
        for camera in &calibration.report.cameras {
            assert!(camera.samples_used >= 500, "{camera:?}");
        }
        calibration
    }
}

#[test]
fn estimated_lenses_refined_in_the_adjustment_bring_the_cameras_closer_to_the_truth() {
    let Setting {
        truth,
        believed,
        l_frame,
        samples,
        inputs,
    } = Setting::new(27);
    let world = WorldFrame::LFrame {
        frame: LFrame::default(),
        views: l_frame,
    };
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

/// Cameras 1 and 4 do not see the floor's markers (the L-frame or the floor
/// target is outside their view, or hidden from them): they are calibrated
/// from the wand alone, with the others, as well as when every camera sees
/// the floor.
const BLIND: [usize; 2] = [1, 4];

#[test]
fn two_of_six_cameras_that_cannot_see_the_l_frame_are_calibrated_as_well() {
    let setting = Setting::new(31);
    let every = setting.solve(
        &setting.inputs,
        &WorldFrame::LFrame {
            frame: LFrame::default(),
            views: setting.l_frame.clone(),
        },
    );
    let four = setting.solve(
        &setting.inputs,
        &WorldFrame::LFrame {
            frame: LFrame::default(),
            views: setting
                .l_frame
                .iter()
                .filter(|v| !BLIND.contains(&v.camera))
                .cloned()
                .collect(),
        },
    );
    let (every_mm, every_deg) = errors(&setting.truth, &every.world_from_camera);
    let (mm, deg) = errors(&setting.truth, &four.world_from_camera);
    println!(
        "L-frame seen by six: {every_mm:.3} mm, {every_deg:.5} deg; by four: {mm:.3} mm, {deg:.5} deg"
    );
    // Measured: six 0.329 mm, 0.0072 deg; four 0.377 mm, 0.0079 deg.
    assert!(
        mm <= 1.5 * every_mm && deg <= 1.5 * every_deg,
        "four: {mm:.3} mm, {deg:.5} deg; six: {every_mm:.3} mm, {every_deg:.5} deg"
    );
    assert!(mm <= 1.0 && deg <= 0.012, "{mm:.3} mm, {deg:.5} deg");
}

#[test]
fn two_of_six_cameras_without_a_floor_target_pose_are_calibrated_as_well() {
    let setting = Setting::new(32);
    // Each floor-target pose off by about what the studio's rendered
    // floor target leaves (tests/tests/lenses.rs: about 1 mm, 0.01 deg).
    let with_target = |blind: &[usize]| -> Vec<CameraInput> {
        let mut inputs = setting.inputs.clone();
        for (i, (input, camera)) in inputs.iter_mut().zip(setting.truth.cameras()).enumerate() {
            if blind.contains(&i) {
                continue;
            }
            let a = i as f64 * 2.1;
            let offset = Vector3::new(a.cos(), a.sin(), 0.5 * (a * 0.7).cos()) * 0.001;
            let turn =
                UnitQuaternion::from_scaled_axis(Vector3::new(a.sin(), a.cos(), 0.3) * 1.5e-4);
            let truth = camera.world_from_camera();
            input.floor_target_world_from_camera = Some(Isometry3::from_parts(
                Translation3::from(truth.translation.vector + offset),
                turn * truth.rotation,
            ));
        }
        inputs
    };
    let every = setting.solve(&with_target(&[]), &WorldFrame::FloorTarget);
    let four = setting.solve(&with_target(&BLIND), &WorldFrame::FloorTarget);
    let (every_mm, every_deg) = errors(&setting.truth, &every.world_from_camera);
    let (mm, deg) = errors(&setting.truth, &four.world_from_camera);
    println!(
        "floor-target poses of six: {every_mm:.3} mm, {every_deg:.5} deg; of four: {mm:.3} mm, {deg:.5} deg"
    );
    // Measured: six 0.512 mm, 0.0097 deg; four 0.664 mm, 0.0082 deg.
    assert!(
        mm <= 1.5 * every_mm && deg <= 1.5 * every_deg,
        "four: {mm:.3} mm, {deg:.5} deg; six: {every_mm:.3} mm, {every_deg:.5} deg"
    );
}
