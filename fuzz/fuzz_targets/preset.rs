#![no_main]
//! `cargo +nightly fuzz run preset`: see furgather::fuzz::preset.
libfuzzer_sys::fuzz_target!(|data: &[u8]| furgather::fuzz::preset(data));
