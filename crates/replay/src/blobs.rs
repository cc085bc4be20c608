//! The spotters' 2D detections of a ray recording, frame by frame: what a
//! wand calibration reads (the Rays message carries each blob's distorted
//! pixel besides its ray). Every spotter's blobs are taken, registered
//! calibrated or not.

use std::collections::BTreeMap;
use std::path::Path;

use mimikry_protocol::{DecodeLimits, Exposure, Message};
use mimikry_reconstruction::clock::Clocks;
use mimikry_recording::{ReadOptions, Reader, RecordingError, Truncation};

/// When a spotter's camera exposed a frame, on the beholder's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exposed {
    /// Mid-exposure of the first row, nanoseconds since the Unix epoch,
    /// beholder clock.
    pub first_row_mid_unix_ns: i64,
    /// Rolling-shutter readout: the last row starts this long after the
    /// first, nanoseconds (0: a global shutter).
    pub readout_ns: u32,
    /// Rows of the frame, pixels.
    pub rows_px: u32,
    /// The camera's own frame counter (a frame given again for a second
    /// trigger has the same).
    pub camera_frame: u64,
}

impl Exposed {
    /// `exposure` (spotter clock) brought to the beholder's clock by the
    /// spotter's offset (its clock minus the beholder's, seconds).
    pub fn from_exposure(exposure: &Exposure, offset_s: f64) -> Exposed {
        let start = exposure.start_unix_ns as i128 - (offset_s * 1e9).round() as i128;
        Exposed {
            first_row_mid_unix_ns: (start + i128::from(exposure.exposure_ns / 2)) as i64,
            readout_ns: exposure.readout_ns,
            rows_px: exposure.rows_px,
            camera_frame: exposure.camera_frame,
        }
    }
}

/// One frame's blobs, by spotter id: distorted pixels `[x, y]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BlobFrame {
    /// The beholder's frame number.
    pub frame: u64,
    /// Each reporting spotter's blob centres, distorted pixels.
    pub blobs_px: BTreeMap<u16, Vec<[f64; 2]>>,
    /// When each spotter's camera exposed them, where it said so (and its
    /// clock offset was known).
    pub exposed: BTreeMap<u16, Exposed>,
}

/// A recording's blobs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordedBlobs {
    /// Spotter names by id, from their Hello messages.
    pub names: BTreeMap<u16, String>,
    /// The frames in frame order.
    pub frames: Vec<BlobFrame>,
    /// Messages that did not decode (skipped).
    pub bad_messages: u64,
    /// A second Rays message of a spotter for a frame (the first is kept).
    pub duplicate_messages: u64,
    /// Where the recording is cut off, if it is.
    pub truncation: Option<Truncation>,
}

/// Reads every Rays message's blobs of the recording at `path`.
pub fn recorded_blobs(path: &Path, options: ReadOptions) -> Result<RecordedBlobs, RecordingError> {
    let mut reader = Reader::open(path, options)?;
    let limits = DecodeLimits::default();
    let mut out = RecordedBlobs::default();
    let mut frames: BTreeMap<u64, BlobFrame> = BTreeMap::new();
    let mut triggers: BTreeMap<u64, u64> = BTreeMap::new();
    let mut clocks = Clocks::default();
    while let Some(record) = reader.next_record()? {
        let env = match record.decode(&limits) {
            Ok(env) => env,
            Err(e) => {
                out.bad_messages += 1;
                tracing::debug!(offset = record.offset, error = %e, "skipping a message that does not decode");
                continue;
            }
        };
        match env.message {
            Message::Hello(h) => {
                out.names.insert(env.spotter_id, h.name);
            }
            Message::Trigger(t) => {
                triggers.insert(env.frame, t.trigger_unix_ns);
            }
            Message::Rays(r) => {
                let frame = frames.entry(env.frame).or_insert_with(|| BlobFrame {
                    frame: env.frame,
                    ..BlobFrame::default()
                });
                if frame.blobs_px.contains_key(&env.spotter_id) {
                    out.duplicate_messages += 1;
                    continue;
                }
                let trigger = triggers
                    .get(&env.frame)
                    .copied()
                    .unwrap_or(record.received_unix_ns);
                clocks.exchange(
                    env.spotter_id,
                    trigger,
                    r.captured_unix_ns,
                    env.sent_unix_ns,
                    record.received_unix_ns,
                );
                if let (Some(e), Some(offset_s)) =
                    (&r.exposure, clocks.offset_s(env.spotter_id, trigger))
                {
                    frame
                        .exposed
                        .insert(env.spotter_id, Exposed::from_exposure(e, offset_s));
                }
                let px = r
                    .rays
                    .iter()
                    .map(|ray| {
                        [
                            f64::from(ray.distorted_px[0]),
                            f64::from(ray.distorted_px[1]),
                        ]
                    })
                    .collect();
                frame.blobs_px.insert(env.spotter_id, px);
            }
            _ => {}
        }
    }
    out.truncation = reader.truncation();
    out.frames = frames.into_values().collect();
    Ok(out)
}
