//! What the core asks the shell to do.

use mimikry_body::SegmentLengths;
use mimikry_protocol::Envelope;
use mimikry_reconstruction::FrameOutput;

use super::{WandJob, WandSolution};

/// What the core asks the shell to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Encode and publish on the output socket.
    Publish(Box<Envelope>),
    /// Publish these bytes as they are (a spotter's Status, Image or
    /// CameraPose passed on to the mimic).
    PassOn(Vec<u8>),
    /// Append a message, as received or sent, to the open recording.
    Record {
        /// The record's time stamp, Unix nanoseconds.
        unix_ns: u64,
        /// The encoded message.
        bytes: Vec<u8>,
    },
    /// Open a ray recording: the shell picks the file, writes the header
    /// with `metadata` and then every `known` message, and answers with
    /// [`Core::recording_started`] or [`Core::recording_failed`].
    StartRecording {
        /// The command that asked for it.
        command_id: u32,
        /// The header's metadata (TOML text).
        metadata: String,
        /// Each known spotter's Hello and last CameraPose, as received: a
        /// replay knows the spotters and draws their cameras.
        known: Vec<Vec<u8>>,
    },
    /// Close the recording (sync it to disk; report a failure with
    /// [`Core::notice`]).
    StopRecording,
    /// Send this frame to the VMC receiver.
    Stream {
        /// The processed frame.
        output: Box<FrameOutput>,
        /// Seconds since the beholder started.
        time_s: f64,
    },
    /// Save the skeleton learned at a match (`[skeleton] file`), so a
    /// restarted beholder resumes with it.
    SaveSkeleton(SegmentLengths),
    /// Send this command to the spotters (on the commands socket).
    ToSpotters(Box<Envelope>),
    /// Solve a live wand calibration's frames (intrinsics from `[wand]
    /// intrinsics_dir`) and answer with [`Core::wand_solved`].
    SolveWand(Box<WandJob>),
    /// Save an accepted wand calibration in `[wand] out_dir` and answer
    /// with [`Core::wand_saved`].
    SaveWand(Box<WandSolution>),
    /// Stop the daemon.
    Shutdown,
}
