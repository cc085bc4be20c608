//! Raspberry Pi cameras end to end, without a Pi: `beholder run` and four
//! `spotter run --source rpicam:` processes, each running the stand-in for
//! rpicam-vid (`tests/python/rpicam_vid_standin.py`: rpicam-vid's exact
//! stream) on 1640x1232 frames the virtual studio rendered for its camera of
//! `builtin:ring4`, with the rig's intrinsics and poses. The actor stands in
//! a T-pose, so the free-running cameras need no common clock (10 frames a
//! second natively, 3 under qemu: as light as four emulated spotters allow). Rays
//! arrive, the model is matched, and the tracked joints are compared with
//! the truth.
//!
//! `MIMIKRY_SPOTTER` names the spotter command instead of the x86-64 build,
//! e.g. `qemu-aarch64 target/aarch64-unknown-linux-gnu/debug/spotter`: the
//! aarch64 build under qemu against the x86-64 beholder (`.ci/aarch64-spotter`).

use std::process::Command;
use std::time::Duration;

use mimikry_protocol::{CommandAction, CounterName, DaemonKind, Message, TrackingState};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{Studio, binary, counter, run_ok};

const CAMERAS: u16 = 4;
/// Frames a second: 10 natively; 3 under qemu, whose emulated spotters
/// read 1640x1232 frames from the stand-in's pipe at 3 to 5 a second (at
/// 10 the pipe backs up, the frames they get grow 0.5 s older every
/// second, the beholder's Status shows it in `spotter_<id>_frame_age_us`,
/// and it rightly drops rays that old; at 4 one spotter still fell
/// behind by 0.25 s a second).
fn rate_hz() -> f64 {
    if std::env::var("MIMIKRY_SPOTTER").is_ok_and(|s| !s.trim().is_empty()) {
        3.0
    } else {
        10.0
    }
}

fn spotter_command() -> Command {
    match std::env::var("MIMIKRY_SPOTTER") {
        Ok(spec) if !spec.trim().is_empty() => {
            let mut words = spec.split_whitespace();
            let mut c = Command::new(words.next().unwrap_or_default());
            c.args(words);
            c
        }
        _ => Command::new(binary("spotter")),
    }
}

#[test]
fn pi_cameras_through_rpicam_vid_are_tracked() {
    let rate = rate_hz();
    let mut studio = Studio::start_beholder_only(17400, CAMERAS, rate, "");
    let dir = studio.dir.path().to_path_buf();
    let rig = mimikry_geometry::Rig::load(&format!("builtin:ring{CAMERAS}")).unwrap();
    let standin = format!(
        "{}/python/rpicam_vid_standin.py",
        env!("CARGO_MANIFEST_DIR")
    );
    for i in 1..=CAMERAS {
        let name = format!("cam{i}");
        let cam = rig.camera(&name).unwrap();
        let frames = dir.join(format!("frames{i}"));
        run_ok(
            Command::new(binary("mimikry-sim"))
                .args([
                    "frames",
                    "--rig",
                    "builtin:ring4",
                    "--motion",
                    "builtin:tpose",
                ])
                .args(["--camera", &name, "--frames", "1", "--out"])
                .arg(&frames),
        );
        mimikry_geometry::write_camera_info(
            &dir.join(format!("{name}.yaml")),
            &name,
            &cam.intrinsics,
        )
        .unwrap();
        mimikry_geometry::PoseFile::new(cam.world_from_camera(), 0.0, "11x8", 121.0)
            .write(&dir.join(format!("{name}.pose.toml")))
            .unwrap();
        std::fs::write(
            dir.join(format!("{name}.toml")),
            format!(
                "source = \"rpicam:\"\n[network]\nrays_connect = \"{}\"\ncommands_connect = \"{}\"\n\
                 [leds]\nkind = \"none\"\n[rpicam]\nprogram = [\"python3\", {standin:?}, \"--frames\", {:?}]\n\
                 framerate_hz = {rate}\nmode = \"\"\n",
                studio.port(0),
                studio.port(1),
                frames.to_str().unwrap(),
            ),
        )
        .unwrap();
        let mut c = spotter_command();
        c.args(["run", "--config", &format!("{name}.toml")])
            .args(["--id", &i.to_string(), "--name", &name])
            .args(["--intrinsics", &format!("{name}.yaml")])
            .args(["--pose", &format!("{name}.pose.toml")]);
        studio.spawn_spotter(i, &mut c);
    }
    // Every spotter calibrated (its pose loaded) and sending rays.
    let mut ready = std::collections::BTreeSet::new();
    studio.wait_for(
        "every rpicam: spotter calibrated and capturing",
        Duration::from_secs(90),
        |r| {
            if let Message::Status(s) = &r.envelope.message
                && s.daemon == DaemonKind::Spotter
                && s.calibrated
                && counter(s, CounterName::RaysMessages).unwrap_or(0) > 0
            {
                ready.insert(r.envelope.spotter_id);
            }
            ready.len() >= usize::from(CAMERAS)
        },
    );
    studio.send(CommandAction::MatchModel);
    studio.wait_for(
        "tracking",
        Duration::from_secs(60),
        |r| matches!(&r.envelope.message, Message::Joints(j) if j.state == TrackingState::Tracking),
    );
    // The frames are frame 0 of the T-pose take.
    let truth = Motion::load("builtin:tpose", None, MotionOptions::default())
        .unwrap()
        .markers_at_frame(0);
    let (mut sq, mut n, mut worst, mut frames) = (0.0, 0u32, 0.0f64, 0);
    studio.wait_for("30 tracked frames", Duration::from_secs(60), |r| {
        if let Message::Joints(j) = &r.envelope.message
            && j.state == TrackingState::Tracking
        {
            for (sample, t) in j.joints.iter().zip(&truth) {
                if sample.measured {
                    let e = (nalgebra::Point3::from(sample.position_m) - t).norm() * 1000.0;
                    sq += e * e;
                    n += 1;
                    worst = worst.max(e);
                }
            }
            frames += 1;
        }
        frames >= 30
    });
    let rms = (sq / f64::from(n.max(1))).sqrt();
    println!(
        "{CAMERAS} rpicam: spotters: {n} joints measured in 30 frames, RMS {rms:.2} mm, worst {worst:.2} mm"
    );
    assert!(n >= 30 * 12, "{n} joints measured in 30 frames");
    assert!(rms < 2.0 && worst < 6.0, "RMS {rms} mm, worst {worst} mm");
}
