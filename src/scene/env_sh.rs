//! The environment's low-frequency part as real spherical harmonics (bands 0–2,
//! nine coefficients a colour channel): a smooth function g(ω) whose integral
//! against any lobe that is symmetric about an axis A has a closed form
//! (Funk–Hecke),
//!
//! ```text
//! ∫ k(A·ω) Y_lm(ω) dω = λ_l Y_lm(A),   λ_l = 2π ∫ k(z) P_l(z) dz,
//! ```
//!
//! so a gather can take ∫w'g exactly and estimate by Monte Carlo only
//! ∫w'(V·L − g): a control variate. Whatever coefficients the projection finds,
//! g is that function exactly, so the estimate stays unbiased; the projection only
//! decides how much noise is left.

use std::f32::consts::PI;

use glam::Vec3;

use super::env::uv_to_direction;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct EnvSh {
    /// Coefficients c_lm in the order of `basis`.
    pub coeffs: [Vec3; 9],
}

/// The nine real SH basis functions of bands 0–2 at a unit direction.
#[inline]
pub fn basis(d: Vec3) -> [f32; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_094_8,
        0.488_602_5 * y,
        0.488_602_5 * z,
        0.488_602_5 * x,
        1.092_548_4 * x * y,
        1.092_548_4 * y * z,
        0.315_391_57 * (3.0 * z * z - 1.0),
        1.092_548_4 * x * z,
        0.546_274_2 * (x * x - y * y),
    ]
}

/// The band of each coefficient.
const BAND: [usize; 9] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

impl EnvSh {
    /// Projects `radiance` onto the basis by a midpoint rule over a
    /// `width` × `height` lat-long grid.
    pub fn project(width: usize, height: usize, radiance: impl Fn(Vec3) -> Vec3) -> Self {
        let mut acc = [glam::DVec3::ZERO; 9];
        let cell = 2.0 * (PI as f64) * (PI as f64) / (width * height) as f64;
        for y in 0..height {
            let v = (y as f32 + 0.5) / height as f32;
            let area = (PI * v).sin() as f64 * cell;
            for x in 0..width {
                let d = uv_to_direction((x as f32 + 0.5) / width as f32, v);
                let l = radiance(d);
                if !l.is_finite() {
                    continue;
                }
                let l = l.as_dvec3() * area;
                for (a, b) in acc.iter_mut().zip(basis(d)) {
                    *a += l * b as f64;
                }
            }
        }
        Self {
            coeffs: acc.map(|a| a.as_vec3()),
        }
    }

    /// g(ω).
    #[inline]
    pub fn eval(&self, d: Vec3) -> Vec3 {
        self.coeffs.iter().zip(basis(d)).map(|(c, b)| *c * b).sum()
    }

    /// ∫ k(A·ω) g(ω) dω for a lobe about unit `axis` with zonal moments
    /// `lambda` = (λ_0, λ_1, λ_2).
    pub fn convolve(&self, axis: Vec3, lambda: [f64; 3]) -> Vec3 {
        let b = basis(axis);
        let mut sum = glam::DVec3::ZERO;
        for i in 0..9 {
            sum += self.coeffs[i].as_dvec3() * (b[i] as f64 * lambda[BAND[i]]);
        }
        sum.as_vec3()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::shading::sampling::tests::random_unit;

    /// Projecting a function that is itself in bands 0–2 gives back its
    /// coefficients, and `eval` reproduces it.
    #[test]
    fn projection_recovers_a_band_limited_function() {
        let mut coeffs = [Vec3::ZERO; 9];
        let mut rng = Rng::new(2);
        for c in coeffs.iter_mut() {
            *c = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) - 0.5;
        }
        let g = EnvSh { coeffs };
        let p = EnvSh::project(512, 256, |d| g.eval(d));
        for (a, b) in p.coeffs.iter().zip(&g.coeffs) {
            assert!((*a - *b).abs().max_element() < 2e-3, "{a} vs {b}");
        }
    }

    /// Funk–Hecke against brute-force quadrature: a cosine lobe (λ = π, 2π/3, π/4)
    /// about random axes, over a random band-limited g.
    #[test]
    fn convolution_matches_quadrature_for_a_cosine_lobe() {
        let mut rng = Rng::new(6);
        let mut coeffs = [Vec3::ZERO; 9];
        for c in coeffs.iter_mut() {
            *c = Vec3::splat(rng.next_f32() - 0.5);
        }
        let g = EnvSh { coeffs };
        let pi = std::f64::consts::PI;
        for _ in 0..5 {
            let axis = random_unit(&mut rng);
            let closed = g.convolve(axis, [pi, 2.0 * pi / 3.0, pi / 4.0]).x as f64;
            let (u, v) = axis.any_orthonormal_pair();
            let (nt, np) = (800, 800);
            let mut quad = 0.0f64;
            for i in 0..nt {
                let th = std::f64::consts::FRAC_PI_2 * (i as f64 + 0.5) / nt as f64;
                for j in 0..np {
                    let ph = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
                    let d = (axis.as_dvec3() * th.cos()
                        + (u.as_dvec3() * ph.cos() + v.as_dvec3() * ph.sin()) * th.sin())
                    .as_vec3();
                    quad += g.eval(d).x as f64 * th.cos() * th.sin();
                }
            }
            quad *= std::f64::consts::FRAC_PI_2 / nt as f64 * std::f64::consts::TAU / np as f64;
            assert!((closed - quad).abs() < 1e-4, "{closed} vs {quad}");
        }
    }
}
