//! When the core next needs the time, as quinn-proto's `poll_timeout`: the
//! shell sleeps until a message comes or this instant, whichever is first,
//! instead of waking every few milliseconds to ask.

use std::time::Duration;

use super::Core;

impl Core {
    /// The instant (on the clock `poll` is given) at which [`Core::poll`]
    /// next has something to do if no message comes before: the oldest
    /// pending frame's deadline, a spotter's silence limit, the wand's
    /// progress, the next Status. At or before the last `poll`'s instant
    /// when something is due at once.
    pub fn poll_timeout(&self) -> Duration {
        let status = self.pace.next_status(self.status_every());
        let (timeout, idle_timeout) = self.spotter_timeouts();
        [
            self.frames
                .assembler
                .next_due(self.frames.deadline.current()),
            self.spotters.next_expiry(timeout, idle_timeout),
            self.wand_progress_next(),
        ]
        .into_iter()
        .flatten()
        .fold(status, Duration::min)
    }

    /// How often a Status goes out.
    pub(super) fn status_every(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.cfg.timing.status_rate_hz)
    }

    /// How long a calibrated and an uncalibrated spotter may stay silent
    /// before they count as offline. A spotter without a pose sends no rays,
    /// only its Status once a second: it gets three of those.
    pub(super) fn spotter_timeouts(&self) -> (Duration, Duration) {
        let timeout = Duration::from_secs_f64(self.cfg.timing.spotter_timeout_ms / 1000.0);
        (timeout, timeout.max(Duration::from_secs(3)))
    }
}
