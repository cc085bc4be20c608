//! Latency on loopback: ray-level simulated spotters (no rendering), every
//! process the real binary, built in release mode as users run it (the
//! README demo's build). A subscriber measures the instant each Joints
//! message describes -> its arrival (with triggered cameras the instant is
//! the trigger's; free-running ones, in their own test, describe an
//! earlier one) and trigger -> arrival beside it, and prints the
//! percentiles. The target, p99 <= 2 ms, is a real studio's (a server of
//! its own, the spotters on their Pis); here 7 or 17 processes share two
//! cores, and the p99 is the host's scheduling more than ours: the binaries
//! of the last commit CI passed gave p99 3.6 to 8.0 ms at 120 Hz and 7.6 to
//! 15.3 ms at 240 Hz on the idle 2-core Xeon VM on 2026-12-25 (p50 1.4 to
//! 2.4 ms throughout), where they had given 1.8 and 3.3 to 4.1 ms three
//! days before. So the test holds what a busy shared machine does not move
//! and a regression does: the median (5 ms; measured 1.4 to 2.7), a dropped
//! frame (at once), at most 3 % of the frames closed by the deadline
//! before one spotter's rays came at 120 Hz and 6 % at 240 Hz, where 16
//! spotters share the two cores (measured up to 2.5 %), and a p99 of 15
//! ms at 120 Hz and 30 ms at 240 Hz as the guard against a collapse (the
//! worst runs measured: 11.9 and 19.9 ms). A run over a limit is
//! measured once more, and that run counts. The 120 Hz run is also the
//! soak: the resident memory of every process may grow by less than 5 %
//! after the first half of the run (at most its first minute).
//! `MIMIKRY_LATENCY_SECONDS` sets the length (CI: 60 s at 120 Hz, the
//! memory judged from its 30th second, and 20 s at 240 Hz; 600 before a
//! release); `MIMIKRY_RELEASE_BINARIES=DIR` measures the binaries in `DIR`
//! (another commit's) instead of building.

use std::time::{Duration, Instant};

use mimikry_demo::percentile;
use mimikry_protocol::{CounterName, DaemonKind, Message, TrackingState};
use mimikry_system_tests::{Binaries, Serial, Studio, counter};

/// The tests measure timing: one at a time.
static SERIAL: Serial = Serial::new();

fn seconds(default: f64) -> f64 {
    std::env::var("MIMIKRY_LATENCY_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// What a run measured.
struct Run {
    /// The instant the joints describe -> joints received, milliseconds,
    /// sorted (with triggered cameras the instant is the trigger's).
    latencies: Vec<f64>,
    /// Trigger -> joints received, milliseconds, sorted.
    from_trigger: Vec<f64>,
    /// Frames never published.
    missing: u64,
    /// Frames closed by the deadline without every spotter.
    partial: u64,
    /// Resident memory after the first minute (or half the run) and at the
    /// end, kibibytes, by process.
    memory: Vec<(String, u64, u64)>,
}

/// How the cameras run: triggered (the default), or free-running as the
/// spotters' `[sim]` lines say, aligned as the beholder's `[timing]` lines
/// say.
#[derive(Debug, Clone, Copy, Default)]
struct Cameras {
    spotters_sim: &'static str,
    beholder_timing: &'static str,
}

/// Runs a studio of `cameras` at `rate_hz` for `secs` of tracking.
fn measure(base: u16, cameras: u16, rate_hz: f64, secs: f64, timing: Cameras) -> Run {
    let mut studio = Studio::start_beholder_only_from(
        base,
        cameras,
        rate_hz,
        timing.beholder_timing,
        Binaries::Release,
    );
    studio.add_to_spotters_sim(timing.spotters_sim);
    for i in 1..=cameras {
        studio.start_spotter(i, false);
    }
    studio.calibrate_and_track();
    // What queued up while the commands waited for their acknowledgements
    // is seconds old: not a latency of the system.
    while studio.next(Duration::ZERO).is_some() {}
    let settle = (secs / 2.0).min(60.0);
    let mut early: Option<Vec<(String, u64)>> = None;
    let (mut latencies, mut from_trigger) = (Vec::new(), Vec::new());
    let (mut first, mut last, mut frames) = (None, 0u64, 0u64);
    let mut partial: Option<(u64, u64)> = None;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < secs {
        if early.is_none() && start.elapsed().as_secs_f64() >= settle {
            early = Some(studio.resident_kib());
        }
        let Some(r) = studio.next(Duration::from_millis(200)) else {
            continue;
        };
        match &r.envelope.message {
            Message::Joints(j) => {
                let ms = |since_ns: u64| r.received_unix_ns.saturating_sub(since_ns) as f64 * 1e-6;
                latencies.push(ms(j.instant_unix_ns));
                from_trigger.push(ms(j.trigger_unix_ns));
                first.get_or_insert(r.envelope.frame);
                last = r.envelope.frame;
                frames += 1;
                assert_ne!(
                    j.state,
                    TrackingState::Lost,
                    "tracking lost at frame {last}"
                );
            }
            Message::Status(s) if s.daemon == DaemonKind::Beholder => {
                let p = counter(s, CounterName::PartialFrames).unwrap_or(0);
                partial = Some((partial.map_or(p, |(a, _)| a), p));
            }
            _ => {}
        }
    }
    let expected = first.map_or(0, |f| last - f + 1);
    latencies.sort_by(f64::total_cmp);
    from_trigger.sort_by(f64::total_cmp);
    let (a, b) = partial.unwrap_or((0, 0));
    let late = studio.resident_kib();
    let memory = early
        .unwrap_or_default()
        .into_iter()
        .zip(late)
        .map(|((name, a), (_, b))| (name, a, b))
        .collect();
    Run {
        latencies,
        from_trigger,
        missing: expected.saturating_sub(frames),
        partial: b - a,
        memory,
    }
}

/// The limits a run is held to, milliseconds.
#[derive(Debug, Clone, Copy)]
struct Limits {
    p50_ms: f64,
    p99_ms: f64,
    /// The share of the frames that may be closed by the deadline, percent.
    partial_percent: u64,
}

/// The limits of the triggered runs: the median 5 ms, the p99 and the
/// share closed by the deadline as given.
const fn triggered_limits(p99_ms: f64, partial_percent: u64) -> Limits {
    Limits {
        p50_ms: 5.0,
        p99_ms,
        partial_percent,
    }
}

/// What is wrong with a run of `secs` at `rate_hz`, if anything: fewer
/// than 95 % of the frames it triggers, one missing, more than its share
/// closed by the deadline before one spotter's rays came (still published, with
/// the others' rays; a stall of a busy shared machine longer than the
/// adaptive deadline makes them), or a median or p99 above its limit.
fn problem(run: &Run, secs: f64, rate_hz: f64, limits: Limits) -> Option<String> {
    let (l, missing, partial) = (&run.latencies, run.missing, run.partial);
    let (p50, p99) = (percentile(l, 0.5), percentile(l, 0.99));
    let p99_limit_ms = limits.p99_ms;
    if l.len() as f64 <= secs * rate_hz * 0.95 {
        Some(format!("{} frames in {secs} s", l.len()))
    } else if missing > 0 {
        Some(format!("{missing} frames dropped"))
    } else if partial * 100 > limits.partial_percent * l.len() as u64 {
        Some(format!(
            "{partial} frames closed by the deadline without every spotter"
        ))
    } else if p50 > limits.p50_ms {
        Some(format!("p50 {p50:.3} ms (limit {} ms)", limits.p50_ms))
    } else if p99 > p99_limit_ms {
        Some(format!("p99 {p99:.3} ms (limit {p99_limit_ms} ms)"))
    } else {
        None
    }
}

/// Measures a studio of `cameras` at `rate_hz` for `secs`; a run with a
/// problem is measured once more on the ports at `base + 4`, and that run
/// counts. A regression fails twice; one stall of a shared machine (the
/// spotters and the beholder all share its two cores) does not.
fn measure_judged(
    what: &str,
    (base, cameras, rate_hz): (u16, u16, f64),
    secs: f64,
    timing: Cameras,
    limits: Limits,
) -> Run {
    let run = measure(base, cameras, rate_hz, secs, timing);
    report(what, &run);
    // The beholder publishes every frame it triggered, late spotters or
    // not: a frame that never came is a fault, not a stall.
    assert_eq!(run.missing, 0, "{what}: frames dropped");
    let Some(why) = problem(&run, secs, rate_hz, limits) else {
        return run;
    };
    println!("{why}: measuring once more");
    let run = measure(base + 4, cameras, rate_hz, secs, timing);
    report(&format!("{what}, second run"), &run);
    assert_eq!(run.missing, 0, "{what}: frames dropped in the second run");
    if let Some(why) = problem(&run, secs, rate_hz, limits) {
        panic!("{what}: {why}, in both runs");
    }
    run
}

fn report(what: &str, run: &Run) {
    let (l, missing, partial) = (&run.latencies, run.missing, run.partial);
    let t = &run.from_trigger;
    println!(
        "{what}: {} frames, instant described -> joints p50 {:.3} ms, p99 {:.3} ms, p99.9 {:.3} ms, max {:.3} ms (from the trigger p50 {:.3}, p99 {:.3}); {missing} frames missing, {partial} partial",
        l.len(),
        percentile(l, 0.5),
        percentile(l, 0.99),
        percentile(l, 0.999),
        l.last().copied().unwrap_or(0.0),
        percentile(t, 0.5),
        percentile(t, 0.99),
    );
}

#[test]
fn six_spotters_at_120_hz() {
    let _one = SERIAL.lock();
    let secs = seconds(60.0);
    let triggered = Cameras::default();
    let run = measure_judged(
        "6 spotters at 120 Hz",
        (17260, 6, 120.0),
        secs,
        triggered,
        triggered_limits(15.0, 3),
    );
    let mut memory_ok = true;
    for (name, a, b) in &run.memory {
        let growth = (*b as f64 - *a as f64) / (*a as f64).max(1.0);
        println!(
            "{name}: resident {a} KiB after the first part, {b} KiB at the end ({:+.1} %)",
            growth * 100.0
        );
        memory_ok &= *a > 0 && growth < 0.05;
    }
    assert!(
        memory_ok,
        "resident memory grew by 5 % or more after the first part"
    );
}

#[test]
fn sixteen_spotters_at_240_hz() {
    let _one = SERIAL.lock();
    let secs = seconds(20.0);
    // 17 processes on two cores: p99 3.3 to 4.1 ms measured on the 2-core
    // Xeon VM (2026-12-22, three runs, test-profile binaries), 4.1 and 6.4
    // ms on 2026-12-24; 7.6 to 19.9 ms on 2026-12-25 (release binaries,
    // this commit's and the one before alike, p50 2.2 to 2.7 ms).
    let triggered = Cameras::default();
    measure_judged(
        "16 spotters at 240 Hz",
        (17270, 16, 240.0),
        secs,
        triggered,
        triggered_limits(30.0, 6),
    );
}

/// Free-running global-shutter cameras at 120 Hz (their own phases, 1 ms
/// exposure, each trigger answered with the newest frame complete 2 ms
/// before it), the latency counted as the field counts it: from the
/// instant the joints describe (mid-exposure) to their arrival. Accurate
/// mode waits for every camera's next frame, low latency for none.
///
/// Measured (2-core Xeon VM, 2026-12-24, two runs): accurate p50 13.0 to
/// 13.1 ms, p99 14.3 ms; low latency p50 6.5 to 6.8 ms, p99 8.2 and 14.3
/// (a stall of the machine: 10.9 ms from the trigger); from the trigger
/// p50 3.2 to 3.5 ms either way. Not the time issue's p99 of one frame
/// period + 3 ms (11.3 ms) and 3 ms: the beholder's trigger picks each
/// camera's newest frame, so a frame complete just after a trigger waits
/// for the next one, up to 8.3 ms, and the simulated detection takes its
/// 2 ms; accurate mode's instant is behind the slowest camera's newest
/// frame by its period, exposure and detection (10.8 ms) before the 3 ms
/// the trigger's round costs on this machine. Cameras that stream their
/// frames as they complete would take the trigger's wait out. Held at 25
/// ms, a margin for the shared machine.
#[test]
fn six_free_running_cameras_at_120_hz_in_each_mode() {
    let _one = SERIAL.lock();
    let secs = seconds(20.0);
    let spotters_sim = "timing = \"global-shutter\"\ncamera_fps = 120";
    for (mode, base, limit_ms) in [("accurate", 17280, 25.0), ("low-latency", 17290, 25.0)] {
        let timing = Cameras {
            spotters_sim,
            beholder_timing: match mode {
                "accurate" => "alignment = \"accurate\"\n",
                _ => "alignment = \"low-latency\"\n",
            },
        };
        let what = format!("6 free-running cameras at 120 Hz, {mode}");
        let limits = Limits {
            p50_ms: limit_ms,
            p99_ms: limit_ms,
            partial_percent: 3,
        };
        measure_judged(&what, (base, 6, 120.0), secs, timing, limits);
    }
}
