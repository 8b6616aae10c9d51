#![no_main]
//! `cargo +nightly fuzz run env_map`: see furgather::fuzz::env_map.
libfuzzer_sys::fuzz_target!(|data: &[u8]| furgather::fuzz::env_map(data));
