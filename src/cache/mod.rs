//! The per-strand reflection cache (docs/model.md §5, docs/design.md step 3). Irradiance jumps
//! between neighbouring strands but varies smoothly along one, so diffuse and
//! specular radiance are gathered at a few nodes along each visible strand and read
//! back at every hit by interpolation in t.
//!
//! The layout depends on the visible strands, their projected pixel lengths and the
//! densities; it knows nothing of images. Node sums are kept beside the layout so a
//! density change can carry every surviving node's sums into the new layout.

pub mod lattice;

use glam::Vec3;
use rayon::prelude::*;

use crate::scene::camera::CameraRays;
use crate::scene::fur::Fur;
use crate::shading::gather::LobeSum;
pub use lattice::{NodeSet, MAX_LEVEL};

/// What the artist sets: densities in cache samples per pixel of a strand's
/// projected length, per lobe; 0 turns a lobe's cache off. Also the preset's
/// `[cache]` section.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheSettings {
    pub enabled: bool,
    pub diffuse_density: f32,
    pub specular_density: f32,
    /// Strands shorter than this on screen (pixels) are shaded at every hit.
    pub min_pixel_length: f32,
    /// Fixed nested lattices (true) or nodes placed per frame from the count.
    pub lattice: bool,
}

impl Default for CacheSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            // Measured on default.toml (compare --cache): below ~1 diffuse node per
            // pixel the shared nodes' noise shows; specular tolerates half that.
            diffuse_density: 1.0,
            specular_density: 0.5,
            min_pixel_length: 3.0,
            lattice: true,
        }
    }
}

impl CacheSettings {
    pub fn density(&self, lobe: CacheLobe) -> f32 {
        match lobe {
            CacheLobe::Diffuse => self.diffuse_density,
            CacheLobe::Specular => self.specular_density,
        }
    }

    fn node_set(&self, lobe: CacheLobe, pixel_length: f32) -> Option<NodeSet> {
        let density = self.density(lobe);
        // A NaN length is not long enough either.
        let long_enough = pixel_length >= self.min_pixel_length;
        if !self.enabled || density <= 0.0 || !long_enough {
            return None;
        }
        let samples = density as f64 * pixel_length as f64;
        Some(if self.lattice {
            NodeSet::lattice(samples)
        } else {
            NodeSet::uniform(samples)
        })
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CacheLobe {
    Diffuse,
    Specular,
}

impl CacheLobe {
    pub const BOTH: [CacheLobe; 2] = [CacheLobe::Diffuse, CacheLobe::Specular];

    fn index(self) -> usize {
        self as usize
    }
}

/// Where a gather at a node starts and looks from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    pub strand: u32,
    /// Key on the finest lattice (or the uniform tag): names the node's random stream.
    pub key: u64,
    pub t: f32,
    /// On the strand's camera-facing side, where its primary hits lie.
    pub position: Vec3,
    /// Radial normal of that side.
    pub normal: Vec3,
    pub tangent: Vec3,
    /// Unit direction from the node to the camera (docs/model.md §5).
    pub eye: Vec3,
    pub radius: f32,
}

/// One lobe of one visible strand. Only the lattice slots some hit of the strand
/// reads are stored (at `first .. first + count`, ascending): the lattice is fixed,
/// so leaving out nodes nobody reads changes no shading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LobeNodes {
    pub first: u32,
    pub count: u32,
    pub set: NodeSet,
}

impl LobeNodes {
    /// Storage index of lattice slot `slot`, if stored.
    fn index(&self, slot: u32, slots: &[u32]) -> Option<usize> {
        let range = self.first as usize..(self.first + self.count) as usize;
        let k = slots[range].binary_search(&slot).ok()?;
        Some(self.first as usize + k)
    }
}

/// Where one hit reads one lobe of the cache: up to four node indices and their
/// weights (a zero weight is an unused tap).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Taps {
    pub index: [u32; 4],
    pub weight: [f32; 4],
}

impl Taps {
    pub const NONE: Taps = Taps {
        index: [u32::MAX; 4],
        weight: [0.0; 4],
    };
}

/// The strands the primary pass saw, sorted by id, each with the t of its hits
/// (strand i's hits are `t[first[i] .. first[i + 1]]`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Visible {
    pub strands: Vec<u32>,
    pub first: Vec<u32>,
    pub t: Vec<f32>,
}

impl Visible {
    /// From (strand, t) of every hit, in any order.
    pub fn from_hits(hits: Vec<(u32, f32)>) -> Self {
        // A counting sort by strand (ids are dense), then each strand's few t sorted
        // in parallel: equal t are equal values, so the order is the same for any
        // thread count, and the same as one sort by (strand, t).
        let Some(max) = hits.iter().map(|h| h.0).max() else {
            return Visible {
                first: vec![0],
                ..Default::default()
            };
        };
        let mut start = vec![0u32; max as usize + 2];
        for h in &hits {
            start[h.0 as usize + 1] += 1;
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut t = vec![0.0f32; hits.len()];
        let mut next = start.clone();
        for (strand, ht) in hits {
            let slot = &mut next[strand as usize];
            t[*slot as usize] = ht;
            *slot += 1;
        }
        let mut v = Visible {
            t,
            ..Default::default()
        };
        for (strand, w) in start.windows(2).enumerate() {
            if w[1] > w[0] {
                v.strands.push(strand as u32);
                v.first.push(w[0]);
            }
        }
        v.first.push(v.t.len() as u32);
        let mut rest = v.t.as_mut_slice();
        let mut pieces = Vec::with_capacity(v.strands.len());
        for w in v.first.windows(2) {
            let (piece, tail) = rest.split_at_mut((w[1] - w[0]) as usize);
            pieces.push(piece);
            rest = tail;
        }
        pieces
            .into_par_iter()
            .with_min_len(256)
            .for_each(|p| p.sort_unstable_by(f32::total_cmp));
        v
    }

    pub fn hits(&self, i: usize) -> &[f32] {
        &self.t[self.first[i] as usize..self.first[i + 1] as usize]
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StrandCache {
    pub strand: u32,
    pub pixel_length: f32,
    /// None: this lobe is shaded at every hit (short strand or density 0).
    pub lobes: [Option<LobeNodes>; 2],
}

/// Nodes and sums of one lobe over every visible strand.
#[derive(Clone, Debug, Default)]
pub struct LobeCache {
    pub nodes: Vec<Node>,
    /// Lattice slot of each node within its strand's set.
    pub slots: Vec<u32>,
    pub sums: Vec<LobeSum>,
}

/// The layout of one frame.
#[derive(Clone, Debug, Default)]
pub struct CacheLayout {
    pub settings: Option<CacheSettings>,
    pub strands: Vec<StrandCache>,
    /// Strand id → index into `strands`, u32::MAX when not visible.
    index: Vec<u32>,
    pub lobes: [LobeCache; 2],
}

/// What the plan reports about the cache.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct CacheSummary {
    pub visible_strands: usize,
    /// Strands with at least one cached lobe.
    pub cached_strands: usize,
    pub uncached_strands: usize,
    pub diffuse_nodes: usize,
    pub specular_nodes: usize,
    pub memory_bytes: usize,
    /// Highest lattice level used (≤ MAX_LEVEL).
    pub max_level: u32,
}

/// Projected length of a strand's polyline on screen, in pixels. Segments with an
/// end behind the camera add nothing (they are not what the image shows).
pub fn pixel_length(fur: &Fur, strand: usize, rays: &CameraRays) -> f32 {
    let range = fur.point_range(strand);
    let mut prev = None;
    let mut length = 0.0f32;
    for p in &fur.points[range] {
        let q = rays.project(*p);
        if let (Some((x0, y0)), Some((x1, y1))) = (prev, q) {
            let d = ((x1 - x0) as f64).hypot((y1 - y0) as f64) as f32;
            if d.is_finite() {
                length += d;
            }
        }
        prev = q;
    }
    length
}

/// Position, radius and unit tangent of a strand at normalised arc length t.
fn point_at(fur: &Fur, strand: usize, t: f32) -> (Vec3, f32, Vec3) {
    let range = fur.point_range(strand);
    let (a, b) = (range.start, range.end);
    if b - a < 2 {
        return (fur.points[a], fur.radii[a], Vec3::Y);
    }
    let arc = &fur.arc_t[a..b];
    // Last point with arc ≤ t, as the start of its segment.
    let j = arc.partition_point(|&x| x <= t).clamp(1, arc.len() - 1) - 1;
    let (i0, i1) = (a + j, a + j + 1);
    let span = arc[j + 1] - arc[j];
    let s = if span > 0.0 {
        ((t - arc[j]) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let p = fur.points[i0].lerp(fur.points[i1], s);
    let r = fur.radii[i0] + s * (fur.radii[i1] - fur.radii[i0]);
    let tangent = (fur.points[i1] - fur.points[i0])
        .try_normalize()
        .unwrap_or(Vec3::Y);
    (p, r, tangent)
}

fn node(fur: &Fur, strand: usize, set: &NodeSet, slot: u32, camera: Vec3) -> Node {
    let t = set.node_t(slot);
    let (axis, radius, tangent) = point_at(fur, strand, t);
    let to_camera = (camera - axis).try_normalize().unwrap_or(Vec3::Z);
    let normal = (to_camera - tangent * to_camera.dot(tangent))
        .try_normalize()
        .unwrap_or_else(|| tangent.any_orthonormal_vector());
    let position = axis + normal * radius;
    Node {
        strand: strand as u32,
        key: set.node_key(slot),
        t,
        position,
        normal,
        tangent,
        eye: (camera - position).try_normalize().unwrap_or(to_camera),
        radius,
    }
}

/// Visible strands per work item of `CacheLayout::build`: fixed, so the split never
/// depends on the thread count.
const LAYOUT_CHUNK: usize = 256;

/// One chunk's strands with the lattice slots of their nodes, first indices
/// local to the chunk.
#[derive(Default)]
struct LayoutChunk {
    strands: Vec<StrandCache>,
    slots: [Vec<u32>; 2],
}

/// What a node slot holds before it is made (every one is overwritten).
const UNMADE: Node = Node {
    strand: 0,
    key: 0,
    t: 0.0,
    position: Vec3::ZERO,
    normal: Vec3::ZERO,
    tangent: Vec3::ZERO,
    eye: Vec3::ZERO,
    radius: 0.0,
};

impl CacheLayout {
    /// Lays out nodes for the `visible` strands. No settings or `enabled = false`
    /// gives an empty cache that shades every hit directly.
    ///
    /// Two steps, so the frame's largest arrays (the nodes) are written once, in
    /// place: the chunks find their strands' slots, then every node is made
    /// straight into its final index. (Growing per-chunk node lists and joining
    /// them touched the nodes' memory three times over, and a fresh page is dear.)
    pub fn build(
        fur: &Fur,
        rays: &CameraRays,
        visible: &Visible,
        settings: Option<CacheSettings>,
    ) -> Self {
        let mut layout = CacheLayout {
            settings,
            index: vec![u32::MAX; fur.strand_count()],
            ..Default::default()
        };
        let Some(settings) = settings.filter(|s| s.enabled) else {
            return layout;
        };
        // Strands lay out independently, in parallel by fixed chunks; the chunks are
        // then joined in strand order, so the layout never depends on the threads.
        let chunks: Vec<LayoutChunk> = visible
            .strands
            .par_chunks(LAYOUT_CHUNK)
            .enumerate()
            .map(|(c, strands)| {
                let mut chunk = LayoutChunk::default();
                let mut needed = Vec::new();
                for (k, &s) in strands.iter().enumerate() {
                    let i = c * LAYOUT_CHUNK + k;
                    let pixel_length = pixel_length(fur, s as usize, rays);
                    let mut entry = StrandCache {
                        strand: s,
                        pixel_length,
                        lobes: [None; 2],
                    };
                    for lobe in CacheLobe::BOTH {
                        let Some(set) = settings.node_set(lobe, pixel_length) else {
                            continue;
                        };
                        needed.clear();
                        for &t in visible.hits(i) {
                            needed
                                .extend(set.weights(t).iter().filter(|w| w.1 != 0.0).map(|w| w.0));
                        }
                        needed.sort_unstable();
                        needed.dedup();
                        let slots = &mut chunk.slots[lobe.index()];
                        // First within the chunk; offset by the chunks before it below.
                        entry.lobes[lobe.index()] = Some(LobeNodes {
                            first: slots.len() as u32,
                            count: needed.len() as u32,
                            set,
                        });
                        slots.extend_from_slice(&needed);
                    }
                    chunk.strands.push(entry);
                }
                chunk
            })
            .collect();
        for lobe in CacheLobe::BOTH {
            let l = lobe.index();
            let total = chunks.iter().map(|c| c.slots[l].len()).sum();
            let mut nodes = vec![UNMADE; total];
            let mut parts = Vec::with_capacity(chunks.len());
            let mut rest = nodes.as_mut_slice();
            for chunk in &chunks {
                let (part, tail) = rest.split_at_mut(chunk.slots[l].len());
                parts.push((chunk, part));
                rest = tail;
            }
            parts.into_par_iter().for_each(|(chunk, part)| {
                for entry in &chunk.strands {
                    let Some(ln) = entry.lobes[l] else {
                        continue;
                    };
                    let range = ln.first as usize..(ln.first + ln.count) as usize;
                    for (out, &slot) in part[range.clone()].iter_mut().zip(&chunk.slots[l][range]) {
                        *out = node(fur, entry.strand as usize, &ln.set, slot, rays.origin);
                    }
                }
            });
            let cache = &mut layout.lobes[l];
            cache.nodes = nodes;
            cache.slots.reserve_exact(total);
        }
        layout.strands.reserve(visible.strands.len());
        for chunk in chunks {
            let base = [0, 1].map(|l| layout.lobes[l].slots.len() as u32);
            for mut entry in chunk.strands {
                for (l, lobe) in entry.lobes.iter_mut().enumerate() {
                    if let Some(nodes) = lobe {
                        nodes.first += base[l];
                    }
                }
                layout.index[entry.strand as usize] = layout.strands.len() as u32;
                layout.strands.push(entry);
            }
            for (cache, part) in layout.lobes.iter_mut().zip(chunk.slots) {
                cache.slots.extend(part);
            }
        }
        for cache in &mut layout.lobes {
            cache.sums = vec![LobeSum::default(); cache.nodes.len()];
        }
        layout
    }

    pub fn strand(&self, strand: u32) -> Option<&StrandCache> {
        let i = *self.index.get(strand as usize)?;
        self.strands.get(i as usize)
    }

    /// Whether hits on `strand` read `lobe` from the cache.
    pub fn is_cached(&self, strand: u32, lobe: CacheLobe) -> bool {
        self.strand(strand)
            .is_some_and(|s| s.lobes[lobe.index()].is_some())
    }

    pub fn lobe(&self, lobe: CacheLobe) -> &LobeCache {
        &self.lobes[lobe.index()]
    }

    pub fn lobe_mut(&mut self, lobe: CacheLobe) -> &mut LobeCache {
        &mut self.lobes[lobe.index()]
    }

    /// The cached radiance of `lobe` at t on `strand`: None when the strand's lobe is
    /// not cached, t is outside what was laid out, or none of the nodes it reads has
    /// a sample yet. Nodes still empty (just laid out) are left out and the rest
    /// renormalised.
    pub fn read(&self, strand: u32, lobe: CacheLobe, t: f32) -> Option<Vec3> {
        self.read_taps(lobe, &self.taps(strand, lobe, t))
    }

    /// Where a hit at t on `strand` reads `lobe` (resolved once per layout, so the
    /// per-pass resolve only gathers sums). `Taps::NONE` when not cached or when t
    /// reads a node that was not laid out.
    pub fn taps(&self, strand: u32, lobe: CacheLobe, t: f32) -> Taps {
        let Some(nodes) = self.strand(strand).and_then(|s| s.lobes[lobe.index()]) else {
            return Taps::NONE;
        };
        let slots = &self.lobes[lobe.index()].slots;
        let mut taps = Taps::NONE;
        for (k, (slot, w)) in nodes.set.weights(t).into_iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            match nodes.index(slot, slots) {
                Some(i) => {
                    taps.index[k] = i as u32;
                    taps.weight[k] = w;
                }
                None => return Taps::NONE,
            }
        }
        taps
    }

    /// The cached radiance at `taps`: nodes with no sample yet are left out and the
    /// rest renormalised; None when nothing is there to read.
    #[inline]
    pub fn read_taps(&self, lobe: CacheLobe, taps: &Taps) -> Option<Vec3> {
        let sums = &self.lobes[lobe.index()].sums;
        let mut total = Vec3::ZERO;
        let mut weight = 0.0;
        for k in 0..4 {
            let w = taps.weight[k];
            if w == 0.0 {
                continue;
            }
            let s = sums.get(taps.index[k] as usize)?;
            if s.passes > 0 {
                total += w * s.mean();
                weight += w;
            }
        }
        (weight > 0.0).then(|| total / weight)
    }

    /// Moves the sums of every node that `old` also stores (same strand, same key)
    /// into this layout: a density change regathers only the nodes it adds.
    pub fn carry_sums_from(&mut self, old: &CacheLayout) -> usize {
        let mut carried = 0;
        for entry in &self.strands {
            let Some(prev) = old.strand(entry.strand) else {
                continue;
            };
            for lobe in CacheLobe::BOTH {
                let i = lobe.index();
                let (Some(new), Some(was)) = (entry.lobes[i], prev.lobes[i]) else {
                    continue;
                };
                for to in new.first as usize..(new.first + new.count) as usize {
                    let slot = self.lobes[i].slots[to];
                    let from = was
                        .set
                        .slot_of_key(new.set.node_key(slot))
                        .and_then(|old_slot| was.index(old_slot, &old.lobes[i].slots));
                    if let Some(from) = from {
                        self.lobes[i].sums[to] = old.lobes[i].sums[from];
                        carried += 1;
                    }
                }
            }
        }
        carried
    }

    /// The stored nodes of `lobe` in runs of neighbours along one strand, in
    /// storage order: each node lies in exactly one run, no run spans two
    /// strands, and a run holds the stored nodes of one block of `size` lattice
    /// slots (slot / size). Blocks are fixed on the lattice, so a node shares its
    /// rays with the same neighbours from frame to frame (and so draws the same
    /// points) whatever else the camera makes visible.
    pub fn node_runs(&self, lobe: CacheLobe, size: usize) -> Vec<std::ops::Range<usize>> {
        let size = size.max(1) as u32;
        let slots = &self.lobes[lobe.index()].slots;
        let mut runs = Vec::new();
        for nodes in self.strands.iter().filter_map(|s| s.lobes[lobe.index()]) {
            let (first, end) = (nodes.first as usize, (nodes.first + nodes.count) as usize);
            let mut at = first;
            while at < end {
                let block = slots[at] / size;
                let len = slots[at..end]
                    .iter()
                    .take_while(|&&slot| slot / size == block)
                    .count();
                runs.push(at..at + len);
                at += len;
            }
        }
        runs
    }

    /// Which nodes of `lobe` a coarse preview gathers: along each strand's stored
    /// nodes, every `stride`-th and the last, so every strand keeps at least one and
    /// the gaps between them are at most `stride` − 1 nodes wide.
    pub fn coarse_nodes(&self, lobe: CacheLobe, stride: usize) -> Vec<bool> {
        let stride = stride.max(1);
        let mut keep = vec![false; self.lobes[lobe.index()].nodes.len()];
        for nodes in self.strands.iter().filter_map(|e| e.lobes[lobe.index()]) {
            let (first, count) = (nodes.first as usize, nodes.count as usize);
            for k in (0..count).step_by(stride) {
                keep[first + k] = true;
            }
            if count > 0 {
                keep[first + count - 1] = true;
            }
        }
        keep
    }

    /// After a coarse preview: every node of `lobe` the preview left out (`gathered`
    /// false) that holds no sample takes the linear interpolation, by lattice slot,
    /// of the nearest gathered nodes on either side along its strand. Marked as one
    /// pass so reads use it; only ever applied to scratch sums.
    pub fn fill_from_coarse(&mut self, lobe: CacheLobe, gathered: &[bool]) {
        let cache = &self.lobes[lobe.index()];
        // A fill reads only gathered nodes, which it never writes: strands are
        // filled in parallel into a list of writes, applied after.
        let fills = self
            .strands
            .par_iter()
            .filter_map(|e| e.lobes[lobe.index()])
            .fold(Vec::new, |mut fills: Vec<(usize, Vec3)>, nodes| {
                let (first, end) = (nodes.first as usize, (nodes.first + nodes.count) as usize);
                let mut left: Option<usize> = None;
                // The next gathered node, found once per gap (a search per node would
                // cost the square of the preview's stride).
                let mut right: Option<usize> = None;
                for i in first..end {
                    if gathered[i] {
                        left = Some(i);
                        continue;
                    }
                    if cache.sums[i].passes > 0 {
                        continue;
                    }
                    if right.is_none_or(|r| r < i) {
                        right = (i + 1..end).find(|&j| gathered[j]);
                    }
                    let value = |j: usize| (cache.sums[j].passes > 0).then(|| cache.sums[j].mean());
                    let slot = |j: usize| cache.slots[j] as f32;
                    let radiance = match (left.and_then(value), right.and_then(value)) {
                        (Some(a), Some(b)) => {
                            let (l, r) = (left.unwrap_or(i), right.unwrap_or(i));
                            let f = (slot(i) - slot(l)) / (slot(r) - slot(l)).max(1.0);
                            a + (b - a) * f.clamp(0.0, 1.0)
                        }
                        (Some(a), None) | (None, Some(a)) => a,
                        (None, None) => continue,
                    };
                    fills.push((i, radiance));
                }
                fills
            })
            .collect::<Vec<_>>();
        let cache = &mut self.lobes[lobe.index()];
        for (i, radiance) in fills.into_iter().flatten() {
            cache.sums[i] = LobeSum {
                weight: 1.0,
                radiance,
                passes: 1,
            };
        }
    }

    /// Forgets every sum of `lobe` (a look change that invalidates it).
    pub fn reset(&mut self, lobe: CacheLobe) {
        for s in &mut self.lobes[lobe.index()].sums {
            *s = LobeSum::default();
        }
    }

    pub fn summary(&self) -> CacheSummary {
        let cached = self
            .strands
            .iter()
            .filter(|s| s.lobes.iter().any(Option::is_some))
            .count();
        let max_level = self
            .strands
            .iter()
            .flat_map(|s| s.lobes.iter().flatten())
            .map(|l| match l.set {
                NodeSet::Lattice { n2, .. } => n2,
                NodeSet::Uniform { n } => (n + 1).ilog2(),
            })
            .max()
            .unwrap_or(0);
        let memory_bytes = self.strands.len() * std::mem::size_of::<StrandCache>()
            + self.index.len() * 4
            + self
                .lobes
                .iter()
                .map(|l| {
                    l.nodes.len()
                        * (std::mem::size_of::<Node>() + std::mem::size_of::<LobeSum>() + 4)
                })
                .sum::<usize>();
        CacheSummary {
            visible_strands: self.strands.len(),
            cached_strands: cached,
            uncached_strands: self.strands.len() - cached,
            diffuse_nodes: self.lobes[0].nodes.len(),
            specular_nodes: self.lobes[1].nodes.len(),
            memory_bytes,
            max_level,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::camera::Camera;

    #[test]
    fn visible_strands_are_those_of_one_sort_by_strand_then_t() {
        let mut rng = crate::rng::Rng::new(4);
        // Sparse ids with gaps, repeated t, a NaN and signed zeros.
        let mut hits: Vec<(u32, f32)> = (0..5000)
            .map(|_| (rng.below(900) * 3, (rng.below(50) as f32) / 7.0))
            .collect();
        hits.extend([(5, f32::NAN), (5, -0.0), (5, 0.0), (2700, 1.0)]);
        let v = Visible::from_hits(hits.clone());
        hits.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut strands: Vec<u32> = hits.iter().map(|h| h.0).collect();
        strands.dedup();
        assert_eq!(v.strands, strands);
        let mut flat = Vec::new();
        for (i, &strand) in v.strands.iter().enumerate() {
            flat.extend(v.hits(i).iter().map(|t| (strand, t.to_bits())));
        }
        let expected: Vec<(u32, u32)> = hits.iter().map(|h| (h.0, h.1.to_bits())).collect();
        assert_eq!(flat, expected);
        let empty = Visible::from_hits(Vec::new());
        assert!(empty.strands.is_empty() && empty.first == vec![0]);
    }

    /// Hits all along strand 0.
    fn whole() -> Visible {
        Visible::from_hits((0..=16384).map(|i| (0, i as f32 / 16384.0)).collect())
    }

    /// One straight strand across the view, 0 → 1 along x at distance 4.
    fn scene(length: f32) -> (Fur, CameraRays) {
        let points: Vec<Vec3> = (0..=8)
            .map(|i| Vec3::new(-0.5 * length + length * i as f32 / 8.0, 0.0, 0.0))
            .collect();
        let radii = vec![0.001; points.len()];
        let fur = Fur::from_polylines(vec![(points, radii, Vec3::Y, Vec3::ONE)]);
        let camera = Camera {
            position: Vec3::new(0.0, 0.0, 4.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 30.0,
            width: 400,
            height: 300,
        };
        (fur, camera.rays())
    }

    #[test]
    fn pixel_length_matches_the_projection() {
        let (fur, rays) = scene(1.0);
        // A unit length at distance 4 spans focal_px / 4 pixels.
        let expected = rays.focal_px / 4.0;
        let got = pixel_length(&fur, 0, &rays);
        assert!(
            (got - expected).abs() < 1e-3 * expected,
            "{got} vs {expected}"
        );
    }

    #[test]
    fn nodes_lie_on_the_strand_facing_the_camera() {
        let (fur, rays) = scene(1.0);
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(CacheSettings::default()));
        let nodes = &layout.lobe(CacheLobe::Specular).nodes;
        assert!(!nodes.is_empty());
        for n in nodes {
            assert!((n.position.x - (n.t - 0.5)).abs() < 1e-5);
            assert!((n.position.z - 0.001).abs() < 1e-6, "on the camera side");
            let to_camera = (rays.origin - n.position).normalize();
            assert!(n.eye.dot(to_camera) > 1.0 - 1e-6);
        }
    }

    #[test]
    fn sample_counts_follow_density_times_pixel_length() {
        let (fur, rays) = scene(1.0);
        let px = pixel_length(&fur, 0, &rays) as f64;
        let settings = CacheSettings {
            diffuse_density: 0.25,
            specular_density: 2.0,
            ..Default::default()
        };
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(settings));
        let entry = layout.strand(0).copied().expect("visible strand");
        for (lobe, d) in [(0, 0.25), (1, 2.0)] {
            let set = entry.lobes[lobe].expect("cached").set;
            assert_eq!(set, NodeSet::lattice(d * px));
            assert_eq!(
                layout.lobes[lobe].nodes.len() as u32,
                set.node_count(),
                "only level n2 is stored"
            );
        }
        // Hits only near the tip: only the nodes they read are stored.
        let tip = Visible::from_hits((0..=100).map(|i| (0, 0.8 + 0.0015 * i as f32)).collect());
        let part = CacheLayout::build(&fur, &rays, &tip, Some(settings));
        let whole = CacheLayout::build(&fur, &rays, &whole(), Some(settings));
        for lobe in CacheLobe::BOTH {
            let nodes = &part.lobe(lobe).nodes;
            assert!(
                nodes.len() < whole.lobe(lobe).nodes.len() / 2,
                "{}",
                nodes.len()
            );
            for k in 0..=30 {
                let t = 0.8 + 0.15 * k as f32 / 30.0;
                let w = part.strand(0).unwrap().lobes[lobe as usize].unwrap();
                for (slot, weight) in w.set.weights(t) {
                    let slots = &part.lobe(lobe).slots;
                    assert!(
                        weight == 0.0 || w.index(slot, slots).is_some(),
                        "t {t} reads slot {slot}"
                    );
                }
            }
        }
    }

    #[test]
    fn short_strands_and_zero_densities_are_not_cached() {
        let (fur, rays) = scene(1.0);
        let px = pixel_length(&fur, 0, &rays);
        let short = CacheSettings {
            min_pixel_length: px + 1.0,
            ..Default::default()
        };
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(short));
        assert!(!layout.is_cached(0, CacheLobe::Diffuse));
        assert!(!layout.is_cached(0, CacheLobe::Specular));
        assert_eq!(layout.summary().uncached_strands, 1);
        assert_eq!(
            layout.summary().diffuse_nodes + layout.summary().specular_nodes,
            0
        );

        let no_specular = CacheSettings {
            specular_density: 0.0,
            ..Default::default()
        };
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(no_specular));
        assert!(layout.is_cached(0, CacheLobe::Diffuse));
        assert!(!layout.is_cached(0, CacheLobe::Specular));

        let off = CacheSettings {
            enabled: false,
            ..Default::default()
        };
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(off));
        assert!(layout.strands.is_empty());
        // Invisible strands get no storage at all.
        let layout = CacheLayout::build(
            &fur,
            &rays,
            &Visible::default(),
            Some(CacheSettings::default()),
        );
        assert_eq!(layout.summary().visible_strands, 0);
    }

    #[test]
    fn huge_density_is_capped_at_the_top_level() {
        let (fur, rays) = scene(1.0);
        let settings = CacheSettings {
            diffuse_density: f32::MAX,
            ..Default::default()
        };
        let layout = CacheLayout::build(&fur, &rays, &whole(), Some(settings));
        let s = layout.summary();
        assert_eq!(s.max_level, MAX_LEVEL);
        assert_eq!(s.diffuse_nodes, (1 << MAX_LEVEL) - 1);
    }

    #[test]
    fn a_density_change_carries_the_sums_of_shared_nodes() {
        let (fur, rays) = scene(1.0);
        let a = CacheSettings {
            diffuse_density: 0.1,
            ..Default::default()
        };
        let mut old = CacheLayout::build(&fur, &rays, &whole(), Some(a));
        for (i, s) in old.lobes[0].sums.iter_mut().enumerate() {
            s.add(1.0, Vec3::splat(i as f32 + 1.0));
            s.passes = 1;
        }
        let b = CacheSettings {
            diffuse_density: 0.4,
            ..a
        };
        let mut new = CacheLayout::build(&fur, &rays, &whole(), Some(b));
        let carried = new.carry_sums_from(&old);
        assert_eq!(carried, old.lobes[0].nodes.len() + old.lobes[1].nodes.len());
        for (n, s) in new.lobes[0].nodes.iter().zip(&new.lobes[0].sums) {
            match old.lobes[0].nodes.iter().position(|o| o.key == n.key) {
                Some(i) => assert_eq!(*s, old.lobes[0].sums[i]),
                None => assert_eq!(s.passes, 0),
            }
        }
    }

    #[test]
    fn reads_skip_empty_nodes_and_interpolate_filled_ones() {
        let (fur, rays) = scene(1.0);
        let mut layout = CacheLayout::build(&fur, &rays, &whole(), Some(CacheSettings::default()));
        assert_eq!(layout.read(0, CacheLobe::Diffuse, 0.5), None);
        let lobe = &mut layout.lobes[0];
        for (n, s) in lobe.nodes.iter().zip(lobe.sums.iter_mut()) {
            s.add(2.0, Vec3::splat(1.0 + n.t));
            s.passes = 1;
        }
        let lobe = &layout.lobes[0];
        let first = lobe.nodes[0].t;
        let last = lobe.nodes[lobe.nodes.len() - 1].t;
        for t in [0.3, 0.5, 0.7] {
            let got = layout.read(0, CacheLobe::Diffuse, t).expect("filled");
            assert!((got.x - (1.0 + t)).abs() < 1e-5, "t {t}: {got}");
        }
        // Past the end nodes the read holds within the node values.
        for t in [0.0, 1.0] {
            let got = layout.read(0, CacheLobe::Diffuse, t).expect("filled");
            assert!(got.x >= 1.0 + first - 1e-6 && got.x <= 1.0 + last + 1e-6);
        }
        assert_eq!(
            layout.read(1, CacheLobe::Diffuse, 0.5),
            None,
            "no such strand"
        );
    }

    #[test]
    fn a_coarse_preview_keeps_every_strands_ends_and_fills_the_gaps_linearly() {
        let (fur, rays) = scene(1.0);
        let mut layout = CacheLayout::build(&fur, &rays, &whole(), Some(CacheSettings::default()));
        let count = layout.lobes[0].nodes.len();
        assert!(count > 8, "enough nodes to stride over: {count}");
        for stride in [1, 2, 3, 6, count + 5] {
            let keep = layout.coarse_nodes(CacheLobe::Diffuse, stride);
            let kept: Vec<usize> = (0..count).filter(|&i| keep[i]).collect();
            assert_eq!(kept[0], 0);
            assert_eq!(*kept.last().unwrap(), count - 1, "the last node is kept");
            assert!(kept.windows(2).all(|w| w[1] - w[0] <= stride.max(1)));
            // Kept nodes hold a linear function of the slot; the rest are empty.
            let lobe = &mut layout.lobes[0];
            for ((s, &k), &slot) in lobe.sums.iter_mut().zip(&keep).zip(&lobe.slots) {
                *s = LobeSum::default();
                if k {
                    s.add(4.0, Vec3::splat(2.0 + 0.5 * slot as f32));
                    s.passes = 1;
                }
            }
            layout.fill_from_coarse(CacheLobe::Diffuse, &keep);
            let lobe = &layout.lobes[0];
            for i in 0..count {
                let want = 2.0 + 0.5 * lobe.slots[i] as f32;
                let got = lobe.sums[i].mean().x;
                assert!(
                    (got - want).abs() < 1e-4,
                    "stride {stride} node {i}: {got} vs {want}"
                );
                assert_eq!(lobe.sums[i].passes, 1);
            }
        }
    }

    /// Runs cover every stored node once, in order, and hold one lattice block
    /// each: a node keeps its run whether the strand is seen whole or only near
    /// its tip.
    #[test]
    fn node_runs_are_fixed_blocks_of_lattice_slots() {
        let (fur, rays) = scene(1.0);
        let whole = CacheLayout::build(&fur, &rays, &whole(), Some(CacheSettings::default()));
        let tip = Visible::from_hits((0..=100).map(|i| (0, 0.83 + 0.0015 * i as f32)).collect());
        let part = CacheLayout::build(&fur, &rays, &tip, Some(CacheSettings::default()));
        let blocks = |layout: &CacheLayout, size: usize| -> Vec<Vec<u32>> {
            let slots = &layout.lobes[0].slots;
            let runs = layout.node_runs(CacheLobe::Diffuse, size);
            let flat: Vec<usize> = runs.iter().flat_map(|r| r.clone()).collect();
            assert_eq!(flat, (0..slots.len()).collect::<Vec<_>>(), "size {size}");
            runs.iter().map(|r| slots[r.clone()].to_vec()).collect()
        };
        for size in [1, 3, 4, 8] {
            let all = blocks(&whole, size);
            assert!(all.len() > 2, "size {size}: {} runs", all.len());
            for run in &all {
                assert!(run.len() <= size && !run.is_empty());
                assert!(run.iter().all(|&s| s / size as u32 == run[0] / size as u32));
            }
            // The tip's runs are the whole strand's, cut to the stored slots.
            let stored = &part.lobes[0].slots;
            assert!(stored.len() < whole.lobes[0].slots.len());
            let cut: Vec<Vec<u32>> = all
                .iter()
                .map(|run| run.iter().copied().filter(|s| stored.contains(s)).collect())
                .filter(|run: &Vec<u32>| !run.is_empty())
                .collect();
            assert_eq!(blocks(&part, size), cut, "size {size}");
        }
    }

    #[test]
    fn a_coarse_fill_leaves_nodes_that_hold_samples_alone() {
        let (fur, rays) = scene(1.0);
        let mut layout = CacheLayout::build(&fur, &rays, &whole(), Some(CacheSettings::default()));
        let keep = layout.coarse_nodes(CacheLobe::Diffuse, 4);
        let lobe = &mut layout.lobes[0];
        for s in lobe.sums.iter_mut() {
            s.add(1.0, Vec3::splat(7.0));
            s.passes = 3;
        }
        let before = lobe.sums.clone();
        layout.fill_from_coarse(CacheLobe::Diffuse, &keep);
        assert_eq!(layout.lobes[0].sums, before);
    }
}
