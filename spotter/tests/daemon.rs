//! `spotter run` as a process on loopback against a stand-in beholder (a
//! PULL and a PUB socket in the test): registration, the state machine
//! driven by commands, pose estimation on the rendered floor target, rays
//! checked against the virtual studio's truth, previews, frame recording
//! and its replay, restarts of the beholder, shutdown and signals, a Pi
//! camera through a stand-in for rpicam-vid that stalls. Fixed
//! test ports (one block per test); children are killed on drop.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mimikry_protocol::{
    Command as Cmd, CommandAction, CounterName, DecodeLimits, Envelope, ImageMode, Message,
    RecordingKind, Status, Trigger, decode, encode,
};
use mimikry_sim::{Motion, MotionOptions};

struct Spotter(Child);

impl Drop for Spotter {
    fn drop(&mut self) {
        self.0.kill().ok();
        self.0.wait().ok();
    }
}

impl Spotter {
    fn start(args: &[&str]) -> Spotter {
        Spotter(
            Command::new(env!("CARGO_BIN_EXE_spotter"))
                .args(args)
                .stdout(Stdio::null())
                .stderr(Stdio::inherit())
                .spawn()
                .expect("spotter starts"),
        )
    }

    /// Waits up to `limit` for the process to end.
    fn wait_exit(&mut self, limit: Duration) -> Option<std::process::ExitStatus> {
        let until = Instant::now() + limit;
        while Instant::now() < until {
            if let Some(s) = self.0.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

/// The beholder's side of a spotter's sockets.
struct StandIn {
    pull: zmq::Socket,
    publ: zmq::Socket,
    epoch: u64,
    frame: u64,
    command_id: u32,
    _ctx: zmq::Context,
}

impl StandIn {
    fn bind(base: u16) -> StandIn {
        let ctx = zmq::Context::new();
        let pull = ctx.socket(zmq::PULL).unwrap();
        pull.bind(&format!("tcp://127.0.0.1:{base}")).unwrap();
        let publ = ctx.socket(zmq::PUB).unwrap();
        publ.set_linger(0).unwrap();
        publ.bind(&format!("tcp://127.0.0.1:{}", base + 1)).unwrap();
        StandIn {
            pull,
            publ,
            epoch: 11,
            frame: 0,
            command_id: 0,
            _ctx: ctx,
        }
    }

    fn send(&self, spotter_id: u16, frame: u64, message: Message) {
        let env = Envelope {
            spotter_id,
            frame,
            sender_epoch: self.epoch,
            sent_unix_ns: 0,
            message,
        };
        self.publ.send(encode(&env).unwrap(), 0).unwrap();
    }

    fn trigger(&mut self) {
        self.frame += 1;
        self.send(
            0,
            self.frame,
            Message::Trigger(Trigger { trigger_unix_ns: 0 }),
        );
    }

    fn command(&mut self, spotter_id: u16, action: CommandAction) -> u32 {
        self.command_id += 1;
        self.send(
            spotter_id,
            0,
            Message::Command(Cmd {
                command_id: self.command_id,
                action,
            }),
        );
        self.command_id
    }

    /// Triggers at about 20 Hz and collects the spotter's messages until
    /// `done` says so or `limit` passes; returns whether `done` was met.
    fn run_until(
        &mut self,
        limit: Duration,
        seen: &mut Vec<Envelope>,
        mut done: impl FnMut(&[Envelope]) -> bool,
    ) -> bool {
        let until = Instant::now() + limit;
        let mut next_trigger = Instant::now();
        while Instant::now() < until {
            if Instant::now() >= next_trigger {
                self.trigger();
                next_trigger += Duration::from_millis(50);
            }
            if self.pull.poll(zmq::POLLIN, 10).unwrap() > 0 {
                while let Ok(bytes) = self.pull.recv_bytes(zmq::DONTWAIT) {
                    seen.push(decode(&bytes, &DecodeLimits::default()).unwrap());
                }
                if done(seen) {
                    return true;
                }
            }
        }
        false
    }
}

fn statuses(seen: &[Envelope]) -> impl Iterator<Item = &Status> {
    seen.iter().filter_map(|e| match &e.message {
        Message::Status(s) => Some(s),
        _ => None,
    })
}

fn last_status(seen: &[Envelope]) -> Option<&Status> {
    statuses(seen).last()
}

fn config(dir: &Path, base: u16, extra: &str) -> PathBuf {
    let path = dir.join("spotter.toml");
    std::fs::write(
        &path,
        format!(
            "id = 3\nname = \"cam2\"\nsource = \"sim:\"\nrecording_directory = {:?}\n\
             [network]\nrays_connect = \"tcp://127.0.0.1:{base}\"\n\
             commands_connect = \"tcp://127.0.0.1:{}\"\n\
             [leds]\nkind = \"none\"\n[pose]\nsave_to = {:?}\n\
             [sim]\ncamera = \"cam2\"\nmotion = \"builtin:wave\"\nfps = 20.0\nloop_motion = false\n{extra}",
            dir.join("recordings").to_str().unwrap(),
            base + 1,
            dir.join("pose.toml").to_str().unwrap(),
        ),
    )
    .unwrap();
    path
}

/// Distance of the ray's line from the nearest true marker, millimetres.
fn ray_error_mm(ray: &mimikry_protocol::Ray, markers: &mimikry_sim::Markers) -> f64 {
    let o = nalgebra::Vector3::from(ray.origin_m);
    let d = nalgebra::Vector3::from(ray.direction);
    markers
        .iter()
        .map(|m| {
            let v = m.coords - o;
            (v - d * v.dot(&d)).norm() * 1000.0
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn registers_estimates_its_pose_detects_streams_and_records() {
    let base = 17210;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base, "");
    let mut stand_in = StandIn::bind(base);
    let mut spotter = Spotter::start(&["run", "--config", cfg.to_str().unwrap()]);
    let mut seen = Vec::new();

    // Hello at start, Idle, nothing but Status on triggers. (Commands go
    // out only once the spotter is seen to get triggers: a PUB drops what
    // it sends before the subscriber has joined.)
    assert!(
        stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
            s.iter().any(|e| matches!(e.message, Message::Hello(_)))
                && last_status(s).is_some_and(|st| {
                    st.state == "idle"
                        && st
                            .counters
                            .iter()
                            .any(|c| c.name == CounterName::Triggers.name() && c.value > 0)
                })
        }),
        "no Hello and idle Status from the spotter"
    );
    assert!(!seen.iter().any(|e| matches!(e.message, Message::Rays(_))));
    let hello = seen
        .iter()
        .find_map(|e| match &e.message {
            Message::Hello(h) => Some((e.spotter_id, h.clone())),
            _ => None,
        })
        .unwrap();
    assert_eq!(hello.0, 3);
    assert_eq!(
        (hello.1.name.as_str(), hello.1.width_px, hello.1.calibrated),
        ("cam2", 1640, false)
    );

    // A threshold of 0 (every pixel a blob) is refused in the
    // acknowledgement, which says why; a good one is taken and said.
    let zero = stand_in.command(3, CommandAction::SetThreshold { threshold: 0 });
    let good = stand_in.command(3, CommandAction::SetThreshold { threshold: 160 });
    assert!(
        stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
            statuses(s).any(|st| st.acked_command_id == Some(good))
        }),
        "the threshold commands were not acknowledged: {:?}",
        last_status(&seen)
    );
    let refusal = statuses(&seen)
        .find(|st| st.acked_command_id == Some(zero))
        .expect("threshold 0 acknowledged");
    assert!(refusal.refused(zero), "{refusal:?}");
    let said = refusal.message.as_deref().unwrap_or_default();
    assert!(
        said.contains("set-threshold refused") && said.contains("1..=255"),
        "{said}"
    );
    assert_eq!(refusal.counter(CounterName::Threshold), Some(160));
    let taken = statuses(&seen)
        .find(|st| st.acked_command_id == Some(good))
        .unwrap();
    assert!(!taken.refused(good), "{taken:?}");
    assert_eq!(taken.message.as_deref(), Some("threshold set to 160"));

    // A command for another spotter is not ours.
    let other = stand_in.command(9, CommandAction::SetThreshold { threshold: 99 });
    // Pose estimation on the floor target, then Detecting.
    let estimate = stand_in.command(3, CommandAction::EstimatePose);
    assert!(
        stand_in.run_until(Duration::from_secs(30), &mut seen, |s| {
            last_status(s).is_some_and(|st| st.state == "detecting" && st.calibrated)
        }),
        "the spotter did not estimate its pose: last status {:?}",
        last_status(&seen)
    );
    assert!(statuses(&seen).any(|s| s.acked_command_id == Some(estimate)));
    assert!(!statuses(&seen).any(|s| s.acked_command_id == Some(other)));
    assert!(statuses(&seen).any(|s| s.state == "estimating_pose"));
    let pose = mimikry_geometry::PoseFile::read(&dir.path().join("pose.toml")).unwrap();
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let truth = rig.camera("cam2").unwrap().centre_m();
    let centre = nalgebra::Vector3::from(pose.camera_centre_mm) / 1000.0;
    assert!(
        (centre - truth.coords).norm() < 0.005,
        "pose {centre:?} vs {truth:?}"
    );
    // A Hello saying it is calibrated now.
    assert!(
        seen.iter()
            .any(|e| matches!(&e.message, Message::Hello(h) if h.calibrated))
    );

    // Rays, tagged with the trigger's frame, through the true markers.
    seen.clear();
    assert!(stand_in.run_until(Duration::from_secs(20), &mut seen, |s| {
        s.iter()
            .filter(|e| matches!(e.message, Message::Rays(_)))
            .count()
            >= 20
    }));
    let motion = Motion::load(
        "builtin:wave",
        None,
        MotionOptions {
            fps: 20.0,
            tpose_frames: 120,
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let mut errors = Vec::new();
    for e in &seen {
        if let Message::Rays(r) = &e.message {
            assert_eq!(e.spotter_id, 3);
            assert!(e.frame >= 1 && e.frame <= stand_in.frame);
            let markers = motion.markers_at_frame(e.frame);
            assert!(
                !r.rays.is_empty() && r.rays.len() <= 13,
                "{} rays",
                r.rays.len()
            );
            errors.extend(r.rays.iter().map(|ray| ray_error_mm(ray, &markers)));
        }
    }
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    let max = errors[errors.len() - 1];
    println!(
        "{} rays: median {median:.2} mm, max {max:.2} mm from a true marker",
        errors.len()
    );
    assert!(
        median < 1.0 && max < 5.0,
        "median {median} mm, max {max} mm"
    );

    // Preview on: JPEG images with the blobs.
    stand_in.command(
        0,
        CommandAction::ImageStream {
            mode: ImageMode::Binarised,
            jpeg_quality: 40,
            max_rate_hz: 10.0,
            downscale: 4,
        },
    );
    seen.clear();
    assert!(stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
        s.iter().any(|e| matches!(e.message, Message::Image(_)))
    }));
    let image = seen
        .iter()
        .find_map(|e| match &e.message {
            Message::Image(i) => Some(i.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!((image.width_px, image.height_px), (410, 308));
    assert_eq!(&image.jpeg[..2], &[0xff, 0xd8]);
    assert!(!image.blobs_px.is_empty());
    stand_in.command(
        0,
        CommandAction::ImageStream {
            mode: ImageMode::Off,
            jpeg_quality: 40,
            max_rate_hz: 10.0,
            downscale: 4,
        },
    );

    // Frame recording into the configured directory.
    stand_in.command(
        3,
        CommandAction::StartRecording {
            what: RecordingKind::Frames,
        },
    );
    seen.clear();
    assert!(stand_in.run_until(Duration::from_secs(15), &mut seen, |s| {
        last_status(s).is_some_and(|st| {
            st.counters
                .iter()
                .any(|c| c.name == CounterName::RecordedFrames.name() && c.value >= 5)
        })
    }));
    stand_in.command(
        3,
        CommandAction::StopRecording {
            what: RecordingKind::Frames,
        },
    );
    assert!(stand_in.run_until(Duration::from_secs(5), &mut seen, |s| {
        last_status(s)
            .and_then(|st| st.message.as_deref())
            .is_some_and(|m| m.starts_with("finished recording"))
    }));
    let recordings: Vec<PathBuf> = std::fs::read_dir(dir.path().join("recordings"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(recordings.len(), 1);
    let rec = mimikry_recording::read_all(&recordings[0], Default::default()).unwrap();
    assert_eq!(rec.header.content, mimikry_recording::Content::Frames);
    assert!(rec.records.len() >= 5);
    let first = rec.records[0].decode(&DecodeLimits {
        max_payload_bytes: mimikry_protocol::HARD_MAX_PAYLOAD_BYTES,
    });
    assert!(matches!(first.unwrap().message, Message::Frame(f) if f.pixels.len() == 1640 * 1232));

    // A restarted beholder (new epoch) gets a new Hello.
    stand_in.epoch = 12;
    seen.clear();
    assert!(stand_in.run_until(Duration::from_secs(5), &mut seen, |s| {
        s.iter()
            .any(|e| matches!(&e.message, Message::Hello(h) if h.calibrated))
    }));

    // Shutdown ends the process cleanly.
    stand_in.command(0, CommandAction::Shutdown);
    let status = spotter
        .wait_exit(Duration::from_secs(5))
        .expect("the spotter exits on Shutdown");
    assert!(status.success());

    // The recorded frames replay as a source, with the saved pose.
    let mut seen = Vec::new();
    let yaml = dir.path().join("cam2.yaml");
    mimikry_geometry::write_camera_info(&yaml, "cam2", &rig.camera("cam2").unwrap().intrinsics)
        .unwrap();
    let source = format!("file:{}", recordings[0].display());
    let _replay = Spotter::start(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--source",
        &source,
        "--pose",
        dir.path().join("pose.toml").to_str().unwrap(),
        "--intrinsics",
        yaml.to_str().unwrap(),
    ]);
    assert!(stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
        s.iter()
            .filter(|e| matches!(&e.message, Message::Rays(r) if !r.rays.is_empty()))
            .count()
            >= 3
    }));
}

#[test]
fn sigterm_ends_it_cleanly_and_bad_setups_fail_in_one_line() {
    let base = 17220;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base, "");
    let mut stand_in = StandIn::bind(base);
    // A pose loaded at start-up: straight to Detecting.
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let cam = rig.camera("cam2").unwrap();
    let pose = dir.path().join("given.pose.toml");
    mimikry_geometry::PoseFile::new(cam.world_from_camera(), 0.0, "11x8", 121.0)
        .write(&pose)
        .unwrap();
    let mut spotter = Spotter::start(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--pose",
        pose.to_str().unwrap(),
    ]);
    let mut seen = Vec::new();
    assert!(stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
        s.iter().any(|e| matches!(e.message, Message::Rays(_)))
    }));
    assert!(statuses(&seen).all(|s| s.state == "detecting"));
    // Garbage from the beholder's side is counted, not fatal.
    for bytes in [
        &b"MMKY"[..],
        &[0u8; 64][..],
        &b"MMKY\x02\x00\x03\x00\x00\x00"[..],
    ] {
        stand_in.publ.send(bytes, 0).unwrap();
    }
    seen.clear();
    assert!(stand_in.run_until(Duration::from_secs(5), &mut seen, |s| {
        last_status(s).is_some_and(|st| {
            st.counters
                .iter()
                .any(|c| c.name == CounterName::BadMessages.name() && c.value >= 1)
        })
    }));
    let pid = spotter.0.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    let status = spotter
        .wait_exit(Duration::from_secs(5))
        .expect("the spotter exits on SIGTERM");
    assert!(status.success(), "{status:?}");

    // Bad setups: one line on stderr, exit 1.
    let fail = |args: &[&str], needle: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_spotter"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
    };
    fail(
        &[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--source",
            "v4l2:/dev/video-none",
        ],
        "/dev/video-none",
    );
    fail(
        &[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--leds",
            "bright-pi",
        ],
        "/dev/i2c-1",
    );
    fail(
        &[
            "run",
            "--config",
            dir.path().join("none.toml").to_str().unwrap(),
        ],
        "none.toml",
    );
    fail(
        &[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--pose",
            "/nonexistent/pose.toml",
        ],
        "/nonexistent/pose.toml",
    );
    fail(
        &[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--source",
            "file:/nonexistent/*.png",
        ],
        "no image files",
    );
}

#[test]
fn a_pi_camera_streams_through_rpicam_vid_and_a_stall_never_freezes_the_daemon() {
    // `spotter run --source rpicam:` against the stand-in for rpicam-vid
    // (3 bright dots on 640x480 at 30 fps), which stalls after 45 frames:
    // rays flow, then the Status (from the same thread as the sockets)
    // keeps coming and says the camera stalled, the camera is restarted
    // and rays flow again.
    let base = 17200;
    let dir = tempfile::tempdir().unwrap();
    let standin = format!(
        "{}/../tests/python/rpicam_vid_standin.py",
        env!("CARGO_MANIFEST_DIR")
    );
    let extra = format!(
        "[rpicam]\nprogram = [\"python3\", {standin:?}, \"--stall-after\", \"45\"]\n\
         width = 640\nheight = 480\nframerate_hz = 30.0\nmode = \"\"\n"
    );
    let cfg = config(dir.path(), base, &extra);
    let intrinsics = dir.path().join("pi.yaml");
    let lens = mimikry_geometry::Intrinsics {
        width_px: 640,
        height_px: 480,
        fx: 500.0,
        fy: 500.0,
        cx: 320.0,
        cy: 240.0,
        distortion: [0.0; 5],
    };
    mimikry_geometry::write_camera_info(&intrinsics, "pi", &lens).unwrap();
    let pose = dir.path().join("pi.pose.toml");
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let cam = rig.camera("cam2").unwrap();
    mimikry_geometry::PoseFile::new(cam.world_from_camera(), 0.0, "11x8", 121.0)
        .write(&pose)
        .unwrap();
    let mut stand_in = StandIn::bind(base);
    let _spotter = Spotter::start(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--source",
        "rpicam:",
        "--intrinsics",
        intrinsics.to_str().unwrap(),
        "--pose",
        pose.to_str().unwrap(),
    ]);
    let rays = |s: &[Envelope]| {
        s.iter()
            .filter_map(|e| match &e.message {
                Message::Rays(r) => Some(r.rays.len()),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let mut seen = Vec::new();
    assert!(
        stand_in.run_until(Duration::from_secs(15), &mut seen, |s| rays(s).len() >= 10),
        "no rays from the rpicam: source"
    );
    assert!(rays(&seen).iter().all(|&n| n == 3), "{:?}", rays(&seen));
    // The stall: said in the Status, which keeps coming.
    let stalled_at = Instant::now();
    assert!(
        stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
            last_status(s)
                .and_then(|st| st.message.as_deref())
                .is_some_and(|m| m.contains("stalled"))
        }),
        "the stall is not reported: {:?}",
        last_status(&seen)
    );
    println!("stall reported after {:?}", stalled_at.elapsed());
    // Back by itself: rays again, a restart counted, the message says so.
    seen.clear();
    assert!(
        stand_in.run_until(Duration::from_secs(10), &mut seen, |s| {
            !rays(s).is_empty()
                && last_status(s).is_some_and(|st| {
                    st.counter(CounterName::CameraRestarts) >= Some(1)
                        && st
                            .message
                            .as_deref()
                            .is_some_and(|m| m.starts_with("the camera delivers again after"))
                })
        }),
        "the camera did not come back: {:?}",
        last_status(&seen)
    );
    let st = last_status(&seen).unwrap();
    assert!(st.counter(CounterName::CaptureErrors) >= Some(1));
    assert_eq!(st.counter(CounterName::CameraMissedFrames), Some(0));
}
