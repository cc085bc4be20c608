//! The spotters' 2D detections of a ray recording, frame by frame: what a
//! wand calibration reads (the Rays message carries each blob's distorted
//! pixel besides its ray). Every spotter's blobs are taken, registered
//! calibrated or not.

use std::collections::BTreeMap;
use std::path::Path;

use mimikry_protocol::{DecodeLimits, Message};
use mimikry_recording::{ReadOptions, Reader, RecordingError, Truncation};

/// One frame's blobs, by spotter id: distorted pixels `[x, y]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BlobFrame {
    /// The beholder's frame number.
    pub frame: u64,
    /// Each reporting spotter's blob centres, distorted pixels.
    pub blobs_px: BTreeMap<u16, Vec<[f64; 2]>>,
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
    let mut frames: BTreeMap<u64, BTreeMap<u16, Vec<[f64; 2]>>> = BTreeMap::new();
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
            Message::Rays(r) => {
                let frame = frames.entry(env.frame).or_default();
                if frame.contains_key(&env.spotter_id) {
                    out.duplicate_messages += 1;
                    continue;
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
                frame.insert(env.spotter_id, px);
            }
            _ => {}
        }
    }
    out.truncation = reader.truncation();
    out.frames = frames
        .into_iter()
        .map(|(frame, blobs_px)| BlobFrame { frame, blobs_px })
        .collect();
    Ok(out)
}
