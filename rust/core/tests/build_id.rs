//! The engine build id changes whenever floating-point results change: the results of the
//! fixed probe of `examples/results_hash.rs` must hash to `engine::RESULTS_HASH`, which is
//! part of `engine::build_id()`. A change that alters results fails here until the constant
//! is updated (docs/CONVENTIONS.md, "Engine build id").

#[path = "../examples/results_hash.rs"]
mod results_hash;

#[test]
fn results_hash_matches_the_build_id() {
    let h = results_hash::results_hash();
    assert_eq!(h, rovtune_core::engine::RESULTS_HASH, "results changed: set RESULTS_HASH = 0x{h:016x} (the build id changes with it)");
    let id = rovtune_core::engine::build_id();
    assert!(id.contains(&format!("{h:016x}")), "{id}");
    assert!(id.starts_with(env!("CARGO_PKG_VERSION")), "{id}");
}
