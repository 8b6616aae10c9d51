#![no_main]
//! `cargo +nightly fuzz run gltf`: see furgather::fuzz::gltf.
libfuzzer_sys::fuzz_target!(|data: &[u8]| furgather::fuzz::gltf(data));
