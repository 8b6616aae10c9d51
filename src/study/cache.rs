//! What the reflection cache costs in error and saves in rays: cache on and cache
//! off at the same pass count, both scored against a converged cache-off image
//! (same primary visibility, its own gather seed so its noise is independent).

use std::time::Instant;

use crate::render::{metrics, Image, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::{Look, Model};

#[derive(Clone, Debug, PartialEq)]
pub struct StudyRow {
    pub label: String,
    pub passes: u32,
    pub wall_secs: f64,
    pub gather_rays: u64,
    /// rRMSE of luminance against the reference over fully covered pixels.
    pub rrmse: f64,
}

pub struct CacheStudy {
    pub rows: Vec<StudyRow>,
    pub reference_passes: u32,
    /// rRMSE between two independent half-budget references: the reference's own
    /// noise is about this over √2 (it averages both halves' worth of rays).
    pub reference_noise: f64,
    pub images: Vec<(String, Image)>,
}

pub fn cache_study(
    scene: &Scene,
    look: &Look,
    settings: &RenderSettings,
    reference_passes: u32,
) -> CacheStudy {
    let mut look = look.clone();
    look.model = Model::ConeShell;
    let mut on = settings.clone();
    on.cache.enabled = true;
    let mut off = settings.clone();
    off.cache.enabled = false;
    let mut renderer = Renderer::new(scene.clone(), look.clone(), on.clone());
    let coverage = renderer.coverage();
    let mask = |i: usize| coverage.pixels[i].x > 0.999;

    let mut run = |s: &RenderSettings| -> (Image, f64, u64) {
        renderer.update(look.clone(), s.clone());
        let before = renderer.stats().rays.gather();
        let t = Instant::now();
        let img = renderer.render().clone();
        (
            img,
            t.elapsed().as_secs_f64(),
            renderer.stats().rays.gather() - before,
        )
    };
    let half = (reference_passes / 2).max(1);
    let reference_settings = |seed_offset: u64, passes: u32| RenderSettings {
        passes,
        gather_seed: settings.gather_seed.wrapping_add(seed_offset),
        ..off.clone()
    };
    let (ref_a, _, _) = run(&reference_settings(1_000_003, half));
    let (ref_b, _, _) = run(&reference_settings(2_000_003, half));
    let reference = Image::mean_of(&ref_a, &ref_b);
    let reference_noise = metrics::relative_rmse(&ref_a, &ref_b, mask);

    let mut rows = Vec::new();
    let mut images = Vec::new();
    for (label, s) in [("cache off", &off), ("cache on", &on)] {
        let (img, wall_secs, gather_rays) = run(s);
        rows.push(StudyRow {
            label: label.into(),
            passes: s.passes,
            wall_secs,
            gather_rays,
            rrmse: metrics::relative_rmse(&img, &reference, mask),
        });
        images.push((label.to_string(), img));
    }
    images.push(("reference".into(), reference));
    CacheStudy {
        rows,
        reference_passes: 2 * half,
        reference_noise,
        images,
    }
}
