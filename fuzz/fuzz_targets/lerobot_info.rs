#![no_main]
//! `cargo +nightly fuzz run lerobot_info`: see vlia_tests::fuzz::lerobot_info.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::lerobot_info(data));
