//! The mimic, the real binary under Xvfb with Mesa's software Vulkan:
//! a replay of a virtual-studio take, and a live beholder. The screenshots
//! must not be blank and must show the simple rig's line colours where the
//! actor stands; live, the mimic must switch the beholder's debug data on,
//! and its wand calibration window must draw the cameras' coverage.

#![expect(clippy::unwrap_used, reason = "tests")]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mimic::bevy::math::Vec3;
use mimic::rigs::{ARM_COLOUR, LEG_COLOUR, SPINE_COLOUR};
use mimic::scene::OrbitCamera;
use mimikry_protocol::{DecodeLimits, Message, decode};
use mimikry_sim::rays::{RayOptions, write_ray_recording};
use mimikry_sim::{Motion, MotionOptions};
use mimikry_system_tests::{GroupKillOnDrop, KillOnDrop, Serial, beholder_network_toml, binary};

const WIDTH: u32 = 1280;
const HEIGHT: u32 = 800;
/// Beholder ports of the live test.
const BASE: u16 = 17250;

mod recorded_spotters;

/// One software-rendered mimic at a time: on two cores, four side by side
/// (and a beholder) have left a replay's screenshot blank.
static SERIAL: Serial = Serial::new();

fn take(dir: &Path) -> (PathBuf, PathBuf) {
    let rig = mimikry_geometry::Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load("builtin:walk", None, MotionOptions::default()).unwrap();
    let rec = dir.join("walk.mrec");
    let truth = dir.join("truth.csv");
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    write_ray_recording(&rig, &motion, Some(900), &options, &rec, &truth).unwrap();
    (rec, truth)
}

/// Runs the mimic under xvfb-run with `args` until it exits by itself.
fn mimic_under_xvfb(dir: &Path, args: &[&str]) -> PathBuf {
    let shot = dir.join("shot.png");
    let log = std::fs::File::create(dir.join("mimic.log")).unwrap();
    let mut child = GroupKillOnDrop::spawn(
        Command::new("xvfb-run")
            .args(["-a", "-s", &format!("-screen 0 {WIDTH}x{HEIGHT}x24")])
            .arg(binary("mimic"))
            .args(args)
            .args([
                "--screenshot",
                shot.to_str().unwrap(),
                "--exit-after-frames",
                "30",
            ])
            .env("XDG_RUNTIME_DIR", dir)
            .stdout(Stdio::null())
            .stderr(log),
    )
    .unwrap_or_else(|e| panic!("xvfb-run does not run ({e}): install xvfb (.ci/run does)"));
    let status = child.wait_for(Duration::from_secs(240)).unwrap();
    let log = std::fs::read_to_string(dir.join("mimic.log")).unwrap_or_default();
    let status = status.unwrap_or_else(|| panic!("the mimic did not exit within 240 s:\n{log}"));
    assert!(status.success(), "the mimic failed ({status}):\n{log}");
    // A Bevy run that failed to render can still exit 0: the file decides.
    assert!(shot.exists(), "no screenshot written:\n{log}");
    shot
}

/// The screen rectangle the actor moves in: the take's joints projected
/// through the default camera, with a margin.
fn actor_box(truth: &Path) -> (f32, f32, f32, f32) {
    let view = OrbitCamera::default().transform().to_matrix().inverse();
    let fov_y = std::f32::consts::FRAC_PI_4;
    let aspect = WIDTH as f32 / HEIGHT as f32;
    let text = std::fs::read_to_string(truth).unwrap();
    let mut b = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for line in text.lines().skip(1) {
        let v: Vec<f32> = line.split(',').filter_map(|c| c.parse().ok()).collect();
        for p in v.get(2..).unwrap_or(&[]).chunks_exact(3) {
            let world = Vec3::new(p[0], p[1], p[2]) / 1000.0;
            let c = view.transform_point3(world);
            let x = c.x / -c.z / (fov_y / 2.0).tan() / aspect;
            let y = c.y / -c.z / (fov_y / 2.0).tan();
            let (px, py) = (
                (x + 1.0) / 2.0 * WIDTH as f32,
                (1.0 - y) / 2.0 * HEIGHT as f32,
            );
            b = (b.0.min(px), b.1.min(py), b.2.max(px), b.3.max(py));
        }
    }
    (b.0 - 20.0, b.1 - 20.0, b.2 + 20.0, b.3 + 20.0)
}

/// Asserts the picture is not blank and shows each rig line colour inside
/// the actor's rectangle.
fn check_screenshot(shot: &Path, truth: &Path) {
    let img = image::open(shot).unwrap().to_rgb8();
    assert_eq!((img.width(), img.height()), (WIDTH, HEIGHT));
    let mut distinct = std::collections::HashSet::new();
    for p in img.pixels().step_by(97) {
        distinct.insert(p.0);
    }
    assert!(
        distinct.len() > 50,
        "the screenshot looks blank: {} colours",
        distinct.len()
    );
    let (x0, y0, x1, y1) = actor_box(truth);
    assert!(
        x1 - x0 > 30.0 && y1 - y0 > 60.0,
        "actor box {x0},{y0} {x1},{y1}"
    );
    for (name, colour) in [
        ("arms", ARM_COLOUR),
        ("spine", SPINE_COLOUR),
        ("legs", LEG_COLOUR),
    ] {
        let c = colour.to_srgba();
        let want = [c.red, c.green, c.blue].map(|v| v * 255.0);
        let (mut inside, mut outside) = (0, 0);
        for (x, y, p) in img.enumerate_pixels() {
            let d: f32 = (0..3)
                .map(|i| (f32::from(p.0[i]) - want[i]).powi(2))
                .sum::<f32>()
                .sqrt();
            if d > 40.0 {
                continue;
            }
            let (xf, yf) = (x as f32, y as f32);
            if xf >= x0 && xf <= x1 && yf >= y0 && yf <= y1 {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        eprintln!("{name}: {inside} pixels where the actor is, {outside} elsewhere");
        assert!(
            inside >= 150,
            "{name} line colour: {inside} pixels where the actor stands"
        );
        assert!(
            inside > outside,
            "{name}: more of its colour elsewhere ({outside}) than on the actor"
        );
    }
}

#[test]
fn a_replay_screenshot_shows_the_rig_where_the_actor_stands() {
    let _one = SERIAL.lock();
    let dir = tempfile::tempdir().unwrap();
    let (rec, truth) = take(dir.path());
    let shot = mimic_under_xvfb(dir.path(), &["--replay", rec.to_str().unwrap()]);
    check_screenshot(&shot, &truth);
    if let Ok(out) = std::env::var("MIMIKRY_SCREENSHOT_OUT") {
        std::fs::copy(&shot, out).unwrap();
    }
}

/// Debug messages, their threeway points and Joints messages seen on `sub`
/// within `window`.
fn count_debug(sub: &zmq::Socket, window: Duration) -> (usize, usize, usize) {
    let limits = DecodeLimits::default();
    let (mut messages, mut points, mut joints) = (0, 0, 0);
    let until = Instant::now() + window;
    while Instant::now() < until {
        if sub.poll(zmq::POLLIN, 50).unwrap() == 0 {
            continue;
        }
        match decode(&sub.recv_bytes(0).unwrap(), &limits).map(|e| e.message) {
            Ok(Message::Debug(d)) => {
                messages += 1;
                points += d.threeway.len();
            }
            Ok(Message::Joints(_)) => joints += 1,
            _ => {}
        }
    }
    (messages, points, joints)
}

#[test]
fn live_the_mimic_switches_debug_data_on_and_draws_the_actor() {
    let _one = SERIAL.lock();
    let dir = tempfile::tempdir().unwrap();
    let (rec, truth) = take(dir.path());
    let cfg = dir.path().join("beholder.toml");
    std::fs::write(&cfg, beholder_network_toml(BASE)).unwrap();
    let _beholder = KillOnDrop::new(
        Command::new(binary("beholder"))
            .args([
                "run",
                "--config",
                cfg.to_str().unwrap(),
                "--replay",
                rec.to_str().unwrap(),
            ])
            .args(["--loop", "--match-on-start"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let ctx = zmq::Context::new();
    let sub = ctx.socket(zmq::SUB).unwrap();
    sub.set_subscribe(b"").unwrap();
    sub.connect(&format!("tcp://127.0.0.1:{}", BASE + 3))
        .unwrap();
    let (before, _, joints) = count_debug(&sub, Duration::from_secs(2));
    assert!(joints > 30, "the beholder publishes joints ({joints})");
    assert_eq!(before, 0, "no debug data before anyone asks for it");

    let mimic_cfg = dir.path().join("mimic.toml");
    std::fs::write(
        &mimic_cfg,
        format!(
            "[network]\ncontrol = \"tcp://127.0.0.1:{}\"\noutput = \"tcp://127.0.0.1:{}\"\n\
             [view]\nintersections = true\n",
            BASE + 2,
            BASE + 3
        ),
    )
    .unwrap();
    let watcher = std::thread::spawn(move || {
        // The mimic needs a few seconds to open its window and connect.
        let (messages, points, _) = count_debug(&sub, Duration::from_secs(20));
        (messages, points)
    });
    let shot = mimic_under_xvfb(dir.path(), &["--config", mimic_cfg.to_str().unwrap()]);
    let (messages, points) = watcher.join().unwrap();
    assert!(
        messages > 30,
        "the mimic switched debug data on: {messages} Debug messages"
    );
    assert!(points > 30 * 10, "with threeway points ({points})");
    check_screenshot(&shot, &truth);
}

/// A glTF humanoid of nodes only, named as Mixamo names its bones, built
/// from the mannequin's rest pose (glTF is Y up: world (x, y, z) is glTF
/// (x, z, -y)).
fn write_gltf_humanoid(path: &Path, rename_hips: bool) {
    use mimic::retarget::Role;
    let bones = mimic::mannequin::rest_bones();
    let mut nodes = Vec::new();
    for (i, b) in bones.iter().enumerate() {
        let role = b.role.unwrap();
        let name = if rename_hips && role == Role::Hips {
            "pelvis".to_string()
        } else {
            role.mixamo_name().to_string()
        };
        let t = b.translation;
        let children: Vec<String> = bones
            .iter()
            .enumerate()
            .filter(|(_, c)| c.parent == Some(i))
            .map(|(j, _)| j.to_string())
            .collect();
        nodes.push(format!(
            "{{\"name\":\"{name}\",\"translation\":[{},{},{}],\"children\":[{}]}}",
            t.x,
            t.z,
            -t.y,
            children.join(",")
        ));
    }
    std::fs::write(
        path,
        format!(
            "{{\"asset\":{{\"version\":\"2.0\"}},\"scene\":0,\"scenes\":[{{\"nodes\":[0]}}],\"nodes\":[{}]}}",
            nodes.join(",")
        ),
    )
    .unwrap();
}

#[test]
fn a_gltf_humanoid_is_driven_by_its_bone_names() {
    let _one = SERIAL.lock();
    let dir = tempfile::tempdir().unwrap();
    let (rec, _) = take(dir.path());
    for (rename, want) in [
        (false, "glTF humanoid ready"),
        (true, "the model has no bone for Hips"),
    ] {
        let model = dir.path().join("humanoid.gltf");
        write_gltf_humanoid(&model, rename);
        let cfg = dir.path().join("mimic.toml");
        std::fs::write(
            &cfg,
            format!("[model]\ngltf = {:?}\n", model.to_str().unwrap()),
        )
        .unwrap();
        mimic_under_xvfb(
            dir.path(),
            &[
                "--config",
                cfg.to_str().unwrap(),
                "--replay",
                rec.to_str().unwrap(),
            ],
        );
        let log = std::fs::read_to_string(dir.path().join("mimic.log")).unwrap();
        assert!(log.contains(want), "expected {want:?} in the log:\n{log}");
    }
}

/// Whether a pixel is one of the wand window's heat-map colours (some
/// filled cell's), within 3 levels a channel.
fn on_heat_palette(p: [u8; 3]) -> bool {
    (1..=400).any(|n| {
        let c = mimic::panel::wand::heat_colour(n, 400);
        (0..3).all(|i| (i32::from(p[i]) - i32::from([c.r(), c.g(), c.b()][i])).abs() <= 3)
    })
}

/// The mimic's wand calibration window live: a real beholder collecting
/// the recorded L-frame and wave of ring6's spotters (pushed to it as they
/// sent them), the mimic connected. Its window opens by itself while the
/// beholder collects and draws each camera's coverage as a heat map:
/// the screenshot must hold the heat map's colours, filled and empty
/// cells, in the window at the top centre.
#[test]
fn live_the_wand_window_draws_each_cameras_coverage_as_a_heat_map() {
    let _one = SERIAL.lock();
    use mimikry_protocol::{CommandAction, WandStep};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    const WAND_BASE: u16 = 17255;
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("wand.mrec");
    let intrinsics = dir.path().join("intrinsics");
    mimikry_system_tests::run_ok(
        Command::new(binary("mimikry-sim"))
            .args(["wand", "--rig", "builtin:ring6", "--seconds", "60"])
            .arg("--out")
            .arg(&recording)
            .arg("--intrinsics")
            .arg(&intrinsics),
    );
    let cfg = dir.path().join("beholder.toml");
    std::fs::write(
        &cfg,
        format!(
            "{}[wand]\nintrinsics_dir = \"{}\"\nout_dir = \"{}\"\n",
            beholder_network_toml(WAND_BASE),
            intrinsics.display(),
            dir.path().join("calibration").display()
        ),
    )
    .unwrap();
    let _beholder = KillOnDrop::new(
        Command::new(binary("beholder"))
            .args(["run", "--config", cfg.to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let port = |i: u16| format!("tcp://127.0.0.1:{}", WAND_BASE + i);
    let acks = mimikry_daemon::send::send_command(
        &port(2),
        &port(3),
        0,
        CommandAction::WandCalibration {
            step: WandStep::Start,
        },
        Duration::from_secs(5),
    )
    .unwrap();
    assert!(acks.iter().any(|a| a.spotter_id == 0), "{acks:?}");
    // The spotters five times faster than they sent (the mimic runs for a
    // few seconds), for as long as it runs.
    let stop = Arc::new(AtomicBool::new(false));
    let pusher = {
        let (stop, endpoint) = (stop.clone(), port(0));
        std::thread::spawn(move || {
            recorded_spotters::push(&endpoint, &recording, Duration::from_millis(3), &stop)
        })
    };
    let mimic_cfg = dir.path().join("mimic.toml");
    std::fs::write(
        &mimic_cfg,
        format!(
            "[network]\ncontrol = \"{}\"\noutput = \"{}\"\n",
            port(2),
            port(3)
        ),
    )
    .unwrap();
    let shot = mimic_under_xvfb(dir.path(), &["--config", mimic_cfg.to_str().unwrap()]);
    stop.store(true, Ordering::SeqCst);
    let pushed = pusher.join().unwrap();
    if let Ok(out) = std::env::var("MIMIKRY_WAND_SCREENSHOT_OUT") {
        std::fs::copy(&shot, out).unwrap();
    }
    let img = image::open(&shot).unwrap().to_rgb8();
    let empty = mimic::panel::wand::heat_colour(0, 0);
    let (mut filled, mut unfilled, mut elsewhere) = (0, 0, 0);
    for (x, y, p) in img.enumerate_pixels() {
        let centre = x > WIDTH / 4 && x < WIDTH * 3 / 4 && y < HEIGHT * 3 / 4;
        if on_heat_palette(p.0) {
            if centre {
                filled += 1;
            } else {
                elsewhere += 1;
            }
        } else if centre && p.0 == [empty.r(), empty.g(), empty.b()] {
            unfilled += 1;
        }
    }
    eprintln!(
        "{pushed} messages pushed; heat-map pixels: {filled} filled, {unfilled} empty, \
         {elsewhere} of the palette elsewhere"
    );
    // Six maps of 144 x 108 points: each filled over much of its image.
    assert!(filled > 6 * 3000, "{filled} pixels of filled cells");
    assert!(unfilled > 500, "{unfilled} pixels of empty cells");
    assert!(
        filled > 10 * elsewhere,
        "{elsewhere} palette pixels elsewhere"
    );
}
