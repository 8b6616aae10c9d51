//! Footprint coverage, areas and masks against supersampling and exact clipping.

use super::*;
use crate::rng::Rng;

/// Stratified jittered supersampling of the pixel, `n`×`n` strata: each stratum
/// a Bernoulli draw, so the estimate's variance is at most (strata the quad's
/// boundary crosses)/(4 n⁴).
fn supersampled(f: &Footprint, x: i32, y: i32, n: u32, rng: &mut Rng) -> f64 {
    let mut inside = 0u64;
    for j in 0..n {
        for i in 0..n {
            let p = Vec2::new(
                x as f32 + (i as f32 + rng.next_f32()) / n as f32,
                y as f32 + (j as f32 + rng.next_f32()) / n as f32,
            );
            inside += f.contains(p) as u64;
        }
    }
    inside as f64 / (n * n) as f64
}

/// A footprint of half width `w`, length `len` and angle `angle` through pixel
/// (0, 0) at `centre` (pixel-local), tapered by `taper` at its far end.
fn quad(centre: Vec2, angle: f32, len: f32, w: f32, taper: f32) -> Footprint {
    let d = Vec2::from_angle(angle) * 0.5 * len;
    Footprint::segment(centre - d, w, centre + d, w * taper).expect("has area")
}

#[test]
fn coverage_matches_supersampling_across_widths_angles_and_ends() {
    // 512² strata: the boundary crosses at most ~4·2·512 of them, so the
    // estimate's standard deviation is below √(4096/(4·512⁴)) ≈ 1.2e-4, and a
    // 1e-3 tolerance is more than 8σ.
    let n = 512;
    let mut rng = Rng::new(17);
    let mut worst: f64 = 0.0;
    let widths = [0.05f32, 0.1, 0.3, 0.7, 1.2, 2.5, 5.0];
    for (k, &width) in widths.iter().enumerate() {
        for a in 0..6 {
            let angle = a as f32 * 0.61 + 0.05 * k as f32;
            // Ends inside the pixel, on its edge, and far outside it.
            for (len, cx, cy) in [
                (0.6, 0.5, 0.5),
                (1.3, 0.2, 0.7),
                (8.0, 0.4, 0.45),
                (0.9, 0.95, 0.1),
            ] {
                let f = quad(Vec2::new(cx, cy), angle, len, 0.5 * width, 0.7);
                let exact = f.edges().area_in_pixel(0, 0) as f64;
                let est = supersampled(&f, 0, 0, n, &mut rng);
                worst = worst.max((exact - est).abs());
                assert!(
                    (exact - est).abs() < 1e-3,
                    "width {width} angle {angle} len {len}: {exact} vs {est}"
                );
            }
        }
    }
    assert!(worst > 0.0, "the comparison ran");
}

#[test]
fn closed_form_areas_agree_with_clipping() {
    let mut rng = Rng::new(23);
    let mut fast = 0;
    for _ in 0..3000 {
        let c = Vec2::new(rng.next_f32() * 3.0 - 1.0, rng.next_f32() * 3.0 - 1.0);
        let f = quad(
            c,
            rng.next_f32() * 6.3,
            0.2 + 12.0 * rng.next_f32(),
            0.02 + 2.0 * rng.next_f32(),
            rng.next_f32() * 1.5,
        );
        let e = f.edges();
        for (x, y) in [(0, 0), (-1, 0), (1, 1), (0, -1)] {
            let (a, b) = (e.area_in_pixel(x, y), f.area_in_pixel(x, y));
            assert!((a - b).abs() < 2e-5, "{f:?} pixel ({x}, {y}): {a} vs {b}");
            fast += (a != b) as u32;
        }
    }
    assert!(fast > 1000, "the closed forms were exercised ({fast})");
}

#[test]
fn a_footprint_over_the_whole_pixel_covers_it_exactly_once() {
    let f = quad(Vec2::new(0.5, 0.5), 0.3, 10.0, 3.0, 1.0);
    assert_eq!(f.area_in_pixel(0, 0), 1.0);
    assert_eq!(f.mask_in_pixel(0, 0), u64::MAX);
    // Far away: nothing.
    assert_eq!(f.area_in_pixel(40, 40), 0.0);
    assert_eq!(f.mask_in_pixel(40, 40), 0);
}

#[test]
fn a_segments_quad_winds_positively_in_every_direction() {
    // `segment` takes the winding (and so which side of each edge is inside)
    // from its construction, not from the shoelace sum it once checked.
    for k in 0..360 {
        let a = (k as f32).to_radians();
        let p0 = Vec2::new(10.3, 7.9);
        let p1 = p0 + 3.7 * Vec2::new(a.cos(), a.sin());
        let f = Footprint::segment(p0, 0.6, p1, 0.2).expect("quad");
        let expected = 3.7 * (0.6 + 0.2);
        assert!(
            (f.signed_area() - expected).abs() < 1e-4,
            "{k}°: {}",
            f.signed_area()
        );
        assert!(f.contains(0.5 * (p0 + p1)), "{k}°");
    }
}

#[test]
fn areas_over_a_pixel_grid_add_up_to_the_quads_area() {
    let f = quad(Vec2::new(3.3, 2.7), 0.8, 5.0, 0.4, 0.5);
    let total: f64 = (-2..10)
        .flat_map(|y| (-2..10).map(move |x| (x, y)))
        .map(|(x, y)| f.area_in_pixel(x, y) as f64)
        .sum();
    let area = f.signed_area() as f64;
    assert!(
        (total - area).abs() < 1e-5 * area.max(1.0),
        "{total} vs {area}"
    );
}

#[test]
fn mask_bits_are_the_positions_inside_up_to_the_tables_resolution() {
    let mut rng = Rng::new(5);
    for _ in 0..500 {
        let c = Vec2::new(rng.next_f32() * 2.0 - 0.5, rng.next_f32() * 2.0 - 0.5);
        let f = quad(
            c,
            rng.next_f32() * 6.3,
            0.1 + 3.0 * rng.next_f32(),
            0.02 + rng.next_f32(),
            0.2 + rng.next_f32(),
        );
        let mask = f.mask_in_pixel(0, 0);
        for bit in 0..64 {
            let p = mask_position(bit);
            // Positions within the table's resolution of an edge may go
            // either way.
            let near_edge = (0..4).any(|k| {
                let (a, b) = (f.v[k], f.v[(k + 1) % 4]);
                ((b - a).perp_dot(p - a) / (b - a).length()).abs() < MASK_RESOLUTION
            });
            if !near_edge {
                assert_eq!(mask >> bit & 1 == 1, f.contains(p), "bit {bit} of {f:?}");
            }
        }
    }
}

#[test]
fn pixels_called_outside_or_inside_hold_no_or_every_position_inside() {
    // The raster takes a pixel's mask as empty or full without the table
    // when `side_at` says it lies outside or inside: that must be exact.
    let mut rng = Rng::new(31);
    let (mut outside, mut inside) = (0, 0);
    for _ in 0..500 {
        let f = quad(
            Vec2::new(rng.next_f32() * 4.0, rng.next_f32() * 4.0),
            rng.next_f32() * 6.3,
            0.2 + 8.0 * rng.next_f32(),
            0.02 + 2.0 * rng.next_f32(),
            rng.next_f32() * 1.5,
        );
        let e = f.edges();
        for y in -6..10 {
            for x in -6..10 {
                let positions = (0..64).map(|bit| {
                    let p = mask_position(bit) + Vec2::new(x as f32, y as f32);
                    f.contains(p)
                });
                match e.side(x, y) {
                    PixelSide::Outside => {
                        outside += 1;
                        assert!(!positions.into_iter().any(|p| p), "{f:?} ({x}, {y})");
                    }
                    PixelSide::Inside => {
                        inside += 1;
                        assert!(positions.into_iter().all(|p| p), "{f:?} ({x}, {y})");
                    }
                    PixelSide::Boundary(_) => {}
                }
            }
        }
    }
    assert!(
        outside > 1000 && inside > 1000,
        "{outside} outside, {inside} inside"
    );
}

#[test]
fn table_masks_hold_as_many_positions_as_exact_ones_on_average() {
    // Rounding an edge to the table's direction and distance moves positions
    // across it both ways: per edge crossing a pixel, the mean of (table −
    // exact) positions on its inside is 0 within 4 standard errors of the
    // measured spread, for the edges that read the table as it is and for
    // those that read it flipped (apart, since a bias of one would cancel
    // the other's).
    let mut rng = Rng::new(77);
    let mut diffs = [Vec::new(), Vec::new()];
    for _ in 0..3000 {
        let f = quad(
            Vec2::new(rng.next_f32(), rng.next_f32()),
            rng.next_f32() * 6.3,
            0.2 + 4.0 * rng.next_f32(),
            0.05 + rng.next_f32(),
            0.2 + rng.next_f32(),
        );
        let e = f.edges();
        let dist = e.distances(0, 0);
        let (offset, reach) = (e.lanes.offset.to_array(), e.lanes.reach.to_array());
        for k in 0..4 {
            if offset[k].is_infinite() || dist[k].abs() >= reach[k] {
                continue;
            }
            let inside = |bit: u32| e.normal(k).dot(mask_position(bit)) + offset[k] >= 0.0;
            let exact = (0..64).filter(|&bit| inside(bit)).count() as f64;
            let table = e.mask_at(&dist, 1 << k).count_ones() as f64;
            diffs[(e.mask_flip[k] < 0.0) as usize].push(table - exact);
        }
    }
    for d in &diffs {
        let n = d.len() as f64;
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(n > 1000.0 && sd > 0.0, "{n} edges, spread {sd}");
        assert!(
            mean.abs() <= 4.0 * sd / n.sqrt(),
            "mean {mean}, sd {sd}, n {n}"
        );
    }
}

#[test]
fn vector_edges_are_the_scalar_ones() {
    // Same bits lane by lane: random quads of every direction and taper, each
    // end open or not, and ends of zero width.
    let mut rng = Rng::new(21);
    let bits = |v: Vec4| v.to_array().map(f32::to_bits);
    for n in 0..20_000 {
        let p0 = Vec2::new(rng.next_f32(), rng.next_f32()) * 40.0 - 20.0;
        let p1 = Vec2::new(rng.next_f32(), rng.next_f32()) * 40.0 - 20.0;
        let w = |r: f32| if r < 0.1 { 0.0 } else { 3.0 * r };
        let (w0, w1) = (w(rng.next_f32()), w(rng.next_f32()));
        let Some(f) = Footprint::segment(p0, w0, p1, w1) else {
            continue;
        };
        let open = [n % 2 == 1, n % 4 >= 2];
        let (got, want) = (f.edges_open(open), f.edges_open_scalar(open));
        assert_eq!(bits(got.lanes.nx), bits(want.lanes.nx), "{f:?} {open:?}");
        assert_eq!(bits(got.lanes.ny), bits(want.lanes.ny), "{f:?} {open:?}");
        assert_eq!(bits(got.lanes.offset), bits(want.lanes.offset), "{f:?}");
        assert_eq!(bits(got.lanes.reach), bits(want.lanes.reach), "{f:?}");
        assert_eq!(got.mask_row, want.mask_row, "{f:?} {open:?}");
        assert_eq!(
            got.mask_flip.map(f32::to_bits),
            want.mask_flip.map(f32::to_bits)
        );
        assert_eq!(got.mask_invert, want.mask_invert, "{f:?} {open:?}");
        for k in 0..4 {
            let (g, h) = (got.half_plane[k], want.half_plane[k]);
            let fields = |p: HalfPlane| [p.h, p.b, p.inv_a, p.inv_2ab].map(f32::to_bits);
            assert_eq!(fields(g), fields(h), "{f:?} edge {k}");
        }
    }
}

#[test]
fn degenerate_segments_have_no_footprint() {
    let p = Vec2::new(1.0, 1.0);
    assert!(Footprint::segment(p, 0.5, p, 0.5).is_none());
    assert!(Footprint::segment(p, 0.0, p + Vec2::X, 0.0).is_none());
    assert!(Footprint::segment(p, f32::NAN, p + Vec2::X, 0.5).is_none());
    assert!(Footprint::segment(Vec2::splat(f32::INFINITY), 0.5, p, 0.5).is_none());
}
