//! A strand segment's footprint on the image: the tapered quad between its two
//! projected end points, each end as wide as the strand's projected diameter there.
//! Exact coverage of a pixel by it (polygon clipping), and the A-buffer mask of the
//! sub-pixel positions it covers, each crossing edge's read from a table of
//! directions and distances (to within `MASK_RESOLUTION` of the edge, unbiased).

use std::sync::OnceLock;

use glam::{BVec4A, Vec2, Vec4};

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

/// Directions in the table of edge masks (`mask_table`), over half a turn: the
/// other half reads the complement.
const MASK_ANGLES: usize = 256;
/// Signed distances from the pixel centre in the table, over ±`MASK_REACH`.
const MASK_DISTANCES: usize = 128;
/// The farthest an edge crossing a pixel lies from its centre (half its diagonal).
const MASK_REACH: f32 = 0.707_2;
/// How far from an edge a mask position may fall on the wrong side of it: the
/// table's direction (within half a bin, ≤ 0.0078 rad at the coarsest, over ≤ 0.62
/// px from the centre) and distance (within half a step of 0.0111 px).
pub const MASK_RESOLUTION: f32 = 0.0105;

/// The mask of the positions on the inside of an edge, for every direction (as the
/// pseudo-angle of `mask_direction`) and distance: looked up per crossing edge
/// and combined with AND, it costs a load where the row-by-row test cost ~230
/// instructions per pixel.
fn mask_table() -> &'static [u64] {
    static TABLE: OnceLock<Vec<u64>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut table = Vec::with_capacity(MASK_ANGLES * MASK_DISTANCES);
        for a in 0..MASK_ANGLES {
            let t = 1.0 - (2 * a + 1) as f32 / MASK_ANGLES as f32;
            let n = Vec2::new(t, 1.0 - t.abs()).normalize();
            for i in 0..MASK_DISTANCES {
                let d = -MASK_REACH + 2.0 * MASK_REACH * i as f32 / (MASK_DISTANCES - 1) as f32;
                let inside =
                    (0..64).filter(|&bit| n.dot(mask_position(bit) - Vec2::splat(0.5)) + d >= 0.0);
                table.push(inside.fold(0u64, |m, bit| m | 1 << bit));
            }
        }
        table
    })
}

/// Where an edge of unit normal `n` reads the mask table: its row, and whether it
/// reads it flipped (negated distance, complemented mask) since the table holds
/// the half turn of normals with y > 0 (or y = 0, x > 0). Directions are binned
/// by the pseudo-angle x/(|x| + y), which needs no trigonometry.
#[cfg(test)]
fn mask_direction(n: Vec2) -> (u32, bool) {
    let flip = n.y < 0.0 || (n.y == 0.0 && n.x < 0.0);
    let n = if flip { -n } else { n };
    let t = n.x / (n.x.abs() + n.y);
    let a = (((1.0 - t) * 0.5 * MASK_ANGLES as f32) as usize).min(MASK_ANGLES - 1);
    ((a * MASK_DISTANCES) as u32, flip)
}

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
        // all of them, where edge by edge it took four square roots and twenty
        // divisions (~300 instructions a segment, 4% of a paper.toml frame). Each
        // lane does the scalar arithmetic of `edges_open_scalar` in its order, so
        // the results are the same bits (`vector_edges_are_the_scalar_ones`).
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

/// A footprint's two long sides as lines x(y) through a point with slope dx/dy,
/// each bounding a row's columns from below or above (None for a side too near
/// horizontal to bound them usefully), for the columns a row may touch.
#[derive(Clone, Copy, Debug)]
pub struct Sides([Option<Side>; 2]);

#[derive(Clone, Copy, Debug)]
struct Side {
    a: Vec2,
    dxdy: f32,
    /// Inside is x ≥ x(y) (else x ≤ x(y)).
    lower: bool,
    /// From x at a row's top to the bound it sets over the row: x at the top or
    /// at the bottom, whichever lets more in, with a margin for rounding.
    widen: f32,
}

impl Footprint {
    /// The edges across the ends, at the first point and at the second, as
    /// `segment` winds the quad (first end, side, second end, side).
    const ENDS: [usize; 2] = [3, 1];
    /// The two long sides: the edges joining the ends.
    const LONG: [usize; 2] = [0, 2];

    pub fn sides(&self) -> Sides {
        Sides(Self::LONG.map(|k| {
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
        }))
    }
}

impl Sides {
    /// Of columns `xa..=xb`, those whose pixel in row y may meet the strip
    /// between the sides (their half-planes alone, both ends open): each side
    /// bounds the columns on its inside by where it crosses the row's top or
    /// bottom, whichever lets more in, with a margin for rounding. Empty as
    /// (1, 0).
    #[inline]
    pub fn columns(&self, y: f32, xa: u32, xb: u32) -> (u32, u32) {
        let (mut lo, mut hi) = (xa as f32, xb as f32);
        for side in self.0.iter().flatten() {
            let bound = side.a.x + (y - side.a.y) * side.dxdy + side.widen;
            if side.lower {
                lo = lo.max(bound);
            } else {
                hi = hi.min(bound);
            }
        }
        // lo ≥ xa ≥ 0 and hi ≤ xb, so a span that is not empty lies in xa..=xb.
        whole_span(lo.floor(), hi.floor())
    }
}

/// A quad's four edges: unit normals and offsets (signed distance n·p + c, inside
/// ≥ 0), and where each reads the mask table (`mask_at`).
#[derive(Clone, Copy, Debug)]
pub struct Edges {
    /// Each edge's row of the mask table, and −1 where it reads it flipped (else 1).
    mask_row: [u32; 4],
    mask_flip: [f32; 4],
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
            mask &= if flip < 0.0 { !m } else { m };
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
        let (normal, d) = (edges.normal(k), dist[k]);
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

/// The area of the unit pixel on the inside (n·p + c ≥ 0) of a line of unit
/// normal n, as a function of its signed distance d from the pixel centre: one
/// minus the distribution of n·(p − centre) over the square, which is
/// trapezoidal. What depends on n alone is worked out once per edge: the half
/// extent h of n·(p − centre), the smaller component b of |n|, 1/a for the
/// larger, and 1/(2ab) (0 where b is too small to divide by: the distribution is
/// then uniform).
#[derive(Clone, Copy, Debug, Default)]
struct HalfPlane {
    h: f32,
    b: f32,
    inv_a: f32,
    inv_2ab: f32,
}

impl HalfPlane {
    #[cfg(test)]
    fn new(n: Vec2) -> Self {
        let (a, b) = (n.x.abs().max(n.y.abs()), n.x.abs().min(n.y.abs()));
        let inv_a = 1.0 / a;
        Self {
            h: 0.5 * (a + b),
            b,
            inv_a,
            inv_2ab: if b < 1e-6 { 0.0 } else { 0.5 * inv_a / b },
        }
    }

    #[inline]
    fn area(&self, d: f32) -> f32 {
        let Self {
            h,
            b,
            inv_a,
            inv_2ab,
        } = *self;
        // Outside is u < −d, u = n·(p − centre) ∈ [−h, h].
        let x = -d;
        let below = if x <= -h {
            0.0
        } else if x >= h {
            1.0
        } else if inv_2ab == 0.0 {
            (x + h) * inv_a
        } else if x < b - h {
            (x + h) * (x + h) * inv_2ab
        } else if x <= h - b {
            (x + h - 0.5 * b) * inv_a
        } else {
            1.0 - (h - x) * (h - x) * inv_2ab
        };
        (1.0 - below).clamp(0.0, 1.0)
    }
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
}
