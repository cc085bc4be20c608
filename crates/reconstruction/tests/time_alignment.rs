//! Free-running cameras, measured: six cameras of `builtin:ring6` run at
//! their own random phases with a 16 ms rolling-shutter readout and 1 ms
//! exposure (0.2 px noise), on the built-in motions and a real CMU take.
//! Each scene is reconstructed, labelled and tracked four ways, side by
//! side: cameras triggered together (the ideal the first studio showed),
//! free-running without alignment (each camera's frame nearest the output
//! instant, as if simultaneous), and with the [`Aligner`] in its two modes
//! (accurate: waits for each camera's next frame; low latency: extrapolates
//! from the frames complete by the output instant). The error is against
//! the truth at the output instant, while the actor is inside the 2 m x 2 m
//! cylinder. Clock offsets are taken as known here.
//! `cargo test -p mimikry-reconstruction --test time_alignment -- --nocapture`
//! prints the table.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use mimikry_geometry::Rig;
use mimikry_reconstruction::temporal::{AlignConfig, Aligner, TimedRays};
use mimikry_reconstruction::{Method, Processor, ProcessorConfig, RayObs};
use mimikry_sim::rays::{RayOptions, rng_for};
use mimikry_sim::score::{Score, studio_placement};
use mimikry_sim::timing::{CameraTiming, TimedFrame, detect_timed};
use mimikry_sim::{Motion, MotionOptions};
use rand::{Rng, SeedableRng};

/// Output instants per second.
const OUTPUT_HZ: f64 = 60.0;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Way {
    Triggered,
    Unaligned,
    Accurate,
    LowLatency,
}

fn line(s: &Score) -> String {
    format!(
        "RMS {:6.2} mm  p99 {:6.2} mm  max {:7.2} mm  labels {:6.2} % of {} tracked",
        s.rms(),
        s.quantile(0.99),
        s.quantile(1.0),
        s.right() * 100.0,
        s.tracked
    )
}

fn timed(
    spotter_id: u16,
    camera: &mimikry_geometry::Camera,
    t: &CameraTiming,
    f: &TimedFrame,
) -> TimedRays {
    TimedRays {
        spotter_id,
        start_s: f.start_s,
        exposure_s: t.exposure_s,
        readout_s: t.readout_s,
        height_px: camera.intrinsics.height_px,
        origin_m: camera.centre_m(),
        rays: f
            .detections
            .iter()
            .map(|d| (d.detection.ray.direction, d.detection.distorted_px.y))
            .collect(),
    }
}

fn as_obs(t: &TimedRays) -> Vec<RayObs> {
    t.rays
        .iter()
        .map(|(d, _)| RayObs {
            spotter_id: t.spotter_id,
            origin_m: t.origin_m,
            direction: *d,
        })
        .collect()
}

fn run(motion_name: &str, camera_hz: f64, way: Way, seed: u64) -> Option<Score> {
    if !motion_name.starts_with("builtin:") && !std::path::Path::new(motion_name).exists() {
        println!("{motion_name} is not installed: skipped");
        return None;
    }
    let rig = Rig::load("builtin:ring6").unwrap();
    let motion = Motion::load(
        motion_name,
        None,
        MotionOptions {
            place: studio_placement(motion_name),
            ..MotionOptions::default()
        },
    )
    .unwrap();
    let duration_s = (motion.natural_frames() as f64 / 60.0).min(20.0);
    let options = RayOptions {
        noise_px: 0.2,
        seed,
        ..RayOptions::default()
    };
    let mut phases = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let timings: Vec<CameraTiming> = rig
        .cameras()
        .iter()
        .map(|_| match way {
            Way::Triggered => CameraTiming::triggered(OUTPUT_HZ),
            _ => CameraTiming {
                rate_hz: camera_hz,
                phase_s: phases.random_range(0.0..1.0 / camera_hz),
                exposure_s: 0.001,
                readout_s: 0.016,
                ..CameraTiming::triggered(camera_hz)
            },
        })
        .collect();
    // Every camera's frames over the take.
    let frames: Vec<Vec<TimedRays>> = rig
        .cameras()
        .iter()
        .enumerate()
        .map(|(c, cam)| {
            let t = &timings[c];
            (0..)
                .map_while(|k| {
                    (t.frame_start_s(k) < duration_s).then(|| {
                        let f =
                            detect_timed(cam, &motion, t, k, &options, &mut rng_for(seed, k, c))
                                .unwrap();
                        timed((c + 1) as u16, cam, t, &f)
                    })
                })
                .collect()
        })
        .collect();
    let mut processor = Processor::new(ProcessorConfig::default(), Method::Production);
    processor.start_matching();
    let mut aligner = Aligner::new(AlignConfig::default());
    let mut fed = vec![0usize; frames.len()];
    let mut score = Score::default();
    let outputs = ((duration_s - 0.1) * OUTPUT_HZ) as u64;
    for n in 1..outputs {
        let t_out = n as f64 / OUTPUT_HZ;
        let rays: Vec<RayObs> = match way {
            Way::Triggered => frames.iter().flat_map(|f| as_obs(&f[n as usize])).collect(),
            Way::Unaligned => frames
                .iter()
                .flat_map(|f| {
                    // The frame whose middle row is seen nearest the instant.
                    let best = f
                        .iter()
                        .min_by(|a, b| {
                            let mid = |x: &TimedRays| x.start_s + x.readout_s / 2.0;
                            (mid(a) - t_out).abs().total_cmp(&(mid(b) - t_out).abs())
                        })
                        .unwrap();
                    as_obs(best)
                })
                .collect(),
            Way::Accurate | Way::LowLatency => {
                for (c, f) in frames.iter().enumerate() {
                    let available = |x: &TimedRays| match way {
                        // Each camera's next frame after the instant.
                        Way::Accurate => x.start_s <= t_out + 1.0 / camera_hz,
                        // Only frames complete by the instant.
                        _ => x.start_s + x.readout_s + x.exposure_s <= t_out,
                    };
                    while fed[c] < f.len() && available(&f[fed[c]]) {
                        aligner.push(f[fed[c]].clone());
                        fed[c] += 1;
                    }
                }
                aligner.rays_at(t_out)
            }
        };
        let out = processor.process(n, &rays);
        score.add(out.state, &out.joints, &motion.markers_at_time(t_out));
    }
    Some(score)
}

const MOTIONS: [&str; 5] = [
    "builtin:walk",
    "builtin:wave",
    "builtin:squat",
    "builtin:turn",
    "/usr/share/assimp/models/BVH/01_01.bvh",
];

/// Limits: (RMS, p99, max) in millimetres.
type Limits = (f64, f64, f64);

fn within(what: &str, s: &Score, (rms, p99, max): Limits) {
    assert!(
        s.rms() <= rms && s.quantile(0.99) <= p99 && s.quantile(1.0) <= max,
        "{what}: {} (limits RMS {rms}, p99 {p99}, max {max} mm)",
        line(s)
    );
}

#[test]
fn aligned_free_running_cameras_measure_as_well_as_triggered_ones() {
    for motion in MOTIONS {
        let Some(triggered) = run(motion, 60.0, Way::Triggered, 11) else {
            continue;
        };
        println!(
            "{motion:<40}  60 Hz {:<10?} {}",
            Way::Triggered,
            line(&triggered)
        );
        let builtin = motion.starts_with("builtin:");
        for hz in [60.0, 40.0] {
            let mut got = Vec::new();
            for way in [Way::Unaligned, Way::Accurate, Way::LowLatency] {
                let s = run(motion, hz, way, 11).unwrap();
                println!("{motion:<40} {hz:>3} Hz {way:<10?} {}", line(&s));
                got.push(s);
            }
            let [unaligned, accurate, low_latency] = &got[..] else {
                unreachable!()
            };
            let what = format!("{motion} at {hz} Hz");
            // Alignment is worth it, and accurate mode at the same rate is
            // as good as triggered cameras.
            assert!(accurate.rms() < unaligned.rms(), "{what}");
            if hz == 60.0 {
                assert!(accurate.rms() <= triggered.rms() * 1.1 + 0.05, "{what}");
            }
            assert!(accurate.right() >= triggered.right() - 0.001, "{what}");
            // Accurate mode: every motion, the CMU take included. Measured:
            // RMS 0.43 to 0.63 mm, p99 0.94 to 1.71, max 2.7 to 7.2 at 60
            // Hz; 0.44 to 0.90, 0.96 to 2.58, 3.2 to 14.6 at 40 Hz (the
            // walk and the CMU take the largest).
            assert_eq!(accurate.wrong_frames, 0, "{what}: {}", line(accurate));
            assert!(
                accurate.tracked + 10 >= triggered.tracked,
                "{what}: {}",
                line(accurate)
            );
            if hz == 60.0 {
                within(&format!("{what}, accurate"), accurate, (0.7, 2.0, 10.0));
            } else {
                within(&format!("{what}, accurate"), accurate, (1.0, 3.0, 20.0));
            }
            // Low latency holds on the built-in motions (60 Hz: RMS 1.24 to
            // 2.47 mm, p99 2.7 to 6.2, max 5 to 43; 40 Hz: 1.22 to 3.49,
            // 2.7 to 10.9, 5 to 48); on the CMU take's jumps it mislabels
            // frames and errs up to 113 mm: printed, not held.
            if builtin {
                let s = low_latency;
                assert_eq!(s.wrong_frames, 0, "{what}: {}", line(s));
                assert!(s.tracked + 10 >= triggered.tracked, "{what}: {}", line(s));
                let limits = if hz == 60.0 {
                    (3.0, 7.0, 50.0)
                } else {
                    (4.0, 12.0, 60.0)
                };
                within(&format!("{what}, low latency"), s, limits);
            }
        }
    }
}
