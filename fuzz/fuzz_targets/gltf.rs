#![no_main]
//! `cargo +nightly fuzz run gltf`: see furgather::fuzz::gltf. A panic the reader
//! catches (furgather::io::catch_reader_panic) is the file's one-line error, not
//! a finding; any other panic aborts as libFuzzer's hook has it.
libfuzzer_sys::fuzz_target!(
    init: {
        let abort = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !furgather::io::in_guarded_reader() {
                abort(info);
            }
        }));
    },
    |data: &[u8]| furgather::fuzz::gltf(data)
);
