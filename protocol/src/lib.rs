//! Mimikry's wire protocol.
//!
//! Every message is a fixed 40-byte little-endian [`Header`] followed by a
//! payload encoded with serde + bincode 2 in one fixed configuration. One
//! [`encode`] and one [`decode`] function are the only way in and out, so the
//! codec can be swapped without touching the daemons. The byte layout is in
//! `protocol/README.md`.
//!
//! Decoding never panics and never reads or allocates beyond
//! [`DecodeLimits::max_payload_bytes`] (plus the fixed preallocation cap of
//! serde's sequence visitor, 1 MiB).

#![forbid(unsafe_code)]

mod counters;
mod header;
mod messages;
mod receive;

pub use counters::CounterName;
pub use header::{HEADER_LEN, Header, MAGIC, MessageKind, OLDEST_READ_VERSION, PROTOCOL_VERSION};
pub use messages::*;
pub use receive::{BadMessageLog, LogLine};

/// The ZeroMQ subscription prefix that selects messages of `kind` addressed
/// to `spotter_id` (the header's first 10 bytes).
pub fn subscription_prefix(kind: MessageKind, spotter_id: u16) -> Vec<u8> {
    let mut v = MAGIC.to_vec();
    v.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    v.extend_from_slice(&kind.code().to_le_bytes());
    v.extend_from_slice(&spotter_id.to_le_bytes());
    v
}

/// Subscription prefixes a spotter with `spotter_id` uses on the beholder's
/// commands socket: triggers, commands to all, commands to it.
pub fn spotter_subscriptions(spotter_id: u16) -> Vec<Vec<u8>> {
    vec![
        subscription_prefix(MessageKind::Trigger, 0),
        subscription_prefix(MessageKind::Command, 0),
        subscription_prefix(MessageKind::Command, spotter_id),
    ]
}

/// The grey levels a [`CommandAction::SetThreshold`] (and a spotter's
/// `[detect] threshold`) may be: pixels at or above the threshold are
/// bright, so 0 would make every pixel one blob.
pub const THRESHOLD_RANGE: std::ops::RangeInclusive<u8> = 1..=255;

/// Hard ceiling for any payload, whatever a receiver configures (64 MiB).
pub const HARD_MAX_PAYLOAD_BYTES: u32 = 64 * 1024 * 1024;

/// The one bincode configuration of the wire format: little endian, fixed-width
/// integers (so the layout is predictable), and a hard byte limit.
fn codec_config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_fixed_int_encoding()
        .with_limit::<{ HARD_MAX_PAYLOAD_BYTES as usize }>()
}

/// What a receiver accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DecodeLimits {
    /// Largest payload accepted, bytes (at most [`HARD_MAX_PAYLOAD_BYTES`]).
    pub max_payload_bytes: u32,
}

impl Default for DecodeLimits {
    /// 8 MiB: a full-resolution grey JPEG preview fits with room to spare.
    fn default() -> Self {
        DecodeLimits {
            max_payload_bytes: 8 * 1024 * 1024,
        }
    }
}

/// A message with its header fields.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// Sending spotter, or addressed spotter; 0 = none or all.
    pub spotter_id: u16,
    /// The beholder frame number this message belongs to (0 where none).
    pub frame: u64,
    /// The sender's start-up epoch (random per process start).
    pub sender_epoch: u64,
    /// Sender's wall clock at send, nanoseconds since the Unix epoch.
    pub sent_unix_ns: u64,
    /// The payload.
    pub message: Message,
}

/// Why a byte string is not a valid message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than a header.
    #[error("message of {len} bytes is shorter than the {needed}-byte header")]
    TooShort {
        /// Bytes received.
        len: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// The first four bytes are not `MMKY`.
    #[error("bad magic {found:02x?} (expected \"MMKY\")")]
    BadMagic {
        /// The bytes found.
        found: [u8; 4],
    },
    /// A protocol version this build does not speak.
    #[error("protocol version {found} is not supported (this build speaks {supported})")]
    UnsupportedVersion {
        /// Version in the header.
        found: u16,
        /// Version this crate speaks.
        supported: u16,
    },
    /// A message type code that is not defined.
    #[error("unknown message type {code}")]
    UnknownKind {
        /// The code in the header.
        code: u16,
    },
    /// The reserved header bytes are not zero.
    #[error("reserved header field is {found:#06x}, must be 0")]
    ReservedNotZero {
        /// The value found.
        found: u16,
    },
    /// The header claims a payload larger than the receiver accepts.
    #[error("{kind} payload of {claimed} bytes exceeds the limit of {max} bytes")]
    PayloadTooLarge {
        /// Message type.
        kind: MessageKind,
        /// Payload size in the header.
        claimed: u32,
        /// The receiver's limit.
        max: u32,
    },
    /// The header's payload size differs from the bytes that arrived.
    #[error("{kind} header says {claimed} payload bytes but {actual} arrived")]
    PayloadSizeMismatch {
        /// Message type.
        kind: MessageKind,
        /// Payload size in the header.
        claimed: u32,
        /// Payload bytes present.
        actual: usize,
    },
    /// The payload does not decode as the header's message type.
    #[error("{kind} payload does not decode: {reason}")]
    BadPayload {
        /// Message type.
        kind: MessageKind,
        /// The codec's explanation.
        reason: String,
    },
    /// The payload decoded but left bytes over.
    #[error("{kind} payload has {extra} trailing bytes after a complete message")]
    TrailingBytes {
        /// Message type.
        kind: MessageKind,
        /// Bytes left over.
        extra: usize,
    },
}

impl DecodeError {
    /// A short stable name for counters ("bad_magic", ...).
    pub fn counter_name(&self) -> &'static str {
        match self {
            DecodeError::TooShort { .. } => "too_short",
            DecodeError::BadMagic { .. } => "bad_magic",
            DecodeError::UnsupportedVersion { .. } => "unsupported_version",
            DecodeError::UnknownKind { .. } => "unknown_kind",
            DecodeError::ReservedNotZero { .. } => "reserved_not_zero",
            DecodeError::PayloadTooLarge { .. } => "payload_too_large",
            DecodeError::PayloadSizeMismatch { .. } => "payload_size_mismatch",
            DecodeError::BadPayload { .. } => "bad_payload",
            DecodeError::TrailingBytes { .. } => "trailing_bytes",
        }
    }
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The payload is larger than any receiver accepts.
    #[error("{kind} payload of {len} bytes exceeds the hard limit of {max} bytes")]
    PayloadTooLarge {
        /// Message type.
        kind: MessageKind,
        /// Encoded payload length.
        len: usize,
        /// [`HARD_MAX_PAYLOAD_BYTES`].
        max: u32,
    },
    /// The codec refused the value.
    #[error("{kind} payload does not encode: {reason}")]
    Codec {
        /// Message type.
        kind: MessageKind,
        /// The codec's explanation.
        reason: String,
    },
}

fn encode_payload<T: serde::Serialize>(
    kind: MessageKind,
    value: &T,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    bincode::serde::encode_into_std_write(value, out, codec_config()).map_err(|e| {
        EncodeError::Codec {
            kind,
            reason: e.to_string(),
        }
    })?;
    Ok(())
}

/// Encodes a message with its header.
pub fn encode(envelope: &Envelope) -> Result<Vec<u8>, EncodeError> {
    let kind = envelope.message.kind();
    let mut out = Vec::with_capacity(HEADER_LEN + 64);
    out.resize(HEADER_LEN, 0);
    match &envelope.message {
        Message::Hello(m) => encode_payload(kind, m, &mut out)?,
        Message::Rays(m) => encode_payload(kind, m, &mut out)?,
        Message::Trigger(m) => encode_payload(kind, m, &mut out)?,
        Message::Command(m) => encode_payload(kind, m, &mut out)?,
        Message::Status(m) => encode_payload(kind, m, &mut out)?,
        Message::Image(m) => encode_payload(kind, m, &mut out)?,
        Message::Frame(m) => encode_payload(kind, m, &mut out)?,
        Message::CameraPose(m) => encode_payload(kind, m, &mut out)?,
        Message::WandProgress(m) => encode_payload(kind, m, &mut out)?,
        Message::Joints(m) => encode_payload(kind, m, &mut out)?,
        Message::Debug(m) => encode_payload(kind, m, &mut out)?,
    }
    let payload_len = out.len() - HEADER_LEN;
    let payload_len_u32 = u32::try_from(payload_len)
        .ok()
        .filter(|&n| n <= HARD_MAX_PAYLOAD_BYTES)
        .ok_or(EncodeError::PayloadTooLarge {
            kind,
            len: payload_len,
            max: HARD_MAX_PAYLOAD_BYTES,
        })?;
    let header = Header {
        version: PROTOCOL_VERSION,
        kind,
        spotter_id: envelope.spotter_id,
        payload_len: payload_len_u32,
        frame: envelope.frame,
        sender_epoch: envelope.sender_epoch,
        sent_unix_ns: envelope.sent_unix_ns,
    };
    let mut head = Vec::with_capacity(HEADER_LEN);
    header.write_to(&mut head);
    out[..HEADER_LEN].copy_from_slice(&head);
    Ok(out)
}

/// Reads and checks only the header (magic, version, kind, payload size
/// against `limits` and against the bytes present), e.g. to route a message
/// without decoding its payload.
pub fn peek_header(bytes: &[u8], limits: &DecodeLimits) -> Result<Header, DecodeError> {
    let header = Header::read_from(bytes)?;
    let max = limits.max_payload_bytes.min(HARD_MAX_PAYLOAD_BYTES);
    if header.payload_len > max {
        return Err(DecodeError::PayloadTooLarge {
            kind: header.kind,
            claimed: header.payload_len,
            max,
        });
    }
    let actual = bytes.len() - HEADER_LEN;
    if actual != header.payload_len as usize {
        return Err(DecodeError::PayloadSizeMismatch {
            kind: header.kind,
            claimed: header.payload_len,
            actual,
        });
    }
    Ok(header)
}

fn decode_payload<T: serde::de::DeserializeOwned>(
    kind: MessageKind,
    payload: &[u8],
) -> Result<T, DecodeError> {
    let (value, used) = bincode::serde::decode_from_slice::<T, _>(payload, codec_config())
        .map_err(|e| DecodeError::BadPayload {
            kind,
            reason: e.to_string(),
        })?;
    if used != payload.len() {
        return Err(DecodeError::TrailingBytes {
            kind,
            extra: payload.len() - used,
        });
    }
    Ok(value)
}

/// Decodes one message. Every way a byte string can be wrong has its own
/// [`DecodeError`]; nothing here panics.
pub fn decode(bytes: &[u8], limits: &DecodeLimits) -> Result<Envelope, DecodeError> {
    let header = peek_header(bytes, limits)?;
    let payload = &bytes[HEADER_LEN..];
    let kind = header.kind;
    let message = match kind {
        MessageKind::Rays if header.version == 1 => {
            Message::Rays(decode_payload::<RaysV1>(kind, payload)?.into())
        }
        MessageKind::Joints if header.version == 1 => {
            Message::Joints(decode_payload::<JointsV1>(kind, payload)?.into())
        }
        MessageKind::Hello => Message::Hello(decode_payload(kind, payload)?),
        MessageKind::Rays => Message::Rays(decode_payload(kind, payload)?),
        MessageKind::Trigger => Message::Trigger(decode_payload(kind, payload)?),
        MessageKind::Command => Message::Command(decode_payload(kind, payload)?),
        MessageKind::Status => Message::Status(decode_payload(kind, payload)?),
        MessageKind::Image => Message::Image(decode_payload(kind, payload)?),
        MessageKind::Frame => Message::Frame(decode_payload(kind, payload)?),
        MessageKind::CameraPose => Message::CameraPose(decode_payload(kind, payload)?),
        MessageKind::WandProgress => Message::WandProgress(decode_payload(kind, payload)?),
        MessageKind::Joints => Message::Joints(decode_payload(kind, payload)?),
        MessageKind::Debug => Message::Debug(decode_payload(kind, payload)?),
    };
    Ok(Envelope {
        spotter_id: header.spotter_id,
        frame: header.frame,
        sender_epoch: header.sender_epoch,
        sent_unix_ns: header.sent_unix_ns,
        message,
    })
}

#[cfg(test)]
mod tests;
