#![no_main]
//! `cargo +nightly fuzz run sample_store`: see vlia_tests::fuzz::sample_store.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::sample_store(data));
