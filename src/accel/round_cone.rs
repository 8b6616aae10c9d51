//! Ray intersection with a round linear curve segment: the convex hull of two spheres
//! (centres a, b; radii ra, rb), which is a sphere swept along the segment with
//! linearly varying radius (Embree's round linear curves, Mitsuba's `linearcurve`).
//!
//! The hull is convex, so a ray crosses its boundary at most twice: the entry is the
//! smallest of the valid crossings of the tangent cone's band and of the two end
//! spheres. Only entries count as hits, so a ray that starts on or inside a segment
//! (a shading ray leaving a strand) is never stopped by that segment.
//!
//! The algebra runs in f64 about an origin moved next to the segment: strand radii
//! are ~1e-3 of the distances involved, and in f32 the squared distances would
//! cancel every significant digit.

use glam::{DVec3, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoundCone {
    pub a: Vec3,
    pub b: Vec3,
    pub ra: f32,
    pub rb: f32,
}

/// Where a ray enters a round cone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConeHit {
    pub t: f32,
    /// Position of the closest axis point as a fraction of a → b, in [0, 1].
    pub s: f32,
}

impl RoundCone {
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (
            (self.a - Vec3::splat(self.ra)).min(self.b - Vec3::splat(self.rb)),
            (self.a + Vec3::splat(self.ra)).max(self.b + Vec3::splat(self.rb)),
        )
    }

    /// Entry distance along the ray in (tmin, tmax), if any. `dir` need not be unit.
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<ConeHit> {
        if self.line_clearly_misses(origin, dir) {
            return None;
        }
        let (enter, _exit) = self.entry_exit(origin, dir)?;
        if enter > tmin as f64 && enter < tmax as f64 {
            let t = enter as f32;
            Some(ConeHit {
                t,
                s: self.axis_fraction(origin + dir * t),
            })
        } else {
            None
        }
    }

    /// A cheap f32 test that rejects most BVH candidates before the f64 algebra: true
    /// only when the ray's line passes farther from the segment than its larger radius
    /// by a margin well above the f32 rounding of the distances involved. The hull
    /// lies within max(ra, rb) of the segment, so a true answer is always a miss.
    #[inline]
    pub fn line_clearly_misses(&self, origin: Vec3, dir: Vec3) -> bool {
        let v = self.b - self.a;
        let w = origin - self.a;
        let aa = dir.dot(dir);
        let bb = dir.dot(v);
        let cc = v.dot(v);
        let dd = dir.dot(w);
        let ee = v.dot(w);
        let denom = aa * cc - bb * bb;
        if aa <= 0.0 {
            return false;
        }
        // Closest point on the segment to the line (s clamped), then the line's
        // closest point to that; near-parallel lines take s = 0, which is exact for them.
        let s = if denom > 1e-12 * aa * cc {
            ((aa * ee - bb * dd) / denom).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let t = (bb * s - dd) / aa;
        let gap = w + dir * t - v * s;
        let r = self.ra.max(self.rb);
        let margin = 1e-3 * r + 4e-6 * (w.abs().max_element() + v.abs().max_element());
        let limit = r + margin;
        gap.length_squared() > limit * limit
    }

    /// Fraction along a → b of the point's projection onto the axis, clamped.
    pub fn axis_fraction(&self, p: Vec3) -> f32 {
        let ba = (self.b - self.a).as_dvec3();
        let l2 = ba.length_squared();
        if l2 <= 0.0 {
            return 0.0;
        }
        ((p - self.a).as_dvec3().dot(ba) / l2).clamp(0.0, 1.0) as f32
    }

    /// Outward surface normal at a point on (or near) the surface.
    pub fn normal_at(&self, p: Vec3) -> Vec3 {
        let (pa, pb) = (self.a.as_dvec3(), self.b.as_dvec3());
        let ba = pb - pa;
        let l2 = ba.length_squared();
        let (ra, rb) = (self.ra as f64, self.rb as f64);
        let rr = ra - rb;
        let d2 = l2 - rr * rr;
        let q = p.as_dvec3();
        let n = if d2 <= 0.0 {
            // One sphere holds the other: the hull is the larger sphere.
            q - if ra >= rb { pa } else { pb }
        } else {
            let y = (q - pa).dot(ba) - ra * rr;
            if y <= 0.0 {
                q - pa
            } else if y >= d2 {
                q - pb
            } else {
                d2 * (q - pa) - ba * y
            }
        };
        n.try_normalize().map(|n| n.as_vec3()).unwrap_or(Vec3::Y)
    }

    /// Entry and exit distances of the whole line (t may be negative), or None when
    /// the line misses. f64 throughout, origin shifted next to the segment.
    pub fn entry_exit(&self, origin: Vec3, dir: Vec3) -> Option<(f64, f64)> {
        let rd = dir.as_dvec3();
        let dd = rd.length_squared();
        if dd <= 0.0 || !dd.is_finite() {
            return None;
        }
        let (pa, pb) = (self.a.as_dvec3(), self.b.as_dvec3());
        let (ra, rb) = (self.ra.max(0.0) as f64, self.rb.max(0.0) as f64);
        // Re-centre: t0 is where the ray passes closest to the segment's midpoint.
        let ro_far = origin.as_dvec3();
        let mid = 0.5 * (pa + pb);
        let t0 = (mid - ro_far).dot(rd) / dd;
        let ro = ro_far + rd * t0;

        let mut enter = f64::INFINITY;
        let mut exit = f64::NEG_INFINITY;
        let mut add = |t: f64| {
            enter = enter.min(t);
            exit = exit.max(t);
        };
        sphere_crossings(ro, rd, dd, pa, ra, &mut add);
        sphere_crossings(ro, rd, dd, pb, rb, &mut add);

        let ba = pb - pa;
        let m0 = ba.length_squared();
        let rr = ra - rb;
        let d2 = m0 - rr * rr;
        // With d2 <= 0 one sphere contains the other (zero-length segments included):
        // the hull is that sphere, already counted.
        if d2 > 0.0 {
            let oa = ro - pa;
            let m1 = ba.dot(oa);
            let m2 = ba.dot(rd);
            let m3 = rd.dot(oa);
            let m5 = oa.length_squared();
            // d2·|oa + t rd|² − (w − ra rr)² − ra² d2 = 0 with w = m1 + t m2, the tangent
            // cone's band written as a quadratic k2 t² + 2 k1 t + k0 = 0.
            let k2 = d2 * dd - m2 * m2;
            let k1 = d2 * m3 - m1 * m2 + m2 * rr * ra;
            let k0 = d2 * m5 - m1 * m1 + 2.0 * m1 * rr * ra - m0 * ra * ra;
            let h = k1 * k1 - k0 * k2;
            if h >= 0.0 {
                let sq = h.sqrt();
                // Both roots without cancellation: q/k2 and k0/q.
                let q = -(k1 + k1.signum() * sq);
                let mut roots = [f64::NAN; 2];
                if k2 != 0.0 {
                    roots[0] = q / k2;
                }
                if q != 0.0 {
                    roots[1] = k0 / q;
                }
                for t in roots {
                    if t.is_finite() {
                        let y = m1 - ra * rr + t * m2;
                        if y > 0.0 && y < d2 {
                            add(t);
                        }
                    }
                }
            }
        }
        if enter <= exit {
            Some((enter + t0, exit + t0))
        } else {
            None
        }
    }
}

fn sphere_crossings(ro: DVec3, rd: DVec3, dd: f64, c: DVec3, r: f64, add: &mut impl FnMut(f64)) {
    // |ro + t rd − c|² = r², i.e. dd t² + 2 b t + (|oc|² − r²) = 0.
    let oc = ro - c;
    let b = oc.dot(rd);
    // The discriminant as dd·(r² − |oc⊥|²), computed from the perpendicular part so
    // it does not cancel for distant origins.
    let perp = oc - rd * (b / dd);
    let disc = dd * (r * r - perp.length_squared());
    if disc < 0.0 {
        return;
    }
    let sq = disc.sqrt();
    add((-b - sq) / dd);
    add((-b + sq) / dd);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Signed distance to the round cone by brute force: the distance to the nearest
    /// of many swept spheres, minus its radius (exact as the sphere count grows).
    fn brute_sdf(c: &RoundCone, p: DVec3) -> f64 {
        // Exact form: min over s of |p − a − s(b − a)| − r(s), a convex function of s;
        // golden-section search finds its minimum to machine precision.
        let (pa, pb) = (c.a.as_dvec3(), c.b.as_dvec3());
        let f =
            |s: f64| (p - pa - (pb - pa) * s).length() - (c.ra as f64 + (c.rb - c.ra) as f64 * s);
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..200 {
            let x1 = hi - g * (hi - lo);
            let x2 = lo + g * (hi - lo);
            if f(x1) < f(x2) {
                hi = x2;
            } else {
                lo = x1;
            }
        }
        f(0.5 * (lo + hi)).min(f(0.0)).min(f(1.0))
    }

    /// First t in [0, tmax] where the brute-force SDF along the ray is ≤ 0, found by
    /// fine marching then bisection; None when it stays positive.
    fn brute_entry(c: &RoundCone, o: Vec3, d: Vec3, tmax: f64) -> Option<f64> {
        let (o, d) = (o.as_dvec3(), d.as_dvec3().normalize());
        let steps = 20_000;
        let mut prev = 0.0;
        if brute_sdf(c, o) <= 0.0 {
            return None; // starts inside: no entry
        }
        for i in 1..=steps {
            let t = tmax * i as f64 / steps as f64;
            if brute_sdf(c, o + d * t) <= 0.0 {
                let (mut lo, mut hi) = (prev, t);
                for _ in 0..60 {
                    let m = 0.5 * (lo + hi);
                    if brute_sdf(c, o + d * m) <= 0.0 {
                        hi = m
                    } else {
                        lo = m
                    }
                }
                return Some(hi);
            }
            prev = t;
        }
        None
    }

    fn random_cone(rng: &mut Rng) -> RoundCone {
        let v =
            |rng: &mut Rng| Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
        RoundCone {
            a: v(rng) * 0.5,
            b: v(rng) * 0.5,
            ra: 0.02 + 0.3 * rng.next_f32(),
            rb: 0.3 * rng.next_f32(),
        }
    }

    #[test]
    fn agrees_with_brute_force_on_random_rays() {
        let mut rng = Rng::new(42);
        let mut hits = 0;
        for _ in 0..400 {
            let c = random_cone(&mut rng);
            // Aim near the cone so about half the rays hit.
            let o = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, 3.0);
            let aim = c.a.lerp(c.b, rng.next_f32())
                + (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5) * 0.8;
            let d = (aim - o).normalize();
            let ours = c.intersect(o, d, 0.0, 10.0).map(|h| h.t as f64);
            let brute = brute_entry(&c, o, d, 10.0);
            match (ours, brute) {
                (Some(a), Some(b)) => {
                    hits += 1;
                    // March step 5e-4, bisected to 1e-12: agreement to 1e-4 covers f32 t.
                    assert!((a - b).abs() < 1e-4, "{c:?} o {o} d {d}: {a} vs {b}");
                }
                (None, None) => {}
                // A graze within the march step can be missed by brute force; make sure
                // any disagreement is a graze (the SDF minimum along the ray ≈ 0).
                (a, b) => {
                    let t = a.or(b).unwrap();
                    let p = (o + d * t as f32).as_dvec3();
                    assert!(
                        brute_sdf(&c, p).abs() < 1e-4,
                        "{c:?} o {o} d {d}: ours {a:?} brute {b:?}"
                    );
                }
            }
        }
        assert!(hits > 100, "too few hits ({hits}) to test anything");
    }

    #[test]
    fn quick_reject_never_rejects_a_hit() {
        let mut rng = Rng::new(77);
        let mut rejected = 0;
        for _ in 0..20_000 {
            let c = random_cone(&mut rng);
            let o = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, 3.0) * 3.0;
            let aim = c.a.lerp(c.b, rng.next_f32())
                + (Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5);
            let d = (aim - o) * (0.1 + 3.0 * rng.next_f32());
            if c.line_clearly_misses(o, d) {
                rejected += 1;
                assert!(c.entry_exit(o, d).is_none(), "{c:?} {o} {d}");
            }
        }
        assert!(rejected > 1000, "the test should reject often: {rejected}");
    }

    #[test]
    fn hit_point_lies_on_the_surface_with_outward_normal() {
        let mut rng = Rng::new(5);
        for _ in 0..2000 {
            let c = random_cone(&mut rng);
            let o = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, 4.0);
            let d = (c.a.lerp(c.b, rng.next_f32()) - o).normalize();
            if let Some(h) = c.intersect(o, d, 0.0, 100.0) {
                let p = o + d * h.t;
                assert!(brute_sdf(&c, p.as_dvec3()).abs() < 2e-5);
                assert!(c.normal_at(p).dot(d) <= 1e-4, "normal must face the ray");
            }
        }
    }

    #[test]
    fn cylinder_hit_distance_is_analytic() {
        // Unit-radius-0.1 cylinder along X from -1 to 1, ray down −Z at x = 0.3, y = 0.05.
        let c = RoundCone {
            a: Vec3::new(-1.0, 0.0, 0.0),
            b: Vec3::new(1.0, 0.0, 0.0),
            ra: 0.1,
            rb: 0.1,
        };
        let h = c
            .intersect(Vec3::new(0.3, 0.05, 5.0), Vec3::NEG_Z, 0.0, 100.0)
            .unwrap();
        let expect = 5.0 - (0.01f32 - 0.0025).sqrt();
        assert!((h.t - expect).abs() < 1e-6, "{} vs {expect}", h.t);
        assert!((h.s - 0.65).abs() < 1e-6);
        // Just beside it: a miss.
        assert!(c
            .intersect(Vec3::new(0.3, 0.1001, 5.0), Vec3::NEG_Z, 0.0, 100.0)
            .is_none());
        // Past the rounded end cap: a miss; on the cap: the sphere's distance.
        assert!(c
            .intersect(Vec3::new(1.11, 0.0, 5.0), Vec3::NEG_Z, 0.0, 100.0)
            .is_none());
        let cap = c
            .intersect(Vec3::new(1.05, 0.0, 5.0), Vec3::NEG_Z, 0.0, 100.0)
            .unwrap();
        assert!((cap.t - (5.0 - (0.01f32 - 0.0025).sqrt())).abs() < 1e-6);
    }

    #[test]
    fn tapered_cone_matches_the_analytic_tangent_cone() {
        // a = 0, ra = 0.2; b = (1,0,0), rb = 0.1. Side at axial x: the band's radius
        // there is r(x) = (ra − x·sinα)/cosα with sinα = (ra − rb)/L, shifted along the axis.
        let c = RoundCone {
            a: Vec3::ZERO,
            b: Vec3::X,
            ra: 0.2,
            rb: 0.1,
        };
        let sin_a = 0.1f64;
        let cos_a = (1.0 - sin_a * sin_a).sqrt();
        // Point on the band: tangent point on sphere a rotated, then along the line.
        let xa = 0.2 * sin_a;
        let ya = 0.2 * cos_a;
        let x = 0.5;
        // The band line: from (xa, ya) in direction (cosα, −sinα).
        let k = (x - xa) / cos_a;
        let y = ya - k * sin_a;
        let h = c
            .intersect(Vec3::new(x as f32, 3.0, 0.0), Vec3::NEG_Y, 0.0, 10.0)
            .unwrap();
        assert!(
            (h.t as f64 - (3.0 - y)).abs() < 1e-6,
            "{} vs {}",
            h.t,
            3.0 - y
        );
    }

    #[test]
    fn grazing_rays_along_the_axis_and_tangent_to_the_side() {
        let c = RoundCone {
            a: Vec3::ZERO,
            b: Vec3::new(0.0, 0.0, -1.0),
            ra: 0.01,
            rb: 0.01,
        };
        // Straight down the axis: enters the front cap at t = 1 − 0.01.
        let h = c
            .intersect(Vec3::new(0.0, 0.0, 1.0), Vec3::NEG_Z, 0.0, 10.0)
            .unwrap();
        assert!((h.t - 0.99).abs() < 1e-6);
        // Parallel to the axis, just inside and just outside the radius.
        assert!(c
            .intersect(Vec3::new(0.0099, 0.0, 1.0), Vec3::NEG_Z, 0.0, 10.0)
            .is_some());
        assert!(c
            .intersect(Vec3::new(0.0101, 0.0, 1.0), Vec3::NEG_Z, 0.0, 10.0)
            .is_none());
        // Tangent to the side, perpendicular to the axis: both answers finite, no NaN.
        for y in [0.01 - 1e-7f32, 0.01, 0.01 + 1e-7] {
            if let Some(h) = c.intersect(Vec3::new(-1.0, y, -0.5), Vec3::X, 0.0, 10.0) {
                assert!(h.t.is_finite() && (h.t - 1.0).abs() < 1e-2);
            }
        }
    }

    #[test]
    fn distant_origin_keeps_precision() {
        // A hair 1e-3 thick seen from 1e4 units away: f32 algebra would lose it.
        let c = RoundCone {
            a: Vec3::new(-0.1, 0.0, 0.0),
            b: Vec3::new(0.1, 0.0, 0.0),
            ra: 1e-3,
            rb: 1e-3,
        };
        let o = Vec3::new(0.0, 0.0, 1e4);
        assert!(c.intersect(o, Vec3::NEG_Z, 0.0, 2e4).is_some());
        let off = Vec3::new(0.0, 2e-3, 1e4);
        assert!(c.intersect(off, Vec3::NEG_Z, 0.0, 2e4).is_none());
    }

    #[test]
    fn degenerate_segments_are_spheres() {
        for c in [
            RoundCone {
                a: Vec3::ZERO,
                b: Vec3::ZERO,
                ra: 0.5,
                rb: 0.5,
            },
            RoundCone {
                a: Vec3::ZERO,
                b: Vec3::new(0.0, 0.0, 1e-9),
                ra: 0.5,
                rb: 0.5,
            },
            // One sphere swallows the other.
            RoundCone {
                a: Vec3::ZERO,
                b: Vec3::new(0.1, 0.0, 0.0),
                ra: 0.5,
                rb: 0.05,
            },
        ] {
            let h = c
                .intersect(Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z, 0.0, 10.0)
                .unwrap();
            assert!((h.t - 2.5).abs() < 1e-5, "{c:?}: {}", h.t);
            assert!(c.normal_at(Vec3::new(0.0, 0.0, 0.5)).dot(Vec3::Z) > 0.99);
        }
        // Zero radius everywhere: a line has no area; rays miss without NaN.
        let line = RoundCone {
            a: Vec3::ZERO,
            b: Vec3::X,
            ra: 0.0,
            rb: 0.0,
        };
        assert!(line
            .intersect(Vec3::new(0.5, 0.1, 1.0), Vec3::NEG_Z, 0.0, 10.0)
            .is_none());
        // Zero direction: no hit, no panic.
        assert!(line.intersect(Vec3::ZERO, Vec3::ZERO, 0.0, 10.0).is_none());
    }

    #[test]
    fn nearly_parallel_segment_and_ray_are_robust() {
        let c = RoundCone {
            a: Vec3::ZERO,
            b: Vec3::new(1.0, 1e-6, 0.0),
            ra: 0.01,
            rb: 0.008,
        };
        for eps in [0.0f32, 1e-7, 1e-5, 1e-3] {
            let d = Vec3::new(1.0, eps, 0.0).normalize();
            let h = c
                .intersect(Vec3::new(-2.0, 0.0, 0.0), d, 0.0, 10.0)
                .unwrap();
            // Entry on the front sphere of radius 0.01 about the origin: the ray passes
            // it at height ≈ 2·eps, so t = |o| cos − sqrt(r² − (2 eps)²).
            let (cos, sin) = (d.x as f64, d.y as f64);
            let off = 2.0 * sin;
            let expect = 2.0 * cos - (1e-4 - off * off).sqrt();
            assert!(
                (h.t as f64 - expect).abs() < 1e-5,
                "eps {eps}: {} vs {expect}",
                h.t
            );
        }
    }

    #[test]
    fn ray_leaving_the_surface_does_not_hit_its_own_segment() {
        let mut rng = Rng::new(9);
        let c = RoundCone {
            a: Vec3::ZERO,
            b: Vec3::new(0.0, 0.3, 0.0),
            ra: 0.004,
            rb: 0.002,
        };
        for _ in 0..10_000 {
            // A surface point from a camera-like ray, then any direction into the
            // outer hemisphere, or even tangent: never a hit on the same segment.
            let o = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() * 0.3, 2.0);
            let Some(h) = c.intersect(o, (Vec3::new(0.0, o.y, 0.0) - o).normalize(), 0.0, 10.0)
            else {
                continue;
            };
            let p = o + (Vec3::new(0.0, o.y, 0.0) - o).normalize() * h.t;
            let n = c.normal_at(p);
            let (u, v) = n.any_orthonormal_pair();
            let a = std::f32::consts::TAU * rng.next_f32();
            let z = rng.next_f32();
            let r = (1.0 - z * z).sqrt();
            let d = n * z + (u * a.cos() + v * a.sin()) * r;
            assert!(
                c.intersect(p, d, 0.0, 10.0).is_none(),
                "self hit from {p} along {d}"
            );
        }
    }
}
