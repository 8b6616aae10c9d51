//! Camera animation (orbit and dolly) and the flicker figure that shows what the
//! cache's fixed lattices buy over nodes placed per frame.
//!
//! Flicker is measured on the fur held still: frame k's visibility is resolved twice,
//! once with frame k's cache and once with frame k − 1's, and the figure is the mean
//! absolute luminance difference over the pixels whose every hair fragment reads
//! cached shading in both frames. The fur in the image does not move between the
//! two, so the difference is the change of shading alone: what a viewer sees as
//! popping. (Raw consecutive frames are reported too; on fur thinner than a pixel they
//! are dominated by visibility moving, which the cache does not touch.)

use glam::Vec3;

use crate::cache::{CacheLayout, CacheLobe};
use crate::render::metrics::luminance;
use crate::render::passes::FragmentSums;
use crate::render::primary::{FragmentKind, PrimaryFrame};
use crate::render::resolve::fragment_radiance;
use crate::render::{Image, Renderer};
use crate::scene::{CameraMove, Scene};
use crate::shading::Look;

/// Flicker between two consecutive frames.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Flicker {
    /// Mean |ΔY| of shading at fixed visibility over the pixels that qualify.
    pub shading_abs: f64,
    /// The same, over the mean luminance of those pixels.
    pub shading_rel: f64,
    /// Pixels that qualified.
    pub pixels: usize,
    /// Mean |ΔY| of the raw consecutive frames over pixels with coverage.
    pub raw_abs: f64,
}

/// Frame k's shading flicker against frame k − 1's cache (see the module note).
pub fn shading_flicker(
    scene: &Scene,
    look: &Look,
    frame: &PrimaryFrame,
    sums: &[FragmentSums],
    current: &CacheLayout,
    previous: &CacheLayout,
) -> (f64, f64, usize) {
    let lobes: Vec<CacheLobe> = CacheLobe::BOTH
        .into_iter()
        .filter(|&l| !current.lobe(l).nodes.is_empty())
        .collect();
    let (mut diff, mut sum, mut n) = (0.0f64, 0.0f64, 0usize);
    for i in 0..frame.pixel_count() {
        let frags = frame.pixel(i);
        let start = frame.first[i] as usize;
        let mut has_hair = false;
        let qualifies = frags.iter().all(|f| match f.kind {
            FragmentKind::Strand => {
                has_hair = true;
                let (strand, t) = (f.surface.strand, f.surface.strand_t);
                lobes.iter().all(|&l| {
                    current.read(strand, l, t).is_some() && previous.read(strand, l, t).is_some()
                })
            }
            _ => true,
        });
        if !(qualifies && has_hair) {
            continue;
        }
        let (mut now, mut before) = (Vec3::ZERO, Vec3::ZERO);
        for (f, s) in frags.iter().zip(&sums[start..]) {
            now += f.weight * fragment_radiance(scene, look, current, f, s);
            before += f.weight * fragment_radiance(scene, look, previous, f, s);
        }
        let (a, b) = (luminance(now), luminance(before));
        diff += (a - b).abs();
        sum += a;
        n += 1;
    }
    if n == 0 {
        return (0.0, 0.0, 0);
    }
    let mean_abs = diff / n as f64;
    let mean = sum / n as f64;
    (mean_abs, if mean > 0.0 { mean_abs / mean } else { 0.0 }, n)
}

/// Mean |ΔY| between two images over pixels where `mask` is true.
pub fn raw_difference(
    a: &crate::render::Image,
    b: &crate::render::Image,
    mask: impl Fn(usize) -> bool,
) -> f64 {
    let (mut d, mut n) = (0.0f64, 0usize);
    for (i, (x, y)) in a.pixels.iter().zip(&b.pixels).enumerate() {
        if mask(i) {
            d += (luminance(*x) - luminance(*y)).abs();
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        d / n as f64
    }
}

/// Renders every frame of `mv` with `renderer` (BVHs built once; primary, cache and
/// gathering redone per frame), calling `each` with the frame's linear image and,
/// from the second frame on, its flicker against the frame before, and the
/// renderer's running stats.
pub fn animate<E>(
    renderer: &mut Renderer,
    mv: CameraMove,
    mut each: impl FnMut(u32, &Image, Option<Flicker>, &crate::render::Stats) -> Result<(), E>,
) -> Result<Vec<Flicker>, E> {
    let base = renderer.scene.camera.clone();
    let mut previous: Option<(CacheLayout, Image, Image)> = None;
    let mut figures = Vec::new();
    for k in 0..mv.frames {
        renderer.set_camera(mv.camera(&base, k));
        let image = renderer.render().clone();
        let coverage = renderer.coverage();
        let layout = renderer
            .shading_state()
            .map(|(_, l, _)| l.clone())
            .unwrap_or_default();
        let flicker = previous
            .as_ref()
            .and_then(|(prev_layout, prev_image, prev_cov)| {
                let (frame, current, sums) = renderer.shading_state()?;
                let (shading_abs, shading_rel, pixels) = shading_flicker(
                    &renderer.scene,
                    &renderer.look,
                    frame,
                    sums,
                    current,
                    prev_layout,
                );
                let raw_abs = raw_difference(&image, prev_image, |i| {
                    coverage.pixels[i].x > 0.0 && prev_cov.pixels[i].x > 0.0
                });
                Some(Flicker {
                    shading_abs,
                    shading_rel,
                    pixels,
                    raw_abs,
                })
            });
        if let Some(f) = flicker {
            figures.push(f);
        }
        each(k, &image, flicker, renderer.stats())?;
        previous = Some((layout, image, coverage));
    }
    Ok(figures)
}

/// Mean of a flicker figure over an animation's frame pairs.
pub fn mean_flicker(figures: &[Flicker]) -> Flicker {
    let n = figures.len().max(1) as f64;
    Flicker {
        shading_abs: figures.iter().map(|f| f.shading_abs).sum::<f64>() / n,
        shading_rel: figures.iter().map(|f| f.shading_rel).sum::<f64>() / n,
        pixels: figures.iter().map(|f| f.pixels).sum::<usize>() / figures.len().max(1),
        raw_abs: figures.iter().map(|f| f.raw_abs).sum::<f64>() / n,
    }
}
