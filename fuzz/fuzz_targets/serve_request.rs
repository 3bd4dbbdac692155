#![no_main]
//! `cargo +nightly fuzz run serve_request`: see vlia_tests::fuzz::serve_request.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::serve_request(data));
