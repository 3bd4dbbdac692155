//! Every committed fuzz input (seed corpora and past crashes, `fuzz/corpus/<target>/`)
//! through its target on stable: none may panic. `cargo fuzz` finds new inputs; this
//! keeps the ones that matter as tests.

use std::path::Path;

use vlia_tests::fuzz::TARGETS;

#[test]
fn every_committed_fuzz_input_is_survived() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
    for (name, target) in TARGETS {
        let dir = root.join(name);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.unwrap().path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "{}: no seed inputs", dir.display());
        for input in &inputs {
            let data = std::fs::read(input).unwrap();
            let outcome = std::panic::catch_unwind(|| target(&data));
            assert!(outcome.is_ok(), "{name}: {} panicked", input.display());
        }
        println!("{name}: {} inputs survived", inputs.len());
    }
}
