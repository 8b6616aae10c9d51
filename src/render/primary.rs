//! The primary pass (docs/design.md step 2): per pixel, a short list of weighted fragments.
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

/// What a pixel sees in one of its parts. Its view direction and distance are
/// not kept but follow from its position and the eye (`view_dir`, `distance`):
/// a paper.toml frame holds a million fragments, written once and read by every
/// pass, and the two took 16 of their 72 bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fragment {
    pub kind: FragmentKind,
    pub weight: f32,
    /// The hair or skin point seen. For background, `surface.position` is the
    /// unit direction of the camera ray (a point at infinity) and the rest
    /// `SurfaceHit::NONE`.
    pub surface: SurfaceHit,
}

impl Fragment {
    /// A background fragment, seen along the unit direction `dir`.
    pub fn background(weight: f32, dir: Vec3) -> Self {
        Self {
            kind: FragmentKind::Background,
            weight,
            surface: SurfaceHit {
                position: dir,
                ..SurfaceHit::NONE
            },
        }
    }

    /// Unit direction of the camera ray from `eye` (the camera's position)
    /// towards what it sees (any unit vector if that is the eye itself).
    #[inline]
    pub fn view_dir(&self, eye: Vec3) -> Vec3 {
        if self.kind == FragmentKind::Background {
            return self.surface.position;
        }
        let distance = self.distance(eye);
        if distance > 0.0 {
            (self.surface.position - eye) / distance
        } else {
            Vec3::NEG_Z
        }
    }

    /// Distance from `eye` to what it sees (infinite for background).
    #[inline]
    pub fn distance(&self, eye: Vec3) -> f32 {
        match self.kind {
            FragmentKind::Background => f32::INFINITY,
            _ => self.surface.position.distance(eye),
        }
    }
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
                                surface,
                            }
                        }
                        None => Fragment::background(weight, dir),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn strand_at(position: Vec3) -> Fragment {
        Fragment {
            kind: FragmentKind::Strand,
            weight: 1.0,
            surface: SurfaceHit {
                position,
                ..SurfaceHit::NONE
            },
        }
    }

    #[test]
    fn a_hits_view_direction_and_distance_follow_from_the_eye() {
        let eye = Vec3::new(1.0, 2.0, 3.0);
        let f = strand_at(eye + Vec3::new(3.0, 0.0, -4.0));
        assert!((f.distance(eye) - 5.0).abs() < 1e-6);
        let d = f.view_dir(eye);
        assert!((d - Vec3::new(0.6, 0.0, -0.8)).length() < 1e-6, "{d}");
    }

    #[test]
    fn a_background_fragment_keeps_its_direction_at_infinite_distance() {
        let dir = Vec3::new(0.0, 0.6, 0.8);
        let f = Fragment::background(0.5, dir);
        assert_eq!(f.view_dir(Vec3::splat(7.0)), dir);
        assert_eq!(f.distance(Vec3::splat(7.0)), f32::INFINITY);
        assert_eq!(f.surface.strand, u32::MAX);
    }

    #[test]
    fn a_hit_at_the_eye_reads_a_unit_direction_not_nan() {
        let eye = Vec3::new(0.5, -1.0, 2.0);
        let f = strand_at(eye);
        assert_eq!(f.distance(eye), 0.0);
        assert!((f.view_dir(eye).length() - 1.0).abs() < 1e-6);
    }
}
