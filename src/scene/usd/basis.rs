//! Cubic curve spans and their tessellation into polylines.
//!
//! Every cubic basis USD's BasisCurves allows for strands (bezier, bspline,
//! catmullRom) is turned span by span into Bézier control points B0..B3, so one
//! flatness bound serves all three. For B(t) = Σ Bᵢ bᵢ(t),
//!
//!   B''(t) = 6[(1 − t)(B0 − 2B1 + B2) + t(B1 − 2B2 + B3)],  so |B''| ≤ 6M,
//!   M = max(|B0 − 2B1 + B2|, |B1 − 2B2 + B3|),
//!
//! and the chord of a piece of parameter length h departs from the curve by at
//! most h²·max|B''|/8. Cutting a span into k equal pieces therefore keeps every
//! point of the polyline within 0.75·M/k² of the curve: k = ⌈√(0.75·M/tol)⌉.
//!
//! Basis changes (the spans' control points from the curve's vertices):
//! - bezier: vertices 3i .. 3i+3 are B0..B3 (a curve has 3n + 1 vertices);
//! - bspline (uniform): B0 = (P0 + 4P1 + P2)/6, B1 = (2P1 + P2)/3,
//!   B2 = (P1 + 2P2)/3, B3 = (P1 + 4P2 + P3)/6 for each window P0..P3;
//! - catmullRom: B0 = P1, B1 = P1 + (P2 − P0)/6, B2 = P2 − (P3 − P1)/6, B3 = P2.
//!
//! `pinned` wrap adds a phantom vertex at each end (2P0 − P1 and its mirror), so
//! bspline and catmullRom curves reach their end vertices, as USD specifies.

use glam::Vec3;

/// Pieces per span are capped so that a degenerate tolerance cannot explode a file.
pub const MAX_PIECES_PER_SPAN: u32 = 64;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    Bezier,
    Bspline,
    CatmullRom,
}

impl Basis {
    /// How many spans a curve of `n` vertices has (pinned or not), or why it has
    /// none: a one-line reason naming the count the basis needs.
    pub fn span_count(self, n: usize, pinned: bool) -> Result<usize, String> {
        match self {
            Basis::Bezier => {
                if n >= 4 && (n - 1).is_multiple_of(3) {
                    Ok((n - 1) / 3)
                } else {
                    Err(format!(
                        "a bezier curve needs 3k + 1 vertices (k ≥ 1), not {n}"
                    ))
                }
            }
            Basis::Bspline | Basis::CatmullRom if pinned => {
                if n >= 2 {
                    Ok(n - 1)
                } else {
                    Err(format!(
                        "a pinned cubic curve needs at least 2 vertices, not {n}"
                    ))
                }
            }
            Basis::Bspline | Basis::CatmullRom => {
                if n >= 4 {
                    Ok(n - 3)
                } else {
                    Err(format!("a cubic curve needs at least 4 vertices, not {n}"))
                }
            }
        }
    }

    /// Bézier control values of span `i` of a curve with vertex values `v`.
    /// Generic over the value so positions and vertex-interpolated widths share it.
    pub fn span<T>(self, v: &[T], i: usize, pinned: bool) -> [T; 4]
    where
        T: Copy
            + std::ops::Add<Output = T>
            + std::ops::Sub<Output = T>
            + std::ops::Mul<f32, Output = T>,
    {
        let at = |k: isize| -> T {
            // Phantom ends of a pinned curve mirror the neighbouring vertex.
            let n = v.len() as isize;
            if k < 0 {
                v[0] * 2.0 - v[1]
            } else if k >= n {
                v[(n - 1) as usize] * 2.0 - v[(n - 2) as usize]
            } else {
                v[k as usize]
            }
        };
        match self {
            Basis::Bezier => [v[3 * i], v[3 * i + 1], v[3 * i + 2], v[3 * i + 3]],
            Basis::Bspline | Basis::CatmullRom => {
                let base = i as isize - if pinned { 1 } else { 0 };
                let [p0, p1, p2, p3] = [at(base), at(base + 1), at(base + 2), at(base + 3)];
                if self == Basis::Bspline {
                    [
                        (p0 + p1 * 4.0 + p2) * (1.0 / 6.0),
                        (p1 * 2.0 + p2) * (1.0 / 3.0),
                        (p1 + p2 * 2.0) * (1.0 / 3.0),
                        (p1 + p2 * 4.0 + p3) * (1.0 / 6.0),
                    ]
                } else {
                    [
                        p1,
                        p1 + (p2 - p0) * (1.0 / 6.0),
                        p2 - (p3 - p1) * (1.0 / 6.0),
                        p2,
                    ]
                }
            }
        }
    }
}

/// The cubic Bézier through control values `b` at parameter t.
pub fn bezier<T>(b: [T; 4], t: f32) -> T
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    let s = 1.0 - t;
    b[0] * (s * s * s) + b[1] * (3.0 * s * s * t) + b[2] * (3.0 * s * t * t) + b[3] * (t * t * t)
}

/// Pieces a span needs so that its polyline stays within `tol` of it (module doc).
pub fn pieces(b: [Vec3; 4], tol: f32) -> u32 {
    let m = (b[0] - 2.0 * b[1] + b[2])
        .length()
        .max((b[1] - 2.0 * b[2] + b[3]).length());
    // A straight span (or a NaN from a degenerate one) needs one piece.
    if m.is_nan() || tol.is_nan() || m <= 0.0 || tol <= 0.0 {
        return 1;
    }
    let k = (0.75 * m / tol).sqrt().ceil();
    if k.is_finite() {
        (k as u32).clamp(1, MAX_PIECES_PER_SPAN)
    } else {
        MAX_PIECES_PER_SPAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quarter_circle_bezier() -> [Vec3; 4] {
        // The usual 4-point quarter circle, radius 1: its own error is ~2.7e-4.
        let k = 0.552_284_8;
        [
            Vec3::X,
            Vec3::new(1.0, k, 0.0),
            Vec3::new(k, 1.0, 0.0),
            Vec3::Y,
        ]
    }

    /// Largest distance from the curve to the polyline, by dense sampling of the
    /// curve against each piece's chord.
    fn max_deviation(b: [Vec3; 4], k: u32) -> f32 {
        let mut worst = 0.0f32;
        for piece in 0..k {
            let (t0, t1) = (piece as f32 / k as f32, (piece + 1) as f32 / k as f32);
            let (a, c) = (bezier(b, t0), bezier(b, t1));
            for j in 0..=200 {
                let t = t0 + (t1 - t0) * j as f32 / 200.0;
                let p = bezier(b, t);
                let d = c - a;
                let s = ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0);
                worst = worst.max((p - (a + d * s)).length());
            }
        }
        worst
    }

    #[test]
    fn tessellation_stays_within_the_tolerance() {
        let b = quarter_circle_bezier();
        for tol in [1e-1, 1e-2, 1e-3, 1e-4] {
            let k = pieces(b, tol);
            let dev = max_deviation(b, k);
            assert!(dev <= tol, "tol {tol}: {k} pieces deviate {dev}");
            // And it is not wasteful: half as many pieces would break a tolerance
            // the bound is within a factor ~2 of (the bound is tight for a parabola).
            if k >= 4 {
                assert!(
                    max_deviation(b, k / 4) > tol,
                    "tol {tol}: {k} pieces is too many"
                );
            }
        }
        let straight = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::X * 3.0];
        assert_eq!(pieces(straight, 1e-6), 1);
    }

    #[test]
    fn bases_reproduce_their_defining_properties() {
        let p = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(3.0, 3.0, 1.0),
            Vec3::new(4.0, 1.0, 2.0),
            Vec3::new(6.0, 0.0, 2.0),
        ];
        // Catmull-Rom interpolates its inner vertices, with tangent (P2 − P0)/2.
        let c0 = Basis::CatmullRom.span(&p, 0, false);
        let c1 = Basis::CatmullRom.span(&p, 1, false);
        assert!((bezier(c0, 0.0) - p[1]).length() < 1e-6);
        assert!((bezier(c0, 1.0) - p[2]).length() < 1e-6);
        assert!((bezier(c1, 0.0) - p[2]).length() < 1e-6);
        assert!(((c0[1] - c0[0]) * 3.0 - (p[2] - p[0]) * 0.5).length() < 1e-5);
        // The uniform B-spline starts a span at (P0 + 4P1 + P2)/6 and joins C² to
        // the next: equal second differences at the join.
        let b0 = Basis::Bspline.span(&p, 0, false);
        let b1 = Basis::Bspline.span(&p, 1, false);
        assert!((bezier(b0, 0.0) - (p[0] + 4.0 * p[1] + p[2]) / 6.0).length() < 1e-6);
        assert!((b0[3] - b1[0]).length() < 1e-6);
        let second_end = b0[3] - 2.0 * b0[2] + b0[1];
        let second_start = b1[2] - 2.0 * b1[1] + b1[0];
        assert!((second_end - second_start).length() < 1e-5);
        // Pinned curves reach both end vertices.
        for basis in [Basis::Bspline, Basis::CatmullRom] {
            let n = basis.span_count(p.len(), true).unwrap();
            let first = basis.span(&p, 0, true);
            let last = basis.span(&p, n - 1, true);
            assert!((bezier(first, 0.0) - p[0]).length() < 1e-5, "{basis:?}");
            assert!((bezier(last, 1.0) - p[4]).length() < 1e-5, "{basis:?}");
        }
    }

    #[test]
    fn span_counts_refuse_what_a_basis_cannot_hold() {
        assert_eq!(Basis::Bezier.span_count(7, false), Ok(2));
        assert!(Basis::Bezier.span_count(6, false).is_err());
        assert!(Basis::Bezier.span_count(1, false).is_err());
        assert_eq!(Basis::Bspline.span_count(4, false), Ok(1));
        assert!(Basis::CatmullRom.span_count(3, false).is_err());
        assert_eq!(Basis::CatmullRom.span_count(3, true), Ok(2));
        assert!(Basis::Bspline.span_count(1, true).is_err());
    }
}
