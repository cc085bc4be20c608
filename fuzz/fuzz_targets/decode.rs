//! Any byte string: `decode` returns a message or a typed error, never panics,
//! and a message it accepts encodes back to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mimikry_protocol::{DecodeLimits, decode, encode};

fuzz_target!(|data: &[u8]| {
    let limits = DecodeLimits {
        max_payload_bytes: 64 * 1024,
    };
    if let Ok(envelope) = decode(data, &limits) {
        let again = encode(&envelope).expect("a decoded message encodes");
        assert_eq!(again.as_slice(), data, "decode -> encode is the identity");
    }
});
