//! The beholder's VMC stream (OSC over UDP) read by an independent
//! receiver: `tests/python/vmc_receiver.py` (python-osc) listens while
//! `beholder run --replay` plays a virtual-studio take, and checks bone
//! names, unit quaternions, bone offsets and the root's height.

use std::process::{Command, Stdio};

use mimikry_sim::rays::{RayOptions, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{KillOnDrop, beholder_network_toml, binary, python};

#[test]
fn a_vmc_receiver_gets_the_humanoid_bones_at_the_capture_rate() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let rig = mimikry_geometry::Rig::load("builtin:ring6").expect("ring6");
    let motion = Motion::load("builtin:wave", None, MotionOptions::default()).expect("wave");
    let rec = dir.path().join("wave.mrec");
    let truth = dir.path().join("truth.csv");
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, Some(600), &options, &rec, &truth).expect("a recording");
    let (base, vmc_port) = (17240, 17249);
    let cfg = dir.path().join("beholder.toml");
    std::fs::write(
        &cfg,
        format!(
            "{}[streaming]\nvmc_target = \"127.0.0.1:{vmc_port}\"\n",
            beholder_network_toml(base)
        ),
    )
    .expect("config written");
    let mut receiver = KillOnDrop::new(
        Command::new(python())
            .arg(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/python/vmc_receiver.py"
            ))
            .args([&vmc_port.to_string(), "6", "200"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("Python runs (set MIMIKRY_PYTHON to one with python-osc, or run .ci/run)"),
    );
    // Let the receiver bind before the stream starts.
    std::thread::sleep(std::time::Duration::from_millis(700));
    let _beholder = KillOnDrop::new(
        Command::new(binary("beholder"))
            .arg("run")
            .arg("--config")
            .arg(&cfg)
            .arg("--replay")
            .arg(&rec)
            .args(["--loop", "--match-on-start", "--seconds", "10"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("beholder starts"),
    );
    let out = receiver
        .take()
        .wait_with_output()
        .expect("the receiver ends");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
