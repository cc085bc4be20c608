//! The wand calibration end to end, every process the real binary:
//! `mimikry-sim wand` records ring6's spotters watching the L-frame and a
//! 60 s wave at 60 Hz with 0.2 px noise; `beholder calibrate-wand` solves
//! it; the pose files it writes are read back and compared with the rig's
//! truth, and by an independent reader (`tests/python/check_wand_poses.py`:
//! the true poses built from the rig's positions and look-at points in
//! Python, a grid through the volume projected with OpenCV through both),
//! a second run keeps the first's files in `previous/` and reports how far
//! each camera moved, bad input gives one clear error, and an L-frame
//! whose marker centres sit 25 mm above the floor, told its height, puts
//! the floor at z = 0 (not told, every camera 25 mm low). Live: spotters
//! without a pose, told `Wand { on: true }`, send their blobs' pixels and
//! the beholder records them; and the beholder's live wand calibration
//! (the mimic's window) collects, solves, saves and sends the poses.

use std::path::{Path, PathBuf};
use std::process::Command;

use mimikry_geometry::{PoseFile, Rig};
use mimikry_system_tests::{binary, run_checker, run_ok};

mod recorded_spotters;

/// `beholder calibrate-wand` with `extra` arguments; its stdout.
fn calibrate(recording: &Path, intrinsics: &Path, out: &Path, extra: &[&str]) -> String {
    let output = run_ok(
        Command::new(binary("beholder"))
            .arg("calibrate-wand")
            .arg(recording)
            .arg("--intrinsics")
            .arg(intrinsics)
            .arg("--out")
            .arg(out)
            .args(extra),
    );
    let stdout = String::from_utf8_lossy(&output.stdout).to_string();
    println!("{stdout}");
    stdout
}

/// Records a wand take with `mimikry-sim wand ARGS` into `dir`:
/// `dir/wand.mrec` and each camera's intrinsics in `dir/intrinsics`.
fn record_wave(dir: &Path, args: &[&str]) -> (PathBuf, PathBuf) {
    let recording = dir.join("wand.mrec");
    let intrinsics = dir.join("intrinsics");
    run_ok(
        Command::new(binary("mimikry-sim"))
            .arg("wand")
            .args(args)
            .arg("--out")
            .arg(&recording)
            .arg("--intrinsics")
            .arg(&intrinsics),
    );
    (recording, intrinsics)
}

/// Records ring6's wave for `seconds` with 0.2 px of noise and `seed`,
/// with `extra` arguments of `mimikry-sim wand`, into `dir`.
fn ring6_wave(dir: &Path, seconds: &str, seed: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let mut args = vec![
        "--rig",
        "builtin:ring6",
        "--seconds",
        seconds,
        "--noise-px",
        "0.2",
        "--seed",
        seed,
    ];
    args.extend_from_slice(extra);
    record_wave(dir, &args)
}

/// `calibrate-wand`'s grade, first on its output, is Excellent or better.
fn assert_excellent(stdout: &str) {
    assert!(
        stdout.starts_with("Excellent") || stdout.starts_with("Exceptional"),
        "{stdout}"
    );
}

/// Every camera within a millimetre and a hundredth of a degree of the
/// truth: `(mm, deg)` of the worst.
fn assert_within_a_millimetre((mm, deg): (f64, f64)) {
    assert!(mm <= 1.0 && deg <= 0.01, "worst {mm:.3} mm, {deg:.5} deg");
}

/// The worst camera of the pose files in `out` against `rig`'s truth:
/// centre mm, orientation degrees.
fn worst_pose_error(rig: &Rig, out: &Path) -> (f64, f64) {
    worst_pose_error_of(rig, out, "wand 0,150,500")
}

/// [`worst_pose_error`] of pose files whose source is `board`.
fn worst_pose_error_of(rig: &Rig, out: &Path, board: &str) -> (f64, f64) {
    let mut worst = (0.0f64, 0.0f64);
    for camera in rig.cameras() {
        let path = out.join(format!("{}.pose.toml", camera.name));
        let pose = PoseFile::read(&path).expect("a pose file");
        let found = pose.world_from_camera().expect("a pose");
        let truth = camera.world_from_camera();
        let centre_mm = 1000.0 * (found.translation.vector - truth.translation.vector).norm();
        let angle_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
        println!(
            "{}: {centre_mm:.3} mm, {angle_deg:.5} deg, {:.3} px RMS",
            camera.name, pose.reprojection_rms_px
        );
        assert_eq!(pose.board, board);
        worst = (worst.0.max(centre_mm), worst.1.max(angle_deg));
    }
    worst
}

#[test]
fn free_running_pi_cameras_with_their_own_clocks_are_calibrated_from_views_brought_to_one_instant()
{
    // Pi v2 cameras at 40 Hz (rolling shutter, each its own phase, clocks
    // up to 20 ms apart), the beholder triggering at 60 Hz.
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (recording, intrinsics) = ring6_wave(
        dir.path(),
        "60",
        "7",
        &[
            "--timing",
            "pi-v2",
            "--camera-fps",
            "40",
            "--clock-offset-ms",
            "20",
        ],
    );
    let out = dir.path().join("calibration");
    let stdout = calibrate(&recording, &intrinsics, &out, &[]);
    assert!(
        stdout.contains("brought to common instants by the cameras' exposure times"),
        "{stdout}"
    );
    assert_excellent(&stdout);
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let (mm, deg) = worst_pose_error(&rig, &out);
    println!("free-running Pi v2: worst camera {mm:.3} mm, {deg:.5} deg");
    assert_within_a_millimetre((mm, deg));
}

#[test]
fn a_single_waved_marker_calibrates_ring6_with_the_l_frames_scale() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (recording, intrinsics) = ring6_wave(dir.path(), "60", "9", &["--wand-mm", "0"]);
    let out = dir.path().join("calibration");
    let stdout = calibrate(&recording, &intrinsics, &out, &["--wand-mm", "0"]);
    assert!(stdout.contains("a single marker (no length)"), "{stdout}");
    assert_excellent(&stdout);
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let (mm, deg) = worst_pose_error_of(&rig, &out, "single marker");
    // Measured 0.29 mm, 0.0037 deg (the L-frame sets the scale).
    println!("single marker: worst camera {mm:.3} mm, {deg:.5} deg");
    assert_within_a_millimetre((mm, deg));
}

#[test]
fn a_recorded_wave_calibrates_ring6_within_a_millimetre_and_a_hundredth_of_a_degree() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (recording, intrinsics) = ring6_wave(dir.path(), "60", "7", &[]);
    let out = dir.path().join("calibration");
    let stdout = calibrate(&recording, &intrinsics, &out, &[]);
    assert_excellent(&stdout);
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let worst = worst_pose_error(&rig, &out);
    assert_within_a_millimetre(worst);
    let rig_toml = dir.path().join("rig.toml");
    std::fs::write(&rig_toml, rig.to_toml()).expect("rig written");
    let checked = run_checker(
        "check_wand_poses.py",
        [
            rig_toml.as_os_str(),
            out.as_os_str(),
            intrinsics.as_os_str(),
        ],
    );
    let line = String::from_utf8_lossy(&checked.stdout).to_string();
    println!("OpenCV: worst centre mm, angle deg, px over the volume: {line}");
    assert!(
        checked.status.success(),
        "{line}{}",
        String::from_utf8_lossy(&checked.stderr)
    );
    let worst_px: f64 = line
        .split_whitespace()
        .nth(2)
        .and_then(|v| v.parse().ok())
        .expect("three numbers");
    assert!(worst_px <= 0.3, "{line}");
    let report = std::fs::read_to_string(out.join("report.toml")).expect("report.toml");
    assert!(report.contains("world_frame = \"l_frame\""), "{report}");

    // Again: the first calibration moves to previous/, the report compares.
    let stdout = calibrate(&recording, &intrinsics, &out, &[]);
    for camera in rig.cameras() {
        assert!(
            out.join("previous")
                .join(format!("{}.pose.toml", camera.name))
                .exists()
        );
    }
    assert!(out.join("previous/report.toml").exists());
    let moved: Vec<f64> = stdout
        .lines()
        .filter_map(|l| l.split(", moved ").nth(1))
        .filter_map(|rest| rest.split(' ').next()?.parse().ok())
        .collect();
    assert_eq!(moved.len(), 6, "{stdout}");
    assert!(moved.iter().all(|mm| *mm < 0.01), "{moved:?}");
}

#[test]
fn a_missing_intrinsics_file_a_take_without_the_l_frame_and_a_bad_wand_are_one_clear_error_each() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (recording, intrinsics) =
        record_wave(dir.path(), &["--rig", "builtin:ring4", "--seconds", "5"]);
    // A take that does not start with the L-frame (an actor's walk).
    let walk = dir.path().join("walk.mrec");
    run_ok(
        Command::new(binary("mimikry-sim"))
            .args([
                "rays",
                "--rig",
                "builtin:ring4",
                "--motion",
                "builtin:walk",
                "--frames",
                "30",
            ])
            .arg("--out")
            .arg(&walk)
            .arg("--truth")
            .arg(dir.path().join("truth.csv")),
    );
    let output = Command::new(binary("beholder"))
        .arg("calibrate-wand")
        .arg(&walk)
        .arg("--intrinsics")
        .arg(&intrinsics)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .expect("beholder runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("L-frame") && stderr.contains("walk.mrec"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        !dir.path().join("out").exists(),
        "nothing written on an error"
    );

    std::fs::remove_file(intrinsics.join("cam3.yaml")).expect("removed");
    let output = Command::new(binary("beholder"))
        .arg("calibrate-wand")
        .arg(&recording)
        .arg("--intrinsics")
        .arg(&intrinsics)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .expect("beholder runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("cam3.yaml") && stderr.contains("spotter 3"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    for bad in ["0,250,500", "0,150"] {
        let output = Command::new(binary("beholder"))
            .arg("calibrate-wand")
            .arg(&recording)
            .args(["--intrinsics", "x", "--out", "y", "--wand-mm", bad])
            .output()
            .expect("beholder runs");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains("--wand-mm") && stderr.contains("wand:"),
            "{stderr}"
        );
    }
}

/// Each camera's centre in the pose files in `out` minus its centre in
/// `rig`, mm, and the worst orientation error, degrees.
fn centre_offsets_mm(rig: &Rig, out: &Path) -> (Vec<nalgebra::Vector3<f64>>, f64) {
    let mut worst_deg = 0.0f64;
    let offsets = rig
        .cameras()
        .iter()
        .map(|camera| {
            let pose = PoseFile::read(&out.join(format!("{}.pose.toml", camera.name)))
                .expect("a pose file");
            let found = pose.world_from_camera().expect("a pose");
            let truth = camera.world_from_camera();
            worst_deg = worst_deg.max(found.rotation.angle_to(&truth.rotation).to_degrees());
            1000.0 * (found.translation.vector - truth.translation.vector)
        })
        .collect();
    (offsets, worst_deg)
}

/// The L-frame's marker centres 25 mm above the floor (a 20 mm marker on a
/// 15 mm frame): told so, `calibrate-wand` puts every camera where the rig
/// has it; not told, every camera comes out 25 mm low (the centres' plane
/// taken as the floor). A bad height is one clear error naming the flag.
#[test]
fn an_l_frame_whose_markers_sit_25_mm_up_is_told_its_height_and_the_floor_is_the_floor() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let (recording, intrinsics) =
        ring6_wave(dir.path(), "30", "13", &["--l-frame-height-mm", "25"]);
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let told = dir.path().join("told");
    let stdout = calibrate(
        &recording,
        &intrinsics,
        &told,
        &["--l-frame-height-mm", "25"],
    );
    assert!(
        stdout.contains("the floor 25 mm below its marker centres"),
        "{stdout}"
    );
    let (offsets, deg) = centre_offsets_mm(&rig, &told);
    let worst = offsets.iter().map(|o| o.norm()).fold(0.0, f64::max);
    // Measured 0.27 mm, 0.0062 deg; not told, every camera 24.89 to
    // 25.11 mm low and at most 0.28 mm off sideways.
    println!("told 25 mm: worst camera centre {worst:.3} mm, {deg:.5} deg");
    assert_within_a_millimetre((worst, deg));
    let report = std::fs::read_to_string(told.join("report.toml")).expect("report.toml");
    assert!(report.contains("l_frame_height_mm = 25.0"), "{report}");

    let not_told = dir.path().join("not_told");
    calibrate(&recording, &intrinsics, &not_told, &[]);
    let (low, low_deg) = centre_offsets_mm(&rig, &not_told);
    for (camera, o) in rig.cameras().iter().zip(&low) {
        println!(
            "not told: {} off by ({:.3}, {:.3}, {:.3}) mm",
            camera.name, o.x, o.y, o.z
        );
        assert!(
            (o.z + 25.0).abs() <= 1.0 && o.xy().norm() <= 1.0,
            "{}: ({:.3}, {:.3}, {:.3}) mm",
            camera.name,
            o.x,
            o.y,
            o.z
        );
    }
    assert!(low_deg <= 0.01, "{low_deg:.5} deg");

    for bad in ["-5", "NaN", "600"] {
        let output = Command::new(binary("beholder"))
            .arg("calibrate-wand")
            .arg(&recording)
            .args([
                "--intrinsics",
                "x",
                "--out",
                "y",
                "--l-frame-height-mm",
                bad,
            ])
            .output()
            .expect("beholder runs");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{bad}: {stderr}");
        assert!(stderr.contains("--l-frame-height-mm"), "{bad}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{bad}: {stderr}");
    }
}

#[test]
fn spotters_without_a_pose_send_their_pixels_while_wanding_and_the_beholder_records_them() {
    use mimikry_protocol::{CommandAction, RecordingKind};
    use mimikry_system_tests::Studio;
    use std::time::{Duration, Instant};

    let studio = Studio::start(17350, 4, 30.0, "[recording]\ndirectory = \"recordings\"\n");
    // Every spotter acknowledges the wand mode once it has registered.
    let start = Instant::now();
    loop {
        let acks = studio.send(CommandAction::Wand { on: true });
        let spotters = acks.iter().filter(|a| a.spotter_id != 0).count();
        if spotters == 4 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "{spotters} of 4 spotters acknowledged"
        );
    }
    studio.send(CommandAction::StartRecording {
        what: RecordingKind::Rays,
    });
    std::thread::sleep(Duration::from_secs(2));
    studio.send(CommandAction::StopRecording {
        what: RecordingKind::Rays,
    });
    studio.send(CommandAction::Wand { on: false });
    let dir = studio.dir.path().join("recordings");
    let file = std::fs::read_dir(&dir)
        .expect("the recordings directory")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "mrec"))
        .expect("a recording");
    let blobs =
        mimikry_replay::blobs::recorded_blobs(&file, mimikry_recording::ReadOptions::default())
            .expect("the recording reads");
    let rig = Rig::load("builtin:ring4").expect("ring4");
    let mut per_spotter = [0usize; 4];
    for frame in &blobs.frames {
        for (id, pixels) in &frame.blobs_px {
            let k = rig.cameras()[usize::from(*id) - 1].intrinsics;
            assert!(
                pixels.iter().all(|p| p[0] >= 0.0
                    && p[1] >= 0.0
                    && p[0] < f64::from(k.width_px)
                    && p[1] < f64::from(k.height_px)),
                "spotter {id} sent pixels off its image: {pixels:?}"
            );
            per_spotter[usize::from(*id) - 1] += pixels.len();
        }
    }
    println!(
        "{} frames recorded, blobs per spotter {per_spotter:?}, names {:?}",
        blobs.frames.len(),
        blobs.names
    );
    assert!(blobs.frames.len() >= 30, "{} frames", blobs.frames.len());
    // The walk's 13 markers, most of them seen by every camera.
    assert!(per_spotter.iter().all(|n| *n >= 30 * 8), "{per_spotter:?}");
    assert_eq!(blobs.names.len(), 4, "{:?}", blobs.names);
}

/// The beholder's live wand calibration, as the mimic's window drives it:
/// started, the spotters told to send their blobs; the recorded L-frame
/// and a 30 s wave of ring6's spotters pushed to it as they sent them;
/// the coverage told while collecting; stopped and solved with the
/// `[wand]` intrinsics; accepted: pose files in `[wand] out_dir` within
/// 1 mm and 0.01 deg of the truth, and each spotter sent its pose.
#[test]
fn a_live_wand_calibration_collects_solves_saves_and_sends_each_spotter_its_pose() {
    use mimikry_protocol::{CommandAction, Message, WandPhase, WandProgress, WandStep};
    use mimikry_system_tests::Studio;
    use std::sync::atomic::AtomicBool;
    use std::time::Duration;

    let studio = Studio::start_beholder_only(
        17360,
        6,
        60.0,
        "[wand]\nintrinsics_dir = \"intrinsics\"\nout_dir = \"calibration\"\n",
    );
    let (recording, _) = ring6_wave(studio.dir.path(), "30", "11", &[]);
    let ctx = zmq::Context::new();
    let commands = ctx.socket(zmq::SUB).expect("a SUB socket");
    commands.set_subscribe(b"").expect("subscribe");
    commands.connect(&studio.port(1)).expect("connect");
    let step = |s: WandStep| {
        let acks = studio.send(CommandAction::WandCalibration { step: s });
        assert!(acks.iter().any(|a| a.spotter_id == 0), "{s:?}: {acks:?}");
    };
    let progress = |r: &mimikry_system_tests::Received| match &r.envelope.message {
        Message::WandProgress(p) => Some(p.clone()),
        _ => None,
    };
    step(WandStep::Start);
    // The start reaches the spotters as the wand mode.
    let mut told = false;
    while let Ok(bytes) = commands.recv_bytes(zmq::DONTWAIT) {
        if let Ok(env) = mimikry_protocol::decode(&bytes, &Default::default())
            && let Message::Command(c) = env.message
        {
            told |= c.action == CommandAction::Wand { on: true };
        }
    }
    assert!(told, "the spotters were told to send their blobs");
    let stop = AtomicBool::new(false);
    let pushed = push_spotters(&studio.port(0), &recording, &stop);
    println!("{pushed} messages pushed");
    // What was published while pushing is old news.
    while studio.next(Duration::from_millis(20)).is_some() {}
    // While collecting, every camera's views and coverage are told.
    let mut last: Option<WandProgress> = None;
    studio.wait_for(
        "a progress with every camera",
        Duration::from_secs(10),
        |r| {
            if let Some(p) = progress(r) {
                let done = p.phase == WandPhase::Collecting && p.cameras.len() == 6;
                last = Some(p);
                return done;
            }
            false
        },
    );
    let collecting = last.expect("progress");
    for c in &collecting.cameras {
        let covered = c.coverage.iter().filter(|n| **n > 0).count();
        println!(
            "{}: {} views, {covered} of {} cells",
            c.name,
            c.views,
            c.coverage.len()
        );
        assert!(c.views > 500, "{}: {} views", c.name, c.views);
        assert!(
            covered * 2 > c.coverage.len(),
            "{}: {covered} cells",
            c.name
        );
    }
    step(WandStep::Stop);
    let mut solved = None;
    studio.wait_for("the solve", Duration::from_secs(120), |r| {
        if let Some(p) = progress(r)
            && matches!(p.phase, WandPhase::Solved | WandPhase::Failed)
        {
            solved = Some(p);
            return true;
        }
        false
    });
    let solved = solved.expect("solved");
    println!(
        "{:?} {:?}: ray {:?} mm, wand {:?} mm, {:?} samples ({})",
        solved.phase,
        solved.grade,
        solved.mean_ray_error_mm,
        solved.wand_length_rms_mm,
        solved.samples_used,
        solved.message.as_deref().unwrap_or("")
    );
    assert_eq!(solved.phase, WandPhase::Solved, "{:?}", solved.message);
    // 0.2 px of noise puts the wand-length RMS near 0.5 mm, Excellent's
    // limit: Great or better.
    assert!(
        matches!(
            solved.grade.as_deref(),
            Some("Great" | "Excellent" | "Exceptional")
        ),
        "{:?}",
        solved.grade
    );
    assert!(
        !studio.dir.path().join("calibration").exists(),
        "nothing saved before accept"
    );
    step(WandStep::Accept);
    studio.wait_for("accepted", Duration::from_secs(10), |r| {
        progress(r).is_some_and(|p| p.phase == WandPhase::Accepted)
    });
    let rig = Rig::load("builtin:ring6").expect("ring6");
    let mut worst = (0.0f64, 0.0f64);
    let mut sent = std::collections::BTreeMap::new();
    let start = std::time::Instant::now();
    while sent.len() < 6 && start.elapsed() < Duration::from_secs(5) {
        if commands.poll(zmq::POLLIN, 100).unwrap_or(0) == 0 {
            continue;
        }
        let bytes = commands.recv_bytes(0).expect("a command");
        if let Ok(env) = mimikry_protocol::decode(&bytes, &Default::default())
            && let Message::Command(c) = env.message
            && let CommandAction::SetPose { pose } = c.action
        {
            sent.insert(env.spotter_id, pose);
        }
    }
    assert_eq!(sent.len(), 6, "every spotter is sent its pose: {sent:?}");
    for (i, camera) in rig.cameras().iter().enumerate() {
        let path = studio
            .dir
            .path()
            .join("calibration")
            .join(format!("{}.pose.toml", camera.name));
        let found = PoseFile::read(&path)
            .expect("a pose file")
            .world_from_camera()
            .expect("a pose");
        let truth = camera.world_from_camera();
        let centre_mm = 1000.0 * (found.translation.vector - truth.translation.vector).norm();
        let angle_deg = found.rotation.angle_to(&truth.rotation).to_degrees();
        println!("{}: {centre_mm:.3} mm, {angle_deg:.5} deg", camera.name);
        worst = (worst.0.max(centre_mm), worst.1.max(angle_deg));
        let pose = &sent[&(i as u16 + 1)];
        let centre = nalgebra::Vector3::from(pose.centre_m);
        assert!(
            (centre - found.translation.vector).norm() < 1e-9,
            "{pose:?}"
        );
        assert_eq!(pose.source, "wand 0,150,500");
        // The refined lens goes with it.
        let lens = pose.lens.expect("the refined lens sent");
        let own = camera.intrinsics;
        assert!(
            (lens.focal_px[0] / own.fx - 1.0).abs() < 0.001,
            "{lens:?} against {own:?}"
        );
    }
    assert_within_a_millimetre(worst);
    assert!(studio.dir.path().join("calibration/report.toml").exists());
    // Nothing was lost on the way: the offline solve of the same recording
    // gives the same poses.
    let offline = studio.dir.path().join("offline");
    calibrate(
        &recording,
        &studio.dir.path().join("intrinsics"),
        &offline,
        &[],
    );
    for camera in rig.cameras() {
        let read = |dir: &Path| {
            PoseFile::read(&dir.join(format!("{}.pose.toml", camera.name)))
                .expect("a pose file")
                .world_from_camera()
                .expect("a pose")
        };
        let (live, off) = (read(&studio.dir.path().join("calibration")), read(&offline));
        let mm = 1000.0 * (live.translation.vector - off.translation.vector).norm();
        assert!(mm < 1e-3, "{}: live and offline {mm} mm apart", camera.name);
    }
}

/// The recording's spotters, a frame every 2 ms (the beholder keeps
/// every frame's blobs whatever their pace).
fn push_spotters(endpoint: &str, recording: &Path, stop: &std::sync::atomic::AtomicBool) -> usize {
    recorded_spotters::push(
        endpoint,
        recording,
        std::time::Duration::from_millis(2),
        stop,
    )
}

/// A real spotter given its pose by SetPose (what an accepted live wand
/// calibration sends): it saves it as its pose file, says so and is
/// calibrated at once; a pose that is no rotation is refused and said.
#[test]
fn a_spotter_sent_its_pose_saves_it_and_uses_it_at_once_and_refuses_a_bad_one() {
    use mimikry_protocol::{CommandAction, DaemonKind, Message, SpotterPose};
    use mimikry_system_tests::Studio;
    use std::time::{Duration, Instant};

    let studio = Studio::start(17365, 4, 30.0, "");
    // Every spotter has registered once it acknowledges a command.
    let start = Instant::now();
    while studio
        .send(CommandAction::Wand { on: false })
        .iter()
        .filter(|a| a.spotter_id != 0)
        .count()
        < 4
    {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "spotters register"
        );
    }
    let rig = Rig::load("builtin:ring4").expect("ring4");
    let truth = rig.cameras()[0].world_from_camera();
    let q = truth.rotation.coords;
    let pose = SpotterPose {
        world_from_camera_rotation_xyzw: [q.x, q.y, q.z, q.w],
        centre_m: truth.translation.vector.into(),
        reprojection_rms_px: 0.12,
        source: "wand 0,150,500".into(),
        lens: None,
    };
    // Spotter 1 gets the lens the pose was solved for, a little longer in
    // focal length than its own.
    let own = rig.cameras()[0].intrinsics;
    let mut with_lens = pose.clone();
    with_lens.lens = Some(mimikry_protocol::SpotterLens {
        width_px: own.width_px,
        height_px: own.height_px,
        focal_px: [own.fx * 1.001, own.fy * 1.001],
        principal_point_px: [own.cx + 0.5, own.cy],
        distortion: own.distortion,
    });
    let send_to = |id: u16, pose: SpotterPose| {
        mimikry_daemon::send::send_command(
            &studio.port(2),
            &studio.port(3),
            id,
            CommandAction::SetPose { pose },
            Duration::from_secs(3),
        )
        .expect("sent")
    };
    let acks = send_to(1, with_lens);
    assert!(acks.iter().any(|a| a.spotter_id == 1), "{acks:?}");
    let mut bad = pose.clone();
    bad.world_from_camera_rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
    send_to(2, bad);
    let (mut good_said, mut bad_said) = (None, None);
    studio.wait_for("both spotters say", Duration::from_secs(10), |r| {
        if let Message::Status(st) = &r.envelope.message
            && st.daemon == DaemonKind::Spotter
        {
            let text = st.message.clone().unwrap_or_default();
            match r.envelope.spotter_id {
                1 if st.calibrated => good_said = Some(text),
                2 if text.contains("refused") => bad_said = Some((text, st.calibrated)),
                _ => {}
            }
        }
        good_said.is_some() && bad_said.is_some()
    });
    let good = good_said.expect("spotter 1's status");
    println!("spotter 1: {good}");
    assert!(
        good.contains("wand 0,150,500") && good.contains("lens saved to cam1.yaml"),
        "{good}"
    );
    let (_, lens) = mimikry_geometry::read_camera_info(&studio.dir.path().join("cam1.yaml"))
        .expect("the lens saved");
    assert!((lens.fx / own.fx - 1.001).abs() < 1e-12 && (lens.cx - own.cx - 0.5).abs() < 1e-12);
    let (bad, calibrated) = bad_said.expect("spotter 2's status");
    println!("spotter 2: {bad}");
    assert!(bad.contains("unit quaternion") && !calibrated, "{bad}");
    let saved = PoseFile::read(&studio.dir.path().join("cam1.pose.toml")).expect("saved");
    let found = saved.world_from_camera().expect("a pose");
    assert!((found.translation.vector - truth.translation.vector).norm() < 1e-9);
    assert!(found.rotation.angle_to(&truth.rotation) < 1e-9);
    assert_eq!(saved.board, "wand 0,150,500");
    assert!(!studio.dir.path().join("cam2.pose.toml").exists());
}
