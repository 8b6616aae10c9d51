//! The primary pass (DESIGN.md step 2): per pixel, a short list of weighted fragments.
//! Ray-traced stratified sub-pixel samples give one fragment per sample with weight
//! 1/samples; everything downstream reads fragments only, so a coverage rasteriser
//! can produce fractional weights instead and plug in unchanged.
//! Depends on camera, geometry, resolution and pixel samples only.

use glam::Vec3;
use rayon::prelude::*;

use crate::accel::{SceneAccel, SurfaceHit};
use crate::cache::Visible;
use crate::rng::Rng;
use crate::scene::Scene;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FragmentKind {
    Background,
    Skin,
    Strand,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fragment {
    pub kind: FragmentKind,
    pub weight: f32,
    /// Distance from the camera along the ray (infinite for background).
    pub distance: f32,
    /// Unit direction of the camera ray (camera → point).
    pub view_dir: Vec3,
    pub surface: SurfaceHit,
}

/// Fragments of every pixel: pixel i owns `fragments[first[i] .. first[i + 1]]`.
#[derive(Clone, Debug)]
pub struct PrimaryFrame {
    pub width: u32,
    pub height: u32,
    pub first: Vec<u32>,
    pub fragments: Vec<Fragment>,
}

impl PrimaryFrame {
    pub fn pixel(&self, i: usize) -> &[Fragment] {
        &self.fragments[self.first[i] as usize..self.first[i + 1] as usize]
    }

    pub fn pixel_count(&self) -> usize {
        self.first.len() - 1
    }
}

/// Traces `spp` stratified camera rays per pixel. Rows run in parallel; each pixel
/// draws from its own stream, so the result is the same for any thread count.
pub fn trace(scene: &Scene, accel: &SceneAccel, spp: u32, seed: u64) -> PrimaryFrame {
    let rays = scene.camera.rays();
    let (w, h) = (rays.width, rays.height);
    let weight = 1.0 / spp as f32;
    let skin = scene.skin.as_ref();
    let rows: Vec<Vec<Fragment>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut row = Vec::with_capacity((w * spp) as usize);
            let mut offsets = Vec::with_capacity(spp as usize);
            for x in 0..w {
                let pixel = (y * w + x) as u64;
                let mut rng = Rng::for_item(seed, pixel, 0x9121_u64, 0);
                crate::rng::stratified_2d(spp, &mut rng, &mut offsets);
                for &(ox, oy) in &offsets {
                    let dir = rays.direction(x as f32 + ox, y as f32 + oy);
                    let frag = match accel.closest(rays.origin, dir, 0.0, f32::INFINITY) {
                        Some(hit) => {
                            let surface = accel.surface(&hit, rays.origin, dir, &scene.fur, skin);
                            Fragment {
                                kind: match hit {
                                    crate::accel::Hit::Strand { .. } => FragmentKind::Strand,
                                    crate::accel::Hit::Skin { .. } => FragmentKind::Skin,
                                },
                                weight,
                                distance: hit.t(),
                                view_dir: dir,
                                surface,
                            }
                        }
                        None => Fragment {
                            kind: FragmentKind::Background,
                            weight,
                            distance: f32::INFINITY,
                            view_dir: dir,
                            surface: SurfaceHit::NONE,
                        },
                    };
                    row.push(frag);
                }
            }
            row
        })
        .collect();
    let fragments: Vec<Fragment> = rows.into_iter().flatten().collect();
    PrimaryFrame {
        width: w,
        height: h,
        first: (0..=(w * h)).map(|i| i * spp).collect(),
        fragments,
    }
}

/// The strands with at least one fragment and the t of each hit: what the cache
/// lays out nodes for.
pub fn visible_strands(frame: &PrimaryFrame) -> Visible {
    Visible::from_hits(
        frame
            .fragments
            .par_iter()
            .filter(|f| f.kind == FragmentKind::Strand)
            .map(|f| (f.surface.strand, f.surface.strand_t))
            .collect(),
    )
}
