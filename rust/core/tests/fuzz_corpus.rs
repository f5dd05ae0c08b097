//! Replays the saved fuzz corpora (`fuzz/corpus/*`) through the same entry points the fuzz
//! targets use, so every input the fuzzer ever kept is checked on every `cargo test`.

use std::path::Path;

fn replay(dir: &str, f: fn(&str)) -> usize {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(dir);
    let mut n = 0;
    for entry in std::fs::read_dir(&root).unwrap_or_else(|e| panic!("{}: {e}", root.display())) {
        let path = entry.unwrap().path();
        if let Ok(bytes) = std::fs::read(&path) {
            if let Ok(text) = std::str::from_utf8(&bytes) {
                f(text);
            }
            n += 1;
        }
    }
    n
}

#[test]
fn vehicle_corpus() {
    assert!(replay("vehicle_file", rovtune_core::fuzzing::vehicle_file) >= 2);
}

#[test]
fn suite_corpus() {
    assert!(replay("suite_file", rovtune_core::fuzzing::suite_file) >= 4);
}
