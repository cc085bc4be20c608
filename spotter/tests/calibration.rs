//! Calibration and pose estimation through the real `spotter` binary: on
//! OpenCV's own calibration photos (compared with OpenCV's result) and on
//! the virtual studio's floor-target images (compared with the truth).

#![expect(clippy::unwrap_used, reason = "test fixtures")]

use std::path::Path;
use std::process::Command;

use mimikry_geometry::{PoseFile, Rig, read_camera_info, write_camera_info};
use mimikry_sim::rays::rng_for;
use mimikry_sim::render::{Board, BoardOptions, render_board};

const SPOTTER: &str = env!("CARGO_BIN_EXE_spotter");
const OPENCV_DATA: &str = "/usr/share/doc/opencv-doc/examples/data";

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(SPOTTER).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A value of OpenCV's YAML (`name: !!opencv-matrix ... data: [ ... ]`).
fn opencv_matrix(text: &str, name: &str) -> Vec<f64> {
    let start = text.find(&format!("{name}:")).unwrap();
    let data = &text[start..];
    let open = data.find('[').unwrap();
    let close = data.find(']').unwrap();
    data[open + 1..close]
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect()
}

#[test]
fn intrinsics_from_opencvs_photos_match_opencvs_result() {
    let reference = Path::new(OPENCV_DATA).join("left_intrinsics.yml");
    assert!(
        reference.exists(),
        "{} missing: install Debian's opencv-doc (.ci/run does)",
        reference.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("left.yaml");
    let glob = format!("{OPENCV_DATA}/left*.jpg");
    let (ok, stdout, stderr) = run(&[
        "calibrate-intrinsics",
        "--images",
        &glob,
        "--board",
        "9x6",
        "--square-mm",
        "25",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{stderr}");
    let (_, ours) = read_camera_info(&out).unwrap();
    let theirs = opencv_matrix(
        &std::fs::read_to_string(&reference).unwrap(),
        "camera_matrix",
    );
    let (fx, fy, cx, cy) = (theirs[0], theirs[4], theirs[2], theirs[5]);
    println!(
        "fx {:+.4} %, fy {:+.4} %, cx {:+.3} px, cy {:+.3} px from OpenCV's result",
        (ours.fx / fx - 1.0) * 100.0,
        (ours.fy / fy - 1.0) * 100.0,
        ours.cx - cx,
        ours.cy - cy
    );
    assert!(
        (ours.fx / fx - 1.0).abs() <= 0.005,
        "fx {} vs {fx}",
        ours.fx
    );
    assert!(
        (ours.fy / fy - 1.0).abs() <= 0.005,
        "fy {} vs {fy}",
        ours.fy
    );
    assert!((ours.cx - cx).abs() <= 2.0, "cx {} vs {cx}", ours.cx);
    assert!((ours.cy - cy).abs() <= 2.0, "cy {} vs {cy}", ours.cy);
    let rms: f64 = stdout
        .split("RMS reprojection error ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .unwrap()
        .parse()
        .unwrap();
    assert!(rms <= 0.45, "RMS {rms} px\n{stdout}");
    assert!(stdout.contains("worst views: left"), "{stdout}");
}

/// OpenCV's photos of its 9x6 board, calibrated as a 4x3 one: the corners
/// found fit no lens (about 17 px RMS); nothing is written, and the error
/// says the RMS, the limit and what to check. Asked for, a higher limit
/// lets it through.
#[test]
fn photos_of_another_board_are_refused_with_the_reprojection_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("left.yaml");
    let glob = format!("{OPENCV_DATA}/left*.jpg");
    let args = |extra: &[&str]| {
        let mut args = vec![
            "calibrate-intrinsics",
            "--images",
            &glob,
            "--board",
            "4x3",
            "--square-mm",
            "25",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        run(&args)
    };
    let (ok, stdout, stderr) = args(&[]);
    assert!(!ok, "{stdout}");
    assert!(!out.exists(), "a lens file was written");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("RMS reprojection error")
            && stderr.contains("above the limit of 2 px")
            && stderr.contains("4x3 board")
            && stderr.contains("--board")
            && stderr.contains("--square-mm"),
        "{stderr}"
    );
    let (ok, _, stderr) = args(&["--max-rms-px", "0"]);
    assert!(!ok && stderr.contains("--max-rms-px"), "{stderr}");
    let (ok, stdout, stderr) = args(&["--max-rms-px", "100"]);
    assert!(ok, "{stderr}");
    assert!(
        out.exists() && stdout.contains("RMS reprojection error"),
        "{stdout}"
    );
}

#[test]
fn poses_from_the_floor_target_match_the_truth_for_every_ring6_camera() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    for (k, camera) in rig.cameras().iter().enumerate() {
        let image = dir.path().join(format!("{}.pgm", camera.name));
        let yaml = dir.path().join(format!("{}.yaml", camera.name));
        let pose = dir.path().join(format!("{}.pose.toml", camera.name));
        let mut rng = rng_for(7, 0, k);
        render_board(camera, &Board::FLOOR, &BoardOptions::default(), &mut rng)
            .unwrap()
            .write_pgm(&image)
            .unwrap();
        write_camera_info(&yaml, &camera.name, &camera.intrinsics).unwrap();
        let (ok, stdout, stderr) = run(&[
            "estimate-pose",
            "--image",
            image.to_str().unwrap(),
            "--intrinsics",
            yaml.to_str().unwrap(),
            "--board",
            "11x8",
            "--square-mm",
            "121",
            "--out",
            pose.to_str().unwrap(),
        ]);
        assert!(ok, "{}: {stderr}", camera.name);
        assert!(stdout.contains("camera centre"), "{stdout}");
        let estimate = PoseFile::read(&pose).unwrap();
        let truth = camera.world_from_camera();
        let found = estimate.world_from_camera().unwrap();
        let centre_error_mm = (found.translation.vector - truth.translation.vector).norm() * 1000.0;
        let angle_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
        println!(
            "{}: centre error {centre_error_mm:.2} mm, orientation error {angle_deg:.4} deg, RMS {:.3} px",
            camera.name, estimate.reprojection_rms_px
        );
        // Measured: 0.10 to 0.27 mm, 0.0017 to 0.0043 deg (2026-12-22);
        // the limits are about twice the worst.
        assert!(
            centre_error_mm <= 0.6,
            "{}: centre off by {centre_error_mm:.2} mm",
            camera.name
        );
        assert!(
            angle_deg <= 0.01,
            "{}: orientation off by {angle_deg:.4} deg",
            camera.name
        );
        assert_eq!(estimate.board, "11x8");
        assert_eq!(
            estimate.camera_centre_mm,
            estimate.translation_world_from_camera_mm
        );
    }
}

#[test]
fn no_board_and_bad_files_give_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    let camera = &rig.cameras()[0];
    let yaml = dir.path().join("cam.yaml");
    write_camera_info(&yaml, &camera.name, &camera.intrinsics).unwrap();
    let blank = dir.path().join("blank.pgm");
    mimikry_sim::render::GreyImage {
        width: camera.intrinsics.width_px,
        height: camera.intrinsics.height_px,
        data: vec![40; (camera.intrinsics.width_px * camera.intrinsics.height_px) as usize],
    }
    .write_pgm(&blank)
    .unwrap();
    let pose = dir.path().join("pose.toml");
    let args = |image: &Path, intrinsics: &Path| {
        run(&[
            "estimate-pose",
            "--image",
            image.to_str().unwrap(),
            "--intrinsics",
            intrinsics.to_str().unwrap(),
            "--out",
            pose.to_str().unwrap(),
        ])
    };
    let (ok, _, stderr) = args(&blank, &yaml);
    assert!(!ok);
    assert!(
        stderr.contains("board of 11x8 inner corners not found"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let (ok, _, stderr) = args(&dir.path().join("missing.png"), &yaml);
    assert!(!ok && stderr.contains("missing.png"), "{stderr}");
    let (ok, _, stderr) = args(&blank, &dir.path().join("nope.yaml"));
    assert!(!ok && stderr.contains("nope.yaml"), "{stderr}");
    assert!(!pose.exists());
    let (ok, _, stderr) = run(&[
        "calibrate-intrinsics",
        "--images",
        dir.path().join("*.pgm").to_str().unwrap(),
        "--out",
        dir.path().join("x.yaml").to_str().unwrap(),
    ]);
    assert!(
        !ok && stderr.contains("calibration needs at least 3"),
        "{stderr}"
    );
}

#[test]
fn live_calibration_on_the_virtual_camera_finds_its_lens() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cam1.yaml");
    let child = Command::new(SPOTTER)
        .args([
            "calibrate-intrinsics",
            "--source",
            "sim:cam1",
            "--board",
            "8x5",
            "--square-mm",
            "30",
            "--views",
            "20",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&child.stderr);
    assert!(child.status.success(), "{stderr}");
    assert!(stderr.contains("20/20 views"), "{stderr}");
    let (_, found) = read_camera_info(&out).unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    let truth = rig.camera("cam1").unwrap().intrinsics;
    assert!(
        (found.fx / truth.fx - 1.0).abs() < 0.002,
        "fx {} vs {}",
        found.fx,
        truth.fx
    );
    assert!(
        (found.fy / truth.fy - 1.0).abs() < 0.002,
        "fy {} vs {}",
        found.fy,
        truth.fy
    );
    assert!(
        (found.cx - truth.cx).abs() < 1.0,
        "cx {} vs {}",
        found.cx,
        truth.cx
    );
    assert!(
        (found.cy - truth.cy).abs() < 1.0,
        "cy {} vs {}",
        found.cy,
        truth.cy
    );
}

/// The floor target seen from all around it: eight directions, two heights
/// and distances, three lenses (the Pi v2's mild distortion, none, and a
/// wide room-corner lens with strong barrel distortion, k1 -0.28), each
/// camera rolled a little. OpenCV reports the corners in whatever reading
/// suits the view (as found, turned by 180 degrees, or mirrored in one
/// axis); every view must give its true pose.
#[test]
fn the_floor_target_gives_the_true_pose_from_every_side_and_lens() {
    use mimikry_geometry::{Camera, Intrinsics, STUDIO_CENTRE_M};
    use spotter::calib::{BoardSpec, estimate_pose};
    let board = BoardSpec::parse("11x8", 121.0).unwrap();
    let lenses = [
        ("pi-v2", 1640, 1232, 1300.0, [0.15, -0.3, 0.0, 0.0, 0.0]),
        ("pinhole", 1280, 720, 900.0, [0.0; 5]),
        (
            "room-corner",
            1280,
            720,
            760.0,
            [-0.28, 0.09, 0.0, 0.0, -0.012],
        ),
    ];
    let centre = nalgebra::Point3::new(STUDIO_CENTRE_M[0], STUDIO_CENTRE_M[1], 0.0);
    let (mut views, mut worst_mm, mut worst_deg) = (0, 0.0f64, 0.0f64);
    for (lens, w, h, f, distortion) in lenses {
        let intrinsics = Intrinsics {
            width_px: w,
            height_px: h,
            fx: f,
            fy: f,
            cx: f64::from(w) / 2.0 - 3.5,
            cy: f64::from(h) / 2.0 + 2.0,
            distortion,
        };
        for step in 0..8u32 {
            for (height_m, distance_m) in [(2.45, 3.5), (1.6, 2.4)] {
                let yaw = f64::from(step) * std::f64::consts::FRAC_PI_4 + 0.2;
                let position = centre
                    + nalgebra::Vector3::new(
                        distance_m * yaw.cos(),
                        distance_m * yaw.sin(),
                        height_m,
                    );
                let roll = 0.05 * f64::from(step % 3) - 0.05;
                let camera = Camera::looking_at(lens, intrinsics, position, centre, roll).unwrap();
                let mut rng = rng_for(11, u64::from(step), views);
                let image =
                    render_board(&camera, &Board::FLOOR, &BoardOptions::default(), &mut rng)
                        .unwrap();
                let what = format!("{lens}, {:.0} deg, {height_m} m high", yaw.to_degrees());
                let found = estimate_pose(&image.view(), &intrinsics, &board)
                    .unwrap_or_else(|e| panic!("{what}: {e}"));
                let truth = camera.world_from_camera();
                let mm = (found.world_from_camera.translation.vector - truth.translation.vector)
                    .norm()
                    * 1000.0;
                let deg = found
                    .world_from_camera
                    .rotation
                    .angle_to(&truth.rotation)
                    .to_degrees();
                // Measured: at worst 1.49 mm and 0.020 deg over the 48 views.
                assert!(mm <= 3.0 && deg <= 0.04, "{what}: {mm:.2} mm, {deg:.3} deg");
                worst_mm = worst_mm.max(mm);
                worst_deg = worst_deg.max(deg);
                views += 1;
            }
        }
    }
    println!("{views} views: worst centre error {worst_mm:.2} mm, orientation {worst_deg:.4} deg");
}
