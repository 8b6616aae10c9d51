//! The fuzzers' kept corpus (`fuzz/corpus/<target>/`: the seeds, what the
//! fuzzers found new coverage with, and every finding once fixed) replayed
//! through the same entry points the cargo-fuzz targets call. A panic here is
//! a reader crash or a broken round trip that has come back.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::PathBuf;

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = common::root().join("fuzz/corpus").join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{}: no corpus", dir.display());
    files
}

fn replay(target: &str, run: fn(&[u8])) -> usize {
    let files = corpus(target);
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let caught = std::panic::catch_unwind(|| run(&bytes));
        assert!(caught.is_ok(), "{target}: {} fails", f.display());
    }
    files.len()
}

#[test]
fn every_kept_input_passes_its_reader() {
    let n = replay("preset", furgather::fuzz::preset)
        + replay("hair", furgather::fuzz::hair)
        + replay("gltf", furgather::fuzz::gltf)
        + replay("env_map", furgather::fuzz::env_map)
        + replay("usd", furgather::fuzz::usd);
    println!("{n} inputs replayed");
}

/// The seeds are real files: each reader accepts its own, so the fuzzers start
/// from inputs that reach the whole reader, not only its first check.
#[test]
fn the_seeds_are_accepted_files() {
    let root = common::root().join("fuzz/corpus");
    let read = |p: &str| std::fs::read(root.join(p)).unwrap();
    furgather::Preset::from_toml(
        std::str::from_utf8(&read("preset/default.toml")).unwrap(),
        "default.toml",
        None,
    )
    .unwrap();
    furgather::scene::hair_file::decode(&read("hair/tiny.hair")).unwrap();
    let mesh = furgather::scene::TriMesh::from_gltf_bytes(
        &read("gltf/triangle.glb"),
        glam::Affine3A::IDENTITY,
    )
    .unwrap();
    assert_eq!(mesh.triangle_count(), 1);
    furgather::scene::env::EnvMap::from_bytes(&read("env_map/tiny.hdr")).unwrap();
    furgather::scene::env::EnvMap::from_bytes(&read("env_map/tiny_layers.exr")).unwrap();
    let options = furgather::scene::usd::CurveOptions {
        root_radius: 0.003,
        tip_radius: 0.001,
        ..Default::default()
    };
    for f in ["usd/tiny.usdc", "usd/packaged.usdz", "usd/cubic.usda"] {
        furgather::scene::usd::read_fur(&root.join(f), &options, None).unwrap();
    }
}

/// What the fuzzers found, each now a clear error or a safe read.
#[test]
fn the_findings_stay_fixed() {
    let root = common::root().join("fuzz/corpus");
    let read = |p: &str| std::fs::read(root.join(p)).unwrap();
    // gltf-json's validator indexed a missing accessor and panicked.
    let e = furgather::scene::TriMesh::from_gltf_bytes(
        &read("gltf/found-validator-index-panic.gltf"),
        glam::Affine3A::IDENTITY,
    )
    .unwrap_err();
    assert!(e.contains("malformed"), "{e}");
    // Texels near f32::MAX made the map's mean radiance infinite.
    let map = furgather::scene::env::EnvMap::from_bytes(&read("env_map/found-infinite-mean.hdr"))
        .unwrap();
    assert!(map.mean_radiance().is_finite());
    // A crate layer whose FIELDS block claimed 10 TB made the USD reader abort.
    let path = root.join("usd/found-huge-fields-block.usdc");
    let options = furgather::scene::usd::CurveOptions::default();
    let e = furgather::scene::usd::read_fur(&path, &options, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("FIELDS") && !e.contains('\n'), "{e}");
    // A compressed int array whose block ran past the file (3 TB reserved).
    let path = root.join("usd/found-huge-int-array-block.usdc");
    let e = furgather::scene::usd::read_fur(&path, &options, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("past the end") && !e.contains('\n'), "{e}");
    // An EXR whose header claimed a data window its bytes could never hold.
    let e = furgather::scene::env::EnvMap::from_bytes(&read("env_map/found-huge-zip-window.exr"))
        .map(|_| ())
        .unwrap_err();
    assert!(e.contains("damaged") || e.contains("cannot decode"), "{e}");
    // An EXR whose data window (not its display window) no file could hold:
    // the zip decoder reserved 8 GB for one block.
    let e = furgather::scene::env::EnvMap::from_bytes(&read("env_map/found-huge-data-window.exr"))
        .map(|_| ())
        .unwrap_err();
    assert!(e.contains("damaged") || e.contains("cannot decode"), "{e}");
    // A prim named "Cat}ullRom": openusd recursed until the stack overflowed.
    let path = root.join("usd/found-brace-in-prim-name.usda");
    let e = furgather::scene::usd::read_fur(&path, &options, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a USD identifier"), "{e}");
}
