//! Gathers shared between neighbouring shading points: a pool of G points (cache
//! nodes next to each other on one strand) each draws its own n rays as
//! `gather_lobe_mis` would, and every point of the pool then weighs every ray of
//! the pool, tracing it from its own origin with its own lobe weight and occlusion.
//!
//! The estimate stays unbiased for every point. Outside the sun's cap the pool's
//! rays are one multi-sample set drawn from the strategies {lobe of point k: n_l
//! rays each, environment table: G·n_e rays}, and point j's estimate of
//! ∫ w'_j V_j L dω is
//!
//! ```text
//! Σ_own cap  w'_j V_j L · Ω / n_c  +  Σ_pool, rest  w'_j V_j L / (n_l Σ_k p_k + G n_e p_e)
//! ```
//!
//! (directions inside the cap count only in the first sum), divided by the exact
//! ∫ w'_j as in `gather_lobe_mis`. The cap's rays stay each point's own: a sun is
//! small, so its few stratified points already estimate it well, and sharing them
//! would multiply its visibility tests (most of them skin rays toward a low sun)
//! by G for little. Directions are shared, origins are not: the
//! environment is distant, so its radiance along a direction is looked up once per
//! ray, while visibility (skin rays, the volume model's V at the point's own height)
//! is evaluated per point. What the pool buys is that the expensive part of a ray
//! (the table's search and the map's lookups) is paid once for G points, and each
//! point's estimate averages G·n directions instead of n. Every pair is traced:
//! the skin's visibility is most of what is left of a node's noise, so thinning
//! those rays (Russian roulette on each pair's unoccluded contribution, with
//! independent or systematic picks) loses more variance than it saves time.
//!
//! The points of a pool should have similar lobes (neighbouring nodes of one strand
//! have nearly the same tangent): the balance heuristic keeps the estimate unbiased
//! for any pool, but a ray that only its own point's lobe would draw weighs little
//! in the others' sums.

use glam::Vec3;

use super::gather::{
    split, GatherLobe, Lights, Split, Stream, DIM_ENV, DIM_LOBE, DIM_SUN, WIDE_LOBE_SR,
};

/// Buffers a pool gather reuses from call to call.
#[derive(Default)]
pub struct PoolScratch {
    points: Vec<(f32, f32)>,
    /// Each ray's direction, and for a cap ray its point and scale Ω/n_c (a
    /// shared ray's scale, 1/density, is found once every ray is drawn).
    rays: Vec<(Vec3, Option<usize>, f32)>,
    /// The table's density of each non-cap ray, when its strategy already knows
    /// it, and the environment's radiance along it, when a draw holds it.
    env: Vec<(f32, Option<Vec3>)>,
    /// Every point's weight of the ray at hand.
    weights: Vec<f32>,
    /// Every (point, ray) pair of nonzero weight, before traced visibility.
    pairs: Vec<Pair>,
    /// What each point of the pool gathered: Σ w'·V·L·scale, to add to its sums.
    pub radiance: Vec<Vec3>,
}

/// One pass of a pooled gather over `lobes` (one per point, with its stream):
/// `open(j, dir, env)` returns V·L along dir from point j with nothing traced in
/// the way (the volume model's V), where `env` caches the environment's radiance
/// along dir for the other points of the pool; `blocked(j, dir)`, where the
/// occlusion mode traces geometry, says whether a skin or hair is in the way. On
/// return `scratch.radiance[j]` holds point j's Σ; the caller adds it, ∫w'_j and
/// one pass to j's sums. Returns the visibility tests traced (or, with nothing
/// to trace, the point–direction pairs of nonzero weight), or None, before
/// drawing anything, where the pool cannot share and each point should gather
/// on its own: one point, one ray, emitters to sample (their density depends on
/// the origin), no environment sampler, or points whose split of the rays
/// differs.
pub fn gather_pool_mis<L: GatherLobe>(
    lobes: &[L],
    streams: &mut [Stream],
    lights: &Lights,
    n: u32,
    scratch: &mut PoolScratch,
    mut open: impl FnMut(usize, Vec3, &mut Option<Vec3>) -> Vec3,
    blocked: Option<&mut dyn FnMut(usize, Vec3) -> bool>,
) -> Option<u32> {
    let g = lobes.len();
    if g < 2 || n < 2 || streams.len() != g || lights.emitters.is_some() {
        return None;
    }
    let env = lights.env?;
    let table = env.has_table();
    let plan_of = |lobe: &L| -> Option<Split> {
        let integral = lobe.integral();
        // NaN is no lobe either.
        if integral.is_nan() || integral <= 0.0 {
            return None;
        }
        let sun = env.sun().is_some_and(|c| lobe.reaches(c));
        Some(split(n, sun, table, false, integral > WIDE_LOBE_SR))
    };
    let plan = plan_of(&lobes[0])?;
    if lobes[1..].iter().any(|l| plan_of(l) != Some(plan)) {
        return None;
    }
    let sun = env.sun().filter(|_| plan.sun > 0);
    let in_cap = |d: Vec3| sun.is_some_and(|c| c.contains(d));

    scratch.rays.clear();
    scratch.env.clear();
    for (k, (lobe, stream)) in lobes.iter().zip(streams.iter_mut()).enumerate() {
        if let Some(cap) = sun {
            stream.points(DIM_SUN, plan.sun, &mut scratch.points);
            for &(x1, x2) in &scratch.points {
                let (dir, solid_angle) = env
                    .sample_sun(x1, x2)
                    .unwrap_or((cap.sample(x1, x2), cap.solid_angle()));
                scratch
                    .rays
                    .push((dir, Some(k), solid_angle / plan.sun as f32));
                scratch.env.push((f32::NAN, None));
            }
        }
        stream.points(DIM_LOBE, plan.lobe, &mut scratch.points);
        for &(x1, x2) in &scratch.points {
            let s = lobe.sample(x1, x2);
            // Its own point may give it no weight; the others may still.
            if !(s.pdf > 0.0 && s.pdf.is_finite()) || in_cap(s.dir) {
                continue;
            }
            scratch.rays.push((s.dir, None, 0.0));
            scratch.env.push((f32::NAN, None));
        }
        if plan.env > 0 {
            stream.points(DIM_ENV, plan.env, &mut scratch.points);
            for &(x1, x2) in &scratch.points {
                let (dir, pe, known) = lights.table_ray(env, x1, x2);
                if in_cap(dir) {
                    continue;
                }
                scratch.rays.push((dir, None, 0.0));
                scratch.env.push((pe, known));
            }
        }
    }
    // The balance heuristic's denominator of every non-cap ray is over every
    // strategy of the pool, so every point's weight and density is needed first.
    let (nl, ne) = (plan.lobe as f32, (g as u32 * plan.env) as f32);
    scratch.radiance.clear();
    scratch.radiance.resize(g, Vec3::ZERO);
    scratch.weights.resize(g, 0.0);
    scratch.pairs.clear();
    for (&(dir, owner, cap_scale), &(pe, known)) in scratch.rays.iter().zip(&scratch.env) {
        if let Some(k) = owner {
            let w = lobes[k].weight(dir);
            if w > 0.0 {
                let c = (w * cap_scale) * open(k, dir, &mut None);
                scratch.pairs.push(Pair { point: k, dir, c });
            }
            continue;
        }
        let mut lobes_pdf = 0.0;
        for (w, lobe) in scratch.weights.iter_mut().zip(lobes) {
            let (wk, pk) = lobe.weight_pdf(dir);
            *w = wk;
            lobes_pdf += pk;
        }
        let pe = if pe.is_nan() && ne > 0.0 {
            env.pdf(dir)
        } else {
            pe
        };
        let scale = 1.0 / (nl * lobes_pdf + if ne > 0.0 { ne * pe } else { 0.0 });
        // A direction no strategy of the pool draws (a lobe's edge, in rounding)
        // is no sample.
        if !(scale.is_finite() && scale > 0.0) {
            continue;
        }
        let mut env_radiance = known;
        for (j, &w) in scratch.weights.iter().enumerate() {
            if w > 0.0 {
                let c = (w * scale) * open(j, dir, &mut env_radiance);
                scratch.pairs.push(Pair { point: j, dir, c });
            }
        }
    }
    let Some(blocked) = blocked else {
        for pair in &scratch.pairs {
            scratch.radiance[pair.point] += pair.c;
        }
        return Some(scratch.pairs.len() as u32);
    };
    let mut traced = 0;
    for pair in &scratch.pairs {
        if pair.c == Vec3::ZERO {
            continue;
        }
        traced += 1;
        if !blocked(pair.point, pair.dir) {
            scratch.radiance[pair.point] += pair.c;
        }
    }
    Some(traced)
}

/// A (point, ray) pair of a pool: its contribution were nothing traced in the way.
struct Pair {
    point: usize,
    dir: Vec3,
    c: Vec3,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::scene::env_sampling::{EnvSampler, SunCap};
    use crate::shading::cone_shell::{ConeShell, Lobe};
    use crate::shading::gather::{gather_lobe_mis, LobeSum, ShellLobe};
    use crate::shading::occlusion;
    use crate::shading::sampling::{Sampler, TALK_RAISE};
    use std::f64::consts::{PI, TAU};

    const SAMPLER: Sampler = Sampler::RaisedTriangle { raise: TALK_RAISE };

    fn sun_direction() -> Vec3 {
        Vec3::new(0.3, 0.8, 0.52).normalize()
    }

    const SUN_COS: f32 = 0.995;
    const SUN_RADIANCE: f32 = 60.0;

    fn sky(d: Vec3) -> Vec3 {
        // A brighter zenith with a band of structure, so the table's rays and the
        // lobes' rays disagree.
        let band = 1.0 + 0.8 * (7.0 * d.x).sin() * (5.0 * d.z).cos();
        Vec3::new(0.3, 0.35, 0.4) * (0.5 + 0.5 * d.y.max(0.0)) * band
    }

    fn sunny(d: Vec3) -> Vec3 {
        if d.dot(sun_direction()) > SUN_COS {
            sky(d) + Vec3::splat(SUN_RADIANCE)
        } else {
            sky(d)
        }
    }

    /// A pool's points: neighbours along a gently bent strand (tangents a few
    /// degrees apart), each at its own height in the coat over one normal.
    struct Point {
        shell: ConeShell,
        height: f32,
    }

    const NORMAL: Vec3 = Vec3::new(0.0, 0.8, 0.6);

    fn pool_points(lobe: Lobe, beta_deg: f32, g: usize, spread_deg: f32) -> Vec<Point> {
        let eye = Vec3::new(-0.2, 0.1, 0.97).normalize();
        (0..g)
            .map(|j| {
                let a = (spread_deg * j as f32 / g as f32).to_radians();
                let t = Vec3::new(0.9 * a.cos(), 0.1 + a.sin(), -0.3).normalize();
                Point {
                    shell: ConeShell::new(lobe, t, eye, beta_deg.to_radians()),
                    height: 0.15 + 0.7 * j as f32 / g as f32,
                }
            })
            .collect()
    }

    /// The point's visibility: the volume model's V at its height and, as a skin
    /// would, nothing below a horizon that sinks as the point rises.
    fn visibility(p: &Point, d: Vec3) -> f32 {
        if below_horizon(p, d) {
            return 0.0;
        }
        occlusion::visibility(1.5, p.height, NORMAL, d)
    }

    /// The traced part of the visibility: the skin's horizon.
    fn below_horizon(p: &Point, d: Vec3) -> bool {
        NORMAL.dot(d) < -0.2 - 0.3 * p.height
    }

    /// ∫ w' V L dω / ∫ w' dω by quadrature that uses neither sampler: the sky on a
    /// fine (cos θ, φ) grid, the sun's disc on its own polar grid.
    fn quadrature(p: &Point, radiance: impl Fn(Vec3) -> Vec3, sun: bool) -> Vec3 {
        let f = |d: Vec3| (p.shell.weight(d) * visibility(p, d)) as f64 * radiance(d).as_dvec3();
        let (nz, nphi) = (800, 1600);
        let mut sky_sum = glam::DVec3::ZERO;
        for i in 0..nz {
            let z = -1.0 + 2.0 * (i as f64 + 0.5) / nz as f64;
            let r = (1.0 - z * z).sqrt();
            for k in 0..nphi {
                let phi = TAU * (k as f64 + 0.5) / nphi as f64;
                let d = glam::DVec3::new(r * phi.cos(), z, r * phi.sin()).as_vec3();
                sky_sum += f(d);
            }
        }
        let mut total = sky_sum * (4.0 * PI / (nz * nphi) as f64);
        if sun {
            let s = sun_direction().as_dvec3();
            let (u, v) = s.any_orthonormal_pair();
            let radius = (SUN_COS as f64).acos();
            let (na, np) = (200, 200);
            let mut disc = 0.0;
            for i in 0..na {
                let a = radius * (i as f64 + 0.5) / na as f64;
                for k in 0..np {
                    let ph = TAU * (k as f64 + 0.5) / np as f64;
                    let d = (s * a.cos() + (u * ph.cos() + v * ph.sin()) * a.sin()).as_vec3();
                    disc += (p.shell.weight(d) * visibility(p, d)) as f64
                        * a.sin()
                        * (radius / na as f64)
                        * (TAU / np as f64);
                }
            }
            total += glam::DVec3::splat(disc * SUN_RADIANCE as f64);
        }
        (total / p.shell.weight_integral()).as_vec3()
    }

    /// Per point: mean, standard error and variance of `batches` one-pass estimates.
    fn stats(estimates: &[Vec<Vec3>], j: usize) -> (Vec3, Vec3, Vec3) {
        let n = estimates.len() as f32;
        let mean = estimates.iter().map(|e| e[j]).sum::<Vec3>() / n;
        let var = estimates
            .iter()
            .map(|e| (e[j] - mean) * (e[j] - mean))
            .sum::<Vec3>()
            / (n - 1.0);
        (mean, (var / n).powf(0.5), var)
    }

    fn streams(rng: &mut Rng, g: usize) -> Vec<Stream> {
        (0..g)
            .map(|_| {
                let seed = rng.next_u32() as u64 | (rng.next_u32() as u64) << 32;
                Stream::new(seed, 0, 0, 0, true)
            })
            .collect()
    }

    fn shell_lobes(points: &[Point]) -> Vec<ShellLobe<'_>> {
        points
            .iter()
            .map(|p| ShellLobe {
                shell: &p.shell,
                sampler: &SAMPLER,
            })
            .collect()
    }

    /// One pass of the pool, as each point's estimate: with the horizon traced
    /// (under roulette), or folded into the untraced visibility.
    fn pooled(
        points: &[Point],
        env: &EnvSampler,
        n: u32,
        traced: bool,
        rng: &mut Rng,
    ) -> Vec<Vec3> {
        let lobes = shell_lobes(points);
        let mut streams = streams(rng, points.len());
        let mut scratch = PoolScratch::default();
        let mut horizon = |j: usize, d: Vec3| below_horizon(&points[j], d);
        let shared = gather_pool_mis(
            &lobes,
            &mut streams,
            &Lights::env(Some(env)),
            n,
            &mut scratch,
            |j, d, cached| {
                let l = *cached.get_or_insert_with(|| sunny(d));
                if traced {
                    l * occlusion::visibility(1.5, points[j].height, NORMAL, d)
                } else {
                    l * visibility(&points[j], d)
                }
            },
            if traced { Some(&mut horizon) } else { None },
        );
        assert!(shared.is_some(), "the pool shares");
        (0..points.len())
            .map(|j| scratch.radiance[j] / points[j].shell.weight_integral() as f32)
            .collect()
    }

    /// Each point gathering its n rays alone, as the estimate without a pool.
    fn alone(points: &[Point], env: &EnvSampler, n: u32, rng: &mut Rng) -> Vec<Vec3> {
        let mut streams = streams(rng, points.len());
        let mut scratch = Vec::new();
        points
            .iter()
            .zip(&mut streams)
            .map(|(p, stream)| {
                let mut sum = LobeSum::default();
                gather_lobe_mis(
                    &ShellLobe {
                        shell: &p.shell,
                        sampler: &SAMPLER,
                    },
                    &Lights::env(Some(env)),
                    n,
                    stream,
                    &mut scratch,
                    |d, _| sunny(d) * visibility(p, d),
                    &mut sum,
                );
                sum.mean()
            })
            .collect()
    }

    /// Every point of a pool estimates its own lobe, visibility and height without
    /// bias (quadrature, 5 standard errors plus the quadrature's own 0.2%), with the
    /// sun split off or not, for diffuse and specular pools, and with a pool whose
    /// tangents spread over 60° (the heuristic's weights then differ most from each
    /// point's own). Where the tangents are close, each point's variance is under a
    /// third of what its n rays alone give: the pool's 6·n rays pay.
    #[test]
    fn every_point_of_a_pool_is_unbiased_and_less_noisy_than_alone() {
        let split = EnvSampler::from_fn_split(
            256,
            128,
            sunny,
            SunCap::new(sun_direction(), SUN_COS.acos()),
        )
        .unwrap();
        let whole = EnvSampler::from_fn(256, 128, sunny).unwrap();
        let mut rng = Rng::new(31);
        let (g, n, batches) = (6, 4, 3000);
        for (lobe, beta_deg, spread_deg) in [
            (Lobe::Diffuse, 90.0, 4.0),
            (Lobe::Diffuse, 90.0, 60.0),
            (Lobe::Diffuse, 40.0, 4.0),
            (Lobe::Specular, 20.0, 4.0),
        ] {
            let points = pool_points(lobe, beta_deg, g, spread_deg);
            for env in [&split, &whole] {
                for traced in [false, true] {
                    let runs: Vec<Vec<Vec3>> = (0..batches)
                        .map(|_| pooled(&points, env, n, traced, &mut rng))
                        .collect();
                    let single: Vec<Vec<Vec3>> = (0..batches)
                        .map(|_| alone(&points, env, n, &mut rng))
                        .collect();
                    for (j, p) in points.iter().enumerate() {
                        let exact = quadrature(p, sky, true);
                        let (mean, se, var) = stats(&runs, j);
                        let what = format!(
                        "{lobe:?} β {beta_deg} spread {spread_deg}° point {j} split {} traced {traced}",
                        env.sun().is_some()
                    );
                        assert!(
                            (mean - exact)
                                .abs()
                                .cmple(5.0 * se + 2e-3 * exact.abs())
                                .all(),
                            "{what}: {mean} vs {exact} (se {se})"
                        );
                        if spread_deg < 10.0 && lobe == Lobe::Diffuse {
                            let (_, _, var_alone) = stats(&single, j);
                            assert!(
                                var.x < var_alone.x / 3.0,
                                "{what}: variance {} pooled vs {} alone",
                                var.x,
                                var_alone.x
                            );
                        }
                    }
                }
            }
        }
    }

    /// Under a white environment with nothing occluded every point reads 1 on
    /// average, within 5 standard errors.
    #[test]
    fn a_pool_reads_one_in_a_white_furnace() {
        let white = EnvSampler::from_fn(64, 32, |_| Vec3::ONE).unwrap();
        let mut rng = Rng::new(5);
        for (lobe, beta_deg) in [(Lobe::Diffuse, 90.0), (Lobe::Specular, 12.0)] {
            let points = pool_points(lobe, beta_deg, 5, 10.0);
            let lobes = shell_lobes(&points);
            let mut scratch = PoolScratch::default();
            let runs: Vec<Vec<Vec3>> = (0..2000)
                .map(|_| {
                    let mut s = streams(&mut rng, points.len());
                    gather_pool_mis(
                        &lobes,
                        &mut s,
                        &Lights::env(Some(&white)),
                        4,
                        &mut scratch,
                        |_, _, _| Vec3::ONE,
                        Some(&mut |_, _| false),
                    )
                    .unwrap();
                    (0..points.len())
                        .map(|j| scratch.radiance[j] / lobes[j].integral() as f32)
                        .collect()
                })
                .collect();
            for j in 0..points.len() {
                let (mean, se, _) = stats(&runs, j);
                assert!(
                    (mean - Vec3::ONE)
                        .abs()
                        .cmple(5.0 * se + Vec3::splat(1e-5))
                        .all(),
                    "{lobe:?} point {j}: {mean} (se {se})"
                );
            }
        }
    }

    /// A pool that cannot share says so before drawing anything: one point, one
    /// ray, no environment sampler, emitters to sample, or points whose rays split
    /// differently (one specular ring reaches the sun, the other does not).
    #[test]
    fn a_pool_that_cannot_share_leaves_its_points_alone() {
        let split =
            EnvSampler::from_fn_split(64, 32, sunny, SunCap::new(sun_direction(), SUN_COS.acos()))
                .unwrap();
        let diffuse = pool_points(Lobe::Diffuse, 90.0, 3, 4.0);
        let lobes = shell_lobes(&diffuse);
        let mut rng = Rng::new(9);
        let mut scratch = PoolScratch::default();
        let mut try_pool = |lobes: &[ShellLobe], lights: &Lights, n: u32| {
            let mut s = streams(&mut rng, lobes.len());
            gather_pool_mis(
                lobes,
                &mut s,
                lights,
                n,
                &mut scratch,
                |_, _, _| Vec3::ONE,
                None,
            )
        };
        let env = Lights::env(Some(&split));
        assert!(try_pool(&lobes, &env, 4).is_some());
        assert!(try_pool(&lobes[..1], &env, 4).is_none());
        assert!(try_pool(&lobes, &env, 1).is_none());
        assert!(try_pool(&lobes, &Lights::default(), 4).is_none());
        let quad =
            crate::scene::emitter_sampling::EmitterSampler::build(&[crate::scene::Emitter::quad(
                Vec3::Y * 2.0,
                Vec3::NEG_Y,
                1.0,
                1.0,
                Vec3::ONE,
            )])
            .unwrap();
        let with_emitters = Lights {
            env: Some(&split),
            draws: None,
            emitters: Some((&quad, Vec3::ZERO)),
        };
        assert!(try_pool(&lobes, &with_emitters, 4).is_none());
        // A narrow ring about the mirror of the sun, and one facing away from it.
        // θmid = acos(−E·T): E = −s puts the ring on the sun's angle from T, and
        // E = T = s puts it at π from a sun at θ = 0.
        let s_dir = sun_direction();
        let toward = ConeShell::new(Lobe::Specular, Vec3::X, -s_dir, 0.05);
        let away = ConeShell::new(Lobe::Specular, s_dir, s_dir, 0.05);
        let radius = (SUN_COS as f64).acos();
        assert!(toward.reaches_cap(s_dir, radius) && !away.reaches_cap(s_dir, radius));
        let mixed = [
            ShellLobe {
                shell: &toward,
                sampler: &SAMPLER,
            },
            ShellLobe {
                shell: &away,
                sampler: &SAMPLER,
            },
        ];
        assert!(try_pool(&mixed, &env, 4).is_none());
    }
}
