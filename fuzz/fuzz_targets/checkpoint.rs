#![no_main]
//! `cargo +nightly fuzz run checkpoint`: see vlia_tests::fuzz::checkpoint.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::checkpoint(data));
