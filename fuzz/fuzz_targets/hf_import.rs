#![no_main]
//! `cargo +nightly fuzz run hf_import`: see vlia_tests::fuzz::hf_import.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::hf_import(data));
