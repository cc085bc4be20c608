//! Lenses as they come, end to end through the real binaries: every ring6
//! camera with its own lens (`mimikry-sim lenses`, the Pi NoIR v2 spread);
//! each spotter's intrinsics estimated from 15 rendered chessboard views
//! (`spotter calibrate-intrinsics`, OpenCV), not the truth; then the
//! cameras calibrated twice, as the thesis did (`spotter estimate-pose`
//! from the rendered floor target, each camera alone) and by the wand
//! (`beholder calibrate-wand` on a 60 s wave, every camera together).
//! Each calibration's poses against the truth, and the 3D error of the
//! motions (three built-in ones and CMU's boxing clip) tracked through
//! rays the spotters form with what they believe (estimated lens,
//! calibrated pose, and the wand's refined lens), by height, side by side.
//! Measured (this 2-core VM): poses within 0.22 mm / 0.0090 degrees (wand,
//! lenses refined; 0.85 mm / 0.012 held as estimated) and 0.99 mm /
//! 0.0105 degrees (floor target); every motion 0.54 to 0.58 mm RMS with
//! either, the joints at 1.6-2.0 m 0.38 to 0.44 mm against 0.63 to 0.76
//! below 0.5 m: in the studio neither calibration's error grows with
//! height.
//! `cargo test -p mimikry-system-tests --test lenses -- --nocapture`
//! prints the table.

use std::path::Path;
use std::process::Command;

use mimikry_geometry::{Camera, PoseFile, Rig, read_camera_info};
use mimikry_reconstruction::{Method, Processor, ProcessorConfig};
use mimikry_recording::ReadOptions;
use mimikry_replay::RecordingFrames;
use mimikry_sim::lenses::{LensSpread, spread_lenses};
use mimikry_sim::rays::{RayOptions, SIM_EPOCH_UNIX_NS, write_believed_ray_recording};
use mimikry_sim::score::{Score, studio_placement};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{binary, run_ok};

/// Each camera's estimated intrinsics: 15 random chessboard views (8 x 5
/// inner corners, 25 mm squares) rendered through its true lens.
fn estimate_intrinsics(dir: &Path, rig_toml: &Path, rig: &Rig) {
    std::fs::create_dir_all(dir.join("estimated")).expect("a directory");
    let names: Vec<String> = rig.cameras().iter().map(|c| c.name.clone()).collect();
    // Two at a time: rendering is most of it.
    std::thread::scope(|s| {
        for pair in names.chunks(names.len().div_ceil(2)) {
            s.spawn(move || {
                for name in pair {
                    let boards = dir.join(format!("boards-{name}"));
                    run_ok(
                        Command::new(binary("mimikry-sim"))
                            .args(["board", "--rig"])
                            .arg(rig_toml)
                            .args(["--camera", name, "--pose", "random", "--views", "15"])
                            .args(["--board", "8x5", "--square-mm", "25", "--seed", "5"])
                            .arg("--out")
                            .arg(&boards),
                    );
                    run_ok(
                        Command::new(binary("spotter"))
                            .args(["calibrate-intrinsics", "--images"])
                            .arg(&boards)
                            .args(["--board", "8x5", "--square-mm", "25", "--name", name])
                            .arg("--out")
                            .arg(dir.join("estimated").join(format!("{name}.yaml"))),
                    );
                }
            });
        }
    });
}

/// Each camera's pose from the rendered floor target and its estimated lens.
fn floor_target_poses(dir: &Path, rig_toml: &Path, rig: &Rig) {
    std::fs::create_dir_all(dir.join("floor")).expect("a directory");
    for c in rig.cameras() {
        let image = dir.join(format!("floor-{}.pgm", c.name));
        run_ok(
            Command::new(binary("mimikry-sim"))
                .args(["board", "--rig"])
                .arg(rig_toml)
                .args(["--camera", &c.name, "--pose", "floor", "--out"])
                .arg(&image),
        );
        run_ok(
            Command::new(binary("spotter"))
                .arg("estimate-pose")
                .arg("--image")
                .arg(&image)
                .arg("--intrinsics")
                .arg(dir.join("estimated").join(format!("{}.yaml", c.name)))
                .arg("--out")
                .arg(dir.join("floor").join(format!("{}.pose.toml", c.name))),
        );
    }
}

/// The cameras the spotters believe they have: estimated lens, the pose
/// of `poses` (a directory of pose files); with each one's pose error
/// (centre mm, angle degrees).
/// Each camera as its spotter believes it after a calibration into
/// `dir/poses`: the pose from there, the lens from there too where the
/// calibration refined it, else the estimated one; and each pose's error
/// (centre mm, angle degrees).
fn believed(dir: &Path, poses: &str, rig: &Rig) -> (Vec<Camera>, Vec<(f64, f64)>) {
    let mut cameras = Vec::new();
    let mut errors = Vec::new();
    for c in rig.cameras() {
        let refined = dir.join(poses).join(format!("{}.yaml", c.name));
        let lens = if refined.exists() {
            refined
        } else {
            dir.join("estimated").join(format!("{}.yaml", c.name))
        };
        let (_, intrinsics) = read_camera_info(&lens).expect("the intrinsics");
        let pose = PoseFile::read(&dir.join(poses).join(format!("{}.pose.toml", c.name)))
            .expect("a pose file")
            .world_from_camera()
            .expect("a pose");
        let truth = c.world_from_camera();
        errors.push((
            1000.0 * (pose.translation.vector - truth.translation.vector).norm(),
            pose.rotation.angle_to(&truth.rotation).to_degrees(),
        ));
        cameras.push(Camera::new(c.name.clone(), intrinsics, pose));
    }
    (cameras, errors)
}

/// A motion's joints tracked through the believed cameras' rays, scored,
/// and the errors of the joints below 0.5 m and between 1.6 and 2.0 m.
fn track(
    dir: &Path,
    rig: &Rig,
    cameras: &[Camera],
    motion_name: &str,
) -> Option<(Score, Vec<f64>, Vec<f64>)> {
    if !motion_name.starts_with("builtin:") && !Path::new(motion_name).exists() {
        println!("{motion_name} is not installed: skipped");
        return None;
    }
    let motion = Motion::load(
        motion_name,
        None,
        MotionOptions {
            place: studio_placement(motion_name),
            ..MotionOptions::default()
        },
    )
    .expect("the motion");
    let frames = motion.natural_frames().min(60 * 20);
    let (rec, truth) = (dir.join("take.mrec"), dir.join("truth.csv"));
    let options = RayOptions {
        noise_px: 0.2,
        seed: 7,
        ..RayOptions::default()
    };
    write_believed_ray_recording(rig, cameras, &motion, Some(frames), &options, &rec, &truth)
        .expect("the recording");
    let mut reader = RecordingFrames::open(&rec, ReadOptions::default()).expect("it reads");
    let mut processor = Processor::new(ProcessorConfig::default(), Method::Production);
    processor.start_matching();
    let (mut score, mut low, mut high) = (Score::default(), Vec::new(), Vec::new());
    let true_s = |ns: u64| (ns as i128 - SIM_EPOCH_UNIX_NS as i128 - 1_000_000_000) as f64 * 1e-9;
    while let Some(rf) = reader.next_frame().expect("a frame") {
        let out = processor.process(rf.frame.frame, &rf.frame.rays);
        let markers = motion.markers_at_time(true_s(rf.instant_unix_ns));
        if !score.add(out.state, &out.joints, &markers) {
            continue;
        }
        for (j, s) in out.joints.iter().enumerate() {
            if !s.measured {
                continue;
            }
            let e = 1000.0 * (nalgebra::Point3::from(s.position_m) - markers[j]).norm();
            match markers[j].z {
                z if z < 0.5 => low.push(e),
                z if (1.6..=2.0).contains(&z) => high.push(e),
                _ => {}
            }
        }
    }
    Some((score, low, high))
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|e| e * e).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

#[test]
fn with_lenses_as_they_come_both_calibrations_track_within_0_6_mm_and_no_worse_high_up() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let dir = dir.path();
    let rig = spread_lenses(
        &Rig::load("builtin:ring6").expect("ring6"),
        &LensSpread::PI_NOIR_V2,
        3,
    )
    .expect("spread");
    let rig_toml = dir.join("rig.toml");
    std::fs::write(&rig_toml, rig.to_toml()).expect("rig written");
    estimate_intrinsics(dir, &rig_toml, &rig);
    for c in rig.cameras() {
        let (_, k) = read_camera_info(&dir.join("estimated").join(format!("{}.yaml", c.name)))
            .expect("estimated");
        let diff = mimikry_sim::lenses::lens_difference(&c.intrinsics, &k);
        println!("{} lens estimated: {diff} off the truth", c.name);
    }
    floor_target_poses(dir, &rig_toml, &rig);
    let wave = dir.join("wand.mrec");
    run_ok(
        Command::new(binary("mimikry-sim"))
            .args(["wand", "--rig"])
            .arg(&rig_toml)
            .args(["--seconds", "60", "--noise-px", "0.2", "--seed", "9"])
            .arg("--out")
            .arg(&wave),
    );
    // The wand twice: the lenses refined in the adjustment (the default),
    // and held as estimated (measured beside it, not tracked).
    for (out, extra) in [("wand", None), ("wand-held", Some("--hold-lens"))] {
        let solved = run_ok(
            Command::new(binary("beholder"))
                .arg("calibrate-wand")
                .arg(&wave)
                .arg("--intrinsics")
                .arg(dir.join("estimated"))
                .arg("--out")
                .arg(dir.join(out))
                .args(extra),
        );
        println!(
            "{out}: {}",
            String::from_utf8_lossy(&solved.stdout)
                .lines()
                .next()
                .unwrap_or("")
        );
    }
    for c in rig.cameras() {
        let (_, k) = read_camera_info(&dir.join("wand").join(format!("{}.yaml", c.name)))
            .expect("the refined lens");
        let diff = mimikry_sim::lenses::lens_difference(&c.intrinsics, &k);
        println!("{} lens refined: {diff} off the truth", c.name);
    }
    let (floor_cams, floor_err) = believed(dir, "floor", &rig);
    let (wand_cams, wand_err) = believed(dir, "wand", &rig);
    let (_, held_err) = believed(dir, "wand-held", &rig);
    let worst = |e: &[(f64, f64)]| {
        e.iter()
            .fold((0.0f64, 0.0f64), |w, x| (w.0.max(x.0), w.1.max(x.1)))
    };
    let (fw, ww, hw) = (worst(&floor_err), worst(&wand_err), worst(&held_err));
    println!(
        "poses, worst camera: floor target {:.3} mm {:.4} deg; wand {:.3} mm {:.4} deg \
         (lenses held: {:.3} mm {:.4} deg)",
        fw.0, fw.1, ww.0, ww.1, hw.0, hw.1
    );
    println!("motion | calibration | RMS mm | p99 | below 0.5 m | 1.6-2.0 m | labels");
    let mut results = Vec::new();
    for motion in [
        "builtin:walk",
        "builtin:jump",
        "builtin:squat",
        "/usr/share/assimp/models/BVH/Boxing_Toes.bvh",
    ] {
        for (name, cameras) in [("floor target", &floor_cams), ("wand", &wand_cams)] {
            let Some((score, low, high)) = track(dir, &rig, cameras, motion) else {
                continue;
            };
            println!(
                "{motion} | {name} | {:.3} | {:.3} | {:.3} ({}) | {:.3} ({}) | {:.2} %",
                score.rms(),
                score.quantile(0.99),
                rms(&low),
                low.len(),
                rms(&high),
                high.len(),
                100.0 * score.right()
            );
            results.push((
                motion,
                name,
                score.rms(),
                rms(&low),
                rms(&high),
                score.right(),
            ));
        }
    }
    // With the true lenses the wand puts every camera within 0.14 mm and
    // 0.0021 degrees (tests/tests/wand.rs). With the estimated ones
    // (0.01 to 0.03 % focal length off) and the lenses refined in the
    // adjustment: 0.22 mm and 0.0090 degrees (measured); held as
    // estimated, 0.85 mm and 0.012.
    assert!(
        ww.0 <= 1.0 && ww.1 <= 0.01,
        "wand poses: worst {:.3} mm, {:.4} deg",
        ww.0,
        ww.1
    );
    assert!(
        hw.0 > ww.0 && hw.1 > ww.1,
        "lenses held {:.3} mm, {:.4} deg; refined {:.3} mm, {:.4} deg",
        hw.0,
        hw.1,
        ww.0,
        ww.1
    );
    assert!(
        fw.0 <= 1.5 && fw.1 <= 0.02,
        "floor-target poses: worst {:.3} mm, {:.4} deg",
        fw.0,
        fw.1
    );
    for (motion, name, all, low, high, right) in &results {
        assert!(*right >= 0.999, "{motion}, {name}: labels {right}");
        assert!(*all <= 0.6, "{motion}, {name}: RMS {all:.3} mm");
        if *low > 0.0 && *high > 0.0 {
            assert!(
                *high <= 1.25 * *low,
                "{motion}, {name}: {high:.3} mm at 1.6-2.0 m against {low:.3} below 0.5 m"
            );
        }
    }
}
