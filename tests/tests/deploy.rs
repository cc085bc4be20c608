//! The Pi deployment scripts: shellcheck, the preparation script's dry run
//! and its idempotence on a mounted-image root, the installer's dry run
//! over the example inventory, and the systemd unit.

#![expect(clippy::unwrap_used, reason = "test fixtures")]

use std::path::{Path, PathBuf};
use std::process::Command;

fn deploy(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .join(file)
}

fn bash(args: &[&str]) -> (i32, String, String) {
    let out = Command::new("bash").args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn every_script_passes_shellcheck() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new("shellcheck")
        .arg(deploy("prepare-pi.sh"))
        .arg(deploy("install.sh"))
        // The launcher and the CI scripts, the Pi cross-build among them.
        .args(["mimikry", ".ci/run", ".ci/test", ".ci/aarch64-spotter"].map(|f| root.join(f)))
        .output()
        .expect("shellcheck runs (apt-get install shellcheck; .ci/run does)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}

#[test]
fn preparing_a_pi_image_is_idempotent_and_the_dry_run_changes_nothing() {
    let script = deploy("prepare-pi.sh");
    let script = script.to_str().unwrap();
    let root = tempfile::tempdir().unwrap();
    let r = root.path().to_str().unwrap();
    // Dry run on an empty image: every step named, nothing written.
    // Without a release (no os-release in the image, no --release): one line.
    let (code, _, err) = bash(&[script, "--dry-run", "--root", r]);
    assert_eq!(code, 1);
    assert!(err.contains("--release bookworm|trixie"), "{err}");
    let (code, out, err) = bash(&[
        script,
        "--dry-run",
        "--root",
        r,
        "--user",
        "pi",
        "--release",
        "bookworm",
    ]);
    assert_eq!(code, 0, "{err}");
    for needle in [
        "libcamera on Raspberry Pi OS bookworm",
        "would add 'camera_auto_detect=1' to /boot/firmware/config.txt",
        "would add 'dtparam=i2c_arm=on' to /boot/firmware/config.txt",
        "would add 'i2c-dev' to /etc/modules",
        "would add pi to video",
        "would add pi to i2c",
        "would enable the SSH server",
        "sudo apt-get install rpicam-apps-lite libopencv-core406 libopencv-imgproc406",
        // The system's ZeroMQ, which the spotter links (.cargo/config.toml).
        "libopencv-calib3d406 libzmq5",
        "dry run: nothing changed",
        "spotter probe",
    ] {
        assert!(out.contains(needle), "{needle:?} missing:\n{out}");
    }
    assert!(
        !out.contains("bcm2835-v4l2") && !out.contains("start_x"),
        "{out}"
    );
    assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 0);
    // Trixie: its OpenCV 4.10, a named sensor.
    let (code, out, err) = bash(&[
        script,
        "--dry-run",
        "--root",
        r,
        "--release",
        "trixie",
        "--camera",
        "imx708",
    ]);
    assert_eq!(code, 0, "{err}");
    for needle in [
        "would add 'camera_auto_detect=0'",
        "would add 'dtoverlay=imx708'",
        "rpicam-apps-lite libopencv-core410",
        "on Trixie build it",
    ] {
        assert!(out.contains(needle), "{needle:?} missing:\n{out}");
    }
    let (code, _, err) = bash(&[script, "--dry-run", "--root", r, "--release", "bullseye"]);
    assert_eq!(code, 1);
    assert!(err.contains("not Bookworm or Trixie"), "{err}");

    // A real run on an image whose user and ssh are set up already.
    std::fs::create_dir_all(
        root.path()
            .join("etc/systemd/system/multi-user.target.wants"),
    )
    .unwrap();
    std::fs::write(
        root.path()
            .join("etc/systemd/system/multi-user.target.wants/ssh.service"),
        "",
    )
    .unwrap();
    std::fs::write(
        root.path().join("etc/group"),
        "video:x:44:pi\ni2c:x:998:pi\n",
    )
    .unwrap();
    std::fs::write(
        root.path().join("etc/passwd"),
        "pi:x:1000:1000::/home/pi:/bin/bash\n",
    )
    .unwrap();
    std::fs::write(
        root.path().join("etc/os-release"),
        "PRETTY_NAME=\"Debian GNU/Linux 12 (bookworm)\"\nVERSION_CODENAME=bookworm\n",
    )
    .unwrap();
    // What the thesis's legacy setup left behind is taken out.
    std::fs::create_dir_all(root.path().join("boot/firmware")).unwrap();
    std::fs::write(
        root.path().join("boot/firmware/config.txt"),
        "start_x=1\ngpu_mem=128\n",
    )
    .unwrap();
    std::fs::write(root.path().join("etc/modules"), "bcm2835-v4l2\n").unwrap();
    let key = root.path().join("key.pub");
    std::fs::write(&key, "ssh-ed25519 AAAAC3Nza test@mimikry\n").unwrap();
    let args = [
        script,
        "--root",
        r,
        "--user",
        "pi",
        "--ssh-key",
        key.to_str().unwrap(),
    ];
    let (code, first, err) = bash(&args);
    assert_eq!(code, 0, "{err}");
    assert!(first.contains("adding 'camera_auto_detect=1'"), "{first}");
    assert!(first.contains("removing 'start_x=1'"), "{first}");
    let config = std::fs::read_to_string(root.path().join("boot/firmware/config.txt")).unwrap();
    assert_eq!(
        config,
        "gpu_mem=128\ncamera_auto_detect=1\ndtparam=i2c_arm=on\n"
    );
    assert_eq!(
        std::fs::read_to_string(root.path().join("etc/modules")).unwrap(),
        "i2c-dev\n"
    );
    let keys = std::fs::read_to_string(root.path().join("home/pi/.ssh/authorized_keys")).unwrap();
    assert_eq!(keys, "ssh-ed25519 AAAAC3Nza test@mimikry\n");
    // Again: nothing left to do, nothing written twice.
    let (code, second, err) = bash(&args);
    assert_eq!(code, 0, "{err}");
    assert!(
        !second.contains("adding") && !second.contains("would"),
        "{second}"
    );
    assert_eq!(
        std::fs::read_to_string(root.path().join("boot/firmware/config.txt")).unwrap(),
        config
    );
    // Unknown options are one clear line.
    let (code, _, err) = bash(&[script, "--frobnicate"]);
    assert_eq!(code, 2);
    assert!(err.contains("unknown option --frobnicate"), "{err}");
}

#[test]
fn the_installer_dry_run_covers_every_spotter_of_the_inventory() {
    let script = deploy("install.sh");
    let script = script.to_str().unwrap();
    let inventory = deploy("inventory.example");
    let (code, out, err) = bash(&[
        script,
        "--dry-run",
        "--inventory",
        inventory.to_str().unwrap(),
        "--binary",
        "target/aarch64-unknown-linux-gnu/release/spotter",
        "--beholder",
        "192.168.1.10",
    ]);
    assert_eq!(code, 0, "{err}");
    for i in 1..=6 {
        assert!(
            out.contains(&format!(
                "== spotter {i} (cam{i}) on pi@mimikry-cam{i}.local"
            )),
            "{out}"
        );
        assert!(
            out.contains(&format!(
                "   spotter.env: SPOTTER_ARGS=\"--id {i} --name cam{i} --beholder 192.168.1.10 --intrinsics /etc/mimikry/intrinsics.yaml --source rpicam:\""
            )),
            "{out}"
        );
        assert!(out.contains(&format!("scp -q target/aarch64-unknown-linux-gnu/release/spotter pi@mimikry-cam{i}.local:/tmp/spotter")), "{out}");
    }
    assert!(out.contains("systemctl restart mimikry-spotter"), "{out}");
    assert!(
        out.contains("/tmp/spotter probe --frames 5 (its recommended source)"),
        "{out}"
    );
    assert!(
        out.contains("== 6 spotter(s) (dry run: nothing changed)"),
        "{out}"
    );
    // A broken inventory names its line.
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("inventory");
    std::fs::write(&bad, "# id name host user\n1 cam1 host1 pi\nx cam2 host2\n").unwrap();
    let (code, _, err) = bash(&[
        script,
        "--dry-run",
        "--inventory",
        bad.to_str().unwrap(),
        "--binary",
        "spotter",
        "--beholder",
        "h",
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("line 3"), "{err}");
}

#[test]
fn the_unit_restarts_on_failure_and_switches_the_leds_off() {
    let unit = std::fs::read_to_string(deploy("mimikry-spotter.service")).unwrap();
    for line in [
        "Restart=on-failure",
        "KillSignal=SIGTERM",
        "ExecStopPost=-/usr/sbin/i2cset -y 1 0x70 0x00 0x00",
        "EnvironmentFile=/etc/mimikry/spotter.env",
        "ExecStart=/usr/local/bin/spotter run --config /etc/mimikry/spotter.toml $SPOTTER_ARGS",
    ] {
        assert!(unit.lines().any(|l| l == line), "{line} missing");
    }
}
