use proptest::prelude::*;

use super::*;

fn envelope(message: Message) -> Envelope {
    Envelope {
        spotter_id: 3,
        frame: 42,
        sender_epoch: 0x0123_4567_89ab_cdef,
        sent_unix_ns: 1_700_000_000_000_000_000,
        message,
    }
}

fn sample_rays() -> Message {
    Message::Rays(Rays {
        captured_unix_ns: 5,
        rays: vec![Ray {
            origin_m: [1.0, 2.0, 3.0],
            direction: [0.0, 0.0, -1.0],
            distorted_px: [10.5, 20.25],
            area_px: 12,
            mean_intensity: 200.0,
        }],
        exposure: Some(Exposure {
            start_unix_ns: 4,
            exposure_ns: 1_000_000,
            readout_ns: 23_290_000,
            rows_px: 1232,
            camera_frame: 77,
        }),
    })
}

/// `env` as protocol version 1 wrote it: the header's version 1 and the
/// payload without the last `dropped` bytes (the fields version 2 added).
fn as_version_1(env: &Envelope, dropped: usize) -> Vec<u8> {
    let mut bytes = encode(env).unwrap();
    bytes.truncate(bytes.len() - dropped);
    bytes[4..6].copy_from_slice(&1u16.to_le_bytes());
    let len = (bytes.len() - HEADER_LEN) as u32;
    bytes[12..16].copy_from_slice(&len.to_le_bytes());
    bytes
}

#[test]
fn version_1_recordings_still_decode() {
    // Rays without an exposure (its None is one byte).
    let Message::Rays(mut rays) = sample_rays() else {
        unreachable!()
    };
    rays.exposure = None;
    let old = as_version_1(&envelope(Message::Rays(rays.clone())), 1);
    assert_eq!(
        decode(&old, &limits()).unwrap().message,
        Message::Rays(rays)
    );
    // Joints: the instant is the trigger's.
    let joints = Joints {
        trigger_unix_ns: 123,
        state: TrackingState::Tracking,
        joints: [JointSample {
            position_m: [1.0, 2.0, 3.0],
            measured: true,
            known: true,
        }; JOINT_COUNT],
        instant_unix_ns: 999,
    };
    let old = as_version_1(&envelope(Message::Joints(joints.clone())), 8);
    let Message::Joints(back) = decode(&old, &limits()).unwrap().message else {
        panic!("not joints")
    };
    assert_eq!((back.trigger_unix_ns, back.instant_unix_ns), (123, 123));
    assert_eq!(back.joints, joints.joints);
    // Other messages are the same in both versions.
    let trigger = envelope(Message::Trigger(Trigger { trigger_unix_ns: 7 }));
    assert_eq!(
        decode(&as_version_1(&trigger, 0), &limits()).unwrap(),
        trigger
    );
    // A version 2 Rays with a version 1 header is cut short or too long:
    // a clear error, not a wrong message.
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes[4..6].copy_from_slice(&1u16.to_le_bytes());
    assert!(matches!(
        decode(&bytes, &limits()),
        Err(DecodeError::TrailingBytes { .. })
    ));
}

fn limits() -> DecodeLimits {
    DecodeLimits::default()
}

fn arb_envelope() -> impl Strategy<Value = Envelope> {
    (
        any::<u16>(),
        any::<u64>(),
        any::<u64>(),
        any::<u64>(),
        any::<Message>(),
    )
        .prop_map(
            |(spotter_id, frame, sender_epoch, sent_unix_ns, message)| Envelope {
                spotter_id,
                frame,
                sender_epoch,
                sent_unix_ns,
                message,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Every message type survives encode -> decode -> encode byte for byte
    /// (byte equality, because NaN floats are not equal to themselves).
    #[test]
    fn round_trip_every_message(env in arb_envelope()) {
        let bytes = encode(&env).unwrap();
        let back = decode(&bytes, &DecodeLimits { max_payload_bytes: HARD_MAX_PAYLOAD_BYTES }).unwrap();
        prop_assert_eq!(back.spotter_id, env.spotter_id);
        prop_assert_eq!(back.frame, env.frame);
        prop_assert_eq!(back.sender_epoch, env.sender_epoch);
        prop_assert_eq!(back.sent_unix_ns, env.sent_unix_ns);
        prop_assert_eq!(back.message.kind(), env.message.kind());
        prop_assert_eq!(encode(&back).unwrap(), bytes);
    }

    /// Arbitrary byte strings up to 64 KiB never panic the decoder.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..65_536)) {
        let _ = decode(&bytes, &limits());
    }

    /// A valid header followed by arbitrary payload bytes never panics either
    /// (random bytes almost never pass the magic check, so this reaches the
    /// payload decoders).
    #[test]
    fn valid_header_random_payload_never_panics(
        code in 1u16..=8,
        payload in proptest::collection::vec(any::<u8>(), 0..4096),
    ) {
        let header = Header {
            version: PROTOCOL_VERSION,
            kind: MessageKind::from_code(code).unwrap(),
            spotter_id: 1,
            payload_len: payload.len() as u32,
            frame: 1,
            sender_epoch: 1,
            sent_unix_ns: 1,
        };
        let mut bytes = Vec::new();
        header.write_to(&mut bytes);
        bytes.extend_from_slice(&payload);
        let _ = decode(&bytes, &limits());
    }

    /// Cutting a valid message anywhere gives an error, never a panic or a
    /// wrong message.
    #[test]
    fn truncated_messages_are_errors(env in arb_envelope(), cut in any::<prop::sample::Index>()) {
        let bytes = encode(&env).unwrap();
        let at = cut.index(bytes.len());
        let all = DecodeLimits { max_payload_bytes: HARD_MAX_PAYLOAD_BYTES };
        prop_assert!(decode(&bytes[..at], &all).is_err());
    }
}

#[test]
fn header_layout_is_as_documented() {
    let bytes = encode(&envelope(Message::Trigger(Trigger { trigger_unix_ns: 7 }))).unwrap();
    assert_eq!(&bytes[0..4], b"MMKY");
    assert_eq!(&bytes[4..6], &2u16.to_le_bytes());
    assert_eq!(&bytes[6..8], &3u16.to_le_bytes(), "Trigger is type 3");
    assert_eq!(&bytes[8..10], &3u16.to_le_bytes(), "spotter id");
    assert_eq!(&bytes[10..12], &[0, 0], "reserved");
    assert_eq!(&bytes[12..16], &8u32.to_le_bytes(), "payload size");
    assert_eq!(&bytes[16..24], &42u64.to_le_bytes(), "frame");
    assert_eq!(&bytes[24..32], &0x0123_4567_89ab_cdefu64.to_le_bytes());
    assert_eq!(&bytes[32..40], &1_700_000_000_000_000_000u64.to_le_bytes());
    assert_eq!(
        &bytes[40..48],
        &7u64.to_le_bytes(),
        "fixed-width u64 payload"
    );
    assert_eq!(bytes.len(), 48);
}

#[test]
fn error_too_short() {
    assert_eq!(
        decode(b"MMKY", &limits()),
        Err(DecodeError::TooShort {
            len: 4,
            needed: HEADER_LEN
        })
    );
}

#[test]
fn error_bad_magic() {
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes[0] = b'X';
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::BadMagic { found: *b"XMKY" })
    );
}

#[test]
fn error_unsupported_version() {
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes[4..6].copy_from_slice(&9u16.to_le_bytes());
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::UnsupportedVersion {
            found: 9,
            supported: 2
        })
    );
}

#[test]
fn error_unknown_kind() {
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes[6..8].copy_from_slice(&99u16.to_le_bytes());
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::UnknownKind { code: 99 })
    );
}

#[test]
fn error_reserved_not_zero() {
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes[10] = 1;
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::ReservedNotZero { found: 1 })
    );
}

#[test]
fn error_payload_too_large_is_checked_before_reading() {
    // A header alone that claims 4 GiB: rejected from the header, nothing read.
    let header = Header {
        version: PROTOCOL_VERSION,
        kind: MessageKind::Image,
        spotter_id: 1,
        payload_len: u32::MAX,
        frame: 0,
        sender_epoch: 0,
        sent_unix_ns: 0,
    };
    let mut bytes = Vec::new();
    header.write_to(&mut bytes);
    assert_eq!(
        decode(
            &bytes,
            &DecodeLimits {
                max_payload_bytes: 1000
            }
        ),
        Err(DecodeError::PayloadTooLarge {
            kind: MessageKind::Image,
            claimed: u32::MAX,
            max: 1000
        })
    );
}

#[test]
fn error_payload_size_mismatch() {
    let mut bytes = encode(&envelope(sample_rays())).unwrap();
    bytes.push(0);
    let claimed = (bytes.len() - HEADER_LEN - 1) as u32;
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::PayloadSizeMismatch {
            kind: MessageKind::Rays,
            claimed,
            actual: claimed as usize + 1
        })
    );
}

#[test]
fn error_bad_payload() {
    // A Rays payload whose vector length claims more rays than bytes follow.
    let header = Header {
        version: PROTOCOL_VERSION,
        kind: MessageKind::Rays,
        spotter_id: 1,
        payload_len: 16,
        frame: 0,
        sender_epoch: 0,
        sent_unix_ns: 0,
    };
    let mut bytes = Vec::new();
    header.write_to(&mut bytes);
    bytes.extend_from_slice(&0u64.to_le_bytes());
    bytes.extend_from_slice(&u64::MAX.to_le_bytes());
    match decode(&bytes, &limits()) {
        Err(DecodeError::BadPayload { kind, .. }) => assert_eq!(kind, MessageKind::Rays),
        other => panic!("expected BadPayload, got {other:?}"),
    }
}

#[test]
fn error_bad_enum_variant() {
    let mut bytes = encode(&envelope(Message::Command(Command {
        command_id: 1,
        action: CommandAction::Shutdown,
    })))
    .unwrap();
    // The variant index of the action follows the u32 command id.
    bytes[HEADER_LEN + 4..HEADER_LEN + 8].copy_from_slice(&77u32.to_le_bytes());
    assert!(matches!(
        decode(&bytes, &limits()),
        Err(DecodeError::BadPayload {
            kind: MessageKind::Command,
            ..
        })
    ));
}

#[test]
fn error_trailing_bytes() {
    let header = Header {
        version: PROTOCOL_VERSION,
        kind: MessageKind::Trigger,
        spotter_id: 0,
        payload_len: 9,
        frame: 0,
        sender_epoch: 0,
        sent_unix_ns: 0,
    };
    let mut bytes = Vec::new();
    header.write_to(&mut bytes);
    bytes.extend_from_slice(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
    assert_eq!(
        decode(&bytes, &limits()),
        Err(DecodeError::TrailingBytes {
            kind: MessageKind::Trigger,
            extra: 1
        })
    );
}

#[test]
fn every_error_names_what_was_wrong() {
    let e = DecodeError::PayloadTooLarge {
        kind: MessageKind::Image,
        claimed: 10,
        max: 5,
    };
    assert_eq!(
        e.to_string(),
        "image payload of 10 bytes exceeds the limit of 5 bytes"
    );
}

#[test]
fn joint_names_are_the_design_order() {
    assert_eq!(JOINT_NAMES.len(), JOINT_COUNT);
    assert_eq!(JOINT_NAMES[0], "head");
    assert_eq!(JOINT_NAMES[12], "right_foot");
}

#[test]
fn subscriptions_match_the_header_layout() {
    let env = Envelope {
        spotter_id: 5,
        frame: 1,
        sender_epoch: 1,
        sent_unix_ns: 1,
        message: Message::Command(Command {
            command_id: 1,
            action: CommandAction::EstimatePose,
        }),
    };
    let bytes = encode(&env).unwrap();
    let subs = spotter_subscriptions(5);
    assert!(bytes.starts_with(&subs[2]));
    assert!(!subs.iter().take(2).any(|s| bytes.starts_with(s)));
    let trigger = Envelope {
        spotter_id: 0,
        ..envelope(Message::Trigger(Trigger { trigger_unix_ns: 1 }))
    };
    assert!(encode(&trigger).unwrap().starts_with(&subs[0]));
}
