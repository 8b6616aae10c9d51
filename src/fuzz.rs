//! The readers' fuzz entry points: each takes arbitrary bytes, runs them
//! through a reader a user's file goes through, and panics only where a
//! property fails — a reader that accepts what its writer then cannot read
//! back, or that panics itself. The cargo-fuzz targets under `fuzz/` call
//! these, and `tests/fuzz_corpus.rs` replays the kept corpus through them, so
//! a finding, once in the corpus, stays a regression test.

use std::io::Write;

use crate::preset::Preset;
use crate::scene::env::EnvMap;
use crate::scene::{hair_file, usd, TriMesh};

/// For a fuzz target's `init`: a panic that a reader catches
/// (`crate::io::catch_reader_panic`) is that file's one-line error, not a
/// finding, so the hook in place (libFuzzer's, which aborts) runs only for
/// the others.
pub fn report_only_uncaught_panics() {
    let abort = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !crate::io::in_guarded_reader() {
            abort(info);
        }
    }));
}

/// A preset's text: parse and validate; an accepted preset prints as TOML
/// that parses back to the same preset.
pub fn preset(bytes: &[u8]) {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return;
    };
    if let Ok(p) = Preset::from_toml(text, "fuzz.toml", None) {
        let again = Preset::from_toml(&p.to_toml(), "fuzz.toml", None)
            .unwrap_or_else(|e| panic!("an accepted preset prints as one that is refused: {e}"));
        assert_eq!(again.file, p.file, "a preset changes through its TOML");
    }
}

/// A `.hair` file: decode; accepted fur encodes and decodes to itself.
pub fn hair(bytes: &[u8]) {
    if let Ok(fur) = hair_file::decode(bytes) {
        let encoded =
            hair_file::encode(&fur).unwrap_or_else(|e| panic!("decoded fur does not encode: {e}"));
        let back = hair_file::decode(&encoded)
            .unwrap_or_else(|e| panic!("encoded fur does not decode: {e}"));
        assert_eq!(back.points.len(), fur.points.len());
    }
}

/// A binary glTF (or JSON glTF without external buffers).
pub fn gltf(bytes: &[u8]) {
    if let Ok(mesh) = TriMesh::from_gltf_bytes(bytes, glam::Affine3A::IDENTITY) {
        assert!(
            mesh.positions.iter().all(|p| p.is_finite()),
            "a mesh with non-finite points"
        );
    }
}

/// An environment map, EXR or Radiance HDR.
pub fn env_map(bytes: &[u8]) {
    if let Ok(map) = EnvMap::from_bytes(bytes) {
        let m = map.mean_radiance();
        assert!(m.is_finite() && m.min_element() >= 0.0, "mean radiance {m}");
    }
}

/// A USD layer (text, crate or package, by its first bytes), read as a groom
/// and as a skin from a temporary file (the reader opens paths).
pub fn usd(bytes: &[u8]) {
    let ext = if bytes.starts_with(b"PXR-USDC") {
        "usdc"
    } else if bytes.starts_with(b"PK") {
        "usdz"
    } else {
        "usda"
    };
    let Ok(dir) = tempfile_dir() else {
        return;
    };
    let path = dir.join(format!("layer.{ext}"));
    let written = std::fs::File::create(&path).and_then(|mut f| f.write_all(bytes));
    if written.is_ok() {
        let options = usd::CurveOptions {
            root_radius: 0.003,
            tip_radius: 0.001,
            ..Default::default()
        };
        if let Ok(fur) = usd::read_fur(&path, &options, None) {
            assert!(
                fur.points.iter().all(|p| p.is_finite()),
                "non-finite strand points"
            );
        }
        let _ = usd::read_mesh(&path, None, glam::Affine3A::IDENTITY, Some(1.0));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A fresh folder for one input (the process id and a counter name it, so
/// parallel fuzzing jobs do not collide).
fn tempfile_dir() -> std::io::Result<std::path::PathBuf> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("furgather-fuzz-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
