#![allow(dead_code)]
// Test helpers: a failure here is a failed test, so unwrap is the point.
#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

use furgather::{Aov, Image, Preset, Renderer};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn preset(name: &str) -> Preset {
    Preset::load(&root().join("presets").join(name)).unwrap()
}

/// Shrinks a preset's image (keeping its aspect) and sample count for quick tests.
pub fn shrink(p: &mut Preset, width: u32, spp: u32) {
    let c = &mut p.file.camera;
    let h = ((width as f64) * c.height as f64 / c.width as f64)
        .round()
        .max(1.0) as u32;
    c.width = width;
    c.height = h;
    p.file.render.samples_per_pixel = spp;
    p.validate().unwrap();
}

/// `name` shrunk to `width` px at 2 spp (`shrink`), with `strands` strands and
/// `passes` passes: the small scene most tests render.
pub fn small(name: &str, width: u32, strands: u32, passes: u32) -> Preset {
    let mut p = preset(name);
    shrink(&mut p, width, 2);
    p.file.fur.strands = Some(strands);
    p.file.render.passes = passes;
    p
}

/// `f` run on a pool of `threads` threads.
pub fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// Whether two images are the same bits, pixel by pixel.
pub fn same_bits(a: &Image, b: &Image) -> bool {
    a.pixels.len() == b.pixels.len()
        && a.pixels
            .iter()
            .zip(&b.pixels)
            .all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits))
}

pub fn render(p: &Preset, aov: Aov) -> (Image, furgather::Stats) {
    let scene = p.scene().unwrap();
    let mut settings = p.render_settings();
    settings.aov = aov;
    let mut r = Renderer::new(scene, p.look(), settings);
    let img = r.render().clone();
    (img, r.stats().clone())
}

pub fn preset_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("presets"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

pub fn exists(p: &Path) -> bool {
    p.exists()
}
