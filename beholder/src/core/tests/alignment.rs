//! Temporal alignment in the core: the Joints describe the output instant
//! of the mode, which the mimic switches.

use std::time::Duration;

use mimikry_protocol::{AlignMode, CommandAction, CounterName, Exposure, Message, Status};

use super::*;
use crate::config::BeholderConfig;
use crate::core::Core;

const T0_NS: u64 = 1_800_000_000_000_000_000;

/// Frames `frames` at 60 Hz from spotters 1 and 2, whose cameras
/// exposed 30 and 25 ms before each trigger; the instant each frame's
/// Joints describe, as nanoseconds behind its trigger.
fn behind_ns(c: &mut Core, frames: std::ops::RangeInclusive<u64>) -> Vec<i128> {
    let mut behind = Vec::new();
    for n in frames {
        let trigger_ns = T0_NS + n * 16_666_667;
        let at = Duration::from_nanos(n * 16_666_667);
        let mut out = Vec::new();
        c.trigger_sent(n, at, trigger_ns, b"t".to_vec(), &mut out);
        for (id, lag_ns) in [(1u16, 30_000_000u64), (2, 25_000_000)] {
            let mut env = rays(id, 1, n);
            if let Message::Rays(r) = &mut env.message {
                r.exposure = Some(Exposure {
                    start_unix_ns: trigger_ns - lag_ns,
                    exposure_ns: 0,
                    readout_ns: 0,
                    rows_px: 480,
                    camera_frame: n,
                });
            }
            feed(c, env, b"r", at + MS);
        }
        let mut out = Vec::new();
        c.poll(at + 2 * MS, trigger_ns, &ShellCounters::default(), &mut out);
        for e in &out {
            if let Effect::Publish(env) = e
                && let Message::Joints(j) = &env.message
            {
                assert_eq!(j.trigger_unix_ns, trigger_ns);
                behind.push(i128::from(j.trigger_unix_ns) - i128::from(j.instant_unix_ns));
            }
        }
    }
    behind
}

#[test]
fn the_joints_describe_the_modes_instant_and_the_mimic_switches_it() {
    // A Status every 50 ms, before the spotters fall silent.
    let mut cfg = BeholderConfig::default();
    cfg.timing.status_rate_hz = 20.0;
    let mut c = Core::new(cfg, EPOCH, false);
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    // Accurate (the default): as far behind as the older camera.
    let accurate = behind_ns(&mut c, 1..=5);
    assert_eq!(accurate.len(), 5);
    assert!(
        accurate.iter().all(|b| (b - 30_000_000).abs() < 1000),
        "{accurate:?}"
    );
    let s = statuses(&poll(&mut c, 160 * MS));
    let mode = |s: &Status| AlignMode::from_code(counter(s, CounterName::AlignmentMode));
    assert_eq!(mode(&s[0]), Some(AlignMode::Accurate));
    assert_eq!(counter(&s[0], CounterName::AlignmentDelayUs), 30_000);
    assert_eq!(
        s[0].signed_counter(CounterName::SpotterFrameAgeUs(2)),
        Some(25_000)
    );
    // Low latency: the fresher camera's instant (the delay comes down
    // from the accurate mode's at once: a mode change starts afresh).
    let action = CommandAction::SetAlignment {
        mode: AlignMode::LowLatency,
    };
    command(&mut c, 7, action, 160 * MS);
    let low = behind_ns(&mut c, 11..=15);
    assert!(low.iter().all(|b| (b - 25_000_000).abs() < 1000), "{low:?}");
    // Off: the trigger's.
    let action = CommandAction::SetAlignment {
        mode: AlignMode::Off,
    };
    command(&mut c, 8, action, 260 * MS);
    assert!(behind_ns(&mut c, 16..=18).iter().all(|b| *b == 0));
    let s = statuses(&poll(&mut c, 400 * MS));
    assert_eq!(mode(&s[0]), Some(AlignMode::Off));
    assert_eq!(s[0].acked_command_id, Some(8));
}
