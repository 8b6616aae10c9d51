//! Importance sampling of the environment (MODEL.md §2, light sampling): a
//! piecewise-constant density over the lat-long square, each cell's mass its
//! luminance times its solid angle, so a small bright sun is found by a few rays
//! that the cone-shell alone would almost never send its way.
//!
//! The table is built from `Environment::radiance` at cell centres, in world space
//! (rotation and intensity included), so any environment kind works; the density
//! it defines is exact for its own samples whatever the map's resolution.
//!
//! A compact bright region (a sun: the sky's disc, or a map's few cells that hold
//! a large share of its energy) is split off as a [`SunCap`]: the light arriving
//! from directions inside the cap is estimated by its own samples, stratified over
//! the cap, and the table describes only the rest, which is zero inside the cap.
//! The two parts add up to the whole environment exactly (the split is by
//! direction), so a sun stops being the variance of a needle in a haystack: no
//! other strategy has to find it, and the cap's samples never miss it.

use std::f32::consts::PI;

use glam::Vec3;

use super::env::{direction_to_uv, uv_to_direction, Environment};
use super::octahedral;

/// A cap of directions about `direction` sampled on its own (a sun).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunCap {
    pub direction: Vec3,
    pub radius_rad: f32,
    pub cos_radius: f32,
    /// sin(r/2): the cap's samples and solid angle without 1 − cos r's cancellation.
    half_sin: f32,
    u: Vec3,
    v: Vec3,
}

impl SunCap {
    /// None for a radius outside (0, π/2] or a direction that is not finite.
    pub fn new(direction: Vec3, radius_rad: f32) -> Option<Self> {
        let d = direction.try_normalize()?;
        if !(radius_rad > 0.0 && radius_rad <= std::f32::consts::FRAC_PI_2) {
            return None;
        }
        let (u, v) = d.any_orthonormal_pair();
        Some(Self {
            direction: d,
            radius_rad,
            cos_radius: radius_rad.cos(),
            half_sin: (0.5 * radius_rad).sin(),
            u,
            v,
        })
    }

    #[inline]
    pub fn contains(&self, dir: Vec3) -> bool {
        dir.dot(self.direction) >= self.cos_radius
    }

    /// 2π(1 − cos r) = 4π sin²(r/2).
    pub fn solid_angle(&self) -> f32 {
        4.0 * PI * self.half_sin * self.half_sin
    }

    /// A direction uniform in solid angle over the cap from (ξ1, ξ2) ∈ [0, 1)²: the
    /// map (ξ1, ξ2) → (θ, φ) with sin²(θ/2) = ξ1 sin²(r/2) preserves area, so strata
    /// of the square are strata of the cap. Its density is 1 / `solid_angle`.
    pub fn sample(&self, xi1: f32, xi2: f32) -> Vec3 {
        let s = xi1.max(0.0).sqrt() * self.half_sin;
        // θ = 2 asin s: cos θ = 1 − 2s², sin θ = 2s·sqrt(1 − s²).
        let cos_t = 1.0 - 2.0 * s * s;
        let sin_t = 2.0 * s * (1.0 - s * s).max(0.0).sqrt();
        let (sin_p, cos_p) = (std::f32::consts::TAU * xi2).sin_cos();
        (self.direction * cos_t + (self.u * cos_p + self.v * sin_p) * sin_t).normalize()
    }
}

pub struct EnvSampler {
    /// The bright region split off, sampled on its own; the table below is zero
    /// inside it.
    sun: Option<SunCap>,
    /// The share of the environment's light (luminance over the sphere) inside
    /// the cap.
    sun_share: f32,
    width: usize,
    height: usize,
    /// Row CDF (height + 1 entries, from 0 to 1).
    rows: Vec<f32>,
    /// Per-row column CDFs (width + 1 entries each).
    columns: Vec<f32>,
    /// Density over the unit (u, v) square of each cell.
    density: Vec<f32>,
    /// Where to start looking in `rows` and in each row of `columns` for ξ in
    /// each of `GUIDE` equal steps of [0, 1] (`Guide`).
    row_guide: Guide,
    column_guides: Vec<Guide>,
    /// Tables of the same light seen from above a surface, one per cell of an
    /// octahedral grid of normals (empty when not built; None where a normal sees
    /// no light of the table's): see `oriented`.
    oriented: Vec<Option<EnvSampler>>,
}

/// Cells of the table; a 512×256 map is sampled at its own texel size.
const WIDTH: usize = 512;
const HEIGHT: usize = 256;

fn luminance(c: Vec3) -> f32 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z).max(0.0)
}

impl EnvSampler {
    /// None when sampling the environment cannot help: a constant environment
    /// (the cone-shell's own samples are then as good as any) or a black one.
    pub fn build(env: &Environment) -> Option<Self> {
        Self::build_with(env, true, true)
    }

    /// `split`: split a sun off (the sky's disc, or `find_sun`'s cap on a map)
    /// where it holds at least `MIN_SUN_SHARE` of the light: a dimmer one is not
    /// worth the rays a cap takes, and the table finds it well enough. `corners`:
    /// cells read at their centre and corners (else at the centre alone, kept to
    /// measure what the corners buy).
    pub fn build_with(env: &Environment, split: bool, corners: bool) -> Option<Self> {
        Self::build_full(env, split, corners, false)
    }

    /// As `build_with`; `oriented`: also build the tables `oriented` picks from.
    pub fn build_full(
        env: &Environment,
        split: bool,
        corners: bool,
        oriented: bool,
    ) -> Option<Self> {
        if env.is_constant() {
            return None;
        }
        let radiance = |d| env.radiance(d);
        let sun = if split {
            env.sun_cap()
                .or_else(|| find_sun(WIDTH, HEIGHT, radiance))
                .map(|cap| (cap, cap_share(WIDTH, HEIGHT, &radiance, &cap)))
                .filter(|(_, share)| *share >= MIN_SUN_SHARE)
        } else {
            None
        };
        Self::from_fn_with(WIDTH, HEIGHT, radiance, sun, corners, oriented)
    }

    /// A table of the whole of `radiance`, with no cap split off.
    pub fn from_fn(width: usize, height: usize, radiance: impl Fn(Vec3) -> Vec3) -> Option<Self> {
        Self::from_fn_split(width, height, radiance, None)
    }

    /// The cap split off `sun` (when given), and a table of the rest. None when
    /// the rest is black and there is no cap either.
    pub fn from_fn_split(
        width: usize,
        height: usize,
        radiance: impl Fn(Vec3) -> Vec3,
        sun: Option<SunCap>,
    ) -> Option<Self> {
        Self::from_fn_cap(width, height, radiance, sun, false)
    }

    /// As `from_fn_split`, with the oriented tables built too.
    #[cfg(test)]
    fn from_fn_oriented(
        width: usize,
        height: usize,
        radiance: impl Fn(Vec3) -> Vec3,
        sun: Option<SunCap>,
    ) -> Option<Self> {
        Self::from_fn_cap(width, height, radiance, sun, true)
    }

    fn from_fn_cap(
        width: usize,
        height: usize,
        radiance: impl Fn(Vec3) -> Vec3,
        sun: Option<SunCap>,
        oriented: bool,
    ) -> Option<Self> {
        let sun = sun.map(|cap| (cap, cap_share(width, height, &radiance, &cap)));
        Self::from_fn_with(width, height, radiance, sun, true, oriented)
    }

    fn from_fn_with(
        width: usize,
        height: usize,
        radiance: impl Fn(Vec3) -> Vec3,
        sun_and_share: Option<(SunCap, f32)>,
        corners: bool,
        oriented: bool,
    ) -> Option<Self> {
        let sun = sun_and_share.map(|(cap, _)| cap);
        let sun_share = sun_and_share.map_or(0.0, |(_, share)| share);
        let lum = cell_luminance(width, height, corners, |d| {
            if sun.is_some_and(|s| s.contains(d)) {
                Vec3::ZERO
            } else {
                radiance(d)
            }
        });
        let mut table = Self::table(width, height, &lum, None);
        match (&mut table, sun) {
            (Some(t), _) => {
                t.sun = sun;
                t.sun_share = sun_share;
                if oriented {
                    t.oriented = oriented_tables(width, height, &lum, sun, sun_share);
                }
                table
            }
            // Everything is in the cap: a table that is never sampled (density 0).
            (None, Some(sun)) => Some(Self {
                sun: Some(sun),
                sun_share,
                width: 1,
                height: 1,
                rows: vec![0.0, 1.0],
                columns: vec![0.0, 1.0],
                density: vec![0.0],
                row_guide: Guide::new(&[0.0, 1.0]),
                column_guides: vec![Guide::new(&[0.0, 1.0])],
                oriented: Vec::new(),
            }),
            (None, None) => None,
        }
    }

    /// The cap sampled on its own, if any.
    pub fn sun(&self) -> Option<&SunCap> {
        self.sun.as_ref()
    }

    /// One line for the plan: the sun split off, if any.
    pub fn describe(&self) -> String {
        match &self.sun {
            Some(c) => format!(
                "sun split off: a cap of {:.2}° about ({:.2}, {:.2}, {:.2}) holding {:.0}% of the light, sampled on its own",
                c.radius_rad.to_degrees(),
                c.direction.x,
                c.direction.y,
                c.direction.z,
                100.0 * self.sun_share
            ),
            None => "no compact sun: the table samples the whole environment".to_string(),
        }
    }

    /// False when the table holds no light (all of it is in the cap): its
    /// strategy is then left out.
    pub fn has_table(&self) -> bool {
        self.density.iter().any(|&d| d > 0.0)
    }

    /// The table of `lum` (`cell_luminance`), times `horizon_mask` about `normal`
    /// at each cell's centre when one is given: each cell's mass is that times its
    /// solid angle.
    fn table(width: usize, height: usize, lum: &[f32], normal: Option<Vec3>) -> Option<Self> {
        let mut mass = vec![0.0f64; width * height];
        for y in 0..height {
            let v = (y as f32 + 0.5) / height as f32;
            let sin_theta = (PI * v).sin() as f64;
            for x in 0..width {
                let mut l = lum[y * width + x];
                if let Some(n) = normal.filter(|_| l > 0.0) {
                    let u = (x as f32 + 0.5) / width as f32;
                    l *= horizon_mask(n, uv_to_direction(u, v));
                }
                mass[y * width + x] = l as f64 * sin_theta;
            }
        }
        let total: f64 = mass.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut rows = Vec::with_capacity(height + 1);
        let mut columns = Vec::with_capacity(height * (width + 1));
        let mut density = Vec::with_capacity(width * height);
        let mut acc_rows = 0.0f64;
        rows.push(0.0);
        for y in 0..height {
            let row = &mass[y * width..(y + 1) * width];
            let row_total: f64 = row.iter().sum();
            acc_rows += row_total;
            rows.push((acc_rows / total) as f32);
            let mut acc = 0.0f64;
            columns.push(0.0);
            for &m in row {
                acc += m;
                // An empty row is never picked; give it a flat CDF all the same.
                columns.push(if row_total > 0.0 {
                    (acc / row_total) as f32
                } else {
                    0.0
                });
                density.push((m / total * (width * height) as f64) as f32);
            }
        }
        // Rounding must not leave the last entries short of 1.
        if let Some(last) = rows.last_mut() {
            *last = 1.0;
        }
        for y in 0..height {
            columns[y * (width + 1) + width] = 1.0;
        }
        let row_guide = Guide::new(&rows);
        let column_guides = columns.chunks(width + 1).map(Guide::new).collect();
        Some(Self {
            sun: None,
            sun_share: 0.0,
            width,
            height,
            rows,
            columns,
            density,
            row_guide,
            column_guides,
            oriented: Vec::new(),
        })
    }

    /// The table for a point above a surface of this normal: the light weighted by
    /// a clamped cosine about the nearest of the grid's normals, reaching a little
    /// below its horizon (`HORIZON_REACH`). A point in the fur or on the skin sees
    /// little from below its skin's tangent plane, so the whole sphere's table
    /// sends many of its rays where the skin blocks them (a forest's sky, for a
    /// point on the underside of a fur ball); this one sends them where the point
    /// can see. Any table is unbiased under the balance heuristic with the lobe's
    /// own rays, which still cover what the mask leaves out. The whole table when
    /// none was built, the normal is not finite, or the normal's table is empty.
    pub fn oriented(&self, normal: Vec3) -> &EnvSampler {
        if self.oriented.is_empty() || !normal.is_finite() || normal == Vec3::ZERO {
            return self;
        }
        let k = octahedral::cell_of(normal, ORIENTED_SIDE);
        self.oriented
            .get(k)
            .and_then(|t| t.as_ref())
            .unwrap_or(self)
    }

    /// A direction and its solid-angle density from (ξ1, ξ2) in [0, 1)².
    pub fn sample(&self, xi1: f32, xi2: f32) -> (Vec3, f32) {
        let (y, fy) = pick(&self.rows, &self.row_guide, xi1);
        let cdf = &self.columns[y * (self.width + 1)..(y + 1) * (self.width + 1)];
        let (x, fx) = pick(cdf, &self.column_guides[y], xi2);
        let u = (x as f32 + fx) / self.width as f32;
        let v = (y as f32 + fy) / self.height as f32;
        let dir = uv_to_direction(u.min(1.0 - f32::EPSILON), v);
        (dir, self.cell_pdf(x, y, v))
    }

    /// Solid-angle density of sampling `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        let (u, v) = direction_to_uv(dir);
        let x = ((u * self.width as f32) as usize).min(self.width - 1);
        let y = ((v * self.height as f32) as usize).min(self.height - 1);
        self.cell_pdf(x, y, v)
    }

    /// p(u, v) / (2π² sin θ): the lat-long square maps to the sphere with
    /// dω = 2π² sin θ du dv.
    fn cell_pdf(&self, x: usize, y: usize, v: f32) -> f32 {
        let sin_theta = (PI * v).sin();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        self.density[y * self.width + x] / (2.0 * PI * PI * sin_theta)
    }
}

/// The share of `radiance`'s luminance over the sphere inside `cap`, on a grid
/// of cell centres, with the cap's own part by its samples' mean (a small cap
/// may hold few centres).
fn cap_share(width: usize, height: usize, radiance: &impl Fn(Vec3) -> Vec3, cap: &SunCap) -> f32 {
    let mut outside = 0.0f64;
    let cell = 2.0 * PI as f64 * PI as f64 / (width * height) as f64;
    for y in 0..height {
        let v = (y as f32 + 0.5) / height as f32;
        let area = (PI * v).sin() as f64 * cell;
        for x in 0..width {
            let d = uv_to_direction((x as f32 + 0.5) / width as f32, v);
            if !cap.contains(d) {
                outside += luminance(radiance(d)) as f64 * area;
            }
        }
    }
    let k = 32;
    let mut inside = 0.0f64;
    for i in 0..k {
        for j in 0..k {
            let d = cap.sample((i as f32 + 0.5) / k as f32, (j as f32 + 0.5) / k as f32);
            inside += luminance(radiance(d)) as f64;
        }
    }
    inside *= cap.solid_angle() as f64 / (k * k) as f64;
    if inside + outside > 0.0 {
        (inside / (inside + outside)) as f32
    } else {
        0.0
    }
}

/// The least share of the light a cap must hold to be sampled on its own.
pub const MIN_SUN_SHARE: f32 = 0.1;

/// Cap radii tried around a map's brightest cell, smallest first.
const SUN_RADII_DEG: [f32; 9] = [0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0];

/// A map's sun, if it has one: a cap about its brightest cell, of the smallest
/// radius in `SUN_RADII_DEG` that holds 90% of what the largest one holds, kept
/// when that is at least 20% of the whole environment's light (so sampling it
/// apart pays) and its mean radiance is 20× the sphere's (so it is compact and
/// bright, not a wide bright sky). The radius is widened by one cell's diagonal,
/// so the cells the sun lights partly lie inside it rather than on its edge.
pub fn find_sun(width: usize, height: usize, radiance: impl Fn(Vec3) -> Vec3) -> Option<SunCap> {
    let mut cells = Vec::with_capacity(width * height);
    let (mut total, mut brightest) = (0.0f64, (0.0f32, Vec3::Y));
    for y in 0..height {
        let v = (y as f32 + 0.5) / height as f32;
        let area = (PI * v).sin() as f64;
        for x in 0..width {
            let d = uv_to_direction((x as f32 + 0.5) / width as f32, v);
            let l = luminance(radiance(d));
            if !l.is_finite() {
                continue;
            }
            total += l as f64 * area;
            if l > brightest.0 {
                brightest = (l, d);
            }
            cells.push((d, l as f64 * area));
        }
    }
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let centre = brightest.1;
    let energy = |r_deg: f32| -> f64 {
        let c = r_deg.to_radians().cos();
        cells
            .iter()
            .filter(|(d, _)| d.dot(centre) >= c)
            .map(|(_, m)| m)
            .sum()
    };
    let widest = energy(SUN_RADII_DEG[SUN_RADII_DEG.len() - 1]);
    let r_deg = SUN_RADII_DEG
        .iter()
        .copied()
        .find(|&r| energy(r) >= 0.9 * widest)?;
    let held = energy(r_deg);
    let cap_fraction = (1.0 - r_deg.to_radians().cos()) as f64 / 2.0;
    // Mean radiance over the cap against the sphere's: (held/cap) / (total/sphere).
    let contrast = held / total / cap_fraction.max(1e-12);
    if held < 0.2 * total || contrast < 20.0 {
        return None;
    }
    let cell_deg = 180.0 / height as f32 * std::f32::consts::SQRT_2;
    SunCap::new(centre, (r_deg + cell_deg).to_radians())
}

/// Normals per side of the octahedral grid of the oriented tables (every normal
/// lies within 30° of its cell's).
pub const ORIENTED_SIDE: usize = 8;

/// How far below a table's horizon its mask reaches, as a cosine: past half the
/// grid's spacing, so a point whose normal is anywhere in the cell is covered.
pub const HORIZON_REACH: f32 = 0.5;

/// The share of the whole table every direction keeps (defensive sampling): a
/// lobe ray that finds light where the mask is low still has the table's
/// density within 1/FLOOR of the whole sphere's, so its weight stays bounded.
pub const MASK_FLOOR: f32 = 0.25;

/// The clamped, shifted cosine an oriented table weights the light by.
pub fn horizon_mask(normal: Vec3, dir: Vec3) -> f32 {
    MASK_FLOOR
        + (1.0 - MASK_FLOOR) * ((normal.dot(dir) + HORIZON_REACH) / (1.0 + HORIZON_REACH)).max(0.0)
}

/// Every cell's oriented table, at half the table's resolution per axis (each
/// cell the brightest of the four it covers, so it stays conservative).
fn oriented_tables(
    width: usize,
    height: usize,
    lum: &[f32],
    sun: Option<SunCap>,
    sun_share: f32,
) -> Vec<Option<EnvSampler>> {
    // An odd side cannot be halved: such a (test-sized) table keeps its cells.
    let halve = width.is_multiple_of(2) && height.is_multiple_of(2);
    let (tw, th) = if halve {
        (width / 2, height / 2)
    } else {
        (width, height)
    };
    let half: Vec<f32> = if halve {
        (0..th)
            .flat_map(|y| (0..tw).map(move |x| (x, y)))
            .map(|(x, y)| {
                let at = |dx: usize, dy: usize| lum[(2 * y + dy) * width + 2 * x + dx];
                at(0, 0).max(at(1, 0)).max(at(0, 1)).max(at(1, 1))
            })
            .collect()
    } else {
        lum.to_vec()
    };
    (0..ORIENTED_SIDE * ORIENTED_SIDE)
        .map(|k| {
            let n = octahedral::cell_direction(k, ORIENTED_SIDE);
            EnvSampler::table(tw, th, &half, Some(n)).map(|mut t| {
                t.sun = sun;
                t.sun_share = sun_share;
                t
            })
        })
        .collect()
}

/// Each cell's luminance for the table: the largest of its centre and four
/// corners, so a cell that a small bright feature (or the rest beside a split
/// cap) lights only in part is still sampled as bright as that part, and the
/// table's density is never far below the radiance it stands for. Read at the
/// centre alone (`corners` false, kept to measure what the corners buy), such a
/// cell got the dim side's density, and the lobe's rays that found its bright
/// part carried weights hundreds of times the mean: fireflies, and a heavy tail
/// that made short runs read low.
fn cell_luminance(
    width: usize,
    height: usize,
    corners: bool,
    radiance: impl Fn(Vec3) -> Vec3,
) -> Vec<f32> {
    let lum = |u: f32, v: f32| {
        let l = luminance(radiance(uv_to_direction(u, v)));
        if l.is_finite() {
            l
        } else {
            0.0
        }
    };
    let corner_lum: Vec<f32> = if corners {
        (0..=height)
            .flat_map(|y| {
                let v = y as f32 / height as f32;
                (0..=width).map(move |x| (x as f32 / width as f32, v))
            })
            .map(|(u, v)| lum(u.min(1.0 - f32::EPSILON), v))
            .collect()
    } else {
        vec![0.0; (width + 1) * (height + 1)]
    };
    let corner = |x: usize, y: usize| corner_lum[y * (width + 1) + x];
    (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| {
            let u = (x as f32 + 0.5) / width as f32;
            let v = (y as f32 + 0.5) / height as f32;
            lum(u, v)
                .max(corner(x, y))
                .max(corner(x + 1, y))
                .max(corner(x, y + 1))
                .max(corner(x + 1, y + 1))
        })
        .collect()
}

/// Steps of [0, 1] a `Guide` indexes.
const GUIDE: usize = 64;

/// A guide table for inverting a CDF (the indexed search of Chen and Asau): for
/// each step k/GUIDE of ξ, how many CDF entries are ≤ k/GUIDE. The count for any
/// ξ in step k lies between the step's two ends, so a search of that narrow
/// range finds what a search of the whole CDF finds, in a few steps and one
/// cache line rather than ~10 unpredictable halvings over kilobytes (a profile
/// of `paper.toml` had the whole-CDF search at a quarter of the render's time).
#[derive(Clone, Debug, PartialEq)]
struct Guide {
    counts: [u32; GUIDE + 1],
}

impl Guide {
    fn new(cdf: &[f32]) -> Self {
        let mut counts = [0u32; GUIDE + 1];
        for (k, c) in counts.iter_mut().enumerate() {
            let x = k as f32 / GUIDE as f32;
            *c = cdf.partition_point(|&v| v <= x) as u32;
        }
        Self { counts }
    }

    /// How many entries of `cdf` are ≤ ξ: `cdf.partition_point(|&c| c <= ξ)`.
    #[inline]
    fn count(&self, cdf: &[f32], xi: f32) -> usize {
        let k = ((xi * GUIDE as f32) as usize).min(GUIDE - 1);
        let (mut lo, mut hi) = (self.counts[k] as usize, self.counts[k + 1] as usize);
        // The step's ends were rounded to f32 as ξ·GUIDE was: widen the range
        // until it provably holds the answer (entries below it ≤ ξ, above it > ξ).
        while lo > 0 && cdf[lo - 1] > xi {
            lo -= 1;
        }
        while hi < cdf.len() && cdf[hi] <= xi {
            hi += 1;
        }
        lo + cdf[lo..hi].partition_point(|&c| c <= xi)
    }
}

/// The interval of `cdf` holding ξ and ξ's fraction across it (cells of zero mass
/// are never returned).
fn pick(cdf: &[f32], guide: &Guide, xi: f32) -> (usize, f32) {
    let n = cdf.len() - 1;
    // First index whose CDF exceeds ξ, less one.
    let i = guide.count(cdf, xi).clamp(1, n) - 1;
    let (lo, hi) = (cdf[i], cdf[i + 1]);
    let f = if hi > lo { (xi - lo) / (hi - lo) } else { 0.5 };
    (i, f.clamp(0.0, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// A sky with a sun 100× brighter than the rest, like the shipped forest map.
    fn sunny(d: Vec3) -> Vec3 {
        let sun = Vec3::new(0.3, 0.8, 0.52).normalize();
        let base = Vec3::splat(0.2 + 0.3 * d.y.max(0.0));
        if d.dot(sun) > 0.99 {
            base + Vec3::splat(100.0)
        } else {
            base
        }
    }

    /// χ² of samples against the table they come from: bins of 4×4 cells, so each
    /// bin's expected count is the exact sum of its cells' masses; within a cell the
    /// density's shape is checked by the integration test below.
    #[test]
    fn samples_follow_the_density_chi_squared() {
        let s = EnvSampler::from_fn(64, 32, sunny).unwrap();
        assert_samples_follow_the_density(&s, 4, 3);
    }

    /// χ² of `s`'s samples against its table, in bins of `bin`×`bin` cells.
    fn assert_samples_follow_the_density(s: &EnvSampler, bin: usize, seed: u64) {
        let (w, h) = (s.width, s.height);
        let (bu, bv) = (w / bin, h / bin);
        let n = 200_000;
        let mut counts = vec![0u32; bu * bv];
        let mut rng = Rng::new(seed);
        let mut mismatched = 0;
        for _ in 0..n {
            let (d, pdf) = s.sample(rng.next_f32(), rng.next_f32());
            assert!((d.length() - 1.0).abs() < 1e-4 && pdf > 0.0);
            // The density reported with a sample is the one `pdf` gives (but for a
            // sample that rounds onto a neighbouring cell's edge).
            if (s.pdf(d) / pdf - 1.0).abs() > 1e-3 {
                mismatched += 1;
            }
            let (u, v) = direction_to_uv(d);
            let x = ((u * w as f32) as usize).min(w - 1) / bin;
            let y = ((v * h as f32) as usize).min(h - 1) / bin;
            counts[y * bu + x] += 1;
        }
        assert!(
            mismatched < n / 1000,
            "{mismatched} samples disagree with pdf()"
        );
        let mut expected = vec![0.0f64; bu * bv];
        for y in 0..h {
            for x in 0..w {
                expected[(y / bin) * bu + x / bin] +=
                    s.density[y * w + x] as f64 / (w * h) as f64 * n as f64;
            }
        }
        let total: f64 = expected.iter().sum();
        assert!(
            (total / n as f64 - 1.0).abs() < 1e-4,
            "masses sum to {}",
            total / n as f64
        );
        use crate::testing::{chi2, chi2_quantile, z_upper};
        let counts: Vec<f64> = counts.iter().map(|&c| c as f64).collect();
        let (stat, dof) = chi2(&counts, &expected);
        assert!(
            dof > 100.0 && stat < chi2_quantile(dof, z_upper(1e-4)),
            "χ² {stat} over {dof} degrees of freedom"
        );
    }

    /// The guide table's search finds exactly what a search of the whole CDF
    /// finds, for CDFs with flat runs (empty cells), steep steps, ξ on and next to
    /// entries and step ends, and ξ outside [0, 1).
    #[test]
    fn guided_search_equals_the_whole_search() {
        let mut rng = Rng::new(17);
        for case in 0..200 {
            let n = 1 + case % 37 + (case % 5) * 100;
            let mut mass: Vec<f32> = (0..n)
                .map(|_| {
                    let r = rng.next_f32();
                    if r < 0.3 {
                        0.0
                    } else {
                        r.powi(8)
                    }
                })
                .collect();
            if mass.iter().all(|&m| m == 0.0) {
                mass[0] = 1.0;
            }
            let total: f32 = mass.iter().sum();
            let mut cdf = vec![0.0f32];
            let mut acc = 0.0f32;
            for m in &mass {
                acc += m / total;
                cdf.push(acc.min(1.0));
            }
            *cdf.last_mut().unwrap() = 1.0;
            let guide = Guide::new(&cdf);
            let mut xis: Vec<f32> = (0..500).map(|_| rng.next_f32()).collect();
            for &c in &cdf {
                xis.extend([
                    c,
                    f32::from_bits(c.to_bits().saturating_sub(1)),
                    c.next_up(),
                ]);
            }
            for k in 0..=GUIDE {
                let x = k as f32 / GUIDE as f32;
                xis.extend([x, x.next_up(), x.next_down()]);
            }
            xis.extend([-0.1, 0.0, 1.0, 1.5, 1.0 - f32::EPSILON]);
            for xi in xis {
                assert_eq!(
                    guide.count(&cdf, xi),
                    cdf.partition_point(|&c| c <= xi),
                    "case {case}, ξ {xi}"
                );
            }
        }
    }

    /// Normals of every kind: up, down, sideways, and between the grid's axes.
    fn test_normals() -> [Vec3; 5] {
        [
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::X,
            Vec3::new(0.3, -0.5, 0.8).normalize(),
            Vec3::new(-0.6, 0.2, -0.77).normalize(),
        ]
    }

    #[test]
    fn oriented_tables_follow_their_density_chi_squared() {
        let s = EnvSampler::from_fn_oriented(64, 32, sunny, None).unwrap();
        for (i, n) in test_normals().into_iter().enumerate() {
            let t = s.oriented(n);
            assert!(!std::ptr::eq(t, &s), "{n}: no oriented table");
            assert_eq!((t.width, t.height), (32, 16));
            assert_samples_follow_the_density(t, 2, 11 + i as u64);
        }
    }

    /// An oriented table leans towards what its normal faces: against the whole
    /// sphere's table, its density is higher along the normal than against it,
    /// and against it keeps about the floor's share (the halved resolution's
    /// brighter cells move the normalisation a little).
    #[test]
    fn oriented_tables_favour_what_the_normal_faces() {
        let s = EnvSampler::from_fn_oriented(64, 32, sunny, None).unwrap();
        for n in test_normals() {
            let t = s.oriented(n);
            // Read just off the poles, where the lat-long density is 0/0.
            let off = Vec3::new(0.03, 0.0, 0.02);
            let lean = |d: Vec3| t.pdf(d) / s.pdf(d);
            let (front, back) = (lean((n + off).normalize()), lean((off - n).normalize()));
            assert!(
                front > 2.0 * back && back > 0.5 * MASK_FLOOR,
                "{n}: {front} along the normal, {back} against it"
            );
        }
    }

    /// Every normal lies within 30° of its grid cell's own normal (cells of an 8×8
    /// octahedral grid), which the mask's reach below the horizon covers.
    #[test]
    fn oriented_grid_cells_hold_their_normals() {
        let mut rng = Rng::new(21);
        for _ in 0..10_000 {
            let n = crate::testing::random_unit(&mut rng);
            let c =
                octahedral::cell_direction(octahedral::cell_of(n, ORIENTED_SIDE), ORIENTED_SIDE);
            assert!(n.dot(c) > 30f32.to_radians().cos(), "{n} vs {c}");
        }
        assert!(HORIZON_REACH >= 30f32.to_radians().sin());
    }

    /// E[L/p] over env samples is ∫L dω: checked against quadrature, with a
    /// tolerance of 5 standard errors of the estimate.
    #[test]
    fn radiance_over_density_integrates_the_environment() {
        let s = EnvSampler::from_fn(128, 64, sunny).unwrap();
        assert_integrates_the_environment(&s, 9);
    }

    /// With a floor, an oriented table covers every direction, so its L/p still
    /// integrates the whole environment.
    #[test]
    fn oriented_tables_integrate_the_environment() {
        let s = EnvSampler::from_fn_oriented(128, 64, sunny, None).unwrap();
        for (i, n) in test_normals().into_iter().enumerate() {
            assert_integrates_the_environment(s.oriented(n), 40 + i as u64);
        }
    }

    fn assert_integrates_the_environment(s: &EnvSampler, seed: u64) {
        let mut rng = Rng::new(seed);
        let n = 100_000;
        let (mut sum, mut sum2) = (0.0f64, 0.0f64);
        for _ in 0..n {
            let (d, p) = s.sample(rng.next_f32(), rng.next_f32());
            let x = luminance(sunny(d)) as f64 / p as f64;
            sum += x;
            sum2 += x * x;
        }
        let mean = sum / n as f64;
        let se = ((sum2 / n as f64 - mean * mean) / n as f64).sqrt();
        let (gu, gz) = (2000usize, 2000usize);
        let mut quad = 0.0f64;
        for j in 0..gz {
            let y = 1.0 - 2.0 * (j as f64 + 0.5) / gz as f64;
            let r = (1.0 - y * y).sqrt();
            for i in 0..gu {
                let phi = std::f64::consts::TAU * (i as f64 + 0.5) / gu as f64;
                let d = Vec3::new((r * phi.sin()) as f32, y as f32, (-r * phi.cos()) as f32);
                quad += luminance(sunny(d)) as f64;
            }
        }
        quad *= 4.0 * std::f64::consts::PI / (gu * gz) as f64;
        assert!(
            (mean - quad).abs() < 5.0 * se + 1e-3 * quad,
            "{mean} ± {se} vs {quad}"
        );
    }

    /// The cap's samples are uniform in solid angle over it: cos θ about the axis
    /// uniform on [cos r, 1] and the azimuth uniform, binned 16 × 16 and tested by
    /// χ² (the bins are read off the direction, not the sampler's own map). Every
    /// sample lies in the cap, and the solid angle is 2π(1 − cos r) in f64.
    #[test]
    fn sun_cap_samples_are_uniform_over_the_cap_chi_squared() {
        use crate::testing::{chi2, chi2_quantile, z_upper};
        for (dir, r_deg) in [
            (Vec3::new(0.4, 0.8, 0.45), 2.5f32),
            (Vec3::new(0.0, -1.0, 0.0), 0.27),
            (Vec3::new(1.0, 0.0, 0.0), 60.0),
        ] {
            let cap = SunCap::new(dir, r_deg.to_radians()).unwrap();
            let r = (r_deg as f64).to_radians();
            let exact = std::f64::consts::TAU * 2.0 * (0.5 * r).sin().powi(2);
            assert!(
                (cap.solid_angle() as f64 / exact - 1.0).abs() < 1e-5,
                "{r_deg}°: {} vs {exact}",
                cap.solid_angle()
            );
            let (u, v) = cap.direction.any_orthonormal_pair();
            let k = 16usize;
            let mut counts = vec![0.0f64; k * k];
            let mut rng = Rng::new(21);
            let n = 256_000;
            // 1 − cos θ over 1 − cos r, in f64 from the direction's own chord, so a
            // cap of 0.27° still resolves 16 bins.
            let one_minus_cos_r = 2.0 * (0.5 * r).sin().powi(2);
            for _ in 0..n {
                let d = cap.sample(rng.next_f32(), rng.next_f32());
                assert!((d.length() - 1.0).abs() < 1e-5);
                let dd = d.as_dvec3();
                let chord2 = (dd - cap.direction.as_dvec3()).length_squared();
                let a = 0.5 * chord2 / one_minus_cos_r;
                assert!(a <= 1.0 + 2e-3, "{r_deg}°: sample outside the cap ({a})");
                let phi = dd.dot(v.as_dvec3()).atan2(dd.dot(u.as_dvec3()));
                let b = (phi / std::f64::consts::TAU).rem_euclid(1.0);
                let (i, j) = (
                    ((a * k as f64) as usize).min(k - 1),
                    ((b * k as f64) as usize).min(k - 1),
                );
                counts[i * k + j] += 1.0;
            }
            let expected = vec![n as f64 / (k * k) as f64; k * k];
            let (stat, dof) = chi2(&counts, &expected);
            assert!(
                stat < chi2_quantile(dof, z_upper(1e-4)),
                "{r_deg}°: χ² {stat} over {dof}"
            );
        }
    }

    /// A map with a compact sun gets a cap about it that holds the sun whole; a
    /// smooth sky (however bright) and a broad bright region get none.
    #[test]
    fn find_sun_splits_a_compact_bright_region_only() {
        let sun_dir = Vec3::new(-0.5, 0.6, 0.62).normalize();
        let sky = |d: Vec3| Vec3::splat(0.3 + 0.5 * d.y.max(0.0));
        let with_sun = |r_deg: f32, l: f32| {
            let c = r_deg.to_radians().cos();
            move |d: Vec3| {
                sky(d)
                    + if d.dot(sun_dir) >= c {
                        Vec3::splat(l)
                    } else {
                        Vec3::ZERO
                    }
            }
        };
        let cap = find_sun(512, 256, with_sun(1.5, 2000.0)).expect("a sun");
        assert!(cap.direction.dot(sun_dir) > 1.5f32.to_radians().cos());
        // The whole disc lies in the cap: its axis is within a cell of the sun's.
        let off = cap.direction.dot(sun_dir).clamp(-1.0, 1.0).acos();
        assert!(cap.radius_rad >= 1.5f32.to_radians() + off, "{cap:?}");
        assert!(cap.radius_rad < 6f32.to_radians(), "{cap:?}");
        assert!(find_sun(512, 256, sky).is_none());
        // A wide bright patch (40° radius) is not a sun.
        assert!(find_sun(512, 256, with_sun(40.0, 5.0)).is_none());
        // A faint small disc carries too little of the light to be split off.
        assert!(find_sun(512, 256, with_sun(1.5, 1.0)).is_none());
    }

    /// Split or whole, the table and the cap together integrate the environment:
    /// E[L/p] over the table plus Ω·mean(L) over the cap, against quadrature.
    #[test]
    fn the_cap_and_the_rest_integrate_the_whole_environment() {
        let cap = SunCap::new(Vec3::new(0.3, 0.8, 0.52), 0.1).unwrap();
        let s = EnvSampler::from_fn_split(128, 64, sunny, Some(cap)).unwrap();
        assert!(s.sun().is_some() && s.has_table());
        let mut rng = Rng::new(5);
        let n = 200_000;
        let (mut rest, mut rest2, mut sun, mut sun2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..n {
            let (d, p) = s.sample(rng.next_f32(), rng.next_f32());
            let x = if cap.contains(d) {
                0.0
            } else {
                luminance(sunny(d)) as f64 / p as f64
            };
            rest += x;
            rest2 += x * x;
            let d = cap.sample(rng.next_f32(), rng.next_f32());
            let y = luminance(sunny(d)) as f64 * cap.solid_angle() as f64;
            sun += y;
            sun2 += y * y;
        }
        let nf = n as f64;
        let mean = rest / nf + sun / nf;
        let var = (rest2 / nf - (rest / nf).powi(2)) / nf + (sun2 / nf - (sun / nf).powi(2)) / nf;
        let (gu, gz) = (4000usize, 4000usize);
        let mut quad = 0.0f64;
        for j in 0..gz {
            let y = 1.0 - 2.0 * (j as f64 + 0.5) / gz as f64;
            let r = (1.0 - y * y).sqrt();
            for i in 0..gu {
                let phi = std::f64::consts::TAU * (i as f64 + 0.5) / gu as f64;
                let d = Vec3::new((r * phi.sin()) as f32, y as f32, (-r * phi.cos()) as f32);
                quad += luminance(sunny(d)) as f64;
            }
        }
        quad *= 4.0 * std::f64::consts::PI / (gu * gz) as f64;
        assert!(
            (mean - quad).abs() < 5.0 * var.sqrt() + 2e-3 * quad,
            "{mean} ± {} vs {quad}",
            var.sqrt()
        );
    }

    #[test]
    fn constant_and_black_environments_get_no_sampler() {
        assert!(EnvSampler::build(&Environment::constant(Vec3::ONE)).is_none());
        assert!(EnvSampler::from_fn(8, 4, |_| Vec3::ZERO).is_none());
        assert!(EnvSampler::from_fn(8, 4, |_| Vec3::splat(f32::NAN)).is_none());
    }
}
