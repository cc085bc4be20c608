//! The documented output stream, read by an independent client: the Python
//! example `tests/python/joints_client.py` (pyzmq) subscribes to a
//! `beholder run --replay` and prints the 13 joints of each frame.

use std::process::{Command, Stdio};

use mimikry_sim::rays::{RayOptions, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{KillOnDrop, beholder_network_toml, binary, python};

#[test]
fn python_client_prints_the_joints_of_a_replay() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let rig = mimikry_geometry::Rig::load("builtin:ring6").expect("ring6");
    let motion = Motion::load("builtin:wave", None, MotionOptions::default()).expect("wave");
    let rec = dir.path().join("wave.mrec");
    let truth = dir.path().join("truth.csv");
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, Some(300), &options, &rec, &truth).expect("a recording");
    let base = 17190;
    let cfg = dir.path().join("beholder.toml");
    std::fs::write(&cfg, beholder_network_toml(base)).expect("config written");
    let _beholder = KillOnDrop::new(
        Command::new(binary("beholder"))
            .arg("run")
            .arg("--config")
            .arg(&cfg)
            .arg("--replay")
            .arg(&rec)
            .args(["--loop", "--seconds", "20"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("beholder starts"),
    );
    let python = python();
    let client = concat!(env!("CARGO_MANIFEST_DIR"), "/python/joints_client.py");
    let out = Command::new(&python)
        .arg(client)
        .arg(format!("tcp://127.0.0.1:{}", base + 3))
        .args(["--frames", "120", "--timeout", "10"])
        .output()
        .expect("Python runs (set MIMIKRY_PYTHON to one with pyzmq, or run .ci/run)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "client failed: {}{}",
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 120);
    let mut tracked = 0;
    for line in &lines {
        let fields: Vec<&str> = line.split(' ').collect();
        assert_eq!(fields[0], "frame", "{line}");
        assert_eq!(fields.len(), 3 + 13, "{line}");
        for (cell, name) in fields[3..].iter().zip(mimikry_protocol::JOINT_NAMES) {
            assert!(cell.starts_with(&format!("{name}=")), "{line}");
        }
        if fields[2] == "tracking" {
            tracked += 1;
            // The head of a 1.75 m actor, in millimetres.
            let head_z: f64 = fields[3]
                .trim_end_matches('*')
                .rsplit(',')
                .next()
                .expect("z")
                .parse()
                .expect("a number");
            assert!((1500.0..1900.0).contains(&head_z), "{line}");
        }
    }
    assert!(tracked > 100, "{tracked} of 120 frames tracked");
}

/// `beholder keys` makes files that pyzmq's own certificate reader takes
/// and that work as CURVE keys in libzmq: a server with the beholder's
/// pair and pyzmq's allow list of the listed clients' keys receives from
/// each listed client and nothing from a removed one.
#[test]
fn python_reads_the_studio_keys_and_admits_only_the_listed_clients() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let keys = dir.path().join("keys");
    let beholder_keys = |args: &[&str]| {
        let out = mimikry_system_tests::run_ok(
            Command::new(binary("beholder"))
                .arg("keys")
                .args(args)
                .arg("--dir")
                .arg(&keys),
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    beholder_keys(&["init"]);
    beholder_keys(&["add", "cam1", "--role", "spotter"]);
    beholder_keys(&["add", "mimic", "--role", "operator"]);
    beholder_keys(&["add", "stranger", "--role", "viewer"]);
    beholder_keys(&["remove", "stranger"]);
    let listed = beholder_keys(&["list"]);
    let admitted: Vec<&str> = listed
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(admitted, ["cam1", "mimic"], "{listed}");
    let mut args = vec![keys.display().to_string(), "--admit".into()];
    args.extend(admitted.iter().map(|s| s.to_string()));
    args.extend(["--connect", "cam1", "mimic", "stranger"].map(String::from));
    let out = mimikry_system_tests::run_checker("curve_keys.py", &args);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        stdout.lines().collect::<Vec<_>>(),
        [
            "cam1 delivered cam1",
            "mimic delivered mimic",
            "stranger refused"
        ]
    );
}
