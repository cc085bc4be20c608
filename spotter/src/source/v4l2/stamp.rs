//! A V4L2 buffer's timestamp as the frame's start (its first row read
//! out, [`super::super::FrameTime::sensor_unix_ns`]'s instant), by where
//! the driver says it took it. Pure: the buffer's flags and stamp in, the
//! instant out.
//!
//! The flags (V4L2's `v4l2_buffer.flags`, "Timestamp types" and
//! "Timestamp sources") say which clock and when:
//! - `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC` (0x2000): `CLOCK_MONOTONIC`; any
//!   other type (unknown, or copied from an output buffer) is no camera's
//!   instant, so the frame goes without one;
//! - `V4L2_BUF_FLAG_TSTAMP_SRC_SOE` (0x10000): taken when the exposure of
//!   the frame began (UVC webcams); else `..._EOF` (0): when its last pixel
//!   was received (most other drivers), a readout after the first row's.

/// `V4L2_BUF_FLAG_TIMESTAMP_MASK`.
const TIMESTAMP_MASK: u32 = 0x0000_e000;
/// `V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC`.
const TIMESTAMP_MONOTONIC: u32 = 0x0000_2000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_MASK`.
const TSTAMP_SRC_MASK: u32 = 0x0007_0000;
/// `V4L2_BUF_FLAG_TSTAMP_SRC_SOE`.
const TSTAMP_SRC_SOE: u32 = 0x0001_0000;

/// When a driver takes its buffers' timestamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StampSource {
    /// At the start of the frame's exposure.
    StartOfExposure,
    /// When the frame's last pixel was received.
    EndOfFrame,
}

/// Where a buffer with `flags` was stamped; `None` if its stamp is not on
/// `CLOCK_MONOTONIC`.
pub fn stamp_source(flags: u32) -> Option<StampSource> {
    if flags & TIMESTAMP_MASK != TIMESTAMP_MONOTONIC {
        return None;
    }
    Some(if flags & TSTAMP_SRC_MASK == TSTAMP_SRC_SOE {
        StampSource::StartOfExposure
    } else {
        StampSource::EndOfFrame
    })
}

/// The frame's start (its first row read out) of a buffer stamped
/// `stamp_ns` at `source`, nanoseconds on the stamp's clock: the stamp
/// plus the exposure (`exposure_us`, 0 if not known) for a start of
/// exposure, minus the rolling shutter's readout (`readout_us`) for an end
/// of frame.
pub fn start_of_frame_ns(
    stamp_ns: i64,
    source: StampSource,
    exposure_us: Option<u32>,
    readout_us: u32,
) -> i64 {
    match source {
        StampSource::StartOfExposure => stamp_ns + i64::from(exposure_us.unwrap_or(0)) * 1000,
        StampSource::EndOfFrame => stamp_ns - i64::from(readout_us) * 1000,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_flags_say_the_clock_and_when() {
        // uvcvideo: monotonic, start of exposure.
        assert_eq!(
            stamp_source(0x0000_2000 | 0x0001_0000 | 0x5),
            Some(StampSource::StartOfExposure)
        );
        // Most other drivers: monotonic, end of frame.
        assert_eq!(
            stamp_source(0x0000_2000 | 0x1),
            Some(StampSource::EndOfFrame)
        );
        // Unknown or copied timestamps are no camera's instant.
        assert_eq!(stamp_source(0x0001_0000), None);
        assert_eq!(stamp_source(0x0000_4000), None);
    }

    #[test]
    fn a_stamp_becomes_the_first_rows_readout() {
        // 2 ms exposure, 16 ms readout: the first row is read out 2 ms
        // after its exposure began, 16 ms before the last pixel.
        let start = 1_000_000_000;
        assert_eq!(
            start_of_frame_ns(
                start - 2_000_000,
                StampSource::StartOfExposure,
                Some(2000),
                16_000
            ),
            start
        );
        assert_eq!(
            start_of_frame_ns(
                start + 16_000_000,
                StampSource::EndOfFrame,
                Some(2000),
                16_000
            ),
            start
        );
        // Exposure not known: the stamp as it is; a global shutter's end of
        // frame is its start.
        assert_eq!(
            start_of_frame_ns(start, StampSource::StartOfExposure, None, 0),
            start
        );
        assert_eq!(
            start_of_frame_ns(start, StampSource::EndOfFrame, None, 0),
            start
        );
    }
}
