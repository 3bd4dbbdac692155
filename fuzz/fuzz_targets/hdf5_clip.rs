#![no_main]
//! `cargo +nightly fuzz run hdf5_clip`: see vlia_tests::fuzz::hdf5_clip.

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlia_tests::fuzz::hdf5_clip(data));
