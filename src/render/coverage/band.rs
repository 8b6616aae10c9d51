//! One band of rows: its segments sorted nearest first, drawn into candidate
//! pixels with their exact areas and masks (dropping what the fur in front already
//! hides whole), and each pixel's candidates resolved front to back into pending
//! fragments. A band reads nothing another band writes, so bands run in parallel
//! and give the same result on any thread count.

use glam::Vec2;

use super::footprint;
use super::piece::{bounds_of, piece_from, ScreenPoint};
use super::{CoverageStats, Overlap, Pending, BAND_ROWS, MAX_FRAGMENTS, OPAQUE};
use crate::scene::camera::CameraRays;

/// A segment as a band receives it: first point, strand, and its nearest depth.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct BandSegment {
    pub(super) point: u32,
    pub(super) strand: u32,
    pub(super) nearest: f32,
    /// The first and last columns its bounds reach.
    pub(super) columns: (u16, u16),
}

/// A pixel one segment's footprint covers, before compositing: its exact area
/// is computed while the footprint's edges are at hand, so compositing reads
/// only this.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// The footprint's mask in the pixel (all set where it covers the pixel whole;
    /// none under alpha compositing).
    mask: u64,
    /// The pixel's column.
    x: u32,
    /// The order in which a pixel composites its candidates: the bits of the
    /// view depth (along the camera's axis) of the segment's axis where it is
    /// nearest the pixel centre, which along one pixel's ray orders as distance
    /// does and needs no square root, then the index into the band's segments
    /// (`BandInput::segments`) for ties. One key, so a pixel's sort compares
    /// one word.
    order: u64,
    /// Fraction along the segment (in 3D) nearest the pixel centre.
    s: f32,
    /// Area of the pixel the footprint covers.
    coverage: f32,
}

/// What a pixel's candidates so far hide. Once the union of their masks is
/// full, a segment wholly farther than all of them is hidden there (compositing
/// would stop before it), so it is not a candidate; segments arrive nearest
/// first, so most hidden ones are caught. Together, since a visit reads them
/// together.
#[derive(Clone, Copy)]
struct Taken {
    /// The union of their masks.
    mask: u64,
    /// The farthest of their depths.
    farthest: f32,
    /// The depth beyond which the pixel is hidden: its skin's, and once the
    /// mask is full the nearer of that and `farthest`.
    hide: f32,
}

/// Columns per tile of the farthest-skin grid (a tile is a band's rows high).
pub(super) const TILE: usize = 8;

/// Whether a segment whose nearest depth is `nearest` is hidden over columns
/// `xa..=xb` of one band, given per tile of that band's rows the depth beyond
/// which all of it is hidden (`beyond`: the farthest skin while binning, the
/// band's `tile_hide` while rasterising).
pub(super) fn hidden_over_tiles(beyond: &[f32], xa: usize, xb: usize, nearest: f32) -> bool {
    beyond[xa / TILE..=xb / TILE].iter().all(|&f| f < nearest)
}

/// A distance's bits, which order as distances do: every distance not above 0
/// (the eye within a strand's radius, −0, NaN) reads +0, since `f32::max` may keep
/// a −0 whose bits would sort it last.
pub(super) fn distance_bits(d: f32) -> u32 {
    if d > 0.0 {
        d.to_bits()
    } else {
        0
    }
}

/// A band's segments sorted nearest first, stably: they arrive by point, so this
/// is the total order (nearest to 1/4096 of itself, point). The order only
/// decides how soon the fur in front hides a pixel (culling is exact in any
/// order) and which of two candidates at one depth composites first, so the
/// nearest depth's last 12 bits are not worth a pass. By keys of distance bits
/// (`distance_bits`) and place, a digit at a time from the lowest (a radix
/// sort: each pass keeps the order of the last among equal digits), skipping
/// the digits all keys share — the exponent's, mostly: usually one pass of 12
/// bits a band. Sorting per band, not the frame's segments once before binning,
/// keeps the sort parallel and in cache.
pub(super) fn sorted_by_nearest(segments: &[BandSegment]) -> Vec<BandSegment> {
    const DROPPED_BITS: u32 = 12;
    // Digits (shift, bits) from the lowest, above the segment's place (the low
    // 32 bits): together they must cover every distance bit kept, in order.
    const PASSES: [(u32, u32); 2] = [(32, 12), (44, 8)];
    const _: () = assert!(
        PASSES[0].0 == 32
            && PASSES[1].0 == PASSES[0].0 + PASSES[0].1
            && PASSES[0].1 + PASSES[1].1 == 32 - DROPPED_BITS
            && PASSES[0].1 <= 12
            && PASSES[1].1 <= 12
    );
    let n = segments.len();
    let mut keys: Vec<u64> = segments
        .iter()
        .enumerate()
        .map(|(n, s)| ((distance_bits(s.nearest) >> DROPPED_BITS) as u64) << 32 | n as u64)
        .collect();
    let mut spare = vec![0u64; n];
    // Room for the widest digit's counts (12 bits, asserted above).
    let mut starts = vec![0usize; 1 << 12];
    for (shift, bits) in PASSES {
        let digit = |key: u64| ((key >> shift) & ((1 << bits) - 1)) as usize;
        let starts = &mut starts[..1 << bits];
        starts.fill(0);
        for &key in &keys {
            starts[digit(key)] += 1;
        }
        if starts.contains(&n) {
            continue;
        }
        let mut next = 0;
        for slot in starts.iter_mut() {
            (*slot, next) = (next, next + *slot);
        }
        for &key in &keys {
            let slot = &mut starts[digit(key)];
            spare[*slot] = key;
            *slot += 1;
        }
        std::mem::swap(&mut keys, &mut spare);
    }
    keys.iter()
        .map(|&key| segments[(key & u32::MAX as u64) as usize])
        .collect()
}

/// How a band composites: the overlap rule, and whether hidden segments are culled.
#[derive(Clone, Copy)]
pub(super) struct How {
    pub(super) overlap: Overlap,
    pub(super) cull_hidden: bool,
}

/// What one band rasterises: its segments (nearest first), the projected points,
/// and the skin's distance per pixel and farthest per tile of its rows.
pub(super) struct BandInput<'a> {
    pub(super) band: u32,
    pub(super) segments: &'a [BandSegment],
    pub(super) screen: &'a [ScreenPoint],
    pub(super) skin_t: &'a [f32],
    pub(super) skin_far: &'a [f32],
}

pub(super) fn rasterise_band(
    rays: &CameraRays,
    input: BandInput<'_>,
    how: How,
) -> (Vec<u32>, Vec<Pending>, CoverageStats) {
    let How {
        overlap,
        cull_hidden,
    } = how;
    let BandInput {
        band,
        segments,
        screen,
        skin_t,
        skin_far,
    } = input;
    let w = rays.width;
    let y0 = band * BAND_ROWS;
    let y1 = (y0 + BAND_ROWS).min(rays.height);
    let pixels = ((y1 - y0) * w) as usize;
    let mut stats = CoverageStats::default();

    // Per pixel, what its candidates so far hide (`Taken`), one load a visit.
    let mut state: Vec<Taken> = skin_t
        .iter()
        .map(|&hide| Taken {
            mask: 0,
            farthest: 0.0,
            hide,
        })
        .collect();
    // Per tile of the band (`TILE` columns of its rows), the depth beyond which
    // all of it is hidden: its farthest skin, until every pixel's mask is full,
    // then the farthest of the skin or fur bound of each pixel. A segment beyond
    // that over every tile its bounds reach is dropped before its points are read.
    let mut tile_hide = skin_far.to_vec();
    let rows = (y1 - y0) as usize;
    let mut tile_open: Vec<usize> = (0..tile_hide.len())
        .map(|t| rows * (TILE.min(w as usize - t * TILE)))
        .collect();

    // Candidates: every pixel a footprint covers and is not hidden in, with its
    // depth, mask and exact area, kept by row, so that a row's are sorted and
    // resolved in cache (a whole band's overflow a core's L2).
    let mut by_row: Vec<Vec<Candidate>> = (0..rows)
        .map(|_| Vec::with_capacity(4 * segments.len() / rows))
        .collect();
    // Whether a segment is beyond every tile its columns reach (`tile_hide` only
    // ever comes nearer, so a segment found hidden stays hidden).
    let tiles_hide = |tile_hide: &[f32], seg: &BandSegment| {
        let (xa, xb) = seg.columns;
        hidden_over_tiles(tile_hide, xa as usize, xb as usize, seg.nearest)
    };
    // A band meets its segments in no order of theirs, so each one's points are
    // a cache miss: they are touched for a run of segments at a time, in a loop
    // of loads alone that keeps many misses in flight, before the run is drawn
    // and reads them again from cache (cheaper than copying the points out).
    const RUN: usize = 32;
    for (run, run_segments) in segments.chunks(RUN).enumerate() {
        for seg in run_segments {
            if !tiles_hide(&tile_hide, seg) {
                let i = seg.point as usize;
                std::hint::black_box(screen[i].inv_z + screen[i + 1].inv_z);
            }
        }
        for (j, seg) in run_segments.iter().enumerate() {
            let segment = run * RUN + j;
            if tiles_hide(&tile_hide, seg) {
                continue;
            }
            let i = seg.point as usize;
            let (a, b) = (screen[i], screen[i + 1]);
            let Some(piece) = piece_from(a, b) else {
                continue;
            };
            let (e0, e1) = (piece.e0, piece.e1);
            let (lo, hi) = bounds_of(&piece.footprint, &e0, &e1);
            let xa = lo.x.floor().max(0.0) as u32;
            let xb = (hi.x.floor() as i64).min(w as i64 - 1);
            let ya = (lo.y.floor().max(y0 as f32)) as u32;
            let yb = (hi.y.floor() as i64).min(y1 as i64 - 1);
            if xb < xa as i64 || yb < ya as i64 {
                continue;
            }
            let nearest = seg.nearest;
            let axis = e1.p - e0.p;
            let axis_scaled = axis / axis.length_squared();
            // Built at the first pixel that may still show the segment: half the
            // segments a band meets are hidden at every pixel, and cost no edges.
            let mut edges = None;
            let spans = piece.row_spans();
            for y in ya..=yb as u32 {
                let line = ((y - y0) * w) as usize;
                let row = &mut by_row[(y - y0) as usize];
                let (xa, xb) = spans.columns(y as f32, xa, xb as u32);
                for x in xa..=xb {
                    let k = line + x as usize;
                    let pixel = state[k];
                    if nearest > pixel.hide {
                        continue;
                    }
                    let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    if !piece.owns(c) {
                        continue;
                    }
                    let edges = edges.get_or_insert_with(|| piece.edges());
                    let dist = edges.distances(x as i32, y as i32);
                    let (inside, crossing) = match edges.side_at(&dist) {
                        footprint::PixelSide::Outside => continue,
                        footprint::PixelSide::Inside => (true, 0),
                        footprint::PixelSide::Boundary(crossing) => (false, crossing),
                    };
                    // Where along the segment the pixel centre lies: on screen, then in
                    // 3D by perspective (1/z is linear on screen).
                    let u = (c - e0.p).dot(axis_scaled).clamp(0.0, 1.0);
                    let depth = 1.0 / (e0.inv_z + u * (e1.inv_z - e0.inv_z));
                    let s = (u * e1.inv_z * depth).clamp(0.0, 1.0);
                    // The segment's nearest point may lie well in front of the pixel
                    // it crosses here: tested again at its depth there.
                    if depth > pixel.hide {
                        continue;
                    }
                    let mask = match (inside, overlap) {
                        (true, _) => u64::MAX,
                        (false, Overlap::Masks) => edges.mask_at(&dist, crossing),
                        (false, Overlap::Alpha) => 0,
                    };
                    // Once the pixel's mask is full its depth bound stays: every
                    // segment wholly beyond the candidates that filled it is hidden,
                    // whatever nearer ones arrive later.
                    if pixel.mask != u64::MAX {
                        let pixel = &mut state[k];
                        pixel.mask |= mask;
                        pixel.farthest = pixel.farthest.max(depth);
                        if cull_hidden && pixel.mask == u64::MAX {
                            pixel.hide = pixel.hide.min(pixel.farthest);
                            let t = x as usize / TILE;
                            tile_open[t] -= 1;
                            if tile_open[t] == 0 {
                                tile_hide[t] = tile_hidden_beyond(&state, w as usize, t);
                            }
                        }
                    }
                    stats.candidates += 1;
                    let coverage = if inside {
                        1.0
                    } else {
                        edges.area_at(x as i32, y as i32, &dist, crossing)
                    };
                    // Nothing covered, nothing to composite (its mask, if any, has
                    // taken its positions already, as it would have done there).
                    if coverage <= 0.0 {
                        continue;
                    }
                    row.push(Candidate {
                        mask,
                        x,
                        order: (depth.to_bits() as u64) << 32 | segment as u64,
                        s,
                        coverage,
                    });
                }
            }
        }
    }
    let mut counts = vec![0u32; pixels];
    // At most one fragment per candidate, and one behind the hair per pixel.
    let candidates: usize = by_row.iter().map(Vec::len).sum();
    let mut out = Vec::with_capacity(candidates + pixels);
    let w = w as usize;
    let mut first = vec![0u32; w + 1];
    let mut fill = vec![0u32; w];
    let mut sorted: Vec<Candidate> = Vec::new();
    for (r, row) in by_row.iter().enumerate() {
        // By pixel (counting sort), then front to back within each pixel; ties go
        // by segment, so the order never depends on threads.
        first.fill(0);
        for c in row {
            first[c.x as usize + 1] += 1;
        }
        for x in 0..w {
            first[x + 1] += first[x];
        }
        sorted.clear();
        sorted.resize(row.len(), EMPTY);
        fill.copy_from_slice(&first[..w]);
        for c in row {
            let slot = &mut fill[c.x as usize];
            sorted[*slot as usize] = *c;
            *slot += 1;
        }
        for (x, count) in counts[r * w..(r + 1) * w].iter_mut().enumerate() {
            let start = out.len();
            let list = &mut sorted[first[x] as usize..first[x + 1] as usize];
            list.sort_unstable_by_key(|c| c.order);
            let (kept, total) = resolve(list, overlap, segments, &mut out);
            if kept == MAX_FRAGMENTS && total < OPAQUE {
                stats.capped_pixels += 1;
            }
            stats.hair_fragments += kept as u64;
            let rest = 1.0 - total;
            if rest > 1e-6 {
                out.push(Pending {
                    weight: rest,
                    s: 0.0,
                    point: (y0 as usize * w + r * w + x) as u32,
                    strand: u32::MAX,
                });
            }
            *count = (out.len() - start) as u32;
        }
    }
    (counts, out, stats)
}

/// No candidate: what a row's sorted list is filled with before its candidates
/// take their places.
const EMPTY: Candidate = Candidate {
    mask: 0,
    x: 0,
    order: 0,
    s: 0.0,
    coverage: 0.0,
};

/// One pixel's candidates (front to back) composited into `out`'s hair
/// fragments: returns how many it kept and the coverage they took.
fn resolve(
    list: &[Candidate],
    overlap: Overlap,
    segments: &[BandSegment],
    out: &mut Vec<Pending>,
) -> (usize, f32) {
    let mut total = 0.0f32;
    let mut taken = 0u64;
    let mut kept = 0;
    for c in list {
        // Once the mask is full, every fragment behind sees nothing free.
        if total >= OPAQUE || kept == MAX_FRAGMENTS || taken == u64::MAX {
            break;
        }
        let (coverage, mask) = (c.coverage, c.mask);
        let free = match overlap {
            Overlap::Masks if mask != 0 => {
                let f = (mask & !taken).count_ones() as f32 / mask.count_ones() as f32;
                taken |= mask;
                f
            }
            // Thinner than the mask resolves: it sees what the mask leaves free.
            Overlap::Masks => 1.0 - taken.count_ones() as f32 / 64.0,
            Overlap::Alpha => 1.0 - total,
        };
        let weight = (coverage * free).min(1.0 - total);
        if weight <= 1e-7 {
            continue;
        }
        total += weight;
        kept += 1;
        let segment = &segments[(c.order & u32::MAX as u64) as usize];
        out.push(Pending {
            weight,
            s: c.s,
            point: segment.point,
            strand: segment.strand,
        });
    }
    (kept, total)
}

/// The depth beyond which everything in tile `t` of a band is hidden, given
/// each of its pixels' (`Taken::hide`, rows of `w`): the farthest of those.
fn tile_hidden_beyond(state: &[Taken], w: usize, t: usize) -> f32 {
    let columns = t * TILE..(t * TILE + TILE).min(w);
    let mut beyond = f32::NEG_INFINITY;
    for row in state.chunks(w) {
        for pixel in &row[columns.clone()] {
            beyond = beyond.max(pixel.hide);
        }
    }
    beyond
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn a_bands_segments_sort_nearest_first_with_ties_by_point() {
        // Distances from a few values, so ties are common; negatives (the eye
        // inside a strand's radius) all count as 0; 1.25 and the floats a few
        // and a few thousand steps above it tie or not to 1/4096.
        let mut rng = Rng::new(9);
        let above = |steps: u32| f32::from_bits(1.25f32.to_bits() + steps);
        let values = [-0.3, -0.0, 0.0, 0.5, 1.25, above(3), above(5000), 7.0];
        let segments: Vec<BandSegment> = (0..5000)
            .map(|n| BandSegment {
                point: 3 * n + (rng.next_f32() * 3.0) as u32,
                strand: n,
                nearest: values[(rng.next_f32() * values.len() as f32) as usize % values.len()],
                columns: (0, 0),
            })
            .collect();
        let mut want = segments.clone();
        let clamped = |d: f32| if d > 0.0 { d } else { 0.0 };
        // To 1/4096 of the distance: its last 12 bits dropped.
        want.sort_by_key(|s| (clamped(s.nearest).to_bits() >> 12, s.point));
        let got = sorted_by_nearest(&segments);
        let key = |s: &BandSegment| (s.nearest.to_bits(), s.point, s.strand);
        assert!(got.iter().map(key).eq(want.iter().map(key)));
    }
}
