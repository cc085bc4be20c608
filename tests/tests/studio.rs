//! The whole studio at image level, every process the real binary: six
//! `spotter run` processes with the `sim:` source render their camera's
//! frames, find the markers and estimate their poses from the rendered
//! floor target; `beholder run` triggers them, matches the T-pose and
//! tracks; `beholder send` drives it as the mimic's buttons would; a plain
//! subscriber compares the joints with the virtual studio's truth.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mimikry_demo::percentile;
use mimikry_protocol::{DecodeLimits, JOINT_NAMES, Message, TrackingState, decode};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{KillOnDrop, beholder_network_toml, binary};

const BASE: u16 = 17230;
/// The take's frame rate: how far the actor moves from frame to frame.
const FPS: f64 = 30.0;
/// Triggers per second: slow motion, so six debug-built spotters that each
/// render a 2 MB frame keep up on two cores (timing is the latency test's
/// business, not this one's).
const TRIGGER_HZ: f64 = 10.0;
/// Long enough to still stand in the T-pose when matching starts.
const TPOSE_FRAMES: u32 = 150;

fn write_configs(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let beholder = dir.join("beholder.toml");
    std::fs::write(
        &beholder,
        format!(
            "{}[timing]\ntrigger_rate_hz = {TRIGGER_HZ}\nframe_deadline_ms = 80.0\n",
            beholder_network_toml(BASE)
        ),
    )
    .unwrap();
    // One file for every camera; `--id` and `--name` tell them apart.
    let spotter = dir.join("spotter.toml");
    std::fs::write(
        &spotter,
        format!(
            "source = \"sim:\"\n[network]\nrays_connect = \"tcp://127.0.0.1:{}\"\n\
             commands_connect = \"tcp://127.0.0.1:{}\"\n[leds]\nkind = \"none\"\n\
             [sim]\nmotion = \"builtin:walk\"\nfps = {FPS}\ntpose_frames = {TPOSE_FRAMES}\n",
            BASE,
            BASE + 1
        ),
    )
    .unwrap();
    (beholder, spotter)
}

fn send(args: &[&str]) -> String {
    let out = Command::new(binary("beholder"))
        .arg("send")
        .args(args)
        .args([
            "--control",
            &format!("tcp://127.0.0.1:{}", BASE + 2),
            "--output",
            &format!("tcp://127.0.0.1:{}", BASE + 3),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "beholder send {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

#[test]
fn six_rendering_spotters_estimate_their_poses_and_the_beholder_tracks() {
    let dir = tempfile::tempdir().unwrap();
    let (beholder_cfg, spotter_cfg) = write_configs(dir.path());
    let mut children = Vec::new();
    children.push(KillOnDrop::new(
        Command::new(binary("beholder"))
            .current_dir(dir.path())
            .args(["run", "--config", beholder_cfg.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    ));
    for i in 1..=6 {
        children.push(KillOnDrop::new(
            Command::new(binary("spotter"))
                .current_dir(dir.path())
                .args(["run", "--config", spotter_cfg.to_str().unwrap()])
                .args(["--id", &i.to_string(), "--name", &format!("cam{i}")])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        ));
    }
    let ctx = zmq::Context::new();
    let output = ctx.socket(zmq::SUB).unwrap();
    output.set_subscribe(b"").unwrap();
    output
        .connect(&format!("tcp://127.0.0.1:{}", BASE + 3))
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));

    // Pose estimation: every spotter acknowledges, then reports calibrated.
    let acks = send(&["estimate-pose"]);
    let spotters_acked = (1..=6)
        .filter(|i| acks.contains(&format!("spotter {i}")))
        .count();
    assert_eq!(spotters_acked, 6, "{acks}");
    let limits = DecodeLimits::default();
    let mut calibrated = [false; 6];
    let until = Instant::now() + Duration::from_secs(60);
    while calibrated.iter().any(|c| !c) {
        assert!(
            Instant::now() < until,
            "spotters calibrated: {calibrated:?}"
        );
        if output.poll(zmq::POLLIN, 100).unwrap() == 0 {
            continue;
        }
        let env = decode(&output.recv_bytes(0).unwrap(), &limits).unwrap();
        if let Message::Status(s) = &env.message
            && s.daemon == mimikry_protocol::DaemonKind::Spotter
            && (1..=6).contains(&env.spotter_id)
        {
            calibrated[env.spotter_id as usize - 1] |= s.calibrated;
        }
    }

    // Matching (the looped take comes back to its T-pose), then tracking.
    let acks = send(&["match-model"]);
    assert!(acks.contains("acknowledged by beholder"), "{acks}");
    let motion = Motion::load(
        "builtin:walk",
        None,
        MotionOptions {
            fps: FPS,
            tpose_frames: TPOSE_FRAMES,
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let period = motion.natural_frames();
    let (mut errors, mut frames, mut tracked, mut wrong) = (Vec::new(), 0u64, 0u64, 0u64);
    let mut first_tracked = None;
    let until = Instant::now() + Duration::from_secs(45);
    while Instant::now() < until {
        if output.poll(zmq::POLLIN, 100).unwrap() == 0 {
            continue;
        }
        let env = decode(&output.recv_bytes(0).unwrap(), &limits).unwrap();
        let Message::Joints(j) = env.message else {
            continue;
        };
        frames += 1;
        if j.state != TrackingState::Tracking {
            continue;
        }
        first_tracked.get_or_insert(env.frame);
        // Right after the take starts again the virtual actor jumps back to
        // its first place, which no real actor does: not scored.
        let k = env.frame % period;
        if k < 30 {
            continue;
        }
        tracked += 1;
        let truth = motion.markers_at_frame(k);
        let mut frame_wrong = false;
        for (n, s) in j.joints.iter().enumerate() {
            if !s.measured {
                continue;
            }
            let e = (nalgebra::Point3::from(s.position_m) - truth[n]).norm() * 1000.0;
            // A joint nearer another joint's truth than its own is mislabelled.
            let nearest = truth
                .iter()
                .enumerate()
                .min_by(|a, b| {
                    let da = (nalgebra::Point3::from(s.position_m) - a.1).norm();
                    let db = (nalgebra::Point3::from(s.position_m) - b.1).norm();
                    da.total_cmp(&db)
                })
                .map(|(i, _)| i);
            if nearest != Some(n) {
                frame_wrong = true;
                eprintln!("frame {}: {} labelled wrongly", env.frame, JOINT_NAMES[n]);
            }
            errors.push(e);
        }
        wrong += u64::from(frame_wrong);
    }
    assert!(
        tracked > 300,
        "{tracked} tracked frames of {frames} (first {first_tracked:?})"
    );
    errors.sort_by(f64::total_cmp);
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let p99 = percentile(&errors, 0.99);
    let max = errors[errors.len() - 1];
    let right = 1.0 - wrong as f64 / tracked as f64;
    println!(
        "{frames} frames, {tracked} tracked and scored (first tracked frame {first_tracked:?}): \
         RMS {rms:.2} mm, p99 {p99:.2} mm, max {max:.2} mm, labels right {:.2} %",
        right * 100.0
    );
    // Measured (2-core Xeon VM, two runs): RMS 0.23 mm, p99 0.31 to 0.34
    // mm, max 4.76 to 4.8 mm; held at about 2x (1.7x the max) for a shared
    // machine.
    assert!(rms <= 0.45, "RMS {rms:.2} mm");
    assert!(p99 <= 0.7, "p99 {p99:.2} mm");
    assert!(max <= 8.0, "max {max:.2} mm");
    assert!(right >= 0.999, "labels right {:.2} %", right * 100.0);

    // The cameras layer: nothing of it before it is asked for, then every
    // spotter's pose, where the rig has the camera.
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let mut poses = std::collections::BTreeMap::new();
    let drain = |window: Duration, poses: &mut std::collections::BTreeMap<u16, [f64; 3]>| {
        let until = Instant::now() + window;
        while Instant::now() < until {
            if output.poll(zmq::POLLIN, 50).unwrap() == 0 {
                continue;
            }
            let env = decode(&output.recv_bytes(0).unwrap(), &limits).unwrap();
            if let Message::CameraPose(p) = env.message {
                poses.insert(env.spotter_id, p.centre_m);
            }
        }
    };
    drain(Duration::from_millis(1500), &mut poses);
    assert!(
        poses.is_empty(),
        "camera poses before the layer is on: {poses:?}"
    );
    send(&["debug-data", "--cameras"]);
    drain(Duration::from_millis(2500), &mut poses);
    assert_eq!(poses.len(), 6, "camera poses of {:?}", poses.keys());
    for (id, c) in &poses {
        let truth = rig.camera(&format!("cam{id}")).unwrap().centre_m();
        let d = (nalgebra::Point3::from(*c) - truth).norm() * 1000.0;
        assert!(
            d < 5.0,
            "spotter {id}: pose centre {d:.2} mm from the rig's"
        );
    }

    // Shutdown reaches every process.
    send(&["shutdown", "--wait", "0.5"]);
    let until = Instant::now() + Duration::from_secs(5);
    for c in &mut children {
        while c.child().try_wait().unwrap().is_none() {
            assert!(Instant::now() < until, "a process ignored Shutdown");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}
