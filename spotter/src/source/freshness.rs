//! The rules a free-running camera (`rpicam:`, `v4l2:`) answers a trigger
//! by, in one place: how long to wait for a frame due, when the last frame
//! is given again, when a camera has stalled, and when a stopped camera is
//! started again.

use std::time::{Duration, Instant};

/// How long a trigger waits for a frame due any moment: a quarter of a
/// frame period. Beyond it the last frame is given again: the trigger wants
/// what the camera saw last, not one a frame period later.
pub fn short_wait(rate_hz: f64) -> Duration {
    Duration::from_secs_f64(0.25 / rate_hz.max(0.1))
}

/// The longest a camera may go without a new frame: two frame periods and
/// 100 ms.
pub fn stall_timeout(rate_hz: f64) -> Duration {
    Duration::from_secs_f64(2.0 / rate_hz.max(0.1) + 0.1)
}

/// When the last new frame came, and what a trigger that found none gets.
#[derive(Debug, Clone, Copy, Default)]
pub struct Freshness {
    last_new_frame: Option<Instant>,
}

impl Freshness {
    /// A new frame came now.
    pub fn new_frame(&mut self) {
        self.last_new_frame = Some(Instant::now());
    }

    /// The camera (re)started: no frame yet.
    pub fn restarted(&mut self) {
        self.last_new_frame = None;
    }

    /// No new frame within the short wait: `Ok` to give the last frame
    /// again, or why the camera counts as stalled (no frame yet, or none
    /// for `stall_timeout(rate_hz)`).
    pub fn no_new_frame(&self, rate_hz: f64) -> Result<(), String> {
        let stall = stall_timeout(rate_hz);
        if self.last_new_frame.is_some_and(|t| t.elapsed() < stall) {
            Ok(())
        } else {
            Err(format!(
                "no frame for {} ms (the camera stalled)",
                stall.as_millis()
            ))
        }
    }
}

/// When a failed camera may be started again: at once after the first
/// failure, then after 0.25 s, doubling up to 5 s; a frame resets it.
#[derive(Debug, Clone, Copy)]
pub struct Backoff {
    failures: u32,
    next_try: Instant,
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff {
            failures: 0,
            next_try: Instant::now(),
        }
    }
}

impl Backoff {
    /// The pause after `failures` failures in a row.
    pub fn pause_after(failures: u32) -> Duration {
        if failures <= 1 {
            Duration::ZERO
        } else {
            Duration::from_secs_f64((0.25 * 2f64.powi(failures as i32 - 2)).min(5.0))
        }
    }

    /// The camera failed: schedules the next try and returns the pause.
    pub fn failed(&mut self) -> Duration {
        self.failures = self.failures.saturating_add(1);
        let pause = Self::pause_after(self.failures);
        self.next_try = Instant::now() + pause;
        pause
    }

    /// The camera delivered.
    pub fn succeeded(&mut self) {
        self.failures = 0;
    }

    /// How long until the next try may be made, if it may not be made now.
    pub fn wait_left(&self) -> Option<Duration> {
        let now = Instant::now();
        (now < self.next_try).then(|| self.next_try - now)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_starts_at_once_then_doubles_to_five_seconds() {
        let pauses: Vec<f64> = (1..=8)
            .map(|n| Backoff::pause_after(n).as_secs_f64())
            .collect();
        assert_eq!(pauses, [0.0, 0.25, 0.5, 1.0, 2.0, 4.0, 5.0, 5.0]);
        let mut b = Backoff::default();
        assert_eq!(b.wait_left(), None);
        assert_eq!(b.failed(), Duration::ZERO);
        assert_eq!(b.failed(), Duration::from_millis(250));
        assert!(
            b.wait_left()
                .is_some_and(|w| w > Duration::from_millis(200))
        );
        b.succeeded();
        assert_eq!(b.failed(), Duration::ZERO);
    }

    #[test]
    fn a_camera_without_frames_has_stalled_one_with_a_recent_frame_repeats() {
        let mut f = Freshness::default();
        let e = f.no_new_frame(40.0).unwrap_err();
        assert!(e.contains("no frame for 150 ms"), "{e}");
        f.new_frame();
        assert_eq!(f.no_new_frame(40.0), Ok(()));
        f.restarted();
        assert!(f.no_new_frame(40.0).is_err());
        assert_eq!(short_wait(40.0), Duration::from_secs_f64(0.00625));
    }
}
