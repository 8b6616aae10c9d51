//! Kajiya-Kay (SIGGRAPH '89) for point and distant lights: the reference that the
//! area-lit cone-shell model is compared against (docs/model.md §1).
//! E points from the shading point toward the eye, L toward the light.

use glam::Vec3;

/// sin(T, L) = sqrt(1 − (T·L)²), in the cancellation-free form.
#[inline]
pub fn diffuse(t: Vec3, l: Vec3) -> f32 {
    let c = t.dot(l).clamp(-1.0, 1.0);
    ((1.0 - c) * (1.0 + c)).max(0.0).sqrt()
}

/// [sin(T,L) sin(T,E) − (T·L)(T·E)]^p, clamped at 0: peaks on the mirror cone
/// T·L = −T·E.
#[inline]
pub fn specular(t: Vec3, l: Vec3, e: Vec3, exponent: f32) -> f32 {
    let tl = t.dot(l).clamp(-1.0, 1.0);
    let te = t.dot(e).clamp(-1.0, 1.0);
    let c = diffuse(t, l) * diffuse(t, e) - tl * te;
    c.max(0.0).powf(exponent)
}

/// ∫ specular(T, ω, E, p) dω over the sphere, for T·E = `cos_te`: with θ the
/// angle of ω from T and θm = π − θ_E the mirror angle, the lobe is
/// cos^p(θ − θm) where |θ − θm| < π/2, so
///
/// ```text
/// ∫ = 2π ∫ cos^p(x) sin(θm + x) dx   over x ∈ [max(−π/2, −θm), min(π/2, π − θm)]
/// ```
///
/// by the midpoint rule in f64, fine enough for the lobe's width at any p the
/// presets allow (2048 points over at most π: a lobe of p = 10⁴ is 0.02 rad at
/// half maximum, 13 points across).
pub fn specular_integral(cos_te: f32, exponent: f32) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    let theta_m = PI - (cos_te.clamp(-1.0, 1.0) as f64).acos();
    let (lo, hi) = ((-FRAC_PI_2).max(-theta_m), FRAC_PI_2.min(PI - theta_m));
    let n = 2048;
    let dx = (hi - lo) / n as f64;
    let p = exponent as f64;
    (0..n)
        .map(|i| {
            let x = lo + (i as f64 + 0.5) * dx;
            x.cos().max(0.0).powf(p) * (theta_m + x).sin().max(0.0)
        })
        .sum::<f64>()
        * dx
        * TAU
}

/// Point-lit Kajiya-Kay in the gathered model's terms. A distant light of
/// radiance r stands for a small emitter of L·Ω = π²·r: the calibration that
/// makes the cone-shell diffuse (weights normalised by ∫ sin = π²) read
/// sin(T, L)·r, exactly Kajiya-Kay's diffuse term. Under that light the other
/// terms of the gathered model read
///
/// - skin, Lambert (albedo/π)·E: albedo·π·cos·r;
/// - specular, the lobe's weight normalised by its integral: π²·r·s(L)/∫s dω.
///
/// So the point-lit reference normalises its specular lobe the same way (a
/// white furnace reads k_s in both), and its ring, whose integral grows as
/// sin θm, no longer outshines a gathered one where the ring is small.
/// `SpecularNorm` holds π²/∫s as a function of T·E for one exponent.
pub struct SpecularNorm {
    /// π²/∫s at T·E = −1 + 2k/(len − 1).
    table: Vec<f32>,
}

/// Entries of `SpecularNorm`'s table over T·E ∈ [−1, 1].
const NORM_STEPS: usize = 1025;

impl SpecularNorm {
    pub fn new(exponent: f32) -> Self {
        let pi2 = std::f64::consts::PI * std::f64::consts::PI;
        let table = (0..NORM_STEPS)
            .map(|k| {
                let c = -1.0 + 2.0 * k as f32 / (NORM_STEPS - 1) as f32;
                let integral = specular_integral(c, exponent);
                if integral > 0.0 {
                    (pi2 / integral) as f32
                } else {
                    0.0
                }
            })
            .collect();
        Self { table }
    }

    /// π²/∫s at T·E = `cos_te`, linear between the table's entries.
    pub fn at(&self, cos_te: f32) -> f32 {
        let x = (cos_te.clamp(-1.0, 1.0) + 1.0) * 0.5 * (NORM_STEPS - 1) as f32;
        let k = (x as usize).min(NORM_STEPS - 2);
        let f = x - k as f32;
        self.table[k] + (self.table[k + 1] - self.table[k]) * f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the whole lobe lies inside θ ∈ [0, π] (θm = π/2, E ⊥ T), the
    /// integral has a closed form: 2π ∫ cos^(p+1) x dx over [−π/2, π/2], which
    /// for odd p + 1 is Wallis' 2·(p)!!/(p + 1)!!.
    #[test]
    fn the_specular_integral_matches_wallis() {
        for p in [2u32, 10, 50, 100, 400] {
            let n = p + 1;
            let mut wallis = 2.0f64;
            let mut k = n;
            while k > 1 {
                wallis *= (k - 1) as f64 / k as f64;
                k -= 2;
            }
            let exact = std::f64::consts::TAU * wallis;
            let got = specular_integral(0.0, p as f32);
            assert!((got / exact - 1.0).abs() < 1e-6, "p {p}: {got} vs {exact}");
        }
    }

    /// The normalised lobe integrates to π² over the sphere for any T·E: a
    /// lat-long quadrature about T of s(T, ω, E)·π²/∫s, independent of
    /// `specular_integral`'s own substitution.
    #[test]
    fn the_normalised_specular_integrates_to_pi_squared() {
        let t = Vec3::new(0.3, 0.9, -0.2).normalize();
        let u = t.any_orthonormal_vector();
        for (k, cos_te) in [-0.95f32, -0.5, 0.0, 0.3, 0.8, 0.97]
            .into_iter()
            .enumerate()
        {
            let sin_te = (1.0 - cos_te * cos_te).sqrt();
            let e = t * cos_te + u * sin_te;
            let p = [20.0f32, 100.0, 300.0][k % 3];
            let norm = SpecularNorm::new(p);
            let sum = crate::testing::polar_quadrature(t, std::f64::consts::PI, (4000, 256), |d| {
                specular(t, d, e, p) as f64
            });
            let got = sum * norm.at(t.dot(e)) as f64;
            let pi2 = std::f64::consts::PI * std::f64::consts::PI;
            assert!(
                (got / pi2 - 1.0).abs() < 2e-3,
                "T·E {cos_te}, p {p}: {got} vs π²"
            );
        }
    }

    #[test]
    fn specular_peaks_on_the_mirror_cone() {
        let t = Vec3::Y;
        let e = Vec3::new(0.6, 0.8, 0.0);
        let mirror = Vec3::new(0.6, -0.8, 0.0);
        assert!((specular(t, mirror, e, 50.0) - 1.0).abs() < 1e-5);
        // Any direction on the cone about T at the mirror angle is a peak too.
        let ring = Vec3::new(0.0, -0.8, 0.6);
        assert!((specular(t, ring, e, 50.0) - 1.0).abs() < 1e-5);
        assert!(specular(t, e, e, 50.0) < 1e-3);
    }

    #[test]
    fn diffuse_is_the_sine_to_the_tangent() {
        assert!((diffuse(Vec3::Y, Vec3::X) - 1.0).abs() < 1e-7);
        assert_eq!(diffuse(Vec3::Y, Vec3::Y), 0.0);
        assert!((diffuse(Vec3::Y, Vec3::new(0.6, 0.8, 0.0)) - 0.6).abs() < 1e-6);
    }
}
