//! The frame deadline in the core: fixed, and adaptive to slow, slowing
//! and silent spotters.

use std::time::Duration;

use mimikry_protocol::{CounterName, Status};

use super::*;
use crate::config::{BeholderConfig, DeadlineMode};
use crate::core::Core;

/// A core with a fixed 12 ms frame deadline that two spotters said hello
/// to at time zero.
fn fixed_12_ms_with_two_spotters() -> Core {
    let mut cfg = BeholderConfig::default();
    cfg.timing.deadline = DeadlineMode::Fixed;
    cfg.timing.frame_deadline_ms = 12.0;
    let mut c = Core::new(cfg, EPOCH, false);
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    c
}

#[test]
fn a_frame_closes_when_every_spotter_delivered_or_at_its_deadline() {
    let mut c = fixed_12_ms_with_two_spotters();
    let mut out = Vec::new();
    c.trigger_sent(1, 100 * MS, 1_000, vec![], &mut out);
    c.trigger_sent(2, 116 * MS, 2_000, vec![], &mut out);
    feed(&mut c, rays(1, 1, 1), b"r", 101 * MS);
    feed(&mut c, rays(2, 1, 1), b"r", 102 * MS);
    feed(&mut c, rays(1, 1, 2), b"r", 117 * MS);
    // Frame 1 is complete; frame 2 waits for spotter 2 until its deadline.
    assert_eq!(joints(&poll(&mut c, 118 * MS)), vec![(1, 1_000)]);
    assert!(joints(&poll(&mut c, 127 * MS)).is_empty());
    assert_eq!(joints(&poll(&mut c, 129 * MS)), vec![(2, 2_000)]);
    // Spotter 2's rays for frame 2 come too late.
    feed(&mut c, rays(2, 1, 2), b"r", 130 * MS);
    let s = statuses(&poll(&mut c, 2000 * MS));
    assert_eq!(counter(&s[0], CounterName::Frames), 2);
    assert_eq!(counter(&s[0], CounterName::CompleteFrames), 1);
    assert_eq!(counter(&s[0], CounterName::PartialFrames), 1);
    assert_eq!(counter(&s[0], CounterName::LateOrDuplicateMessages), 1);
}

/// Frames `first..first + n` triggered every 16 ms from `start`; spotter
/// 1 delivers after 3 ms, spotter 2 after `slow` (if at all); polled each
/// millisecond. Returns the frames published, in order, and the Statuses.
fn run_frames(
    c: &mut Core,
    first: u64,
    n: u64,
    start: Duration,
    slow: Option<Duration>,
) -> (Vec<u64>, Vec<Status>) {
    let mut published = Vec::new();
    let mut status = Vec::new();
    for f in first..first + n {
        let t = start + (f - first) as u32 * 16 * MS;
        let mut out = Vec::new();
        c.trigger_sent(f, t, f, vec![], &mut out);
        for ms in 0..16 {
            let now = t + ms * MS;
            if ms == 3 {
                feed(c, rays(1, 1, f), b"r", now);
            }
            if slow.is_some_and(|d| d == ms * MS) {
                feed(c, rays(2, 1, f), b"r", now);
            }
            let out = poll(c, now);
            published.extend(joints(&out).into_iter().map(|(f, _)| f));
            status.extend(statuses(&out));
        }
    }
    (published, status)
}

#[test]
fn the_adaptive_deadline_waits_for_a_slow_spotter_until_it_goes_offline() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    // Spotter 2 needs 14 ms, longer than the old fixed 12 ms: every frame
    // waits for it and closes complete.
    let (published, status) = run_frames(&mut c, 1, 70, Duration::ZERO, Some(14 * MS));
    assert_eq!(published, (1..=70).collect::<Vec<_>>());
    let s = status.last().expect("the status at 1 s");
    assert!(counter(s, CounterName::CompleteFrames) >= 60, "{s:?}");
    assert_eq!(counter(s, CounterName::PartialFrames), 0);
    assert_eq!(counter(s, CounterName::SpotterDeliveryUs(1)), 3_000);
    assert_eq!(counter(s, CounterName::SpotterDeliveryUs(2)), 14_000);
    assert_eq!(counter(s, CounterName::FrameDeadlineUs), 16_000);
    // Spotter 2 falls silent: once it is offline, frames wait only as long
    // as spotter 1 needs.
    let (published, _) = run_frames(&mut c, 71, 60, 1120 * MS, None);
    assert_eq!(published, (71..=130).collect::<Vec<_>>());
    assert_eq!(c.spotters().online(), 1);
    assert_eq!(c.frames.deadline.current(), 5 * MS);
}

#[test]
fn rays_after_their_frame_closed_lengthen_the_deadline() {
    let mut c = core();
    feed(&mut c, hello(1, true), b"h1", Duration::ZERO);
    feed(&mut c, hello(2, true), b"h2", Duration::ZERO);
    // Both fast at first: the deadline is 5 ms.
    run_frames(&mut c, 1, 20, Duration::ZERO, Some(3 * MS));
    assert_eq!(c.frames.deadline.current(), 5 * MS);
    // Spotter 2 slows to 9 ms: its first frame closes without it, but its
    // late rays count and no later frame closes without it.
    let (published, _) = run_frames(&mut c, 21, 30, 320 * MS, Some(9 * MS));
    assert_eq!(published, (21..=50).collect::<Vec<_>>());
    assert_eq!(c.frames.assembler.counters().partial_frames, 1);
    assert_eq!(c.frames.deadline.current(), 11 * MS);
}

#[test]
fn the_core_says_when_it_next_needs_the_time() {
    let mut c = fixed_12_ms_with_two_spotters();
    let just_before = |t: Duration| t - Duration::from_nanos(1);
    // The hellos are told at once.
    assert_eq!(c.poll_timeout(), Duration::ZERO);
    assert_eq!(statuses(&poll(&mut c, Duration::ZERO)).len(), 1);
    // Then nothing until the spotters' silence limit (600 ms), before the
    // next Status (1 s).
    assert_eq!(c.poll_timeout(), 600 * MS + Duration::from_nanos(1));
    let mut out = Vec::new();
    c.trigger_sent(1, 100 * MS, 1_000, vec![], &mut out);
    feed(&mut c, rays(1, 1, 1), b"r", 101 * MS);
    feed(&mut c, rays(2, 1, 1), b"r", 101 * MS);
    assert!(
        joints(&poll(&mut c, 101 * MS)).len() == 1,
        "complete at once"
    );
    // A frame spotter 2 does not deliver: due at its deadline, not before.
    c.trigger_sent(2, 116 * MS, 2_000, vec![], &mut out);
    feed(&mut c, rays(1, 1, 2), b"r", 117 * MS);
    let due = c.poll_timeout();
    assert_eq!(due, 128 * MS);
    assert!(joints(&poll(&mut c, just_before(due))).is_empty());
    assert_eq!(joints(&poll(&mut c, due)), vec![(2, 2_000)]);
    // Spotter 2 goes silent past its limit (600 ms after 101 ms), before
    // the next Status (1 s): said at once.
    let offline = c.poll_timeout();
    assert_eq!(offline, 701 * MS + Duration::from_nanos(1));
    assert!(statuses(&poll(&mut c, just_before(offline))).is_empty());
    assert_eq!(statuses(&poll(&mut c, offline)).len(), 1, "told at once");
    // Spotter 1 (heard at 117 ms) next, then only the Status a second on.
    let offline_1 = c.poll_timeout();
    assert_eq!(offline_1, 717 * MS + Duration::from_nanos(1));
    assert_eq!(statuses(&poll(&mut c, offline_1)).len(), 1);
    let next = c.poll_timeout();
    assert_eq!(next, offline_1 + 1000 * MS);
    assert!(statuses(&poll(&mut c, just_before(next))).is_empty());
    assert_eq!(statuses(&poll(&mut c, next)).len(), 1);
}
