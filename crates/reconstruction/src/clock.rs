//! Each spotter's clock against the beholder's, from the messages a frame
//! already carries: the trigger leaves the beholder at `t1` (its clock),
//! the spotter takes it up at `t2` and sends its rays at `t3` (its clock),
//! the rays arrive at `t4` (the beholder's). As in NTP, the spotter's clock
//! is ahead by `((t2 - t1) + (t3 - t4)) / 2`, exactly so when both ways
//! take as long; a sample's round trip `(t4 - t1) - (t3 - t2)` bounds how
//! wrong it can be. Queueing only ever adds delay, so of each second's
//! samples the one with the shortest round trip is kept, and the offset is
//! a straight line (offset and drift) fitted through the kept samples of
//! the last [`SPAN_S`] seconds. No PTP, no extra messages; chrony or PTP on
//! the machines only make the line flat.
//!
//! `t2` is when the spotter took the trigger up (the Rays'
//! `captured_unix_ns`), not when its camera exposed the frame (the Rays'
//! `exposure`, which the offset brings to the beholder's clock). Pure: the
//! live beholder and a replay (from the recorded triggers, rays and
//! receipt times) estimate alike.

use std::collections::{BTreeMap, VecDeque};

/// Seconds of kept samples the line is fitted through.
pub const SPAN_S: f64 = 10.0;

/// One second's best sample: when (beholder clock, seconds since its
/// first), the offset and the round trip (seconds).
#[derive(Debug, Clone, Copy)]
struct Kept {
    at_s: f64,
    offset_s: f64,
    round_trip_s: f64,
}

#[derive(Debug, Clone, Default)]
struct Spotter {
    kept: VecDeque<Kept>,
    /// The best sample of the second under way.
    current: Option<Kept>,
    /// The fitted line: its offset (seconds) at an instant (seconds since
    /// the first exchange), its drift (seconds per second), the instant.
    fit: Option<(f64, f64, f64)>,
}

/// The spotters' clock offsets.
#[derive(Debug, Clone, Default)]
pub struct Clocks {
    origin_ns: Option<u64>,
    spotters: BTreeMap<u16, Spotter>,
}

impl Clocks {
    /// One exchange of spotter `spotter_id` (nanoseconds: `t1`, `t4` on the
    /// beholder's clock, `t2`, `t3` on the spotter's).
    pub fn exchange(&mut self, spotter_id: u16, t1: u64, t2: u64, t3: u64, t4: u64) {
        if t1 == 0 || t2 == 0 || t3 == 0 || t4 < t1 || t3 < t2 {
            return;
        }
        let origin = *self.origin_ns.get_or_insert(t1);
        let s = |a: u64, b: u64| (a as i128 - b as i128) as f64 * 1e-9;
        let sample = Kept {
            at_s: s(t4, origin),
            offset_s: (s(t2, t1) + s(t3, t4)) / 2.0,
            round_trip_s: s(t4, t1) - s(t3, t2),
        };
        let sp = self.spotters.entry(spotter_id).or_default();
        match sp.current {
            Some(c) if sample.at_s.floor() > c.at_s.floor() => {
                sp.kept.push_back(c);
                while sp
                    .kept
                    .front()
                    .is_some_and(|k| sample.at_s - k.at_s > SPAN_S)
                {
                    sp.kept.pop_front();
                }
                sp.current = Some(sample);
                sp.fit = fit(&sp.kept, c);
            }
            Some(c) if c.round_trip_s <= sample.round_trip_s => {}
            _ => {
                sp.current = Some(sample);
                if sp.kept.is_empty() {
                    sp.fit = Some((sample.offset_s, 0.0, sample.at_s));
                }
            }
        }
    }

    /// The spotter's clock minus the beholder's now (`now_ns`, beholder
    /// clock), seconds; `None` before its first exchange.
    pub fn offset_s(&self, spotter_id: u16, now_ns: u64) -> Option<f64> {
        let (offset, drift, at) = self.spotters.get(&spotter_id)?.fit?;
        let now_s = (now_ns as i128 - self.origin_ns? as i128) as f64 * 1e-9;
        Some(offset + drift * (now_s - at))
    }

    /// The spotter went offline (it may come back with another clock).
    pub fn forget(&mut self, spotter_id: u16) {
        self.spotters.remove(&spotter_id);
    }
}

/// The least-squares line through the kept samples (offset at the newest,
/// drift); with fewer than three, the newest sample and no drift.
fn fit(kept: &VecDeque<Kept>, newest: Kept) -> Option<(f64, f64, f64)> {
    if kept.len() < 3 {
        return Some((newest.offset_s, 0.0, newest.at_s));
    }
    let n = kept.len() as f64;
    let mt = kept.iter().map(|k| k.at_s).sum::<f64>() / n;
    let mo = kept.iter().map(|k| k.offset_s).sum::<f64>() / n;
    let (mut stt, mut sto) = (0.0, 0.0);
    for k in kept {
        stt += (k.at_s - mt) * (k.at_s - mt);
        sto += (k.at_s - mt) * (k.offset_s - mo);
    }
    let drift = if stt > 0.0 { sto / stt } else { 0.0 };
    Some((mo + drift * (newest.at_s - mt), drift, newest.at_s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Triggers at 60 Hz for `seconds`; the spotter's clock is
    /// `offset_s` ahead and runs `drift_ppm` fast; each way takes 0.2 ms
    /// plus an exponential queueing delay of mean `queue_ms` (more on the
    /// way back, as rays are larger); the spotter answers 3 to 12 ms after
    /// the trigger. Returns the worst error of the estimate over the last
    /// `check_s` seconds, and the estimator.
    fn simulate(
        offset_s: f64,
        drift_ppm: f64,
        queue_ms: f64,
        seconds: f64,
        check_s: f64,
    ) -> (f64, Clocks) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut clocks = Clocks::default();
        let start_ns = 1_767_225_600_000_000_000_u64;
        let spotter_clock = |true_s: f64| {
            (start_ns as f64 + (true_s * (1.0 + drift_ppm * 1e-6) + offset_s) * 1e9) as u64
        };
        let queue = |rng: &mut rand_chacha::ChaCha8Rng, mean_ms: f64| {
            0.0002 + -(1.0 - rng.random::<f64>()).ln() * mean_ms * 1e-3
        };
        let mut worst: f64 = 0.0;
        let frames = (seconds * 60.0) as u64;
        for f in 0..frames {
            let t1 = f as f64 / 60.0;
            let t2 = t1 + queue(&mut rng, queue_ms);
            let t3 = t2 + rng.random_range(0.003..0.012);
            let t4 = t3 + queue(&mut rng, queue_ms * 2.0);
            let beholder = |s: f64| start_ns + (s * 1e9) as u64;
            clocks.exchange(
                1,
                beholder(t1),
                spotter_clock(t2),
                spotter_clock(t3),
                beholder(t4),
            );
            if t4 >= seconds - check_s {
                let true_offset = (spotter_clock(t4) as f64 - beholder(t4) as f64) * 1e-9;
                let est = clocks.offset_s(1, beholder(t4)).unwrap();
                worst = worst.max((est - true_offset).abs());
            }
        }
        (worst, clocks)
    }

    #[test]
    fn offsets_are_known_within_a_fifth_of_a_millisecond_within_ten_seconds() {
        for offset_s in [-0.02, 0.0, 0.013, 0.02] {
            // From the 10th second on, with up to a millisecond of queueing.
            let (worst, _) = simulate(offset_s, 0.0, 1.0, 20.0, 10.0);
            println!("offset {offset_s} s: worst error {:.1} µs", worst * 1e6);
            assert!(worst < 0.0002, "offset {offset_s} s: worst error {worst} s");
        }
    }

    #[test]
    fn a_drifting_clock_is_followed() {
        let (worst, clocks) = simulate(0.015, 50.0, 1.0, 60.0, 50.0);
        println!("50 ppm: worst error {:.1} µs", worst * 1e6);
        assert!(worst < 0.0002, "worst error {worst} s");
        let (_, drift, _) = clocks.spotters[&1].fit.unwrap();
        assert!((drift - 50e-6).abs() < 10e-6, "drift {drift}");
    }

    #[test]
    fn nonsense_exchanges_are_ignored_and_a_spotter_can_be_forgotten() {
        let mut c = Clocks::default();
        c.exchange(1, 0, 5, 6, 7);
        c.exchange(1, 10, 5, 4, 20);
        c.exchange(1, 10, 5, 6, 9);
        assert_eq!(c.offset_s(1, 30), None);
        c.exchange(1, 1_000, 11_000, 12_000, 3_000);
        assert!((c.offset_s(1, 3_000).unwrap() - 9_500e-9).abs() < 1e-12);
        c.forget(1);
        assert_eq!(c.offset_s(1, 3_000), None);
    }
}
