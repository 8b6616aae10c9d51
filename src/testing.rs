//! Statistics the tests share: a uniform direction, a polar quadrature over a
//! cap of directions, the χ² statistic of binned samples against their
//! expected counts, its quantile, and the normal tail (for Bonferroni-corrected
//! thresholds). Test builds only.

use crate::rng::Rng;

/// Uniform direction on the unit sphere.
pub fn random_unit(rng: &mut Rng) -> glam::Vec3 {
    let z = 2.0 * rng.next_f32() - 1.0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let p = std::f32::consts::TAU * rng.next_f32();
    glam::Vec3::new(r * p.cos(), r * p.sin(), z)
}

/// ∫ f(ω) dω over the directions within `theta_max` of the unit `axis` (π: the
/// whole sphere), by the midpoint rule on an `nt` × `np` grid of polar angle
/// and azimuth about it, in f64.
pub fn polar_quadrature<T>(
    axis: glam::Vec3,
    theta_max: f64,
    (nt, np): (usize, usize),
    mut f: impl FnMut(glam::Vec3) -> T,
) -> T
where
    T: Default + std::ops::AddAssign + std::ops::Mul<f64, Output = T>,
{
    let (u, v) = axis.any_orthonormal_pair();
    let (a, u, v) = (axis.as_dvec3(), u.as_dvec3(), v.as_dvec3());
    let mut sum = T::default();
    for i in 0..nt {
        let th = theta_max * (i as f64 + 0.5) / nt as f64;
        for j in 0..np {
            let ph = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
            let d = (a * th.cos() + (u * ph.cos() + v * ph.sin()) * th.sin()).as_vec3();
            sum += f(d) * th.sin();
        }
    }
    sum * (theta_max / nt as f64 * std::f64::consts::TAU / np as f64)
}

/// Upper quantile of χ² with k degrees of freedom at tail probability p (Wilson–
/// Hilferty, accurate to a few percent for k ≥ 10, which is all we use).
pub fn chi2_quantile(k: f64, z_for_p: f64) -> f64 {
    let h = 2.0 / (9.0 * k);
    k * (1.0 - h + z_for_p * h.sqrt()).powi(3)
}

/// z such that P(N(0,1) > z) = 1e-4 / repeats (Bonferroni), by bisection on erfc.
pub fn z_upper(p: f64) -> f64 {
    let tail = |z: f64| 0.5 * erfc(z / std::f64::consts::SQRT_2);
    let (mut lo, mut hi) = (0.0, 10.0);
    for _ in 0..100 {
        let m = 0.5 * (lo + hi);
        if tail(m) > p {
            lo = m
        } else {
            hi = m
        }
    }
    0.5 * (lo + hi)
}

fn erfc(x: f64) -> f64 {
    // Numerical Recipes' erfcc: fractional error < 1.2e-7 everywhere.
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// χ² of samples against bin probabilities; bins with expected count < 5 are
/// merged into their neighbour. Returns (statistic, degrees of freedom).
pub fn chi2(counts: &[f64], expected: &[f64]) -> (f64, f64) {
    let mut stat = 0.0;
    let mut dof = 0.0;
    let (mut c_acc, mut e_acc) = (0.0, 0.0);
    for (c, e) in counts.iter().zip(expected) {
        c_acc += c;
        e_acc += e;
        if e_acc >= 5.0 {
            stat += (c_acc - e_acc) * (c_acc - e_acc) / e_acc;
            dof += 1.0;
            c_acc = 0.0;
            e_acc = 0.0;
        }
    }
    if e_acc > 0.0 {
        stat += (c_acc - e_acc) * (c_acc - e_acc) / e_acc.max(1e-12);
    }
    (stat, dof - 1.0)
}
