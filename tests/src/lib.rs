//! Cross-crate integration tests for VLIA live in `tests/tests/`; the crate exists so
//! that those tests can depend on every VLIA crate at once. Its library holds the fuzz
//! targets ([`fuzz`]), shared by `cargo fuzz` and the stable corpus replay.

pub mod fuzz;
