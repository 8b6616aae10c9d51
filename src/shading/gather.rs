//! The gather estimator (docs/model.md §2): reflected radiance of a lobe is the weighted
//! mean of incident radiance over its cone-shell, self-normalised,
//!
//! ```text
//! L = Σ (w'_i / p_i) V_i L_i / Σ (w'_i / p_i)
//! ```
//!
//! kept as running sums so each progressive pass only adds to them. A uniform white
//! environment with no occlusion gives exactly 1 per lobe for any β, E and T.
//! Incident radiance comes from a closure, so nothing here traces rays.

use std::f32::consts::PI;

use glam::Vec3;

use super::cone_shell::{ConeShell, ShellSample};
use super::sampling::Sampler;
use crate::rng::Rng;
use crate::scene::emitter_sampling::EmitterSampler;
use crate::scene::env_draws::EnvDraws;
use crate::scene::env_sampling::{EnvSampler, SunCap};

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

/// What the light-sampling estimator needs of a lobe: its samples, its weight and
/// density at any direction, and the exact integral of its weight.
pub trait GatherLobe {
    /// A direction from (ξ1, ξ2) with its weight, its ξ1 density q (the
    /// self-normalised estimator's) and its solid-angle density.
    fn sample(&self, xi1: f32, xi2: f32) -> ShellSample;
    /// Weight of a direction (zero where the lobe does not reach).
    fn weight(&self, dir: Vec3) -> f32;
    /// Solid-angle density of `sample` at a direction.
    fn pdf(&self, dir: Vec3) -> f32;
    /// `weight` and `pdf` at once, where the lobe can share their work.
    fn weight_pdf(&self, dir: Vec3) -> (f32, f32) {
        (self.weight(dir), self.pdf(dir))
    }
    /// ∫ weight dω.
    fn integral(&self) -> f64;
    /// Whether some direction of the cap has weight (else the cap gets no rays).
    fn reaches(&self, cap: &SunCap) -> bool;
}

/// A cone-shell lobe sampled by one of the ξ1 samplers.
pub struct ShellLobe<'a> {
    pub shell: &'a ConeShell,
    pub sampler: &'a Sampler,
}

impl GatherLobe for ShellLobe<'_> {
    fn sample(&self, xi1: f32, xi2: f32) -> ShellSample {
        self.shell.sample(self.sampler, xi1, xi2)
    }
    fn weight(&self, dir: Vec3) -> f32 {
        self.shell.weight(dir)
    }
    fn pdf(&self, dir: Vec3) -> f32 {
        self.shell.pdf(self.sampler, dir)
    }
    #[inline]
    fn weight_pdf(&self, dir: Vec3) -> (f32, f32) {
        self.shell.weight_pdf(self.sampler, dir)
    }
    fn integral(&self) -> f64 {
        self.shell.weight_integral()
    }
    fn reaches(&self, cap: &SunCap) -> bool {
        self.shell.reaches_cap(cap.direction, cap.radius_rad as f64)
    }
}

/// Lambert's lobe about a skin normal: weight max(0, N·L), cosine-weighted samples
/// (density cos θ / π), ∫ weight dω = π. Its estimate is the cosine-weighted mean
/// of incident radiance, E/π.
pub struct CosineLobe {
    pub normal: Vec3,
}

impl GatherLobe for CosineLobe {
    fn sample(&self, xi1: f32, xi2: f32) -> ShellSample {
        let dir = super::sampling::cosine_hemisphere(self.normal, xi1, xi2);
        let cos = dir.dot(self.normal).max(0.0);
        ShellSample {
            dir,
            weight: cos,
            // w/q = 1: every cosine-weighted ray counts the same.
            q: cos,
            pdf: cos / PI,
        }
    }
    fn weight(&self, dir: Vec3) -> f32 {
        dir.dot(self.normal).max(0.0)
    }
    fn pdf(&self, dir: Vec3) -> f32 {
        dir.dot(self.normal).max(0.0) / PI
    }
    fn integral(&self) -> f64 {
        std::f64::consts::PI
    }
    fn reaches(&self, cap: &SunCap) -> bool {
        // Some direction of the cap lies above the horizon: the angle from N to the
        // cap's nearest edge is under 90°.
        cap.direction.dot(self.normal) > -cap.radius_rad.sin()
    }
}

/// Where one shading point's (ξ1, ξ2) come from in one pass. Independent: n
/// stratified points from the pass's own stream. Low-discrepancy: the pass's n
/// points continue the point's own R2 sequence (Roberts' rank-1 Kronecker lattice
/// on the plastic number), x_k = frac(o + k·α) for k = pass·n + i, with one random
/// shift o per point and strategy (Cranley–Patterson), so every point is uniform
/// and the estimate stays unbiased, while the points of successive passes fill
/// the square's gaps instead of falling anywhere: a point's n is fixed from pass
/// to pass, so the sequence runs on without overlap.
pub struct Stream {
    key: u64,
    pass: u32,
    low_discrepancy: bool,
    rng: Rng,
}

/// 1/g and 1/g² for the plastic number g, the real root of x³ = x + 1.
const R2_ALPHA: (f64, f64) = (0.754_877_666_246_692_7, 0.569_840_290_998_053_3);

impl Stream {
    /// The stream of the item (a, b) under `seed` in `pass`: the independent one is
    /// `Rng::for_item(seed, a, b, pass)`.
    pub fn new(seed: u64, a: u64, b: u64, pass: u32, low_discrepancy: bool) -> Self {
        Self {
            key: crate::rng::stream_id(seed, a, b, u64::MAX),
            pass,
            low_discrepancy,
            rng: Rng::for_item(seed, a, b, pass as u64),
        }
    }

    /// n points of strategy `dim` for this pass.
    pub fn points(&mut self, dim: u64, n: u32, out: &mut Vec<(f32, f32)>) {
        if !self.low_discrepancy {
            crate::rng::stratified_2d(n, &mut self.rng, out);
            return;
        }
        out.clear();
        let mut shift = Rng::new(crate::rng::mix64(self.key ^ dim.wrapping_mul(0x9e37_79b9)));
        let (o1, o2) = (shift.next_f64(), shift.next_f64());
        let start = self.pass as u64 * n as u64;
        for k in start..start + n as u64 {
            let x1 = (o1 + k as f64 * R2_ALPHA.0).fract();
            let x2 = (o2 + k as f64 * R2_ALPHA.1).fract();
            // f64 → f32 may round up to 1; the samplers want [0, 1).
            out.push((unit_f32(x1), unit_f32(x2)));
        }
    }

    /// A uniform number in [0, 1) for a one-off choice.
    pub fn choice(&mut self) -> f32 {
        self.rng.next_f32()
    }
}

fn unit_f32(x: f64) -> f32 {
    (x as f32).min(1.0 - f32::EPSILON / 2.0)
}

/// The light a gather samples besides its lobe.
#[derive(Clone, Copy, Default)]
pub struct Lights<'a> {
    /// The environment's table and its sun.
    pub env: Option<&'a EnvSampler>,
    /// This pass's draws from `env`'s table (`scene::env_draws`): where present,
    /// the table's rays take them instead of sampling the table themselves.
    pub draws: Option<&'a EnvDraws>,
    /// The emitters' area sampler and the point the rays leave from.
    pub emitters: Option<(&'a EmitterSampler, Vec3)>,
}

impl<'a> Lights<'a> {
    /// The environment alone.
    pub fn env(env: Option<&'a EnvSampler>) -> Self {
        Self {
            env,
            draws: None,
            emitters: None,
        }
    }

    /// The table `table`'s ray at (ξ1, ξ2): the pass's draw of that stratum where
    /// there are draws (with the radiance along it), else the table's own sample.
    #[inline]
    pub fn table_ray(&self, table: &EnvSampler, xi1: f32, xi2: f32) -> (Vec3, f32, Option<Vec3>) {
        match self.draws {
            Some(draws) => {
                let d = draws.get(xi1, xi2);
                (d.dir, d.pdf, Some(d.radiance))
            }
            None => {
                let (dir, pdf) = table.sample(xi1, xi2);
                (dir, pdf, None)
            }
        }
    }
}

/// What one gather ray brings back: V·L, and where it meets an emitter first
/// (distance, and the emitter strategy's density of that direction), so the
/// balance heuristic can weigh every ray with the emitters' density too.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Incident {
    pub radiance: Vec3,
    pub emitter: Option<(f32, f32)>,
}

impl From<Vec3> for Incident {
    fn from(radiance: Vec3) -> Self {
        Self {
            radiance,
            emitter: None,
        }
    }
}

pub(super) const DIM_LOBE: u64 = 1;
pub(super) const DIM_ENV: u64 = 2;
pub(super) const DIM_SUN: u64 = 3;
const DIM_EMITTER: u64 = 4;

/// Adds n gather rays of `shell` to `sum`, independent and self-normalised (the
/// estimator with no light sampling). `incident(dir)` returns V·L along dir.
/// Returns the rays traced (directions of no weight are not).
pub fn gather_lobe(
    shell: &ConeShell,
    sampler: &Sampler,
    n: u32,
    rng: &mut Rng,
    scratch: &mut Vec<(f32, f32)>,
    mut incident: impl FnMut(Vec3) -> Vec3,
    sum: &mut LobeSum,
) -> u32 {
    crate::rng::stratified_2d(n, rng, scratch);
    self_normalised(
        &ShellLobe { shell, sampler },
        scratch,
        &mut |d, _| incident(d),
        sum,
    )
}

/// The plain estimator: Σ (w/q)·L / Σ w/q over `points`.
fn self_normalised<R: Into<Incident>>(
    lobe: &impl GatherLobe,
    points: &[(f32, f32)],
    incident: &mut impl FnMut(Vec3, Option<Vec3>) -> R,
    sum: &mut LobeSum,
) -> u32 {
    let mut traced = 0;
    for &(x1, x2) in points {
        let s = lobe.sample(x1, x2);
        if s.weight <= 0.0 || s.q <= 0.0 {
            // The ray carries no weight: the estimate is the same without tracing it.
            continue;
        }
        sum.add(s.weight / s.q, incident(s.dir, None).into().radiance);
        traced += 1;
    }
    sum.passes += 1;
    traced
}

/// How a gather's n rays are shared between the strategies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Split {
    pub sun: u32,
    pub lobe: u32,
    pub env: u32,
    pub emitters: u32,
}

/// Half the rays to the sun where it reaches the lobe (it carries most of the
/// light where there is one, and its samples never miss it). Of the rest, a third
/// (at least one) to the emitters where there are some; of what remains, the
/// environment's table takes all but one for a wide lobe (under a wide lobe the
/// light's variation is most of the integrand's, so the table's rays are the
/// better strategy; the lobe's one ray covers what the table gives little
/// density) and half for a narrow one (whose table rays mostly fall outside it
/// and are not traced), the lobe the others, at least one. A single ray goes to
/// the sun or to the rest by a fair coin.
pub(super) fn split(n: u32, sun: bool, table: bool, emitters: bool, wide: bool) -> Split {
    let sun_rays = match (sun, n) {
        (false, _) => 0,
        (true, 1) => 1,
        (true, n) => n / 2,
    };
    let rest = if sun && n == 1 { 1 } else { n - sun_rays };
    let emitter_rays = if emitters && rest >= 2 {
        (rest / 3).max(1)
    } else {
        0
    };
    let shared = rest - emitter_rays;
    let env = match (table, wide) {
        (false, _) => 0,
        (true, true) => shared,
        (true, false) => shared / 2,
    };
    // The lobe keeps at least one.
    let env = env.min(shared.saturating_sub(1));
    Split {
        sun: sun_rays,
        lobe: rest - emitter_rays - env,
        env,
        emitters: emitter_rays,
    }
}

/// A lobe whose weight covers more than this solid angle (∫w' dω, sr) counts as
/// wide: the cosine lobe (π) and diffuse shells (π² at β = 90°), not a 12°
/// specular ring (~0.7).
pub(super) const WIDE_LOBE_SR: f64 = 1.5;

/// As `gather_lobe`, with the light sampled too. The light is split by direction:
/// the environment's sun cap (when it has one and it reaches the lobe) is
/// estimated by its own uniform samples, ∫cap w'VL ≈ Ω/n_c Σ w'VL; the rest by the
/// lobe's samples, the table's and the emitters', each ray weighted
/// w'/(n_l·p_l + n_e·p_e + n_m·p_m) (the balance heuristic, solid-angle
/// densities; p_m read off the first emitter the ray meets), directions inside
/// the cap counting nothing there. Both numerators are unbiased estimates of
/// ∫w'VL over their parts, and the denominator is ∫w' itself
/// (`GatherLobe::integral`), not its estimate:
/// self-normalising would undo what the light samples buy (with a bright sun, the
/// table's rays go to the sun and estimate ∫w' poorly, and the noisy denominator
/// both adds noise and biases the ratio: measured +7% at 8 rays). Narrow shells
/// keep the table's rays: most miss the shell and are not traced, and those that
/// land find the glints. A lobe of no weight (a ring of zero width) keeps to its
/// own rays, self-normalised; so does every lobe with no light to sample (no
/// environment table, no emitters).
/// A point sees the same split every pass: n, the lobe and the environment are
/// fixed per point. `incident(dir, env)` returns V·L along dir, where `env`, when
/// given, is the environment's radiance along dir (a draw's, looked up already).
pub fn gather_lobe_mis<R: Into<Incident>>(
    lobe: &impl GatherLobe,
    lights: &Lights,
    n: u32,
    stream: &mut Stream,
    scratch: &mut Vec<(f32, f32)>,
    mut incident: impl FnMut(Vec3, Option<Vec3>) -> R,
    sum: &mut LobeSum,
) -> u32 {
    let sampled = lights.env.is_some() || lights.emitters.is_some();
    let integral = if sampled { lobe.integral() } else { 0.0 };
    if !(integral > 0.0 && n >= 1) {
        stream.points(DIM_LOBE, n, scratch);
        return self_normalised(lobe, scratch, &mut incident, sum);
    }
    let env = lights.env.filter(|e| e.has_table());
    let sun = lights.env.and_then(|e| e.sun()).filter(|c| lobe.reaches(c));
    let mut plan = split(
        n,
        sun.is_some(),
        env.is_some(),
        lights.emitters.is_some(),
        integral > WIDE_LOBE_SR,
    );
    // A single ray: the sun's part or the rest's, each with chance ½ and counted twice.
    let mut scale = (1.0f32, 1.0f32);
    if sun.is_some() && n == 1 {
        if stream.choice() < 0.5 {
            plan.lobe = 0;
            scale.0 = 2.0;
        } else {
            plan.sun = 0;
            scale.1 = 2.0;
        }
    }
    let mut traced = 0;
    let in_cap = |d: Vec3| sun.is_some_and(|c| c.contains(d));
    let (nl, ne, nm) = (plan.lobe as f32, plan.env as f32, plan.emitters as f32);
    let env_pdf = |d: Vec3| match env {
        Some(e) if ne > 0.0 => e.pdf(d),
        _ => 0.0,
    };
    // The emitters' density of a traced direction, from where it met one first.
    let emitter_pdf = |i: &Incident| {
        if nm > 0.0 {
            i.emitter.map_or(0.0, |e| e.1)
        } else {
            0.0
        }
    };
    if plan.sun > 0 {
        if let Some(cap) = sun {
            let each = scale.0 / plan.sun as f32;
            stream.points(DIM_SUN, plan.sun, scratch);
            for &(x1, x2) in scratch.iter() {
                let (dir, solid_angle) = match lights.env.and_then(|e| e.sample_sun(x1, x2)) {
                    Some(s) => s,
                    None => (cap.sample(x1, x2), cap.solid_angle()),
                };
                let w = lobe.weight(dir);
                if w > 0.0 {
                    sum.radiance += (w * each * solid_angle) * incident(dir, None).into().radiance;
                    traced += 1;
                }
            }
        }
    }
    if plan.lobe > 0 {
        stream.points(DIM_LOBE, plan.lobe, scratch);
        for &(x1, x2) in scratch.iter() {
            let s = lobe.sample(x1, x2);
            if s.weight <= 0.0 || !(s.pdf > 0.0 && s.pdf.is_finite()) || in_cap(s.dir) {
                continue;
            }
            let hit = incident(s.dir, None).into();
            let w =
                scale.1 * s.weight / (nl * s.pdf + ne * env_pdf(s.dir) + nm * emitter_pdf(&hit));
            sum.radiance += w * hit.radiance;
            traced += 1;
        }
    }
    if let Some(e) = env.filter(|_| plan.env > 0) {
        stream.points(DIM_ENV, plan.env, scratch);
        for &(x1, x2) in scratch.iter() {
            let (dir, pe, known) = lights.table_ray(e, x1, x2);
            let weight = lobe.weight(dir);
            if weight <= 0.0 || in_cap(dir) {
                // No weight here (or the cap's part): no ray.
                continue;
            }
            let hit = incident(dir, known).into();
            let w = scale.1 * weight / (nl * lobe.pdf(dir) + ne * pe + nm * emitter_pdf(&hit));
            if w.is_finite() && w > 0.0 {
                sum.radiance += w * hit.radiance;
                traced += 1;
            }
        }
    }
    if let Some((emitters, origin)) = lights.emitters.filter(|_| plan.emitters > 0) {
        stream.points(DIM_EMITTER, plan.emitters, scratch);
        for &(x1, x2) in scratch.iter() {
            let Some(smp) = emitters.sample(origin, x1, x2) else {
                continue;
            };
            let weight = lobe.weight(smp.dir);
            if weight <= 0.0 || in_cap(smp.dir) {
                continue;
            }
            let hit = incident(smp.dir, None).into();
            // Only a point on the first emitter surface along its ray counts, so
            // the strategy's density is the one every other ray reads off its hit.
            let first = hit
                .emitter
                .is_some_and(|(t, _)| (t - smp.distance).abs() <= 1e-3 * smp.distance.max(1e-3));
            if !first {
                continue;
            }
            let w =
                scale.1 * weight / (nl * lobe.pdf(smp.dir) + ne * env_pdf(smp.dir) + nm * smp.pdf);
            if w.is_finite() && w > 0.0 {
                sum.radiance += w * hit.radiance;
                traced += 1;
            }
        }
    }
    sum.weight += integral as f32;
    sum.passes += 1;
    traced
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading::cone_shell::Lobe;
    use crate::shading::sampling::TALK_RAISE;
    use crate::testing::random_unit;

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

    /// A stream of its own for one independent gather.
    pub(crate) fn fresh(rng: &mut Rng) -> Stream {
        let seed = rng.next_u32() as u64 | (rng.next_u32() as u64) << 32;
        Stream::new(seed, 0, 0, 0, false)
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
        let whole = EnvSampler::from_fn(64, 32, sunny).unwrap();
        let split = EnvSampler::from_fn_split(64, 32, sunny, Some(sunny_cap())).unwrap();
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
                // 8 rays, and 1 (the sun's part or the rest's by a coin).
                for (env, n) in [(&whole, 8), (&split, 8), (&split, 1)] {
                    let (mean, se, _) = batch_stats(2000, || {
                        let mut sum = LobeSum::default();
                        gather_lobe_mis(
                            &ShellLobe {
                                shell: &shell,
                                sampler: &sampler,
                            },
                            &Lights::env(Some(env)),
                            n,
                            &mut fresh(&mut rng),
                            &mut scratch,
                            |_, _| Vec3::ONE,
                            &mut sum,
                        );
                        sum.mean()
                    });
                    assert!(
                        (mean.x - 1.0).abs() < 5.0 * se.x + 1e-4,
                        "β {} {} n {n} split {}: {mean} (se {se})",
                        beta.to_degrees(),
                        sampler.name(),
                        env.sun().is_some()
                    );
                }
            }
        }
    }

    /// The lobe integral of `sunny` with its disc's edge resolved: the smooth sky by
    /// `quadrature` over the shell, and the sun's 200 by a polar quadrature over its
    /// own disc, so no grid cell straddles the edge.
    fn sunny_quadrature(shell: &ConeShell, t: Vec3) -> Vec3 {
        let base = |d: Vec3| Vec3::new(0.3, 0.35, 0.4) * (0.5 + 0.5 * d.y.max(0.0));
        let sky = quadrature(shell, t, base).as_dvec3();
        let (lo, hi) = shell.bounds();
        let den: f64 = {
            let m = 20_000;
            (0..m)
                .map(|i| {
                    let th = lo + (hi - lo) * (i as f64 + 0.5) / m as f64;
                    shell.taper(th) * th.sin()
                })
                .sum::<f64>()
                * (hi - lo)
                / m as f64
                * std::f64::consts::TAU
        };
        let s = Vec3::new(0.3, 0.8, 0.52).normalize().as_dvec3();
        let (u, v) = s.any_orthonormal_pair();
        let radius = 0.995f64.acos();
        let (na, np) = (400, 400);
        let mut sun = 0.0f64;
        for i in 0..na {
            let a = radius * (i as f64 + 0.5) / na as f64;
            for j in 0..np {
                let p = std::f64::consts::TAU * (j as f64 + 0.5) / np as f64;
                let d = s * a.cos() + (u * p.cos() + v * p.sin()) * a.sin();
                let theta = d.dot(t.as_dvec3()).clamp(-1.0, 1.0).acos();
                sun += shell.taper(theta) * a.sin();
            }
        }
        sun *= radius / na as f64 * std::f64::consts::TAU / np as f64;
        (sky + glam::DVec3::splat(200.0 * sun / den)).as_vec3()
    }

    /// An emissive quad lighting a point from above, found only by the test's own
    /// plane intersection (no BVH): the light-sampled estimate of the cosine and
    /// diffuse shell lobes agrees with a quadrature over the quad's surface
    /// (dω = |cos_y| dA / t²) within 5 standard errors, and has a fraction of the
    /// variance of the lobe's own rays.
    #[test]
    fn emitters_sampled_by_area_are_unbiased_and_cut_the_noise() {
        use crate::scene::Emitter;
        let (centre, normal) = (
            Vec3::new(0.4, 1.2, -0.2),
            Vec3::new(0.2, -1.0, 0.1).normalize(),
        );
        let quad = Emitter::quad(centre, normal, 0.6, 0.9, Vec3::splat(6.0));
        let sampler = EmitterSampler::build(std::slice::from_ref(&quad)).unwrap();
        let [a, b, _] = quad.mesh.triangle(0);
        let [_, _, d] = quad.mesh.triangle(1);
        let (eu, ev) = (b - a, d - a);
        let n_quad = eu.cross(ev).normalize();
        let origin = Vec3::ZERO;
        // V·L along a direction, and the emitter strategy's density there.
        let incident = |dir: Vec3, _: Option<Vec3>| -> Incident {
            let denom = dir.dot(n_quad);
            if denom.abs() < 1e-9 {
                return Incident::default();
            }
            let t = (a - origin).dot(n_quad) / denom;
            let y = origin + dir * t - a;
            let (u, v) = (
                y.dot(eu) / eu.length_squared(),
                y.dot(ev) / ev.length_squared(),
            );
            if t > 0.0 && (0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v) {
                Incident {
                    radiance: Vec3::splat(6.0),
                    emitter: Some((t, sampler.pdf(0, t, dir, n_quad))),
                }
            } else {
                Incident::default()
            }
        };
        let t_hair = Vec3::new(1.0, 0.3, 0.2).normalize();
        let shell = ConeShell::new(Lobe::Diffuse, t_hair, Vec3::Z, std::f32::consts::FRAC_PI_2);
        let sampler_xi = Sampler::RaisedTriangle { raise: TALK_RAISE };
        let cosine = CosineLobe { normal: Vec3::Y };
        let shell_lobe = ShellLobe {
            shell: &shell,
            sampler: &sampler_xi,
        };
        type Weight<'a> = &'a dyn Fn(Vec3) -> f64;
        let lobes: [(Weight, f64, &str); 2] = [
            (
                &|d: Vec3| d.y.max(0.0) as f64,
                std::f64::consts::PI,
                "cosine",
            ),
            (
                &|d: Vec3| shell.weight(d) as f64,
                shell.weight_integral(),
                "shell",
            ),
        ];
        for (k, (weight, integral, name)) in lobes.iter().enumerate() {
            let m = 500;
            let mut quad_sum = 0.0f64;
            for i in 0..m {
                for j in 0..m {
                    let y =
                        a + eu * ((i as f32 + 0.5) / m as f32) + ev * ((j as f32 + 0.5) / m as f32);
                    let r = y - origin;
                    let dir = r.normalize();
                    let cos_y = dir.dot(n_quad).abs() as f64;
                    quad_sum += 6.0 * weight(dir) * cos_y / r.length_squared() as f64;
                }
            }
            let exact = quad_sum * (eu.cross(ev).length() as f64) / (m * m) as f64 / integral;
            let mut rng = Rng::new(40 + k as u64);
            let mut scratch = Vec::new();
            let lights = Lights {
                env: None,
                draws: None,
                emitters: Some((&sampler, origin)),
            };
            let mut run = |lights: &Lights, low_discrepancy: bool| {
                batch_stats(4000, || {
                    let mut sum = LobeSum::default();
                    let mut stream = if low_discrepancy {
                        fresh_low_discrepancy(&mut rng)
                    } else {
                        fresh(&mut rng)
                    };
                    match k {
                        0 => gather_lobe_mis(
                            &cosine,
                            lights,
                            6,
                            &mut stream,
                            &mut scratch,
                            incident,
                            &mut sum,
                        ),
                        _ => gather_lobe_mis(
                            &shell_lobe,
                            lights,
                            6,
                            &mut stream,
                            &mut scratch,
                            incident,
                            &mut sum,
                        ),
                    };
                    sum.mean()
                })
            };
            let (_, _, var_lobe) = run(&Lights::default(), false);
            for low_discrepancy in [false, true] {
                let (mean, se, var) = run(&lights, low_discrepancy);
                assert!(
                    (mean.x as f64 - exact).abs() < 5.0 * se.x as f64 + 1e-4,
                    "{name} low discrepancy {low_discrepancy}: {} vs {exact} (se {})",
                    mean.x,
                    se.x
                );
                assert!(
                    var.x < 0.3 * var_lobe.x,
                    "{name}: variance {} with the emitters vs {} without",
                    var.x,
                    var_lobe.x
                );
            }
        }
    }

    /// The cap of `sunny`'s sun (d·s > 0.995).
    fn sunny_cap() -> SunCap {
        SunCap::new(Vec3::new(0.3, 0.8, 0.52), 0.995f32.acos()).unwrap()
    }

    /// A stream with a fresh random shift, low-discrepancy, at pass 0.
    fn fresh_low_discrepancy(rng: &mut Rng) -> Stream {
        let seed = rng.next_u32() as u64 | (rng.next_u32() as u64) << 32;
        Stream::new(seed, 0, 0, 0, true)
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
        let whole = EnvSampler::from_fn(256, 128, sunny).unwrap();
        let split = EnvSampler::from_fn_split(256, 128, sunny, Some(sunny_cap())).unwrap();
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
            let exact = sunny_quadrature(&shell, t);
            for sampler in SAMPLERS {
                // 8 rays a batch (a few passes' worth): with the exact denominator there
                // is no ratio bias left to allow for, however few the rays.
                let (batches, n) = (4000, 8);
                let mut run = |env: Option<&EnvSampler>, low_discrepancy: bool| {
                    batch_stats(batches, || {
                        let mut sum = LobeSum::default();
                        let mut stream = if low_discrepancy {
                            fresh_low_discrepancy(&mut rng)
                        } else {
                            fresh(&mut rng)
                        };
                        gather_lobe_mis(
                            &ShellLobe {
                                shell: &shell,
                                sampler: &sampler,
                            },
                            &Lights::env(env),
                            n,
                            &mut stream,
                            &mut scratch,
                            |d, _| sunny(d),
                            &mut sum,
                        );
                        sum.mean()
                    })
                };
                let (_, _, var_shell) = run(None, false);
                for (env, low_discrepancy) in [(&whole, false), (&split, false), (&split, true)] {
                    let (mean, se, var) = run(Some(env), low_discrepancy);
                    let err = (mean - exact).abs();
                    let what = format!(
                        "{lobe:?} β {beta_deg} {} split {} low discrepancy {low_discrepancy}",
                        sampler.name(),
                        env.sun().is_some()
                    );
                    assert!(
                        err.cmple(5.0 * se + Vec3::splat(1e-4)).all(),
                        "{what}: {mean} vs {exact} (se {se})"
                    );
                    // With 4000 batches each variance is known to ~3%: a ratio under 0.5
                    // is no accident.
                    assert!(
                        var.x < 0.5 * var_shell.x,
                        "{what}: variance {} with the environment vs {} without",
                        var.x,
                        var_shell.x
                    );
                }
            }
        }
    }

    /// A pass's shared draws keep MIS unbiased (quadrature, 5 standard errors),
    /// wide and narrow lobes: every batch gathers 8 rays with draws of its own
    /// (16² strata, fewer than a render's, so what points share weighs more),
    /// and the radiance a draw carries stands in for the lookup.
    #[test]
    fn shared_draws_keep_env_sampling_unbiased() {
        use crate::scene::env_draws::EnvDraws;
        let split = EnvSampler::from_fn_split(256, 128, sunny, Some(sunny_cap())).unwrap();
        let mut rng = Rng::new(78);
        let mut scratch = Vec::new();
        let t = Vec3::new(0.9, 0.1, -0.3).normalize();
        let e = Vec3::new(-0.2, 0.1, 0.97).normalize();
        let sampler = Sampler::RaisedTriangle { raise: TALK_RAISE };
        for (lobe, beta_deg) in [(Lobe::Diffuse, 90f32), (Lobe::Specular, 30.0)] {
            let shell = ConeShell::new(lobe, t, e, beta_deg.to_radians());
            let exact = sunny_quadrature(&shell, t);
            let (mean, se, _) = batch_stats(3000, || {
                let draws = EnvDraws::with_side(&split, sunny, rng.next_u32() as u64, 16);
                let mut sum = LobeSum::default();
                let lights = Lights {
                    draws: Some(&draws),
                    ..Lights::env(Some(&split))
                };
                gather_lobe_mis(
                    &ShellLobe {
                        shell: &shell,
                        sampler: &sampler,
                    },
                    &lights,
                    8,
                    &mut fresh_low_discrepancy(&mut rng),
                    &mut scratch,
                    |d, known| known.unwrap_or_else(|| sunny(d)),
                    &mut sum,
                );
                sum.mean()
            });
            assert!(
                (mean - exact)
                    .abs()
                    .cmple(5.0 * se + Vec3::splat(1e-4))
                    .all(),
                "{lobe:?} β {beta_deg}: {mean} vs {exact} (se {se})"
            );
        }
    }

    /// The skin's Lambert gather with the light sampled (cosine lobe, table, sun cap)
    /// estimates (1/π)∫ L cos⁺ dω: the sky by quadrature over the hemisphere, the
    /// sun's disc in closed form (a cap above the horizon: ∫cap N·ω dω = (N·s) π sin² r).
    /// It must agree within 5 standard errors for independent and low-discrepancy
    /// points, and under the sun far beat cosine samples alone.
    #[test]
    fn skin_light_sampling_is_unbiased_and_finds_the_sun() {
        let split = EnvSampler::from_fn_split(256, 128, sunny, Some(sunny_cap())).unwrap();
        let cap = sunny_cap();
        let base = |d: Vec3| Vec3::new(0.3, 0.35, 0.4) * (0.5 + 0.5 * d.y.max(0.0));
        let mut rng = Rng::new(31);
        let mut scratch = Vec::new();
        let sin2_r = 1.0 - 0.995f64 * 0.995;
        for normal in [
            Vec3::new(0.2, 0.9, 0.3),
            // The sun 30° above this horizon, then below another.
            cap.direction + Vec3::new(0.0, -0.3, 0.9).normalize() * 3.0,
            Vec3::new(-0.3, -0.8, -0.5),
        ] {
            let n_dir = normal.normalize();
            let mut quad = crate::testing::polar_quadrature(
                n_dir,
                std::f64::consts::FRAC_PI_2,
                (1000, 1000),
                |d| base(d).as_dvec3() * d.dot(n_dir).max(0.0) as f64,
            );
            let cos_s = n_dir.dot(cap.direction) as f64;
            if cos_s > sin2_r.sqrt() {
                quad += glam::DVec3::splat(200.0 * cos_s * std::f64::consts::PI * sin2_r);
            } else {
                assert!(
                    cos_s < -sin2_r.sqrt(),
                    "the test wants the cap wholly above or below"
                );
            }
            let exact = (quad / std::f64::consts::PI).as_vec3();
            let lobe = CosineLobe { normal: n_dir };
            let mut run = |env: Option<&EnvSampler>, low_discrepancy: bool| {
                batch_stats(4000, || {
                    let mut sum = LobeSum::default();
                    let mut stream = if low_discrepancy {
                        fresh_low_discrepancy(&mut rng)
                    } else {
                        fresh(&mut rng)
                    };
                    gather_lobe_mis(
                        &lobe,
                        &Lights::env(env),
                        4,
                        &mut stream,
                        &mut scratch,
                        |d, _| sunny(d),
                        &mut sum,
                    );
                    sum.mean()
                })
            };
            let (mean_cos, se_cos, var_cos) = run(None, false);
            assert!(
                ((mean_cos - exact).abs())
                    .cmple(5.0 * se_cos + Vec3::splat(1e-4))
                    .all(),
                "cosine only, N {n_dir}: {mean_cos} vs {exact} (se {se_cos})"
            );
            for low_discrepancy in [false, true] {
                let (mean, se, var) = run(Some(&split), low_discrepancy);
                assert!(
                    ((mean - exact).abs())
                        .cmple(5.0 * se + Vec3::splat(1e-4))
                        .all(),
                    "N {n_dir} low discrepancy {low_discrepancy}: {mean} vs {exact} (se {se})"
                );
                if cos_s > 0.0 {
                    assert!(
                        var.x < 0.05 * var_cos.x,
                        "N {n_dir}: variance {} with the light vs {} without",
                        var.x,
                        var_cos.x
                    );
                }
            }
        }
    }

    /// The low-discrepancy points of one stream, pass after pass, fill the square
    /// far more evenly than independent points: 64 passes of 4 points in 16 × 16
    /// cells give a χ² (one point expected a cell) far under the 255 of random ones,
    /// and every pass's points lie in [0, 1)².
    #[test]
    fn low_discrepancy_points_fill_the_square_across_passes() {
        let mut scratch = Vec::new();
        for seed in 0..8u64 {
            let mut counts = [0.0f64; 256];
            for pass in 0..64 {
                let mut stream = Stream::new(seed, 3, 4, pass, true);
                stream.points(DIM_SUN, 4, &mut scratch);
                for &(x, y) in &scratch {
                    assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                    counts[(y * 16.0) as usize * 16 + (x * 16.0) as usize] += 1.0;
                }
            }
            let stat: f64 = counts.iter().map(|c| (c - 1.0) * (c - 1.0)).sum();
            // Random points: χ² ≈ 255 ± 23; under 150 is 4.6 sd below.
            assert!(stat < 150.0, "seed {seed}: χ² {stat}");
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
