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
//! The image is cut into bands of rows; segments are binned to the bands their
//! footprint touches, nearest first, and each band is rasterised and resolved on
//! its own, so the work is parallel and the result the same for any thread count.
//! Because a band meets each pixel's fur roughly front to back, it can drop the
//! segments that fur in front already hides whole: on paper.toml 1.34 M candidate
//! pixels instead of 3.43 M, for the same fragments. Memory: the segment order (16
//! bytes per segment on the image, while binning), the bins (8 bytes per segment
//! and band it touches), one band's candidates at a time per thread, and at most
//! `MAX_FRAGMENTS` hair fragments per pixel in the output.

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
    /// Segments with a footprint on the image.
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

/// A segment on the image, for binning: its nearest distance from the eye (as
/// bits), first point, strand and the bands its footprint's rows touch.
#[derive(Clone, Copy, Debug)]
struct Binned {
    nearest_bits: u32,
    point: u32,
    strand: u32,
    bands: (u16, u16),
}

/// A pixel one segment's footprint may cover, before compositing.
#[derive(Clone, Copy, Debug)]
struct Candidate {
    /// The footprint's mask in the pixel (all set where it covers the pixel whole;
    /// none under alpha compositing).
    mask: u64,
    pixel: u32,
    depth: f32,
    /// Index into the band's `Shape`s; the top bit (`INSIDE`) marks a pixel the
    /// footprint covers whole.
    shape: u32,
    /// Fraction along the segment (in 3D) nearest the pixel centre.
    s: f32,
}

const INSIDE: u32 = 1 << 31;

/// One segment's footprint, kept for the pixels compositing reaches.
struct Shape {
    footprint: Footprint,
    edges: footprint::Edges,
    /// Index in `Fur::points` of the segment's first point, and its strand.
    point: u32,
    strand: u32,
}

/// The projection of one segment.
struct Projected {
    footprint: Footprint,
    /// Screen end points and, per end, 1/depth (interpolates linearly on screen).
    p0: Vec2,
    p1: Vec2,
    inv_z0: f32,
    inv_z1: f32,
}

fn project(scene: &Scene, rays: &crate::scene::camera::CameraRays, i: usize) -> Option<Projected> {
    let fur = &scene.fur;
    let (a, b) = (fur.points[i], fur.points[i + 1]);
    let (z0, z1) = (rays.view_depth(a), rays.view_depth(b));
    // Segments reaching behind the camera are left out rather than clipped: fur
    // never straddles the eye in a look-development framing.
    if !(z0 > 1e-6 && z1 > 1e-6) {
        return None;
    }
    let (p0, p1) = (rays.project(a)?, rays.project(b)?);
    let (p0, p1) = (Vec2::new(p0.0, p0.1), Vec2::new(p1.0, p1.1));
    let w0 = fur.radii[i] * rays.focal_px / z0;
    let w1 = fur.radii[i + 1] * rays.focal_px / z1;
    let footprint = Footprint::segment(p0, w0, p1, w1)?;
    Some(Projected {
        footprint,
        p0,
        p1,
        inv_z0: 1.0 / z0,
        inv_z1: 1.0 / z1,
    })
}

/// Rasterises the fur and composites it over one centre ray per pixel.
pub fn rasterise(
    scene: &Scene,
    accel: &SceneAccel,
    overlap: Overlap,
) -> (PrimaryFrame, CoverageStats) {
    rasterise_with(scene, accel, overlap, true)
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
    let rays = scene.camera.rays();
    let (w, h) = (rays.width, rays.height);
    let bands = h.div_ceil(BAND_ROWS) as usize;
    let fur = &scene.fur;

    // Every segment on the image, nearest first: a band then meets each pixel's
    // fur roughly front to back, and stops taking candidates for a pixel once the
    // fur in front of them hides it whole (`rasterise_band`).
    let skin_bounds = screen_bounds(scene.skin.as_ref(), &rays);
    let skin_bins = scene
        .skin
        .as_ref()
        .filter(|_| accel.skin.is_some())
        .and_then(|mesh| skin::TriangleBins::new(mesh, &rays, BAND_ROWS));
    let mut order: Vec<Binned> = (0..fur.strand_count())
        .into_par_iter()
        .fold(Vec::new, |mut order: Vec<Binned>, s| {
            let range = fur.point_range(s);
            for i in range.start..range.end.saturating_sub(1) {
                let Some(p) = project(scene, &rays, i) else {
                    continue;
                };
                let (lo, hi) = p.footprint.bounds();
                if hi.x < 0.0 || hi.y < 0.0 || lo.x >= w as f32 || lo.y >= h as f32 {
                    continue;
                }
                let first = (lo.y.max(0.0) as u32) / BAND_ROWS;
                let last = (hi.y.min(h as f32 - 1.0) as u32) / BAND_ROWS;
                order.push(Binned {
                    // Non-negative, so the bits order as the values do.
                    nearest_bits: nearest(scene, rays.origin, i).max(0.0).to_bits(),
                    point: i as u32,
                    strand: s as u32,
                    bands: (first as u16, last as u16),
                });
            }
            order
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        });
    // A total order (ties by point), so the result never depends on the threads.
    order.par_sort_unstable_by_key(|b| (b.nearest_bits as u64) << 32 | b.point as u64);
    let projected_segments = order.len() as u64;
    // Each band's segments stay nearest first.
    let (bins, starts) = bin_by_band(
        bands,
        order
            .iter()
            .map(|b| ((b.point, b.strand), b.bands.0 as usize, b.bands.1 as usize)),
    );
    drop(order);

    let outputs: Vec<(Vec<u32>, Vec<Fragment>, CoverageStats)> = (0..bands)
        .into_par_iter()
        .map(|band| {
            let segs = &bins[starts[band]..starts[band + 1]];
            let how = How {
                overlap,
                cull_hidden,
            };
            let skin = SkinView {
                bounds: skin_bounds,
                bins: skin_bins.as_ref(),
            };
            rasterise_band(scene, accel, &rays, skin, band as u32, segs, how)
        })
        .collect();

    let mut first = Vec::with_capacity((w * h) as usize + 1);
    let mut stats = CoverageStats {
        segments: projected_segments,
        ..Default::default()
    };
    first.push(0u32);
    // Where each band's fragments start in the frame's list.
    let mut band_start = Vec::with_capacity(outputs.len() + 1);
    band_start.push(0usize);
    for (counts, frags, s) in &outputs {
        for c in counts {
            let next = first[first.len() - 1] + c;
            first.push(next);
        }
        band_start.push(band_start[band_start.len() - 1] + frags.len());
        stats.candidates += s.candidates;
        stats.hair_fragments += s.hair_fragments;
        stats.rays += s.rays;
        stats.skin_triangle_tests += s.skin_triangle_tests;
        stats.capped_pixels += s.capped_pixels;
    }
    // Copied into place in parallel: ~90 MB on paper.toml, which a serial copy
    // (with the page faults of the fresh list) kept one core busy for 60 ms.
    let total = band_start[outputs.len()];
    let mut fragments = Vec::with_capacity(total);
    fragments.par_extend((0..total).into_par_iter().with_min_len(4096).map(|j| {
        let band = band_start.partition_point(|&start| start <= j) - 1;
        outputs[band].1[j - band_start[band]]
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

/// How a band composites: the overlap rule, and whether hidden segments are culled.
#[derive(Clone, Copy)]
struct How {
    overlap: Overlap,
    cull_hidden: bool,
}

fn rasterise_band(
    scene: &Scene,
    accel: &SceneAccel,
    rays: &crate::scene::camera::CameraRays,
    skin: SkinView<'_>,
    band: u32,
    segs: &[(u32, u32)],
    how: How,
) -> (Vec<u32>, Vec<Fragment>, CoverageStats) {
    let How {
        overlap,
        cull_hidden,
    } = how;
    let fur = &scene.fur;
    let w = rays.width;
    let y0 = band * BAND_ROWS;
    let y1 = (y0 + BAND_ROWS).min(rays.height);
    let pixels = ((y1 - y0) * w) as usize;
    let mut stats = CoverageStats::default();

    // Skin first: its depth culls the hair behind it. Only pixels inside the skin's
    // projected bounds can see it.
    let dirs: Vec<Vec3> = (0..pixels)
        .map(|k| {
            let (x, y) = (k as u32 % w, y0 + k as u32 / w);
            rays.direction(x as f32 + 0.5, y as f32 + 0.5)
        })
        .collect();
    let hits: Vec<Option<crate::accel::Hit>> = match (skin.bins, scene.skin.as_ref()) {
        (Some(bins), Some(mesh)) => {
            let (hits, tests) = bins.band_hits(mesh, rays, band, &dirs);
            stats.skin_triangle_tests += tests;
            hits
        }
        _ => (0..pixels)
            .map(|k| {
                let (x, y) = (k as u32 % w, y0 + k as u32 / w);
                let (lo, hi) = skin.bounds;
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                if c.cmplt(lo).any() || c.cmpgt(hi).any() {
                    return None;
                }
                stats.rays += 1;
                accel.skin_closest(rays.origin, dirs[k])
            })
            .collect(),
    };
    let centre: Vec<(Vec3, Option<crate::accel::Hit>)> = dirs.into_iter().zip(hits).collect();

    // The farthest skin each run of TILE columns shows (infinite where a pixel sees
    // none): a segment nearer nowhere than that is behind the skin everywhere.
    const TILE: usize = 8;
    // Skin distance per pixel (infinite where it shows none).
    let skin_t: Vec<f32> = centre
        .iter()
        .map(|(_, hit)| hit.as_ref().map_or(f32::INFINITY, |h| h.t()))
        .collect();
    let mut skin_far = vec![f32::NEG_INFINITY; (w as usize).div_ceil(TILE)];
    for (k, &t) in skin_t.iter().enumerate() {
        let far = &mut skin_far[(k % w as usize) / TILE];
        *far = far.max(t);
    }
    // Per pixel, the union of the masks taken so far and the farthest of their
    // depths: once the union is full, a segment wholly farther than all of them is
    // hidden there (compositing would stop before it), so it is not a candidate.
    // Segments arrive nearest first, so most hidden ones are caught.
    let mut taken = vec![0u64; pixels];
    let mut farthest = vec![0.0f32; pixels];

    // Candidates: every pixel a footprint may touch and is not hidden in, with its
    // depth and mask; exact area waits until compositing reaches them.
    let mut shapes: Vec<Shape> = Vec::new();
    let mut cands: Vec<Candidate> = Vec::new();
    for &(i, strand) in segs {
        let i = i as usize;
        let Some(p) = project(scene, rays, i) else {
            continue;
        };
        let (lo, hi) = p.footprint.bounds();
        let xa = lo.x.floor().max(0.0) as u32;
        let xb = (hi.x.floor() as i64).min(w as i64 - 1);
        let ya = (lo.y.floor().max(y0 as f32)) as u32;
        let yb = (hi.y.floor() as i64).min(y1 as i64 - 1);
        if xb < xa as i64 || yb < ya as i64 {
            continue;
        }
        let (a, b) = (fur.points[i], fur.points[i + 1]);
        let nearest = nearest(scene, rays.origin, i);
        let tiles = &skin_far[xa as usize / TILE..=xb as usize / TILE];
        if tiles.iter().all(|&far| far < nearest) {
            continue;
        }
        let axis = p.p1 - p.p0;
        let len2 = axis.length_squared();
        let edges = p.footprint.edges();
        let shape = shapes.len() as u32;
        for y in ya..=yb as u32 {
            for x in xa..=xb as u32 {
                let (inside, crossing) = match edges.side(x as i32, y as i32) {
                    footprint::PixelSide::Outside => continue,
                    footprint::PixelSide::Inside => (true, 0),
                    footprint::PixelSide::Boundary(crossing) => (false, crossing),
                };
                let k = ((y - y0) * w + x) as usize;
                let hidden = cull_hidden && taken[k] == u64::MAX && nearest > farthest[k];
                if nearest > skin_t[k] || hidden {
                    continue;
                }
                // Where along the segment the pixel centre lies: on screen, then in
                // 3D by perspective (1/z is linear on screen).
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let u = ((c - p.p0).dot(axis) / len2).clamp(0.0, 1.0);
                let inv_z = p.inv_z0 + u * (p.inv_z1 - p.inv_z0);
                let s = (u * p.inv_z1 / inv_z).clamp(0.0, 1.0);
                let depth = (a.lerp(b, s) - rays.origin).length();
                if depth > skin_t[k] {
                    continue;
                }
                let mask = match (inside, overlap) {
                    (true, _) => u64::MAX,
                    (false, Overlap::Masks) => {
                        edges.mask_in_pixel_crossed(x as i32, y as i32, crossing)
                    }
                    (false, Overlap::Alpha) => 0,
                };
                taken[k] |= mask;
                farthest[k] = farthest[k].max(depth);
                cands.push(Candidate {
                    mask,
                    pixel: k as u32,
                    depth,
                    shape: shape | (inside as u32) << 31,
                    s,
                });
            }
        }
        shapes.push(Shape {
            footprint: p.footprint,
            edges,
            point: i as u32,
            strand,
        });
    }
    stats.candidates = cands.len() as u64;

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
            shape: 0,
            s: 0.0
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
    let mut out = Vec::with_capacity(pixels * 2);
    for (k, count) in counts.iter_mut().enumerate() {
        let start = out.len();
        let (x, y) = ((k as u32 % w) as i32, (y0 + k as u32 / w) as i32);
        let list = &mut sorted[first[k] as usize..first[k + 1] as usize];
        list.sort_unstable_by_key(|c| (c.depth.to_bits(), c.shape & !INSIDE));
        let mut total = 0.0f32;
        let mut taken = 0u64;
        let mut kept = 0;
        for c in list.iter() {
            // Once the mask is full, every fragment behind sees nothing free.
            if total >= OPAQUE || kept == MAX_FRAGMENTS || taken == u64::MAX {
                break;
            }
            let shape = &shapes[(c.shape & !INSIDE) as usize];
            let (coverage, mask) = if c.shape & INSIDE != 0 {
                (1.0, u64::MAX)
            } else {
                let coverage = shape.edges.area_in_pixel(&shape.footprint, x, y);
                if coverage <= 0.0 {
                    continue;
                }
                (coverage, c.mask)
            };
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
            out.push(hair_fragment(scene, rays, shape, c.s, weight));
        }
        if kept == MAX_FRAGMENTS && total < OPAQUE {
            stats.capped_pixels += 1;
        }
        stats.hair_fragments += kept as u64;
        let rest = 1.0 - total;
        if rest > 1e-6 {
            let (dir, hit) = &centre[k];
            out.push(match hit {
                Some(hit) => Fragment {
                    kind: FragmentKind::Skin,
                    weight: rest,
                    distance: hit.t(),
                    view_dir: *dir,
                    surface: accel.surface(hit, rays.origin, *dir, fur, scene.skin.as_ref()),
                },
                None => Fragment {
                    kind: FragmentKind::Background,
                    weight: rest,
                    distance: f32::INFINITY,
                    view_dir: *dir,
                    surface: SurfaceHit::NONE,
                },
            });
        }
        *count = (out.len() - start) as u32;
    }
    (counts, out, stats)
}

/// Distance from `p` to the segment from `a` to `b`.
fn distance_to_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(f32::MIN_POSITIVE)).clamp(0.0, 1.0);
    (a + ab * t - p).length()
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
fn hair_fragment(
    scene: &Scene,
    rays: &crate::scene::camera::CameraRays,
    shape: &Shape,
    s: f32,
    weight: f32,
) -> Fragment {
    let fur = &scene.fur;
    let i = shape.point as usize;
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
            strand: shape.strand,
            strand_t: fur.arc_t[i] + s * (fur.arc_t[i + 1] - fur.arc_t[i]),
            radius,
        },
    }
}

/// The nearest a segment's surface comes to `eye`: the distance to its axis less
/// its larger radius. Every point of the segment's footprint lies at least this far.
fn nearest(scene: &Scene, eye: Vec3, i: usize) -> f32 {
    let fur = &scene.fur;
    distance_to_segment(eye, fur.points[i], fur.points[i + 1]) - fur.radii[i].max(fur.radii[i + 1])
}
