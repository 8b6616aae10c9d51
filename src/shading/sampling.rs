//! Samplers of ξ1 ∈ [0, 1] for the cone-shell (docs/model.md §3): uniform, the talk's
//! raised triangle with a raise a ∈ (0, 1], and the Wigner semicircle (the ideal
//! density for the diffuse lobe under uniform light). Each gives its density, CDF
//! and inverse CDF, so estimators can weight by 1/q and tests can check them.

use std::f64::consts::PI;

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Sampler {
    Uniform,
    /// Density `a` at the ends, `2 − a` in the middle; the talk's is a = 8/9.
    RaisedTriangle {
        raise: f32,
    },
    Semicircle,
}

pub const TALK_RAISE: f32 = 8.0 / 9.0;

/// Which sampler, without its parameter: what a preset names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerKind {
    Uniform,
    RaisedTriangle,
    Semicircle,
}

impl SamplerKind {
    pub const ALL: [SamplerKind; 3] = [
        SamplerKind::Uniform,
        SamplerKind::RaisedTriangle,
        SamplerKind::Semicircle,
    ];

    pub fn name(self) -> &'static str {
        match self {
            SamplerKind::Uniform => "uniform",
            SamplerKind::RaisedTriangle => "raised-triangle",
            SamplerKind::Semicircle => "semicircle",
        }
    }

    /// The sampler of this kind; `raise` is the raised triangle's end density.
    pub fn with_raise(self, raise: f32) -> Sampler {
        match self {
            SamplerKind::Uniform => Sampler::Uniform,
            SamplerKind::RaisedTriangle => Sampler::RaisedTriangle { raise },
            SamplerKind::Semicircle => Sampler::Semicircle,
        }
    }
}

impl Sampler {
    pub fn kind(&self) -> SamplerKind {
        match self {
            Sampler::Uniform => SamplerKind::Uniform,
            Sampler::RaisedTriangle { .. } => SamplerKind::RaisedTriangle,
            Sampler::Semicircle => SamplerKind::Semicircle,
        }
    }

    pub fn name(&self) -> String {
        match self {
            Sampler::Uniform => "uniform".into(),
            Sampler::RaisedTriangle { raise } => format!("raised-triangle (raise {raise:.3})"),
            Sampler::Semicircle => "semicircle".into(),
        }
    }

    /// x = F⁻¹(ξ) in [0, 1].
    pub fn sample(&self, xi: f64) -> f64 {
        let xi = xi.clamp(0.0, 1.0);
        match *self {
            Sampler::Uniform => xi,
            Sampler::RaisedTriangle { raise } => {
                let a = raise as f64;
                // Symmetric: the lower half inverted in the cancellation-free form, the
                // upper half mirrored.
                let lower = |u: f64| 2.0 * u / (a + (a * a + 8.0 * (1.0 - a) * u).sqrt());
                if xi <= 0.5 {
                    lower(xi)
                } else {
                    1.0 - lower(1.0 - xi)
                }
            }
            Sampler::Semicircle => 0.5 * (1.0 + semicircle_inverse_cdf(2.0 * xi - 1.0)),
        }
    }

    /// `pdf` in f32.
    #[inline]
    pub fn pdf_f32(&self, x: f32) -> f32 {
        if !(0.0..=1.0).contains(&x) {
            return 0.0;
        }
        match *self {
            Sampler::Uniform => 1.0,
            Sampler::RaisedTriangle { raise } => raise + 4.0 * (1.0 - raise) * x.min(1.0 - x),
            Sampler::Semicircle => {
                let y = 2.0 * x - 1.0;
                4.0 / std::f32::consts::PI * ((1.0 - y) * (1.0 + y)).max(0.0).sqrt()
            }
        }
    }

    /// Density q(x) on [0, 1] (integrates to 1).
    pub fn pdf(&self, x: f64) -> f64 {
        if !(0.0..=1.0).contains(&x) {
            return 0.0;
        }
        match *self {
            Sampler::Uniform => 1.0,
            Sampler::RaisedTriangle { raise } => {
                let a = raise as f64;
                a + 4.0 * (1.0 - a) * x.min(1.0 - x)
            }
            Sampler::Semicircle => {
                let y = 2.0 * x - 1.0;
                // (2/π)·sqrt(1 − y²) in y, times dy/dx = 2.
                4.0 / PI * ((1.0 - y) * (1.0 + y)).max(0.0).sqrt()
            }
        }
    }

    /// F(x) = ∫₀ˣ q.
    pub fn cdf(&self, x: f64) -> f64 {
        let x = x.clamp(0.0, 1.0);
        match *self {
            Sampler::Uniform => x,
            Sampler::RaisedTriangle { raise } => {
                let a = raise as f64;
                let lower = |u: f64| a * u + 2.0 * (1.0 - a) * u * u;
                if x <= 0.5 {
                    lower(x)
                } else {
                    1.0 - lower(1.0 - x)
                }
            }
            Sampler::Semicircle => 0.5 * (1.0 + semicircle_cdf_centered(2.0 * x - 1.0)),
        }
    }
}

/// G(y) = (y·sqrt(1 − y²) + asin y) · 2/π ∈ [−1, 1], the semicircle CDF rescaled.
fn semicircle_cdf_centered(y: f64) -> f64 {
    let y = y.clamp(-1.0, 1.0);
    (y * ((1.0 - y) * (1.0 + y)).sqrt() + y.asin()) * 2.0 / PI
}

/// Inverts G by Newton's method on θ (y = sin θ), where G becomes
/// (θ + sin θ cos θ)·2/π = (2θ + sin 2θ)/π: smooth and monotone, with a bracket
/// so it always converges.
fn semicircle_inverse_cdf(g: f64) -> f64 {
    let g = g.clamp(-1.0, 1.0);
    let target = g * PI; // solve 2θ + sin 2θ = target for θ ∈ [−π/2, π/2]
    let (mut lo, mut hi) = (-0.5 * PI, 0.5 * PI);
    // Start from the cube-root behaviour near the ends and the linear one in the middle.
    let mut theta = 0.5 * PI * g.signum() * (1.0 - (1.0 - g.abs()).powf(2.0 / 3.0));
    for _ in 0..50 {
        let f = 2.0 * theta + (2.0 * theta).sin() - target;
        if f > 0.0 {
            hi = theta;
        } else {
            lo = theta;
        }
        let df = 2.0 + 2.0 * (2.0 * theta).cos();
        let mut next = theta - f / df;
        if !(next > lo && next < hi) || df <= 0.0 {
            next = 0.5 * (lo + hi);
        }
        if (next - theta).abs() < 1e-15 {
            theta = next;
            break;
        }
        theta = next;
    }
    theta.sin()
}

/// Direction about unit `n` with density cos θ / π.
pub fn cosine_hemisphere(n: glam::Vec3, u1: f32, u2: f32) -> glam::Vec3 {
    let r = u1.sqrt();
    let phi = std::f32::consts::TAU * u2;
    let z = (1.0 - u1).max(0.0).sqrt();
    let (a, b) = n.any_orthonormal_pair();
    (a * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::testing::{chi2, chi2_quantile, z_upper};

    fn samplers() -> Vec<Sampler> {
        vec![
            Sampler::Uniform,
            Sampler::RaisedTriangle { raise: TALK_RAISE },
            Sampler::RaisedTriangle { raise: 0.5 },
            Sampler::RaisedTriangle { raise: 0.1 },
            Sampler::RaisedTriangle { raise: 1.0 },
            Sampler::Semicircle,
        ]
    }

    #[test]
    fn talks_printed_formula_is_the_raised_triangle_at_eight_ninths() {
        let s = Sampler::RaisedTriangle { raise: TALK_RAISE };
        for i in 0..=100 {
            let xi = i as f64 / 100.0;
            let printed = if xi <= 0.5 {
                (0.5 * (8.0 + 9.0 * xi)).sqrt() - 2.0
            } else {
                3.0 - (0.5 * (17.0 - 9.0 * xi)).sqrt()
            };
            // The raise is stored as f32 (8/9 to 7 digits): agreement to 1e-7.
            assert!((s.sample(xi) - printed).abs() < 1e-7, "xi {xi}");
        }
        assert!((s.pdf(0.0) - 8.0 / 9.0).abs() < 1e-7 && (s.pdf(0.5) - 10.0 / 9.0).abs() < 1e-7);
    }

    #[test]
    fn samplers_match_their_pdf_chi2() {
        let samplers = samplers();
        let z = z_upper(1e-4 / samplers.len() as f64);
        let n = 200_000;
        let bins = 100;
        for s in samplers {
            let mut rng = Rng::new(0xc41);
            let mut counts = vec![0.0; bins];
            for _ in 0..n {
                let x = s.sample(rng.next_f64());
                counts[((x * bins as f64) as usize).min(bins - 1)] += 1.0;
            }
            let expected: Vec<f64> = (0..bins)
                .map(|b| {
                    n as f64 * (s.cdf((b + 1) as f64 / bins as f64) - s.cdf(b as f64 / bins as f64))
                })
                .collect();
            let (stat, dof) = chi2(&counts, &expected);
            let limit = chi2_quantile(dof, z);
            assert!(
                stat < limit,
                "{}: χ² {stat:.1} > {limit:.1} (dof {dof})",
                s.name()
            );
        }
    }

    #[test]
    fn pdf_integrates_to_one_and_is_the_cdf_derivative() {
        for s in samplers() {
            let m = 20_000;
            let integral: f64 = (0..m)
                .map(|i| s.pdf((i as f64 + 0.5) / m as f64))
                .sum::<f64>()
                / m as f64;
            assert!(
                (integral - 1.0).abs() < 1e-4,
                "{}: ∫q = {integral}",
                s.name()
            );
            for &x in &[0.1, 0.3, 0.5, 0.77, 0.9] {
                let h = 1e-6;
                let d = (s.cdf(x + h) - s.cdf(x - h)) / (2.0 * h);
                assert!((d - s.pdf(x)).abs() < 1e-5, "{} at {x}", s.name());
            }
        }
    }

    #[test]
    fn sample_and_inverse_cdf_round_trip() {
        for s in samplers() {
            for i in 0..=1000 {
                let xi = i as f64 / 1000.0;
                let x = s.sample(xi);
                assert!((0.0..=1.0).contains(&x));
                assert!(
                    (s.cdf(x) - xi).abs() < 1e-9,
                    "{}: F(F⁻¹({xi})) = {}",
                    s.name(),
                    s.cdf(x)
                );
            }
            // And the other way, away from the semicircle's flat ends.
            for i in 1..100 {
                let x = i as f64 / 100.0;
                assert!((s.sample(s.cdf(x)) - x).abs() < 1e-7, "{}: x {x}", s.name());
            }
        }
    }

    #[test]
    fn samplers_map_the_ends_to_the_ends() {
        for s in samplers() {
            assert!(s.sample(0.0).abs() < 1e-9, "{}", s.name());
            assert!((s.sample(1.0) - 1.0).abs() < 1e-12, "{}", s.name());
            assert!(s.sample(1.0 - f64::EPSILON) <= 1.0);
        }
    }
}
