//! A strand segment's footprint on the image: the tapered quad between its two
//! projected end points, each end as wide as the strand's projected diameter there.
//! Exact coverage of a pixel by it (polygon clipping), and the A-buffer mask of the
//! sub-pixel positions it covers, each crossing edge's read from a table of
//! directions and distances (to within `MASK_RESOLUTION` of the edge, unbiased).

mod area;
mod mask;
#[cfg(test)]
mod tests;

#[cfg(test)]
use area::shoelace;
use area::{square_inside, HalfPlane};
#[cfg(test)]
use mask::mask_direction;
pub use mask::{mask_position, MASK_RESOLUTION, MASK_ROWS};
use mask::{mask_table, MASK_ANGLES, MASK_DISTANCES, MASK_REACH};

use glam::{BVec4A, Vec2, Vec4};

/// A convex quad in pixel coordinates (x right, y down), vertices in the order that
/// gives a positive shoelace area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub v: [Vec2; 4],
}

impl Footprint {
    /// The quad of a segment from `p0` (half width `w0`) to `p1` (half width `w1`),
    /// all in pixels. None when it has no area or is not finite.
    #[inline]
    pub fn segment(p0: Vec2, w0: f32, p1: Vec2, w1: f32) -> Option<Self> {
        if !(p0.is_finite() && p1.is_finite() && w0.is_finite() && w1.is_finite()) {
            return None;
        }
        let axis = p1 - p0;
        let len = axis.length();
        let n = Vec2::new(-axis.y, axis.x) * (1.0 / len);
        if !n.is_finite() {
            return None;
        }
        let (w0, w1) = (w0.max(0.0), w1.max(0.0));
        let v = [p0 - n * w0, p1 - n * w1, p1 + n * w1, p0 + n * w0];
        // With n the axis turned a quarter turn, this winding is positive and the
        // area is |axis|·(w0 + w1) (half the cross product of the diagonals), so
        // no shoelace sum is needed to tell.
        let area = len * (w0 + w1);
        if area == 0.0 || !area.is_finite() {
            return None;
        }
        Some(Self { v })
    }

    #[cfg(test)]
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
        self.edges_open([false; 2])
    }

    /// The quad's edges, with the ends marked in `open` (at the first point, at
    /// the second) dropped: they then exclude nothing. A strand's segments that
    /// meet at a gentle joint are one ribbon there, each extended past the joint,
    /// and the pixels near it are split between them by who owns their centres.
    pub fn edges_open(&self, open: [bool; 2]) -> Edges {
        // The four edges a lane each: one square root and three divisions for
        // all of them, not four and twenty edge by edge. Each lane does the scalar
        // arithmetic of `edges_open_scalar` in its order, so the results are the
        // same bits (`vector_edges_are_the_scalar_ones`).
        let v = self.v;
        let ax = Vec4::new(v[0].x, v[1].x, v[2].x, v[3].x);
        let ay = Vec4::new(v[0].y, v[1].y, v[2].y, v[3].y);
        let (dx, dy) = (
            Vec4::new(v[1].x, v[2].x, v[3].x, v[0].x) - ax,
            Vec4::new(v[1].y, v[2].y, v[3].y, v[0].y) - ay,
        );
        // Inside: d.perp_dot(p − a) ≥ 0, i.e. n·p + c ≥ 0 with n = (−d.y, d.x).
        let len = (dx * dx + dy * dy).sqrt();
        let inv_len = Vec4::ONE / len;
        let (nx, ny) = (-dy * inv_len, dx * inv_len);
        let (abs_x, abs_y) = (nx.abs(), ny.abs());
        // An open end, or a pointed one (zero width), excludes nothing.
        let mut closed = [true; 4];
        for end in 0..2 {
            closed[Self::ENDS[end]] = !open[end];
        }
        let valid = len.cmpgt(Vec4::ZERO) & BVec4A::from_array(closed);
        let offset = Vec4::select(valid, -(nx * ax + ny * ay), Vec4::INFINITY);
        let reach = Vec4::select(valid, 0.5 * (abs_x + abs_y), Vec4::ZERO);
        let (nx, ny) = (
            Vec4::select(valid, nx, Vec4::ZERO),
            Vec4::select(valid, ny, Vec4::ZERO),
        );
        // `mask_direction`, lane by lane.
        let flip = ny.cmplt(Vec4::ZERO) | (ny.cmpeq(Vec4::ZERO) & nx.cmplt(Vec4::ZERO));
        let (fx, fy) = (Vec4::select(flip, -nx, nx), Vec4::select(flip, -ny, ny));
        let t = fx / (fx.abs() + fy);
        // Truncated as `as usize` would (the angle is ≥ 0 where valid; invalid
        // lanes read row 0 whatever they hold).
        let angle = ((Vec4::ONE - t) * 0.5 * MASK_ANGLES as f32)
            .floor()
            .to_array();
        let mask_flip = Vec4::select(
            valid,
            Vec4::select(flip, Vec4::NEG_ONE, Vec4::ONE),
            Vec4::ZERO,
        );
        // `HalfPlane::new`, lane by lane.
        let (a, b) = (abs_x.max(abs_y), abs_x.min(abs_y));
        let inv_a = Vec4::ONE / a;
        let inv_2ab = Vec4::select(b.cmplt(Vec4::splat(1e-6)), Vec4::ZERO, 0.5 * inv_a / b);
        let h = 0.5 * (a + b);
        let valid = valid.bitmask();
        let (h, b, inv_a, inv_2ab) = (
            h.to_array(),
            b.to_array(),
            inv_a.to_array(),
            inv_2ab.to_array(),
        );
        Edges {
            mask_row: std::array::from_fn(|k| {
                let a = (round_small(angle[k]) as u32).min(MASK_ANGLES as u32 - 1);
                (valid >> k & 1) * a * MASK_DISTANCES as u32
            }),
            mask_flip: mask_flip.to_array(),
            mask_invert: {
                let flipped = mask_flip.cmplt(Vec4::ZERO).bitmask();
                std::array::from_fn(|k| 0u64.wrapping_sub((flipped >> k & 1) as u64))
            },
            half_plane: std::array::from_fn(|k| {
                if valid >> k & 1 == 0 {
                    return HalfPlane::default();
                }
                HalfPlane {
                    h: h[k],
                    b: b[k],
                    inv_a: inv_a[k],
                    inv_2ab: inv_2ab[k],
                }
            }),
            table: mask_table(),
            apex: self.apex(),
            lanes: Lanes {
                nx,
                ny,
                offset,
                reach,
            },
        }
    }

    /// Where the long sides meet, beyond the narrow end (the apex of the wedge
    /// they bound), with a direction from there towards the quad, not unit:
    /// `apex_clear` reads it in a way its length does not change. None when the
    /// sides are parallel.
    fn apex(&self) -> Option<(Vec2, Vec2)> {
        let [i, j] = Self::LONG;
        let (a, b) = (self.v[i], self.v[(i + 1) % 4]);
        let (c, d) = (self.v[j], self.v[(j + 1) % 4]);
        let (r, q) = (b - a, d - c);
        let denom = r.perp_dot(q);
        // |denom| > 1e-12·|r|·|q|, squared.
        if denom * denom <= 1e-24 * (r.length_squared() * q.length_squared()) {
            return None;
        }
        let t = (c - a).perp_dot(q) / denom;
        let apex = a + r * t;
        // Towards the quad from the apex: to the midpoint of the sides.
        let towards = 0.25 * (a + b + c + d) - apex;
        (towards.is_finite() && towards != Vec2::ZERO).then_some((apex, towards))
    }

    /// `edges_open` edge by edge: the reference the lanes are tested against.
    #[cfg(test)]
    fn edges_open_scalar(&self, open: [bool; 2]) -> Edges {
        let mut e = Edges {
            mask_row: [0; 4],
            mask_flip: [0.0; 4],
            mask_invert: [0; 4],
            half_plane: [HalfPlane::default(); 4],
            table: mask_table(),
            apex: None,
            lanes: Lanes::default(),
        };
        let (mut normal, mut offset, mut reach) = ([Vec2::ZERO; 4], [0.0; 4], [0.0; 4]);
        for k in 0..4 {
            if (0..2).any(|end| open[end] && Self::ENDS[end] == k) {
                offset[k] = f32::INFINITY;
                continue;
            }
            let (a, b) = (self.v[k], self.v[(k + 1) % 4]);
            let d = b - a;
            let len = d.length();
            if len > 0.0 {
                let n = Vec2::new(-d.y, d.x) * (1.0 / len);
                normal[k] = n;
                offset[k] = -n.dot(a);
                reach[k] = 0.5 * (n.x.abs() + n.y.abs());
                let (row, flip) = mask_direction(n);
                e.mask_row[k] = row;
                e.mask_flip[k] = if flip { -1.0 } else { 1.0 };
                e.mask_invert[k] = if flip { u64::MAX } else { 0 };
                e.half_plane[k] = HalfPlane::new(n);
            } else {
                offset[k] = f32::INFINITY;
            }
        }
        e.apex = self.apex();
        e.lanes = Lanes {
            nx: Vec4::from_array(normal.map(|n| n.x)),
            ny: Vec4::from_array(normal.map(|n| n.y)),
            offset: Vec4::from_array(offset),
            reach: Vec4::from_array(reach),
        };
        e
    }
}

/// One of a footprint's two long sides as a line x(y) = a.x + (y − a.y)·dxdy,
/// bounding the columns a row may touch from below (`lower`: inside is x ≥ x(y))
/// or above (`Piece::row_spans_scalar` reads them).
#[cfg(test)]
#[derive(Clone, Copy, Debug)]
pub struct Side {
    pub a: Vec2,
    pub dxdy: f32,
    pub lower: bool,
    /// From x at a row's top to the bound it sets over the row: x at the top or
    /// at the bottom, whichever lets more in, with a margin for rounding.
    pub widen: f32,
}

impl Footprint {
    /// The edges across the ends, at the first point and at the second, as
    /// `segment` winds the quad (first end, side, second end, side).
    const ENDS: [usize; 2] = [3, 1];
    /// The two long sides: the edges joining the ends.
    const LONG: [usize; 2] = [0, 2];

    /// The long sides as row bounds, None for a side too near horizontal to
    /// bound a row's columns usefully (`Piece::row_spans_scalar` reads them).
    #[cfg(test)]
    pub fn sides(&self) -> [Option<Side>; 2] {
        Self::LONG.map(|k| {
            let (a, b) = (self.v[k], self.v[(k + 1) % 4]);
            let dxdy = (b.x - a.x) / (b.y - a.y);
            // Inside is d.perp_dot(p − a) ≥ 0 for d = b − a: x ≥ x(y) when d.y < 0.
            let lower = b.y < a.y;
            let widen = if lower {
                dxdy.min(0.0) - 1e-3
            } else {
                dxdy.max(0.0) + 1e-3
            };
            (dxdy.abs() < 1e3).then_some(Side {
                a,
                dxdy,
                lower,
                widen,
            })
        })
    }
}

/// A quad's four edges: unit normals and offsets (signed distance n·p + c, inside
/// ≥ 0), and where each reads the mask table (`mask_at`).
#[derive(Clone, Copy, Debug)]
pub struct Edges {
    /// Each edge's row of the mask table, and −1 where it reads it flipped (else 1).
    mask_row: [u32; 4],
    mask_flip: [f32; 4],
    /// All set where `mask_flip` is −1: what a flipped edge's table mask is
    /// XORed with, where a choice between it and its complement cost a branch
    /// or a select on every edge crossing every candidate pixel.
    mask_invert: [u64; 4],
    /// Each edge's `HalfPlane`, for the area it leaves of a pixel it crosses.
    half_plane: [HalfPlane; 4],
    table: &'static [u64],
    /// Where the long sides' lines (`Footprint::LONG`) meet, with a direction
    /// from there towards the quad, not unit (None when they are parallel).
    apex: Option<(Vec2, Vec2)>,
    /// The unit normals (`normal`), offsets (signed distance n·p + c, inside ≥ 0) and
    /// reaches (half the pixel's extent along the normal: an edge crosses a pixel
    /// whose centre lies within this of it), an edge per lane, so that a pixel's
    /// four distances and its side of each edge take one vector operation.
    lanes: Lanes,
}

#[derive(Clone, Copy, Debug, Default)]
struct Lanes {
    nx: Vec4,
    ny: Vec4,
    offset: Vec4,
    reach: Vec4,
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
    /// Edge k's unit normal (zero where it excludes nothing).
    #[inline]
    fn normal(&self, k: usize) -> Vec2 {
        Vec2::new(self.lanes.nx[k], self.lanes.ny[k])
    }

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
        let l = &self.lanes;
        let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
        (l.nx * cx + l.ny * cy + l.offset).to_array()
    }

    /// `side` from the pixel's `distances`.
    #[inline]
    pub fn side_at(&self, dist: &[f32; 4]) -> PixelSide {
        let (d, reach) = (Vec4::from_array(*dist), self.lanes.reach);
        if d.cmple(-reach).any() {
            return PixelSide::Outside;
        }
        let crossing = d.cmplt(reach).bitmask() as u8;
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
        let [i, j] = Footprint::LONG;
        if crossing.count_ones() == 1 {
            let k = crossing.trailing_zeros() as usize;
            return self.half_plane[k].area(dist[k]);
        }
        if crossing == (1 << i | 1 << j)
            && self.apex_clear(Vec2::new(x as f32 + 0.5, y as f32 + 0.5))
        {
            let a = self.half_plane[i].area(dist[i]);
            let b = self.half_plane[j].area(dist[j]);
            return (a + b - 1.0).max(0.0);
        }
        let mut edges = [0usize; 4];
        let mut m = 0;
        for (k, slot) in (0..4).filter(|k| crossing & (1 << k) != 0).zip(&mut edges) {
            *slot = k;
            m += 1;
        }
        square_inside(self, &edges[..m], dist)
    }

    /// Whether the pixel centred at `c` lies wholly on the quad's side of the line
    /// through the apex across the long sides' bisector: the region outside both
    /// sides (the wedge opposite the quad) then misses it.
    fn apex_clear(&self, c: Vec2) -> bool {
        match self.apex {
            None => true,
            // Half the pixel's extent along `towards`, in its units: the test
            // reads the same for any length of it.
            Some((apex, towards)) => {
                let reach = 0.5 * (towards.x.abs() + towards.y.abs());
                (c - apex).dot(towards) > reach
            }
        }
    }

    /// The mask of `mask_position`s of pixel (x, y) inside the quad, up to
    /// `MASK_RESOLUTION` (`mask_at`).
    pub fn mask_in_pixel(&self, x: i32, y: i32) -> u64 {
        let dist = self.distances(x, y);
        match self.side_at(&dist) {
            PixelSide::Outside => 0,
            PixelSide::Inside => u64::MAX,
            PixelSide::Boundary(crossing) => self.mask_at(&dist, crossing),
        }
    }

    /// The mask of a boundary pixel from its `distances` and the edges that cross
    /// it (`side_at`): each crossing edge's mask from the table, at its direction
    /// and nearest tabled distance, combined; the other edges hold the whole pixel
    /// on their inside and exclude nothing.
    #[inline]
    pub fn mask_at(&self, dist: &[f32; 4], crossing: u8) -> u64 {
        const SCALE: f32 = (MASK_DISTANCES - 1) as f32 / (2.0 * MASK_REACH);
        let mut mask = u64::MAX;
        let mut bits = crossing;
        while bits != 0 {
            let k = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let (d, flip) = (dist[k], self.mask_flip[k]);
            // |distance| < reach ≤ MASK_REACH here, so the index is in range;
            // the clamp keeps a rounding at the very edge in the table.
            let i = ((flip * d + MASK_REACH) * SCALE).clamp(0.0, (MASK_DISTANCES - 1) as f32);
            let i = round_small(i).min(MASK_DISTANCES - 1);
            let m = self.table[self.mask_row[k] as usize + i];
            mask &= m ^ self.mask_invert[k];
        }
        mask
    }
}

/// `x` rounded to the nearest whole number (ties to even), for 0 ≤ x < 2²²: the
/// rounding the float itself does when 1.5·2²³ is added, read off its low bits.
/// A checked conversion costs several times as many instructions, and this one
/// runs for every edge crossing every candidate pixel.
#[inline]
fn round_small(x: f32) -> usize {
    ((x + 12_582_912.0).to_bits() & 0x3F_FFFF) as usize
}

/// The columns `lo..=hi` of a row, bounds that are whole numbers (`whole`) where
/// the span is not empty, as integers; empty as (1, 0).
#[inline]
pub(super) fn whole_span(lo: f32, hi: f32) -> (u32, u32) {
    if lo > hi {
        return (1, 0);
    }
    (whole(lo), whole(hi))
}

/// A whole number 0 ≤ x < 2²² (a floor or ceiling of a column) as an integer,
/// by `round_small`: Rust's `as` checks for NaN and saturates, some eight
/// instructions where this takes two, and the raster converts two bounds a row.
#[inline]
fn whole(x: f32) -> u32 {
    round_small(x) as u32
}
