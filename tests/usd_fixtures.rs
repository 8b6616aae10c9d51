//! Grooms written by Pixar's own USD library (`tools/make_usd_fixtures.py`,
//! usd-core): crate and text layers, a reference and a payload, sublayers,
//! variants, instanceable prims, a Z-up stage in centimetres, four cubic bases,
//! time samples and a .usdz. Each must load with the strand count Pixar's
//! library reports, within the bounds it reports, turned Y-up and scaled into
//! the scene's units as furgather's reader documents.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use furgather::scene::usd::{read_fur, CurveOptions};
use glam::{DVec3, Vec3};

#[derive(serde::Deserialize)]
struct Expected {
    strands: usize,
    control_points: usize,
    bounds: [[f64; 3]; 2],
    up_axis: String,
    meters_per_unit: f64,
}

/// Pixar's bounds of the control points, in furgather's frame: Y up (a Z-up
/// stage turned −90° about X), in units of `scene_meters_per_unit`.
fn pixar_bounds(e: &Expected, scene_meters_per_unit: f64) -> (DVec3, DVec3) {
    let s = e.meters_per_unit / scene_meters_per_unit;
    let [lo, hi] = e.bounds.map(DVec3::from);
    let (lo, hi) = if e.up_axis == "Z" {
        // (x, y, z) → (x, z, −y)
        (DVec3::new(lo.x, lo.z, -hi.y), DVec3::new(hi.x, hi.z, -lo.y))
    } else {
        (lo, hi)
    };
    (lo * s, hi * s)
}

#[test]
fn pixar_written_grooms_load_as_pixar_reports_them() {
    let dir = common::root().join("tests/usd_fixtures");
    let text = std::fs::read_to_string(dir.join("expected.json")).unwrap();
    let expected: std::collections::BTreeMap<String, Expected> =
        serde_json::from_str(&text).unwrap();
    assert!(expected.len() >= 10, "{} fixtures", expected.len());
    for (name, e) in &expected {
        // Read into metres, so the centimetre stage is scaled by 0.01.
        let options = CurveOptions {
            root_radius: 0.003,
            tip_radius: 0.001,
            meters_per_unit: Some(1.0),
            ..Default::default()
        };
        let fur = read_fur(&dir.join(name), &options, None).unwrap_or_else(|err| panic!("{err}"));
        assert_eq!(fur.strand_count(), e.strands, "{name}: strands");
        let (lo, hi) = pixar_bounds(e, 1.0);
        let mut got_lo = Vec3::splat(f32::INFINITY);
        let mut got_hi = Vec3::splat(f32::NEG_INFINITY);
        for p in &fur.points {
            got_lo = got_lo.min(*p);
            got_hi = got_hi.max(*p);
        }
        let (got_lo, got_hi) = (got_lo.as_dvec3(), got_hi.as_dvec3());
        let size = (hi - lo).length();
        if fur.points.len() == e.control_points {
            // Linear curves keep their vertices: the bounds are Pixar's.
            let off = (got_lo - lo).abs().max((got_hi - hi).abs()).max_element();
            assert!(
                off < 1e-5 * size,
                "{name}: bounds {got_lo}..{got_hi}, Pixar {lo}..{hi}"
            );
        } else {
            // Cubic curves lie near their control hull (Catmull-Rom may leave
            // it a little) and span most of it.
            let margin = 0.05 * size;
            assert!(
                got_lo.cmpge(lo - margin).all() && got_hi.cmple(hi + margin).all(),
                "{name}: bounds {got_lo}..{got_hi} outside Pixar's {lo}..{hi}"
            );
            assert!(
                (got_hi - got_lo).length() > 0.8 * size,
                "{name}: {got_lo}..{got_hi}"
            );
        }
    }
}
