//! Importance sampling of the environment (docs/model.md §2, light sampling): a
//! piecewise-bilinear density over the lat-long square, each cell's mass its
//! luminance times its solid angle, so a small bright sun is found by a few rays
//! that the cone-shell alone would almost never send its way.
//!
//! The table is built from `Environment::radiance` at cell corners and centres, in
//! the map's own frame (intensity included, the rotation applied to its samples),
//! so any environment kind works; the density it defines is exact for its own
//! samples whatever the map's resolution. A map is looked up bilinearly between
//! texel centres, so its luminance is bilinear on every cell of a grid twice the
//! map's resolution, and a cell's density is bilinear between its four corners'
//! luminance: there the density is the luminance itself, up to the variation of
//! sin θ across a cell, and a sample's L/p is the same everywhere (a table of flat
//! cells left L/p varying across each cell by as much as neighbouring texels
//! differ, which was a third of a forest map's gather variance). A cell whose
//! centre is brighter than its corners say (the sky's gradient, a feature smaller
//! than a cell) or that a sun cap cuts is flat at the brightest of its five points,
//! so no direction's density falls below its luminance.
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

use super::env::{direction_to_uv, uv_to_direction, EnvKind, Environment};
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

    /// The inverse of `sample` for a direction in the cap: its (ξ1, ξ2), with
    /// ξ1 = sin²(θ/2) / sin²(r/2) and sin²(θ/2) = |d − c|²/4 (no cancellation near
    /// the centre).
    pub fn square_of(&self, dir: Vec3) -> (f32, f32) {
        let chord2 = (dir - self.direction).length_squared();
        let x1 = (0.25 * chord2 / (self.half_sin * self.half_sin)).clamp(0.0, 1.0);
        let mut x2 = dir.dot(self.v).atan2(dir.dot(self.u)) / std::f32::consts::TAU;
        if x2 < 0.0 {
            x2 += 1.0;
        }
        (x1, x2.clamp(0.0, 1.0))
    }
}

/// A map's sun cap as a density over its (ξ1, ξ2) square (`SunCap::sample`'s
/// area-preserving map, so density over the square is density over the cap up
/// to the constant Ω): `RINGS` × `SECTORS` flat cells, each at the brightest of
/// its corners and centre plus `CAP_FLOOR` of the cap's mean, rows (rings)
/// drawn from a marginal CDF, a cell from its row's. A cap that holds a core and
/// a halo (a photographed sun, a studio's softbox) then sends its rays where
/// its light is, and the floor bounds every ray's weight at 1/CAP_FLOOR of the
/// uniform one.
#[derive(Clone, Debug, PartialEq)]
pub struct CapTable {
    /// Ring CDF, RINGS + 1 entries from 0 to 1.
    rings: Vec<f32>,
    /// Per ring, its sectors' CDF (SECTORS + 1 entries each).
    sectors: Vec<f32>,
    /// Per cell, its density over the square (the uniform cap's is 1).
    density: Vec<f32>,
}

const RINGS: usize = 32;
const SECTORS: usize = 64;
/// The share of the cap's mean each cell's value is raised by.
const CAP_FLOOR: f32 = 0.1;

impl CapTable {
    /// The table of `radiance` (world directions) over `cap`; None where the cap
    /// holds no light (it is then sampled uniformly).
    pub fn new(cap: &SunCap, radiance: impl Fn(Vec3) -> Vec3) -> Option<Self> {
        let lum = |u1: f32, u2: f32| {
            let l = luminance(radiance(cap.sample(u1.clamp(0.0, 1.0), u2 - u2.floor())));
            if l.is_finite() {
                l
            } else {
                0.0
            }
        };
        let mut value = vec![0.0f64; RINGS * SECTORS];
        for i in 0..RINGS {
            for j in 0..SECTORS {
                let (a1, b1) = (i as f32 / RINGS as f32, (i + 1) as f32 / RINGS as f32);
                let (a2, b2) = (j as f32 / SECTORS as f32, (j + 1) as f32 / SECTORS as f32);
                let v = [
                    lum(a1, a2),
                    lum(b1, a2),
                    lum(a1, b2),
                    lum(b1, b2),
                    lum(0.5 * (a1 + b1), 0.5 * (a2 + b2)),
                ]
                .into_iter()
                .fold(0.0f32, f32::max);
                value[i * SECTORS + j] = v as f64;
            }
        }
        let mean = value.iter().sum::<f64>() / value.len() as f64;
        if !(mean > 0.0 && mean.is_finite()) {
            return None;
        }
        for v in &mut value {
            *v += CAP_FLOOR as f64 * mean;
        }
        let total: f64 = value.iter().sum();
        let cells = (RINGS * SECTORS) as f64;
        let density = value.iter().map(|v| (v / total * cells) as f32).collect();
        let mut rings = Vec::with_capacity(RINGS + 1);
        let mut sectors = Vec::with_capacity(RINGS * (SECTORS + 1));
        let mut acc = 0.0f64;
        rings.push(0.0);
        for i in 0..RINGS {
            let row = &value[i * SECTORS..(i + 1) * SECTORS];
            let row_total: f64 = row.iter().sum();
            acc += row_total;
            rings.push((acc / total) as f32);
            let mut c = 0.0f64;
            sectors.push(0.0);
            for v in row {
                c += v;
                sectors.push((c / row_total) as f32);
            }
        }
        // Rounding must not leave the last entry short of 1.
        if let Some(last) = rings.last_mut() {
            *last = 1.0;
        }
        for i in 0..RINGS {
            sectors[i * (SECTORS + 1) + SECTORS] = 1.0;
        }
        Some(Self {
            rings,
            sectors,
            density,
        })
    }

    /// A point of the square from (ξ1, ξ2) ∈ [0, 1)² and its density there: the
    /// ring by ξ1, the sector by ξ2, each inverted linearly within its cell, so
    /// strata of ξ stay strata of the square.
    pub fn sample(&self, xi1: f32, xi2: f32) -> (f32, f32, f32) {
        let invert = |cdf: &[f32], xi: f32| -> (usize, f32) {
            let n = cdf.len() - 1;
            // The last entry ≤ ξ: cdf[k] ≤ ξ < cdf[k + 1].
            let k = cdf.partition_point(|&c| c <= xi).clamp(1, n) - 1;
            let width = cdf[k + 1] - cdf[k];
            let f = if width > 0.0 {
                ((xi - cdf[k]) / width).clamp(0.0, 1.0 - f32::EPSILON)
            } else {
                0.5
            };
            (k, (k as f32 + f) / n as f32)
        };
        let (i, u1) = invert(&self.rings, xi1);
        let (j, u2) = invert(
            &self.sectors[i * (SECTORS + 1)..(i + 1) * (SECTORS + 1)],
            xi2,
        );
        (u1, u2, self.density[i * SECTORS + j])
    }

    /// The density over the square at (u1, u2).
    pub fn density(&self, u1: f32, u2: f32) -> f32 {
        let i = ((u1 * RINGS as f32) as usize).min(RINGS - 1);
        let j = ((u2 * SECTORS as f32) as usize).min(SECTORS - 1);
        self.density[i * SECTORS + j]
    }
}

pub struct EnvSampler {
    /// The bright region split off, sampled on its own; the table below is zero
    /// inside it.
    sun: Option<SunCap>,
    /// A map's cap: its light as a density over the cap (`CapTable`), so a sun
    /// whose core is brighter than its rim is sampled by its radiance; None
    /// samples the cap uniformly (the sky's disc, uniform already).
    sun_table: Option<std::sync::Arc<CapTable>>,
    /// The share of the environment's light (luminance over the sphere) inside
    /// the cap.
    sun_share: f32,
    /// Where the cells lie on the lat-long square.
    grid: Grid,
    /// Row CDF (height + 1 entries, from 0 to 1).
    rows: Vec<f32>,
    /// Per-row column CDFs (width + 1 entries each).
    columns: Vec<f32>,
    /// Per cell: its corners' luminance (top left, top right, bottom left,
    /// bottom right) in 255ths of the brightest, which shape its density
    /// bilinearly; the density's level is the cell's probability, read off the
    /// CDFs. Four bytes a cell keep the table about as large as one of flat
    /// cells (a sample's or a density's time is mostly the wait for its cell).
    shapes: Vec<[u8; 4]>,
    /// Per row: its probability over its area on the lat-long square.
    row_density: Vec<f32>,
    /// The environment's rotation about +Y: the table lies in the map's frame.
    turn: Turn,
    /// Where to start looking in `rows` and in each row of `columns` for ξ in
    /// each of `GUIDE` equal steps of [0, 1] (`Guide`).
    row_guide: Guide,
    column_guides: Vec<Guide>,
    /// Tables of the same light seen from above a surface, one per cell of an
    /// octahedral grid of normals (empty when not built; None where a normal sees
    /// no light of the table's): see `oriented`.
    oriented: Vec<Option<EnvSampler>>,
}

/// Cells of the grid that looks for a map's sun and measures its share, and of
/// a sky's table.
const WIDTH: usize = 512;
const HEIGHT: usize = 256;

fn luminance(c: Vec3) -> f32 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z).max(0.0)
}

/// The most cells across a map's table.
const TABLE_WIDTH: usize = 2048;

/// A rotation about +Y, as `Environment::rotation_rad` turns the map.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Turn {
    sin: f32,
    cos: f32,
}

impl Turn {
    const NONE: Self = Self { sin: 0.0, cos: 1.0 };

    fn new(rad: f32) -> Self {
        if rad == 0.0 {
            return Self::NONE;
        }
        let (sin, cos) = rad.sin_cos();
        Self { sin, cos }
    }

    /// The map's frame to the world's (`Environment::sun_cap`'s turn).
    #[inline]
    fn to_world(self, d: Vec3) -> Vec3 {
        if self == Self::NONE {
            return d;
        }
        Vec3::new(
            self.cos * d.x + self.sin * d.z,
            d.y,
            -self.sin * d.x + self.cos * d.z,
        )
    }

    /// The world's frame to the map's.
    #[inline]
    fn to_map(self, d: Vec3) -> Vec3 {
        if self == Self::NONE {
            return d;
        }
        Vec3::new(
            self.cos * d.x - self.sin * d.z,
            d.y,
            self.sin * d.x + self.cos * d.z,
        )
    }
}

/// The cells of a table on the lat-long square. Even (`texels` false): `width`
/// × `height` equal cells from u = 0 and v = 0. Texel patches (`texels` true):
/// the patches between the texel centres of a `width` × `height` map, on which its bilinear lookup is
/// bilinear: `width` columns from u = −½/width (the first wraps across u = 0)
/// and `height` + 1 rows, the first and last half a texel high (where the
/// lookup clamps to the edge rows, constant along v).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Grid {
    width: usize,
    height: usize,
    texels: bool,
    /// 1/width and 1/height, which every sample and density lookup scale by.
    inv_width: f32,
    inv_height: f32,
}

impl Grid {
    fn even(width: usize, height: usize) -> Self {
        Self::new(width, height, false)
    }

    fn texels(width: usize, height: usize) -> Self {
        Self::new(width, height, true)
    }

    fn new(width: usize, height: usize, texels: bool) -> Self {
        let (width, height) = (width.max(1), height.max(1));
        Self {
            width,
            height,
            texels,
            inv_width: 1.0 / width as f32,
            inv_height: 1.0 / height as f32,
        }
    }

    /// The table's grid for an environment: a map's own texel patches (up to
    /// `TABLE_WIDTH` texels across; a wider map gets even cells, on which its
    /// lookup is only nearly bilinear), even cells for a sky.
    fn for_env(env: &Environment) -> Self {
        match &env.kind {
            EnvKind::Map(m) if m.width <= TABLE_WIDTH => Self::texels(m.width, m.height),
            EnvKind::Map(m) => Self::even(TABLE_WIDTH, TABLE_WIDTH * m.height / m.width.max(1)),
            _ => Self::even(WIDTH, HEIGHT),
        }
    }

    /// Columns and rows of cells.
    fn cells(self) -> (usize, usize) {
        (self.width, self.height + self.texels as usize)
    }

    /// u of column boundary x (0 ≤ x ≤ columns), unwrapped.
    #[inline]
    fn column_u(self, x: f32) -> f32 {
        if self.texels {
            (x - 0.5) * self.inv_width
        } else {
            x * self.inv_width
        }
    }

    /// v of row boundary y (0 ≤ y ≤ rows).
    #[inline]
    fn row_v(self, y: usize) -> f32 {
        if self.texels {
            ((y as f32 - 0.5) * self.inv_height).clamp(0.0, 1.0)
        } else {
            y as f32 * self.inv_height
        }
    }

    /// (u, v) ∈ [0, 1)² × [0, 1] at (fx, fy) across cell (x, y).
    #[inline]
    fn uv(self, x: usize, y: usize, fx: f32, fy: f32) -> (f32, f32) {
        let u = self.column_u(x as f32 + fx);
        let u = if u < 0.0 { u + 1.0 } else { u };
        let (v0, v1) = (self.row_v(y), self.row_v(y + 1));
        (u.min(1.0 - f32::EPSILON), (v0 + (v1 - v0) * fy).min(1.0))
    }

    /// The cell holding (u, v) and the fractions across it.
    #[inline]
    fn locate(self, u: f32, v: f32) -> (usize, usize, f32, f32) {
        let (columns, rows) = self.cells();
        let (w, h) = (self.width as f32, self.height as f32);
        let (su, sv) = if self.texels {
            let su = u * w + 0.5;
            (if su >= w { su - w } else { su }, v * h + 0.5)
        } else {
            (u * w, v * h)
        };
        let x = (su.max(0.0) as usize).min(columns - 1);
        let y = (sv.max(0.0) as usize).min(rows - 1);
        let fx = (su - x as f32).clamp(0.0, 1.0);
        // A texel grid's first and last rows are half a texel high.
        let fy = match (self.texels, y) {
            (true, 0) => 2.0 * (sv - 0.5),
            (true, y) if y == self.height => 2.0 * (sv - h),
            _ => sv - y as f32,
        };
        (x, y, fx, fy.clamp(0.0, 1.0))
    }

    /// The cell's area on the lat-long square.
    fn area(self, y: usize) -> f64 {
        let (columns, _) = self.cells();
        (self.row_v(y + 1) - self.row_v(y)) as f64 / columns as f64
    }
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
        // The sky's disc is uniform: its cap is sampled uniformly. A map's cap
        // holds a core and a halo, so it is sampled by its own radiance.
        let (sun, from_map) = match env.sun_cap() {
            Some(cap) => (Some(cap), false),
            None => (find_sun(WIDTH, HEIGHT, radiance), true),
        };
        let sun = if split {
            sun.map(|cap| (cap, cap_share(WIDTH, HEIGHT, &radiance, &cap)))
                .filter(|(_, share)| *share >= MIN_SUN_SHARE)
        } else {
            None
        };
        let turn = Turn::new(env.rotation_rad);
        let mut sampler =
            Self::from_fn_with(Grid::for_env(env), radiance, sun, corners, oriented, turn)?;
        if let Some((cap, _)) = sun.filter(|_| from_map) {
            sampler.set_sun_table(CapTable::new(&cap, radiance).map(std::sync::Arc::new));
        }
        Some(sampler)
    }

    /// Gives this table and its oriented ones the cap's radiance table.
    fn set_sun_table(&mut self, table: Option<std::sync::Arc<CapTable>>) {
        for t in self.oriented.iter_mut().flatten() {
            t.sun_table = table.clone();
        }
        self.sun_table = table;
    }

    /// A direction in the sun's cap from (ξ1, ξ2) ∈ [0, 1)², and its weight
    /// 1/p(ω) (solid angle per sample): by the cap's radiance table where it has
    /// one, else uniform (weight Ω). None without a cap.
    #[inline]
    pub fn sample_sun(&self, xi1: f32, xi2: f32) -> Option<(Vec3, f32)> {
        let cap = self.sun.as_ref()?;
        Some(match &self.sun_table {
            Some(t) => {
                let (u1, u2, p_square) = t.sample(xi1, xi2);
                (cap.sample(u1, u2), cap.solid_angle() / p_square)
            }
            None => (cap.sample(xi1, xi2), cap.solid_angle()),
        })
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
        let grid = Grid::even(width, height);
        Self::from_fn_with(grid, radiance, sun, true, oriented, Turn::NONE)
    }

    /// `radiance` and the cap are the world's; the table is built in the map's
    /// frame, which `turn` takes to the world's.
    fn from_fn_with(
        grid: Grid,
        radiance: impl Fn(Vec3) -> Vec3,
        sun_and_share: Option<(SunCap, f32)>,
        corners: bool,
        oriented: bool,
        turn: Turn,
    ) -> Option<Self> {
        let sun = sun_and_share.map(|(cap, _)| cap);
        let sun_share = sun_and_share.map_or(0.0, |(_, share)| share);
        let seen = |d: Vec3| {
            let world = turn.to_world(d);
            let in_cap = sun.is_some_and(|s| s.contains(world));
            (if in_cap { Vec3::ZERO } else { radiance(world) }, in_cap)
        };
        let lum = CellLuminance::new(grid, corners, seen);
        let mut table = Self::table(&lum, None, turn);
        match (&mut table, sun) {
            (Some(t), _) => {
                t.sun = sun;
                t.sun_share = sun_share;
                if oriented {
                    // Halved from even cells, whatever the table's own grid.
                    let even = match grid {
                        Grid { texels: false, .. } => lum,
                        Grid { texels: true, .. } => {
                            CellLuminance::new(Grid::even(WIDTH, HEIGHT), corners, seen)
                        }
                    };
                    t.oriented = oriented_tables(&even, sun, sun_share, turn);
                }
                table
            }
            // Everything is in the cap: a table that is never sampled (density 0).
            (None, Some(sun)) => Some(Self {
                sun: Some(sun),
                sun_table: None,
                sun_share,
                grid: Grid::even(1, 1),
                rows: vec![0.0, 1.0],
                columns: vec![0.0, 1.0],
                shapes: vec![[0; 4]],
                row_density: vec![0.0],
                turn,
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
        self.row_density.iter().any(|&d| d > 0.0)
    }

    /// The table of `lum`'s cells, each flat cell's value times `horizon_mask`
    /// about `normal` at its centre when one is given: each cell's mass is its
    /// mean corner value times its solid angle (sin θ at its centre).
    fn table(lum: &CellLuminance, normal: Option<Vec3>, turn: Turn) -> Option<Self> {
        let grid = lum.grid;
        let (width, height) = grid.cells();
        let mut mass = vec![0.0f64; width * height];
        let mut shapes = Vec::with_capacity(width * height);
        for y in 0..height {
            let (_, v) = grid.uv(0, y, 0.5, 0.5);
            let sin_theta = (PI * v).sin() as f64;
            for x in 0..width {
                let c = y * width + x;
                let mut floor = lum.floor[c];
                if let Some(n) = normal.filter(|_| floor > 0.0) {
                    let (u, v) = grid.uv(x, y, 0.5, 0.5);
                    floor *= horizon_mask(n, uv_to_direction(u, v));
                }
                let corners = lum.corners(x, y, floor).map(f64::from);
                let mean = corners.iter().sum::<f64>() / 4.0;
                mass[c] = mean * sin_theta * grid.area(y);
                let brightest = corners.into_iter().fold(0.0f64, f64::max);
                shapes.push(if brightest > 0.0 {
                    corners.map(|c| encode_shape(c / brightest))
                } else {
                    [0; 4]
                });
            }
        }
        let total: f64 = mass.iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut rows = Vec::with_capacity(height + 1);
        let mut columns = Vec::with_capacity(height * (width + 1));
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
            }
        }
        // Rounding must not leave the last entries short of 1.
        if let Some(last) = rows.last_mut() {
            *last = 1.0;
        }
        for y in 0..height {
            columns[y * (width + 1) + width] = 1.0;
        }
        let row_density = (0..height)
            .map(|y| ((rows[y + 1] - rows[y]) as f64 / grid.area(y)) as f32)
            .collect();
        let row_guide = Guide::new(&rows);
        let column_guides = columns.chunks(width + 1).map(Guide::new).collect();
        Some(Self {
            sun: None,
            sun_table: None,
            sun_share: 0.0,
            grid,
            rows,
            columns,
            shapes,
            row_density,
            turn,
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
        let k = octahedral::cell_of(self.turn.to_map(normal), ORIENTED_SIDE);
        self.oriented
            .get(k)
            .and_then(|t| t.as_ref())
            .unwrap_or(self)
    }

    /// A direction and its solid-angle density from (ξ1, ξ2) in [0, 1)².
    ///
    /// The row and the cell are picked by their masses; within the cell, the
    /// bilinear density of its corners a, b (top), c, d (bottom) is sampled
    /// exactly: v by its marginal, linear from a + b to c + d, then u given v,
    /// linear from lerp(a, c, v) to lerp(b, d, v).
    pub fn sample(&self, xi1: f32, xi2: f32) -> (Vec3, f32) {
        let (y, ry) = pick(&self.rows, &self.row_guide, xi1);
        let w = self.grid.width;
        let cdf = &self.columns[y * (w + 1)..(y + 1) * (w + 1)];
        let (x, rx) = pick(cdf, &self.column_guides[y], xi2);
        let corners = self.cell(x, y);
        let [a, b, c, d] = corners;
        let fy = sample_linear(ry, a + b, c + d);
        let fx = sample_linear(rx, a + (c - a) * fy, b + (d - b) * fy);
        let (u, v) = self.grid.uv(x, y, fx, fy);
        let dir = self.turn.to_world(uv_to_direction(u, v));
        (dir, solid_angle_pdf(corners, fx, fy, v))
    }

    /// Solid-angle density of sampling `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        let (u, v) = direction_to_uv(self.turn.to_map(dir));
        let (x, y, fx, fy) = self.grid.locate(u, v);
        solid_angle_pdf(self.cell(x, y), fx, fy, v)
    }

    /// The density over the square at cell (x, y)'s corners: its row's density ×
    /// its share of the row (off the column CDF) × shape / mean(shape).
    #[inline]
    fn cell(&self, x: usize, y: usize) -> [f32; 4] {
        let w = self.grid.width;
        let at = y * (w + 1) + x;
        let share = self.columns[at + 1] - self.columns[at];
        let q = self.shapes[y * w + x].map(decode_shape);
        let sum = q[0] + q[1] + q[2] + q[3];
        if sum <= 0.0 {
            return [0.0; 4];
        }
        let k = self.row_density[y] * share * 4.0 / sum;
        q.map(|c| k * c)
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

/// Every cell's oriented table, at half the table's resolution per axis, of flat
/// cells (each the brightest of the four it covers, so it stays conservative).
fn oriented_tables(
    lum: &CellLuminance,
    sun: Option<SunCap>,
    sun_share: f32,
    turn: Turn,
) -> Vec<Option<EnvSampler>> {
    let half = lum.halved();
    (0..ORIENTED_SIDE * ORIENTED_SIDE)
        .map(|k| {
            let n = octahedral::cell_direction(k, ORIENTED_SIDE);
            EnvSampler::table(&half, Some(n), turn).map(|mut t| {
                t.sun = sun;
                t.sun_share = sun_share;
                t
            })
        })
        .collect()
}

/// The luminance a table is built from: at every cell corner and, for each cell,
/// the floor its corners are raised to (the brightest of its five points for a
/// flat cell, zero for a bilinear one).
struct CellLuminance {
    grid: Grid,
    /// (columns + 1) × (rows + 1) corner values; empty when every cell is flat.
    vertices: Vec<f32>,
    floor: Vec<f32>,
}

/// How much brighter than its corners' mean a cell's centre may be and still
/// count as bilinear (f32 rounding of the map's own interpolation is far less).
const BILINEAR_SLACK: f32 = 1e-3;

/// How far off a pole (in v) its cells' corners are read.
const POLE_OFFSET: f32 = 1e-5;

impl CellLuminance {
    /// `radiance(d)` (in the table's frame) and whether d lies in the sun's cap.
    /// Read at the centre alone (`corners` false, kept to measure what the
    /// corners buy), every cell is flat at its centre's value: a cell that a
    /// small bright feature (or the rest beside a split cap) lights only in part
    /// then gets the dim side's density, and the lobe's rays that find its bright
    /// part carry weights hundreds of times the mean: fireflies, and a heavy tail
    /// that makes short runs read low.
    fn new(grid: Grid, corners: bool, radiance: impl Fn(Vec3) -> (Vec3, bool)) -> Self {
        let (width, height) = grid.cells();
        let lum = |u: f32, v: f32| {
            let (c, in_cap) = radiance(uv_to_direction(u, v));
            let l = luminance(c);
            (if l.is_finite() { l } else { 0.0 }, in_cap)
        };
        let centre = |x: usize, y: usize| {
            let (u, v) = grid.uv(x, y, 0.5, 0.5);
            lum(u, v)
        };
        if !corners {
            let floor = (0..height)
                .flat_map(|y| (0..width).map(move |x| (x, y)))
                .map(|(x, y)| centre(x, y).0)
                .collect();
            return Self {
                grid,
                vertices: Vec::new(),
                floor,
            };
        }
        let points: Vec<(f32, bool)> = (0..=height)
            .flat_map(|y| (0..=width).map(move |x| (x, y)))
            .map(|(x, y)| {
                // A pole's corners are read just off it, each at its own φ: the
                // lat-long square's top and bottom edges are single directions,
                // but the map's rows next to them vary along u.
                let (u, _) = grid.uv(x.min(width - 1), 0, if x == width { 1.0 } else { 0.0 }, 0.0);
                lum(u, grid.row_v(y).clamp(POLE_OFFSET, 1.0 - POLE_OFFSET))
            })
            .collect();
        let vertices: Vec<f32> = points.iter().map(|p| p.0).collect();
        let floor = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| {
                let at = |dx: usize, dy: usize| points[(y + dy) * (width + 1) + x + dx];
                let four = [at(0, 0), at(1, 0), at(0, 1), at(1, 1)];
                let (mid, mid_in_cap) = centre(x, y);
                let mean = four.iter().map(|p| p.0).sum::<f32>() / 4.0;
                let brightest = four.iter().map(|p| p.0).fold(mid, f32::max);
                let cut = four.iter().any(|p| p.1 != mid_in_cap);
                if cut || mid > mean * (1.0 + BILINEAR_SLACK) + f32::MIN_POSITIVE {
                    brightest
                } else {
                    0.0
                }
            })
            .collect();
        Self {
            grid,
            vertices,
            floor,
        }
    }

    /// The corners of cell (x, y) (top left, top right, bottom left, bottom
    /// right), none below `floor` (all at `floor` without vertices).
    #[inline]
    fn corners(&self, x: usize, y: usize, floor: f32) -> [f32; 4] {
        if self.vertices.is_empty() {
            return [floor; 4];
        }
        let top = y * (self.grid.width + 1) + x;
        let bottom = top + self.grid.width + 1;
        let v = &self.vertices;
        [v[top], v[top + 1], v[bottom], v[bottom + 1]].map(|c| c.max(floor))
    }

    /// Half the resolution per axis, every cell flat at the brightest of the four
    /// it covers (an odd side keeps its cells, flat at their brightest).
    fn halved(&self) -> Self {
        let (w, h) = self.grid.cells();
        let brightest = |x: usize, y: usize| {
            let c = self.corners(x, y, self.floor[y * w + x]);
            c.into_iter().fold(0.0f32, f32::max)
        };
        let halve = w.is_multiple_of(2) && h.is_multiple_of(2);
        let (tw, th) = if halve { (w / 2, h / 2) } else { (w, h) };
        let floor = (0..th)
            .flat_map(|y| (0..tw).map(move |x| (x, y)))
            .map(|(x, y)| {
                if halve {
                    let at = |dx: usize, dy: usize| brightest(2 * x + dx, 2 * y + dy);
                    at(0, 0).max(at(1, 0)).max(at(0, 1)).max(at(1, 1))
                } else {
                    brightest(x, y)
                }
            })
            .collect();
        Self {
            grid: Grid::even(tw, th),
            vertices: Vec::new(),
            floor,
        }
    }
}

/// A corner's luminance over its cell's brightest, t ∈ [0, 1], in a byte: the
/// cube root, so a dim corner keeps its digits as well as a bright one (t down
/// to 10⁻³ within 6%, 0.1 within 1.3%, the brightest exactly).
#[inline]
fn encode_shape(t: f64) -> u8 {
    (255.0 * t.clamp(0.0, 1.0).cbrt()).round() as u8
}

/// The byte's shape value, (q/255)³: what sampling and density both read, so
/// the table is exact for its own samples whatever the rounding.
#[inline]
fn decode_shape(q: u8) -> f32 {
    SHAPES[q as usize]
}

const SHAPES: [f32; 256] = {
    let mut table = [0.0f32; 256];
    let mut q = 0;
    while q < 256 {
        let t = q as f32 / 255.0;
        table[q] = t * t * t;
        q += 1;
    }
    table
};

/// p(u, v) / (2π² sin θ) at (fx, fy) within a cell of these corner densities:
/// the lat-long square maps to the sphere with dω = 2π² sin θ du dv.
#[inline]
fn solid_angle_pdf([a, b, c, d]: [f32; 4], fx: f32, fy: f32, v: f32) -> f32 {
    let sin_theta = (PI * v).sin();
    if sin_theta <= 0.0 {
        return 0.0;
    }
    let top = a + (b - a) * fx;
    let bottom = c + (d - c) * fx;
    (top + (bottom - top) * fy) / (2.0 * PI * PI * sin_theta)
}

/// t ∈ [0, 1] from ξ ∈ [0, 1) for the density ∝ (1 − t)·p0 + t·p1 (p0, p1 ≥ 0,
/// not both 0): the root of the CDF's quadratic, t = ξ(p0 + p1) / (p0 +
/// sqrt(lerp(p0², p1², ξ))), which keeps its digits when p0 ≈ p1 (pbrt-v4's
/// SampleLinear).
#[inline]
fn sample_linear(xi: f32, p0: f32, p1: f32) -> f32 {
    if p0 == p1 {
        return xi;
    }
    let den = p0 + (p0 * p0 + (p1 * p1 - p0 * p0) * xi).max(0.0).sqrt();
    if den > 0.0 {
        (xi * (p0 + p1) / den).min(1.0)
    } else {
        xi
    }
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

    /// A map of random texels spanning three decades of luminance (and colour),
    /// turned by `rotation_deg`.
    fn random_map(width: usize, height: usize, seed: u64, rotation_deg: f32) -> Environment {
        let mut rng = Rng::new(seed);
        let texels = (0..width * height)
            .map(|_| {
                let l = 10f32.powf(3.0 * rng.next_f32() - 1.0);
                Vec3::new(rng.next_f32() + 0.2, 1.0, rng.next_f32() + 0.2) * l
            })
            .collect();
        Environment {
            kind: EnvKind::Map(crate::scene::env::EnvMap {
                width,
                height,
                texels,
            }),
            intensity: 1.5,
            rotation_rad: rotation_deg.to_radians(),
        }
    }

    /// A map's table samples each cell's bilinear shape: χ² over every cell's four
    /// quarters, on the map's texel patches, turned or not.
    #[test]
    fn map_tables_follow_their_bilinear_density_chi_squared() {
        for (i, rotation_deg) in [0.0f32, 121.0].into_iter().enumerate() {
            let env = random_map(16, 8, 5, rotation_deg);
            let s = EnvSampler::build_with(&env, false, true).unwrap();
            assert_eq!(s.grid.cells(), (16, 9));
            // Every cell is one bilinear patch: none is flat (random texels never
            // make one so, but for the pole rows' constant v, whose top and
            // bottom corners agree).
            let flat = s
                .shapes
                .iter()
                .filter(|c| c.iter().all(|&d| d == c[0]))
                .count();
            assert_eq!(flat, 0, "flat cells in a map's table");
            assert_samples_follow_the_density(&s, 1, 7 + i as u64);
        }
    }

    /// On a map's table the density is the luminance itself, up to a constant
    /// and sin θ's variation across a cell (the cell's mass takes sin θ at its
    /// middle): every sample's L/p, times sin θ at its cell's middle over its
    /// own, is the same, turned or not, but for the corners' rounding. Flat
    /// cells on the texel grid spread it as widely as neighbouring texels
    /// differ: here up to 1000×.
    #[test]
    fn a_map_tables_luminance_over_density_is_constant() {
        for rotation_deg in [0.0f32, 37.3] {
            let env = random_map(64, 32, 9, rotation_deg);
            let s = EnvSampler::build(&env).unwrap();
            let mut rng = Rng::new(12);
            let ratios: Vec<f32> = (0..20_000)
                .filter_map(|_| {
                    let (d, p) = s.sample(rng.next_f32(), rng.next_f32());
                    let (u, v) = direction_to_uv(s.turn.to_map(d));
                    let (x, y, _, _) = s.grid.locate(u, v);
                    let (_, middle) = s.grid.uv(x, y, 0.5, 0.5);
                    let sin_ratio = (PI * middle).sin() / (PI * v).sin();
                    // Off the poles, where sin θ's ratio is 0/0.
                    (d.y.abs() < 0.99).then(|| luminance(env.radiance(d)) / p * sin_ratio)
                })
                .collect();
            let mean = ratios.iter().sum::<f32>() / ratios.len() as f32;
            let spread = ratios.iter().map(|r| (r / mean - 1.0).powi(2)).sum::<f32>();
            let rstd = (spread / ratios.len() as f32).sqrt();
            let worst = ratios
                .iter()
                .map(|r| (r / mean - 1.0).abs())
                .fold(0.0f32, f32::max);
            // What is left is the corners' rounding to bytes (`encode_shape`).
            assert!(
                rstd < 5e-3 && worst < 0.03,
                "rotation {rotation_deg}°: L/p spreads by {rstd} about its mean, {worst} at worst"
            );
        }
    }

    /// χ² of `s`'s samples against its table, in bins of `bin`×`bin` cells.
    /// χ² of 200k samples against the table's density, in bins of `bin` × `bin`
    /// cells; at `bin` 1, each cell is split into 2 × 2 quarters, whose masses are
    /// the bilinear density's integrals over them (∫₀^½ (1 − t) dt = 3/8,
    /// ∫₀^½ t dt = 1/8), so the shape within a cell is checked too.
    fn assert_samples_follow_the_density(s: &EnvSampler, bin: usize, seed: u64) {
        let (w, h) = s.grid.cells();
        let split = if bin == 1 { 2 } else { 1 };
        let (bu, bv) = (w * split / bin, h * split / bin);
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
            let (u, v) = direction_to_uv(s.turn.to_map(d));
            let (x, y, fx, fy) = s.grid.locate(u, v);
            let x = (x * split + (split == 2 && fx >= 0.5) as usize) / bin;
            let y = (y * split + (split == 2 && fy >= 0.5) as usize) / bin;
            counts[y * bu + x] += 1;
        }
        assert!(
            mismatched < n / 1000,
            "{mismatched} samples disagree with pdf()"
        );
        let mut expected = vec![0.0f64; bu * bv];
        let part = |i: usize, t: f64| match (split, i) {
            (1, _) => 0.5,
            (_, 0) => 0.375 - 0.25 * t,
            _ => 0.125 + 0.25 * t,
        };
        for y in 0..h {
            for x in 0..w {
                let [a, b, c, d] = s.cell(x, y).map(f64::from);
                for (j, i) in (0..split).flat_map(|j| (0..split).map(move |i| (j, i))) {
                    // ∫ over the part of (1−x)(1−y)a + x(1−y)b + (1−x)y c + xy d.
                    let shape = part(i, 0.0) * part(j, 0.0) * a
                        + part(i, 1.0) * part(j, 0.0) * b
                        + part(i, 0.0) * part(j, 1.0) * c
                        + part(i, 1.0) * part(j, 1.0) * d;
                    let bx = (x * split + i) / bin;
                    let by = (y * split + j) / bin;
                    expected[by * bu + bx] += shape * s.grid.area(y) * n as f64;
                }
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
            assert_eq!(t.grid.cells(), (32, 16));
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

    /// A sun with a core 400× its rim, off the cap's centre (a photographed
    /// sun or a softbox: what `find_sun` caps on a map).
    fn cored(cap: &SunCap) -> impl Fn(Vec3) -> Vec3 + '_ {
        let core = (cap.direction + 0.4 * cap.radius_rad * cap.direction.any_orthonormal_pair().0)
            .normalize();
        move |d: Vec3| {
            let a = d.dot(core).clamp(-1.0, 1.0).acos() / (0.25 * cap.radius_rad);
            Vec3::splat(1.0 + 400.0 * (-a * a).exp())
        }
    }

    /// χ² of the cap table's samples, binned by their direction (recovered in
    /// f64 from the chord and the azimuth, as in the uniform cap's test), against
    /// the density the table reports; and the reported density is the table's
    /// at the point it returns.
    #[test]
    fn cap_table_samples_follow_their_density_chi_squared() {
        use crate::testing::{chi2, chi2_quantile, z_upper};
        let cap = SunCap::new(Vec3::new(0.73, 0.68, -0.09), 7f32.to_radians()).unwrap();
        let t = CapTable::new(&cap, cored(&cap)).unwrap();
        let (k1, k2) = (16usize, 16usize);
        // Each bin holds (RINGS / k1) × (SECTORS / k2) whole cells.
        let mut expected = vec![0.0f64; k1 * k2];
        let n = 400_000;
        for i in 0..RINGS {
            for j in 0..SECTORS {
                let bin = (i * k1 / RINGS) * k2 + j * k2 / SECTORS;
                expected[bin] +=
                    t.density[i * SECTORS + j] as f64 / (RINGS * SECTORS) as f64 * n as f64;
            }
        }
        let (u, v) = (cap.u.as_dvec3(), cap.v.as_dvec3());
        let one_minus_cos_r = 2.0 * (0.5 * cap.radius_rad as f64).sin().powi(2);
        let mut counts = vec![0.0f64; k1 * k2];
        let mut rng = Rng::new(31);
        for _ in 0..n {
            let (u1, u2, p) = t.sample(rng.next_f32(), rng.next_f32());
            // Off a cell's edge (where rounding may take the point across it),
            // the density reported is the table's there.
            let edge = |u: f32, n: usize| {
                let x = u * n as f32;
                (x - x.round()).abs() < 1e-3
            };
            assert!(
                p == t.density(u1, u2) || edge(u1, RINGS) || edge(u2, SECTORS),
                "{p} at ({u1}, {u2}) against {}",
                t.density(u1, u2)
            );
            let d = cap.sample(u1, u2).as_dvec3();
            let a = 0.5 * (d - cap.direction.as_dvec3()).length_squared() / one_minus_cos_r;
            let b = (d.dot(v).atan2(d.dot(u)) / std::f64::consts::TAU).rem_euclid(1.0);
            let bin = ((a * k1 as f64) as usize).min(k1 - 1) * k2
                + ((b * k2 as f64) as usize).min(k2 - 1);
            counts[bin] += 1.0;
        }
        let (stat, dof) = chi2(&counts, &expected);
        assert!(
            stat < chi2_quantile(dof, z_upper(1e-4)),
            "χ² {stat} over {dof}"
        );
    }

    /// Sampled by its table, a cored cap's light Σ L·Ω/p / N matches polar
    /// quadrature (which does not use the table) within 4.5 standard errors, with
    /// a fraction of the variance of uniform samples over the cap.
    #[test]
    fn a_cored_cap_sampled_by_its_table_integrates_it_with_less_variance() {
        let cap = SunCap::new(Vec3::new(-0.58, 0.18, 0.79), 9f32.to_radians()).unwrap();
        let radiance = cored(&cap);
        let t = CapTable::new(&cap, &radiance).unwrap();
        let exact = crate::testing::polar_quadrature(
            cap.direction,
            cap.radius_rad as f64,
            (2000, 512),
            |d| luminance(radiance(d)) as f64,
        );
        let mut rng = Rng::new(8);
        let n = 100_000;
        let (mut s_t, mut s2_t, mut s_u, mut s2_u) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..n {
            let (u1, u2, p) = t.sample(rng.next_f32(), rng.next_f32());
            let x = luminance(radiance(cap.sample(u1, u2))) as f64 * cap.solid_angle() as f64
                / p as f64;
            s_t += x;
            s2_t += x * x;
            let y = luminance(radiance(cap.sample(rng.next_f32(), rng.next_f32()))) as f64
                * cap.solid_angle() as f64;
            s_u += y;
            s2_u += y * y;
        }
        let nf = n as f64;
        let (mean, var) = (s_t / nf, s2_t / nf - (s_t / nf).powi(2));
        let var_uniform = s2_u / nf - (s_u / nf).powi(2);
        assert!(
            (mean - exact).abs() < 4.5 * (var / nf).sqrt(),
            "{mean} ± {} vs {exact}",
            (var / nf).sqrt()
        );
        assert!(
            var < 0.1 * var_uniform,
            "variance {var} against uniform {var_uniform}"
        );
    }

    /// `square_of` inverts `sample` across the cap.
    #[test]
    fn square_of_inverts_the_cap_map() {
        let cap = SunCap::new(Vec3::new(0.2, -0.4, 0.9), 5f32.to_radians()).unwrap();
        let mut rng = Rng::new(3);
        for _ in 0..10_000 {
            let (x1, x2) = (rng.next_f32(), rng.next_f32());
            let (y1, y2) = cap.square_of(cap.sample(x1, x2));
            assert!((y1 - x1).abs() < 2e-3, "{x1} → {y1}");
            // The azimuth is undefined at the centre; elsewhere it comes back.
            let dx2 = (y2 - x2).abs();
            assert!(
                x1 < 1e-3 || dx2.min(1.0 - dx2) < 2e-3,
                "{x2} → {y2} at {x1}"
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
