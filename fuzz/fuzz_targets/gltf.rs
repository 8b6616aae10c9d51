#![no_main]
//! `cargo +nightly fuzz run gltf`: see furgather::fuzz::gltf; a panic the reader
//! catches is the file's one-line error, not a finding.
libfuzzer_sys::fuzz_target!(
    init: furgather::fuzz::report_only_uncaught_panics(),
    |data: &[u8]| furgather::fuzz::gltf(data)
);
