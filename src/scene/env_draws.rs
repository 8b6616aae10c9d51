//! A pass's draws from the environment's table, shared by every shading point
//! of the pass (light presampling): the table is sampled once at one jittered
//! point of each of `SIDE`² equal strata of [0, 1)², each draw keeping its
//! direction, its density and the environment's radiance along it. A shading
//! point's table ray at (ξ1, ξ2) takes the draw of the stratum (ξ1, ξ2) falls in.
//!
//! Why it stays unbiased: for a uniform (ξ1, ξ2), the stratum is uniform and the
//! jittered point within it is uniform and independent of (ξ1, ξ2), so the point
//! the table is sampled at is uniform on [0, 1)², and the direction has exactly
//! the table's density p_e, which is the density the balance heuristic weighs it
//! by. Two shading points may take the same draw in one pass: their estimates are
//! then correlated, each still unbiased. The part of a pass's error every point
//! shares is the draws' own quadrature error, whose variance is about a
//! table ray's over `SIDE`² (4096), far below a point's own few rays.
//!
//! Why: sampling the table costs mostly memory (the CDF searches, the cell's
//! shape and the map's four texels, scattered over ~3 MB), paid by every ray;
//! the draws are 112 KB in stratum order, so a point's ray reads one entry, and
//! its radiance needs no lookup. The strata follow the point's own
//! (low-discrepancy) (ξ1, ξ2), so its rays still spread over the table from
//! pass to pass.

use std::sync::OnceLock;

use glam::Vec3;

use super::env::Environment;
use super::env_sampling::EnvSampler;
use crate::rng::Rng;

/// Strata per side of [0, 1)².
pub const SIDE: usize = 64;

/// One draw: a direction, the table's solid-angle density there, and the
/// environment's radiance along it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvDraw {
    pub dir: Vec3,
    pub pdf: f32,
    pub radiance: Vec3,
}

/// One pass's draws, stratum by stratum (ξ1's stratum major).
pub struct EnvDraws {
    side: usize,
    draws: Vec<EnvDraw>,
}

impl EnvDraws {
    /// The draws of `table` under `seed`: one jittered point in each of
    /// `SIDE`² strata.
    pub fn new(table: &EnvSampler, env: &Environment, seed: u64) -> Self {
        Self::with_side(table, |d| env.radiance(d), seed, SIDE)
    }

    /// As `new`, with `side`² strata (at least one), the radiance along each
    /// draw from `radiance`.
    pub fn with_side(
        table: &EnvSampler,
        radiance: impl Fn(Vec3) -> Vec3,
        seed: u64,
        side: usize,
    ) -> Self {
        let side = side.max(1);
        let mut rng = Rng::new(seed);
        let inv = 1.0 / side as f32;
        let mut draws = Vec::with_capacity(side * side);
        for i in 0..side {
            for j in 0..side {
                let x1 = unit((i as f32 + rng.next_f32()) * inv);
                let x2 = unit((j as f32 + rng.next_f32()) * inv);
                let (dir, pdf) = table.sample(x1, x2);
                draws.push(EnvDraw {
                    dir,
                    pdf,
                    radiance: radiance(dir),
                });
            }
        }
        Self { side, draws }
    }

    /// The draw of the stratum (ξ1, ξ2) lies in, for (ξ1, ξ2) in [0, 1)².
    #[inline]
    pub fn get(&self, xi1: f32, xi2: f32) -> &EnvDraw {
        let at = |x: f32| ((x * self.side as f32) as usize).min(self.side - 1);
        &self.draws[at(xi1) * self.side + at(xi2)]
    }
}

/// A jittered coordinate kept below 1 (f32 rounding of (i + r)/SIDE may reach it).
fn unit(x: f32) -> f32 {
    x.min(1.0 - f32::EPSILON / 2.0)
}

/// The draws of every pass a gather call may need, each made when first asked
/// for: a pure function of the seed and the point's own pass, so the image never
/// depends on which calls a point's passes were gathered in (a catch-up, a
/// cancelled pass) or on which thread made the draws.
pub struct PassDraws<'a> {
    table: &'a EnvSampler,
    env: &'a Environment,
    seed: u64,
    passes: Vec<OnceLock<EnvDraws>>,
}

impl<'a> PassDraws<'a> {
    /// Draws for passes 0..passes of `table`.
    pub fn new(table: &'a EnvSampler, env: &'a Environment, seed: u64, passes: u32) -> Self {
        Self {
            table,
            env,
            seed,
            passes: (0..passes).map(|_| OnceLock::new()).collect(),
        }
    }

    /// The table the draws come from.
    pub fn table(&self) -> &EnvSampler {
        self.table
    }

    /// Pass `pass`'s draws (None past the passes this was made for).
    pub fn pass(&self, pass: u32) -> Option<&EnvDraws> {
        self.passes.get(pass as usize).map(|cell| {
            cell.get_or_init(|| {
                let seed = crate::rng::stream_id(self.seed, 0x0e17_d4a5, pass as u64, 0);
                EnvDraws::new(self.table, self.env, seed)
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::env::{EnvKind, EnvMap};
    use std::f32::consts::PI;

    /// A map of random texels over two decades, with a bright patch (a sun's
    /// kind of peak), turned so the table's frame is not the world's.
    fn hot_map() -> Environment {
        let (width, height) = (32, 16);
        let mut rng = Rng::new(21);
        let texels = (0..width * height)
            .map(|i| {
                let l = 10f32.powf(2.0 * rng.next_f32() - 1.0);
                let hot = if i == 4 * width + 9 { 300.0 } else { 0.0 };
                Vec3::new(rng.next_f32() + 0.2, 1.0, 0.7) * (l + hot)
            })
            .collect();
        Environment {
            kind: EnvKind::Map(EnvMap {
                width,
                height,
                texels,
            }),
            intensity: 1.0,
            rotation_rad: 0.6,
        }
    }

    /// Each draw is the table's own sample at a point of its stratum: its
    /// density is the table's density of its direction, its radiance the
    /// environment's, and `get` returns the draw of the stratum ξ falls in.
    #[test]
    fn draws_carry_the_tables_density_and_the_environments_radiance() {
        let env = hot_map();
        let table = EnvSampler::build(&env).expect("a map has a table");
        let draws = EnvDraws::with_side(&table, |d| env.radiance(d), 5, 8);
        assert_eq!(draws.draws.len(), 64);
        let mut rng = Rng::new(3);
        for _ in 0..2000 {
            let (x1, x2) = (rng.next_f32(), rng.next_f32());
            let d = draws.get(x1, x2);
            let k = (x1 * 8.0) as usize * 8 + (x2 * 8.0) as usize;
            assert_eq!(d, &draws.draws[k]);
            assert!((d.dir.length() - 1.0).abs() < 1e-5);
            let p = table.pdf(d.dir);
            assert!((d.pdf - p).abs() <= 1e-3 * p, "{} vs {p}", d.pdf);
            assert_eq!(d.radiance, env.radiance(d.dir));
        }
        // ξ at the square's far edge still reads the last stratum.
        assert_eq!(draws.get(1.0, 1.0), &draws.draws[63]);
    }

    /// A uniformly picked draw of a fresh pass has the table's own density:
    /// a two-sample χ² against the table's direct samples, on a 32 × 16
    /// lat-long grid of the world's directions. Each pass gives 64 picks of
    /// distinct strata (so no two share a draw; picks without replacement only
    /// make the counts steadier than a multinomial's, never less).
    #[test]
    fn picked_draws_follow_the_tables_density_chi_squared() {
        let env = hot_map();
        let table = EnvSampler::build(&env).expect("a map has a table");
        let (bins_u, bins_v) = (32usize, 16usize);
        let bin = |d: Vec3| {
            let u = (d.z.atan2(d.x) / (2.0 * PI) + 0.5).clamp(0.0, 0.999_999);
            let v = (d.y.clamp(-1.0, 1.0).acos() / PI).clamp(0.0, 0.999_999);
            (v * bins_v as f32) as usize * bins_u + (u * bins_u as f32) as usize
        };
        let (passes, picks, side) = (3000u64, 64usize, 16usize);
        let mut a = vec![0.0f64; bins_u * bins_v];
        let mut b = vec![0.0f64; bins_u * bins_v];
        let mut rng = Rng::new(8);
        let mut taken = vec![false; side * side];
        for pass in 0..passes {
            let draws = EnvDraws::with_side(&table, |d| env.radiance(d), 1000 + pass, side);
            taken.fill(false);
            let mut got = 0;
            while got < picks {
                let (x1, x2) = (rng.next_f32(), rng.next_f32());
                let k = (x1 * side as f32) as usize * side + (x2 * side as f32) as usize;
                if std::mem::replace(&mut taken[k], true) {
                    continue;
                }
                a[bin(draws.get(x1, x2).dir)] += 1.0;
                b[bin(table.sample(rng.next_f32(), rng.next_f32()).0)] += 1.0;
                got += 1;
            }
        }
        let (mut stat, mut dof) = (0.0, -1.0);
        for (x, y) in a.iter().zip(&b) {
            if x + y > 0.0 {
                stat += (x - y) * (x - y) / (x + y);
                dof += 1.0;
            }
        }
        use crate::testing::{chi2_quantile, z_upper};
        assert!(
            dof > 300.0 && stat < chi2_quantile(dof, z_upper(1e-4)),
            "two-sample χ² {stat} over {dof} degrees of freedom"
        );
    }
}
