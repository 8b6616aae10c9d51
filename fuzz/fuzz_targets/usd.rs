#![no_main]
//! `cargo +nightly fuzz run usd`: see furgather::fuzz::usd.
libfuzzer_sys::fuzz_target!(|data: &[u8]| furgather::fuzz::usd(data));
