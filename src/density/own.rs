//! The shaded strand's own share of the density field (docs/model.md §7.3).
//!
//! A gather ray leaving a strand must not meet that strand (its shadowing is in
//! the cone-shell weight already, docs/model.md §4), but the field holds it,
//! smeared by the splat kernel. Near the origin the strand is a straight piece
//! along T, from `to_root` behind the origin to `to_tip` ahead; smeared by an
//! isotropic Gaussian of the kernel's σ_k, its length density at a point a
//! distance d from the axis and u along it is
//!
//! ```text
//! κ = exp(−d²/2σ_k²) / (2π σ_k²) · [Φ((to_tip − u)/σ_k) − Φ((−to_root − u)/σ_k)]
//! ```
//!
//! and its share of S is 2r κ T Tᵀ, taken out of the field at every sample of
//! the march within 4σ_k of the axis.

use glam::Vec3;

use super::DensityField;

#[derive(Clone, Copy, Debug)]
pub struct OwnStrand {
    tangent: Vec3,
    /// 2r at the origin.
    area_per_length: f32,
    to_root: f32,
    to_tip: f32,
    /// σ_k of the finest level, where the strand's smear lies.
    sigma: f32,
}

impl OwnStrand {
    /// A strand of arc length `length` seen from a point at normalised arc
    /// length `t` where its tangent is `tangent` and its radius `radius`.
    pub fn new(field: &DensityField, length: f32, t: f32, tangent: Vec3, radius: f32) -> Self {
        let t = if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        Self {
            tangent,
            area_per_length: 2.0 * radius.max(0.0),
            to_root: t * length,
            to_tip: (1.0 - t) * length,
            sigma: field.kernel_sigma(),
        }
    }

    /// Whether a ray along `dir` is still within the strand's smear (4σ_k of
    /// its axis) at distance `t`.
    #[inline]
    pub fn reaches(&self, t: f32, dir: Vec3) -> bool {
        let c = dir.dot(self.tangent);
        t * t * (1.0 - c * c).max(0.0) <= 16.0 * self.sigma * self.sigma
    }

    /// The largest σ the strand's smear adds along `dir`: on its axis, between
    /// its ends, 2r sin θ / (2π σ_k²).
    #[inline]
    pub fn peak(&self, dir: Vec3) -> f32 {
        let c = dir.dot(self.tangent);
        let sin = (1.0 - c * c).max(0.0).sqrt();
        self.area_per_length * sin / (std::f32::consts::TAU * self.sigma * self.sigma)
    }

    /// The strand's share of S at distance `t` along `dir` from the origin, as
    /// (a, T) with S_own = a T Tᵀ, on the finest level; None where it is
    /// negligible.
    #[inline]
    pub fn share(&self, t: f32, dir: Vec3) -> Option<(f32, Vec3)> {
        let sigma = self.sigma;
        let c = dir.dot(self.tangent);
        let u = t * c;
        let d2 = t * t * (1.0 - c * c).max(0.0);
        let s2 = sigma * sigma;
        if d2 > 16.0 * s2 {
            return None;
        }
        let radial = (-d2 / (2.0 * s2)).exp() / (std::f32::consts::TAU * s2);
        let along = normal_cdf((self.to_tip - u) / sigma) - normal_cdf((-self.to_root - u) / sigma);
        let a = self.area_per_length * radial * along.max(0.0);
        (a > 0.0).then_some((a, self.tangent))
    }
}

/// Φ(x), the standard normal CDF, through erf (Abramowitz and Stegun 7.1.26,
/// absolute error below 1.5e-7).
#[inline]
pub fn normal_cdf(x: f32) -> f32 {
    let z = x * std::f32::consts::FRAC_1_SQRT_2;
    let a = z.abs();
    let k = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = k
        * (0.254_829_6
            + k * (-0.284_496_7 + k * (1.421_413_7 + k * (-1.453_152_1 + k * 1.061_405_4))));
    let erf = 1.0 - poly * (-a * a).exp();
    0.5 * (1.0 + if z < 0.0 { -erf } else { erf })
}
