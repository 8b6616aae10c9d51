//! Primary visibility by analytic strand coverage (docs/design.md step 2, the second
//! method). Every strand segment is projected to a tapered quad (`footprint`), the
//! exact area it covers of each pixel is computed by clipping, and a pixel's
//! fragments are composited front to back into the same weighted fragments the ray
//! tracer produces, so shading, the cache, AOVs and the viewer read them unchanged.
//! Skin and background take what the hair leaves, from what the pixel centre sees
//! (which also culls hair behind the skin): the skin's triangles rasterised with
//! the ray tracer's intersection test (`skin`), or a traced ray where they cannot
//! be projected.
//!
//! A strand's segments that meet at a gentle bend (under 30° on screen) are one
//! ribbon there: the end each has at the joint is left open, its strip runs on
//! past it, and a pixel near the joint belongs to the segment on whose side of
//! the bisector its centre lies (`joint`, `Piece`). So a pixel gets one candidate
//! of a strand, not one of each segment, and its area the closed forms of one or
//! two long sides, not a clipping of the square; on paper.toml 13% fewer
//! candidates and fragments, and a ninth of the clippings. What this gives up:
//! past the bisector a pixel sees its owner's strip, not the next one's, which
//! parts from it at the bend's angle θ — at most 0.52·tan θ of a pixel (tested
//! against the exact mitred ribbon). The strand's own ends, and sharper bends,
//! are cut as before.
//!
//! The skin is found first, so segments wholly behind it are dropped before they
//! are sorted (on paper.toml 278 k of 424 k segments on the image remain). The
//! image is cut into bands of rows; segments are binned to the bands their
//! footprint touches, each band sorts its own nearest first, and each band is
//! rasterised and resolved on its own, so the work is parallel and the result the
//! same for any thread count.
//! Because a band meets each pixel's fur roughly front to back, it can drop the
//! segments that fur in front already hides whole: on paper.toml 1.34 M candidate
//! pixels instead of 3.43 M, for the same fragments. A band keeps per pixel the
//! depth beyond which it is hidden, and per tile of `TILE` columns the farthest
//! of those, so a segment beyond every tile it reaches is dropped before its
//! points are read (on paper.toml 185 k of the 509 k a band meets). Depths are
//! view depths (along the camera's axis): along one pixel's ray they order as
//! distances do, and they come from the interpolated 1/z with no square root.
//! Bands hand back compact pending fragments, and each `Fragment` is built once,
//! in its place in the frame.
//!
//! The stages are modules, in the order a frame runs them: `skin` (what each
//! pixel centre sees), `piece` (the fur projected, and its joints), with the
//! segments in front of the skin found chunk by chunk as it goes, the binning
//! here, `band` (each band's raster and resolve, with `footprint`'s coverage and
//! masks), and the fragments built here.
//!
//! Memory: every fur point projected, with its joint (32 bytes per point), what
//! each pixel centre sees of the skin (~40 bytes per pixel), the segment order (20
//! bytes per segment in front of the skin, while binning), the bins (16 bytes per
//! segment and band it touches), one band's sort keys, candidates, per-pixel and
//! per-tile depth bounds and a copy of its segments at a time per thread, 16 bytes
//! per pending fragment, the mask table
//! (256 KB, once per process), and at most `MAX_FRAGMENTS` hair fragments per pixel
//! in the output. The output may be built in the memory of the last frame's
//! (`rasterise_reusing`).

mod band;
pub mod footprint;
mod fragment;
mod piece;
pub mod skin;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use glam::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::primary::{Fragment, PrimaryFrame};
use crate::accel::SceneAccel;
use crate::scene::camera::CameraRays;
use crate::scene::fur::Fur;
use crate::scene::Scene;
use band::{
    distance_bits, hidden_over_tiles, rasterise_band, sorted_by_nearest, BandInput, BandSegment,
    How,
};
pub use footprint::Footprint;
use piece::{loose_bounds_of, project_run, ScreenPoint};

/// How the fragments of one pixel are composited where they overlap.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Overlap {
    /// Each fragment keeps its exact coverage times the share of its 64-position
    /// mask that nearer fragments have not taken (A-buffer): neighbouring strands
    /// that tile a pixel add up instead of hiding each other.
    #[default]
    Masks,
    /// Coverage as opacity, composited front to back: assumes fragments overlap as
    /// if at random, so side-by-side strands leave too much showing through.
    Alpha,
}

impl Overlap {
    pub const ALL: [Overlap; 2] = [Overlap::Masks, Overlap::Alpha];

    pub fn name(self) -> &'static str {
        match self {
            Overlap::Masks => "masks",
            Overlap::Alpha => "alpha",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|o| o.name() == s)
    }
}

/// Rows per band: few enough bands that a segment meets one or two (each band
/// it meets builds its edges again), enough that they outnumber threads many
/// times over; 16 costs the fewest instructions of 8, 16 and 32 on paper.toml.
const BAND_ROWS: u32 = 16;
/// Hair fragments kept per pixel; further ones (rare: the pixel is nearly always
/// opaque long before) leave their share to what lies behind.
pub const MAX_FRAGMENTS: usize = 24;
/// Accumulated coverage at which a pixel counts as opaque.
const OPAQUE: f32 = 1.0 - 1e-4;

/// What the rasteriser did, for the plan and the benchmark.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct CoverageStats {
    /// Segments with a footprint on the image, not wholly behind the skin.
    pub segments: u64,
    /// (segment, pixel) pairs whose coverage was computed.
    pub candidates: u64,
    /// Hair fragments written.
    pub hair_fragments: u64,
    /// Rays through pixel centres for the skin (none where its triangles are
    /// rasterised instead).
    pub rays: u64,
    /// Triangle tests of the skin's raster.
    pub skin_triangle_tests: u64,
    /// Pixels that reached `MAX_FRAGMENTS` before turning opaque.
    pub capped_pixels: u64,
}

/// Wall time of each stage of one frame (`rasterise_timed`), for the benchmark.
#[derive(Clone, Copy, Debug, Default)]
pub struct StageSecs {
    /// What each pixel centre sees of the skin.
    pub skin: f64,
    /// Every fur point projected, with its joint, and the segments in front of
    /// the skin found, a chunk of strands at a time.
    pub projection: f64,
    /// Those segments binned to their bands.
    pub binning: f64,
    /// Every band rasterised and resolved.
    pub bands: f64,
    /// The frame's fragments built from the bands' pending ones.
    pub fragments: f64,
}

impl StageSecs {
    pub fn total(&self) -> f64 {
        self.skin + self.projection + self.binning + self.bands + self.fragments
    }
}

/// `n` copies of `value`, written by every thread: `vec![value; n]` writes them
/// on one, and a frame's ~35 MB of such lists (points, pixel centres, bins) kept
/// the other core idle for a few milliseconds.
fn par_filled<T: Clone + Send + Sync>(value: T, n: usize) -> Vec<T> {
    let mut filled = Vec::with_capacity(n);
    filled.par_extend(rayon::iter::repeat_n(value, n).with_min_len(1 << 14));
    filled
}

/// Strands per chunk of the projection and binning (`project_and_find`): few
/// enough chunks that their per-band counts are small, enough that both cores
/// share them, and a chunk's points (~150 KB on paper.toml) stay in cache
/// between its projection and its segments.
const BIN_STRANDS: usize = 512;

/// Items to bin (`bin_by_band`), in the order binning keeps, each with the first
/// and last bands it touches, and how many go to each band. Sides are at most
/// 16,384 px (the preset's bound), so bands and columns fit in u16.
struct BinChunk<T> {
    items: Vec<(T, (u16, u16))>,
    per_band: Vec<u32>,
}

impl<T> BinChunk<T> {
    /// With room for `items` items: a chunk grown by doubling re-copied its
    /// items ~12 times (~1,000 reallocations a paper.toml frame).
    fn with_capacity(bands: usize, items: usize) -> Self {
        Self {
            items: Vec::with_capacity(items),
            per_band: vec![0; bands],
        }
    }

    fn push(&mut self, item: T, first: usize, last: usize) {
        for count in &mut self.per_band[first..=last] {
            *count += 1;
        }
        self.items.push((item, (first as u16, last as u16)));
    }
}

/// A fragment a band has decided, built into a `Fragment` only once it is in its
/// place in the frame: hair by segment and fraction along it, or (strand
/// `u32::MAX`) what the pixel centre sees behind the hair.
#[derive(Clone, Copy, Debug)]
struct Pending {
    weight: f32,
    s: f32,
    /// Segment's first point (hair), or the pixel (skin or background).
    point: u32,
    strand: u32,
}

/// What a pixel centre sees without the hair: its ray direction and skin hit.
type Centre = (Vec3, Option<crate::accel::Hit>);

/// Rasterises the fur and composites it over one centre ray per pixel.
pub fn rasterise(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
) -> (PrimaryFrame, CoverageStats) {
    rasterise_reusing(scene, accel, overlap, Vec::new())
}

/// As `rasterise`, building the frame's fragments in `spare`'s memory (its
/// contents are dropped): a renderer that re-rasterises as the camera moves hands
/// back its last frame's list, so the new ~61 MB one costs no fresh pages.
pub fn rasterise_reusing(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    spare: Vec<Fragment>,
) -> (PrimaryFrame, CoverageStats) {
    let (frame, stats, _) = rasterise_all(scene, accel, overlap, true, spare);
    (frame, stats)
}

/// As `rasterise_reusing`, with the time each stage took.
pub fn rasterise_timed(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    spare: Vec<Fragment>,
) -> (PrimaryFrame, CoverageStats, StageSecs) {
    rasterise_all(scene, accel, overlap, true, spare)
}

/// As `rasterise`; with `cull_hidden` false every pixel a footprint touches in
/// front of the skin is a candidate, hidden or not — the reference the culling is
/// tested against (it must give the same fragments).
pub fn rasterise_with(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    cull_hidden: bool,
) -> (PrimaryFrame, CoverageStats) {
    let (frame, stats, _) = rasterise_all(scene, accel, overlap, cull_hidden, Vec::new());
    (frame, stats)
}

fn rasterise_all(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    cull_hidden: bool,
    spare: Vec<Fragment>,
) -> (PrimaryFrame, CoverageStats, StageSecs) {
    let mut secs = StageSecs::default();
    let mut clock = Instant::now();
    // The time since the last call, restarting the clock.
    let mut lap = || {
        let now = Instant::now();
        let elapsed = now.duration_since(clock).as_secs_f64();
        clock = now;
        elapsed
    };
    let rays = scene.camera.rays();
    let (w, h) = (rays.width, rays.height);
    let bands = h.div_ceil(BAND_ROWS) as usize;
    let band_pixels = (BAND_ROWS * w) as usize;

    // The skin first, through every pixel centre: its depth culls the hair behind
    // it, before any of that hair is sorted or binned.
    let skin = skin::skin_pass(scene, accel, &rays);
    secs.skin = lap();

    // Every segment on the image in front of the skin, binned to its bands, each
    // band's nearest first: a band then meets each pixel's fur roughly front to
    // back, and stops taking candidates for a pixel once the fur in front of them
    // hides it whole (`rasterise_band`).
    let (screen, chunks) = project_and_find(scene, &rays, &skin, bands);
    secs.projection = lap();
    let projected_segments = chunks.iter().map(|c| c.items.len() as u64).sum();
    let (bins, starts) = bin_by_band(&chunks, bands);
    drop(chunks);
    secs.binning = lap();

    let how = How {
        overlap,
        cull_hidden,
    };
    let outputs = rasterise_bands(
        bands,
        |band| {
            let segments = sorted_by_nearest(&bins[starts[band]..starts[band + 1]]);
            let rows = band * band_pixels..((band + 1) * band_pixels).min(skin.depth.len());
            let input = BandInput {
                band: band as u32,
                segments: &segments,
                screen: &screen,
                skin_t: &skin.depth[rows],
                skin_far: skin.band_farthest(band),
            };
            rasterise_band(&rays, input, how)
        },
        |band| starts[band + 1] - starts[band],
    );
    drop(bins);
    secs.bands = lap();

    let mut stats = CoverageStats {
        segments: projected_segments,
        rays: skin.rays_traced,
        skin_triangle_tests: skin.triangle_tests,
        ..Default::default()
    };
    for (_, _, s) in &outputs {
        stats.candidates += s.candidates;
        stats.hair_fragments += s.hair_fragments;
        stats.capped_pixels += s.capped_pixels;
    }
    let (first, fragments) = fragment::build_fragments(scene, accel, &rays, &skin, &outputs, spare);
    secs.fragments = lap();
    (
        PrimaryFrame {
            width: w,
            height: h,
            first,
            fragments,
        },
        stats,
        secs,
    )
}

/// What a band hands back: its pixels' fragment counts, their pending fragments
/// in pixel order, and what it did.
type BandOutput = (Vec<u32>, Vec<Pending>, CoverageStats);

/// Every band's output (`raster(band)`), in band order, the bands taken by every
/// thread one at a time, heaviest first (`weight(band)`: its segments). Split in
/// image order, each thread ran through one half of the image and the first done
/// then waited on the other (the bands stage kept both busy 96–97% of its time
/// on paper.toml); heaviest first, the last bands anyone takes are the lightest.
/// Each band's output is its own, so the result never depends on the threads.
fn rasterise_bands(
    bands: usize,
    raster: impl Fn(usize) -> BandOutput + Sync,
    weight: impl Fn(usize) -> usize,
) -> Vec<BandOutput> {
    let mut order: Vec<usize> = (0..bands).collect();
    order.sort_by_key(|&band| std::cmp::Reverse(weight(band)));
    let next = AtomicUsize::new(0);
    let mut taken: Vec<(usize, BandOutput)> = rayon::broadcast(|_| {
        let mut mine = Vec::new();
        while let Some(&band) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
            mine.push((band, raster(band)));
        }
        mine
    })
    .into_iter()
    .flatten()
    .collect();
    taken.sort_unstable_by_key(|&(band, _)| band);
    taken.into_iter().map(|(_, output)| output).collect()
}

/// Every fur point projected (`project_run`), and every segment on the image not
/// wholly behind the skin (`skin`), by point, in chunks of `BIN_STRANDS` strands.
/// A chunk's segments are found right after its points are projected, while
/// they are in cache, where a pass of its own read the frame's ~15 MB of points
/// again; the chunks are then binned in parallel, each into its own places in
/// every band.
fn project_and_find(
    scene: &Scene,
    rays: &CameraRays,
    skin: &skin::SkinPass,
    bands: usize,
) -> (Vec<ScreenPoint>, Vec<BinChunk<BandSegment>>) {
    let fur = &scene.fur;
    let strands = fur.strand_count();
    let mut screen = par_filled(ScreenPoint::default(), fur.points.len());
    let mut runs = Vec::with_capacity(strands.div_ceil(BIN_STRANDS));
    let mut rest = screen.as_mut_slice();
    for s0 in (0..strands).step_by(BIN_STRANDS) {
        let s1 = (s0 + BIN_STRANDS).min(strands);
        let points = (fur.first_point[s1] - fur.first_point[s0]) as usize;
        let (run, next) = rest.split_at_mut(points);
        runs.push((s0..s1, run));
        rest = next;
    }
    let chunks = runs
        .into_par_iter()
        .map(|(run, points)| {
            project_run(fur, rays, run.clone(), points);
            segments_in_front(fur, rays, run, points, skin, bands)
        })
        .collect();
    (screen, chunks)
}

/// The segments of strands `run` (their points `points`, projected) on the image
/// and not wholly behind the skin, by point, each with the bands it touches.
fn segments_in_front(
    fur: &Fur,
    rays: &CameraRays,
    run: std::ops::Range<usize>,
    points: &[ScreenPoint],
    skin: &skin::SkinPass,
    bands: usize,
) -> BinChunk<BandSegment> {
    let (w, h) = (rays.width, rays.height);
    let base = fur.first_point[run.start] as usize;
    // At most a segment per pair of neighbouring points.
    let mut chunk_segments = BinChunk::with_capacity(bands, points.len());
    for s in run {
        let range = fur.point_range(s);
        for i in range.start..range.end.saturating_sub(1) {
            let (e0, e1) = (points[i - base], points[i - base + 1]);
            let Some((lo, hi)) = loose_bounds_of(&e0, &e1) else {
                continue;
            };
            if hi.x < 0.0 || hi.y < 0.0 || lo.x >= w as f32 || lo.y >= h as f32 {
                continue;
            }
            let (xa, xb) = (lo.x.max(0.0) as usize, hi.x.min(w as f32 - 1.0) as usize);
            let first = (lo.y.max(0.0) as u32) / BAND_ROWS;
            let last = (hi.y.min(h as f32 - 1.0) as u32) / BAND_ROWS;
            // The nearest depth of its axis, which every candidate's is at least.
            let nearest = 1.0 / e0.inv_z.max(e1.inv_z);
            let hidden = (first..=last)
                .all(|band| hidden_over_tiles(skin.band_farthest(band as usize), xa, xb, nearest));
            if hidden {
                continue;
            }
            let segment = BandSegment {
                point: i as u32,
                strand: s as u32,
                nearest: f32::from_bits(distance_bits(nearest)),
                columns: (xa as u16, xb as u16),
            };
            chunk_segments.push(segment, first as usize, last as usize);
        }
    }
    chunk_segments
}

/// A stable counting sort of items into bands of rows: each item goes to every
/// band of its span, chunk after chunk and in each chunk's order. Returns the
/// items band by band and where each band starts (bands + 1 entries). The
/// segments come in chunks by point, so each band takes them by point, and each
/// band sorting its own stably by distance (`sort_by_nearest`) puts them in one
/// total order, nearest first and ties by point: the result never depends on the
/// threads. The chunks write in parallel, each into places of its own in every
/// band, rather than one serial pass over a frame-wide list.
fn bin_by_band<T: Copy + Default + Send + Sync>(
    chunks: &[BinChunk<T>],
    bands: usize,
) -> (Vec<T>, Vec<usize>) {
    let mut starts = vec![0usize; bands + 1];
    for chunk in chunks {
        for (band, &count) in chunk.per_band.iter().enumerate() {
            starts[band + 1] += count as usize;
        }
    }
    for b in 0..bands {
        starts[b + 1] += starts[b];
    }
    let mut binned = par_filled(T::default(), starts[bands]);
    // Each chunk's places in each band, band by band and chunk by chunk within.
    let mut places: Vec<Vec<&mut [T]>> = chunks.iter().map(|_| Vec::with_capacity(bands)).collect();
    let mut rest = binned.as_mut_slice();
    for band in 0..bands {
        for (chunk, slices) in chunks.iter().zip(&mut places) {
            let (this, next) = rest.split_at_mut(chunk.per_band[band] as usize);
            slices.push(this);
            rest = next;
        }
    }
    places
        .into_par_iter()
        .zip(chunks)
        .for_each(|(mut slices, chunk)| {
            let mut filled = vec![0usize; bands];
            for &(item, (first, last)) in &chunk.items {
                for band in first as usize..=last as usize {
                    slices[band][filled[band]] = item;
                    filled[band] += 1;
                }
            }
        });
    (binned, starts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::primary::FragmentKind;
    use crate::scene::fur::Fur;
    use crate::scene::Camera;
    use glam::Vec2;

    /// One strand through `points` (in the plane z = 0, facing the camera) of
    /// constant radius on a 96×72 image with nothing else.
    fn strand_scene(points: Vec<Vec3>, radius: f32) -> Scene {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/default.toml");
        let mut p = crate::Preset::load(&path).expect("default preset");
        p.file.fur.strands = Some(0);
        let mut scene = p.scene().expect("scene");
        let radii = vec![radius; points.len()];
        scene.fur = Fur::from_polylines(vec![(points, radii, Vec3::Z, Vec3::ONE)]);
        scene.skin = None;
        scene.camera = Camera {
            position: Vec3::new(0.0, 0.0, 4.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 30.0,
            width: 96,
            height: 72,
        };
        scene
    }

    /// Each pixel's hair coverage.
    fn coverage_of(scene: &Scene, overlap: Overlap) -> Vec<f32> {
        let accel = SceneAccel::default();
        let (frame, _) = rasterise(scene, &accel, overlap);
        (0..frame.pixel_count())
            .map(|i| {
                let hair = frame
                    .pixel(i)
                    .iter()
                    .filter(|f| f.kind == FragmentKind::Strand);
                hair.map(|f| f.weight).sum()
            })
            .collect()
    }

    /// Points along a polyline from (-1.6, -0.3) turning by `turn_deg` at each of
    /// its `segments - 1` joints, 3.2 units long in all.
    fn polyline(segments: usize, turn_deg: f32) -> Vec<Vec3> {
        let step = 3.2 / segments as f32;
        let mut heading = -turn_deg.to_radians() * (segments as f32 - 1.0) / 2.0;
        let mut p = Vec3::new(-1.6, -0.3, 0.0);
        let mut points = vec![p];
        for _ in 0..segments {
            p += Vec3::new(heading.cos(), heading.sin(), 0.0) * step;
            points.push(p);
            heading += turn_deg.to_radians();
        }
        points
    }

    #[test]
    fn a_straight_strand_of_many_segments_covers_what_one_segment_does() {
        // The joints split their pixels between the two segments exactly: no
        // pixel counted twice (which alpha compositing would show; masks would
        // hide it), none left out.
        for overlap in Overlap::ALL {
            let one = coverage_of(&strand_scene(polyline(1, 0.0), 0.03), overlap);
            let many = coverage_of(&strand_scene(polyline(7, 0.0), 0.03), overlap);
            assert!(one.iter().sum::<f32>() > 50.0);
            for (i, (a, b)) in one.iter().zip(&many).enumerate() {
                assert!(
                    (a - b).abs() < 1e-4,
                    "{overlap:?} pixel {i}: {a} one segment, {b} seven"
                );
            }
        }
    }

    #[test]
    fn a_bent_strand_covers_its_mitred_ribbon() {
        // The reference: the strand's ribbon mitred at each joint (each segment's
        // quad cut by the bisectors at its ends), its exact area in every pixel.
        // The raster gives a pixel near a joint the strip of the segment owning
        // its centre, extended past the joint: the two strips part at the bend's
        // angle θ, so over the ≤ 0.71 px of the pixel past the bisector each side
        // is off by at most ∫ t·tan θ dt ≤ 0.26·tan θ.
        let turn_deg = 12.0f32;
        let points = polyline(9, turn_deg);
        let scene = strand_scene(points.clone(), 0.03);
        let got = coverage_of(&scene, Overlap::Masks);
        let rays = scene.camera.rays();
        let screen: Vec<(Vec2, f32)> = points
            .iter()
            .map(|&q| {
                let (x, y) = rays.project(q).expect("in front");
                (Vec2::new(x, y), 0.03 * rays.focal_px / rays.view_depth(q))
            })
            .collect();
        // Each segment's quad, its ends on the bisectors (or square at the strand's).
        let n = screen.len();
        let dir = |k: usize| (screen[k + 1].0 - screen[k].0).normalize();
        let cut = |j: usize| -> Vec2 {
            if j == 0 {
                dir(0)
            } else if j == n - 1 {
                dir(n - 2)
            } else {
                (dir(j - 1) + dir(j)).normalize()
            }
        };
        let mut want = vec![0.0f32; got.len()];
        for k in 0..n - 1 {
            let (d, normal) = (dir(k), dir(k).perp());
            // Where a side, offset by ±w from the axis, meets the line through
            // point j across `cut(j)`.
            let corner = |j: usize, side: f32| {
                let (p, w) = screen[j];
                let m = cut(j);
                let a = screen[k].0 + normal * side * w;
                a + d * (m.dot(p - a) / m.dot(d))
            };
            let v = [
                corner(k, -1.0),
                corner(k + 1, -1.0),
                corner(k + 1, 1.0),
                corner(k, 1.0),
            ];
            let area: f32 = (0..4).map(|i| v[i].perp_dot(v[(i + 1) % 4])).sum();
            let v = if area < 0.0 {
                [v[0], v[3], v[2], v[1]]
            } else {
                v
            };
            let quad = Footprint { v };
            for (i, want) in want.iter_mut().enumerate() {
                *want += quad.area_in_pixel((i % 96) as i32, (i / 96) as i32);
            }
        }
        let bound = 2.0 * 0.26 * turn_deg.to_radians().tan() + 1e-4;
        let mut worst = 0.0f32;
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!(
                (g - w).abs() <= bound,
                "pixel {i}: {g} against the ribbon's {w}"
            );
            worst = worst.max((g - w).abs());
        }
        let (total_got, total_want) = (got.iter().sum::<f32>(), want.iter().sum::<f32>());
        assert!(total_want > 50.0);
        assert!(
            (total_got - total_want).abs() < 1e-3 * total_want,
            "{total_got} against {total_want} (worst pixel off by {worst})"
        );
    }
}
