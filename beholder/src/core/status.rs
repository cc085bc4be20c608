//! The beholder's Status: its counters, the spotters' presence and the
//! notice for the user.

use std::time::Duration;

use mimikry_protocol::{Counter, CounterName, DaemonKind, Status};

use super::Core;

/// The counters the shell keeps (its sockets, threads, VMC socket and
/// recording file), handed to the core for the Status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ShellCounters {
    /// Triggers sent.
    pub triggers: u64,
    /// Messages that did not decode or came on the wrong socket.
    pub bad_messages: u64,
    /// Messages dropped because the processing queue was full.
    pub dropped_to_core: u64,
    /// Commands forwarded to the spotters.
    pub commands_forwarded: u64,
    /// Messages a socket refused to send (no peer, queue full).
    pub send_dropped: u64,
    /// VMC packets sent.
    pub vmc_packets: u64,
    /// VMC packets that could not be sent or skeletons not solved.
    pub vmc_send_errors: u64,
    /// Bytes in the open recording (0 when none is open).
    pub recording_bytes: u64,
}

/// When the Statuses go out: the last one, whether one is due at once,
/// and the frames processed.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Pace {
    /// Frames processed since the start.
    pub(super) frames_done: u64,
    frames_since_status: u64,
    last_status: Duration,
    /// Send a Status at the next poll (a spotter came or went).
    pub(super) status_now: bool,
}

impl Pace {
    /// A frame was processed.
    pub(super) fn frame(&mut self) {
        self.frames_done += 1;
        self.frames_since_status += 1;
    }

    /// When the next Status is due, with one every `every`.
    pub(super) fn next_status(&self, every: Duration) -> Duration {
        if self.status_now {
            self.last_status
        } else {
            self.last_status + every
        }
    }

    /// Whether a Status is due at `at`: if so, the frame rate since the
    /// last one (Hz), and the next period starts.
    pub(super) fn status_due(&mut self, at: Duration, every: Duration) -> Option<f64> {
        if !(std::mem::take(&mut self.status_now) || at.saturating_sub(self.last_status) >= every) {
            return None;
        }
        let elapsed_s = at.saturating_sub(self.last_status).as_secs_f64().max(1e-3);
        let frame_rate_hz = self.frames_since_status as f64 / elapsed_s;
        self.last_status = at;
        self.frames_since_status = 0;
        Some(frame_rate_hz)
    }
}

impl Core {
    /// The Status at `at`.
    pub(super) fn status(
        &mut self,
        frame_rate_hz: f32,
        at: Duration,
        now_unix_ns: u64,
        shell: &ShellCounters,
    ) -> Status {
        let a = self.frames.assembler.counters();
        let mut counters = vec![
            Counter::new(CounterName::Frames, self.pace.frames_done),
            Counter::new(CounterName::Triggers, shell.triggers),
            Counter::new(CounterName::BadMessages, shell.bad_messages),
            Counter::new(CounterName::DroppedMessages, shell.dropped_to_core),
            Counter::new(CounterName::LateRays, a.late_rays),
            Counter::new(CounterName::UnregisteredRays, a.unregistered_rays),
            Counter::new(CounterName::PartialFrames, a.partial_frames),
            Counter::new(CounterName::CompleteFrames, a.complete_frames),
            Counter::new(CounterName::VmcPackets, shell.vmc_packets),
            Counter::new(CounterName::VmcSendErrors, shell.vmc_send_errors),
            Counter::new(
                CounterName::LateOrDuplicateMessages,
                self.frames.late_or_duplicate,
            ),
            Counter::new(CounterName::CommandsForwarded, shell.commands_forwarded),
            Counter::new(CounterName::SendDropped, shell.send_dropped),
            Counter::new(CounterName::SpottersOnline, self.spotters.online() as u64),
            Counter::new(CounterName::SpottersKnown, self.spotters.len() as u64),
        ];
        counters.push(Counter::new(
            CounterName::FrameDeadlineUs,
            self.frames.deadline.current().as_micros() as u64,
        ));
        counters.push(Counter::new(
            CounterName::AlignmentMode,
            self.frames.alignment.mode().code(),
        ));
        counters.push(Counter::new(
            CounterName::AlignmentDelayUs,
            (self.frames.alignment.delay_s() * 1e6).round() as u64,
        ));
        for (id, s) in self.spotters.iter() {
            if let Some(age_s) = self.frames.alignment.frame_ages_s().get(&id) {
                counters.push(Counter::new(
                    CounterName::SpotterFrameAgeUs(id),
                    CounterName::signed((age_s * 1e6).round() as i64),
                ));
            }
            counters.push(Counter::new(
                CounterName::SpotterOnline(id),
                u64::from(s.online),
            ));
            if let Some(offset_s) = self.frames.clocks.offset_s(id, now_unix_ns) {
                counters.push(Counter::new(
                    CounterName::SpotterClockOffsetUs(id),
                    CounterName::signed((offset_s * 1e6).round() as i64),
                ));
            }
            if let Some(p99) = self.frames.deadline.delivery_p99(id) {
                counters.push(Counter::new(
                    CounterName::SpotterDeliveryUs(id),
                    p99.as_micros() as u64,
                ));
            }
        }
        self.watch_counters(&mut counters);
        // A refusal: the counter while the refused command is the one
        // acknowledged, its reason in the first Status's message (then the
        // notice again: a refusal hides no prompt for long).
        let mut message = self.notice.as_ref().map(|n| n.text());
        if let Some(r) = self.acks.refused.as_mut() {
            counters.push(Counter::new(
                CounterName::RefusedCommand,
                u64::from(r.command_id),
            ));
            if !r.said {
                r.said = true;
                message = Some(r.why.clone());
            }
        }
        if let Some(since) = self.recording_since {
            counters.push(Counter::new(
                CounterName::RecordingBytes,
                shell.recording_bytes,
            ));
            counters.push(Counter::new(
                CounterName::RecordingMs,
                at.saturating_sub(since).as_millis() as u64,
            ));
        }
        Status {
            daemon: DaemonKind::Beholder,
            state: format!("{:?}", self.processor.state()),
            frame_rate_hz,
            calibrated: self.frames.assembler.all_calibrated(),
            reprojection_rms_px: None,
            blobs_per_frame: 0.0,
            acked_command_id: self.acks.acked,
            message,
            counters,
        }
    }
}
