//! Bookkeeping for bad messages: count every one, log only a few.
//!
//! Pure (the caller passes the time), so a receiver thread and its tests share it.

use std::collections::BTreeMap;
use std::time::Duration;

use crate::DecodeError;

/// Counts bad messages per error kind and rate-limits their log lines.
#[derive(Debug, Clone)]
pub struct BadMessageLog {
    min_interval: Duration,
    counts: BTreeMap<&'static str, u64>,
    last_logged: Option<Duration>,
    suppressed: u64,
}

/// What to log for one bad message, when the rate limit allows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLine {
    /// The error as text.
    pub error: String,
    /// Bad messages not logged since the previous line.
    pub suppressed_since_last: u64,
}

impl BadMessageLog {
    /// At most one log line per `min_interval`.
    pub fn new(min_interval: Duration) -> Self {
        BadMessageLog {
            min_interval,
            counts: BTreeMap::new(),
            last_logged: None,
            suppressed: 0,
        }
    }

    /// Counts `error` seen at time `now` (any monotonic clock) and returns a
    /// line to log if the last one is at least `min_interval` old.
    pub fn record(&mut self, error: &DecodeError, now: Duration) -> Option<LogLine> {
        *self.counts.entry(error.counter_name()).or_insert(0) += 1;
        let due = self
            .last_logged
            .is_none_or(|last| now.saturating_sub(last) >= self.min_interval);
        if due {
            self.last_logged = Some(now);
            let suppressed_since_last = std::mem::take(&mut self.suppressed);
            Some(LogLine {
                error: error.to_string(),
                suppressed_since_last,
            })
        } else {
            self.suppressed += 1;
            None
        }
    }

    /// Total bad messages.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }

    /// Count per error kind (`bad_magic`, `payload_too_large`, ...).
    pub fn counts(&self) -> &BTreeMap<&'static str, u64> {
        &self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_all_logs_one_per_interval() {
        let mut log = BadMessageLog::new(Duration::from_secs(1));
        let err = DecodeError::BadMagic { found: *b"abcd" };
        let mut lines = Vec::new();
        // 10,000 bad messages over 5 s.
        for i in 0..10_000u64 {
            let now = Duration::from_micros(i * 500);
            if let Some(line) = log.record(&err, now) {
                lines.push(line);
            }
        }
        assert_eq!(log.total(), 10_000);
        assert_eq!(log.counts()["bad_magic"], 10_000);
        assert_eq!(lines.len(), 5, "one line per second over 5 s");
        assert_eq!(lines[0].suppressed_since_last, 0);
        assert_eq!(lines[1].suppressed_since_last, 1999);
    }
}
