#![no_main]
//! `cargo +nightly fuzz run config`: see vlia_tests::fuzz::config.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::config(data));
