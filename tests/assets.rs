//! Shipped assets load; broken ones give one-line errors, never panics.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::scene::TriMesh;
use glam::Affine3A;

#[test]
fn shipped_meshes_load_with_normals() {
    for (name, tris) in [("bunny.glb", 5648), ("suzanne.glb", 14842)] {
        let m = TriMesh::load_gltf(
            &common::root().join("assets").join(name),
            Affine3A::IDENTITY,
        )
        .unwrap();
        assert_eq!(m.triangle_count(), tris, "{name}");
        assert_eq!(m.normals.len(), m.positions.len());
        assert!(m.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
    }
}

#[test]
fn broken_gltf_files_are_errors() {
    let bunny = std::fs::read(common::root().join("assets/bunny.glb")).unwrap();
    for cut in [0usize, 10, 100, bunny.len() / 2, bunny.len() - 1] {
        let e = TriMesh::from_gltf_bytes(&bunny[..cut], Affine3A::IDENTITY).unwrap_err();
        assert!(!e.contains('\n'), "{e}");
    }
    let draco = br#"{"asset":{"version":"2.0"},"extensionsUsed":["KHR_draco_mesh_compression"],
        "extensionsRequired":["KHR_draco_mesh_compression"],"scenes":[{"nodes":[]}],"scene":0}"#;
    let e = TriMesh::from_gltf_bytes(draco, Affine3A::IDENTITY).unwrap_err();
    assert!(e.contains("Draco"), "{e}");
    let no_normals = br#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"scene":0,"nodes":[{"mesh":0}],
        "meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],
        "accessors":[{"componentType":5126,"count":3,"type":"VEC3","bufferView":0,"min":[0,0,0],"max":[1,1,0]}],
        "bufferViews":[{"buffer":0,"byteLength":36}],"buffers":[{"byteLength":36,"uri":"data.bin"}]}"#;
    let e = TriMesh::from_gltf_bytes(no_normals, Affine3A::IDENTITY).unwrap_err();
    assert!(e.contains("external buffer") || e.contains("NORMAL"), "{e}");
}

#[test]
fn garbage_environment_map_is_an_error() {
    let e = furgather::scene::env::EnvMap::from_bytes(b"not an image").unwrap_err();
    assert!(e.contains("decode"), "{e}");
}
