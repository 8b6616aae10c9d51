//! Grooms and skins through USD and glTF files, as a user brings them: exported
//! fur renders as the grown fur did, a USD skin grows the same fur as its glTF,
//! and broken files fail in one line with exit code 3.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::Path;
use std::process::Command;

use furgather::scene::{Fur, TriMesh};
use furgather::Aov;
use glam::Affine3A;

fn furgather() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_furgather"));
    c.current_dir(common::root());
    c
}

fn ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn bits(p: &furgather::Preset) -> Vec<u32> {
    let (img, _) = common::render(p, Aov::Beauty);
    img.pixels
        .iter()
        .flat_map(|c| c.to_array())
        .map(f32::to_bits)
        .collect()
}

#[test]
fn a_grown_preset_exported_to_usd_renders_the_same_image_bits() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 96, 2);
    p.file.fur.strands = Some(6000);
    let saved = p.save_as(&dir.path().join("grown.toml")).unwrap().preset;
    let grown = bits(&saved);
    for name in ["fur.usda", "fur.usdc", "fur.usdz"] {
        let out = furgather()
            .arg("export-hair")
            .arg(dir.path().join("grown.toml"))
            .arg("-o")
            .arg(dir.path().join(name))
            .output()
            .unwrap();
        ok(&out);
        let mut read = saved.clone();
        read.file.fur.usd = Some(name.into());
        read.validate().unwrap();
        let fur = read.scene().unwrap().fur;
        assert_eq!(fur, saved.scene().unwrap().fur, "{name}: the fur read back");
        assert!(
            bits(&read) == grown,
            "{name}: the image differs from the grown fur's"
        );
    }
    // The saved preset that names the groom renders headless from its own folder.
    let mut read = saved.clone();
    read.file.fur.usd = Some("fur.usdz".into());
    read.save_as(&dir.path().join("read.toml")).unwrap();
    let out = furgather()
        .arg("render")
        .arg(dir.path().join("read.toml"))
        .arg("-o")
        .arg(dir.path().join("read.png"))
        .output()
        .unwrap();
    ok(&out);
}

/// A mesh as a USD text layer, with its normals per vertex.
fn mesh_usda(m: &TriMesh) -> String {
    let v3 = |v: &[glam::Vec3]| {
        v.iter()
            .map(|p| format!("({}, {}, {})", p.x, p.y, p.z))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let indices: Vec<String> = m.indices.iter().flatten().map(|i| i.to_string()).collect();
    format!(
        "#usda 1.0\n(\n    upAxis = \"Y\"\n)\n\ndef Mesh \"Bunny\"\n{{\n    int[] faceVertexCounts = [{}]\n    int[] faceVertexIndices = [{}]\n    point3f[] points = [{}]\n    normal3f[] normals = [{}] (\n        interpolation = \"vertex\"\n    )\n}}\n",
        vec!["3"; m.triangle_count()].join(", "),
        indices.join(", "),
        v3(&m.positions),
        v3(&m.normals)
    )
}

#[test]
fn a_usd_skin_grows_the_fur_its_gltf_grows() {
    let dir = tempfile::tempdir().unwrap();
    let glb = common::root().join("assets/bunny.glb");
    let gltf = TriMesh::load_gltf(&glb, Affine3A::IDENTITY).unwrap();
    let usda = dir.path().join("bunny.usda");
    std::fs::write(&usda, mesh_usda(&gltf)).unwrap();
    let mut p = common::preset("bunny.toml");
    common::shrink(&mut p, 64, 1);
    let a = p.scene().unwrap();
    p.file.skin.mesh = Some(usda.display().to_string());
    p.file.skin.mesh_prim = Some("/Bunny".into());
    p.validate().unwrap();
    let b = p.scene().unwrap();
    let (sa, sb) = (a.skin.unwrap(), b.skin.unwrap());
    assert_eq!(sa.triangle_count(), sb.triangle_count());
    for t in 0..sa.triangle_count() {
        assert_eq!(sa.triangle(t), sb.triangle(t), "triangle {t}");
    }
    let same = |x: &Fur, y: &Fur| x.points == y.points && x.root_normals == y.root_normals;
    assert!(
        same(&a.fur, &b.fur),
        "the fur grown on the USD skin differs"
    );
}

/// A groom in centimetres beside a skin in metres lands on the skin: each USD
/// file is scaled from its `metersPerUnit` into the scene's units (the skin's,
/// or the preset's `meters_per_unit`), and renders as the same scene in metres.
#[test]
fn a_centimetre_groom_lands_on_a_metre_skin() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 64, 1);
    p.file.fur.strands = Some(3000);
    let skin = TriMesh::sphere(glam::Vec3::ZERO, p.file.skin.radius, p.file.skin.rings);
    let metres =
        mesh_usda(&skin).replace("upAxis = \"Y\"", "upAxis = \"Y\"\n    metersPerUnit = 1");
    std::fs::write(dir.path().join("skin_m.usda"), metres).unwrap();
    let grown = p.fur(Some(&skin)).unwrap();
    let mut cm = grown.clone();
    cm.points.iter_mut().for_each(|q| *q *= 100.0);
    cm.radii.iter_mut().for_each(|r| *r *= 100.0);
    furgather::scene::usd::write_fur(&dir.path().join("groom_m.usdc"), &grown, 1.0).unwrap();
    furgather::scene::usd::write_fur(&dir.path().join("groom_cm.usdc"), &cm, 0.01).unwrap();

    let with = |groom: &str, units: Option<f64>| {
        let mut q = p.clone();
        q.file.skin.shape = furgather::preset::SkinShape::Mesh;
        q.file.skin.mesh = Some(dir.path().join("skin_m.usda").display().to_string());
        q.file.fur.usd = Some(dir.path().join(groom).display().to_string());
        q.file.meters_per_unit = units;
        q.validate().unwrap();
        q
    };
    let (a, b) = (with("groom_m.usdc", None), with("groom_cm.usdc", None));
    assert_eq!(b.meters_per_unit().unwrap(), 1.0, "the skin's units");
    let (fa, fb) = (a.scene().unwrap().fur, b.scene().unwrap().fur);
    assert_eq!(fa.points.len(), fb.points.len());
    for (x, y) in fa.points.iter().zip(&fb.points) {
        assert!((*x - *y).length() < 1e-5, "{x} vs {y}");
    }
    for (x, y) in fa.radii.iter().zip(&fb.radii) {
        assert!((x - y).abs() < 1e-6 * x.max(1e-3), "radius {x} vs {y}");
    }
    // The images agree to rounding: the scaled points differ in their last
    // bits, which moves a few strand edges and the random streams keyed on them
    // (0.15% of the light here; a groom 100× too large differs by far more).
    let (ia, _) = common::render(&a, Aov::Beauty);
    let (ib, _) = common::render(&b, Aov::Beauty);
    let diff: f64 = ia
        .pixels
        .iter()
        .zip(&ib.pixels)
        .map(|(x, y)| (*x - *y).abs().element_sum() as f64)
        .sum();
    let total: f64 = ia.pixels.iter().map(|x| x.element_sum() as f64).sum();
    assert!(
        total > 0.0 && diff / total < 5e-3,
        "relative difference {}",
        diff / total
    );

    // The preset's key overrides: in centimetres, the metre skin is 100 units.
    let c = with("groom_cm.usdc", Some(0.01));
    let sc = c.scene().unwrap();
    let top = sc
        .skin
        .unwrap()
        .positions
        .iter()
        .map(|q| q.y)
        .fold(f32::MIN, f32::max);
    assert!(
        (top - 100.0 * p.file.skin.radius).abs() < 1e-3,
        "skin top {top}"
    );
    assert!((sc.fur.points[0] - 100.0 * fa.points[0]).length() < 1e-3);
    // And an export says the scene's units.
    let out = furgather()
        .arg("export-hair")
        .arg(common::root().join("presets/default.toml"))
        .arg("-o")
        .arg(dir.path().join("out.usda"))
        .output()
        .unwrap();
    ok(&out);
    let text = std::fs::read_to_string(dir.path().join("out.usda")).unwrap();
    assert!(
        text.contains("metersPerUnit = 1"),
        "{}",
        &text[..200.min(text.len())]
    );
}

/// A shot exported whole (`export-hair --scene`: skin, fur, camera, dome
/// light) and read back through a preset that takes each from the stage
/// renders as the preset it came from.
#[test]
fn a_usd_shot_renders_as_the_preset_it_came_from() {
    let dir = tempfile::tempdir().unwrap();
    let mut p = common::preset("default.toml");
    common::shrink(&mut p, 64, 1);
    p.file.fur.strands = Some(3000);
    p.file.emissive.clear();
    p.file.environment.rotation_deg = 30.0;
    p.file.environment.intensity = 1.5;
    let saved = p.save_as(&dir.path().join("source.toml")).unwrap().preset;
    for name in ["shot.usda", "shot.usdc", "shot.usdz"] {
        let out = furgather()
            .arg("export-hair")
            .arg(dir.path().join("source.toml"))
            .arg("--scene")
            .arg("-o")
            .arg(dir.path().join(name))
            .output()
            .unwrap();
        ok(&out);
        let text = format!(
            "[skin]\nshape = \"mesh\"\nmesh = \"{name}\"\n[fur]\nusd = \"{name}\"\n\
             [camera]\nwidth = {w}\nusd = \"{name}\"\n[environment]\nkind = \"map\"\nusd = \"{name}\"\n",
            w = saved.file.camera.width
        );
        let mut shot =
            furgather::Preset::from_toml(&text, "shot.toml", Some(dir.path().to_path_buf()))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        shot.file.look = saved.file.look.clone();
        shot.file.render = saved.file.render.clone();
        shot.file.cache = saved.file.cache;
        let (a, b) = (saved.camera(), shot.camera());
        assert_eq!((a.width, a.height), (b.width, b.height), "{name}");
        assert!(
            (a.position - b.position).length() < 1e-5,
            "{name}: {a:?} {b:?}"
        );
        assert!((a.fov_deg - b.fov_deg).abs() < 1e-4, "{name}: {a:?} {b:?}");
        let view = |c: &furgather::scene::Camera| (c.target - c.position).normalize();
        assert!((view(&a) - view(&b)).length() < 1e-5, "{name}: {a:?} {b:?}");
        let (sa, sb) = (saved.scene().unwrap(), shot.scene().unwrap());
        assert!(sa.fur == sb.fur, "{name}: the fur differs");
        let (ka, kb) = (sa.skin.as_ref().unwrap(), sb.skin.as_ref().unwrap());
        assert_eq!(ka.triangle_count(), kb.triangle_count(), "{name}");
        let same = (0..ka.triangle_count()).all(|t| ka.triangle(t) == kb.triangle(t));
        assert!(same, "{name}: the skin's triangles differ");
        assert_eq!(sa.environment.intensity, sb.environment.intensity, "{name}");
        assert!((sa.environment.rotation_rad - sb.environment.rotation_rad).abs() < 1e-6);
        // The camera comes back within rounding of the preset's, and the random
        // streams keyed on where rays hit part with it: the two images differ
        // by noise, so by no more than the same preset at another seed does.
        let mut reseeded = saved.clone();
        reseeded.file.render.seed += 1;
        let (ia, _) = common::render(&saved, Aov::Beauty);
        let (ib, _) = common::render(&shot, Aov::Beauty);
        let (ic, _) = common::render(&reseeded, Aov::Beauty);
        let diff = |x: &furgather::Image, y: &furgather::Image| -> f64 {
            x.pixels
                .iter()
                .zip(&y.pixels)
                .map(|(p, q)| (*p - *q).abs().element_sum() as f64)
                .sum()
        };
        let sum =
            |x: &furgather::Image| -> f64 { x.pixels.iter().map(|p| p.element_sum() as f64).sum() };
        let (shot_diff, noise) = (diff(&ia, &ib), diff(&ia, &ic));
        assert!(
            noise > 0.0 && shot_diff <= noise,
            "{name}: differs by {shot_diff}, noise {noise}"
        );
        let means = sum(&ib) / sum(&ia);
        assert!((means - 1.0).abs() < 5e-3, "{name}: mean ratio {means}");
    }
}

#[test]
fn a_gltf_with_an_external_buffer_loads_from_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    // One triangle: positions, normals (3 × VEC3 f32 each) and u16 indices.
    let mut bin = Vec::new();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]] {
        bin.extend(v.iter().flat_map(|c| c.to_le_bytes()));
    }
    for _ in 0..3 {
        bin.extend([0.0f32, 1.0, 0.0].iter().flat_map(|c| c.to_le_bytes()));
    }
    bin.extend([0u16, 1, 2, 0].iter().flat_map(|i| i.to_le_bytes()));
    std::fs::write(dir.path().join("tri.bin"), &bin).unwrap();
    let json = r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
        "meshes":[{"primitives":[{"attributes":{"POSITION":0,"NORMAL":1},"indices":2}]}],
        "accessors":[
          {"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,-1],"max":[1,0,0]},
          {"bufferView":1,"componentType":5126,"count":3,"type":"VEC3"},
          {"bufferView":2,"componentType":5123,"count":3,"type":"SCALAR"}],
        "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":36},
          {"buffer":0,"byteOffset":72,"byteLength":6}],
        "buffers":[{"byteLength":80,"uri":"tri.bin"}]}"#;
    let path = dir.path().join("tri.gltf");
    std::fs::write(&path, json).unwrap();
    let m = TriMesh::load_gltf(&path, Affine3A::IDENTITY).unwrap();
    assert_eq!(m.triangle_count(), 1);
    assert!((m.area(0) - 0.5).abs() < 1e-6);
    std::fs::remove_file(dir.path().join("tri.bin")).unwrap();
    let e = TriMesh::load_gltf(&path, Affine3A::IDENTITY)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("tri.gltf") && e.contains("'tri.bin'") && !e.contains('\n'),
        "{e}"
    );
}

fn one_line_exit(out: &std::process::Output, code: i32, expect: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(expect), "{err}");
}

#[test]
fn broken_usd_inputs_fail_in_one_line_with_exit_code_3() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| std::fs::write(dir.path().join(name), text).unwrap();
    write(
        "groom.usda",
        "#usda 1.0\ndef BasisCurves \"Fur\"\n{\n    uniform token type = \"linear\"\n    int[] curveVertexCounts = [3]\n    point3f[] points = [(0, 1, 0), (0, 1.1, 0)]\n}\n",
    );
    write("fur.toml", "[fur]\nusd = \"groom.usda\"\n");
    let out = furgather()
        .arg("info")
        .arg(dir.path().join("fur.toml"))
        .output()
        .unwrap();
    one_line_exit(
        &out,
        3,
        "groom.usda: /Fur: curveVertexCounts add up to 3 vertices but points has 2",
    );

    write("skin.usda", "#usda 1.0\ndef Xform \"Nothing\"\n{\n}\n");
    write(
        "skin.toml",
        "[skin]\nshape = \"mesh\"\nmesh = \"skin.usda\"\n[fur]\nstrands = 10\n",
    );
    let out = furgather()
        .arg("info")
        .arg(dir.path().join("skin.toml"))
        .output()
        .unwrap();
    one_line_exit(&out, 3, "skin.usda: has no Mesh prim");

    write(
        "both.toml",
        "[fur]\nusd = \"groom.usda\"\nhair_file = \"fur.hair\"\n",
    );
    let out = furgather()
        .arg("info")
        .arg(dir.path().join("both.toml"))
        .output()
        .unwrap();
    one_line_exit(&out, 3, "give fur.hair_file or fur.usd, not both");

    let out = furgather()
        .args(["export-hair", "-o"])
        .arg(dir.path().join("fur.obj"))
        .output()
        .unwrap();
    one_line_exit(&out, 2, "unknown fur format");
    assert!(!Path::new(&dir.path().join("fur.obj")).exists());
}

/// A shot's camera and dome light that cannot be used: one line, exit 3.
#[test]
fn a_shot_without_its_camera_or_with_a_tilted_dome_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let stage = "#usda 1.0\n(\n    upAxis = \"Y\"\n)\n\ndef DomeLight \"Dome\"\n{\n    float xformOp:rotateX = 30\n    uniform token[] xformOpOrder = [\"xformOp:rotateX\"]\n}\n";
    std::fs::write(dir.path().join("shot.usda"), stage).unwrap();
    let cases = [
        ("[fur]\nstrands = 10\n[camera]\nusd = \"shot.usda\"\n", "has no Camera prim"),
        ("[fur]\nstrands = 10\n[environment]\nkind = \"map\"\nusd = \"shot.usda\"\n", "tilted"),
        (
            "[fur]\nstrands = 10\n[environment]\nkind = \"map\"\nmap = \"x.exr\"\nusd = \"shot.usda\"\n",
            "not both",
        ),
        ("[fur]\nstrands = 10\n[camera]\nusd_prim = \"/Cam\"\n", "camera.usd_prim"),
    ];
    for (text, expect) in cases {
        let preset = dir.path().join("p.toml");
        std::fs::write(&preset, text).unwrap();
        let out = furgather()
            .arg("render")
            .arg(&preset)
            .args(["--width", "8", "-o"])
            .arg(dir.path().join("o.png"))
            .output()
            .unwrap();
        one_line_exit(&out, 3, expect);
    }
}
