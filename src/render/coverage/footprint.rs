//! A strand segment's footprint on the image: the tapered quad between its two
//! projected end points, each end as wide as the strand's projected diameter there.
//! Exact coverage of a pixel by it (polygon clipping), and the A-buffer mask of the
//! sub-pixel positions it covers.

use glam::Vec2;

/// A convex quad in pixel coordinates (x right, y down), vertices in the order that
/// gives a positive shoelace area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub v: [Vec2; 4],
}

/// Sub-pixel positions of a coverage mask: 8 rows of 8, row r at y = (r + ½)/8 and
/// shifted in x by its own eighth of a column (`ROW_SHIFT`), so the 64 positions have
/// 64 distinct x and 8 distinct y (n-rooks in x).
pub const MASK_ROWS: usize = 8;
const ROW_SHIFT: [f32; MASK_ROWS] = [
    0.0625, 0.5625, 0.3125, 0.8125, 0.1875, 0.6875, 0.4375, 0.9375,
];

/// The pixel-local position of mask bit `8·row + column`.
pub fn mask_position(bit: u32) -> Vec2 {
    let (row, column) = ((bit / 8) as usize, bit % 8);
    Vec2::new(
        (column as f32 + ROW_SHIFT[row]) / 8.0,
        (row as f32 + 0.5) / 8.0,
    )
}

impl Footprint {
    /// The quad of a segment from `p0` (half width `w0`) to `p1` (half width `w1`),
    /// all in pixels. None when it has no area or is not finite.
    pub fn segment(p0: Vec2, w0: f32, p1: Vec2, w1: f32) -> Option<Self> {
        if !(p0.is_finite() && p1.is_finite() && w0.is_finite() && w1.is_finite()) {
            return None;
        }
        let axis = p1 - p0;
        let n = Vec2::new(-axis.y, axis.x).try_normalize()?;
        let (w0, w1) = (w0.max(0.0), w1.max(0.0));
        let v = [p0 - n * w0, p1 - n * w1, p1 + n * w1, p0 + n * w0];
        let quad = Self { v };
        let area = quad.signed_area();
        if area == 0.0 || !area.is_finite() {
            return None;
        }
        Some(if area < 0.0 {
            Self {
                v: [v[0], v[3], v[2], v[1]],
            }
        } else {
            quad
        })
    }

    fn signed_area(&self) -> f32 {
        shoelace(&self.v)
    }

    /// (min, max) corners of the bounding box.
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = self.v[0];
        let mut hi = self.v[0];
        for p in &self.v[1..] {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        (lo, hi)
    }

    pub fn contains(&self, p: Vec2) -> bool {
        (0..4).all(|k| {
            let (a, b) = (self.v[k], self.v[(k + 1) % 4]);
            (b - a).perp_dot(p - a) >= 0.0
        })
    }

    /// Area of the quad inside pixel (x, y) (the unit square at that corner), exact
    /// up to rounding: the quad clipped to the square, by the shoelace formula. The
    /// raster uses `Edges::area_in_pixel`; this is the reference it is tested against.
    #[cfg(test)]
    pub fn area_in_pixel(&self, x: i32, y: i32) -> f32 {
        let origin = Vec2::new(x as f32, y as f32);
        let mut poly = [Vec2::ZERO; 8];
        let mut n = 4;
        for (k, p) in self.v.iter().enumerate() {
            poly[k] = *p - origin;
        }
        // Sutherland–Hodgman against x ≥ 0, x ≤ 1, y ≥ 0, y ≤ 1; a convex quad cut
        // by four lines keeps at most 8 vertices.
        for (axis, keep_below, bound) in [
            (0, false, 0.0),
            (0, true, 1.0),
            (1, false, 0.0),
            (1, true, 1.0),
        ] {
            let mut out = [Vec2::ZERO; 8];
            let mut m = 0;
            let inside = |p: Vec2| {
                let c = if axis == 0 { p.x } else { p.y };
                if keep_below {
                    c <= bound
                } else {
                    c >= bound
                }
            };
            for k in 0..n {
                let (a, b) = (poly[k], poly[(k + 1) % n]);
                let (ia, ib) = (inside(a), inside(b));
                if ia && m < 8 {
                    out[m] = a;
                    m += 1;
                }
                if ia != ib && m < 8 {
                    let (ca, cb) = if axis == 0 { (a.x, b.x) } else { (a.y, b.y) };
                    let f = (bound - ca) / (cb - ca);
                    out[m] = a + (b - a) * f;
                    m += 1;
                }
            }
            poly = out;
            n = m;
            if n < 3 {
                return 0.0;
            }
        }
        shoelace(&poly[..n]).clamp(0.0, 1.0)
    }

    /// The mask of `mask_position`s of pixel (x, y) inside the quad.
    pub fn mask_in_pixel(&self, x: i32, y: i32) -> u64 {
        self.edges().mask_in_pixel(x, y)
    }

    /// The quad's edges as line equations, for the per-pixel tests of a raster.
    pub fn edges(&self) -> Edges {
        let mut e = Edges {
            normal: [Vec2::ZERO; 4],
            offset: [0.0; 4],
            reach: [0.0; 4],
            run: [(0.0, 0.0, 0.0); 4],
            long: [0, 2],
            apex: None,
        };
        for k in 0..4 {
            let (a, b) = (self.v[k], self.v[(k + 1) % 4]);
            let d = b - a;
            // Inside: d.perp_dot(p − a) ≥ 0, i.e. n·p + c ≥ 0 with n = (−d.y, d.x).
            let len = d.length();
            if len > 0.0 {
                let n = Vec2::new(-d.y, d.x) / len;
                e.normal[k] = n;
                e.offset[k] = -n.dot(a);
                e.reach[k] = 0.5 * (n.x.abs() + n.y.abs());
            } else {
                // A pointed end (zero width): this edge excludes nothing.
                e.offset[k] = f32::INFINITY;
            }
            e.run[k] = if d.y != 0.0 {
                // Boundary x at height y: x = (d.x·y + k)/d.y with k = d.y·a.x − d.x·a.y.
                let inv = 1.0 / d.y;
                (d.x * inv, (d.y * a.x - d.x * a.y) * inv, -d.y)
            } else {
                // Horizontal (or none): inside is y on one side, per d.x's sign.
                (a.y, d.x, 0.0)
            };
        }
        // The two long sides are the edges joining the ends (`segment` builds the
        // quad end, side, end, side, possibly reversed); where they meet, beyond the
        // narrow end, is the apex of the wedge they bound.
        let side = |k: usize| (self.v[(k + 1) % 4] - self.v[k]).length();
        e.long = if side(0) + side(2) >= side(1) + side(3) {
            [0, 2]
        } else {
            [1, 3]
        };
        let [i, j] = e.long;
        let (a, b) = (self.v[i], self.v[(i + 1) % 4]);
        let (c, d) = (self.v[j], self.v[(j + 1) % 4]);
        let (r, q) = (b - a, d - c);
        let denom = r.perp_dot(q);
        if denom.abs() > 1e-12 * r.length() * q.length() {
            let t = (c - a).perp_dot(q) / denom;
            let apex = a + r * t;
            // Towards the quad from the apex: to the midpoint of the sides.
            let towards = (0.25 * (a + b + c + d) - apex).try_normalize();
            e.apex = towards.map(|dir| (apex, dir));
        }
        e
    }
}

/// A quad's four edges: unit normals and offsets (signed distance n·p + c, inside
/// ≥ 0), and per edge how its boundary crosses a row (`mask_in_pixel`).
#[derive(Clone, Copy, Debug)]
pub struct Edges {
    normal: [Vec2; 4],
    offset: [f32; 4],
    /// Half the pixel's extent along each normal: an edge crosses a pixel whose
    /// centre lies within this distance of it.
    reach: [f32; 4],
    /// (dx/dy, x at y = 0, −dy) of the boundary x(y); for a horizontal edge
    /// (y of the edge, dx, 0).
    run: [(f32, f32, f32); 4],
    /// The two long sides, and where their lines meet with the direction from there
    /// towards the quad (None when they are parallel).
    long: [usize; 2],
    apex: Option<(Vec2, Vec2)>,
}

/// Where a pixel lies against a footprint; for a boundary pixel, which edges
/// cross it (bit k for edge k): the others hold the whole pixel on their inside.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelSide {
    Outside,
    Inside,
    Boundary(u8),
}

impl Edges {
    /// Whether pixel (x, y) is wholly outside, wholly inside, or crossed by an edge
    /// (conservative: a pixel crossed only by an edge's extension counts as crossed).
    /// The raster computes `distances` once for this and the area (`side_at`); the
    /// tests ask per pixel.
    #[cfg(test)]
    pub fn side(&self, x: i32, y: i32) -> PixelSide {
        self.side_at(&self.distances(x, y))
    }

    /// Each edge's signed distance from the centre of pixel (x, y), inside ≥ 0:
    /// what `side_at` and `area_at` read, computed once for both.
    #[inline]
    pub fn distances(&self, x: i32, y: i32) -> [f32; 4] {
        let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
        std::array::from_fn(|k| self.normal[k].dot(c) + self.offset[k])
    }

    /// `side` from the pixel's `distances`.
    #[inline]
    pub fn side_at(&self, dist: &[f32; 4]) -> PixelSide {
        let mut crossing = 0u8;
        for (k, (&d, &reach)) in dist.iter().zip(&self.reach).enumerate() {
            if d <= -reach {
                return PixelSide::Outside;
            }
            crossing |= ((d < reach) as u8) << k;
        }
        if crossing == 0 {
            PixelSide::Inside
        } else {
            PixelSide::Boundary(crossing)
        }
    }

    /// Area of the footprint inside pixel (x, y), as `Footprint::area_in_pixel`
    /// gives it, but in closed form where only one edge crosses the pixel, or only
    /// the two long sides (the strip between them then covers A₁ + A₂ − 1 exactly,
    /// when the pixel lies wholly on the quad's side of the sides' apex); elsewhere
    /// the pixel clipped by the edges that cross it (`square_inside`). The raster
    /// composes the same steps with the distances it already has; the tests ask
    /// per pixel.
    #[cfg(test)]
    pub fn area_in_pixel(&self, x: i32, y: i32) -> f32 {
        let dist = self.distances(x, y);
        match self.side_at(&dist) {
            PixelSide::Outside => 0.0,
            PixelSide::Inside => 1.0,
            PixelSide::Boundary(crossing) => self.area_at(x, y, &dist, crossing),
        }
    }

    /// `area_in_pixel` of a boundary pixel, from its `distances` and the edges
    /// that cross it (`side_at`).
    #[inline]
    pub fn area_at(&self, x: i32, y: i32, dist: &[f32; 4], crossing: u8) -> f32 {
        let mut edges = [0usize; 4];
        let mut m = 0;
        for k in 0..4 {
            if crossing & (1 << k) != 0 {
                edges[m] = k;
                m += 1;
            }
        }
        match m {
            1 => {
                let k = edges[0];
                half_plane_area(self.normal[k], dist[k])
            }
            2 if [edges[0], edges[1]] == self.long
                && self.apex_clear(Vec2::new(x as f32 + 0.5, y as f32 + 0.5)) =>
            {
                let [i, j] = self.long;
                let a = half_plane_area(self.normal[i], dist[i]);
                let b = half_plane_area(self.normal[j], dist[j]);
                (a + b - 1.0).max(0.0)
            }
            _ => square_inside(self, &edges[..m], dist),
        }
    }

    /// Whether the pixel centred at `c` lies wholly on the quad's side of the line
    /// through the apex across the long sides' bisector: the region outside both
    /// sides (the wedge opposite the quad) then misses it.
    fn apex_clear(&self, c: Vec2) -> bool {
        match self.apex {
            None => true,
            Some((apex, towards)) => {
                let reach = 0.5 * (towards.x.abs() + towards.y.abs());
                (c - apex).dot(towards) > reach
            }
        }
    }

    /// The mask of `mask_position`s of pixel (x, y) inside the quad: per row, each
    /// edge allows a contiguous run of columns, and the row keeps their overlap.
    /// All eight rows of an edge are computed together in floats (the loops
    /// vectorise), rounding by the 1.5·2²³ trick rather than a libm call.
    pub fn mask_in_pixel(&self, x: i32, y: i32) -> u64 {
        self.mask_in_pixel_crossed(x, y, 0b1111)
    }

    /// As `mask_in_pixel`, testing only the edges of `crossing` (bit k for edge k;
    /// `side` gives them): an edge that holds the whole pixel on its inside
    /// excludes none of its positions, so leaving it out changes no bit.
    #[inline]
    pub fn mask_in_pixel_crossed(&self, x: i32, y: i32, crossing: u8) -> u64 {
        const ROUND: f32 = 12_582_912.0;
        let (fx, fy) = (x as f32, y as f32);
        let mut lo = [0.0f32; MASK_ROWS];
        let mut hi = [7.0f32; MASK_ROWS];
        for (k, &(dxdy, x0, minus_dy)) in self.run.iter().enumerate() {
            if crossing & (1 << k) == 0 {
                continue;
            }
            if minus_dy == 0.0 {
                // Horizontal: (edge y, dx) — a row is inside when dx·(py − y) ≥ 0.
                for (r, h) in hi.iter_mut().enumerate() {
                    let py = fy + (r as f32 + 0.5) / 8.0;
                    if x0 * (py - dxdy) < 0.0 {
                        *h = -1.0;
                    }
                }
                continue;
            }
            // Boundary column of row r: i* = 8·(x(py_r) − x) − shift_r.
            let base = 8.0 * (dxdy * (fy + 0.0625) + x0 - fx);
            let mut at = [0.0f32; MASK_ROWS];
            for r in 0..MASK_ROWS {
                at[r] = (base + dxdy * r as f32 - ROW_SHIFT[r]).clamp(-2.0, 10.0);
            }
            if minus_dy > 0.0 {
                for r in 0..MASK_ROWS {
                    let near = (at[r] + ROUND) - ROUND;
                    let ceil = if near < at[r] { near + 1.0 } else { near };
                    lo[r] = lo[r].max(ceil);
                }
            } else {
                for r in 0..MASK_ROWS {
                    let near = (at[r] + ROUND) - ROUND;
                    let floor = if near > at[r] { near - 1.0 } else { near };
                    hi[r] = hi[r].min(floor);
                }
            }
        }
        // Row r keeps columns lo..=hi: the bits below hi + 1 and from lo up, with
        // no branch (an empty row, lo > hi, keeps none).
        // Whole numbers in [0, 8] by now, read off the bits of their sum with
        // ROUND (its mantissa then holds them exactly), not by a saturating
        // conversion, which compiles to a compare-and-select chain per row.
        const ROUND_BITS: u32 = 0x4B40_0000;
        let mut rows = [0u8; MASK_ROWS];
        for r in 0..MASK_ROWS {
            let from = (lo[r].min(8.0) + ROUND).to_bits().wrapping_sub(ROUND_BITS);
            let below = ((hi[r] + 1.0).max(0.0) + ROUND)
                .to_bits()
                .wrapping_sub(ROUND_BITS);
            rows[r] = ((0xFFu32 >> (8 - below)) & (0xFFu32 << from)) as u8;
        }
        u64::from_le_bytes(rows)
    }
}

/// Area of the pixel inside the half-planes of the edges that cross it (`dist`:
/// each edge's signed distance from the pixel centre): the pixel's square clipped
/// by those lines alone, since every other edge holds the whole pixel inside. The
/// square has 4 corners and each cut adds at most one, where clipping the quad by
/// the pixel's four sides starts from the quad and may reach 8.
fn square_inside(edges: &Edges, crossing: &[usize], dist: &[f32; 4]) -> f32 {
    let mut poly = [Vec2::ZERO; 8];
    poly[..4].copy_from_slice(&[
        Vec2::new(-0.5, -0.5),
        Vec2::new(0.5, -0.5),
        Vec2::new(0.5, 0.5),
        Vec2::new(-0.5, 0.5),
    ]);
    let mut n = 4;
    for &k in crossing {
        let (normal, d) = (edges.normal[k], dist[k]);
        let mut out = [Vec2::ZERO; 8];
        let mut m = 0;
        let mut da = d + normal.dot(poly[n - 1]);
        let mut a = poly[n - 1];
        for &b in &poly[..n] {
            let db = d + normal.dot(b);
            if (da >= 0.0) != (db >= 0.0) && m < 8 {
                out[m] = a + (b - a) * (da / (da - db));
                m += 1;
            }
            if db >= 0.0 && m < 8 {
                out[m] = b;
                m += 1;
            }
            (a, da) = (b, db);
        }
        if m < 3 {
            return 0.0;
        }
        (poly, n) = (out, m);
    }
    shoelace(&poly[..n]).clamp(0.0, 1.0)
}

/// Area of the unit pixel on the inside (n·p + c ≥ 0) of a line whose signed
/// distance from the pixel centre is `d`, for unit `n`: one minus the distribution
/// of n·(p − centre) over the square, which is trapezoidal in its argument.
#[inline]
fn half_plane_area(n: Vec2, d: f32) -> f32 {
    let (mut a, mut b) = (n.x.abs(), n.y.abs());
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    let h = 0.5 * (a + b);
    // Outside is u < −d, u = n·(p − centre) ∈ [−h, h].
    let x = -d;
    let below = if x <= -h {
        0.0
    } else if x >= h {
        1.0
    } else if b < 1e-6 {
        (x + h) / a
    } else if x < b - h {
        (x + h) * (x + h) / (2.0 * a * b)
    } else if x <= h - b {
        0.5 * b / a + (x + h - b) / a
    } else {
        1.0 - (h - x) * (h - x) / (2.0 * a * b)
    };
    (1.0 - below).clamp(0.0, 1.0)
}

fn shoelace(p: &[Vec2]) -> f32 {
    let mut twice = 0.0;
    for k in 0..p.len() {
        twice += p[k].perp_dot(p[(k + 1) % p.len()]);
    }
    0.5 * twice
}

#[cfg(test)]
mod tests {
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
    fn mask_bits_are_exactly_the_positions_inside() {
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
                // Positions within rounding of an edge may go either way.
                let near_edge = (0..4).any(|k| {
                    let (a, b) = (f.v[k], f.v[(k + 1) % 4]);
                    ((b - a).perp_dot(p - a) / (b - a).length()).abs() < 1e-4
                });
                if !near_edge {
                    assert_eq!(mask >> bit & 1 == 1, f.contains(p), "bit {bit} of {f:?}");
                }
            }
        }
    }

    #[test]
    fn masks_from_the_crossing_edges_alone_are_the_full_masks() {
        let mut rng = Rng::new(31);
        let mut partial = 0;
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
                    match e.side(x, y) {
                        PixelSide::Outside => assert_eq!(e.mask_in_pixel(x, y), 0),
                        PixelSide::Inside => assert_eq!(e.mask_in_pixel(x, y), u64::MAX),
                        PixelSide::Boundary(crossing) => {
                            partial += (crossing != 0b1111) as u32;
                            assert_eq!(
                                e.mask_in_pixel_crossed(x, y, crossing),
                                e.mask_in_pixel(x, y),
                                "{f:?} pixel ({x}, {y}), edges {crossing:04b}"
                            );
                        }
                    }
                }
            }
        }
        assert!(partial > 1000, "edges were left out ({partial} pixels)");
    }

    #[test]
    fn degenerate_segments_have_no_footprint() {
        let p = Vec2::new(1.0, 1.0);
        assert!(Footprint::segment(p, 0.5, p, 0.5).is_none());
        assert!(Footprint::segment(p, 0.0, p + Vec2::X, 0.0).is_none());
        assert!(Footprint::segment(p, f32::NAN, p + Vec2::X, 0.5).is_none());
        assert!(Footprint::segment(Vec2::splat(f32::INFINITY), 0.5, p, 0.5).is_none());
    }
}
