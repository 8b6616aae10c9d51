//! Primary visibility by analytic strand coverage (DESIGN.md step 2, the second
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
//! Memory: every fur point projected, with its joint (32 bytes per point), what
//! each pixel centre sees of the skin (~40 bytes per pixel), the segment order (20
//! bytes per segment in front of the skin, while binning), the bins (16 bytes per
//! segment and band it touches), one band's sort keys, candidates, per-pixel and
//! per-tile depth bounds and a copy of its segments at a time per thread, 16 bytes
//! per pending fragment, the mask table
//! (256 KB, once per process), and at most `MAX_FRAGMENTS` hair fragments per pixel
//! in the output. The output may be built in the memory of the last frame's
//! (`rasterise_reusing`).

pub mod footprint;
pub mod skin;

use glam::{Vec2, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::primary::{Fragment, FragmentKind, PrimaryFrame};
use crate::accel::{SceneAccel, SurfaceHit};
use crate::scene::Scene;
pub use footprint::Footprint;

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

/// Rows per band: small enough that bands outnumber threads many times over.
const BAND_ROWS: u32 = 8;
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

/// A segment on the image, for binning: its nearest depth (as bits), first
/// point, strand, and the bands and columns its bounds touch.
#[derive(Clone, Copy, Debug)]
struct Binned {
    nearest_bits: u32,
    point: u32,
    strand: u32,
    bands: (u16, u16),
    columns: (u16, u16),
}

/// A segment as a band receives it: first point, strand, and its nearest depth.
#[derive(Clone, Copy, Debug, Default)]
struct BandSegment {
    point: u32,
    strand: u32,
    nearest: f32,
    /// The first and last columns its bounds reach.
    columns: (u16, u16),
}

/// A fur point on the image, projected once for both segments it ends: pixel
/// position, 1/depth (which interpolates linearly on screen; 0 where the point is
/// on or behind the camera plane), its radius in pixels, and its `joint`. Kept
/// together since a band meets its segments in no order of theirs, and each
/// array read there is a cache miss.
#[derive(Clone, Copy, Debug, Default)]
struct ScreenPoint {
    p: Vec2,
    inv_z: f32,
    radius_px: f32,
    joint: Option<(Vec2, f32)>,
}

/// A pixel one segment's footprint covers, before compositing: its exact area
/// is computed while the footprint's edges are at hand, so compositing reads
/// only this.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// The footprint's mask in the pixel (all set where it covers the pixel whole;
    /// none under alpha compositing).
    mask: u64,
    pixel: u32,
    /// View depth (along the camera's axis) of the segment's axis where it is
    /// nearest the pixel centre: along one pixel's ray it orders as distance
    /// does, and it needs no square root.
    depth: f32,
    /// Index into the band's segments (`BandInput::segments`).
    segment: u32,
    /// Fraction along the segment (in 3D) nearest the pixel centre.
    s: f32,
    /// Area of the pixel the footprint covers.
    coverage: f32,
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

/// Every fur point on the image with its `joint`, for `piece_from`: strands in
/// runs, each run's points projected and then joined while they are at hand.
fn project_points(scene: &Scene, rays: &crate::scene::camera::CameraRays) -> Vec<ScreenPoint> {
    const RUN: usize = 512;
    let fur = &scene.fur;
    let mut screen = vec![ScreenPoint::default(); fur.points.len()];
    let strands = fur.strand_count();
    let mut runs = Vec::with_capacity(strands.div_ceil(RUN));
    let mut rest = screen.as_mut_slice();
    for s0 in (0..strands).step_by(RUN) {
        let s1 = (s0 + RUN).min(strands);
        let points = (fur.first_point[s1] - fur.first_point[s0]) as usize;
        let (run, next) = rest.split_at_mut(points);
        runs.push((s0..s1, run));
        rest = next;
    }
    runs.into_par_iter().for_each(|(run_strands, out)| {
        let base = fur.first_point[run_strands.start] as usize;
        for (n, slot) in out.iter_mut().enumerate() {
            let (a, radius) = (fur.points[base + n], fur.radii[base + n]);
            // Segments reaching behind the camera are left out rather than
            // clipped: fur never straddles the eye in a look-development framing.
            if let Some((x, y, z)) = rays.project_with_depth(a).filter(|q| q.2 > 1e-6) {
                let inv_z = 1.0 / z;
                *slot = ScreenPoint {
                    p: Vec2::new(x, y),
                    inv_z,
                    radius_px: radius * rays.focal_px * inv_z,
                    joint: None,
                };
            }
        }
        for strand in run_strands {
            let range = fur.point_range(strand);
            let local = range.start - base..range.end - base;
            for j in local.clone() {
                let joint = joint(out, &local, j);
                out[j].joint = joint;
            }
        }
    });
    screen
}

/// The footprint of the segment between points `a` and `b`, None when an end is
/// behind the camera or it has no area.
#[inline]
fn footprint_of(a: ScreenPoint, b: ScreenPoint) -> Option<Footprint> {
    if a.inv_z <= 0.0 || b.inv_z <= 0.0 {
        return None;
    }
    Footprint::segment(a.p, a.radius_px, b.p, b.radius_px)
}

/// A strand that bends by less than this at a point (cosine of the angle on
/// screen) is one ribbon there (`joint`).
const JOINT_COS: f32 = 0.866_025_4;

/// The most a strand's radius may change per pixel of its length on screen
/// about a joint (`joint`).
const MAX_TAPER: f32 = 0.25;

/// The line splitting the pixels near point `j` of a strand (`range`) between
/// the segments that meet there, as (unit normal, offset), positive on the tip's
/// side: the bisector of their directions on screen. None where they are not one
/// ribbon: at the strand's ends, behind the camera, at a pointed joint, or where
/// it bends by more than `JOINT_COS` (the two quads then each keep their end).
/// Both segments compute it from the same points in the same way, so they split
/// the pixels between them exactly.
fn joint(screen: &[ScreenPoint], range: &std::ops::Range<usize>, j: usize) -> Option<(Vec2, f32)> {
    if j <= range.start || j + 1 >= range.end {
        return None;
    }
    let (a, b, c) = (screen[j - 1], screen[j], screen[j + 1]);
    let valid = |q: ScreenPoint| q.inv_z > 0.0 && q.radius_px.is_finite();
    if !(valid(a) && valid(b) && valid(c) && b.radius_px > 0.0) {
        return None;
    }
    let (l0, l1) = ((b.p - a.p).length(), (c.p - b.p).length());
    // A strip run on past its end widens or narrows as it tapers: capped at a
    // quarter pixel per pixel, so the bounds can allow for it (`bounds_of`).
    let tapers = |l: f32, q: ScreenPoint| (q.radius_px - b.radius_px).abs() <= MAX_TAPER * l;
    if !(l0 > 0.0 && l1 > 0.0 && tapers(l0, a) && tapers(l1, c)) {
        return None;
    }
    let (d0, d1) = ((b.p - a.p) * (1.0 / l0), (c.p - b.p) * (1.0 / l1));
    let cos = d0.dot(d1);
    if cos.is_nan() || cos < JOINT_COS {
        return None;
    }
    let m = (d0 + d1).try_normalize()?;
    Some((m, -m.dot(b.p)))
}

/// A segment as the raster treats it: its footprint and end points (with the
/// joints at which it continues into its neighbours as one ribbon, `joint`).
struct Piece {
    footprint: Footprint,
    e0: ScreenPoint,
    e1: ScreenPoint,
}

impl Piece {
    /// Whether the pixel centred at `c` is this segment's, not a neighbour's.
    #[inline]
    fn owns(&self, c: Vec2) -> bool {
        let g = |j: Option<(Vec2, f32)>| j.map(|(m, o)| m.dot(c) + o);
        g(self.e0.joint).is_none_or(|g| g >= 0.0) && g(self.e1.joint).is_none_or(|g| g < 0.0)
    }

    /// Where each joint's line crosses the rows, for `OwnedColumns`.
    fn owned_columns(&self) -> OwnedColumns {
        let bound = |joint: Option<(Vec2, f32)>, sign: f32| {
            let (m, o) = joint?;
            // Owned where sign·(m·c + o) ≥ 0: c.x ≥ x(c.y) where sign·m.x > 0,
            // else c.x ≤ x(c.y), x(c.y) = −(o + m.y·c.y)/m.x.
            let mx = sign * m.x;
            (mx.abs() >= 1e-6).then(|| JointBound {
                x0: -o / m.x,
                dxdy: -m.y / m.x,
                lower: mx > 0.0,
            })
        };
        OwnedColumns([bound(self.e0.joint, 1.0), bound(self.e1.joint, -1.0)])
    }

    /// The footprint's edges, open at the joints.
    fn edges(&self) -> footprint::Edges {
        let open = [self.e0.joint.is_some(), self.e1.joint.is_some()];
        self.footprint.edges_open(open)
    }
}

/// A joint's line as the columns of pixel centres on one side of it:
/// x(y) = x0 + y·dxdy, owned at and above it if `lower`, else at and below it.
#[derive(Clone, Copy, Debug)]
struct JointBound {
    x0: f32,
    dxdy: f32,
    lower: bool,
}

/// The columns of a row whose pixel centres a segment may own (`Piece::owns`),
/// by its joints' lines (none where a line runs too near vertical on screen to
/// bound a row; `owns` decides those pixels alone).
#[derive(Clone, Copy, Debug)]
struct OwnedColumns([Option<JointBound>; 2]);

impl OwnedColumns {
    /// Of columns `xa..=xb` of row y, those whose centres may be owned, loosened
    /// by a hundredth of a pixel for rounding, as `owns` decides exactly. Empty
    /// as (1, 0).
    #[inline]
    fn columns(&self, y: f32, xa: u32, xb: u32) -> (u32, u32) {
        if xb < xa {
            return (1, 0);
        }
        let (mut lo, mut hi) = (xa as f32, xb as f32);
        let cy = y + 0.5;
        for b in self.0.iter().flatten() {
            // The column whose centre x + ½ is at the line.
            let x = b.x0 + cy * b.dxdy - 0.5;
            if b.lower {
                lo = lo.max((x - 0.01).ceil());
            } else {
                hi = hi.min((x + 0.01).floor());
            }
        }
        // lo and hi start as whole numbers and stay finite (`max` and `min` drop
        // a NaN bound).
        if lo > hi {
            return (1, 0);
        }
        (lo as u32, hi as u32)
    }
}

/// The segment between points `a` and `b` (in order along the strand), None as
/// for `footprint_of`.
#[inline]
fn piece_from(a: ScreenPoint, b: ScreenPoint) -> Option<Piece> {
    Some(Piece {
        footprint: footprint_of(a, b)?,
        e0: a,
        e1: b,
    })
}

/// The bounds of every pixel whose centre a segment may own: its footprint's,
/// and at a joint a box about the end holding the strip run on past it that far.
/// Past a joint the strip reaches the squares of the pixels it owns there: those
/// lie within 0.71/cos 15° of the bisector, whose corner on each side lies within
/// w·tan 15° of the quad's, so within 0.3·w + 0.85 of the end along the axis,
/// where the strip is at most w + ¼ of that wide (`MAX_TAPER`).
#[inline]
fn bounds_of(footprint: &Footprint, e0: &ScreenPoint, e1: &ScreenPoint) -> (Vec2, Vec2) {
    let (mut lo, mut hi) = footprint.bounds();
    for end in [e0, e1] {
        if end.joint.is_some() {
            let half = Vec2::splat(1.4 * end.radius_px + 1.07);
            lo = lo.min(end.p - half);
            hi = hi.max(end.p + half);
        }
    }
    (lo, hi)
}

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
/// back its last frame's list, so the new ~90 MB one costs no fresh pages.
pub fn rasterise_reusing(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    spare: Vec<Fragment>,
) -> (PrimaryFrame, CoverageStats) {
    rasterise_all(scene, accel, overlap, true, spare)
}

/// Columns per tile of the farthest-skin grid (a tile is a band's rows high).
const TILE: usize = 8;

/// Whether a segment whose nearest depth is `nearest` is hidden over columns
/// `xa..=xb` of one band, given per tile of that band's rows the depth beyond
/// which all of it is hidden (`beyond`: the farthest skin while binning, the
/// band's `tile_hide` while rasterising).
fn hidden_over_tiles(beyond: &[f32], xa: usize, xb: usize, nearest: f32) -> bool {
    beyond[xa / TILE..=xb / TILE].iter().all(|&f| f < nearest)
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
    rasterise_all(scene, accel, overlap, cull_hidden, Vec::new())
}

fn rasterise_all(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
    cull_hidden: bool,
    spare: Vec<Fragment>,
) -> (PrimaryFrame, CoverageStats) {
    let rays = scene.camera.rays();
    let (w, h) = (rays.width, rays.height);
    let bands = h.div_ceil(BAND_ROWS) as usize;
    let fur = &scene.fur;
    let band_pixels = (BAND_ROWS * w) as usize;

    // The skin first, through every pixel centre: its depth culls the hair behind
    // it, before any of that hair is sorted or binned.
    let skin_bins = scene
        .skin
        .as_ref()
        .filter(|_| accel.skin.is_some())
        .and_then(|mesh| skin::TriangleBins::new(mesh, &rays, BAND_ROWS));
    let skin_view = SkinView {
        bounds: screen_bounds(scene.skin.as_ref(), &rays),
        bins: skin_bins.as_ref(),
    };
    // What each pixel centre sees, its skin's view depth (infinite where it
    // shows none), and the farthest of that per tile: a segment nearer nowhere than that
    // is behind the skin wherever its bounds reach. All per band, in parallel.
    let tiles_x = (w as usize).div_ceil(TILE);
    let view_axis = -rays.world_from_camera.z_axis;
    let mut centre: Vec<Centre> = vec![(Vec3::ZERO, None); (w * h) as usize];
    let mut skin_t = vec![f32::INFINITY; (w * h) as usize];
    let mut skin_far = vec![f32::NEG_INFINITY; tiles_x * bands];
    let (skin_rays, skin_tests) = centre
        .par_chunks_mut(band_pixels)
        .zip(skin_t.par_chunks_mut(band_pixels))
        .zip(skin_far.par_chunks_mut(tiles_x))
        .enumerate()
        .map(|(band, ((out, t), far))| {
            let counts = skin_band(scene, accel, &rays, skin_view, band as u32, out);
            for (t_row, row) in t.chunks_mut(w as usize).zip(out.chunks(w as usize)) {
                for (x, (t, (dir, hit))) in t_row.iter_mut().zip(row).enumerate() {
                    *t = hit
                        .as_ref()
                        .map_or(f32::INFINITY, |h| h.t() * dir.dot(view_axis));
                    far[x / TILE] = far[x / TILE].max(*t);
                }
            }
            counts
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));

    // Every segment on the image in front of the skin, nearest first: a band then
    // meets each pixel's fur roughly front to back, and stops taking candidates for
    // a pixel once the fur in front of them hides it whole (`rasterise_band`).
    let screen = project_points(scene, &rays);
    let order: Vec<Binned> = (0..fur.strand_count())
        .into_par_iter()
        .fold(Vec::new, |mut order: Vec<Binned>, s| {
            let range = fur.point_range(s);
            for i in range.start..range.end.saturating_sub(1) {
                let (e0, e1) = (screen[i], screen[i + 1]);
                let Some(footprint) = footprint_of(e0, e1) else {
                    continue;
                };
                let (lo, hi) = bounds_of(&footprint, &e0, &e1);
                if hi.x < 0.0 || hi.y < 0.0 || lo.x >= w as f32 || lo.y >= h as f32 {
                    continue;
                }
                let (xa, xb) = (lo.x.max(0.0) as usize, hi.x.min(w as f32 - 1.0) as usize);
                let first = (lo.y.max(0.0) as u32) / BAND_ROWS;
                let last = (hi.y.min(h as f32 - 1.0) as u32) / BAND_ROWS;
                // The nearest depth of its axis, which every candidate's is at least.
                let nearest = 1.0 / e0.inv_z.max(e1.inv_z);
                let hidden = (first..=last).all(|band| {
                    let row = &skin_far[band as usize * tiles_x..][..tiles_x];
                    hidden_over_tiles(row, xa, xb, nearest)
                });
                if hidden {
                    continue;
                }
                order.push(Binned {
                    nearest_bits: distance_bits(nearest),
                    point: i as u32,
                    strand: s as u32,
                    bands: (first as u16, last as u16),
                    columns: (xa as u16, xb as u16),
                });
            }
            order
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        });
    let projected_segments = order.len() as u64;
    // `order` runs by point (the folds keep their strands' order and the reduce
    // joins them in turn), and binning keeps it, so each band sorting its own
    // segments stably by distance puts them in one total order, nearest first and
    // ties by point: the result never depends on the threads.
    let (mut bins, starts) = bin_by_band(
        bands,
        order.iter().map(|b| {
            let seg = BandSegment {
                point: b.point,
                strand: b.strand,
                nearest: f32::from_bits(b.nearest_bits),
                columns: b.columns,
            };
            (seg, b.bands.0 as usize, b.bands.1 as usize)
        }),
    );
    drop(order);
    let mut band_bins: Vec<&mut [BandSegment]> = Vec::with_capacity(bands);
    let mut rest = bins.as_mut_slice();
    for band in 0..bands {
        let (this, next) = rest.split_at_mut(starts[band + 1] - starts[band]);
        band_bins.push(this);
        rest = next;
    }

    let outputs: Vec<(Vec<u32>, Vec<Pending>, CoverageStats)> = band_bins
        .into_par_iter()
        .enumerate()
        .map(|(band, segments)| {
            sort_by_nearest(segments);
            let rows = band * band_pixels..((band + 1) * band_pixels).min(skin_t.len());
            let input = BandInput {
                band: band as u32,
                segments,
                screen: &screen,
                skin_t: &skin_t[rows],
                skin_far: &skin_far[band * tiles_x..][..tiles_x],
            };
            let how = How {
                overlap,
                cull_hidden,
            };
            rasterise_band(&rays, input, how)
        })
        .collect();
    drop(bins);

    let mut first = Vec::with_capacity((w * h) as usize + 1);
    let mut stats = CoverageStats {
        segments: projected_segments,
        rays: skin_rays,
        skin_triangle_tests: skin_tests,
        ..Default::default()
    };
    first.push(0u32);
    // Where each band's fragments start in the frame's list.
    let mut band_start = Vec::with_capacity(outputs.len() + 1);
    band_start.push(0usize);
    for (counts, pending, s) in &outputs {
        for c in counts {
            let next = first[first.len() - 1] + c;
            first.push(next);
        }
        band_start.push(band_start[band_start.len() - 1] + pending.len());
        stats.candidates += s.candidates;
        stats.hair_fragments += s.hair_fragments;
        stats.capped_pixels += s.capped_pixels;
    }
    // Each fragment is built in its place in the frame, in parallel: the list is
    // ~90 MB on paper.toml, which a serial pass (with the page faults of the
    // fresh list) kept one core busy for 60 ms.
    let total = band_start[outputs.len()];
    // The band of fragment j, found from the band of its block of `BLOCK`
    // (`block_band`) by stepping over the few bands that end within the block.
    const BLOCK: usize = 1024;
    let mut block_band = Vec::with_capacity(total / BLOCK + 1);
    let mut band = 0;
    for block in 0..total.div_ceil(BLOCK) {
        while band_start[band + 1] <= block * BLOCK {
            band += 1;
        }
        block_band.push(band);
    }
    let mut fragments = spare;
    fragments.clear();
    fragments.par_extend((0..total).into_par_iter().with_min_len(4096).map(|j| {
        let mut band = block_band[j / BLOCK];
        while band_start[band + 1] <= j {
            band += 1;
        }
        let p = outputs[band].1[j - band_start[band]];
        if p.strand != u32::MAX {
            return hair_fragment(scene, &rays, p);
        }
        let (dir, hit) = &centre[p.point as usize];
        match hit {
            Some(hit) => Fragment {
                kind: FragmentKind::Skin,
                weight: p.weight,
                distance: hit.t(),
                view_dir: *dir,
                surface: accel.surface(hit, rays.origin, *dir, fur, scene.skin.as_ref()),
            },
            None => Fragment {
                kind: FragmentKind::Background,
                weight: p.weight,
                distance: f32::INFINITY,
                view_dir: *dir,
                surface: SurfaceHit::NONE,
            },
        }
    }));
    (
        PrimaryFrame {
            width: w,
            height: h,
            first,
            fragments,
        },
        stats,
    )
}

/// A distance's bits, which order as distances do: every distance not above 0
/// (the eye within a strand's radius, −0, NaN) reads +0, since `f32::max` may keep
/// a −0 whose bits would sort it last.
fn distance_bits(d: f32) -> u32 {
    if d > 0.0 {
        d.to_bits()
    } else {
        0
    }
}

/// Sorts a band's segments by distance, stably: they arrive by point, so this is
/// the total order (nearest, point). By keys of distance bits (`distance_bits`)
/// and place, a byte of the distance at a time from the lowest (a radix sort:
/// each pass keeps the order of the last among equal bytes), skipping the bytes
/// all keys share — the exponent's, mostly. On paper.toml 49 M instructions a
/// frame where the comparison sort of the keys took 79 M, and no mispredicted
/// branches.
fn sort_by_nearest(segments: &mut [BandSegment]) {
    let n = segments.len();
    let mut keys: Vec<u64> = segments
        .iter()
        .enumerate()
        .map(|(n, s)| (distance_bits(s.nearest) as u64) << 32 | n as u64)
        .collect();
    let mut spare = vec![0u64; n];
    for shift in [32, 40, 48, 56] {
        let byte = |key: u64| ((key >> shift) & 0xFF) as usize;
        let mut starts = [0usize; 256];
        for &key in &keys {
            starts[byte(key)] += 1;
        }
        if starts.contains(&n) {
            continue;
        }
        let mut next = 0;
        for slot in starts.iter_mut() {
            (*slot, next) = (next, next + *slot);
        }
        for &key in &keys {
            let slot = &mut starts[byte(key)];
            spare[*slot] = key;
            *slot += 1;
        }
        std::mem::swap(&mut keys, &mut spare);
    }
    let by_point = segments.to_vec();
    for (slot, key) in segments.iter_mut().zip(keys) {
        *slot = by_point[(key & u32::MAX as u64) as usize];
    }
}

/// A stable counting sort of items into bands of rows: each `(item, first band,
/// last band)` goes to every band of its span, in the order given. Returns the
/// items band by band and where each band starts (bands + 1 entries).
fn bin_by_band<T: Copy + Default>(
    bands: usize,
    items: impl Iterator<Item = (T, usize, usize)> + Clone,
) -> (Vec<T>, Vec<usize>) {
    let mut starts = vec![0usize; bands + 1];
    for (_, first, last) in items.clone() {
        for band in first..=last {
            starts[band + 1] += 1;
        }
    }
    for b in 0..bands {
        starts[b + 1] += starts[b];
    }
    let mut fill = starts.clone();
    let mut binned = vec![T::default(); starts[bands]];
    for (item, first, last) in items {
        for band in first..=last {
            binned[fill[band]] = item;
            fill[band] += 1;
        }
    }
    (binned, starts)
}

/// Where a band finds the skin: the screen bounds it can appear in, and its
/// triangles by band (None: trace a ray per pixel centre instead).
#[derive(Clone, Copy)]
struct SkinView<'a> {
    bounds: (Vec2, Vec2),
    bins: Option<&'a skin::TriangleBins>,
}

/// What the pixel centres of `band` see of the skin, into `out` (the band's
/// pixels, row-major). Returns (rays traced, triangle tests).
fn skin_band(
    scene: &Scene,
    accel: &SceneAccel,
    rays: &crate::scene::camera::CameraRays,
    skin: SkinView<'_>,
    band: u32,
    out: &mut [Centre],
) -> (u64, u64) {
    let w = rays.width as usize;
    let y0 = band * BAND_ROWS;
    // Row by row: a pixel's (x, y) from its index would cost two divisions each.
    for (r, row) in out.chunks_mut(w).enumerate() {
        let y = (y0 + r as u32) as f32 + 0.5;
        for (x, slot) in row.iter_mut().enumerate() {
            *slot = (rays.direction(x as f32 + 0.5, y), None);
        }
    }
    match (skin.bins, scene.skin.as_ref()) {
        (Some(bins), Some(mesh)) => (0, bins.band_hits(mesh, rays, band, out)),
        _ => {
            let mut traced = 0;
            let (lo, hi) = skin.bounds;
            for (r, row) in out.chunks_mut(w).enumerate() {
                let y = (y0 + r as u32) as f32 + 0.5;
                for (x, (dir, hit)) in row.iter_mut().enumerate() {
                    let c = Vec2::new(x as f32 + 0.5, y);
                    if c.cmplt(lo).any() || c.cmpgt(hi).any() {
                        continue;
                    }
                    traced += 1;
                    *hit = accel.skin_closest(rays.origin, *dir);
                }
            }
            (traced, 0)
        }
    }
}

/// How a band composites: the overlap rule, and whether hidden segments are culled.
#[derive(Clone, Copy)]
struct How {
    overlap: Overlap,
    cull_hidden: bool,
}

/// What one band rasterises: its segments (nearest first), the projected points,
/// and the skin's distance per pixel and farthest per tile of its rows.
struct BandInput<'a> {
    band: u32,
    segments: &'a [BandSegment],
    screen: &'a [ScreenPoint],
    skin_t: &'a [f32],
    skin_far: &'a [f32],
}

fn rasterise_band(
    rays: &crate::scene::camera::CameraRays,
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

    // Per pixel, the union of the masks taken so far and the farthest of their
    // depths: once the union is full, a segment wholly farther than all of them is
    // hidden there (compositing would stop before it), so it is not a candidate.
    // Segments arrive nearest first, so most hidden ones are caught.
    let mut taken = vec![0u64; pixels];
    let mut farthest = vec![0.0f32; pixels];
    // Per pixel, the depth beyond which it is hidden: its skin's, and once its
    // mask is full the nearer of that and the fur's farthest. One load a visit.
    let mut hide = skin_t.to_vec();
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
    // depth, mask and exact area.
    let mut cands: Vec<Candidate> = Vec::with_capacity(4 * segments.len());
    // Whether a segment is beyond every tile its columns reach (`tile_hide` only
    // ever comes nearer, so a segment found hidden stays hidden).
    let tiles_hide = |tile_hide: &[f32], seg: &BandSegment| {
        let (xa, xb) = seg.columns;
        hidden_over_tiles(tile_hide, xa as usize, xb as usize, seg.nearest)
    };
    // A band meets its segments in no order of theirs, so each one's points are
    // a cache miss: they are read for a run of segments at a time, in a loop of
    // loads alone that keeps many misses in flight, before the run is drawn.
    const RUN: usize = 32;
    let mut ends = [None; RUN];
    for (run, run_segments) in segments.chunks(RUN).enumerate() {
        for (slot, seg) in ends.iter_mut().zip(run_segments) {
            let i = seg.point as usize;
            *slot = (!tiles_hide(&tile_hide, seg)).then(|| (screen[i], screen[i + 1]));
        }
        for (j, seg) in run_segments.iter().enumerate() {
            let segment = run * RUN + j;
            let Some((a, b)) = ends[j] else {
                continue;
            };
            if tiles_hide(&tile_hide, seg) {
                continue;
            }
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
            let sides = piece.footprint.sides();
            let owned = piece.owned_columns();
            for y in ya..=yb as u32 {
                let line = ((y - y0) * w) as usize;
                let (xa, xb) = sides.columns(y as f32, xa, xb as u32);
                let (xa, xb) = owned.columns(y as f32, xa, xb);
                for x in xa..=xb {
                    let k = line + x as usize;
                    if nearest > hide[k] {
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
                    if depth > hide[k] {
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
                    if taken[k] != u64::MAX {
                        taken[k] |= mask;
                        farthest[k] = farthest[k].max(depth);
                        if cull_hidden && taken[k] == u64::MAX {
                            hide[k] = hide[k].min(farthest[k]);
                            let t = x as usize / TILE;
                            tile_open[t] -= 1;
                            if tile_open[t] == 0 {
                                tile_hide[t] = tile_hidden_beyond(&hide, w as usize, t);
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
                    cands.push(Candidate {
                        mask,
                        pixel: k as u32,
                        depth,
                        segment: segment as u32,
                        s,
                        coverage,
                    });
                }
            }
        }
    }
    // By pixel (counting sort), then front to back within each pixel; ties go by
    // segment, so the order never depends on threads.
    let mut first = vec![0u32; pixels + 1];
    for c in &cands {
        first[c.pixel as usize + 1] += 1;
    }
    for k in 0..pixels {
        first[k + 1] += first[k];
    }
    let mut sorted = vec![
        Candidate {
            mask: 0,
            pixel: 0,
            depth: 0.0,
            segment: 0,
            s: 0.0,
            coverage: 0.0,
        };
        cands.len()
    ];
    let mut fill = first.clone();
    for c in &cands {
        let slot = &mut fill[c.pixel as usize];
        sorted[*slot as usize] = *c;
        *slot += 1;
    }
    drop(cands);

    let mut counts = vec![0u32; pixels];
    // At most one fragment per candidate, and one behind the hair per pixel.
    let mut out = Vec::with_capacity(sorted.len() + pixels);
    for (k, count) in counts.iter_mut().enumerate() {
        let start = out.len();
        let list = &mut sorted[first[k] as usize..first[k + 1] as usize];
        list.sort_unstable_by_key(|c| (c.depth.to_bits(), c.segment));
        let mut total = 0.0f32;
        let mut taken = 0u64;
        let mut kept = 0;
        for c in list.iter() {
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
            let segment = &segments[c.segment as usize];
            out.push(Pending {
                weight,
                s: c.s,
                point: segment.point,
                strand: segment.strand,
            });
        }
        if kept == MAX_FRAGMENTS && total < OPAQUE {
            stats.capped_pixels += 1;
        }
        stats.hair_fragments += kept as u64;
        let rest = 1.0 - total;
        if rest > 1e-6 {
            out.push(Pending {
                weight: rest,
                s: 0.0,
                point: (y0 * w) + k as u32,
                strand: u32::MAX,
            });
        }
        *count = (out.len() - start) as u32;
    }
    (counts, out, stats)
}

/// The depth beyond which everything in tile `t` of a band is hidden, given
/// each of its pixels' (`hide`, rows of `w`): the farthest of those.
fn tile_hidden_beyond(hide: &[f32], w: usize, t: usize) -> f32 {
    let columns = t * TILE..(t * TILE + TILE).min(w);
    let mut beyond = f32::NEG_INFINITY;
    for row in hide.chunks(w) {
        for &h in &row[columns.clone()] {
            beyond = beyond.max(h);
        }
    }
    beyond
}

/// Where on the image the skin can appear: its bounding box's projection, padded
/// by a pixel (everything when a corner is behind the camera; nothing without skin).
fn screen_bounds(
    skin: Option<&crate::scene::TriMesh>,
    rays: &crate::scene::camera::CameraRays,
) -> (Vec2, Vec2) {
    let Some(mesh) = skin.filter(|m| !m.positions.is_empty()) else {
        return (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    };
    let (mut lo3, mut hi3) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in &mesh.positions {
        lo3 = lo3.min(*p);
        hi3 = hi3.max(*p);
    }
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    for k in 0..8 {
        let corner = Vec3::new(
            if k & 1 == 0 { lo3.x } else { hi3.x },
            if k & 2 == 0 { lo3.y } else { hi3.y },
            if k & 4 == 0 { lo3.z } else { hi3.z },
        );
        match rays.project(corner) {
            Some((x, y)) if rays.view_depth(corner) > 0.0 => {
                lo = lo.min(Vec2::new(x, y));
                hi = hi.max(Vec2::new(x, y));
            }
            _ => return (Vec2::splat(f32::NEG_INFINITY), Vec2::splat(f32::INFINITY)),
        }
    }
    (lo - Vec2::ONE, hi + Vec2::ONE)
}

/// The fragment a candidate becomes: the point on the strand's camera-facing side
/// nearest the pixel centre, facing the camera (as cache nodes are gathered).
fn hair_fragment(scene: &Scene, rays: &crate::scene::camera::CameraRays, p: Pending) -> Fragment {
    let Pending {
        weight,
        s,
        point,
        strand,
    } = p;
    let fur = &scene.fur;
    let i = point as usize;
    let (a, b) = (fur.points[i], fur.points[i + 1]);
    let tangent = (b - a).try_normalize().unwrap_or(Vec3::Y);
    let axis_point = a.lerp(b, s);
    let radius = fur.radii[i] + s * (fur.radii[i + 1] - fur.radii[i]);
    let to_eye = rays.origin - axis_point;
    let normal = (to_eye - tangent * to_eye.dot(tangent))
        .try_normalize()
        .unwrap_or_else(|| tangent.any_orthonormal_vector());
    let position = axis_point + normal * radius;
    let view = position - rays.origin;
    let distance = view.length();
    Fragment {
        kind: FragmentKind::Strand,
        weight,
        distance,
        view_dir: view / distance,
        surface: SurfaceHit {
            position,
            normal,
            tangent,
            strand,
            strand_t: fur.arc_t[i] + s * (fur.arc_t[i + 1] - fur.arc_t[i]),
            radius,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::scene::fur::Fur;
    use crate::scene::Camera;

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

    #[test]
    fn only_gentle_bends_join_segments_into_one_ribbon() {
        let at = |x: f32, y: f32| ScreenPoint {
            p: Vec2::new(x, y),
            inv_z: 0.25,
            radius_px: 0.5,
            joint: None,
        };
        let bend = |deg: f32| {
            let t = deg.to_radians();
            vec![
                at(0.0, 0.0),
                at(10.0, 0.0),
                at(10.0 + 10.0 * t.cos(), 10.0 * t.sin()),
            ]
        };
        assert!(joint(&bend(20.0), &(0..3), 1).is_some());
        assert!(joint(&bend(40.0), &(0..3), 1).is_none());
        // A strand's own ends are never joints.
        assert!(joint(&bend(0.0), &(0..3), 0).is_none());
        assert!(joint(&bend(0.0), &(0..3), 2).is_none());
        // Nor is a point behind the camera, or one of no width.
        let mut behind = bend(0.0);
        behind[2].inv_z = 0.0;
        assert!(joint(&behind, &(0..3), 1).is_none());
        let mut pointed = bend(0.0);
        pointed[1].radius_px = 0.0;
        assert!(joint(&pointed, &(0..3), 1).is_none());
    }

    #[test]
    fn a_bands_segments_sort_nearest_first_with_ties_by_point() {
        // Distances from a few values, so ties are common; negatives (the eye
        // inside a strand's radius) all count as 0.
        let mut rng = Rng::new(9);
        let values = [-0.3, -0.0, 0.0, 0.5, 1.25, 1.25, 7.0];
        let mut segments: Vec<BandSegment> = (0..5000)
            .map(|n| BandSegment {
                point: 3 * n + (rng.next_f32() * 3.0) as u32,
                strand: n,
                nearest: values[(rng.next_f32() * values.len() as f32) as usize % values.len()],
                columns: (0, 0),
            })
            .collect();
        let mut want = segments.clone();
        let clamped = |d: f32| if d > 0.0 { d } else { 0.0 };
        want.sort_by(|a, b| {
            (clamped(a.nearest), a.point)
                .partial_cmp(&(clamped(b.nearest), b.point))
                .expect("no NaN")
        });
        sort_by_nearest(&mut segments);
        let key = |s: &BandSegment| (s.nearest.to_bits(), s.point, s.strand);
        assert!(segments.iter().map(key).eq(want.iter().map(key)));
    }
}
