//! Cone-shell lobes (docs/model.md §1): bounds, sampling, weight with taper, pdf.
//! Nothing here knows about rays or scenes. The shell math runs in f64: narrow shells
//! (β → 0) would otherwise lose the ring's width to f32 rounding.

use glam::{DVec3, Vec3};

use super::sampling::Sampler;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lobe {
    Diffuse,
    Specular,
}

/// The shell θmin ≤ θ ≤ θmax about T, θ measured from T.
#[derive(Clone, Copy, Debug)]
pub struct ConeShell {
    t: DVec3,
    u: DVec3,
    v: DVec3,
    theta_mid: f64,
    cos_mid: f64,
    sin_mid: f64,
    beta: f64,
    /// cos θmax: z ranges over [z_lo, z_lo + z_span].
    z_lo: f64,
    /// sin²(β/2), the taper's denominator (1 − cos β)/2 without cancellation.
    half_beta_sin2: f64,
    /// (θmin, θmax) as read back from z_hi, z_lo, and z_hi − z_lo without
    /// cancellation: fixed per shell, and every sample, weight and density needs them
    /// (four f64 transcendentals a call when they were derived each time).
    bounds: (f64, f64),
    z_span: f64,
    /// The shell in f32 for `weight_pdf`, where it is wide enough for f32.
    wide: Option<WideShell>,
}

/// A shell at least `WideShell::MIN_BETA` wide, in f32: its weight and density
/// lose nothing visible in f32 there, and a pooled gather evaluates them for every
/// point of a pool at every ray.
#[derive(Clone, Copy, Debug)]
struct WideShell {
    t: Vec3,
    cos_mid: f32,
    sin_mid: f32,
    /// 1 / (4 sin²(β/2)).
    inv_chord: f32,
    z_lo: f32,
    inv_span: f32,
    /// 1 / (2π z_span).
    density: f32,
}

impl WideShell {
    /// Below ~1°, f32's rounding of z is no longer far below the ring's width.
    const MIN_BETA: f64 = 0.02;
}

/// One gather direction with its weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShellSample {
    pub dir: Vec3,
    /// Tapered BRDF weight w' ∈ [0, 1].
    pub weight: f32,
    /// Density of ξ1 after warping, q(x): the self-normalised estimator weighs each
    /// ray by w'/q.
    pub q: f32,
    /// Solid-angle density q / (2π (z_hi − z_lo)) of this direction: infinite for a
    /// β = 0 ring. Computed from the sample's own z, not re-derived from the f32
    /// direction, which cannot resolve a shell 1e-7 rad wide.
    pub pdf: f32,
}

impl ConeShell {
    /// `tangent`: unit T (root to tip); `eye`: unit E toward the eye (used by the
    /// specular lobe only); `blur_rad`: β, clamped into [0, π/2].
    pub fn new(lobe: Lobe, tangent: Vec3, eye: Vec3, blur_rad: f32) -> Self {
        let t = tangent.as_dvec3().normalize_or(DVec3::Z);
        let (u, v) = t.any_orthonormal_pair();
        let beta = (blur_rad as f64).clamp(0.0, std::f64::consts::FRAC_PI_2);
        let (cos_mid, sin_mid) = match lobe {
            Lobe::Diffuse => (0.0, 1.0),
            Lobe::Specular => {
                let c = (-eye.as_dvec3().dot(t)).clamp(-1.0, 1.0);
                (c, ((1.0 - c) * (1.0 + c)).max(0.0).sqrt())
            }
        };
        let theta_mid = sin_mid.atan2(cos_mid);
        let theta_min = (theta_mid - beta).max(0.0);
        let theta_max = (theta_mid + beta).min(std::f64::consts::PI);
        let (z_lo, z_hi) = (theta_max.cos(), theta_min.cos());
        let bounds = (z_hi.clamp(-1.0, 1.0).acos(), z_lo.clamp(-1.0, 1.0).acos());
        let (a, b) = bounds;
        let z_span = 2.0 * (0.5 * (a + b)).sin() * (0.5 * (b - a)).sin();
        let half_beta_sin2 = (0.5 * beta).sin().powi(2);
        Self {
            t,
            u,
            v,
            theta_mid,
            cos_mid,
            sin_mid,
            beta,
            z_lo,
            half_beta_sin2,
            bounds,
            z_span,
            wide: (beta >= WideShell::MIN_BETA && z_span > 0.0).then(|| WideShell {
                t: t.as_vec3(),
                cos_mid: cos_mid as f32,
                sin_mid: sin_mid as f32,
                inv_chord: (0.25 / half_beta_sin2) as f32,
                z_lo: z_lo as f32,
                inv_span: (1.0 / z_span) as f32,
                density: (1.0 / (std::f64::consts::TAU * z_span)) as f32,
            }),
        }
    }

    pub fn theta_mid(&self) -> f64 {
        self.theta_mid
    }

    /// (θmin, θmax).
    pub fn bounds(&self) -> (f64, f64) {
        self.bounds
    }

    /// Height of the shell in z = cos θ, computed without cancellation.
    pub fn z_span(&self) -> f64 {
        self.z_span
    }

    /// The shell's axis T.
    pub fn tangent(&self) -> Vec3 {
        self.t.as_vec3()
    }

    /// Whether some direction within `radius` of unit `dir` has weight: the cap's
    /// angles from T span θ_dir ± radius, and the shell's weight is positive on the
    /// open interval of its bounds.
    pub fn reaches_cap(&self, dir: Vec3, radius: f64) -> bool {
        let d = dir.as_dvec3();
        let theta = theta_of(d.dot(self.t).clamp(-1.0, 1.0), d, self.t);
        let (lo, hi) = self.bounds();
        theta - radius < hi && theta + radius > lo
    }

    /// Untapered weight cos(θ − θmid) = z cos θmid + sqrt(1 − z²) sin θmid.
    pub fn raw_weight(&self, z: f64) -> f64 {
        z * self.cos_mid + ((1.0 - z) * (1.0 + z)).max(0.0).sqrt() * self.sin_mid
    }

    /// w' = (cos Δ − cos β)/(1 − cos β) = sin((β+Δ)/2) sin((β−Δ)/2) / sin²(β/2), Δ = θ − θmid:
    /// 0 at the shell's edge, 1 in its middle. β = 0 is the limit: a delta ring, w' = 1.
    pub fn taper(&self, theta: f64) -> f64 {
        if self.half_beta_sin2 <= 0.0 {
            return 1.0;
        }
        let d = theta - self.theta_mid;
        let w = (0.5 * (self.beta + d)).sin() * (0.5 * (self.beta - d)).sin() / self.half_beta_sin2;
        w.clamp(0.0, 1.0)
    }

    /// The taper at the direction (cos θ, sin θ) = (z, r), without a transcendental:
    /// sin²(Δ/2) is a quarter of the squared chord from (cos θmid, sin θmid), so
    /// w' = 1 − sin²(Δ/2)/sin²(β/2). The chord's terms are differences of nearby
    /// numbers only as far as Δ itself is small, so in f64 it keeps the width of a
    /// shell far narrower than f32 can resolve. Unclamped: negative outside the shell.
    #[inline]
    fn taper_unclamped(&self, z: f64, r: f64) -> f64 {
        let (dz, dr) = (z - self.cos_mid, r - self.sin_mid);
        1.0 - 0.25 * (dz * dz + dr * dr) / self.half_beta_sin2
    }

    /// ∫ w' dω over the shell: 2π ∫ taper(θ) sin θ dθ on [θmin, θmax]. In closed
    /// form, (1 − cos β)·∫ = [θ sin θm / 2 − cos(2θ − θm)/4 + cos β cos θ] between
    /// the bounds; its terms cancel to O(β³), so below β = 0.05 (relative rounding
    /// ~1e-12 there) it is integrated by 12-point Gauss–Legendre instead, exact for
    /// this smooth integrand to far below that. Zero for a ring of no width.
    pub fn weight_integral(&self) -> f64 {
        let (lo, hi) = self.bounds();
        if self.z_span() <= 0.0 || hi <= lo {
            return 0.0;
        }
        if self.beta < 0.05 {
            return self.weight_integral_quadrature();
        }
        let (sin_m, cos_m) = (self.sin_mid, self.cos_mid);
        let cos_b = self.beta.cos();
        let f = |th: f64| {
            let (s2, c2) = (2.0 * th).sin_cos();
            // cos(2θ − θm) = cos 2θ cos θm + sin 2θ sin θm.
            0.5 * th * sin_m - 0.25 * (c2 * cos_m + s2 * sin_m) + cos_b * th.cos()
        };
        std::f64::consts::TAU * (f(hi) - f(lo)) / (1.0 - cos_b)
    }

    /// `weight_integral` by Gauss–Legendre, for narrow shells (and the test that
    /// checks the closed form).
    pub fn weight_integral_quadrature(&self) -> f64 {
        const X: [f64; 6] = [
            0.125_233_408_511_468_9,
            0.367_831_498_998_180_2,
            0.587_317_954_286_617_4,
            0.769_902_674_194_304_7,
            0.904_117_256_370_474_9,
            0.981_560_634_246_719_3,
        ];
        const W: [f64; 6] = [
            0.249_147_045_813_402_8,
            0.233_492_536_538_354_8,
            0.203_167_426_723_065_9,
            0.160_078_328_543_346_2,
            0.106_939_325_995_318_4,
            0.047_175_336_386_511_8,
        ];
        let (lo, hi) = self.bounds();
        if self.z_span() <= 0.0 || hi <= lo {
            return 0.0;
        }
        let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        let f = |theta: f64| self.taper(theta) * theta.sin();
        let sum: f64 = X
            .iter()
            .zip(W)
            .map(|(x, w)| w * (f(mid - half * x) + f(mid + half * x)))
            .sum();
        std::f64::consts::TAU * half * sum
    }

    /// Weight of a direction (zero outside the shell).
    pub fn weight(&self, dir: Vec3) -> f32 {
        let d = dir.as_dvec3();
        let z = d.dot(self.t).clamp(-1.0, 1.0);
        if self.half_beta_sin2 > 0.0 {
            // |θ − θmid| > β exactly where the taper is negative, and θmin, θmax
            // only clip that to [0, π], where θ lies anyway.
            let r = (d - self.t * z).length();
            return self.taper_unclamped(z, r).clamp(0.0, 1.0) as f32;
        }
        // A ring of no width: on it (to rounding) or not.
        let (lo, hi) = self.bounds();
        let theta = theta_of(z, d, self.t);
        if theta < lo - 1e-12 || theta > hi + 1e-12 {
            return 0.0;
        }
        1.0
    }

    /// `weight` and `pdf` of one direction at once: in f32 for a wide shell (one
    /// projection on T, the chord form of the taper), else as the two calls.
    #[inline]
    pub fn weight_pdf(&self, sampler: &Sampler, dir: Vec3) -> (f32, f32) {
        let Some(w) = &self.wide else {
            return (self.weight(dir), self.pdf(sampler, dir));
        };
        let z = dir.dot(w.t).clamp(-1.0, 1.0);
        let r = (dir - w.t * z).length();
        let (dz, dr) = (z - w.cos_mid, r - w.sin_mid);
        let weight = (1.0 - (dz * dz + dr * dr) * w.inv_chord).clamp(0.0, 1.0);
        let x = (z - w.z_lo) * w.inv_span;
        let pdf = if (-1e-6..=1.0 + 1e-6).contains(&x) {
            sampler.pdf_f32(x.clamp(0.0, 1.0)) * w.density
        } else {
            0.0
        };
        (weight, pdf)
    }

    /// Solid-angle density of a direction sampled with `sampler` (infinite for a
    /// β = 0 ring, zero outside the shell).
    pub fn pdf(&self, sampler: &Sampler, dir: Vec3) -> f32 {
        let z = dir.as_dvec3().dot(self.t).clamp(-1.0, 1.0);
        let span = self.z_span();
        if span <= 0.0 {
            return f32::INFINITY;
        }
        let x = (z - self.z_lo) / span;
        if !(-1e-9..=1.0 + 1e-9).contains(&x) {
            return 0.0;
        }
        (sampler.pdf(x.clamp(0.0, 1.0)) / (std::f64::consts::TAU * span)) as f32
    }

    /// Direction from (ξ1, ξ2): ξ1 warped by the sampler picks z uniformly-in-solid-
    /// angle across the shell, ξ2 the azimuth.
    pub fn sample(&self, sampler: &Sampler, xi1: f32, xi2: f32) -> ShellSample {
        let x = sampler.sample(xi1 as f64);
        let span = self.z_span();
        let z = (self.z_lo + x * span).clamp(-1.0, 1.0);
        let r = ((1.0 - z) * (1.0 + z)).max(0.0).sqrt();
        let phi = std::f64::consts::TAU * xi2 as f64;
        let (sin_phi, cos_phi) = phi.sin_cos();
        let d = self.u * (r * cos_phi) + self.v * (r * sin_phi) + self.t * z;
        let weight = if self.half_beta_sin2 > 0.0 {
            self.taper_unclamped(z, r).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let q = sampler.pdf(x);
        ShellSample {
            dir: d.normalize_or(self.t).as_vec3(),
            weight: weight as f32,
            q: q as f32,
            pdf: if span > 0.0 {
                (q / (std::f64::consts::TAU * span)) as f32
            } else {
                f32::INFINITY
            },
        }
    }
}

/// θ of a unit direction from T, well conditioned near the poles (atan2 of the
/// perpendicular length, not acos).
fn theta_of(z: f64, d: DVec3, t: DVec3) -> f64 {
    (d - t * z).length().atan2(z)
}

/// The talk's taper as printed, w + cos β/(cos β − 1)·(1 − w), in f32: kept only so a
/// test can show it losing its digits at small β.
pub fn naive_taper_f32(w: f32, beta: f32) -> f32 {
    let c = beta.cos();
    w + c / (c - 1.0) * (1.0 - w)
}

/// Half-maximum width match of a Kajiya-Kay exponent p to a blur angle β:
/// cos β = 2·2^(−1/p) − 1 (p = 100 gives β ≈ 9.5°).
pub fn blur_rad_for_exponent(p: f32) -> f32 {
    (2.0 * 2f32.powf(-1.0 / p) - 1.0).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::shading::sampling::TALK_RAISE;
    use crate::testing::random_unit;
    use crate::testing::{chi2, chi2_quantile, z_upper};

    /// The f32 `weight_pdf` of a wide shell agrees with `weight` and `pdf` to
    /// f32 rounding (1e-4 of the peak weight, 1e-3 of the density plus 1e-3 of
    /// its peak near the ring's ends), over random directions, both lobes, every
    /// sampler and β from 1.2° to 90°; a narrow shell returns the two calls.
    #[test]
    fn weight_pdf_matches_weight_and_pdf() {
        let mut rng = Rng::new(77);
        for sampler in samplers() {
            for (lobe, beta_deg) in [
                (Lobe::Diffuse, 90.0),
                (Lobe::Diffuse, 30.0),
                (Lobe::Specular, 12.0),
                (Lobe::Specular, 1.2),
                (Lobe::Specular, 0.5),
            ] {
                let t = random_unit(&mut rng);
                let eye = random_unit(&mut rng);
                let shell = ConeShell::new(lobe, t, eye, (beta_deg as f32).to_radians());
                let peak = (0..200)
                    .map(|_| shell.pdf(&sampler, random_unit(&mut rng)))
                    .fold(0.0f32, f32::max);
                for _ in 0..20_000 {
                    let d = random_unit(&mut rng);
                    let (w, p) = shell.weight_pdf(&sampler, d);
                    let (w0, p0) = (shell.weight(d), shell.pdf(&sampler, d));
                    assert!(
                        (w - w0).abs() < 1e-4,
                        "{lobe:?} β {beta_deg}: weight {w} vs {w0}"
                    );
                    assert!(
                        (p - p0).abs() <= 1e-3 * (p0 + peak),
                        "{lobe:?} β {beta_deg} {sampler:?}: pdf {p} vs {p0}"
                    );
                }
            }
        }
    }

    fn samplers() -> [Sampler; 3] {
        [
            Sampler::Uniform,
            Sampler::RaisedTriangle { raise: TALK_RAISE },
            Sampler::Semicircle,
        ]
    }

    #[test]
    fn diffuse_shell_at_90_deg_is_the_whole_sphere_with_kajiya_kay_weight() {
        let mut rng = Rng::new(1);
        for _ in 0..200 {
            let t = random_unit(&mut rng);
            let shell = ConeShell::new(
                Lobe::Diffuse,
                t,
                random_unit(&mut rng),
                std::f32::consts::FRAC_PI_2,
            );
            let (lo, hi) = shell.bounds();
            assert!(lo.abs() < 1e-12 && (hi - std::f64::consts::PI).abs() < 1e-12);
            let l = random_unit(&mut rng);
            let kk = crate::shading::kajiya_kay::diffuse(t, l);
            assert!(
                (shell.weight(l) - kk).abs() < 1e-5,
                "{} vs {kk}",
                shell.weight(l)
            );
        }
    }

    #[test]
    fn specular_lobe_peaks_on_the_mirror_cone() {
        let mut rng = Rng::new(2);
        for _ in 0..200 {
            let t = random_unit(&mut rng);
            let e = random_unit(&mut rng);
            let shell = ConeShell::new(Lobe::Specular, t, e, 15f32.to_radians());
            // A direction on the mirror cone: T·L = −T·E.
            let (u, _) = t.any_orthonormal_pair();
            let c = -t.dot(e);
            let l = t * c + u * (1.0 - c * c).max(0.0).sqrt();
            assert!(
                (shell.weight(l) - 1.0).abs() < 1e-4,
                "weight {}",
                shell.weight(l)
            );
            // And the weight falls off either side of it.
            let off = (t * (c + 0.05).min(1.0)
                + u * (1.0 - (c + 0.05).min(1.0).powi(2)).max(0.0).sqrt())
            .normalize();
            assert!(shell.weight(off) <= shell.weight(l));
        }
    }

    #[test]
    fn cone_shell_directions_match_their_pdf_chi2() {
        // Bins over (z, φ) in the shell's frame; expected counts from the pdf integrated
        // analytically over each bin (z uniform after warping, φ uniform).
        let cases = [
            (Lobe::Diffuse, 90f32),
            (Lobe::Diffuse, 30.0),
            (Lobe::Specular, 10.0),
            (Lobe::Specular, 60.0),
        ];
        let z = z_upper(1e-4 / (cases.len() * 3) as f64);
        let mut rng = Rng::new(77);
        for (lobe, beta_deg) in cases {
            for sampler in samplers() {
                let t = random_unit(&mut rng);
                let e = random_unit(&mut rng);
                let shell = ConeShell::new(lobe, t, e, beta_deg.to_radians());
                let (nz, nphi) = (20, 8);
                let n = 100_000;
                let mut counts = vec![0.0; nz * nphi];
                let (u, v) = t.as_dvec3().any_orthonormal_pair();
                for _ in 0..n {
                    let s = shell.sample(&sampler, rng.next_f32(), rng.next_f32());
                    let d = s.dir.as_dvec3();
                    let x = ((d.dot(t.as_dvec3()) - shell.z_lo) / shell.z_span())
                        .clamp(0.0, 1.0 - 1e-12);
                    let phi = d.dot(v).atan2(d.dot(u)).rem_euclid(std::f64::consts::TAU);
                    let bi = (x * nz as f64) as usize;
                    let bj = ((phi / std::f64::consts::TAU * nphi as f64) as usize).min(nphi - 1);
                    counts[bi * nphi + bj] += 1.0;
                }
                let mut expected = Vec::new();
                for bi in 0..nz {
                    let p = sampler.cdf((bi + 1) as f64 / nz as f64)
                        - sampler.cdf(bi as f64 / nz as f64);
                    for _ in 0..nphi {
                        expected.push(n as f64 * p / nphi as f64);
                    }
                }
                let (stat, dof) = chi2(&counts, &expected);
                let limit = chi2_quantile(dof, z);
                assert!(
                    stat < limit,
                    "{lobe:?} β {beta_deg} {}: χ² {stat:.1} > {limit:.1}",
                    sampler.name()
                );
            }
        }
    }

    #[test]
    fn pdf_integrates_to_one_over_the_sphere() {
        // Quadrature over the sphere in (z, φ) of the reported solid-angle pdf.
        let t = Vec3::new(0.3, 0.5, -0.81).normalize();
        let e = Vec3::new(-0.2, 0.9, 0.1).normalize();
        for sampler in samplers() {
            let shell = ConeShell::new(Lobe::Specular, t, e, 20f32.to_radians());
            let (u, v) = t.any_orthonormal_pair();
            let (nz, nphi) = (4000, 16);
            let mut total = 0.0f64;
            for i in 0..nz {
                let z = -1.0 + 2.0 * (i as f32 + 0.5) / nz as f32;
                let r = (1.0 - z * z).sqrt();
                for j in 0..nphi {
                    let phi = std::f32::consts::TAU * (j as f32 + 0.5) / nphi as f32;
                    let d = t * z + u * (r * phi.cos()) + v * (r * phi.sin());
                    total += shell.pdf(&sampler, d) as f64
                        * (2.0 / nz as f64)
                        * (std::f64::consts::TAU / nphi as f64);
                }
            }
            assert!(
                (total - 1.0).abs() < 5e-3,
                "{}: ∫pdf = {total}",
                sampler.name()
            );
        }
    }

    fn one_minus_ulp() -> f32 {
        1.0 - f32::EPSILON / 2.0
    }

    /// Blur angles, E·T values, tangents and ξ values of the stability sweep.
    fn sweep() -> (Vec<f32>, Vec<f32>, Vec<Vec3>, Vec<f32>) {
        let betas = vec![
            0.0,
            1e-7,
            1e-3,
            0.1f32.to_radians(),
            7.5f32.to_radians(),
            45f32.to_radians(),
            89.99f32.to_radians(),
            90f32.to_radians(),
        ];
        let et = vec![-1.0, -1.0 + 1e-7, 0.0, 1.0 - 1e-7, 1.0];
        let mut tangents = vec![
            Vec3::X,
            Vec3::Y,
            Vec3::Z,
            Vec3::NEG_X,
            Vec3::NEG_Y,
            Vec3::NEG_Z,
        ];
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    tangents.push(Vec3::new(sx, sy, sz).normalize());
                }
            }
        }
        let xis = vec![0.0, 0.5, one_minus_ulp()];
        (betas, et, tangents, xis)
    }

    #[test]
    fn stability_sweep_gives_finite_unit_directions_and_bounded_weights() {
        let (betas, ets, tangents, xis) = sweep();
        let mut count = 0;
        for &beta in &betas {
            for &et in &ets {
                for &t in &tangents {
                    // An eye vector with the requested E·T exactly representable as given.
                    let (u, _) = t.any_orthonormal_pair();
                    let e = t * et + u * ((1.0 - et) * (1.0 + et)).max(0.0).sqrt();
                    for lobe in [Lobe::Diffuse, Lobe::Specular] {
                        let shell = ConeShell::new(lobe, t, e, beta);
                        for sampler in samplers()
                            .into_iter()
                            .chain([Sampler::RaisedTriangle { raise: 0.01 }])
                        {
                            for &x1 in &xis {
                                for &x2 in &xis {
                                    let s = shell.sample(&sampler, x1, x2);
                                    assert!(
                                        s.dir.is_finite() && (s.dir.length() - 1.0).abs() < 1e-5,
                                        "{lobe:?} β {beta} E·T {et} T {t}: {:?}",
                                        s.dir
                                    );
                                    assert!(
                                        s.weight.is_finite() && (0.0..=1.0).contains(&s.weight)
                                    );
                                    assert!(s.q.is_finite() && s.q >= 0.0);
                                    assert!(
                                        !shell.pdf(&sampler, s.dir).is_nan() && !s.pdf.is_nan()
                                    );
                                    // The semicircle's density is zero exactly at its ends (ξ = 0 and
                                    // 1 − ulp), where the estimator skips the ray (q = 0).
                                    let at_end = sampler == Sampler::Semicircle
                                        && (x1 == 0.0 || x1 == one_minus_ulp());
                                    if s.weight > 0.0 && !at_end {
                                        assert!(s.pdf > 0.0, "{lobe:?} β {beta} E·T {et} ξ {x1}: pdf {} with weight {}", s.pdf, s.weight);
                                    }
                                    count += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(count > 10_000);
    }

    #[test]
    fn blur_zero_is_a_delta_ring_not_a_division_by_zero() {
        let t = Vec3::Y;
        let e = Vec3::new(0.6, 0.8, 0.0);
        let shell = ConeShell::new(Lobe::Specular, t, e, 0.0);
        let mut rng = Rng::new(4);
        for _ in 0..100 {
            let s = shell.sample(&Sampler::Uniform, rng.next_f32(), rng.next_f32());
            // Every direction on the mirror ring T·L = −T·E = −0.8, with full weight.
            assert!((s.dir.dot(t) + 0.8).abs() < 1e-6);
            assert_eq!(s.weight, 1.0);
        }
        assert_eq!(
            shell.pdf(&Sampler::Uniform, Vec3::new(0.6, -0.8, 0.0)),
            f32::INFINITY
        );
    }

    #[test]
    fn taper_stays_finite_as_blur_goes_to_zero_and_the_naive_form_does_not_keep_its_digits() {
        // Across the shell, Δ ∈ [−β, β]: the exact taper is (cos Δ − cos β)/(1 − cos β),
        // evaluated here in f64 from the closed form 1 − (Δ/β)² + O(β²).
        for beta in [1e-2f64, 1e-3, 1e-4, 1e-5, 1e-7] {
            let shell = ConeShell::new(Lobe::Specular, Vec3::X, Vec3::Z, beta as f32);
            let b = shell.beta;
            let (mut safe_err, mut naive_err) = (0.0f64, 0.0f64);
            for i in 0..=100 {
                let d = b * (i as f64 / 50.0 - 1.0);
                let exact = (0.5 * (b + d)).sin() * (0.5 * (b - d)).sin() / (0.5 * b).sin().powi(2);
                let reference = 1.0 - (d / b).powi(2);
                assert!(
                    (exact - reference).abs() < b * b,
                    "closed forms disagree at β {b}"
                );
                safe_err = safe_err.max((shell.taper(shell.theta_mid() + d) - exact).abs());
                let naive = naive_taper_f32(d.cos() as f32, b as f32) as f64;
                naive_err = naive_err.max(if naive.is_finite() {
                    (naive - exact).abs()
                } else {
                    f64::INFINITY
                });
            }
            // θ = θmid + Δ carries θ's own rounding (2e-16 near π/2): relative to β = 1e-7
            // that is 2e-9, so allow 1e-8.
            assert!(safe_err < 1e-8, "β {b}: safe form off by {safe_err}");
            // The chord form that sampling and `weight` use, at (cos θ, sin θ), for
            // shells about the equator and next to the pole.
            let near_pole = Vec3::new(-1.0, 0.0, 0.02).normalize();
            for eye in [Vec3::Z, near_pole] {
                let shell = ConeShell::new(Lobe::Specular, Vec3::X, eye, beta as f32);
                let mut chord_err = 0.0f64;
                for i in 0..=100 {
                    let d = b * (i as f64 / 50.0 - 1.0);
                    let theta = shell.theta_mid() + d;
                    let exact = shell.taper(theta);
                    let chord = shell
                        .taper_unclamped(theta.cos(), theta.sin())
                        .clamp(0.0, 1.0);
                    chord_err = chord_err.max((chord - exact).abs());
                }
                assert!(
                    chord_err < 1e-8,
                    "β {b}, eye {eye}: chord form off by {chord_err}"
                );
            }
            if beta <= 1e-3 {
                assert!(
                    naive_err > 0.01,
                    "β {b}: naive form should have lost its digits (error {naive_err})"
                );
            }
        }
    }

    #[test]
    fn exponent_100_matches_about_nine_and_a_half_degrees() {
        let beta = blur_rad_for_exponent(100.0).to_degrees();
        assert!((beta - 9.5).abs() < 0.1, "{beta}");
        // The matched widths agree: where cos^p falls to one half, so does the taper.
        for p in [20.0f32, 100.0, 500.0] {
            let half_delta = (2f64.powf(-1.0 / p as f64)).acos();
            let shell = ConeShell::new(Lobe::Specular, Vec3::X, Vec3::Z, blur_rad_for_exponent(p));
            let w = shell.taper(shell.theta_mid() + half_delta);
            assert!((w - 0.5).abs() < 1e-3, "p {p}: taper {w}");
        }
    }
}
