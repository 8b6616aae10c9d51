//! Importance sampling of the environment (MODEL.md §2, light sampling): a
//! piecewise-constant density over the lat-long square, each cell's mass its
//! luminance times its solid angle, so a small bright sun is found by a few rays
//! that the cone-shell alone would almost never send its way.
//!
//! The table is built from `Environment::radiance` at cell centres, in world space
//! (rotation and intensity included), so any environment kind works; the density
//! it defines is exact for its own samples whatever the map's resolution.

use std::f32::consts::PI;

use glam::Vec3;

use super::env::{direction_to_uv, uv_to_direction, Environment};

pub struct EnvSampler {
    width: usize,
    height: usize,
    /// Row CDF (height + 1 entries, from 0 to 1).
    rows: Vec<f32>,
    /// Per-row column CDFs (width + 1 entries each).
    columns: Vec<f32>,
    /// Density over the unit (u, v) square of each cell.
    density: Vec<f32>,
}

/// Cells of the table; a 512×256 map is sampled at its own texel size.
const WIDTH: usize = 512;
const HEIGHT: usize = 256;

fn luminance(c: Vec3) -> f32 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z).max(0.0)
}

impl EnvSampler {
    /// None when sampling the environment cannot help: a constant environment
    /// (the cone-shell's own samples are then as good as any) or a black one.
    pub fn build(env: &Environment) -> Option<Self> {
        if env.is_constant() {
            return None;
        }
        Self::from_fn(WIDTH, HEIGHT, |d| env.radiance(d))
    }

    pub fn from_fn(width: usize, height: usize, radiance: impl Fn(Vec3) -> Vec3) -> Option<Self> {
        let mut mass = vec![0.0f64; width * height];
        for y in 0..height {
            let v = (y as f32 + 0.5) / height as f32;
            let sin_theta = (PI * v).sin() as f64;
            for x in 0..width {
                let u = (x as f32 + 0.5) / width as f32;
                let l = luminance(radiance(uv_to_direction(u, v)));
                mass[y * width + x] = if l.is_finite() {
                    l as f64 * sin_theta
                } else {
                    0.0
                };
            }
        }
        let total: f64 = mass.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut rows = Vec::with_capacity(height + 1);
        let mut columns = Vec::with_capacity(height * (width + 1));
        let mut density = Vec::with_capacity(width * height);
        let mut acc_rows = 0.0f64;
        rows.push(0.0);
        for y in 0..height {
            let row = &mass[y * width..(y + 1) * width];
            let row_total: f64 = row.iter().sum();
            acc_rows += row_total;
            rows.push((acc_rows / total) as f32);
            let mut acc = 0.0f64;
            columns.push(0.0);
            for &m in row {
                acc += m;
                // An empty row is never picked; give it a flat CDF all the same.
                columns.push(if row_total > 0.0 {
                    (acc / row_total) as f32
                } else {
                    0.0
                });
                density.push((m / total * (width * height) as f64) as f32);
            }
        }
        // Rounding must not leave the last entries short of 1.
        if let Some(last) = rows.last_mut() {
            *last = 1.0;
        }
        for y in 0..height {
            columns[y * (width + 1) + width] = 1.0;
        }
        Some(Self {
            width,
            height,
            rows,
            columns,
            density,
        })
    }

    /// A direction and its solid-angle density from (ξ1, ξ2) in [0, 1)².
    pub fn sample(&self, xi1: f32, xi2: f32) -> (Vec3, f32) {
        let (y, fy) = pick(&self.rows, xi1);
        let cdf = &self.columns[y * (self.width + 1)..(y + 1) * (self.width + 1)];
        let (x, fx) = pick(cdf, xi2);
        let u = (x as f32 + fx) / self.width as f32;
        let v = (y as f32 + fy) / self.height as f32;
        let dir = uv_to_direction(u.min(1.0 - f32::EPSILON), v);
        (dir, self.cell_pdf(x, y, v))
    }

    /// Solid-angle density of sampling `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        let (u, v) = direction_to_uv(dir);
        let x = ((u * self.width as f32) as usize).min(self.width - 1);
        let y = ((v * self.height as f32) as usize).min(self.height - 1);
        self.cell_pdf(x, y, v)
    }

    /// p(u, v) / (2π² sin θ): the lat-long square maps to the sphere with
    /// dω = 2π² sin θ du dv.
    fn cell_pdf(&self, x: usize, y: usize, v: f32) -> f32 {
        let sin_theta = (PI * v).sin();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        self.density[y * self.width + x] / (2.0 * PI * PI * sin_theta)
    }
}

/// The interval of `cdf` holding ξ and ξ's fraction across it (cells of zero mass
/// are never returned).
fn pick(cdf: &[f32], xi: f32) -> (usize, f32) {
    let n = cdf.len() - 1;
    // First index whose CDF exceeds ξ, less one.
    let i = cdf.partition_point(|&c| c <= xi).clamp(1, n) - 1;
    let (lo, hi) = (cdf[i], cdf[i + 1]);
    let f = if hi > lo { (xi - lo) / (hi - lo) } else { 0.5 };
    (i, f.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A sky with a sun 100× brighter than the rest, like the shipped forest map.
    fn sunny(d: Vec3) -> Vec3 {
        let sun = Vec3::new(0.3, 0.8, 0.52).normalize();
        let base = Vec3::splat(0.2 + 0.3 * d.y.max(0.0));
        if d.dot(sun) > 0.99 {
            base + Vec3::splat(100.0)
        } else {
            base
        }
    }

    /// χ² of samples against the table they come from: bins of 4×4 cells, so each
    /// bin's expected count is the exact sum of its cells' masses; within a cell the
    /// density's shape is checked by the integration test below.
    #[test]
    fn samples_follow_the_density_chi_squared() {
        let (w, h) = (64usize, 32usize);
        let s = EnvSampler::from_fn(w, h, sunny).unwrap();
        let (bu, bv) = (w / 4, h / 4);
        let n = 200_000;
        let mut counts = vec![0u32; bu * bv];
        let mut rng = Rng::new(3);
        let mut mismatched = 0;
        for _ in 0..n {
            let (d, pdf) = s.sample(rng.next_f32(), rng.next_f32());
            assert!((d.length() - 1.0).abs() < 1e-4 && pdf > 0.0);
            // The density reported with a sample is the one `pdf` gives (but for a
            // sample that rounds onto a neighbouring cell's edge).
            if (s.pdf(d) / pdf - 1.0).abs() > 1e-3 {
                mismatched += 1;
            }
            let (u, v) = direction_to_uv(d);
            let x = ((u * w as f32) as usize).min(w - 1) / 4;
            let y = ((v * h as f32) as usize).min(h - 1) / 4;
            counts[y * bu + x] += 1;
        }
        assert!(
            mismatched < n / 1000,
            "{mismatched} samples disagree with pdf()"
        );
        let mut expected = vec![0.0f64; bu * bv];
        for y in 0..h {
            for x in 0..w {
                expected[(y / 4) * bu + x / 4] +=
                    s.density[y * w + x] as f64 / (w * h) as f64 * n as f64;
            }
        }
        let total: f64 = expected.iter().sum();
        assert!(
            (total / n as f64 - 1.0).abs() < 1e-4,
            "masses sum to {}",
            total / n as f64
        );
        let mut chi2 = 0.0;
        let mut dof = 0;
        for (c, e) in counts.iter().zip(&expected) {
            if *e >= 5.0 {
                chi2 += (*c as f64 - e).powi(2) / e;
                dof += 1;
            }
        }
        // χ² with ~128 degrees of freedom: mean dof, sd √(2 dof) ≈ 16; allow 5 sd.
        let limit = dof as f64 + 5.0 * (2.0 * dof as f64).sqrt();
        assert!(dof > 100 && chi2 < limit, "χ² {chi2} over {dof} bins");
    }

    /// E[L/p] over env samples is ∫L dω: checked against quadrature, with a
    /// tolerance of 5 standard errors of the estimate.
    #[test]
    fn radiance_over_density_integrates_the_environment() {
        let s = EnvSampler::from_fn(128, 64, sunny).unwrap();
        let mut rng = Rng::new(9);
        let n = 100_000;
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let (d, p) = s.sample(rng.next_f32(), rng.next_f32());
            let x = luminance(sunny(d)) as f64 / p as f64;
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
        let (gu, gz) = (2000usize, 2000usize);
        let mut quad = 0.0f64;
        for j in 0..gz {
            let y = 1.0 - 2.0 * (j as f64 + 0.5) / gz as f64;
            let r = (1.0 - y * y).sqrt();
            for i in 0..gu {
                let phi = std::f64::consts::TAU * (i as f64 + 0.5) / gu as f64;
                let d = Vec3::new((r * phi.sin()) as f32, y as f32, (-r * phi.cos()) as f32);
                quad += luminance(sunny(d)) as f64;
            }
        }
        quad *= 4.0 * std::f64::consts::PI / (gu * gz) as f64;
        assert!(
            (mean - quad).abs() < 5.0 * se + 1e-3 * quad,
            "{mean} ± {se} vs {quad}"
        );
    }

    #[test]
    fn constant_and_black_environments_get_no_sampler() {
        assert!(EnvSampler::build(&Environment::constant(Vec3::ONE)).is_none());
        assert!(EnvSampler::from_fn(8, 4, |_| Vec3::ZERO).is_none());
        assert!(EnvSampler::from_fn(8, 4, |_| Vec3::splat(f32::NAN)).is_none());
    }
}
