//! Fuzz the vehicle parser: any bytes either parse into a valid vehicle or give an error;
//! never a panic. A valid vehicle must also survive a short simulation without NaN.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        rovtune_core::fuzzing::vehicle_file(text);
    }
});
