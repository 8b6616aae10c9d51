//! The gather estimator (MODEL.md §2): reflected radiance of a lobe is the weighted
//! mean of incident radiance over its cone-shell, self-normalised,
//!
//! ```text
//! L = Σ (w'_i / p_i) V_i L_i / Σ (w'_i / p_i)
//! ```
//!
//! kept as running sums so each progressive pass only adds to them. A uniform white
//! environment with no occlusion gives exactly 1 per lobe for any β, E and T.
//! Incident radiance comes from a closure, so nothing here traces rays.

use glam::Vec3;

use super::cone_shell::ConeShell;
use super::sampling::Sampler;
use crate::rng::Rng;
use crate::scene::env_sampling::EnvSampler;

/// Running sums of one lobe at one shading point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LobeSum {
    /// Σ w'/q.
    pub weight: f32,
    /// Σ (w'/q)·V·L.
    pub radiance: Vec3,
    /// Passes gathered into these sums: progressive rendering brings every shading
    /// point to the same count, and a reset point catches up first.
    pub passes: u32,
}

impl LobeSum {
    #[inline]
    pub fn add(&mut self, w: f32, l: Vec3) {
        self.weight += w;
        self.radiance += w * l;
    }

    /// The estimate so far (zero before any weight has arrived).
    pub fn mean(&self) -> Vec3 {
        if self.weight > 0.0 {
            self.radiance / self.weight
        } else {
            Vec3::ZERO
        }
    }
}

/// Adds n gather rays of `shell` to `sum`. `incident(dir)` returns V·L along dir.
/// Returns the rays traced (directions of no weight are not).
pub fn gather_lobe(
    shell: &ConeShell,
    sampler: &Sampler,
    n: u32,
    rng: &mut Rng,
    scratch: &mut Vec<(f32, f32)>,
    incident: impl FnMut(Vec3) -> Vec3,
    sum: &mut LobeSum,
) -> u32 {
    gather_lobe_mis(shell, sampler, None, n, rng, scratch, incident, sum)
}

/// As `gather_lobe`, and with an environment sampler half the rays are drawn from
/// it instead, each ray's weight w'/(n_s·p_s + n_e·p_e) (the balance heuristic over
/// both techniques, solid-angle densities): the numerator is then an unbiased MIS
/// estimate of ∫w'VL, and the denominator is ∫w' itself (`weight_integral`), not
/// its estimate. Self-normalising here would undo what MIS buys: with a bright
/// sun, the environment's rays go to the sun and estimate ∫w' poorly, and the
/// noisy denominator both adds noise and biases the ratio (measured: +7% at 8
/// rays). Narrow shells get the environment's rays too: on paper.toml 86% of them
/// miss the 12° specular shell (and are not traced), yet keeping those shells to
/// their own rays measured worse (noise 0.0761 against 0.0729 at 8 passes), since
/// the ones that land find the sun's glints. A ring of zero width (no density) or
/// a single ray keeps to the shell alone, self-normalised. A point sees the same choice every pass:
/// n, the shell and the environment are fixed per point.
#[allow(clippy::too_many_arguments)]
pub fn gather_lobe_mis(
    shell: &ConeShell,
    sampler: &Sampler,
    env: Option<&EnvSampler>,
    n: u32,
    rng: &mut Rng,
    scratch: &mut Vec<(f32, f32)>,
    mut incident: impl FnMut(Vec3) -> Vec3,
    sum: &mut LobeSum,
) -> u32 {
    let mut traced = 0;
    // The integral is needed (and paid for) only where the environment is sampled.
    let mis = env
        .filter(|_| n >= 2)
        .map(|e| (e, shell.weight_integral()))
        .filter(|(_, integral)| *integral > 0.0);
    if let Some((env, integral)) = mis {
        let n_env = n / 2;
        let n_shell = n - n_env;
        let (ns, ne) = (n_shell as f32, n_env as f32);
        crate::rng::stratified_2d(n_shell, rng, scratch);
        for &(x1, x2) in scratch.iter() {
            let s = shell.sample(sampler, x1, x2);
            if s.weight <= 0.0 || !(s.pdf > 0.0 && s.pdf.is_finite()) {
                continue;
            }
            let w = s.weight / (ns * s.pdf + ne * env.pdf(s.dir));
            sum.radiance += w * incident(s.dir);
            traced += 1;
        }
        crate::rng::stratified_2d(n_env, rng, scratch);
        for &(x1, x2) in scratch.iter() {
            let (dir, pe) = env.sample(x1, x2);
            let weight = shell.weight(dir);
            if weight <= 0.0 {
                // Outside the shell: no weight, so no ray.
                continue;
            }
            let w = weight / (ns * shell.pdf(sampler, dir) + ne * pe);
            if w.is_finite() && w > 0.0 {
                sum.radiance += w * incident(dir);
                traced += 1;
            }
        }
        sum.weight += integral as f32;
        sum.passes += 1;
        return traced;
    }
    // Stratified (ξ1, ξ2): a pass of n rays covers the shell evenly in both.
    crate::rng::stratified_2d(n, rng, scratch);
    for &(x1, x2) in scratch.iter() {
        let s = shell.sample(sampler, x1, x2);
        if s.weight <= 0.0 || s.q <= 0.0 {
            // The ray carries no weight: the estimate is the same without tracing it.
            continue;
        }
        sum.add(s.weight / s.q, incident(s.dir));
        traced += 1;
    }
    sum.passes += 1;
    traced
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::cone_shell::Lobe;
    use crate::shading::sampling::tests::random_unit;
    use crate::shading::sampling::TALK_RAISE;

    const SAMPLERS: [Sampler; 4] = [
        Sampler::Uniform,
        Sampler::RaisedTriangle { raise: TALK_RAISE },
        Sampler::RaisedTriangle { raise: 0.3 },
        Sampler::Semicircle,
    ];

    #[test]
    fn white_furnace_gives_kd_plus_ks_for_every_blur() {
        let mut rng = Rng::new(10);
        let mut scratch = Vec::new();
        let (kd, ks) = (0.6f32, 0.3f32);
        for _ in 0..300 {
            let t = random_unit(&mut rng);
            let e = random_unit(&mut rng);
            let beta_d = rng.next_f32() * std::f32::consts::FRAC_PI_2;
            let beta_s = rng.next_f32() * std::f32::consts::FRAC_PI_2;
            for sampler in SAMPLERS {
                let mut d = LobeSum::default();
                let mut s = LobeSum::default();
                let n = 1 + rng.below(16);
                gather_lobe(
                    &ConeShell::new(Lobe::Diffuse, t, e, beta_d),
                    &sampler,
                    n,
                    &mut rng,
                    &mut scratch,
                    |_| Vec3::ONE,
                    &mut d,
                );
                gather_lobe(
                    &ConeShell::new(Lobe::Specular, t, e, beta_s),
                    &sampler,
                    n,
                    &mut rng,
                    &mut scratch,
                    |_| Vec3::ONE,
                    &mut s,
                );
                let c = kd * d.mean() + ks * s.mean();
                // A weighted mean of ones is one up to rounding: a few ulps of kd + ks.
                assert!(
                    (c - Vec3::splat(kd + ks)).abs().max_element() < 4.0 * f32::EPSILON,
                    "{c} for β {beta_d}/{beta_s}"
                );
            }
        }
    }

    /// Reference value of the lobe integral ∫w' L dω / ∫w' dω by quadrature over the
    /// shell in (θ, φ), fine enough that its error is far below the tolerance.
    fn quadrature(shell: &ConeShell, t: Vec3, radiance: impl Fn(Vec3) -> Vec3) -> Vec3 {
        let (lo, hi) = shell.bounds();
        let (u, v) = t.any_orthonormal_pair();
        let (nt, np) = (600, 600);
        let mut num = glam::DVec3::ZERO;
        let mut den = 0.0f64;
        for i in 0..nt {
            let theta = lo + (hi - lo) * (i as f64 + 0.5) / nt as f64;
            let jac = theta.sin();
            let w = shell.taper(theta) * jac;
            for j in 0..np {
                let phi = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
                let d = (t.as_dvec3() * theta.cos()
                    + (u.as_dvec3() * phi.cos() + v.as_dvec3() * phi.sin()) * theta.sin())
                .as_vec3();
                num += radiance(d).as_dvec3() * w;
                den += w;
            }
        }
        (num / den).as_vec3()
    }

    #[test]
    fn estimates_agree_with_quadrature_for_a_non_uniform_environment() {
        // A smooth sky with a bright band; every sampler must be unbiased for it.
        let env = |d: Vec3| {
            Vec3::new(
                1.0 + 3.0 * d.y.max(0.0).powi(2),
                0.5 + d.x * d.x,
                0.2 + (4.0 * d.z).sin().abs(),
            )
        };
        let mut rng = Rng::new(99);
        let mut scratch = Vec::new();
        let cases = [
            (Lobe::Diffuse, 90f32),
            (Lobe::Diffuse, 40.0),
            (Lobe::Specular, 12.0),
            (Lobe::Specular, 45.0),
        ];
        for (lobe, beta_deg) in cases {
            let t = Vec3::new(0.2, 0.9, 0.3).normalize();
            let e = Vec3::new(0.7, -0.1, 0.7).normalize();
            let shell = ConeShell::new(lobe, t, e, beta_deg.to_radians());
            let exact = quadrature(&shell, t, env);
            for sampler in SAMPLERS {
                // R independent batches of N rays; the batch means' spread gives the
                // standard error. The ratio estimator's O(1/N) bias is ~1e-4 here, far
                // below 5 standard errors.
                let (batches, n) = (48, 2048);
                let (mean, se, _) = batch_stats(batches, || {
                    let mut sum = LobeSum::default();
                    gather_lobe(&shell, &sampler, n, &mut rng, &mut scratch, env, &mut sum);
                    sum.mean()
                });
                let err = (mean - exact).abs();
                assert!(
                    err.cmple(5.0 * se + Vec3::splat(2e-4)).all(),
                    "{lobe:?} β {beta_deg} {}: {mean} vs {exact} (se {se})",
                    sampler.name()
                );
            }
        }
    }

    /// A sky with a small sun 200× brighter than the rest (the forest map's kind).
    fn sunny(d: Vec3) -> Vec3 {
        let sun = Vec3::new(0.3, 0.8, 0.52).normalize();
        let base = Vec3::new(0.3, 0.35, 0.4) * (0.5 + 0.5 * d.y.max(0.0));
        if d.dot(sun) > 0.995 {
            base + Vec3::splat(200.0)
        } else {
            base
        }
    }

    /// Batch means of `batches` independent n-ray gathers: (mean, standard error, variance of one batch).
    fn batch_stats(batches: usize, mut one: impl FnMut() -> Vec3) -> (Vec3, Vec3, Vec3) {
        let means: Vec<Vec3> = (0..batches).map(|_| one()).collect();
        let mean = means.iter().copied().sum::<Vec3>() / batches as f32;
        let var = means
            .iter()
            .map(|m| (*m - mean) * (*m - mean))
            .sum::<Vec3>()
            / (batches - 1) as f32;
        (
            mean,
            (var / batches as f32).max(Vec3::splat(1e-12)).powf(0.5),
            var,
        )
    }

    /// Under MIS the denominator is exact and the numerator an estimate, so a white
    /// furnace reads 1 in expectation: over 2000 gathers of 8 rays, within 5
    /// standard errors, for wide and narrow lobes and every sampler.
    #[test]
    fn env_sampling_reads_one_in_a_white_furnace_on_average() {
        let env = EnvSampler::from_fn(64, 32, sunny).unwrap();
        let mut rng = Rng::new(12);
        let mut scratch = Vec::new();
        for k in 0..12 {
            let t = random_unit(&mut rng);
            let e = random_unit(&mut rng);
            let beta = (2.0 + 7.5 * k as f32).to_radians();
            let lobe = if k % 2 == 0 {
                Lobe::Diffuse
            } else {
                Lobe::Specular
            };
            let shell = ConeShell::new(lobe, t, e, beta);
            for sampler in SAMPLERS {
                let (mean, se, _) = batch_stats(2000, || {
                    let mut sum = LobeSum::default();
                    gather_lobe_mis(
                        &shell,
                        &sampler,
                        Some(&env),
                        8,
                        &mut rng,
                        &mut scratch,
                        |_| Vec3::ONE,
                        &mut sum,
                    );
                    sum.mean()
                });
                assert!(
                    (mean.x - 1.0).abs() < 5.0 * se.x + 1e-4,
                    "β {} {}: {mean} (se {se})",
                    beta.to_degrees(),
                    sampler.name()
                );
            }
        }
    }

    #[test]
    fn the_weight_integral_matches_quadrature() {
        let mut rng = Rng::new(4);
        for _ in 0..40 {
            let t = random_unit(&mut rng);
            let e = random_unit(&mut rng);
            // Both sides of the closed form's β = 0.05 switch, and the widest shells.
            let beta = 1e-3 + rng.next_f32().powi(2) * std::f32::consts::FRAC_PI_2;
            let lobe = if rng.next_f32() < 0.5 {
                Lobe::Diffuse
            } else {
                Lobe::Specular
            };
            let shell = ConeShell::new(lobe, t, e, beta);
            let (lo, hi) = shell.bounds();
            let m = 20_000;
            let quad: f64 = (0..m)
                .map(|i| {
                    let th = lo + (hi - lo) * (i as f64 + 0.5) / m as f64;
                    shell.taper(th) * th.sin()
                })
                .sum::<f64>()
                * (hi - lo)
                / m as f64
                * std::f64::consts::TAU;
            let got = shell.weight_integral();
            assert!((got / quad - 1.0).abs() < 1e-6, "β {beta}: {got} vs {quad}");
            let gl = shell.weight_integral_quadrature();
            assert!(
                (got / gl - 1.0).abs() < 1e-9,
                "β {beta}: closed form {got} vs {gl}"
            );
        }
    }

    /// MIS with the environment is unbiased (quadrature, 5 standard errors) and,
    /// under a small sun, far less noisy than the shell's own samples.
    #[test]
    fn env_sampling_is_unbiased_and_finds_the_sun() {
        let env = EnvSampler::from_fn(256, 128, sunny).unwrap();
        let mut rng = Rng::new(77);
        let mut scratch = Vec::new();
        let t = Vec3::new(0.9, 0.1, -0.3).normalize();
        let e = Vec3::new(-0.2, 0.1, 0.97).normalize();
        for (lobe, beta_deg) in [
            (Lobe::Diffuse, 90f32),
            (Lobe::Diffuse, 40.0),
            (Lobe::Specular, 30.0),
        ] {
            let shell = ConeShell::new(lobe, t, e, beta_deg.to_radians());
            let exact = quadrature(&shell, t, sunny);
            for sampler in SAMPLERS {
                // 8 rays a batch (a few passes' worth): with the exact denominator there
                // is no ratio bias left to allow for, however few the rays.
                let (batches, n) = (4000, 8);
                let mut run = |env: Option<&EnvSampler>| {
                    batch_stats(batches, || {
                        let mut sum = LobeSum::default();
                        gather_lobe_mis(
                            &shell,
                            &sampler,
                            env,
                            n,
                            &mut rng,
                            &mut scratch,
                            sunny,
                            &mut sum,
                        );
                        sum.mean()
                    })
                };
                let (mean, se, var) = run(Some(&env));
                let (_, _, var_shell) = run(None);
                let err = (mean - exact).abs();
                assert!(
                    err.cmple(5.0 * se + Vec3::splat(1e-4)).all(),
                    "{lobe:?} β {beta_deg} {}: {mean} vs {exact} (se {se})",
                    sampler.name()
                );
                // With 4000 batches each variance is known to ~3%: a ratio under 0.5
                // is no accident.
                assert!(
                    var.x < 0.5 * var_shell.x,
                    "{lobe:?} β {beta_deg} {}: variance {} with the environment vs {} without",
                    sampler.name(),
                    var.x,
                    var_shell.x
                );
            }
        }
    }

    #[test]
    fn diffuse_shell_at_90_deg_under_one_small_light_is_kajiya_kay_diffuse() {
        // A small cap light of angular radius δ about L; black elsewhere. The cone-shell
        // diffuse estimate is ∫cap sin(T,ω) dω / π² ≈ sin(T,L)·Ω/π², so its ratio to
        // sin(T, L) must be the same constant for every T.
        let l = Vec3::new(0.3, 0.8, 0.52).normalize();
        let delta = 0.15f32;
        let cap = delta.cos();
        let omega = std::f32::consts::TAU * (1.0 - cap);
        let light = |d: Vec3| {
            if d.dot(l) >= cap {
                Vec3::ONE
            } else {
                Vec3::ZERO
            }
        };
        let mut rng = Rng::new(5);
        let mut scratch = Vec::new();
        for k in 0..6 {
            let t = Vec3::new(
                (k as f32 * 0.7).cos(),
                0.3 * k as f32 - 0.8,
                (k as f32 * 1.3).sin(),
            )
            .normalize();
            let kk = crate::shading::kajiya_kay::diffuse(t, l);
            let shell = ConeShell::new(Lobe::Diffuse, t, Vec3::Z, std::f32::consts::FRAC_PI_2);
            let (batches, n) = (32, 8192);
            let means: Vec<f32> = (0..batches)
                .map(|_| {
                    let mut sum = LobeSum::default();
                    gather_lobe(
                        &shell,
                        &Sampler::Semicircle,
                        n,
                        &mut rng,
                        &mut scratch,
                        light,
                        &mut sum,
                    );
                    sum.mean().x
                })
                .collect();
            let mean = means.iter().sum::<f32>() / batches as f32;
            let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f32>() / (batches - 1) as f32;
            let se = (var / batches as f32).sqrt();
            // The cap's own curvature: sin varies by O(δ²) across it, a relative 1% here.
            let expect = kk * omega / (std::f32::consts::PI * std::f32::consts::PI);
            assert!(
                (mean - expect).abs() < 5.0 * se + 0.012 * expect,
                "T {t}: {mean} vs {expect} (se {se})"
            );
        }
    }
}
