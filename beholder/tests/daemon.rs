//! `beholder run` as a process on loopback: ray-level simulated spotters
//! answer its triggers, a plain subscriber reads the joints. Fixed test
//! ports (one block per test); the child process is killed on drop.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mimikry_geometry::Rig;
use mimikry_protocol::{
    Command as Cmd, CommandAction, CounterName, DecodeLimits, Envelope, Hello, Message, Rays,
    TrackingState, decode, encode,
};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for, to_wire, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};

struct Daemon(Child);

impl Drop for Daemon {
    fn drop(&mut self) {
        self.0.kill().ok();
        self.0.wait().ok();
    }
}

fn config(dir: &Path, base: u16) -> std::path::PathBuf {
    let path = dir.join("beholder.toml");
    std::fs::write(
        &path,
        format!(
            "[network]\nspotters_bind = \"tcp://127.0.0.1:{}\"\ncommands_bind = \"tcp://127.0.0.1:{}\"\n\
             control_bind = \"tcp://127.0.0.1:{}\"\noutput_bind = \"tcp://127.0.0.1:{}\"\n\
             [recording]\ndirectory = {:?}\n[skeleton]\nfile = {:?}\n",
            base,
            base + 1,
            base + 2,
            base + 3,
            dir.join("recordings").to_str().unwrap(),
            dir.join("skeleton.toml").to_str().unwrap()
        ),
    )
    .unwrap();
    path
}

fn start(args: &[&str]) -> Daemon {
    Daemon(
        Command::new(env!("CARGO_BIN_EXE_beholder"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("beholder starts"),
    )
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn counter(status: &mimikry_protocol::Status, name: CounterName) -> u64 {
    status.counter(name).unwrap_or(0)
}

#[test]
fn live_spotters_tracking_and_garbage() {
    let base = 17110;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base);
    let mut daemon = start(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--match-on-start",
        "--seconds",
        "9",
    ]);
    let ctx = zmq::Context::new();
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load("builtin:wave", None, MotionOptions::default()).unwrap();
    let pushes: Vec<zmq::Socket> = (0..6)
        .map(|_| {
            let s = ctx.socket(zmq::PUSH).unwrap();
            s.set_linger(0).unwrap();
            s.set_sndtimeo(100).unwrap();
            s.connect(&format!("tcp://127.0.0.1:{base}")).unwrap();
            s
        })
        .collect();
    let triggers = ctx.socket(zmq::SUB).unwrap();
    for sub in beholder::live::spotter_subscriptions(1) {
        triggers.set_subscribe(&sub).unwrap();
    }
    triggers
        .connect(&format!("tcp://127.0.0.1:{}", base + 1))
        .unwrap();
    let control = ctx.socket(zmq::PUSH).unwrap();
    control.set_linger(0).unwrap();
    control.set_sndtimeo(100).unwrap();
    control
        .connect(&format!("tcp://127.0.0.1:{}", base + 2))
        .unwrap();
    let output = ctx.socket(zmq::SUB).unwrap();
    output.set_subscribe(b"").unwrap();
    output
        .connect(&format!("tcp://127.0.0.1:{}", base + 3))
        .unwrap();
    let garbage_in = ctx.socket(zmq::PUSH).unwrap();
    garbage_in.set_linger(0).unwrap();
    garbage_in.set_sndtimeo(100).unwrap();
    garbage_in
        .connect(&format!("tcp://127.0.0.1:{base}"))
        .unwrap();

    let limits = DecodeLimits::default();
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    let mut beholder_epoch = 0;
    let mut joints: Vec<(u64, mimikry_protocol::Joints, u64)> = Vec::new();
    let mut last_status = None;
    let mut garbage_sent = 0u64;
    let started = Instant::now();
    let mut recording_requested = false;
    while started.elapsed() < Duration::from_secs(8) {
        let mut items = [
            triggers.as_poll_item(zmq::POLLIN),
            output.as_poll_item(zmq::POLLIN),
        ];
        zmq::poll(&mut items, 20).unwrap();
        let (t_ready, o_ready) = (items[0].is_readable(), items[1].is_readable());
        if t_ready {
            while let Ok(bytes) = triggers.recv_bytes(zmq::DONTWAIT) {
                let Ok(env) = decode(&bytes, &limits) else {
                    continue;
                };
                if !matches!(env.message, Message::Trigger(_)) {
                    continue;
                }
                if env.sender_epoch != beholder_epoch {
                    beholder_epoch = env.sender_epoch;
                    for (i, cam) in rig.cameras().iter().enumerate() {
                        let hello = Envelope {
                            spotter_id: (i + 1) as u16,
                            frame: 0,
                            sender_epoch: 1000 + i as u64,
                            sent_unix_ns: now_ns(),
                            message: Message::Hello(Hello {
                                name: cam.name.clone(),
                                width_px: 1640,
                                height_px: 1232,
                                software_version: "test".into(),
                                calibrated: true,
                            }),
                        };
                        pushes[i].send(encode(&hello).unwrap(), 0).unwrap();
                    }
                }
                let k = env.frame.saturating_sub(1) % motion.natural_frames();
                let markers = motion.markers_at_frame(k);
                let body = Body::from_markers(&markers);
                for (i, cam) in rig.cameras().iter().enumerate() {
                    let mut rng = rng_for(1, k + 1, i);
                    let captured_unix_ns = now_ns();
                    let rays = detect(cam, &markers, &body, &options, &mut rng).unwrap();
                    let msg = Envelope {
                        spotter_id: (i + 1) as u16,
                        frame: env.frame,
                        sender_epoch: 1000 + i as u64,
                        sent_unix_ns: now_ns(),
                        message: Message::Rays(Rays {
                            captured_unix_ns,
                            exposure: None,
                            rays: rays.iter().map(to_wire).collect(),
                        }),
                    };
                    pushes[i].send(encode(&msg).unwrap(), 0).unwrap();
                }
            }
        }
        if o_ready {
            while let Ok(bytes) = output.recv_bytes(zmq::DONTWAIT) {
                let received = now_ns();
                let Ok(env) = decode(&bytes, &limits) else {
                    continue;
                };
                match env.message {
                    Message::Joints(j) => joints.push((env.frame, j, received)),
                    Message::Status(s) if s.daemon == mimikry_protocol::DaemonKind::Beholder => {
                        last_status = Some(s)
                    }
                    _ => {}
                }
            }
        }
        // After 3 s: garbage on both sockets, tracking must not notice.
        if started.elapsed() > Duration::from_secs(3) && garbage_sent == 0 {
            let mut header_only = encode(&Envelope {
                spotter_id: 0,
                frame: 1,
                sender_epoch: 1,
                sent_unix_ns: 1,
                message: Message::Rays(Rays {
                    captured_unix_ns: 0,
                    exposure: None,
                    rays: vec![],
                }),
            })
            .unwrap();
            let claims_huge = {
                let mut v = header_only.clone();
                v[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
                v
            };
            header_only.truncate(20);
            for i in 0..300u32 {
                let junk: Vec<u8> = (0..(i % 97 + 1)).map(|b| (b * 31 + i) as u8).collect();
                for msg in [&junk, &header_only, &claims_huge] {
                    garbage_in.send(msg.as_slice(), 0).unwrap();
                    control.send(msg.as_slice(), 0).unwrap();
                    garbage_sent += 2;
                }
            }
        }
        if started.elapsed() > Duration::from_secs(4) && !recording_requested {
            recording_requested = true;
            let start = Envelope {
                spotter_id: 0,
                frame: 0,
                sender_epoch: 7,
                sent_unix_ns: now_ns(),
                message: Message::Command(Cmd {
                    command_id: 42,
                    action: CommandAction::StartRecording {
                        what: mimikry_protocol::RecordingKind::Rays,
                    },
                }),
            };
            control.send(encode(&start).unwrap(), 0).unwrap();
        }
    }
    // The daemon stops by itself after --seconds.
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        if let Some(s) = daemon.0.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "beholder did not stop after --seconds"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "beholder exited with {status}");

    // Joints arrive for consecutive frames, tracked, and right.
    assert!(joints.len() > 300, "only {} joints messages", joints.len());
    let tracked: Vec<&(u64, mimikry_protocol::Joints, u64)> = joints
        .iter()
        .filter(|j| j.1.state == TrackingState::Tracking)
        .collect();
    assert!(
        tracked.len() as f64 > 0.9 * joints.len() as f64,
        "{} of {} tracked",
        tracked.len(),
        joints.len()
    );
    // The match's skeleton was saved where the config says, as TOML with
    // every learned segment.
    let saved = std::fs::read_to_string(dir.path().join("skeleton.toml")).unwrap();
    assert_eq!(saved.matches("[[segment]]").count(), 13, "{saved}");
    let frames: Vec<u64> = tracked.iter().map(|j| j.0).collect();
    let gaps = frames.windows(2).filter(|w| w[1] != w[0] + 1).count();
    assert_eq!(
        gaps, 0,
        "gaps in the tracked frames (garbage must not disturb tracking)"
    );
    let mut sq = 0.0;
    let mut n = 0;
    let mut latencies: Vec<f64> = Vec::new();
    for (frame, j, received) in &tracked {
        let truth = motion.markers_at_frame((frame - 1) % motion.natural_frames());
        for (i, s) in j.joints.iter().enumerate() {
            if s.measured {
                let e = (nalgebra::Point3::from(s.position_m) - truth[i]).norm();
                assert!(e < 0.03, "frame {frame} joint {i}: {e} m");
                sq += e * e;
                n += 1;
            }
        }
        latencies.push(received.saturating_sub(j.trigger_unix_ns) as f64 / 1e6);
    }
    latencies.sort_by(f64::total_cmp);
    let p = |q: f64| latencies[((latencies.len() - 1) as f64 * q) as usize];
    println!(
        "live: {} frames tracked, rms {:.3} mm, trigger -> joints latency p50 {:.2} ms p99 {:.2} ms (debug build, 6 spotters in this test process)",
        tracked.len(),
        (sq / f64::from(n)).sqrt() * 1e3,
        p(0.5),
        p(0.99)
    );
    assert!((sq / f64::from(n)).sqrt() < 0.001);
    let status = last_status.expect("the beholder sends Status");
    assert!(
        counter(&status, CounterName::BadMessages) >= garbage_sent,
        "bad messages counted: {} of {garbage_sent}",
        counter(&status, CounterName::BadMessages)
    );
    assert_eq!(counter(&status, CounterName::SpottersOnline), 6);
    // The spotters share the beholder's clock: their measured offsets are
    // what the estimate gets wrong on loopback.
    for id in 1..=6 {
        let offset_us = status
            .signed_counter(CounterName::SpotterClockOffsetUs(id))
            .expect("a clock offset for every spotter");
        println!("spotter {id}: clock offset {offset_us} µs");
        assert!(offset_us.abs() < 500, "spotter {id}: {offset_us} µs");
    }
    assert_eq!(status.acked_command_id, Some(42));
    // The recording started by command holds the rays of the take.
    let recs: Vec<_> = std::fs::read_dir(dir.path().join("recordings"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(recs.len(), 1, "{recs:?}");
    let rec = mimikry_recording::read_all(&recs[0], Default::default()).unwrap();
    assert!(rec.records.len() > 6 * 100, "{} records", rec.records.len());
}

#[test]
fn run_replay_serves_a_recording_at_recorded_speed() {
    let base = 17130;
    let dir = tempfile::tempdir().unwrap();
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load("builtin:turn", None, MotionOptions::default()).unwrap();
    let rec = dir.path().join("turn.mrec");
    let truth = dir.path().join("truth.csv");
    write_ray_recording(
        &rig,
        &motion,
        Some(240),
        &RayOptions {
            noise_px: 0.2,
            ..RayOptions::default()
        },
        &rec,
        &truth,
    )
    .unwrap();
    let cfg = config(dir.path(), base);
    let ctx = zmq::Context::new();
    let output = ctx.socket(zmq::SUB).unwrap();
    output.set_subscribe(b"").unwrap();
    output
        .connect(&format!("tcp://127.0.0.1:{}", base + 3))
        .unwrap();
    let _daemon = start(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--replay",
        rec.to_str().unwrap(),
        "--loop",
        "--seconds",
        "6",
    ]);
    let limits = DecodeLimits::default();
    let mut seen: Vec<(u64, Instant, mimikry_protocol::Joints)> = Vec::new();
    let started = Instant::now();
    output.set_rcvtimeo(200).unwrap();
    while started.elapsed() < Duration::from_secs(5) {
        let Ok(bytes) = output.recv_bytes(0) else {
            continue;
        };
        if let Ok(Envelope {
            frame,
            message: Message::Joints(j),
            ..
        }) = decode(&bytes, &limits)
        {
            seen.push((frame, Instant::now(), j));
        }
    }
    // Recorded at 60 fps, served at 60 fps: about 60 frames a second.
    assert!(seen.len() > 150, "{} frames in ~4 s", seen.len());
    let span = seen.last().unwrap().1 - seen[0].1;
    let rate = (seen.len() - 1) as f64 / span.as_secs_f64();
    assert!((50.0..70.0).contains(&rate), "served at {rate:.1} fps");
    // Looping: frame numbers start over after 240.
    assert!(
        seen.windows(2).any(|w| w[1].0 < w[0].0),
        "the recording loops"
    );
    let truth_rows = mimikry_sim::joints_csv::read_joints_csv(&truth).unwrap();
    for (frame, _, j) in &seen {
        if j.state == TrackingState::Tracking {
            let t = &truth_rows[(*frame - 1) as usize];
            for (i, s) in j.joints.iter().enumerate() {
                if s.measured {
                    let e = (nalgebra::Point3::from(s.position_m) - t.joints[i].unwrap()).norm();
                    assert!(e < 0.01, "frame {frame} joint {i}: {e}");
                }
            }
        }
    }
}

#[test]
fn busy_port_is_one_clear_error() {
    let base = 17150;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base);
    let ctx = zmq::Context::new();
    let squatter = ctx.socket(zmq::PULL).unwrap();
    squatter
        .bind(&format!("tcp://127.0.0.1:{}", base + 3))
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_beholder"))
        .args(["run", "--config", cfg.to_str().unwrap(), "--seconds", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("binding tcp://127.0.0.1:{}", base + 3)),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"));
}

#[test]
fn logs_into_a_file_carry_no_colour_codes_and_follow_mimikry_log() {
    let base = 17160;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base);
    let run = |filter: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_beholder"))
            .args(["run", "--config", cfg.to_str().unwrap(), "--seconds", "0.3"])
            .env("MIMIKRY_LOG", filter)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // A pipe, as a log file: the lines are there, plain.
    let info = run("info");
    assert!(info.contains("INFO"), "{info}");
    assert!(!info.contains('\x1b'), "{info:?}");
    // The one variable every daemon reads.
    let quiet = run("error");
    assert!(!quiet.contains("INFO"), "{quiet}");
}

/// `beholder send` against a running beholder and one stand-in spotter
/// that carries out every command but an image stream, which it refuses:
/// each acknowledgement's own result is said, never an earlier Status's
/// text, and a refusal is the error (exit code 1).
#[test]
fn send_says_the_command_s_result_and_fails_when_it_is_refused() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let base = 17460;
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), base);
    let _daemon = start(&["run", "--config", cfg.to_str().unwrap(), "--seconds", "30"]);
    let stop = Arc::new(AtomicBool::new(false));
    let spotter = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let ctx = zmq::Context::new();
            let push = ctx.socket(zmq::PUSH).unwrap();
            push.set_linger(0).unwrap();
            push.connect(&format!("tcp://127.0.0.1:{base}")).unwrap();
            let sub = ctx.socket(zmq::SUB).unwrap();
            for s in beholder::live::spotter_subscriptions(1) {
                sub.set_subscribe(&s).unwrap();
            }
            sub.connect(&format!("tcp://127.0.0.1:{}", base + 1))
                .unwrap();
            let envelope = |message| Envelope {
                spotter_id: 1,
                frame: 0,
                sender_epoch: 77,
                sent_unix_ns: now_ns(),
                message,
            };
            let status = |acked: Option<u32>, message: &str, refused: bool| {
                Message::Status(mimikry_protocol::Status {
                    daemon: mimikry_protocol::DaemonKind::Spotter,
                    state: "idle".into(),
                    frame_rate_hz: 0.0,
                    calibrated: false,
                    reprojection_rms_px: None,
                    blobs_per_frame: 0.0,
                    acked_command_id: acked,
                    message: Some(message.into()),
                    counters: acked
                        .filter(|_| refused)
                        .map(|id| {
                            mimikry_protocol::Counter::new(CounterName::RefusedCommand, id.into())
                        })
                        .into_iter()
                        .collect(),
                })
            };
            let hello = Message::Hello(Hello {
                name: "cam1".into(),
                width_px: 1640,
                height_px: 1232,
                software_version: "test".into(),
                calibrated: false,
            });
            push.send(encode(&envelope(hello)).unwrap(), 0).unwrap();
            let mut acked = None;
            let mut last_said = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                if last_said.elapsed() > Duration::from_millis(100) {
                    // An earlier Status's text, which no acknowledgement may repeat.
                    let said = status(acked, "an old problem", false);
                    push.send(encode(&envelope(said)).unwrap(), 0).unwrap();
                    last_said = Instant::now();
                }
                if sub.poll(zmq::POLLIN, 20).unwrap() == 0 {
                    continue;
                }
                let Ok(bytes) = sub.recv_bytes(0) else {
                    continue;
                };
                let Ok(env) = decode(&bytes, &DecodeLimits::default()) else {
                    continue;
                };
                if let Message::Command(c) = env.message {
                    acked = Some(c.command_id);
                    let ack = match c.action {
                        CommandAction::ImageStream { .. } => {
                            status(acked, "image-stream refused: no camera here", true)
                        }
                        _ => status(acked, "looking for the floor target", false),
                    };
                    push.send(encode(&envelope(ack)).unwrap(), 0).unwrap();
                }
            }
        })
    };
    let send = |action: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_beholder"))
            .arg("send")
            .args(action)
            .args(["--control", &format!("tcp://127.0.0.1:{}", base + 2)])
            .args(["--output", &format!("tcp://127.0.0.1:{}", base + 3)])
            .args(["--wait", "1.5"])
            .output()
            .unwrap()
    };
    std::thread::sleep(Duration::from_secs(1));
    let out = send(&["estimate-pose"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(
        stdout.contains("acknowledged by spotter 1: looking for the floor target")
            && stdout.contains("acknowledged by beholder")
            && !stdout.contains("an old problem"),
        "{stdout}"
    );
    let out = send(&["image-stream", "grey"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    assert!(
        stderr
            .trim_end()
            .ends_with("beholder: refused by spotter 1: image-stream refused: no camera here"),
        "{stderr}"
    );
    assert!(!stdout.contains("spotter 1"), "{stdout}");
    stop.store(true, Ordering::Relaxed);
    spotter.join().unwrap();
}
