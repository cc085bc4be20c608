//! The counters a daemon reports in its [`Status`]: one name per counter,
//! shared by the daemons that send them and every reader (the mimic, the
//! demo, the tests), so a misspelt name is a compile error rather than a
//! silent zero. On the wire a counter is still its name as a string.

use std::borrow::Cow;

use crate::{Counter, Status};

/// A counter's name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CounterName {
    /// Triggers sent (beholder) or received (spotter).
    Triggers,
    /// Frames processed (beholder) or captured (spotter).
    Frames,
    /// Messages that failed to decode.
    BadMessages,
    /// Beholder: messages the socket thread dropped because processing was behind.
    DroppedMessages,
    /// Beholder: rays that came after their frame was closed.
    LateRays,
    /// Beholder: rays from spotters not registered and calibrated.
    UnregisteredRays,
    /// Beholder: frames closed by the deadline with spotters missing.
    PartialFrames,
    /// Beholder: frames with every online spotter's rays.
    CompleteFrames,
    /// Beholder: VMC packets sent.
    VmcPackets,
    /// Beholder: VMC packets that failed to send.
    VmcSendErrors,
    /// Beholder: messages for frames already closed or seen twice.
    LateOrDuplicateMessages,
    /// Beholder: commands forwarded to the spotters.
    CommandsForwarded,
    /// Beholder: spotters online now.
    SpottersOnline,
    /// Beholder: spotters that ever said Hello.
    SpottersKnown,
    /// Beholder: whether the spotter with this id is online (1 or 0).
    SpotterOnline(u16),
    /// Beholder: how long a frame waits now for a spotter that has not
    /// delivered, microseconds after its trigger.
    FrameDeadlineUs,
    /// Beholder: the 99th percentile of this spotter's recent delivery
    /// times (trigger sent to its rays received), microseconds.
    SpotterDeliveryUs(u16),
    /// Beholder: this spotter's clock minus the beholder's, microseconds,
    /// signed (see [`CounterName::signed`]).
    SpotterClockOffsetUs(u16),
    /// Beholder: how far the output instant is behind the trigger,
    /// microseconds (temporal alignment's accurate mode; 0 otherwise).
    AlignmentDelayUs,
    /// Beholder: the temporal alignment's mode: 0 accurate, 1 low latency,
    /// 2 off.
    AlignmentMode,
    /// Beholder: the median distance of this spotter's rays from the
    /// tracked markers over the continuous calibration's window,
    /// micrometres (while tracking, with enough rays matched).
    SpotterResidualUm(u16),
    /// Beholder: 1 while continuous calibration holds this spotter's
    /// camera for moved and has not yet re-solved it, else 0.
    SpotterMoved(u16),
    /// Beholder: the rotation of the correction continuous calibration
    /// applies to this spotter's rays, millidegrees (0: none).
    SpotterCorrectionMdeg(u16),
    /// Beholder: how far that correction moves the spotter's camera
    /// centre, micrometres.
    SpotterCorrectionUm(u16),
    /// Beholder: how long before the last trigger this spotter's newest
    /// frame was seen (its first row's mid-exposure on the beholder's
    /// clock), microseconds; only for spotters that say when they exposed.
    SpotterFrameAgeUs(u16),
    /// Beholder: bytes of the ray recording under way.
    RecordingBytes,
    /// Beholder: milliseconds of the ray recording under way.
    RecordingMs,
    /// Spotter: triggered frames not served (superseded by a newer trigger
    /// or lost on the way).
    DroppedFrames,
    /// Spotter: failed captures.
    CaptureErrors,
    /// Spotter: frames a free-running camera made that never reached the
    /// spotter (by the camera's own timestamps).
    CameraMissedFrames,
    /// Spotter: triggers a free-running camera answered with its last frame
    /// again (no new one had come yet).
    CameraRepeatedFrames,
    /// Spotter: times the camera was restarted after a stall or an exit.
    CameraRestarts,
    /// Spotter: 1 while its camera is not delivering (the last capture
    /// failed; the Status message says why), else 0.
    CameraFailing,
    /// Spotter: rays messages sent.
    RaysMessages,
    /// Messages a socket refused to send (no peer, queue full).
    SendDropped,
    /// Spotter: JPEG previews sent.
    Previews,
    /// Spotter: the binarisation threshold in use (grey level).
    Threshold,
    /// Spotter: frames of the frame recording under way.
    RecordedFrames,
    /// Spotter: frames the frame recording dropped.
    RecordingDropped,
    /// The command this Status acknowledges (`acked_command_id`) was
    /// refused: its id (the Status message says why). Absent when the
    /// acknowledged command was carried out.
    RefusedCommand,
}

impl CounterName {
    /// The name on the wire.
    pub fn name(self) -> Cow<'static, str> {
        use CounterName::*;
        Cow::Borrowed(match self {
            Triggers => "triggers",
            Frames => "frames",
            BadMessages => "bad_messages",
            DroppedMessages => "dropped_messages",
            LateRays => "late_rays",
            UnregisteredRays => "unregistered_rays",
            PartialFrames => "partial_frames",
            CompleteFrames => "complete_frames",
            VmcPackets => "vmc_packets",
            VmcSendErrors => "vmc_send_errors",
            LateOrDuplicateMessages => "late_or_duplicate_messages",
            CommandsForwarded => "commands_forwarded",
            SpottersOnline => "spotters_online",
            SpottersKnown => "spotters_known",
            SpotterOnline(id) => return Cow::Owned(format!("spotter_{id}_online")),
            FrameDeadlineUs => "frame_deadline_us",
            SpotterDeliveryUs(id) => return Cow::Owned(format!("spotter_{id}_delivery_us")),
            SpotterClockOffsetUs(id) => {
                return Cow::Owned(format!("spotter_{id}_clock_offset_us"));
            }
            AlignmentDelayUs => "alignment_delay_us",
            AlignmentMode => "alignment_mode",
            SpotterFrameAgeUs(id) => return Cow::Owned(format!("spotter_{id}_frame_age_us")),
            SpotterResidualUm(id) => return Cow::Owned(format!("spotter_{id}_residual_um")),
            SpotterMoved(id) => return Cow::Owned(format!("spotter_{id}_moved")),
            SpotterCorrectionMdeg(id) => {
                return Cow::Owned(format!("spotter_{id}_correction_mdeg"));
            }
            SpotterCorrectionUm(id) => return Cow::Owned(format!("spotter_{id}_correction_um")),
            RecordingBytes => "recording_bytes",
            RecordingMs => "recording_ms",
            DroppedFrames => "dropped_frames",
            CaptureErrors => "capture_errors",
            CameraMissedFrames => "camera_missed_frames",
            CameraRepeatedFrames => "camera_repeated_frames",
            CameraRestarts => "camera_restarts",
            CameraFailing => "camera_failing",
            RaysMessages => "rays_messages",
            SendDropped => "send_dropped",
            Previews => "previews",
            Threshold => "threshold",
            RecordedFrames => "recorded_frames",
            RecordingDropped => "recording_dropped",
            RefusedCommand => "refused_command",
        })
    }
}

impl CounterName {
    /// A signed value as a counter's (two's complement, as `i64 as u64`).
    pub fn signed(value: i64) -> u64 {
        value as u64
    }
}

impl Counter {
    /// The counter `name` at `value`.
    pub fn new(name: CounterName, value: u64) -> Counter {
        Counter {
            name: name.name().into_owned(),
            value,
        }
    }
}

impl Status {
    /// Whether this Status acknowledges `command_id` and says it was
    /// refused ([`CounterName::RefusedCommand`]).
    pub fn refused(&self, command_id: u32) -> bool {
        self.acked_command_id == Some(command_id)
            && self.counter(CounterName::RefusedCommand) == Some(u64::from(command_id))
    }

    /// The value of a signed counter (written with
    /// [`CounterName::signed`]), if the status has it.
    pub fn signed_counter(&self, name: CounterName) -> Option<i64> {
        self.counter(name).map(|v| v as i64)
    }

    /// The value of counter `name`, if the status has it.
    pub fn counter(&self, name: CounterName) -> Option<u64> {
        let wanted = name.name();
        self.counters
            .iter()
            .find(|c| c.name == wanted)
            .map(|c| c.value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DaemonKind;

    #[test]
    fn names_are_distinct_and_found_again() {
        use CounterName::*;
        let all = [
            Triggers,
            Frames,
            BadMessages,
            DroppedMessages,
            LateRays,
            UnregisteredRays,
            PartialFrames,
            CompleteFrames,
            VmcPackets,
            VmcSendErrors,
            LateOrDuplicateMessages,
            CommandsForwarded,
            SpottersOnline,
            SpottersKnown,
            SpotterOnline(3),
            SpotterOnline(12),
            FrameDeadlineUs,
            SpotterDeliveryUs(3),
            SpotterDeliveryUs(12),
            SpotterClockOffsetUs(3),
            AlignmentDelayUs,
            AlignmentMode,
            SpotterFrameAgeUs(3),
            SpotterResidualUm(3),
            SpotterMoved(3),
            SpotterCorrectionMdeg(3),
            SpotterCorrectionUm(3),
            RecordingBytes,
            RecordingMs,
            DroppedFrames,
            CaptureErrors,
            CameraMissedFrames,
            CameraRepeatedFrames,
            CameraRestarts,
            CameraFailing,
            RaysMessages,
            SendDropped,
            Previews,
            Threshold,
            RecordedFrames,
            RecordingDropped,
            RefusedCommand,
        ];
        let names: std::collections::HashSet<_> = all.iter().map(|n| n.name()).collect();
        assert_eq!(names.len(), all.len());
        let status = Status {
            daemon: DaemonKind::Beholder,
            state: "Idle".into(),
            frame_rate_hz: 0.0,
            calibrated: false,
            reprojection_rms_px: None,
            blobs_per_frame: 0.0,
            acked_command_id: None,
            message: None,
            counters: all
                .iter()
                .enumerate()
                .map(|(i, &n)| Counter::new(n, i as u64))
                .collect(),
        };
        for (i, &n) in all.iter().enumerate() {
            assert_eq!(status.counter(n), Some(i as u64), "{n:?}");
        }
        assert_eq!(SpotterOnline(3).name(), "spotter_3_online");
        let mut signed = status.clone();
        signed.counters = vec![Counter::new(
            SpotterClockOffsetUs(2),
            CounterName::signed(-20_000),
        )];
        assert_eq!(
            signed.signed_counter(SpotterClockOffsetUs(2)),
            Some(-20_000)
        );
        let mut without = status.clone();
        without.counters.clear();
        assert_eq!(without.counter(Frames), None);
    }

    #[test]
    fn a_refusal_is_the_acknowledged_command_s_only() {
        let mut status = Status {
            daemon: DaemonKind::Spotter,
            state: "detecting".into(),
            frame_rate_hz: 0.0,
            calibrated: true,
            reprojection_rms_px: None,
            blobs_per_frame: 0.0,
            acked_command_id: Some(7),
            message: Some("set-threshold refused".into()),
            counters: vec![Counter::new(CounterName::RefusedCommand, 7)],
        };
        assert!(status.refused(7));
        assert!(!status.refused(8), "another command's acknowledgement");
        status.acked_command_id = Some(9);
        assert!(!status.refused(9), "refused 7, carried out 9");
        status.counters.clear();
        assert!(!status.refused(9));
    }
}
