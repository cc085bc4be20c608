//! Load on the beholder's pure core, in simulated time (no sockets, no
//! clocks: deterministic): six ray-level spotters of `builtin:ring6` (0.2
//! px noise) deliver each frame's rays 1 to 3 ms after the trigger, except
//! the ones this test slows down. A late, jittery or slow spotter may cost
//! only the information it withholds: no wrong labels, no tracking loss.
//! Each scene runs with the adaptive deadline and with the old fixed 12 ms
//! one, so the difference shows (`--nocapture` prints both).

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use std::collections::BTreeMap;
use std::time::Duration;

use beholder::BeholderConfig;
use beholder::config::DeadlineMode;
use beholder::core::{Core, Effect, ShellCounters};
use mimikry_geometry::Rig;
use mimikry_protocol::{Envelope, Hello, Message, Rays, TrackingState};
use mimikry_sim::occlusion::Body;
use mimikry_sim::rays::{RayOptions, detect, rng_for, to_wire};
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
    deliveries: [Delivery; 6],
    mode: DeadlineMode,
) -> Option<Scored> {
    if !motion_name.starts_with("builtin:") && !std::path::Path::new(motion_name).exists() {
        println!("{motion_name} is not installed: skipped");
        return None;
    }
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load(motion_name, None, MotionOptions::default()).unwrap();
    let mut cfg = BeholderConfig::default();
    if mode == DeadlineMode::Fixed {
        cfg.timing.deadline = DeadlineMode::Fixed;
        cfg.timing.frame_deadline_ms = 12.0;
    }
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
            core.trigger_sent(f, now, f, vec![], &mut out);
            let markers = motion.markers_at_frame(f - 1);
            let body = Body::from_markers(&markers);
            for (i, cam) in rig.cameras().iter().enumerate() {
                let Some(delay) = deliveries[i](f, &mut rng) else {
                    continue;
                };
                let rays = detect(cam, &markers, &body, &options, &mut rng_for(3, f, i)).unwrap();
                sequence += 1;
                in_flight.insert(
                    (now_us + delay.as_micros() as u64, sequence),
                    Envelope {
                        spotter_id: (i + 1) as u16,
                        frame: f,
                        sender_epoch: 100 + i as u64,
                        sent_unix_ns: 0,
                        message: Message::Rays(Rays {
                            captured_unix_ns: 0,
                            exposure: None,
                            rays: rays.iter().map(to_wire).collect(),
                        }),
                    },
                );
            }
        }
        while let Some(entry) = in_flight.first_entry() {
            if entry.key().0 > now_us + 999 {
                break;
            }
            let env = entry.remove();
            core.spotter_message(env, vec![], now, 0, &mut out);
        }
        core.poll(now, 0, &shell, &mut out);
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
        let truth = motion.markers_at_frame(f - 1);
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
    let prompt = run(motion, 20, [prompt; 6], DeadlineMode::Adaptive)?;
    let fixed = run(motion, 20, deliveries, DeadlineMode::Fixed)?;
    let adaptive = run(motion, 20, deliveries, DeadlineMode::Adaptive)?;
    println!("{motion}: every spotter prompt {prompt:?}");
    println!("{name}, {motion}: fixed 12 ms {fixed:?}");
    println!("{name}, {motion}: adaptive    {adaptive:?}");
    if motion.starts_with("builtin:") {
        let s = &adaptive;
        assert!(s.tracked >= 18 * FPS - 60, "{name}: {s:?}");
        assert_eq!(s.wrong_frames, 0, "{name}: {s:?}");
        assert_eq!(s.lost_frames, 0, "{name}: {s:?}");
        assert!(s.rms_mm <= 1.0, "{name}: {s:?}");
    }
    Some((prompt, adaptive))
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
