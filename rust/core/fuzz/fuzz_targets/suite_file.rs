//! Fuzz the suite parser: any bytes either parse into a valid suite or give an error; never a
//! panic. A valid suite must also sample and simulate without NaN.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        rovtune_core::fuzzing::suite_file(text);
    }
});
