//! Any byte string as a `.mrec` file: the reader returns records or a typed
//! error, with and without skipping corrupt records, and never panics.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mimikry_recording::{ReadOptions, read_all_bytes};

fuzz_target!(|data: &[u8]| {
    for skip_corrupt in [false, true] {
        let options = ReadOptions {
            skip_corrupt,
            max_record_bytes: 1 << 20,
        };
        let _ = read_all_bytes(Path::new("fuzz.mrec"), data, options);
    }
});
