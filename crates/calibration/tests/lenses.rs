//! Wand calibration with lenses as they come: ring6 with the Pi NoIR v2's
//! lens spread, each lens given as a chessboard calibration leaves it, the
//! lenses held against refined in the adjustment.

mod common;

use common::{errors, l_frame_views_believed, print_report, wave_samples_believed};
use mimikry_calibration::bundle::LensPrior;
use mimikry_calibration::world::LFrame;
use mimikry_calibration::{CameraInput, SolveOptions, Wand, WorldFrame, solve};
use mimikry_geometry::{Intrinsics, Rig, builtin_rig};
use mimikry_sim::lenses::lens_difference;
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
