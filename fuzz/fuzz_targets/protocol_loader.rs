//! Any bytes as a protocol file: an error or a protocol, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(protocol) = protocols::parse_bytes(std::path::Path::new("fuzz.toml"), data) {
        // A protocol that loads must also schedule (or say why not) without panicking.
        let _ = protocols::schedule(&protocol, 1, 0);
    }
});
