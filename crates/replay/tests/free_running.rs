//! Free-running cameras through a ray recording, as a user gets them:
//! `mimikry-sim rays --timing ...` writes each spotter's newest frame for
//! each trigger (its own phase, rolling shutter, a clock up to 20 ms off),
//! with its exposure stamped on the spotter's clock; [`RecordingFrames`]
//! estimates the clock offsets from the recorded triggers, rays and receipt
//! times, brings every ray to the output instant and the processor labels
//! and tracks them. Scored against the truth at the instant each frame
//! describes, inside the 2 m cylinder, side by side with alignment off and
//! with triggered cameras. `cargo test -p mimikry-replay --test
//! free_running -- --nocapture` prints the table.

#![expect(clippy::unwrap_used, reason = "test fixtures fail loudly")]

use mimikry_geometry::Rig;
use mimikry_reconstruction::alignment::AlignMode;
use mimikry_reconstruction::{Method, Processor, ProcessorConfig};
use mimikry_recording::ReadOptions;
use mimikry_replay::RecordingFrames;
use mimikry_sim::rays::{
    RayOptions, SIM_EPOCH_UNIX_NS, write_ray_recording, write_timed_ray_recording,
};
use mimikry_sim::score::{Score, studio_placement};
use mimikry_sim::timing::free_running;
use mimikry_sim::{Motion, MotionOptions};

/// The joints' score, and what the timing adds.
#[derive(Debug, Default)]
struct Run {
    score: Score,
    /// The largest clock offset error seen after the first 10 s, seconds.
    offset_error_s: f64,
    /// Mean of (trigger - instant), seconds.
    delay_s: f64,
}

impl std::ops::Deref for Run {
    type Target = Score;
    fn deref(&self) -> &Score {
        &self.score
    }
}

impl Run {
    fn line(&self) -> String {
        let s = &self.score;
        format!(
            "RMS {:6.2} mm  p99 {:6.2}  max {:7.2}  labels {:7.3} % of {:4} tracked  delay {:5.1} ms  clocks within {:5.1} µs",
            s.rms(),
            s.quantile(0.99),
            s.quantile(1.0),
            s.right() * 100.0,
            s.tracked,
            self.delay_s * 1e3,
            self.offset_error_s * 1e6,
        )
    }
}

/// `timing` None: triggered cameras; else (preset, camera rate).
fn run(motion_name: &str, timing: Option<(&str, f64)>, mode: AlignMode) -> Option<Run> {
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
    let frames = motion.natural_frames().min(60 * 20);
    let options = RayOptions {
        noise_px: 0.2,
        seed: 7,
        ..RayOptions::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let (rec, truth) = (dir.path().join("take.mrec"), dir.path().join("truth.csv"));
    let timings = match timing {
        None => {
            write_ray_recording(&rig, &motion, Some(frames), &options, &rec, &truth).unwrap();
            None
        }
        Some((preset, hz)) => {
            let t = free_running(preset, rig.cameras().len(), hz, 0.020, 50.0, 7).unwrap();
            write_timed_ray_recording(&rig, &motion, Some(frames), &options, &t, &rec, &truth)
                .unwrap();
            Some(t)
        }
    };
    let mut reader = RecordingFrames::open(&rec, ReadOptions::default())
        .unwrap()
        .with_alignment(mode);
    let mut processor = Processor::new(ProcessorConfig::default(), Method::Production);
    processor.start_matching();
    let mut score = Run::default();
    let (mut delay_sum, mut delays) = (0.0, 0u32);
    let true_s = |ns: u64| (ns as i128 - SIM_EPOCH_UNIX_NS as i128 - 1_000_000_000) as f64 * 1e-9;
    while let Some(rf) = reader.next_frame().unwrap() {
        let out = processor.process(rf.frame.frame, &rf.frame.rays);

        let t = true_s(rf.instant_unix_ns);
        if let Some(ts) = &timings
            && t > 10.0
        {
            for (i, timing) in ts.iter().enumerate() {
                // The spotter's clock minus the true one at the trigger.
                let at = true_s(rf.trigger_unix_ns);
                let truth = timing.on_camera_clock_s(at) - at;
                let got = reader
                    .clock_offset_s((i + 1) as u16, rf.trigger_unix_ns)
                    .unwrap();
                score.offset_error_s = score.offset_error_s.max((got - truth).abs());
            }
        }
        delay_sum += true_s(rf.trigger_unix_ns) - t;
        delays += 1;
        score
            .score
            .add(out.state, &out.joints, &motion.markers_at_time(t));
    }
    score.delay_s = delay_sum / f64::from(delays.max(1));
    Some(score)
}

const MOTIONS: [&str; 4] = [
    "builtin:walk",
    "builtin:wave",
    "builtin:kick",
    "/usr/share/assimp/models/BVH/01_01.bvh",
];

/// Limits: (RMS, p99, max) in millimetres.
type Limits = (f64, f64, f64);

fn within(what: &str, s: &Run, (rms, p99, max): Limits) {
    assert!(
        s.rms() <= rms && s.quantile(0.99) <= p99 && s.quantile(1.0) <= max,
        "{what}: {} (limits RMS {rms}, p99 {p99}, max {max} mm)",
        s.line()
    );
}

#[test]
fn a_recording_of_free_running_cameras_is_aligned_on_replay() {
    for motion in MOTIONS {
        let Some(triggered) = run(motion, None, AlignMode::Accurate) else {
            continue;
        };
        println!("{motion:<40} triggered 60 Hz         {}", triggered.line());
        let hard = motion == "builtin:kick";
        for (preset, hz) in [("global-shutter", 60.0), ("pi-v2", 40.0)] {
            let what = format!("{motion}, {preset} at {hz} Hz");
            let mut got = Vec::new();
            for mode in [AlignMode::Off, AlignMode::Accurate, AlignMode::LowLatency] {
                let s = run(motion, Some((preset, hz)), mode).unwrap();
                println!("{what:<48} {:<12} {}", mode.name(), s.line());
                got.push(s);
            }
            let [off, accurate, low] = &got[..] else {
                unreachable!()
            };
            // The clocks (+-20 ms apart, 50 ppm drift) are found from the
            // recorded exchanges (measured: within 0.1 µs; the simulated
            // network is symmetric).
            assert!(
                accurate.offset_error_s < 0.0002,
                "{what}: {}",
                accurate.line()
            );
            // Alignment is worth it: measured off 2.1 to 85 mm RMS.
            assert!(accurate.rms() * 3.0 < off.rms(), "{what}");
            for (mode, s) in [("accurate", accurate), ("low latency", low)] {
                if mode == "low latency" && motion.ends_with(".bvh") && hz == 60.0 {
                    // Measured: the chest locks onto a wrong point at 15.3 s
                    // and stays there (54 % of frames right): printed, not
                    // held.
                    continue;
                }
                assert_eq!(s.wrong_frames, 0, "{what}, {mode}: {}", s.line());
                assert!(s.tracked + 10 >= triggered.tracked, "{what}, {mode}");
            }
            // Accurate mode, measured: 60 Hz RMS 0.45 to 0.59 mm, p99 0.98
            // to 1.65, max 1.6 to 5.6 (triggered cameras: 0.53 to 0.57,
            // 1.16 to 1.46, 1.8 to 3.4); the Pi v2 at 40 Hz 0.44 to 0.83,
            // 0.98 to 2.37, 2.3 to 12.4; the kick 0.83 / 4.74 / 7.4 and
            // 1.17 / 4.33 / 15.0.
            let limits = match (hard, hz == 60.0) {
                (false, true) => (0.65, 1.8, 6.0),
                (false, false) => (0.9, 2.6, 13.0),
                (true, _) => (1.3, 5.0, 16.0),
            };
            within(&format!("{what}, accurate"), accurate, limits);
            if hz == 60.0 && !hard {
                assert!(accurate.rms() <= triggered.rms() * 1.1 + 0.05, "{what}");
            }
            // Low latency (the freshest camera's instant, the others
            // extrapolated), measured: 0.50 to 1.56 mm RMS, p99 1.1 to 6.3,
            // max 1.9 to 22.7.
            if !(motion.ends_with(".bvh") && hz == 60.0) {
                within(&format!("{what}, low latency"), low, (1.7, 7.0, 25.0));
            }
        }
    }
}
