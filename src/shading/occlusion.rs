//! Volumetric occlusion (docs/model.md §4, after Neulander's SIGGRAPH 2004 sketch): the
//! shading point sits in a virtual unit sphere at height h ∈ [0, 1] along the
//! occlusion normal N_O; a gather ray L leaves it after
//!
//! ```text
//! d = −h c + sqrt(1 − h²(1 − c²)),   c = N_O·L
//! ```
//!
//! and is attenuated by V = exp(−ρ d). Gather rays never touch hair geometry here.

use glam::Vec3;

/// Distance to the unit sphere's surface, in the cancellation-free form: for c > 0
/// the root is rewritten as (1 − h²) / (h c + sqrt(1 − h²(1 − c²))), which keeps its
/// digits as h → 1, c → 1 where the naive difference cancels.
#[inline]
pub fn distance(h: f32, c: f32) -> f32 {
    let h = if h.is_nan() { 0.0 } else { h.clamp(0.0, 1.0) };
    let c = if c.is_nan() { 0.0 } else { c.clamp(-1.0, 1.0) };
    let one_minus_h2 = (1.0 - h) * (1.0 + h);
    // 1 − h²(1 − c²) = (1 − h²) + h²c²: a sum of non-negative terms, no cancellation.
    let s = (one_minus_h2 + h * h * c * c).max(0.0).sqrt();
    if c > 0.0 {
        let den = h * c + s;
        if den > 0.0 {
            one_minus_h2 / den
        } else {
            1.0
        }
    } else {
        -h * c + s
    }
}

/// The naive form, kept so a test can show what the safe one buys.
pub fn distance_naive(h: f32, c: f32) -> f32 {
    -h * c + (1.0 - h * h * (1.0 - c * c)).max(0.0).sqrt()
}

/// V_vol = exp(−ρ d) for a ray `dir` from a point at height `h` over normal `n_o`.
/// ρ = 0 gives exactly 1; ρ → ∞ gives 0 (and 1 where d = 0), never NaN.
#[inline]
pub fn visibility(rho: f32, h: f32, n_o: Vec3, dir: Vec3) -> f32 {
    if rho == 0.0 {
        return 1.0;
    }
    let d = distance(h, n_o.dot(dir));
    if d <= 0.0 {
        return 1.0;
    }
    (-(rho * d)).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_of_the_distance() {
        // At the top of the coat looking straight out: no fur left.
        assert_eq!(distance(1.0, 1.0), 0.0);
        // At the skin: the centre of the unit sphere, distance 1 in every direction.
        for c in [-1.0, -0.3, 0.0, 0.5, 1.0] {
            assert!((distance(0.0, c) - 1.0).abs() < 1e-7);
        }
        // Straight into the skin: through the whole sphere below, 1 + h.
        for h in [0.0f32, 0.25, 0.5, 0.9, 1.0] {
            assert!((distance(h, -1.0) - (1.0 + h)).abs() < 1e-6, "h {h}");
        }
        // Sideways: sqrt(1 − h²).
        assert!((distance(0.6, 0.0) - 0.8).abs() < 1e-6);
    }

    #[test]
    fn distance_agrees_with_f64_everywhere_and_beats_the_naive_form_near_the_top() {
        let exact = |h: f64, c: f64| -h * c + (1.0 - h * h * (1.0 - c * c)).sqrt();
        let (mut worst_naive, mut worst_safe) = (0.0f64, 0.0f64);
        for i in 0..=200 {
            for j in 0..=200 {
                let h = i as f32 / 200.0;
                let c = -1.0 + 2.0 * j as f32 / 200.0;
                let e = exact(h as f64, c as f64);
                let safe = distance(h, c) as f64;
                assert!(
                    (safe - e).abs() <= 1e-6 * e.max(1e-6) + 1e-7,
                    "h {h} c {c}: {safe} vs {e}"
                );
            }
        }
        // Near h → 1, c → 1 the true distance is tiny and the naive form cancels.
        for k in 1..8 {
            let eps = 10f32.powi(-k);
            // Off-grid offsets, so the f32 rounding of h and c is not symmetric.
            let (h, c) = (1.0 - 0.731 * eps, 1.0 - 1.37 * eps);
            let e = exact(h as f64, c as f64);
            let safe = distance(h, c) as f64;
            let naive = distance_naive(h, c) as f64;
            worst_safe = worst_safe.max((safe - e).abs() / e);
            worst_naive = worst_naive.max((naive - e).abs() / e);
        }
        // d ≈ 1 − h here, so the naive difference of two numbers near 1 keeps only
        // ulp(1)/d of relative precision; the safe quotient keeps f32's full precision.
        assert!(
            worst_safe < 2e-6,
            "safe form: worst relative error {worst_safe}"
        );
        assert!(
            worst_naive > 5e-5 && worst_naive > 20.0 * worst_safe,
            "the naive form should lose digits: {worst_naive} vs safe {worst_safe}"
        );
    }

    #[test]
    fn visibility_limits_and_monotone_in_rho() {
        let n = Vec3::Y;
        let dirs = [Vec3::Y, Vec3::NEG_Y, Vec3::X, Vec3::new(0.6, 0.8, 0.0)];
        for &h in &[0.0f32, 0.3, 0.99, 1.0] {
            for &d in &dirs {
                assert_eq!(visibility(0.0, h, n, d), 1.0, "ρ = 0 is exactly 1");
                let mut last = 1.0;
                for rho in [0.1f32, 0.5, 1.0, 2.0, 8.0, 100.0, 1e30, f32::INFINITY] {
                    let v = visibility(rho, h, n, d);
                    assert!(
                        v.is_finite() && (0.0..=1.0).contains(&v),
                        "ρ {rho} h {h}: {v}"
                    );
                    assert!(v <= last, "V must not grow with ρ");
                    last = v;
                }
            }
        }
        assert_eq!(visibility(1e30, 0.5, n, Vec3::X), 0.0);
        // Non-finite geometry never makes NaN.
        assert!(!visibility(1.0, f32::NAN, n, Vec3::X).is_nan());
        assert!(!visibility(1.0, 0.5, Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X).is_nan());
    }
}
