//! Exact areas of a pixel: the square clipped by the edges that cross it, and
//! the closed form of the part on one edge's inside (`HalfPlane`).

use glam::Vec2;

use super::Edges;

/// Area of the pixel inside the half-planes of the edges that cross it (`dist`:
/// each edge's signed distance from the pixel centre): the pixel's square clipped
/// by those lines alone, since every other edge holds the whole pixel inside. The
/// square has 4 corners and each cut adds at most one, where clipping the quad by
/// the pixel's four sides starts from the quad and may reach 8.
pub(super) fn square_inside(edges: &Edges, crossing: &[usize], dist: &[f32; 4]) -> f32 {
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
pub(super) struct HalfPlane {
    pub(super) h: f32,
    pub(super) b: f32,
    pub(super) inv_a: f32,
    pub(super) inv_2ab: f32,
}

impl HalfPlane {
    #[cfg(test)]
    pub(super) fn new(n: Vec2) -> Self {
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
    pub(super) fn area(&self, d: f32) -> f32 {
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

pub(super) fn shoelace(p: &[Vec2]) -> f32 {
    let mut twice = 0.0;
    for k in 0..p.len() {
        twice += p[k].perp_dot(p[(k + 1) % p.len()]);
    }
    0.5 * twice
}
