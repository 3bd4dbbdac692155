//! Cross-crate integration tests for VLIA live in `tests/tests/`. This library is empty:
//! the crate exists so that those tests can depend on every VLIA crate at once.
