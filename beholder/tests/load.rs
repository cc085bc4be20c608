//! Load on the beholder's pure core, in simulated time (no sockets, no
//! clocks: deterministic): six ray-level spotters of `builtin:ring6` (0.2
//! px noise) deliver each frame's rays 1 to 3 ms after the trigger, except
//! the ones this test slows down. A late, jittery or slow spotter may cost
//! only the information it withholds: no wrong labels, no tracking loss.
//! Each scene runs with the adaptive deadline and with the old fixed 12 ms
//! one, so the difference shows (`--nocapture` prints both).
//!
//! The same loads on free-running cameras (the setting: six
//! cameras at their own random phases, 1 ms exposure, a 16 ms
//! rolling-shutter readout, clocks up to 20 ms off and 50 ppm apart, none
//! of it known to the core, which estimates the clocks from the messages
//! and aligns in its default accurate mode), scored against the truth at
//! the instant each published frame describes.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::collections::BTreeMap;
use std::time::Duration;

use beholder::BeholderConfig;
use beholder::config::DeadlineMode;
use beholder::core::{Core, Effect, ShellCounters};
use mimikry_geometry::Rig;
use mimikry_protocol::{Envelope, Hello, Message, Rays, TrackingState};
use mimikry_reconstruction::alignment::AlignMode;
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{
    RayOptions, SIM_EPOCH_UNIX_NS, detect, newest_timed_rays, rng_for, to_wire,
};
use mimikry_sim::score::studio_placement;
use mimikry_sim::timing::CameraTiming;
use mimikry_sim::{Motion, MotionOptions};
use rand::{Rng, SeedableRng};

const FPS: u64 = 60;
/// The built-in motions and a real CMU take (a jump), when installed
/// (`assimp-testmodels`).
const MOTIONS: [&str; 5] = [
    "builtin:walk",
    "builtin:wave",
    "builtin:squat",
    "builtin:turn",
    "/usr/share/assimp/models/BVH/01_01.bvh",
];

/// How one spotter delivers: `(delay of frame f)`, `None` for frames it
/// never delivers.
type Delivery = fn(u64, &mut rand_chacha::ChaCha8Rng) -> Option<Duration>;

fn prompt(_: u64, rng: &mut rand_chacha::ChaCha8Rng) -> Option<Duration> {
    Some(Duration::from_micros(rng.random_range(1_000..3_000)))
}

fn late_and_jittery(_: u64, rng: &mut rand_chacha::ChaCha8Rng) -> Option<Duration> {
    Some(Duration::from_micros(rng.random_range(5_000..20_000)))
}

/// A loaded two-core machine rendering six cameras: 10 to 16 ms.
fn loaded(_: u64, rng: &mut rand_chacha::ChaCha8Rng) -> Option<Duration> {
    Some(Duration::from_micros(rng.random_range(10_000..16_000)))
}

fn half_rate(f: u64, rng: &mut rand_chacha::ChaCha8Rng) -> Option<Duration> {
    f.is_multiple_of(2)
        .then(|| Duration::from_micros(rng.random_range(1_000..3_000)))
}

/// How the cameras expose.
#[derive(Debug, Clone)]
enum Cameras {
    /// At the trigger's instant (the first studio's cameras).
    Triggered,
    /// Running free, each on its timing (one per rig camera).
    FreeRunning(Vec<CameraTiming>),
}

/// Six free-running cameras at `rates_hz`: random phases, 1 ms exposure,
/// 16 ms readout, clocks within +-20 ms and +-50 ppm of the beholder's.
fn free_running(rates_hz: [f64; 6]) -> Cameras {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
    Cameras::FreeRunning(
        rates_hz
            .iter()
            .map(|&rate_hz| CameraTiming {
                rate_hz,
                phase_s: rng.random_range(0.0..1.0 / rate_hz),
                exposure_s: 0.001,
                readout_s: 0.016,
                clock_offset_s: rng.random_range(-0.020..0.020),
                drift_ppm: rng.random_range(-50.0..50.0),
                stamp_jitter_s: 0.0,
            })
            .collect(),
    )
}

/// True seconds (the beholder's clock is the true one) on the wire's
/// clock, nanoseconds since the Unix epoch, as the simulation stamps them.
fn unix_ns(true_s: f64) -> u64 {
    SIM_EPOCH_UNIX_NS + 1_000_000_000 + (true_s * 1e9).round() as u64
}

fn true_s(unix_ns: u64) -> f64 {
    (unix_ns as i128 - i128::from(SIM_EPOCH_UNIX_NS) - 1_000_000_000) as f64 * 1e-9
}

/// What a scene gave.
#[derive(Debug)]
struct Scored {
    tracked: u64,
    wrong_frames: u64,
    lost_frames: u64,
    rms_mm: f64,
    measured_per_frame: f64,
    partial_frames: u64,
}

fn run(
    motion_name: &str,
    seconds: u64,
    cameras: &Cameras,
    deliveries: [Delivery; 6],
    mode: DeadlineMode,
    alignment: AlignMode,
) -> Option<Scored> {
    if !motion_name.starts_with("builtin:") && !std::path::Path::new(motion_name).exists() {
        println!("{motion_name} is not installed: skipped");
        return None;
    }
    let rig = Rig::load("builtin:ring6").unwrap();
    // Free-running scenes are placed as the time alignment's tests place
    // them (the CMU take inside the cameras' view).
    let place = match cameras {
        Cameras::Triggered => MotionOptions::default().place,
        Cameras::FreeRunning(_) => studio_placement(motion_name),
    };
    let motion = Motion::load(
        motion_name,
        None,
        MotionOptions {
            place,
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let mut cfg = BeholderConfig::default();
    if mode == DeadlineMode::Fixed {
        cfg.timing.deadline = DeadlineMode::Fixed;
        cfg.timing.frame_deadline_ms = 12.0;
    }
    cfg.timing.alignment = alignment;
    let mut core = Core::new(cfg, 7, true);
    let options = RayOptions {
        noise_px: 0.2,
        ..RayOptions::default()
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut out = Vec::new();
    for (i, cam) in rig.cameras().iter().enumerate() {
        let hello = Envelope {
            spotter_id: (i + 1) as u16,
            frame: 0,
            sender_epoch: 100 + i as u64,
            sent_unix_ns: 0,
            message: Message::Hello(Hello {
                name: cam.name.clone(),
                width_px: cam.intrinsics.width_px,
                height_px: cam.intrinsics.height_px,
                software_version: "test".into(),
                calibrated: true,
            }),
        };
        core.spotter_message(hello, vec![], Duration::ZERO, 0, &mut out);
    }
    // Rays in flight, by arrival time (microseconds; ties in order).
    let mut in_flight: BTreeMap<(u64, u64), Envelope> = BTreeMap::new();
    let mut sequence = 0u64;
    let period_us = 1_000_000 / FPS;
    let frames = seconds * FPS;
    let mut published = Vec::new();
    let mut next_frame = 1;
    let shell = ShellCounters::default();
    for ms in 0..(frames * period_us / 1000 + 200) {
        let now = Duration::from_millis(ms);
        let now_us = ms * 1000;
        // The trigger due by now.
        while next_frame <= frames && (next_frame - 1) * period_us <= now_us {
            let f = next_frame;
            next_frame += 1;
            let trigger_s = now_us as f64 * 1e-6;
            core.trigger_sent(f, now, unix_ns(trigger_s), vec![], &mut out);
            let markers = motion.markers_at_frame(f - 1);
            let body = Body::from_markers(&markers);
            for (i, cam) in rig.cameras().iter().enumerate() {
                let Some(delay) = deliveries[i](f, &mut rng) else {
                    continue;
                };
                let id = (i + 1) as u16;
                let env = match cameras {
                    Cameras::Triggered => {
                        let rays =
                            detect(cam, &markers, &body, &options, &mut rng_for(3, f, i)).unwrap();
                        Envelope {
                            spotter_id: id,
                            frame: f,
                            sender_epoch: 100 + i as u64,
                            sent_unix_ns: 0,
                            message: Message::Rays(Rays {
                                captured_unix_ns: 0,
                                exposure: None,
                                rays: rays.iter().map(to_wire).collect(),
                            }),
                        }
                    }
                    Cameras::FreeRunning(timings) => {
                        let t = &timings[i];
                        let Some(mut env) =
                            newest_timed_rays(cam, id, t, &motion, trigger_s, f, &options).unwrap()
                        else {
                            continue;
                        };
                        // A slow spotter takes the trigger up at once and
                        // sends when it is done, 0.3 ms before its rays
                        // arrive (on its own clock).
                        let on_spotter = |s: f64| unix_ns(t.on_camera_clock_s(s));
                        env.sender_epoch = 100 + i as u64;
                        env.sent_unix_ns = on_spotter(trigger_s + delay.as_secs_f64() - 0.0003);
                        if let Message::Rays(r) = &mut env.message {
                            r.captured_unix_ns = on_spotter(trigger_s + 0.0003);
                        }
                        env
                    }
                };
                sequence += 1;
                in_flight.insert((now_us + delay.as_micros() as u64, sequence), env);
            }
        }
        while let Some(entry) = in_flight.first_entry() {
            if entry.key().0 > now_us + 999 {
                break;
            }
            let env = entry.remove();
            core.spotter_message(env, vec![], now, unix_ns(now_us as f64 * 1e-6), &mut out);
        }
        core.poll(now, unix_ns(now_us as f64 * 1e-6), &shell, &mut out);
        for e in out.drain(..) {
            if let Effect::Publish(env) = e
                && let Message::Joints(j) = env.message
            {
                published.push((env.frame, j));
            }
        }
    }
    let status = {
        let mut o = Vec::new();
        core.poll(
            Duration::from_millis(frames * period_us / 1000 + 5_000),
            0,
            &shell,
            &mut o,
        );
        o.into_iter()
            .find_map(|e| match e {
                Effect::Publish(env) => match env.message {
                    Message::Status(s) => Some(s),
                    _ => None,
                },
                _ => None,
            })
            .unwrap()
    };
    assert_eq!(published.len() as u64, frames, "every frame is published");
    let (mut tracked, mut wrong_frames, mut lost_frames, mut measured) = (0, 0, 0, 0u64);
    let mut squares = Vec::new();
    let mut since_tracking = false;
    for (f, j) in &published {
        match j.state {
            TrackingState::Tracking => since_tracking = true,
            TrackingState::Lost if since_tracking => lost_frames += 1,
            _ => {}
        }
        if j.state != TrackingState::Tracking {
            continue;
        }
        tracked += 1;
        let truth = match cameras {
            Cameras::Triggered => motion.markers_at_frame(f - 1),
            Cameras::FreeRunning(_) => motion.markers_at_time(true_s(j.instant_unix_ns)),
        };
        let mut wrong = false;
        for (n, s) in j.joints.iter().enumerate() {
            if !s.measured {
                continue;
            }
            measured += 1;
            let p = nalgebra::Point3::from(s.position_m);
            let nearest = (0..truth.len())
                .min_by(|&a, &b| (p - truth[a]).norm().total_cmp(&(p - truth[b]).norm()))
                .unwrap();
            wrong |= nearest != n;
            squares.push((p - truth[n]).norm_squared() * 1e6);
        }
        wrong_frames += u64::from(wrong);
    }
    Some(Scored {
        tracked,
        wrong_frames,
        lost_frames,
        rms_mm: (squares.iter().sum::<f64>() / squares.len().max(1) as f64).sqrt(),
        measured_per_frame: measured as f64 / tracked.max(1) as f64,
        partial_frames: status
            .counter(mimikry_protocol::CounterName::PartialFrames)
            .unwrap(),
    })
}

/// Runs a scene with every spotter prompt, and as `deliveries` say with
/// the fixed 12 ms and the adaptive deadline; prints the three. On the
/// built-in motions the adaptive run must label every frame right, never
/// lose the actor and stay within 1 mm RMS; on the CMU take, whose
/// labelling is still open work even with prompt spotters (the labelling
/// issue), only the comparisons with the prompt run hold.
fn check(name: &str, motion: &str, deliveries: [Delivery; 6]) -> Option<(Scored, Scored)> {
    let t = &Cameras::Triggered;
    let accurate = AlignMode::Accurate;
    let prompt = run(motion, 20, t, [prompt; 6], DeadlineMode::Adaptive, accurate)?;
    let fixed = run(motion, 20, t, deliveries, DeadlineMode::Fixed, accurate)?;
    let adaptive = run(motion, 20, t, deliveries, DeadlineMode::Adaptive, accurate)?;
    println!("{motion}: every spotter prompt {prompt:?}");
    println!("{name}, {motion}: fixed 12 ms {fixed:?}");
    println!("{name}, {motion}: adaptive    {adaptive:?}");
    if motion.starts_with("builtin:") {
        holds(name, &adaptive);
    }
    Some((prompt, adaptive))
}

/// Every frame right, the actor never lost, within 1 mm RMS.
fn holds(name: &str, s: &Scored) {
    assert!(s.tracked >= 18 * FPS - 60, "{name}: {s:?}");
    assert_eq!(s.wrong_frames, 0, "{name}: {s:?}");
    assert_eq!(s.lost_frames, 0, "{name}: {s:?}");
    assert!(s.rms_mm <= 1.0, "{name}: {s:?}");
}

/// As [`check`] on free-running cameras (`rates_hz` for the loaded run,
/// 60 Hz for the prompt one): the prompt run, the load aligned in accurate
/// mode and the load not aligned at all, printed side by side. On the
/// built-in motions the aligned load holds as [`holds`] says.
fn check_free_running(
    name: &str,
    motion: &str,
    rates_hz: [f64; 6],
    deliveries: [Delivery; 6],
) -> Option<(Scored, Scored)> {
    let adaptive = DeadlineMode::Adaptive;
    let (prompt_cameras, loaded_cameras) = (free_running([60.0; 6]), free_running(rates_hz));
    let accurate = AlignMode::Accurate;
    let prompt = run(motion, 20, &prompt_cameras, [prompt; 6], adaptive, accurate)?;
    let aligned = run(motion, 20, &loaded_cameras, deliveries, adaptive, accurate)?;
    let off = run(
        motion,
        20,
        &loaded_cameras,
        deliveries,
        adaptive,
        AlignMode::Off,
    )?;
    println!("{motion}: free-running, every spotter prompt {prompt:?}");
    println!("{name}, {motion}: free-running, aligned     {aligned:?}");
    println!("{name}, {motion}: free-running, not aligned {off:?}");
    if motion.starts_with("builtin:") {
        holds(&format!("{name}, free-running"), &aligned);
        // What alignment is worth here: measured 4.2 to 135 mm RMS, and
        // up to 678 frames of 1198 mislabelled, without it.
        assert!(off.rms_mm > 2.0 * aligned.rms_mm, "{name}: {off:?}");
    }
    Some((prompt, aligned))
}

/// Late rays withhold nothing: the result is the prompt run's.
fn same_as_prompt(name: &str, prompt: &Scored, s: &Scored) {
    assert!(s.partial_frames <= 5, "{name}: {s:?}");
    assert_eq!(
        s.tracked, prompt.tracked,
        "{name}: {s:?} against {prompt:?}"
    );
    assert_eq!(
        s.wrong_frames, prompt.wrong_frames,
        "{name}: {s:?} against {prompt:?}"
    );
    assert_eq!(
        s.lost_frames, prompt.lost_frames,
        "{name}: {s:?} against {prompt:?}"
    );
    assert!(
        (s.measured_per_frame - prompt.measured_per_frame).abs() <= 0.01
            && s.rms_mm <= prompt.rms_mm * 1.01,
        "{name}: {s:?} against {prompt:?}"
    );
}

#[test]
fn a_late_jittery_spotter_costs_nothing() {
    let d: [Delivery; 6] = [prompt, prompt, prompt, prompt, prompt, late_and_jittery];
    for motion in MOTIONS {
        let name = "one spotter 5 to 20 ms late";
        if let Some((prompt, s)) = check(name, motion, d) {
            same_as_prompt(name, &prompt, &s);
        }
    }
}

/// Measured (20 s each, this VM): the aligned load's RMS equals the
/// prompt run's (built-in motions 0.43 to 0.76 mm, the CMU take 0.86 mm),
/// every label right; not aligned 4.2 to 108 mm (CMU 23.9 mm).
#[test]
fn a_late_jittery_spotter_costs_nothing_on_free_running_cameras() {
    let d: [Delivery; 6] = [prompt, prompt, prompt, prompt, prompt, late_and_jittery];
    for motion in MOTIONS {
        let name = "one spotter 5 to 20 ms late";
        if let Some((prompt, s)) = check_free_running(name, motion, [60.0; 6], d) {
            same_as_prompt(name, &prompt, &s);
        }
    }
}

/// A 30 Hz camera among 60 Hz ones: each trigger gets its newest frame,
/// the same one twice, known again by its stamp. Measured on the built-in
/// motions: 0.44 to 0.80 mm RMS (prompt 0.43 to 0.76), every label right;
/// not aligned 4.6 to 135 mm.
/// On the CMU take it is not held: 238 of 935 tracked frames mislabelled
/// after the re-acquisition that follows the actor's exit (the chest
/// taking the hip's point), RMS 15 mm; with that camera left out
/// altogether, 21 frames and 23 mm; every camera at 60 Hz, none. The
/// labeller's margin on fast real motion is the labelling issue's open
/// part.
#[test]
fn a_free_running_camera_at_half_rate_costs_only_its_frames() {
    let rates_hz = [60.0, 60.0, 60.0, 60.0, 60.0, 30.0];
    for motion in MOTIONS {
        let name = "one camera at 30 Hz";
        if let Some((prompt, s)) = check_free_running(name, motion, rates_hz, [prompt; 6])
            && motion.starts_with("builtin:")
        {
            assert!(
                s.measured_per_frame >= prompt.measured_per_frame - 0.2
                    && s.rms_mm <= prompt.rms_mm * 1.1 + 0.05,
                "{name}: {s:?} against {prompt:?}"
            );
        }
    }
}

#[test]
fn spotters_slower_than_the_old_fixed_deadline_cost_nothing() {
    for motion in MOTIONS {
        let name = "every spotter 10 to 16 ms";
        if let Some((prompt, s)) = check(name, motion, [loaded; 6]) {
            same_as_prompt(name, &prompt, &s);
        }
    }
}

#[test]
fn a_camera_at_half_rate_costs_only_its_frames() {
    let d: [Delivery; 6] = [prompt, prompt, prompt, prompt, prompt, half_rate];
    for motion in MOTIONS {
        let name = "one camera at half rate";
        if let Some((prompt, s)) = check(name, motion, d)
            && motion.starts_with("builtin:")
        {
            assert!(
                s.measured_per_frame >= prompt.measured_per_frame - 0.2,
                "{name}: {s:?} against {prompt:?}"
            );
        }
    }
}
