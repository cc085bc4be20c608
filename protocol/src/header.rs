//! The fixed 40-byte message header (layout in `protocol/README.md`).

use crate::DecodeError;

/// First four bytes of every message.
pub const MAGIC: [u8; 4] = *b"MMKY";
/// The protocol version this crate writes. Version 2 added the Rays'
/// `exposure` and the Joints' `instant_unix_ns`.
pub const PROTOCOL_VERSION: u16 = 2;
/// The oldest version this crate reads (old recordings): its Rays and
/// Joints decode with no exposure and the instant at the trigger; any other
/// version is rejected.
pub const OLDEST_READ_VERSION: u16 = 1;
/// Size of the fixed header in bytes.
pub const HEADER_LEN: usize = 40;

/// What the payload holds. The numeric codes are part of the wire format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum MessageKind {
    /// A spotter registers with the beholder.
    Hello = 1,
    /// One spotter's rays of one frame.
    Rays = 2,
    /// Beholder -> spotters: capture frame N now.
    Trigger = 3,
    /// A command (mimic -> beholder -> spotters).
    Command = 4,
    /// A daemon's state and counters.
    Status = 5,
    /// A JPEG preview of one camera frame.
    Image = 6,
    /// The 13 labelled joints of one frame.
    Joints = 7,
    /// A frame's intersections and rays, on request.
    Debug = 8,
    /// One raw grey camera frame (frame recordings).
    Frame = 9,
    /// A spotter's intrinsics and pose (for the viewer's camera frusta).
    CameraPose = 10,
    /// The beholder's live wand calibration (for the viewer).
    WandProgress = 11,
}

impl MessageKind {
    /// Every kind, in code order.
    pub const ALL: [MessageKind; 11] = [
        MessageKind::Hello,
        MessageKind::Rays,
        MessageKind::Trigger,
        MessageKind::Command,
        MessageKind::Status,
        MessageKind::Image,
        MessageKind::Joints,
        MessageKind::Debug,
        MessageKind::Frame,
        MessageKind::CameraPose,
        MessageKind::WandProgress,
    ];

    /// The wire code.
    pub fn code(self) -> u16 {
        self as u16
    }

    /// The kind for a wire code, if there is one.
    pub fn from_code(code: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.code() == code)
    }

    /// Lower-case name, as used in logs and counters.
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Hello => "hello",
            MessageKind::Rays => "rays",
            MessageKind::Trigger => "trigger",
            MessageKind::Command => "command",
            MessageKind::Status => "status",
            MessageKind::Image => "image",
            MessageKind::Joints => "joints",
            MessageKind::Debug => "debug",
            MessageKind::Frame => "frame",
            MessageKind::CameraPose => "camera_pose",
            MessageKind::WandProgress => "wand_progress",
        }
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The decoded fixed header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Protocol version of the sender.
    pub version: u16,
    /// What the payload holds.
    pub kind: MessageKind,
    /// Sending spotter, or addressed spotter; 0 = none or all.
    pub spotter_id: u16,
    /// Payload length in bytes.
    pub payload_len: u32,
    /// The beholder's frame number this message belongs to (0 where none).
    pub frame: u64,
    /// Random id the sender chose at start-up; a new value means a restarted peer.
    pub sender_epoch: u64,
    /// Sender's wall clock at send time, nanoseconds since the Unix epoch.
    pub sent_unix_ns: u64,
}

impl Header {
    /// Writes the 40 header bytes into `out`.
    pub fn write_to(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&self.version.to_le_bytes());
        out.extend_from_slice(&self.kind.code().to_le_bytes());
        out.extend_from_slice(&self.spotter_id.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes()); // reserved
        out.extend_from_slice(&self.payload_len.to_le_bytes());
        out.extend_from_slice(&self.frame.to_le_bytes());
        out.extend_from_slice(&self.sender_epoch.to_le_bytes());
        out.extend_from_slice(&self.sent_unix_ns.to_le_bytes());
    }

    /// Reads and checks the header at the start of `bytes`.
    ///
    /// Checks magic, version, kind and reserved bytes; the payload length is
    /// checked against the limits by [`crate::decode`].
    pub fn read_from(bytes: &[u8]) -> Result<Header, DecodeError> {
        let Some(h) = bytes.get(..HEADER_LEN) else {
            return Err(DecodeError::TooShort {
                len: bytes.len(),
                needed: HEADER_LEN,
            });
        };
        let u16_at = |at: usize| u16::from_le_bytes([h[at], h[at + 1]]);
        let u32_at = |at: usize| u32::from_le_bytes([h[at], h[at + 1], h[at + 2], h[at + 3]]);
        let u64_at = |at: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&h[at..at + 8]);
            u64::from_le_bytes(b)
        };
        let magic = [h[0], h[1], h[2], h[3]];
        if magic != MAGIC {
            return Err(DecodeError::BadMagic { found: magic });
        }
        let version = u16_at(4);
        if !(OLDEST_READ_VERSION..=PROTOCOL_VERSION).contains(&version) {
            return Err(DecodeError::UnsupportedVersion {
                found: version,
                supported: PROTOCOL_VERSION,
            });
        }
        let code = u16_at(6);
        let kind = MessageKind::from_code(code).ok_or(DecodeError::UnknownKind { code })?;
        let reserved = u16_at(10);
        if reserved != 0 {
            return Err(DecodeError::ReservedNotZero { found: reserved });
        }
        Ok(Header {
            version,
            kind,
            spotter_id: u16_at(8),
            payload_len: u32_at(12),
            frame: u64_at(16),
            sender_epoch: u64_at(24),
            sent_unix_ns: u64_at(32),
        })
    }
}
