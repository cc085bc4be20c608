use super::*;

fn header() -> FileHeader {
    FileHeader {
        content: Content::Rays,
        metadata: "producer = \"test\"\nfps = 60.0\n".to_string(),
    }
}

fn message(i: u64) -> Vec<u8> {
    use mimikry_protocol::*;
    encode(&Envelope {
        spotter_id: 1,
        frame: i,
        sender_epoch: 9,
        sent_unix_ns: i * 1000,
        message: Message::Trigger(Trigger { trigger_unix_ns: i }),
    })
    .unwrap()
}

/// Writes `n` records and returns the file's bytes and each record's offset.
fn write(n: u64) -> (Vec<u8>, Vec<u64>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mrec");
    let mut w = Writer::create(&path, &header()).unwrap();
    let mut offsets = Vec::new();
    for i in 0..n {
        offsets.push(w.bytes());
        w.append(100 + i, &message(i)).unwrap();
    }
    assert_eq!(w.records(), n);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len() as u64, w.bytes());
    (bytes, offsets)
}

fn read(bytes: &[u8], options: ReadOptions) -> Result<Recording, RecordingError> {
    read_all_bytes(Path::new("t.mrec"), bytes, options)
}

#[test]
fn round_trip() {
    let (bytes, offsets) = write(5);
    let rec = read(&bytes, ReadOptions::default()).unwrap();
    assert_eq!(rec.header, header());
    assert_eq!(rec.records.len(), 5);
    assert_eq!(rec.truncation, None);
    for (i, r) in rec.records.iter().enumerate() {
        assert_eq!(r.index, i as u64);
        assert_eq!(r.offset, offsets[i]);
        assert_eq!(r.received_unix_ns, 100 + i as u64);
        assert_eq!(r.message, message(i as u64));
        let env = r.decode(&Default::default()).unwrap();
        assert_eq!(env.frame, i as u64);
    }
}

#[test]
fn round_trip_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("f.mrec");
    let mut w = Writer::create(&path, &header()).unwrap();
    w.append(1, &message(1)).unwrap();
    w.sync().unwrap();
    let rec = read_all(&path, ReadOptions::default()).unwrap();
    assert_eq!(rec.records.len(), 1);
}

#[test]
fn truncated_at_every_byte_of_the_last_record() {
    let n = 6;
    let (bytes, offsets) = write(n);
    let last = offsets[n as usize - 1] as usize;
    // Cutting exactly at the record boundary is a clean end with n-1 records.
    let rec = read(&bytes[..last], ReadOptions::default()).unwrap();
    assert_eq!(rec.records.len() as u64, n - 1);
    assert_eq!(rec.truncation, None);
    for cut in last + 1..bytes.len() {
        let rec = read(&bytes[..cut], ReadOptions::default()).unwrap();
        assert_eq!(rec.records.len() as u64, n - 1, "cut at {cut}");
        for (i, r) in rec.records.iter().enumerate() {
            assert_eq!(r.message, message(i as u64), "cut at {cut}");
        }
        let t = rec.truncation.expect("truncation reported");
        assert_eq!(t.record_number, n, "cut at {cut}");
        assert_eq!(t.offset, last as u64);
        assert_eq!(t.bytes_present, (cut - last) as u64);
        assert_eq!(
            t.to_string(),
            format!(
                "file ends inside record {n} at byte {last}; {} complete records read",
                n - 1
            )
        );
    }
}

#[test]
fn bad_crc_in_the_middle_names_the_offset() {
    let (mut bytes, offsets) = write(4);
    // Flip a message byte of record 2 (the third).
    let at = offsets[2] as usize + RECORD_HEAD_LEN + 5;
    bytes[at] ^= 0xff;
    let err = read(&bytes, ReadOptions::default()).unwrap_err();
    match &err {
        RecordingError::Corrupt {
            record_number,
            offset,
            corruption: Corruption::BadCrc { .. },
            ..
        } => {
            assert_eq!(*record_number, 3);
            assert_eq!(*offset, offsets[2]);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(err.to_string().contains(&format!("at byte {}", offsets[2])));
}

#[test]
fn skip_corrupt_goes_on_at_the_next_good_record() {
    let (mut bytes, offsets) = write(5);
    let at = offsets[1] as usize + RECORD_HEAD_LEN + 2;
    bytes[at] ^= 0x55;
    let options = ReadOptions {
        skip_corrupt: true,
        ..ReadOptions::default()
    };
    let rec = read(&bytes, options).unwrap();
    let frames: Vec<u64> = rec
        .records
        .iter()
        .map(|r| r.decode(&Default::default()).unwrap().frame)
        .collect();
    assert_eq!(frames, vec![0, 2, 3, 4]);
    assert_eq!(rec.skipped.len(), 1);
    assert_eq!(rec.skipped[0].offset, offsets[1]);
    assert_eq!(rec.skipped[0].len, offsets[2] - offsets[1]);
}

#[test]
fn garbage_in_the_middle() {
    let (bytes, offsets) = write(3);
    let split = offsets[1] as usize;
    let mut spliced = bytes[..split].to_vec();
    spliced.extend_from_slice(b"this is not a record at all");
    spliced.extend_from_slice(&bytes[split..]);
    let err = read(&spliced, ReadOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            RecordingError::Corrupt {
                record_number: 2,
                corruption: Corruption::BadSync { .. },
                ..
            }
        ),
        "{err:?}"
    );
    let rec = read(
        &spliced,
        ReadOptions {
            skip_corrupt: true,
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(rec.records.len(), 3);
    assert_eq!(rec.skipped[0].len, 27);
}

#[test]
fn oversized_length_is_corruption() {
    let (mut bytes, offsets) = write(2);
    let at = offsets[0] as usize + 4;
    bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = read(&bytes, ReadOptions::default()).unwrap_err();
    assert!(matches!(
        err,
        RecordingError::Corrupt {
            corruption: Corruption::TooLong { .. },
            ..
        }
    ));
}

#[test]
fn not_a_recording() {
    let err = read(b"frame,time_s\n", ReadOptions::default()).unwrap_err();
    assert!(
        matches!(err, RecordingError::NotARecording { .. }),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .starts_with("t.mrec: not a Mimikry recording")
    );
}

#[test]
fn unsupported_version() {
    let (mut bytes, _) = write(1);
    bytes[8] = 7;
    assert!(matches!(
        read(&bytes, ReadOptions::default()),
        Err(RecordingError::UnsupportedVersion { found: 7, .. })
    ));
}

#[test]
fn damaged_header() {
    let (mut bytes, _) = write(1);
    bytes[FILE_HEAD_LEN + 1] ^= 1; // inside the metadata
    let err = read(&bytes, ReadOptions::default()).unwrap_err();
    assert!(matches!(err, RecordingError::BadHeader { .. }), "{err:?}");
    // Header cut off.
    let (bytes, _) = write(0);
    for cut in 8..bytes.len() {
        assert!(
            matches!(
                read(&bytes[..cut], ReadOptions::default()),
                Err(RecordingError::BadHeader { .. })
            ),
            "cut at {cut}"
        );
    }
}

#[test]
fn missing_file_names_the_path() {
    let err = read_all("/nonexistent/x.mrec", ReadOptions::default()).unwrap_err();
    assert!(err.to_string().starts_with("/nonexistent/x.mrec: "));
}
