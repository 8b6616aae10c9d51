//! The skin through every pixel centre, by rasterising its triangles rather than
//! tracing a ray per pixel: each triangle is binned to the bands of rows its
//! projection touches, and tested, with the ray tracer's own intersection, only
//! against the pixel centres inside its projected bounds that its projected edges
//! do not clearly exclude (`ScreenEdges`). The nearest hit per centre is then the
//! one a traced ray finds (up to which of two triangles a centre exactly on their
//! shared edge reports), at a fraction of the cost: on paper.toml 233 k triangle
//! tests (1.45 M centres in bounds, most skipped by their edges) for 223 k pixels
//! instead of a BVH descent each.

use glam::{Vec2, Vec3};

use rayon::prelude::*;

use super::band::TILE;
use super::{Centre, BAND_ROWS};
use crate::accel::triangle;
use crate::accel::Hit;
use crate::accel::SceneAccel;
use crate::scene::camera::CameraRays;
use crate::scene::{Scene, TriMesh};

/// The skin's triangles by band of rows.
pub struct TriangleBins {
    band_rows: u32,
    /// Triangle indices, band by band.
    triangles: Vec<u32>,
    /// Where each band's triangles start in `triangles` (bands + 1 entries).
    starts: Vec<usize>,
    /// Every vertex on the image (pixels).
    screen: Vec<Vec2>,
}

impl TriangleBins {
    /// None when a vertex lies on or behind the camera plane: its projection is
    /// meaningless there, and the caller traces rays instead.
    pub fn new(mesh: &TriMesh, rays: &CameraRays, band_rows: u32) -> Option<Self> {
        let bands = rays.height.div_ceil(band_rows) as usize;
        // In parallel, as the fur is: serially, one core would wait on the other.
        let projected: Vec<Vec2> = mesh
            .positions
            .par_iter()
            .with_min_len(1 << 12)
            .map(|&p| {
                let depth = rays.view_depth(p);
                if depth.is_nan() || depth <= 1e-6 {
                    return None;
                }
                let (x, y) = rays.project(p)?;
                (x.is_finite() && y.is_finite()).then_some(Vec2::new(x, y))
            })
            .collect::<Option<_>>()?;
        // Each triangle on the image goes to the bands of its rows. A pixel's
        // centre is at +½; a pixel of margin keeps rounding on the safe side.
        const CHUNK: usize = 1 << 12;
        let chunks: Vec<_> = mesh
            .indices
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(chunk, tris)| {
                let mut spans = super::BinChunk::with_capacity(bands, tris.len());
                for (n, tri) in tris.iter().enumerate() {
                    let (lo, hi) = bounds(tri.map(|v| projected[v as usize]));
                    let (left, right, lo, hi) = (lo.x, hi.x, lo.y, hi.y);
                    if hi < -1.0 || lo > rays.height as f32 + 1.0 {
                        continue;
                    }
                    if right < -1.0 || left > rays.width as f32 + 1.0 {
                        continue;
                    }
                    let first = ((lo - 1.0).max(0.0) as u32 / band_rows) as usize;
                    let last = (((hi + 1.0).min(rays.height as f32 - 1.0)).max(0.0) as u32
                        / band_rows) as usize;
                    spans.push((chunk * CHUNK + n) as u32, first, last.min(bands - 1));
                }
                spans
            })
            .collect();
        let (triangles, starts) = super::bin_by_band(&chunks, bands);
        Some(Self {
            band_rows,
            triangles,
            starts,
            screen: projected,
        })
    }

    /// The nearest skin hit through the centre of every pixel of `band`, row-major:
    /// `centres` holds each centre's ray direction and takes its hit (None where
    /// no triangle is hit). Returns the triangle tests made.
    pub fn band_hits(
        &self,
        mesh: &TriMesh,
        rays: &CameraRays,
        band: u32,
        centres: &mut [(Vec3, Option<Hit>)],
    ) -> u64 {
        let w = rays.width;
        let y0 = band * self.band_rows;
        let y1 = (y0 + self.band_rows).min(rays.height);
        let mut tests = 0u64;
        let band = band as usize;
        for &t in &self.triangles[self.starts[band]..self.starts[band + 1]] {
            let tri = mesh.triangle(t as usize);
            let screen = mesh.indices[t as usize].map(|v| self.screen[v as usize]);
            let (lo, hi) = bounds(screen);
            let (lo_x, hi_x, lo_y, hi_y) = (lo.x, hi.x, lo.y, hi.y);
            // Pixels whose centre (x + ½) may lie in the bounds, a pixel of margin
            // either side: the intersection test below decides.
            let xa = (lo_x - 1.5).max(0.0).ceil() as u32;
            let xb = ((hi_x + 0.5).floor() as i64).min(w as i64 - 1);
            let ya = ((lo_y - 1.5).max(y0 as f32).ceil() as u32).max(y0);
            let yb = ((hi_y + 0.5).floor() as i64).min(y1 as i64 - 1);
            if xb < xa as i64 || yb < ya as i64 {
                continue;
            }
            let outside = ScreenEdges::new(screen);
            for y in ya..=yb as u32 {
                let (xa, xb) = outside.columns(y as f32 + 0.5, xa, xb as u32);
                for x in xa..=xb {
                    if outside.misses(Vec2::new(x as f32 + 0.5, y as f32 + 0.5)) {
                        continue;
                    }
                    let (dir, hit) = &mut centres[((y - y0) * w + x) as usize];
                    let best = hit.as_ref().map_or(f32::INFINITY, |h| h.t());
                    tests += 1;
                    if let Some(h) = triangle::intersect(&tri, rays.origin, *dir, 0.0, best) {
                        *hit = Some(Hit::Skin {
                            t: h.t,
                            tri: t,
                            u: h.u,
                            v: h.v,
                        });
                    }
                }
            }
        }
        tests
    }
}

/// The (min, max) corners of a projected triangle's bounding box.
fn bounds(p: [Vec2; 3]) -> (Vec2, Vec2) {
    (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]))
}

/// A projected triangle's edges, to skip the pixel centres it clearly misses
/// before the 3D test: the triangle lies wholly in front of the camera, so a ray
/// through a centre hits it exactly where the centre lies inside its projection.
/// A hundredth of a pixel of slack keeps projection rounding (~1e-4 px) from ever
/// skipping a centre the 3D test would hit; an edge-on projection skips nothing.
struct ScreenEdges {
    /// Per edge, its start and its direction turned to point inside, scaled so
    /// that the edge function reads distance in pixels; None when edge-on.
    edges: Option<[(Vec2, Vec2); 3]>,
}

impl ScreenEdges {
    const SLACK_PX: f32 = 0.01;

    fn new(p: [Vec2; 3]) -> Self {
        let twice_area = (p[1] - p[0]).perp_dot(p[2] - p[0]);
        if twice_area.is_nan() || twice_area.abs() <= 1e-6 {
            return Self { edges: None };
        }
        let sign = twice_area.signum();
        let edge = |i: usize| {
            let d = p[(i + 1) % 3] - p[i];
            let len = d.length();
            (p[i], d * (sign / len))
        };
        Self {
            edges: Some([edge(0), edge(1), edge(2)]),
        }
    }

    /// Of columns `xa..=xb`, those whose centre on the row at height `cy` may
    /// pass `misses`: each edge bounds the row from one side where it crosses it,
    /// loosened by a further hundredth of a pixel for rounding, so `misses` still
    /// decides exactly. Empty as (1, 0).
    #[inline]
    fn columns(&self, cy: f32, xa: u32, xb: u32) -> (u32, u32) {
        let Some(edges) = &self.edges else {
            return (xa, xb);
        };
        let (mut lo, mut hi) = (xa as f32, xb as f32);
        for &(start, dir) in edges {
            // dir.perp_dot(c − start) ≥ −SLACK_PX, solved for c.x on this row.
            let reach = dir.x * (cy - start.y) + Self::SLACK_PX;
            if dir.y.abs() < 0.05 {
                // Within 3° of the row, where dividing by dir.y would magnify
                // rounding past the margin: it bounds nothing here.
                continue;
            }
            // The column whose centre x + ½ is at the bound.
            let x = start.x + reach / dir.y - 0.5;
            if dir.y > 0.0 {
                hi = hi.min((x + Self::SLACK_PX).floor());
            } else {
                lo = lo.max((x - Self::SLACK_PX).ceil());
            }
        }
        // lo and hi start as whole numbers and stay finite (`max` and `min` drop
        // a NaN bound), and a span that is not empty lies in xa..=xb.
        super::footprint::whole_span(lo, hi)
    }

    #[inline]
    fn misses(&self, c: Vec2) -> bool {
        self.edges.is_some_and(|edges| {
            edges
                .iter()
                .any(|&(start, dir)| dir.perp_dot(c - start) < -Self::SLACK_PX)
        })
    }
}

/// What every pixel centre sees without the hair, found band by band in parallel:
/// the skin's depth there culls the hair behind it.
pub(super) struct SkinPass {
    /// Per pixel (row-major), its centre's ray direction and skin hit.
    pub(super) centre: Vec<Centre>,
    /// Per pixel, the skin's view depth (infinite where it shows none).
    pub(super) depth: Vec<f32>,
    /// Per band, per tile of `TILE` columns of its rows, the farthest `depth`: a
    /// segment nearer nowhere than that is behind the skin wherever its bounds
    /// reach there.
    farthest: Vec<f32>,
    /// Tiles across a band (`farthest` holds this many per band).
    tiles_x: usize,
    /// Rays traced (where the triangles could not be projected).
    pub(super) rays_traced: u64,
    /// Triangle tests of the raster.
    pub(super) triangle_tests: u64,
}

impl SkinPass {
    /// `farthest` over the tiles of one band.
    pub(super) fn band_farthest(&self, band: usize) -> &[f32] {
        &self.farthest[band * self.tiles_x..][..self.tiles_x]
    }
}

pub(super) fn skin_pass(scene: &Scene, accel: &SceneAccel, rays: &CameraRays) -> SkinPass {
    let (w, h) = (rays.width, rays.height);
    let bands = h.div_ceil(BAND_ROWS) as usize;
    let band_pixels = (BAND_ROWS * w) as usize;
    let bins = scene
        .skin
        .as_ref()
        .filter(|_| accel.skin.is_some())
        .and_then(|mesh| TriangleBins::new(mesh, rays, BAND_ROWS));
    let view = SkinView {
        bounds: screen_bounds(scene.skin.as_ref(), rays),
        bins: bins.as_ref(),
    };
    let tiles_x = (w as usize).div_ceil(TILE);
    let view_axis = -rays.world_from_camera.z_axis;
    let mut centre: Vec<Centre> = super::par_filled((Vec3::ZERO, None), (w * h) as usize);
    let mut depth = super::par_filled(f32::INFINITY, (w * h) as usize);
    let mut farthest = vec![f32::NEG_INFINITY; tiles_x * bands];
    let (rays_traced, triangle_tests) = centre
        .par_chunks_mut(band_pixels)
        .zip(depth.par_chunks_mut(band_pixels))
        .zip(farthest.par_chunks_mut(tiles_x))
        .enumerate()
        .map(|(band, ((out, depth), far))| {
            let counts = skin_band(scene, accel, rays, view, band as u32, out);
            for (d_row, row) in depth.chunks_mut(w as usize).zip(out.chunks(w as usize)) {
                for (x, (d, (dir, hit))) in d_row.iter_mut().zip(row).enumerate() {
                    *d = hit
                        .as_ref()
                        .map_or(f32::INFINITY, |h| h.t() * dir.dot(view_axis));
                    far[x / TILE] = far[x / TILE].max(*d);
                }
            }
            counts
        })
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    SkinPass {
        centre,
        depth,
        farthest,
        tiles_x,
        rays_traced,
        triangle_tests,
    }
}

/// Where a band finds the skin: the screen bounds it can appear in, and its
/// triangles by band (None: trace a ray per pixel centre instead).
#[derive(Clone, Copy)]
struct SkinView<'a> {
    bounds: (Vec2, Vec2),
    bins: Option<&'a TriangleBins>,
}

/// What the pixel centres of `band` see of the skin, into `out` (the band's
/// pixels, row-major). Returns (rays traced, triangle tests).
fn skin_band(
    scene: &Scene,
    accel: &SceneAccel,
    rays: &CameraRays,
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

/// Where on the image the skin can appear: its bounding box's projection, padded
/// by a pixel (everything when a corner is behind the camera; nothing without skin).
fn screen_bounds(skin: Option<&crate::scene::TriMesh>, rays: &CameraRays) -> (Vec2, Vec2) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;
    use crate::scene::camera::Camera;

    #[test]
    fn the_screen_pretest_and_its_row_spans_never_skip_a_centre_the_ray_hits() {
        let rays = Camera {
            position: Vec3::new(0.0, 0.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 40.0,
            width: 128,
            height: 96,
        }
        .rays();
        let mut rng = Rng::new(3);
        let (mut skipped, mut hits) = (0u32, 0u32);
        for _ in 0..200 {
            let centre = Vec3::new(
                rng.next_f32() * 2.0 - 1.0,
                rng.next_f32() * 2.0 - 1.0,
                rng.next_f32() * 2.0 - 1.0,
            );
            let size = 0.05 + 1.5 * rng.next_f32();
            let tri: [Vec3; 3] = std::array::from_fn(|_| {
                centre
                    + Vec3::new(
                        rng.next_f32() - 0.5,
                        rng.next_f32() - 0.5,
                        rng.next_f32() - 0.5,
                    ) * size
            });
            let screen = tri.map(|v| {
                let (x, y) = rays.project(v).expect("in front of the camera");
                Vec2::new(x, y)
            });
            let edges = ScreenEdges::new(screen);
            for y in 0..rays.height {
                for x in 0..rays.width {
                    let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let dir = rays.direction(c.x, c.y);
                    let hit = triangle::intersect(&tri, rays.origin, dir, 0.0, f32::INFINITY);
                    hits += hit.is_some() as u32;
                    let (xa, xb) = edges.columns(c.y, 0, rays.width - 1);
                    assert!(
                        edges.misses(c) || (xa..=xb).contains(&x),
                        "{tri:?}: centre ({x}, {y}) passes but lies outside its row's columns"
                    );
                    if edges.misses(c) {
                        skipped += 1;
                        assert!(hit.is_none(), "{tri:?}: centre ({x}, {y}) skipped but hit");
                    }
                }
            }
        }
        assert!(
            hits > 1000 && skipped > 100 * hits,
            "{hits} hits, {skipped} skipped"
        );
    }
}
