//! The spotters of a ray recording sending again (a module of the tests
//! that use it, not a test of its own): their Hello and Rays messages, as
//! recorded, pushed to a running beholder's spotters socket.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use mimikry_protocol::{DecodeLimits, Message};
use mimikry_recording::{ReadOptions, Reader};

/// Pushes `recording`'s Hello and Rays messages to `endpoint` (a beholder's
/// `spotters_bind`), one frame's messages every `frame_gap`, until the
/// recording ends or `stop` is set; returns the messages pushed.
pub fn push(endpoint: &str, recording: &Path, frame_gap: Duration, stop: &AtomicBool) -> usize {
    let ctx = zmq::Context::new();
    let push = ctx.socket(zmq::PUSH).expect("a PUSH socket");
    push.set_linger(2000).expect("linger");
    push.connect(endpoint).expect("connect");
    let mut reader = Reader::open(recording, ReadOptions::default()).expect("the recording");
    let limits = DecodeLimits::default();
    let mut frame = None;
    let mut pushed = 0;
    while let Some(record) = reader.next_record().expect("a record") {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let Ok(env) = record.decode(&limits) else {
            continue;
        };
        if !matches!(env.message, Message::Hello(_) | Message::Rays(_)) {
            continue;
        }
        if matches!(env.message, Message::Rays(_)) && frame != Some(env.frame) {
            frame = Some(env.frame);
            std::thread::sleep(frame_gap);
        }
        push.send(&record.message, 0).expect("pushed");
        pushed += 1;
    }
    pushed
}
