//! Any byte string: `decode` returns a message or a typed error, never panics,
//! and a message it accepts encodes back to the same bytes; one of an older
//! protocol version (still read) encodes in the current version and decodes
//! from that to the same message.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mimikry_protocol::{DecodeLimits, PROTOCOL_VERSION, decode, encode};

fuzz_target!(|data: &[u8]| {
    let limits = DecodeLimits {
        max_payload_bytes: 64 * 1024,
    };
    if let Ok(envelope) = decode(data, &limits) {
        let again = encode(&envelope).expect("a decoded message encodes");
        if data[4..6] == PROTOCOL_VERSION.to_le_bytes() {
            assert_eq!(again.as_slice(), data, "decode -> encode is the identity");
        } else {
            // Version 2 added 8 bytes at most (the Joints' instant).
            let wider = DecodeLimits {
                max_payload_bytes: 64 * 1024 + 16,
            };
            let upgraded = decode(&again, &wider).expect("an upgraded message decodes");
            // Bytes, not values: NaN floats are not equal to themselves.
            let twice = encode(&upgraded).expect("it encodes again");
            assert_eq!(twice, again, "an upgraded message is stable");
        }
    }
});
