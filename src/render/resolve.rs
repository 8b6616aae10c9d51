//! Resolve (docs/design.md step 5): the running sums, read through the cache where a
//! strand's lobe is cached, become pixels; the environment fills what no surface
//! covers.

use glam::Vec3;
use rayon::prelude::*;

use std::time::Instant;

use super::image::Image;
use super::passes::FragmentSums;
use super::primary::{Fragment, FragmentKind, PrimaryFrame};
use super::{aov, Aov, Renderer};
use crate::cache::{CacheLayout, CacheLobe, Taps};
use crate::scene::Scene;
use crate::shading::Look;

/// Where every fragment reads each lobe of the cache (computed once per layout).
pub fn fragment_taps(frame: &PrimaryFrame, layout: &CacheLayout) -> Vec<[Taps; 2]> {
    frame
        .fragments
        .par_iter()
        .map(|f| match f.kind {
            FragmentKind::Strand => {
                let (s, t) = (f.surface.strand, f.surface.strand_t);
                [
                    layout.taps(s, CacheLobe::Diffuse, t),
                    layout.taps(s, CacheLobe::Specular, t),
                ]
            }
            _ => [Taps::NONE; 2],
        })
        .collect()
}

/// Pixels from the running sums: k_d·tint·D + k_s·S on hair (D and S read from the
/// cache where the strand's lobe is cached, else from the hit's own sums),
/// albedo·E on skin, the environment behind.
pub fn resolve(
    scene: &Scene,
    look: &Look,
    frame: &PrimaryFrame,
    layout: &CacheLayout,
    taps: &[[Taps; 2]],
    sums: &[FragmentSums],
    background: &[Vec3],
) -> Image {
    let pixels: Vec<Vec3> = (0..frame.pixel_count())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let start = frame.first[i] as usize;
            let end = frame.first[i + 1] as usize;
            let shaded: Vec3 = frame
                .pixel(i)
                .iter()
                .zip(&sums[start..end])
                .zip(&taps[start..end])
                .filter(|((f, _), _)| f.kind != FragmentKind::Background)
                .map(|((f, s), t)| {
                    let read = |lobe: CacheLobe| layout.read_taps(lobe, &t[lobe as usize]);
                    radiance(scene, look, f, s, read) * f.weight
                })
                .sum();
            background[i] + shaded
        })
        .collect();
    Image {
        width: frame.width,
        height: frame.height,
        pixels,
    }
}

/// Per pixel, the weighted environment seen by its background fragments: it depends
/// on visibility alone, so `resolve` reads it instead of looking the map up again.
pub fn background_pixels(scene: &Scene, frame: &PrimaryFrame) -> Vec<Vec3> {
    (0..frame.pixel_count())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            frame
                .pixel(i)
                .iter()
                .filter(|f| f.kind == FragmentKind::Background)
                .map(|f| {
                    scene
                        .environment
                        .radiance(f.view_dir(scene.camera.position))
                        * f.weight
                })
                .sum()
        })
        .collect()
}

/// Radiance of one fragment towards the camera, reading the cache at the hit.
pub fn fragment_radiance(
    scene: &Scene,
    look: &Look,
    layout: &CacheLayout,
    f: &Fragment,
    s: &FragmentSums,
) -> Vec3 {
    let read = |lobe| layout.read(f.surface.strand, lobe, f.surface.strand_t);
    radiance(scene, look, f, s, read)
}

#[inline]
fn radiance(
    scene: &Scene,
    look: &Look,
    f: &Fragment,
    s: &FragmentSums,
    read: impl Fn(CacheLobe) -> Option<Vec3>,
) -> Vec3 {
    match f.kind {
        FragmentKind::Background => scene
            .environment
            .radiance(f.view_dir(scene.camera.position)),
        FragmentKind::Skin => fragment_paths(scene, look, f, s, read)[2],
        FragmentKind::Strand => {
            let [diffuse, specular, _] = fragment_paths(scene, look, f, s, read);
            diffuse + specular
        }
    }
}

/// A surface fragment's light towards the camera by path: hair diffuse (k_d times
/// the strand's tint times the diffuse lobe), hair specular (k_s times the specular
/// lobe), skin (albedo times its Lambert gather); zero for the background. The
/// cache is read where `read` has a value, the hit's own sums otherwise.
#[inline]
pub fn fragment_paths(
    scene: &Scene,
    look: &Look,
    f: &Fragment,
    s: &FragmentSums,
    read: impl Fn(CacheLobe) -> Option<Vec3>,
) -> [Vec3; 3] {
    match f.kind {
        FragmentKind::Background => [Vec3::ZERO; 3],
        FragmentKind::Skin => [Vec3::ZERO, Vec3::ZERO, look.skin_color * s.diffuse.mean()],
        FragmentKind::Strand => {
            let tint = scene.fur.colors[f.surface.strand as usize];
            let specular = if look.specular > 0.0 {
                look.specular * read(CacheLobe::Specular).unwrap_or_else(|| s.specular.mean())
            } else {
                Vec3::ZERO
            };
            let diffuse = read(CacheLobe::Diffuse).unwrap_or_else(|| s.diffuse.mean());
            [look.hair_color * tint * diffuse, specular, Vec3::ZERO]
        }
    }
}

impl Renderer {
    /// The image from the passes run so far.
    pub fn resolve(&mut self) -> &Image {
        self.ensure_layout();
        let Renderer {
            scene,
            look,
            settings,
            accel,
            frame,
            cache,
            sums,
            image,
            stats,
            ..
        } = self;
        image.get_or_insert_with(|| {
            let background = &mut frame.background;
            let Some(frame) = frame.primary.as_ref() else {
                return Image::new(scene.camera.width, scene.camera.height);
            };
            let empty = CacheLayout::default();
            let layout = cache.layout.as_ref().unwrap_or(&empty);
            let taps = &mut cache.taps;
            let t = Instant::now();
            let (img, stage) = match settings.aov {
                Aov::Beauty => match look.model {
                    crate::shading::Model::ConeShell => {
                        if sums.len() != frame.fragments.len() {
                            *sums = vec![FragmentSums::default(); frame.fragments.len()];
                        }
                        if taps.len() != frame.fragments.len() {
                            *taps = fragment_taps(frame, layout);
                        }
                        if background.len() != frame.pixel_count() {
                            *background = background_pixels(scene, frame);
                        }
                        (
                            resolve(scene, look, frame, layout, taps, sums, background),
                            "resolve",
                        )
                    }
                    crate::shading::Model::KajiyaKay => (
                        aov::point_lit_beauty(scene, look, frame, glam::Vec3::ZERO),
                        "shade",
                    ),
                },
                Aov::Coverage => (aov::coverage(frame), "coverage"),
                Aov::Depth => (aov::depth(frame, scene.camera.position), "depth"),
                Aov::Tangent => (aov::tangent(frame), "tangent"),
                Aov::Ao => {
                    let (img, rays) = aov::ambient_occlusion(
                        scene,
                        accel,
                        frame,
                        settings.ao_samples,
                        settings.seed,
                    );
                    stats.rays.ao += rays;
                    (img, "ao")
                }
            };
            stats.time(stage, t.elapsed().as_secs_f64());
            img
        })
    }
}
