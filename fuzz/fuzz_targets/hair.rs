#![no_main]
//! `cargo +nightly fuzz run hair`: see furgather::fuzz::hair.
libfuzzer_sys::fuzz_target!(|data: &[u8]| furgather::fuzz::hair(data));
