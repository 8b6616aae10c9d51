//! Sampling emissive objects by area (docs/model.md §6, light sampling): a triangle
//! picked in proportion to its power (luminance × area), a point uniform on it,
//! converted to a solid-angle density from the shading point,
//!
//! ```text
//! p_ω = p_A · t² / |N_y · ω|,   p_A = lum(L_e) / Σ lum(L_e)·area
//! ```
//!
//! so p_A depends on the emitter alone and a ray that meets an emitter can say
//! how likely this strategy was to send it there: the density of the first
//! emitter surface along the ray. A sample whose point lies behind another
//! emitter surface counts nothing (the strategy's density is that of first
//! surfaces only), which keeps every strategy's density exact for MIS.

use glam::Vec3;

use super::Emitter;

pub struct EmitterSampler {
    /// (v0, v1 − v0, v2 − v0) of every emissive triangle.
    tris: Vec<[Vec3; 3]>,
    /// Power CDF over `tris` (tris.len() + 1 entries, 0 to 1).
    cdf: Vec<f32>,
    /// The emitter each triangle belongs to.
    owner: Vec<u32>,
    /// Area density of each emitter's surface points, p_A.
    area_pdf: Vec<f32>,
}

/// A direction toward a sampled point on an emitter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmitterSample {
    pub dir: Vec3,
    /// Distance to the sampled point.
    pub distance: f32,
    /// Solid-angle density of the direction.
    pub pdf: f32,
}

fn luminance(c: Vec3) -> f64 {
    (0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64).max(0.0)
}

impl EmitterSampler {
    /// None when no emitter gives light.
    pub fn build(emitters: &[Emitter]) -> Option<Self> {
        let mut tris = Vec::new();
        let mut owner = Vec::new();
        let mut power = Vec::new();
        let mut total = 0.0f64;
        for (k, e) in emitters.iter().enumerate() {
            let lum = luminance(e.radiance);
            for i in 0..e.mesh.triangle_count() {
                let [a, b, c] = e.mesh.triangle(i);
                let area = 0.5 * (b - a).cross(c - a).length() as f64;
                let p = if lum.is_finite() && area.is_finite() {
                    lum * area
                } else {
                    0.0
                };
                tris.push([a, b - a, c - a]);
                owner.push(k as u32);
                power.push(p);
                total += p;
            }
        }
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut cdf = Vec::with_capacity(tris.len() + 1);
        let mut acc = 0.0f64;
        cdf.push(0.0);
        for p in &power {
            acc += p;
            cdf.push((acc / total) as f32);
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let area_pdf = emitters
            .iter()
            .map(|e| {
                let l = luminance(e.radiance);
                if l.is_finite() {
                    (l / total) as f32
                } else {
                    0.0
                }
            })
            .collect();
        Some(Self {
            tris,
            cdf,
            owner,
            area_pdf,
        })
    }

    /// Area density p_A of the points of emitter `e`.
    pub fn area_pdf(&self, e: u32) -> f32 {
        self.area_pdf.get(e as usize).copied().unwrap_or(0.0)
    }

    /// Solid-angle density from a point of meeting emitter `e` at distance `t`
    /// along unit `dir`, on a surface of unit normal `normal`.
    pub fn pdf(&self, e: u32, t: f32, dir: Vec3, normal: Vec3) -> f32 {
        let cos = dir.dot(normal).abs();
        if cos <= 0.0 {
            return 0.0;
        }
        self.area_pdf(e) * t * t / cos
    }

    /// A direction from `origin` toward a point on an emitter, from (ξ1, ξ2): ξ1
    /// picks the triangle by power and, rescaled across its interval, places the
    /// point with ξ2 (uniform over the triangle). None for a point seen edge-on
    /// or at the origin.
    pub fn sample(&self, origin: Vec3, xi1: f32, xi2: f32) -> Option<EmitterSample> {
        let n = self.tris.len();
        let i = self.cdf.partition_point(|&c| c <= xi1).clamp(1, n) - 1;
        let (lo, hi) = (self.cdf[i], self.cdf[i + 1]);
        let u1 = if hi > lo {
            ((xi1 - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let [a, e1, e2] = self.tris[i];
        let s = u1.sqrt();
        let y = a + e1 * (s * (1.0 - xi2)) + e2 * (s * xi2);
        let d = y - origin;
        let t = d.length();
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let dir = d / t;
        let normal = e1.cross(e2).normalize_or_zero();
        // p_A of this triangle's points (its share of the power over its area) is
        // its emitter's: the same number `pdf` gives a ray that meets it.
        let pdf = self.pdf(self.owner[i], t, dir, normal);
        (pdf > 0.0 && pdf.is_finite() && dir.dot(normal).abs() > 1e-6).then_some(EmitterSample {
            dir,
            distance: t,
            pdf,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn two_quads() -> Vec<Emitter> {
        vec![
            Emitter::quad(
                Vec3::new(0.0, 2.0, 0.0),
                Vec3::NEG_Y,
                1.0,
                2.0,
                Vec3::splat(3.0),
            ),
            Emitter::quad(
                Vec3::new(2.5, 0.5, 0.0),
                Vec3::new(-1.0, 0.2, 0.0),
                0.5,
                0.5,
                Vec3::new(10.0, 2.0, 1.0),
            ),
        ]
    }

    /// The density a sample reports is the one `pdf` gives at its own hit, and
    /// p_A matches the power share over the area computed here by hand.
    #[test]
    fn a_samples_density_is_the_density_of_its_point() {
        let emitters = two_quads();
        let s = EmitterSampler::build(&emitters).unwrap();
        let power: Vec<f64> = emitters
            .iter()
            .map(|e| luminance(e.radiance) * if e.radiance.x == 3.0 { 2.0 } else { 0.25 })
            .collect();
        let total: f64 = power.iter().sum();
        for (k, e) in emitters.iter().enumerate() {
            let expect = luminance(e.radiance) / total;
            assert!((s.area_pdf(k as u32) as f64 / expect - 1.0).abs() < 1e-5);
        }
        let origin = Vec3::new(0.3, -0.2, 0.1);
        let mut rng = Rng::new(8);
        for _ in 0..1000 {
            let smp = s.sample(origin, rng.next_f32(), rng.next_f32()).unwrap();
            let y = origin + smp.dir * smp.distance;
            let (e, normal) = if (y.y - 2.0).abs() < 1e-4 {
                (0u32, Vec3::NEG_Y)
            } else {
                (1u32, Vec3::new(-1.0, 0.2, 0.0).normalize())
            };
            let p = s.pdf(e, smp.distance, smp.dir, normal);
            assert!((p / smp.pdf - 1.0).abs() < 1e-3, "{p} vs {}", smp.pdf);
        }
    }

    /// E[f(ω)/p_ω] over samples is ∫ f dω over the emitters' solid angle: for f = 1
    /// the solid angle a quad subtends, checked against a fine quadrature over the
    /// quad's surface (dω = cos/t² dA), within 5 standard errors.
    #[test]
    fn samples_integrate_the_solid_angle_of_the_emitters() {
        let emitters = two_quads();
        let s = EmitterSampler::build(&emitters).unwrap();
        let origin = Vec3::new(0.3, -0.2, 0.1);
        let mut quad = 0.0f64;
        for e in &emitters {
            let [a, b, _] = e.mesh.triangle(0);
            let [_, _, d] = e.mesh.triangle(1);
            let (eu, ev) = (b - a, d - a);
            let n = eu.cross(ev).normalize();
            let area = eu.cross(ev).length() as f64;
            let m = 400;
            for i in 0..m {
                for j in 0..m {
                    let y =
                        a + eu * ((i as f32 + 0.5) / m as f32) + ev * ((j as f32 + 0.5) / m as f32);
                    let r = y - origin;
                    let t2 = r.length_squared() as f64;
                    let cos = (r.normalize().dot(n)).abs() as f64;
                    quad += cos / t2 * area / (m * m) as f64;
                }
            }
        }
        let mut rng = Rng::new(3);
        let n = 200_000;
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let x = s
                .sample(origin, rng.next_f32(), rng.next_f32())
                .map_or(0.0, |smp| 1.0 / smp.pdf as f64);
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
        assert!(
            (mean - quad).abs() < 5.0 * se + 1e-4 * quad,
            "{mean} ± {se} vs {quad}"
        );
    }

    #[test]
    fn black_or_no_emitters_get_no_sampler() {
        assert!(EmitterSampler::build(&[]).is_none());
        let black = Emitter::quad(Vec3::ZERO, Vec3::Y, 1.0, 1.0, Vec3::ZERO);
        assert!(EmitterSampler::build(&[black]).is_none());
    }
}
