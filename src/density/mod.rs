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

use glam::Vec3;
use rayon::prelude::*;

use crate::scene::Fur;

mod own;
pub use own::OwnStrand;

/// Lattice points per mean strand length: the coat is resolved in depth.
pub const VOXELS_PER_LENGTH: f32 = 10.0;
/// At most this many lattice points (24 bytes each).
pub const MAX_POINTS: usize = 1 << 22;
/// Empty cells around the fur on every side of the finest lattice.
const PAD: usize = 8;
/// Cells per side of an occupancy block (empty blocks are skipped in one step).
const BLOCK: usize = 4;
/// A march stops once ρτ passes this: V = exp(−ρτ) is below 1e-3 and the
/// ray's light is taken as blocked.
pub const DEPTH_LIMIT: f32 = 7.0;

#[derive(Clone, Debug)]
pub struct DensityField {
    /// World position of lattice point (0, 0, 0) of every level.
    min: Vec3,
    /// The lattice at spacing h, then coarser copies at 2h and 4h (each
    /// filtered by [¼ ½ ¼] per axis, which keeps the volume integral), read by
    /// the far part of a march.
    levels: [Level; 3],
    /// Per block of BLOCK³ cells: whether any of its cells can read a non-zero S.
    occupied: Vec<bool>,
    block_dims: [usize; 3],
    pub build_secs: f64,
}

/// One lattice of the field, its point (0, 0, 0) at the field's `min`.
#[derive(Clone, Debug)]
struct Level {
    /// The lattice spacing.
    voxel: f32,
    inv_voxel: f32,
    /// Lattice points per axis (cells are one fewer).
    dims: [usize; 3],
    /// S per lattice point, x fastest: xx, yy, zz, xy, xz, yz.
    values: Vec<[f32; 6]>,
}

impl Level {
    /// The lattice of twice the spacing, filtered by [¼ ½ ¼] per axis.
    fn halved(&self) -> Level {
        let d = self.dims.map(|n| n.div_ceil(2) + 1);
        let fine = |x: isize, y: isize, z: isize| -> Option<&[f32; 6]> {
            let ok = |v: isize, n: usize| v >= 0 && (v as usize) < n;
            (ok(x, self.dims[0]) && ok(y, self.dims[1]) && ok(z, self.dims[2])).then(|| {
                &self.values[(z as usize * self.dims[1] + y as usize) * self.dims[0] + x as usize]
            })
        };
        let layer = d[0] * d[1];
        let mut values = vec![[0.0f32; 6]; layer * d[2]];
        values
            .par_chunks_mut(layer)
            .enumerate()
            .for_each(|(z, slice)| {
                for y in 0..d[1] {
                    for x in 0..d[0] {
                        let mut acc = [0.0f32; 6];
                        for (dz, wz) in [(-1isize, 0.25f32), (0, 0.5), (1, 0.25)] {
                            for (dy, wy) in [(-1isize, 0.25f32), (0, 0.5), (1, 0.25)] {
                                for (dx, wx) in [(-1isize, 0.25f32), (0, 0.5), (1, 0.25)] {
                                    let at = fine(
                                        2 * x as isize + dx,
                                        2 * y as isize + dy,
                                        2 * z as isize + dz,
                                    );
                                    if let Some(v) = at {
                                        let w = wx * wy * wz;
                                        for c in 0..6 {
                                            acc[c] += w * v[c];
                                        }
                                    }
                                }
                            }
                        }
                        slice[y * d[0] + x] = acc;
                    }
                }
            });
        Level {
            voxel: self.voxel * 2.0,
            inv_voxel: self.inv_voxel * 0.5,
            dims: d,
            values,
        }
    }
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
        let mut voxel = (mean_length / VOXELS_PER_LENGTH).max(by_count);
        // Padding of PAD cells all round (the 4h level's smear reaches ~7 cells
        // past the last strand), and the lattice's +1: grow h until it fits.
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
        let fine = Level {
            voxel,
            inv_voxel,
            dims,
            values,
        };
        let half = fine.halved();
        let quarter = half.halved();
        let mut field = DensityField {
            min,
            levels: [fine, half, quarter],
            occupied: Vec::new(),
            block_dims: [0; 3],
            build_secs: 0.0,
        };
        field.mark_blocks();
        field.build_secs = start.elapsed().as_secs_f64();
        Some(field)
    }

    /// Standard deviation, per axis, of the kernel a strand is smeared by on the
    /// finest level: a trilinear splat read back trilinearly is, averaged over
    /// the lattice's offset, the tent convolved with itself, of variance
    /// h²/6 + h²/6.
    pub fn kernel_sigma(&self) -> f32 {
        self.levels[0].voxel * (1.0f32 / 3.0).sqrt()
    }

    fn mark_blocks(&mut self) {
        let fine = &self.levels[0];
        let dims = fine.dims;
        let cells = [dims[0] - 1, dims[1] - 1, dims[2] - 1];
        let bd = cells.map(|c| c.div_ceil(BLOCK));
        let mut occupied = vec![false; bd[0] * bd[1] * bd[2]];
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let v = fine.values[(z * dims[1] + y) * dims[0] + x];
                    if v[0] + v[1] + v[2] <= 0.0 {
                        continue;
                    }
                    // Every cell with this point as a corner reads it.
                    for bz in block_range(z, cells[2]) {
                        for by in block_range(y, cells[1]) {
                            for bx in block_range(x, cells[0]) {
                                occupied[(bz * bd[1] + by) * bd[0] + bx] = true;
                            }
                        }
                    }
                }
            }
        }
        // The coarse levels smear a strand up to ~7 fine cells out; grow the
        // marked blocks by two all round so a march never skips what they hold.
        let mut grown = occupied.clone();
        for bz in 0..bd[2] {
            for by in 0..bd[1] {
                for bx in 0..bd[0] {
                    if !occupied[(bz * bd[1] + by) * bd[0] + bx] {
                        continue;
                    }
                    for z in bz.saturating_sub(2)..(bz + 3).min(bd[2]) {
                        for y in by.saturating_sub(2)..(by + 3).min(bd[1]) {
                            for x in bx.saturating_sub(2)..(bx + 3).min(bd[0]) {
                                grown[(z * bd[1] + y) * bd[0] + x] = true;
                            }
                        }
                    }
                }
            }
        }
        self.occupied = grown;
        self.block_dims = bd;
    }

    /// S at `p` on level `level` (0 the finest), trilinear; zero outside the
    /// lattice.
    #[inline]
    pub fn tensor_at(&self, p: Vec3, level: usize) -> [f32; 6] {
        let l = &self.levels[level.min(self.levels.len() - 1)];
        trilinear(l, (p - self.min) * l.inv_voxel)
    }

    /// σ(ω) at `p` on `level`: the chance per unit length that a ray of
    /// direction `dir` meets a strand (docs/model.md §7), with `own` (a, T),
    /// S_own = a T Tᵀ, taken out where given.
    #[inline]
    pub fn extinction(&self, p: Vec3, dir: Vec3, level: usize, own: Option<(f32, Vec3)>) -> f32 {
        let mut s = self.tensor_at(p, level);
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

    /// The optical depth ∫σ ds along `dir` (unit) from `origin` up to `tmax`,
    /// stopping early past `limit`; `own` is the strand the ray leaves, whose
    /// share of the field it must not meet.
    ///
    /// The ray is cut into intervals, each read once at an offset hashed from the
    /// ray (a stratified, deterministic quadrature with no lattice-aligned
    /// bands): one voxel long on the finest level up to `NEAR` voxels out, then
    /// two voxels on the 2h level up to `MID`, then four on the 4h level, as a
    /// cone's footprint widens. Blocks of the finest level that hold nothing
    /// are stepped over whole.
    pub fn optical_depth(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        own: Option<&OwnStrand>,
        limit: f32,
    ) -> f32 {
        let Some((t0, t1)) = self.clip(origin, dir, tmax) else {
            return 0.0;
        };
        let fine = &self.levels[0];
        let h = fine.voxel;
        let phase = ray_phase(origin, dir);
        let cells = [fine.dims[0] - 1, fine.dims[1] - 1, fine.dims[2] - 1];
        let mut tau = 0.0f32;
        let mut t = t0;
        while t < t1 {
            // The block the interval starts in: an empty one is skipped whole.
            let g = (origin + dir * t - self.min) * fine.inv_voxel;
            let cell = [
                (g.x.max(0.0) as usize).min(cells[0] - 1),
                (g.y.max(0.0) as usize).min(cells[1] - 1),
                (g.z.max(0.0) as usize).min(cells[2] - 1),
            ];
            let b = [cell[0] / BLOCK, cell[1] / BLOCK, cell[2] / BLOCK];
            let bi = (b[2] * self.block_dims[1] + b[1]) * self.block_dims[0] + b[0];
            if !self.occupied[bi] {
                let exit = self.block_exit(g, dir, b) * h;
                t += exit.max(1e-3 * h);
                continue;
            }
            let level = if t < NEAR * h {
                0
            } else if t < MID * h {
                1
            } else {
                2
            };
            let ds = h * (1u32 << level) as f32;
            let len = ds.min(t1 - t);
            let at = t + phase * len;
            // The own strand's smear lies within a few σ_k of the origin, where
            // the march reads the finest level.
            let own_share = own.filter(|_| level == 0).and_then(|o| o.share(at, dir));
            tau += self.extinction(origin + dir * at, dir, level, own_share) * len;
            if tau > limit {
                break;
            }
            t += len;
        }
        tau
    }

    /// Distance, in voxels, from lattice position `g` to where a ray of `dir`
    /// leaves block `b`.
    fn block_exit(&self, g: Vec3, dir: Vec3, b: [usize; 3]) -> f32 {
        let lo = Vec3::new(b[0] as f32, b[1] as f32, b[2] as f32) * BLOCK as f32;
        let hi = lo + BLOCK as f32;
        let mut exit = f32::INFINITY;
        for a in 0..3 {
            let d = dir[a];
            if d > 0.0 {
                exit = exit.min((hi[a] - g[a]) / d);
            } else if d < 0.0 {
                exit = exit.min((lo[a] - g[a]) / d);
            }
        }
        exit.max(0.0)
    }

    /// The part [t0, t1) of the ray inside the lattice's cells and before tmax.
    fn clip(&self, origin: Vec3, dir: Vec3, tmax: f32) -> Option<(f32, f32)> {
        let lo = self.min;
        let hi = self.min
            + Vec3::new(
                (self.levels[0].dims[0] - 1) as f32,
                (self.levels[0].dims[1] - 1) as f32,
                (self.levels[0].dims[2] - 1) as f32,
            ) * self.levels[0].voxel;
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

/// Where a march moves from the finest level to the 2h one, and on to the 4h
/// one, in voxels from the origin.
const NEAR: f32 = 8.0;
const MID: f32 = 24.0;

/// S at lattice position `g` of `level`, trilinear; zero outside it.
#[inline]
fn trilinear(level: &Level, g: Vec3) -> [f32; 6] {
    let (dims, values) = (level.dims, &level.values);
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

/// Blocks whose cells have lattice point `i` as a corner (cells i − 1 and i).
fn block_range(i: usize, cells: usize) -> std::ops::RangeInclusive<usize> {
    let first = i.saturating_sub(1).min(cells - 1) / BLOCK;
    let last = i.min(cells - 1) / BLOCK;
    first..=last
}

/// A per-ray offset in [0, 1) from the ray's bits: every ray samples the field on
/// its own lattice of points, so sums over many rays have no banding.
#[inline]
fn ray_phase(origin: Vec3, dir: Vec3) -> f32 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for v in [origin.x, origin.y, origin.z, dir.x, dir.y, dir.z] {
        h ^= v.to_bits() as u64;
        h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 31;
    }
    (h >> 40) as f32 / (1u64 << 24) as f32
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
