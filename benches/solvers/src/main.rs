//! The wand calibration's bundle adjustment, one problem solved three ways:
//! our own solver (`mimikry_calibration::bundle::adjust`, analytic
//! Jacobians, samples eliminated by a Schur complement), tiny-solver 0.18
//! and apex-solver 1.5 (each with automatic derivatives through num-dual
//! and its own sparse linear algebra). The same wave, the same initial
//! poses and wands, the same Huber loss, lenses held; each result checked
//! against the truth. A measurement for `docs/dependencies.md`, not a test.
//!
//! `cargo run --release -- [CAMERAS] [SAMPLES]` (default 16 3600).

mod model;

use std::time::Instant;

use mimikry_calibration::bundle::{BundleOptions, WandPose, adjust, triangulate_wands};
use mimikry_calibration::initial::chain_poses;
use mimikry_calibration::{IdentifyOptions, SolveOptions, Wand, WandSample, samples_from_blobs};
use mimikry_geometry::{Rig, ring_rig};
use mimikry_sim::wand::WandWave;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use model::Problem;

/// What one solver found: each camera's `camera_from_world` in the root
/// camera's frame and each sample's wand.
struct Found {
    camera_from_root: Vec<Isometry3<f64>>,
    wands: Vec<WandPose>,
    /// Levenberg-Marquardt iterations (tiny-solver does not say).
    iterations: Option<usize>,
    seconds: f64,
}

fn main() {
    let mut args = std::env::args().skip(1);
    let cameras: u32 = number(args.next(), 16, "CAMERAS");
    let wanted: usize = number(args.next(), 3600, "SAMPLES");
    let rig = ring_rig("compare", cameras).expect("a ring rig");
    let wand = Wand::default_three();
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    let intrinsics: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    let blobs = WandWave::default().blobs(&rig, wanted as f64 / 55.0, 60.0, 0.2, &mut rng);
    let (mut samples, _) =
        samples_from_blobs(&intrinsics, blobs, &wand, &IdentifyOptions::default());
    samples.truncate(wanted);
    let views: usize = samples.iter().map(|s| s.views.len()).sum();
    println!(
        "{cameras} cameras, {} samples, {views} views; {} threads for rayon",
        samples.len(),
        std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "all".into())
    );

    // The common start: poses chained from essential matrices, wands
    // triangulated from them (what `solve` starts the adjustment from).
    let names: Vec<String> = rig.cameras().iter().map(|c| c.name.clone()).collect();
    let mut per_camera = vec![0usize; names.len()];
    for v in samples.iter().flat_map(|s| &s.views) {
        per_camera[v.camera] += 1;
    }
    let root = (0..names.len()).max_by_key(|&c| per_camera[c]).unwrap_or(0);
    let initial = chain_poses(
        &names,
        &samples,
        &wand,
        root,
        SolveOptions::default().min_shared_samples,
    )
    .expect("initial poses");
    let kept: Vec<Vec<bool>> = samples.iter().map(|s| vec![true; s.views.len()]).collect();
    // The chained start, and one farther off: every camera but the root
    // moved by 20 mm and turned by 1 degree.
    let far: Vec<Isometry3<f64>> = initial
        .iter()
        .enumerate()
        .map(|(i, pose)| {
            if i == root {
                return *pose;
            }
            let a = i as f64 * 2.1;
            let shift = Vector3::new(a.cos(), a.sin(), 0.5).normalize() * 0.02;
            let turn = UnitQuaternion::from_scaled_axis(
                Vector3::new(a.sin(), a.cos(), 0.4).normalize() * 1f64.to_radians(),
            );
            Isometry3::from_parts(
                Translation3::from(pose.translation.vector + shift),
                turn * pose.rotation,
            )
        })
        .collect();
    for (start, poses) in [("chained start", initial), ("start 20 mm, 1 deg off", far)] {
        println!("{start}:");
        let wands: Vec<WandPose> = triangulate_wands(&poses, &samples, &kept, &wand)
            .into_iter()
            .map(|w| w.expect("every sample has two views"))
            .collect();
        let problem = Problem::new(&rig, &samples, &wand, &poses, &wands);
        report("start", &rig, root, &problem, &poses, &wands, None);
        let ours = solve_ours(&poses, &rig, &samples, &wand, root);
        report(
            "ours (Schur, analytic)",
            &rig,
            root,
            &problem,
            &ours.camera_from_root,
            &ours.wands,
            Some(&ours),
        );
        for (name, found) in [
            (
                "tiny-solver (sparse Cholesky)",
                model::tiny::solve(&problem, root),
            ),
            (
                "apex-solver (explicit sparse Schur)",
                model::apex::solve(&problem, root, true),
            ),
            (
                "apex-solver (sparse Cholesky)",
                model::apex::solve(&problem, root, false),
            ),
        ] {
            report(
                name,
                &rig,
                root,
                &problem,
                &found.camera_from_root,
                &found.wands,
                Some(&found),
            );
        }
    }
}

/// A count from the command line, `default` if not given; exits naming the
/// argument if it is not one.
fn number<T: std::str::FromStr>(arg: Option<String>, default: T, name: &str) -> T {
    let Some(arg) = arg else { return default };
    arg.parse().unwrap_or_else(|_| {
        eprintln!("{name} must be a whole number, got {arg:?} (usage: [CAMERAS] [SAMPLES])");
        std::process::exit(2)
    })
}

fn solve_ours(
    initial: &[Isometry3<f64>],
    rig: &Rig,
    samples: &[WandSample],
    wand: &Wand,
    root: usize,
) -> Found {
    let lenses: Vec<_> = rig.cameras().iter().map(|c| c.intrinsics).collect();
    let options = BundleOptions {
        refine_lens: None,
        max_rounds: 1,
        ..BundleOptions::default()
    };
    let started = Instant::now();
    let bundle = adjust(initial, &lenses, samples, wand, root, &options).expect("adjusted");
    let seconds = started.elapsed().as_secs_f64();
    Found {
        camera_from_root: bundle.camera_from_world,
        wands: bundle
            .wands
            .into_iter()
            .map(|w| w.expect("a wand"))
            .collect(),
        iterations: Some(bundle.iterations),
        seconds,
    }
}

/// The reprojection RMS (px) and each camera's error against the truth
/// (both in the root camera's frame, so no alignment is needed; the scale
/// is the wand's in both).
fn report(
    name: &str,
    rig: &Rig,
    root: usize,
    problem: &Problem,
    camera_from_root: &[Isometry3<f64>],
    wands: &[WandPose],
    found: Option<&Found>,
) {
    let world_from_root = rig.cameras()[root].world_from_camera();
    let (mut worst_mm, mut worst_deg) = (0.0f64, 0.0f64);
    for (camera, solved) in rig.cameras().iter().zip(camera_from_root) {
        let truth = camera.world_from_camera().inverse() * world_from_root;
        let centre = |c: &Isometry3<f64>| c.inverse().translation.vector;
        worst_mm = worst_mm.max(1000.0 * (centre(solved) - centre(&truth)).norm());
        worst_deg = worst_deg.max(solved.rotation.angle_to(&truth.rotation).to_degrees());
    }
    let rms_px = problem.reprojection_rms_px(camera_from_root, wands);
    match found {
        Some(f) => println!(
            "{name:38} {:8.3} s  {:>3} iterations  {rms_px:.4} px RMS  worst camera {worst_mm:.3} mm, {worst_deg:.5} deg",
            f.seconds,
            f.iterations.map_or("-".to_string(), |i| i.to_string())
        ),
        None => println!(
            "{name:38}                            {rms_px:.4} px RMS  worst camera {worst_mm:.3} mm, {worst_deg:.5} deg"
        ),
    }
}

/// A pose from its rotation vector and translation.
fn isometry(p: &[f64]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[3], p[4], p[5]),
        UnitQuaternion::from_scaled_axis(Vector3::new(p[0], p[1], p[2])),
    )
}

/// A wand from its first marker and (not necessarily unit) direction.
fn wand_pose(p: &[f64]) -> WandPose {
    WandPose {
        first: Point3::new(p[0], p[1], p[2]),
        direction: Unit::new_normalize(Vector3::new(p[3], p[4], p[5])),
    }
}
