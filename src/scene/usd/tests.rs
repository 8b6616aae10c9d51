//! USD reading and writing against files written here: text layers typed out in
//! the test, binary and packaged ones from the crate's own writer.

use std::path::{Path, PathBuf};

use glam::{Affine3A, Vec3};

use super::*;
use crate::scene::fur::Fur;
use crate::scene::mesh::TriMesh;

fn grown() -> (TriMesh, Fur) {
    let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 16);
    let fur = Fur::grow(&skin, &crate::scene::fur::tests::params(400));
    (skin, fur)
}

fn options() -> CurveOptions {
    CurveOptions {
        root_radius: 0.003,
        tip_radius: 0.001,
        ..Default::default()
    }
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A one-prim BasisCurves layer with the given body lines.
fn curves_layer(up: &str, body: &str) -> String {
    format!("#usda 1.0\n(\n    upAxis = \"{up}\"\n)\n\ndef BasisCurves \"Hair\"\n{{\n{body}\n}}\n")
}

#[test]
fn exported_fur_reads_back_bit_for_bit_in_every_format() {
    let (_, fur) = grown();
    let dir = tempfile::tempdir().unwrap();
    for name in ["fur.usda", "fur.usdc", "fur.usd", "fur.usdz"] {
        let path = dir.path().join(name);
        write_fur(&path, &fur, 1.0).unwrap();
        let back = read_fur(&path, &options(), None).unwrap();
        assert_eq!(back, fur, "{name}");
    }
    // Text is text, and the binary forms are what their names say.
    let text = std::fs::read_to_string(dir.path().join("fur.usda")).unwrap();
    assert!(text.starts_with("#usda 1.0"), "{}", &text[..40]);
    assert!(text.contains("BasisCurves") && text.contains("interpolation = \"vertex\""));
    assert_eq!(
        &std::fs::read(dir.path().join("fur.usdc")).unwrap()[..8],
        b"PXR-USDC"
    );
    assert_eq!(
        &std::fs::read(dir.path().join("fur.usdz")).unwrap()[..2],
        b"PK"
    );
}

#[test]
fn cubic_bases_tessellate_onto_the_curve_they_define() {
    // Samples of y = x² at x = 0..5. Catmull-Rom has quadratic precision (the
    // curve is y = x² between its second and second-to-last vertices); the
    // uniform cubic B-spline of samples of x² is y = x² + 1/3; and the cubic
    // Bézier (0,0) (1/3,0) (2/3,1/3) (1,1) is the degree-raised parabola y = x².
    let dir = tempfile::tempdir().unwrap();
    let samples: Vec<String> = (0..6).map(|i| format!("({i}, {}, 0)", i * i)).collect();
    let samples = samples.join(", ");
    let cases = [
        ("catmullRom", samples.clone(), 0.0f32, (1.0f32, 4.0f32)),
        ("bspline", samples.clone(), 1.0 / 3.0, (1.0, 4.0)),
        (
            "bezier",
            "(0, 0, 0), (0.33333334, 0, 0), (0.6666667, 0.33333334, 0), (1, 1, 0)".to_owned(),
            0.0,
            (0.0, 1.0),
        ),
    ];
    for (basis, points, offset, (x0, x1)) in cases {
        let n = points.matches('(').count();
        let body = format!(
            "    uniform token type = \"cubic\"\n    uniform token basis = \"{basis}\"\n    int[] curveVertexCounts = [{n}]\n    point3f[] points = [{points}]\n    float[] widths = [0.01] (interpolation = \"constant\")"
        );
        let path = write(
            dir.path(),
            &format!("{basis}.usda"),
            &curves_layer("Y", &body),
        );
        let fur = read_fur(&path, &options(), None).unwrap();
        assert_eq!(fur.strand_count(), 1, "{basis}");
        let pts = &fur.points;
        assert!(pts.len() > n, "{basis}: only {} points", pts.len());
        assert!(
            (pts[0].x - x0).abs() < 1e-5 && (pts[pts.len() - 1].x - x1).abs() < 1e-5,
            "{basis}: ends {} {}",
            pts[0],
            pts[pts.len() - 1]
        );
        for p in pts {
            let want = p.x * p.x + offset;
            assert!(
                (p.y - want).abs() < 2e-5 * want.max(1.0),
                "{basis}: {p} is off y = x² + {offset}"
            );
        }
        // The default tolerance (a quarter of the 0.01 width) bounds every chord.
        for w in pts.windows(2) {
            let mid = 0.5 * (w[0] + w[1]);
            assert!(
                (mid.y - (mid.x * mid.x + offset)).abs() <= 0.0025 + 1e-5,
                "{basis}: chord at {mid}"
            );
        }
        assert!(fur.radii.iter().all(|&r| r == 0.005));
    }
}

#[test]
fn widths_colours_and_transforms_follow_their_interpolation() {
    let dir = tempfile::tempdir().unwrap();
    let text = r#"#usda 1.0
(
    upAxis = "Z"
)

def Xform "Groom"
{
    double3 xformOp:translate = (1, 2, 3)
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:scale"]

    def BasisCurves "Fur"
    {
        uniform token type = "linear"
        int[] curveVertexCounts = [2, 3]
        point3f[] points = [(0, 0, 0), (0, 0, 1), (1, 0, 0), (1, 0, 1), (1, 0, 2)]
        float[] widths = [0.1, 0.2, 0.3, 0.4, 0.5] (interpolation = "vertex")
        color3f[] primvars:displayColor = [(1, 0, 0), (0, 1, 0)] (interpolation = "uniform")
        int[] primvars:displayColor:indices = [1, 0]
    }
}
"#;
    let path = write(dir.path(), "groom.usda", text);
    let fur = read_fur(&path, &options(), None).unwrap();
    assert_eq!(fur.strand_count(), 2);
    // Object (0,0,0) → scaled, translated to (1,2,3) in the Z-up stage, then the
    // stage turned Y-up: (x, y, z) → (x, z, −y).
    let z_up_to_y_up = |p: Vec3| Vec3::new(p.x, p.z, -p.y);
    let expect = [
        Vec3::new(1.0, 2.0, 3.0),
        Vec3::new(1.0, 2.0, 5.0),
        Vec3::new(3.0, 2.0, 3.0),
    ];
    assert!(
        (fur.points[0] - z_up_to_y_up(expect[0])).length() < 1e-6,
        "{}",
        fur.points[0]
    );
    assert!(
        (fur.points[1] - z_up_to_y_up(expect[1])).length() < 1e-6,
        "{}",
        fur.points[1]
    );
    assert!(
        (fur.points[2] - z_up_to_y_up(expect[2])).length() < 1e-6,
        "{}",
        fur.points[2]
    );
    // Widths are diameters, scaled with the prim: r = w/2 · 2.
    let want = [0.1, 0.2, 0.3, 0.4, 0.5];
    for (r, w) in fur.radii.iter().zip(want) {
        assert!((r - w).abs() < 1e-6, "radius {r} for width {w}");
    }
    // The indexed colour primvar: curve 0 takes value 1, curve 1 value 0.
    assert_eq!(fur.colors, vec![Vec3::Y, Vec3::X]);
    // No root normal authored, no skin: the first segment's direction (+Z up → +Y).
    assert!((fur.root_normals[0] - Vec3::Y).length() < 1e-6);

    // Varying widths on a cubic curve are linear along each span, and the count
    // they need is spans + 1 per curve.
    let body = "    uniform token type = \"cubic\"\n    uniform token basis = \"bezier\"\n    int[] curveVertexCounts = [7]\n    point3f[] points = [(0,0,0), (0,1,0), (0,2,0), (0,3,0), (0,4,0), (0,5,0), (0,6,0)]\n    float[] widths = [0.2, 0.1, 0.0] (interpolation = \"varying\")";
    let path = write(dir.path(), "varying.usda", &curves_layer("Y", body));
    let fur = read_fur(&path, &options(), None).unwrap();
    for (p, r) in fur.points.iter().zip(&fur.radii) {
        // y runs 0..6 over two spans, the width 0.2 → 0.1 → 0.
        let w = 0.2 - 0.2 * p.y / 6.0;
        assert!(
            (2.0 * r - w).abs() < 1e-5,
            "width {} at y = {}",
            2.0 * r,
            p.y
        );
    }
    // Without widths, radii ramp from the preset's root to tip radius.
    let body = "    uniform token type = \"linear\"\n    int[] curveVertexCounts = [3]\n    point3f[] points = [(0,0,0), (0,1,0), (0,2,0)]";
    let path = write(dir.path(), "bare.usda", &curves_layer("Y", body));
    let fur = read_fur(&path, &options(), None).unwrap();
    for (r, want) in fur.radii.iter().zip([0.003, 0.002, 0.001]) {
        assert!((r - want).abs() < 1e-9, "radius {r}, not {want}");
    }
    assert_eq!(fur.colors, vec![Vec3::ONE]);
}

#[test]
fn roots_take_the_skin_normal_where_a_skin_is_given() {
    let (skin, fur) = grown();
    // Strands whose first segment leans away from the normal: straight lines at
    // 45° from each root, written without the root-normal primvar.
    let mut points = Vec::new();
    let mut roots = Vec::new();
    for s in 0..fur.strand_count().min(50) {
        let root = fur.points[fur.point_range(s).start];
        let n = root.normalize();
        let (u, _) = n.any_orthonormal_pair();
        points.push(format!("({}, {}, {})", root.x, root.y, root.z));
        let tip = root + 0.1 * (n + u).normalize();
        points.push(format!("({}, {}, {})", tip.x, tip.y, tip.z));
        roots.push(n);
    }
    let body = format!(
        "    uniform token type = \"linear\"\n    int[] curveVertexCounts = [{}]\n    point3f[] points = [{}]",
        vec!["2"; roots.len()].join(", "),
        points.join(", ")
    );
    let dir = tempfile::tempdir().unwrap();
    let path = write(dir.path(), "lean.usda", &curves_layer("Y", &body));
    let with_skin = read_fur(&path, &options(), Some(&skin)).unwrap();
    let without = read_fur(&path, &options(), None).unwrap();
    for (s, n) in roots.iter().enumerate() {
        // The 16-ring sphere's interpolated normal is within ~1° of the radial one.
        assert!(with_skin.root_normals[s].dot(*n) > 0.999, "strand {s}");
        assert!((without.root_normals[s].dot(*n) - 0.5f32.sqrt()).abs() < 1e-3);
    }
}

#[test]
fn bad_files_are_one_line_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(&str, String, &str)> = vec![
        ("none.usda", "#usda 1.0\ndef Xform \"A\"\n{\n}\n".into(), "no BasisCurves"),
        (
            "nurbs.usda",
            "#usda 1.0\ndef NurbsCurves \"N\"\n{\n    int[] curveVertexCounts = [4]\n}\n".into(),
            "NURBS",
        ),
        (
            "counts.usda",
            curves_layer("Y", "    uniform token type = \"linear\"\n    int[] curveVertexCounts = [2, 2]\n    point3f[] points = [(0,0,0), (0,1,0), (0,2,0)]"),
            "add up to 4 vertices but points has 3",
        ),
        (
            "widths.usda",
            curves_layer("Y", "    uniform token type = \"linear\"\n    int[] curveVertexCounts = [2]\n    point3f[] points = [(0,0,0), (0,1,0)]\n    float[] widths = [1, 2, 3] (interpolation = \"vertex\")"),
            "widths has 3 values",
        ),
        (
            "periodic.usda",
            curves_layer("Y", "    uniform token type = \"cubic\"\n    uniform token wrap = \"periodic\"\n    int[] curveVertexCounts = [4]\n    point3f[] points = [(0,0,0), (0,1,0), (1,1,0), (1,0,0)]"),
            "periodic",
        ),
        (
            "bezier.usda",
            curves_layer("Y", "    uniform token type = \"cubic\"\n    int[] curveVertexCounts = [5]\n    point3f[] points = [(0,0,0), (0,1,0), (1,1,0), (1,0,0), (2,0,0)]"),
            "3k + 1",
        ),
        ("garbage.usda", "this is not usd at all {{{".into(), "not a readable USD layer"),
    ];
    for (name, text, says) in &cases {
        let path = write(dir.path(), name, text);
        let e = read_fur(&path, &options(), None).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(says), "{name}: {e}");
        assert!(!e.contains('\n'), "{name}: {e}");
    }
    let missing = read_fur(&dir.path().join("nope.usda"), &options(), None).unwrap_err();
    assert!(missing.to_string().contains("nope.usda"), "{missing}");
    let e = read_fur(
        &write(dir.path(), "prim.usda", &curves_layer("Y", "    uniform token type = \"linear\"\n    int[] curveVertexCounts = [2]\n    point3f[] points = [(0,0,0), (0,1,0)]")),
        &CurveOptions {
            prim: Some("/Nope".into()),
            ..options()
        },
        None,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no prim at /Nope"), "{e}");

    // Truncated files of every format, at many lengths: errors, never a panic.
    let (_, fur) = grown();
    for name in ["cut.usda", "cut.usdc", "cut.usdz"] {
        let full = encode_fur(&fur, UsdFormat::from_path(Path::new(name)).unwrap(), 1.0).unwrap();
        for cut in [
            0,
            1,
            7,
            8,
            40,
            100,
            full.len() / 3,
            full.len() / 2,
            full.len() - 1,
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, &full[..cut]).unwrap();
            match read_fur(&path, &options(), None) {
                Err(e) => {
                    let e = e.to_string();
                    assert!(
                        e.contains(name) && !e.contains('\n'),
                        "{name} cut at {cut}: {e}"
                    );
                }
                // A text layer cut at a line end can still parse: then it is
                // less fur, read consistently, or its counts disagree.
                Ok(f) => assert!(
                    f.strand_count() <= fur.strand_count(),
                    "{name} cut at {cut}"
                ),
            }
        }
    }
}

#[test]
fn meshes_read_polygons_normals_and_orientation() {
    let dir = tempfile::tempdir().unwrap();
    // A unit quad and a triangle in the XZ plane (faces up under the right-hand
    // rule), no normals authored.
    let quad = |orientation: &str, normals: &str| {
        format!(
            "#usda 1.0\ndef Xform \"World\"\n{{\n    double3 xformOp:translate = (0, 1, 0)\n    uniform token[] xformOpOrder = [\"xformOp:translate\"]\n    def Mesh \"Skin\"\n    {{\n        uniform token orientation = \"{orientation}\"\n        int[] faceVertexCounts = [4, 3]\n        int[] faceVertexIndices = [0, 3, 2, 1, 1, 2, 4]\n        point3f[] points = [(0,0,0), (1,0,0), (1,0,1), (0,0,1), (2,0,0)]\n{normals}\n    }}\n}}\n"
        )
    };
    let path = write(dir.path(), "skin.usda", &quad("rightHanded", ""));
    let mesh = read_mesh(&path, None, Affine3A::IDENTITY, None).unwrap();
    assert_eq!(mesh.triangle_count(), 3);
    let area: f32 = (0..3).map(|t| mesh.area(t)).sum();
    assert!((area - 1.5).abs() < 1e-6, "area {area}");
    for t in 0..3 {
        assert!(mesh.face_normal(t).dot(Vec3::Y) > 0.999, "face {t}");
        assert!(mesh.normal_at(t, 0.3, 0.3).dot(Vec3::Y) > 0.999);
    }
    assert!(
        mesh.positions.iter().all(|p| p.y == 1.0),
        "the Xform's translate"
    );
    // leftHanded: the same indices wind the other way, and so do the normals.
    let path = write(dir.path(), "left.usda", &quad("leftHanded", ""));
    let mesh = read_mesh(&path, None, Affine3A::IDENTITY, None).unwrap();
    for t in 0..3 {
        assert!(mesh.face_normal(t).dot(Vec3::Y) < -0.999, "face {t}");
        assert!(mesh.normal_at(t, 0.3, 0.3).dot(Vec3::Y) < -0.999);
    }
    // Authored faceVarying normals are used as they are.
    let fv = "        normal3f[] normals = [(0,1,0), (0,1,0), (0,1,0), (0,1,0), (1,0,0), (1,0,0), (1,0,0)] (interpolation = \"faceVarying\")";
    let path = write(dir.path(), "fv.usda", &quad("rightHanded", fv));
    let mesh = read_mesh(&path, None, Affine3A::IDENTITY, None).unwrap();
    assert!(mesh.normal_at(2, 0.3, 0.3).dot(Vec3::X) > 0.999);
    assert!(mesh.normal_at(0, 0.3, 0.3).dot(Vec3::Y) > 0.999);
    // Errors name the file and the problem.
    let bad = quad("rightHanded", "").replace("[0, 3, 2, 1, 1, 2, 4]", "[0, 3, 2, 1, 1, 2, 9]");
    let path = write(dir.path(), "bad.usda", &bad);
    let e = read_mesh(&path, None, Affine3A::IDENTITY, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("bad.usda") && e.contains("holds 9"), "{e}");
    let e = read_mesh(
        &write(dir.path(), "none.usda", "#usda 1.0\n"),
        None,
        Affine3A::IDENTITY,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no Mesh prim"), "{e}");
}

#[test]
fn a_binary_mesh_layer_reads_like_its_text() {
    // The crate's text parser and binary writer together: parse a text layer,
    // write it as .usdc, read both.
    let dir = tempfile::tempdir().unwrap();
    let text = "#usda 1.0\ndef Mesh \"Skin\"\n{\n    int[] faceVertexCounts = [3]\n    int[] faceVertexIndices = [0, 1, 2]\n    point3f[] points = [(0,0,0), (0,0,1), (1,0,0)]\n}\n";
    let a = write(dir.path(), "tri.usda", text);
    let data = openusd::usda::read_file(&a).unwrap();
    let b = dir.path().join("tri.usdc");
    openusd::usdc::CrateWriter::write_to_file(&data, &b).unwrap();
    let ma = read_mesh(&a, None, Affine3A::IDENTITY, None).unwrap();
    let mb = read_mesh(&b, None, Affine3A::IDENTITY, None).unwrap();
    assert_eq!(ma.positions, mb.positions);
    assert_eq!(ma.indices, mb.indices);
    assert!(mb.face_normal(0).dot(Vec3::Y) > 0.999);
}
