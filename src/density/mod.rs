//! The groom's density field (docs/model.md §7): the strands' projected area per
//! volume with their tangents' second moment, on a lattice over the fur, and the
//! optical depth a gather ray meets marching through it. Built from `scene` fur,
//! read by the density-field occlusion mode; no ray here touches a strand.
//!
//! Each lattice point holds the six components of
//!
//! ```text
//! S = Σ 2 r Δl · T Tᵀ / h³          (over strand pieces splatted to the point)
//! ```
//!
//! so tr S = 2rλ, the area density, and ωᵀSω / tr S = ⟨(ω·T)²⟩. The extinction of
//! a ray of direction ω is
//!
//! ```text
//! σ(ω) = sqrt( tr S · (tr S − ωᵀSω) ) = 2rλ · sqrt(⟨sin²∠(ω, T)⟩)
//! ```
//!
//! exact for parallel tangents, within 4% of ⟨|sin|⟩ for isotropic ones. S is
//! linear in the strands, so it is splatted (trilinear weights, pieces of at most
//! half a voxel) and read back by trilinear interpolation without bias in the
//! volume integral.
//!
//! A gather ray's transmittance exp(−ρ_f ∫σ) is estimated by residual ratio
//! tracking (docs/model.md §7.2): per block of 4³ cells the mean tensor's σ is
//! taken exactly and only the residual about it is sampled, by tentative
//! collisions against a bound. Most rays read the field a few times, where a
//! quadrature reads it once per voxel.

use glam::Vec3;
use rayon::prelude::*;

use crate::scene::Fur;

mod own;
pub use own::OwnStrand;

/// Lattice points per mean strand length: the coat is resolved in depth.
pub const VOXELS_PER_LENGTH: f32 = 10.0;
/// At most this many lattice points (24 bytes each).
pub const MAX_POINTS: usize = 1 << 22;
/// Empty cells around the fur on every side of the lattice (a splat reaches one).
const PAD: usize = 2;
/// Cells per side of a block: a march's unit, with its own control tensor and
/// residual bound (empty blocks are crossed in one step).
const BLOCK: usize = 4;
/// Below this |estimate| a tracked ray plays Russian roulette: it ends (V = 0)
/// or goes on with its estimate raised back to this, which keeps the
/// expectation and spares the field reads of rays that carry little light.
const ROULETTE: f32 = 0.1;
/// Blocks where the residual's bound gives more than this many tentative
/// collisions per voxel are crossed by quadrature (one read per voxel) instead.
const TRACK_PER_VOXEL: f32 = 1.0;
/// The probed residual, by this: between the probed points and directions it
/// may be a little larger. An estimate past the bound stays unbiased unless its
/// factor 1 − σ_r/σ̄_r would be negative, which is clamped.
const RESIDUAL_MARGIN: f32 = 1.25;

#[derive(Clone, Debug)]
pub struct DensityField {
    /// World position of lattice point (0, 0, 0).
    min: Vec3,
    lattice: Lattice,
    /// Per block of BLOCK³ cells: its control tensor and residual bound.
    blocks: Vec<BlockStats>,
    block_dims: [usize; 3],
    pub build_secs: f64,
}

/// The field's lattice, its point (0, 0, 0) at the field's `min`.
#[derive(Clone, Debug)]
struct Lattice {
    /// The lattice spacing h.
    voxel: f32,
    inv_voxel: f32,
    /// Lattice points per axis (cells are one fewer).
    dims: [usize; 3],
    /// S per lattice point, x fastest: xx, yy, zz, xy, xz, yz.
    values: Vec<[f32; 6]>,
}

/// A piece of strand splatted as one point.
#[derive(Clone, Copy)]
struct Splat {
    position: Vec3,
    /// 2 r Δl: projected area.
    area: f32,
    tangent: Vec3,
}

impl DensityField {
    /// The field of `fur`, or None where there are no strands of any length.
    pub fn build(fur: &Fur) -> Option<Self> {
        Self::build_at(fur, VOXELS_PER_LENGTH)
    }

    /// As `build`, at `voxels_per_length` lattice points per mean strand length.
    pub fn build_at(fur: &Fur, voxels_per_length: f32) -> Option<Self> {
        let start = std::time::Instant::now();
        let strands = fur.strand_count();
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in fur.points.iter().filter(|p| p.is_finite()) {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let total: f64 = (0..strands)
            .map(|s| fur.strand_length(s) as f64)
            .filter(|l| l.is_finite())
            .sum();
        if total.is_nan() || total <= 0.0 || !lo.cmple(hi).all() {
            return None;
        }
        let mean_length = (total / strands as f64) as f32;
        let extent = (hi - lo).max(Vec3::splat(mean_length * 1e-3));
        let volume = extent.x as f64 * extent.y as f64 * extent.z as f64;
        let by_count = (volume / MAX_POINTS as f64).cbrt() as f32;
        let mut voxel = (mean_length / voxels_per_length.max(1.0)).max(by_count);
        // Padding of PAD cells all round and the lattice's +1: grow h until it
        // fits.
        let dims = loop {
            let d = ((extent / voxel).ceil() + (2 * PAD + 1) as f32).as_uvec3();
            let n = d.x as usize * d.y as usize * d.z as usize;
            if n <= MAX_POINTS {
                break [d.x as usize, d.y as usize, d.z as usize];
            }
            voxel *= 1.05;
        };
        let min = lo - Vec3::splat(voxel * PAD as f32);
        let inv_voxel = 1.0 / voxel;
        let splats = splats(fur, voxel * 0.5);
        let values = splat_onto_lattice(&splats, min, inv_voxel, dims);
        let mut field = DensityField {
            min,
            lattice: Lattice {
                voxel,
                inv_voxel,
                dims,
                values,
            },
            blocks: Vec::new(),
            block_dims: [0; 3],
            build_secs: 0.0,
        };
        field.bound_blocks();
        field.build_secs = start.elapsed().as_secs_f64();
        Some(field)
    }

    /// Standard deviation, per axis, of the kernel a strand is smeared by: a
    /// trilinear splat read back trilinearly is, averaged over
    /// the lattice's offset, the tent convolved with itself, of variance
    /// h²/6 + h²/6.
    pub fn kernel_sigma(&self) -> f32 {
        self.lattice.voxel * (1.0f32 / 3.0).sqrt()
    }

    /// Each block's control tensor S_c, the trapezoid mean of the 5³ lattice
    /// points its cells read (about the trilinear field's mean over the block),
    /// and its residual bound: the largest |σ(S_x, ω) − σ(S_c, ω)| over those
    /// points and 13 directions (axes, face and body diagonals), by `RESIDUAL_MARGIN`.
    /// Blocks are independent, so any split over threads gives the same bits.
    fn bound_blocks(&mut self) {
        let l = &self.lattice;
        let dims = l.dims;
        let cells = [dims[0] - 1, dims[1] - 1, dims[2] - 1];
        let bd = cells.map(|c| c.div_ceil(BLOCK));
        let point = |x: usize, y: usize, z: usize| -> [f32; 6] {
            if x < dims[0] && y < dims[1] && z < dims[2] {
                l.values[(z * dims[1] + y) * dims[0] + x]
            } else {
                [0.0; 6]
            }
        };
        let dirs = probe_directions();
        let mut blocks = vec![BlockStats::default(); bd[0] * bd[1] * bd[2]];
        blocks
            .par_chunks_mut(bd[0] * bd[1])
            .enumerate()
            .for_each(|(bz, slab)| {
                for by in 0..bd[1] {
                    for bx in 0..bd[0] {
                        let base = [bx * BLOCK, by * BLOCK, bz * BLOCK];
                        let corners = || {
                            (0..=BLOCK).flat_map(move |k| {
                                (0..=BLOCK).flat_map(move |j| (0..=BLOCK).map(move |i| (i, j, k)))
                            })
                        };
                        let face = |i: usize| if i == 0 || i == BLOCK { 0.5f32 } else { 1.0 };
                        let (mut control, mut weight, mut any) = ([0.0f32; 6], 0.0f32, false);
                        for (i, j, k) in corners() {
                            let v = point(base[0] + i, base[1] + j, base[2] + k);
                            let w = face(i) * face(j) * face(k);
                            any |= v[0] + v[1] + v[2] > 0.0;
                            for c in 0..6 {
                                control[c] += w * v[c];
                            }
                            weight += w;
                        }
                        if !any {
                            continue;
                        }
                        control = control.map(|c| c / weight);
                        let reference = dirs.map(|d| extinction_of(&control, d));
                        let mut residual = 0.0f32;
                        for (i, j, k) in corners() {
                            let v = point(base[0] + i, base[1] + j, base[2] + k);
                            for (d, r) in dirs.iter().zip(&reference) {
                                residual = residual.max((extinction_of(&v, *d) - r).abs());
                            }
                        }
                        slab[by * bd[0] + bx] = BlockStats {
                            control,
                            residual: residual * RESIDUAL_MARGIN,
                            occupied: true,
                        };
                    }
                }
            });
        self.blocks = blocks;
        self.block_dims = bd;
    }

    /// S at `p`, trilinear; zero outside the lattice.
    #[inline]
    fn tensor_at(&self, p: Vec3) -> [f32; 6] {
        trilinear(&self.lattice, (p - self.min) * self.lattice.inv_voxel)
    }

    /// σ(ω) at `p`: the chance per unit length that a ray of direction `dir`
    /// meets a strand (docs/model.md §7), with `own` (a, T), S_own = a T Tᵀ,
    /// taken out where given.
    #[inline]
    pub fn extinction(&self, p: Vec3, dir: Vec3, own: Option<(f32, Vec3)>) -> f32 {
        let mut s = self.tensor_at(p);
        if let Some((a, t)) = own {
            s[0] -= a * t.x * t.x;
            s[1] -= a * t.y * t.y;
            s[2] -= a * t.z * t.z;
            s[3] -= a * t.x * t.y;
            s[4] -= a * t.x * t.z;
            s[5] -= a * t.y * t.z;
        }
        extinction_of(&s, dir)
    }

    /// The optical depth ∫σ ds along `dir` (unit) from `origin` up to `tmax`;
    /// `own` is the strand the ray leaves, whose share of the field it must
    /// not meet.
    ///
    /// A quadrature: the ray is cut into intervals one voxel long, each read
    /// once at an offset hashed from the ray (stratified and deterministic, with
    /// no lattice-aligned bands); blocks that hold nothing are stepped over whole.
    /// The reference the tracked estimate of `transmittance` is tested against.
    pub fn optical_depth(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        own: Option<&OwnStrand>,
    ) -> f32 {
        let Some((t0, t1)) = self.clip(origin, dir, tmax) else {
            return 0.0;
        };
        let phase = RayRng::new(point_key(origin), dir).next_f32();
        let mut tau = 0.0f32;
        for (block, t, exit) in self.walk(origin, dir, t0, t1) {
            if block.occupied {
                tau += self.quadrature(origin, dir, t, exit, own, phase);
            }
        }
        tau
    }

    /// An estimate of the transmittance exp(−ρ ∫σ ds) along `dir` (unit) from
    /// `origin` up to `tmax`, with `own` as in `optical_depth`: its expectation
    /// over the ray's own random numbers is the transmittance of the field.
    /// Those are hashed from `key` and `dir`, so the same bits on every run and
    /// thread; a caller gives a key that stays with the point (a cache node's
    /// strand and arc length), so a node keeps its estimate from frame to frame
    /// while its origin follows the camera.
    ///
    /// Residual ratio tracking (Novák, Selle and Jarosz 2014; docs/model.md
    /// §7.2): in each block the control σ_c(ω) of the block's mean tensor is
    /// taken exactly, exp(−ρ σ_c ℓ), and the residual σ − σ_c by tentative
    /// collisions at rate ρσ̄_r, each multiplying the estimate by
    /// 1 − (σ − σ_c)/σ̄_r, so E[Π] = exp(−ρ∫(σ − σ_c)). A factor passes 1 where
    /// σ < σ_c, which keeps the estimate unbiased (it may pass 1 for a ray);
    /// one below 0, where the probed bound is exceeded, is rare, and only the
    /// final estimate is kept from negative. Below `ROULETTE` it plays Russian
    /// roulette. Blocks so uneven that tracking would read more than once per
    /// voxel take the quadrature.
    pub fn transmittance(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        own: Option<&OwnStrand>,
        rho: f32,
        key: u64,
    ) -> f32 {
        if !(rho > 0.0 && rho.is_finite()) {
            return 1.0;
        }
        let Some((t0, t1)) = self.clip(origin, dir, tmax) else {
            return 1.0;
        };
        let h = self.lattice.voxel;
        let mut rng = RayRng::new(key, dir);
        let phase = rng.next_f32();
        let mut v = 1.0f32;
        for (block, t, exit) in self.walk(origin, dir, t0, t1) {
            if !block.occupied {
                continue;
            }
            let span = exit - t;
            // The control's share, exp(−ρ σ_c span), is exact; the residual
            // σ − σ_c is tracked at rate ρ σ̄_r.
            let control = extinction_of(&block.control, dir);
            let mut m = rho * block.residual;
            let near_own = own.filter(|o| o.reaches(t, dir));
            if let Some(o) = near_own {
                m += rho * o.peak(dir);
            }
            if m * h > TRACK_PER_VOXEL {
                let tau = self.quadrature(origin, dir, t, exit, own, phase);
                v *= (-(rho * tau)).exp();
                if !roulette(&mut v, &mut rng) {
                    return 0.0;
                }
                continue;
            }
            v *= (-(rho * control * span)).exp();
            if !roulette(&mut v, &mut rng) {
                return 0.0;
            }
            if m <= 0.0 {
                continue;
            }
            let mut s = t;
            loop {
                // 1 − u ∈ (0, 1]: a finite free path.
                s -= (1.0 - rng.next_f32()).ln() / m;
                if s >= exit {
                    break;
                }
                let share = near_own.and_then(|o| o.share(s, dir));
                let residual = self.extinction(origin + dir * s, dir, share) - control;
                v *= 1.0 - rho * residual / m;
                if !roulette(&mut v, &mut rng) {
                    return 0.0;
                }
            }
        }
        // Below 0 only where a residual passed its probed bound: rare, and an
        // image must never hold negative light.
        v.max(0.0)
    }

    /// The blocks the ray crosses over [t0, t1), in order, as (stats, enter,
    /// leave): a 3D DDA over the block grid (Amanatides and Woo 1987).
    fn walk(&self, origin: Vec3, dir: Vec3, t0: f32, t1: f32) -> BlockWalk<'_> {
        let size = BLOCK as f32 * self.lattice.voxel;
        let p = (origin + dir * t0 - self.min) / size;
        let mut walk = BlockWalk {
            stats: &self.blocks,
            dims: self.block_dims,
            block: [0; 3],
            step: [0; 3],
            next: [f32::INFINITY; 3],
            delta: [f32::INFINITY; 3],
            t: t0,
            t1,
        };
        for a in 0..3 {
            let b = (p[a].max(0.0) as usize).min(self.block_dims[a] - 1);
            walk.block[a] = b;
            let d = dir[a];
            if d > 0.0 {
                walk.step[a] = 1;
                walk.delta[a] = size / d;
                walk.next[a] = t0 + ((b + 1) as f32 - p[a]) * size / d;
            } else if d < 0.0 {
                walk.step[a] = -1;
                walk.delta[a] = -size / d;
                walk.next[a] = t0 + (b as f32 - p[a]) * size / d;
            }
        }
        walk
    }

    /// ∫σ ds over [t, exit) by intervals of at most a voxel, each read at
    /// `phase` of its length.
    #[inline]
    fn quadrature(
        &self,
        origin: Vec3,
        dir: Vec3,
        t: f32,
        exit: f32,
        own: Option<&OwnStrand>,
        phase: f32,
    ) -> f32 {
        let h = self.lattice.voxel;
        let mut tau = 0.0f32;
        let mut s = t;
        while s < exit {
            let len = h.min(exit - s);
            let at = s + phase * len;
            let share = own.and_then(|o| o.share(at, dir));
            tau += self.extinction(origin + dir * at, dir, share) * len;
            s += len;
        }
        tau
    }

    /// The part [t0, t1) of the ray inside the lattice's cells and before tmax.
    fn clip(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Option<(f32, f32)> {
        let l = &self.lattice;
        let lo = self.min;
        let hi = self.min
            + Vec3::new(
                (l.dims[0] - 1) as f32,
                (l.dims[1] - 1) as f32,
                (l.dims[2] - 1) as f32,
            ) * l.voxel;
        let (mut t0, mut t1) = (0.0f32, tmax);
        for a in 0..3 {
            let (o, d) = (origin[a], dir[a]);
            if d == 0.0 {
                if o < lo[a] || o > hi[a] {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / d;
            let (mut ta, mut tb) = ((lo[a] - o) * inv, (hi[a] - o) * inv);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
        }
        (t0 < t1 && t0.is_finite()).then_some((t0, t1))
    }
}

/// S at lattice position `g`, trilinear; zero outside the lattice.
#[inline]
fn trilinear(lattice: &Lattice, g: Vec3) -> [f32; 6] {
    let (dims, values) = (lattice.dims, &lattice.values);
    let cells = [dims[0] - 1, dims[1] - 1, dims[2] - 1];
    if !(g.x >= 0.0 && g.y >= 0.0 && g.z >= 0.0)
        || g.x >= cells[0] as f32
        || g.y >= cells[1] as f32
        || g.z >= cells[2] as f32
    {
        return [0.0; 6];
    }
    let (ix, iy, iz) = (g.x as usize, g.y as usize, g.z as usize);
    let f = g - Vec3::new(ix as f32, iy as f32, iz as f32);
    let mut out = [0.0f32; 6];
    let (nx, nxy) = (dims[0], dims[0] * dims[1]);
    let base = (iz * dims[1] + iy) * dims[0] + ix;
    for (dx, dy, dz) in CORNERS {
        let w = (if dx == 1 { f.x } else { 1.0 - f.x })
            * (if dy == 1 { f.y } else { 1.0 - f.y })
            * (if dz == 1 { f.z } else { 1.0 - f.z });
        let v = &values[base + dx + dy * nx + dz * nxy];
        for c in 0..6 {
            out[c] += w * v[c];
        }
    }
    out
}

const CORNERS: [(usize, usize, usize); 8] = [
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (1, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
];

/// σ from S: sqrt(tr S · (tr S − ωᵀSω)), never negative or NaN.
#[inline]
pub fn extinction_of(s: &[f32; 6], w: Vec3) -> f32 {
    let tr = s[0] + s[1] + s[2];
    if tr.is_nan() || tr <= 0.0 {
        return 0.0;
    }
    let q = s[0] * w.x * w.x
        + s[1] * w.y * w.y
        + s[2] * w.z * w.z
        + 2.0 * (s[3] * w.x * w.y + s[4] * w.x * w.z + s[5] * w.y * w.z);
    (tr * (tr - q)).max(0.0).sqrt()
}

/// What a march needs of one block of BLOCK³ cells.
#[derive(Clone, Copy, Debug, Default)]
struct BlockStats {
    /// S_c: the block's mean tensor, the control whose σ_c(ω) a ray's
    /// transmittance takes exactly.
    control: [f32; 6],
    /// σ̄_r ≥ |σ − σ_c| over the block (about: probed, with a margin), the rate
    /// of the residual's tentative collisions.
    residual: f32,
    /// Whether any of its cells reads a non-zero S.
    occupied: bool,
}

/// 13 directions, one of each ± pair of the axes, face and body diagonals, at
/// which a block's residual is probed.
fn probe_directions() -> [Vec3; 13] {
    let mut out = [Vec3::X; 13];
    let mut n = 0;
    for x in -1i32..=1 {
        for y in -1i32..=1 {
            for z in -1i32..=1 {
                let v = Vec3::new(x as f32, y as f32, z as f32);
                // One of each pair: the first non-zero component positive.
                let first = if x != 0 {
                    x
                } else if y != 0 {
                    y
                } else {
                    z
                };
                if first > 0 {
                    out[n] = v.normalize();
                    n += 1;
                }
            }
        }
    }
    out
}

/// The blocks a ray crosses (`DensityField::walk`).
struct BlockWalk<'a> {
    stats: &'a [BlockStats],
    dims: [usize; 3],
    block: [usize; 3],
    step: [isize; 3],
    /// Where the ray crosses the next block face on each axis.
    next: [f32; 3],
    /// The distance between faces on each axis.
    delta: [f32; 3],
    t: f32,
    t1: f32,
}

impl<'a> Iterator for BlockWalk<'a> {
    type Item = (&'a BlockStats, f32, f32);

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        // NaN ends the walk too.
        if self.t.partial_cmp(&self.t1) != Some(std::cmp::Ordering::Less) {
            return None;
        }
        let a = if self.next[0] <= self.next[1] && self.next[0] <= self.next[2] {
            0
        } else if self.next[1] <= self.next[2] {
            1
        } else {
            2
        };
        let [x, y, z] = self.block;
        let stats = &self.stats[(z * self.dims[1] + y) * self.dims[0] + x];
        let (enter, exit) = (self.t, self.next[a].min(self.t1));
        self.t = exit.max(enter);
        let b = self.block[a] as isize + self.step[a];
        if b < 0 || b as usize >= self.dims[a] {
            self.t = self.t1;
        } else {
            self.block[a] = b as usize;
            self.next[a] += self.delta[a];
        }
        Some((stats, enter, exit))
    }
}

/// Russian roulette below `ROULETTE`: false where the ray ends, else `v` is
/// kept or raised back to ±`ROULETTE` (E[v] unchanged: survival has chance
/// |v| / ROULETTE).
#[inline]
fn roulette(v: &mut f32, rng: &mut RayRng) -> bool {
    if v.abs() >= ROULETTE {
        return true;
    }
    if rng.next_f32() * ROULETTE < v.abs() {
        *v = ROULETTE.copysign(*v);
        true
    } else {
        false
    }
}

/// A key from a point's bits, for a ray whose caller has no steadier one.
#[inline]
pub fn point_key(p: Vec3) -> u64 {
    ((p.x.to_bits() as u64) << 32 | p.y.to_bits() as u64) ^ (p.z.to_bits() as u64).rotate_left(17)
}

/// A ray's own random numbers, seeded from a key and its direction: every ray
/// samples the field at its own points, so sums over many rays have no banding,
/// and a ray gives the same bits on every run and thread.
struct RayRng(u64);

impl RayRng {
    #[inline]
    fn new(key: u64, dir: Vec3) -> Self {
        let mut h = 0x9e37_79b9_7f4a_7c15u64 ^ key;
        h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 31;
        for v in [dir.x, dir.y, dir.z] {
            h ^= v.to_bits() as u64;
            h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
            h ^= h >> 31;
        }
        Self(h)
    }

    /// Uniform in [0, 1) (splitmix64, 24 bits).
    #[inline]
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// Every strand cut into pieces of at most `piece` length, in strand order.
fn splats(fur: &Fur, piece: f32) -> Vec<Splat> {
    let per_strand: Vec<Vec<Splat>> = (0..fur.strand_count())
        .into_par_iter()
        .map(|s| {
            let range = fur.point_range(s);
            let (pts, radii) = (&fur.points[range.clone()], &fur.radii[range]);
            let mut out = Vec::new();
            for i in 1..pts.len() {
                let (a, b) = (pts[i - 1], pts[i]);
                let len = a.distance(b);
                if !(len > 0.0 && len.is_finite()) {
                    continue;
                }
                let tangent = (b - a) / len;
                let n = (len / piece).ceil().clamp(1.0, 1e6) as usize;
                for k in 0..n {
                    let u = (k as f32 + 0.5) / n as f32;
                    let r = radii[i - 1] + (radii[i] - radii[i - 1]) * u;
                    out.push(Splat {
                        position: a + (b - a) * u,
                        area: 2.0 * r.max(0.0) * len / n as f32,
                        tangent,
                    });
                }
            }
            out
        })
        .collect();
    per_strand.concat()
}

/// Trilinear splat of every piece, as S density (÷ h³). Parallel over lattice
/// layers in z, each summing its pieces in strand order: the same bits for any
/// thread count.
fn splat_onto_lattice(
    splats: &[Splat],
    min: Vec3,
    inv_voxel: f32,
    dims: [usize; 3],
) -> Vec<[f32; 6]> {
    let cells_z = dims[2] - 1;
    // Counting sort by cell layer, stable.
    let layer_of = |s: &Splat| {
        let gz = (s.position.z - min.z) * inv_voxel;
        (gz.max(0.0) as usize).min(cells_z - 1)
    };
    let mut starts = vec![0usize; cells_z + 1];
    for s in splats {
        starts[layer_of(s) + 1] += 1;
    }
    for i in 1..starts.len() {
        starts[i] += starts[i - 1];
    }
    let mut fill = starts.clone();
    let mut sorted = vec![0u32; splats.len()];
    for (i, s) in splats.iter().enumerate() {
        let l = layer_of(s);
        sorted[fill[l]] = i as u32;
        fill[l] += 1;
    }
    let inv_volume = inv_voxel * inv_voxel * inv_voxel;
    let layer = dims[0] * dims[1];
    let mut values = vec![[0.0f32; 6]; layer * dims[2]];
    values
        .par_chunks_mut(layer)
        .enumerate()
        .for_each(|(z, slice)| {
            // Pieces in cell layers z − 1 (upper corner) and z (lower corner).
            for cz in [z.wrapping_sub(1), z] {
                if cz >= cells_z {
                    continue;
                }
                for &i in &sorted[starts[cz]..starts[cz + 1]] {
                    let s = &splats[i as usize];
                    let g = (s.position - min) * inv_voxel;
                    let fz = (g.z - cz as f32).clamp(0.0, 1.0);
                    let wz = if cz == z { 1.0 - fz } else { fz };
                    let ix = (g.x.max(0.0) as usize).min(dims[0] - 2);
                    let iy = (g.y.max(0.0) as usize).min(dims[1] - 2);
                    let fx = (g.x - ix as f32).clamp(0.0, 1.0);
                    let fy = (g.y - iy as f32).clamp(0.0, 1.0);
                    let a = s.area * inv_volume * wz;
                    let t = s.tangent;
                    let m = [
                        t.x * t.x,
                        t.y * t.y,
                        t.z * t.z,
                        t.x * t.y,
                        t.x * t.z,
                        t.y * t.z,
                    ];
                    for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
                        for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
                            let w = a * wx * wy;
                            let v = &mut slice[(iy + dy) * dims[0] + ix + dx];
                            for c in 0..6 {
                                v[c] += w * m[c];
                            }
                        }
                    }
                }
            }
        });
    values
}

#[cfg(test)]
mod tests;
