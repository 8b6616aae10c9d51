//! The study's ground truth: true-hair occlusion, no cache, ray-traced primary
//! visibility, averaged over many independent frames. Frames alternate between two
//! halves so the reference can show its own noise (half the rRMSE between the
//! halves: each half has twice the variance of their mean), and the result is kept
//! on disk under a key of the preset's content, so a second report reuses it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::Vec3;

use super::study::Configuration;
use crate::render::image::ImageSum;
use crate::render::{metrics, Image, PrimaryMethod, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::{Look, Occlusion};

/// Bumped whenever what a reference means changes, so stale files are not reused.
const FORMAT: &str = "furgather-reference-3";
const MAGIC: &[u8; 8] = b"FGREF002";

#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// The mean of both halves.
    pub image: Image,
    pub half_a: Image,
    pub half_b: Image,
    /// Fraction of each pixel the object covers (mean over the frames).
    pub coverage: Image,
    pub frames: u32,
    pub spp: u32,
    pub secs: f64,
    pub rays: u64,
}

impl Reference {
    /// Pixels scored: those the object covers at least 1% of (silhouettes included,
    /// since that is where primary visibility errs most).
    pub fn mask(&self) -> Vec<bool> {
        self.coverage.pixels.iter().map(|c| c.x > 0.01).collect()
    }

    /// The reference's own rRMSE over `mask`.
    pub fn noise(&self, mask: &[bool]) -> f64 {
        0.5 * metrics::relative_rmse(&self.half_a, &self.half_b, |i| mask[i])
    }
}

/// The key of a reference: the preset's full content (as saved, so every key that
/// can change the image is in it, size included), the bytes of every file it reads,
/// and the reference's budget.
pub fn key(preset_content: &[u8], frames: u32, spp: u32) -> u64 {
    let mut h = Fnv::default();
    h.write(FORMAT.as_bytes());
    h.write(env!("CARGO_PKG_VERSION").as_bytes());
    h.write(preset_content);
    h.write(&frames.to_le_bytes());
    h.write(&spp.to_le_bytes());
    h.0
}

/// FNV-1a, 64 bit: stable across Rust releases, unlike the std hasher.
struct Fnv(u64);

impl Default for Fnv {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

pub fn path_in(dir: &Path, key: u64) -> PathBuf {
    dir.join(format!("reference-{key:016x}.bin"))
}

/// Renders the reference: `frames` frames of `spp` samples per pixel and one pass
/// each, with seeds apart from every configuration's.
pub fn render(
    scene: &Scene,
    look: &Look,
    base: &RenderSettings,
    frames: u32,
    spp: u32,
    mut progress: impl FnMut(u32, f64),
) -> Reference {
    let config = Configuration {
        primary: PrimaryMethod::Rays,
        cache: false,
        occlusion: Occlusion::TrueHair,
        sampler: base.sampler,
    };
    let look = config.look(look);
    let settings = |frame: u32| {
        let mut s = config.settings(base, 1_000_000 + frame as u64);
        s.samples_per_pixel = spp;
        s
    };
    let start = Instant::now();
    let mut renderer = Renderer::new(scene.clone(), look.clone(), settings(0));
    let mut halves = [ImageSum::default(), ImageSum::default()];
    let mut coverage = ImageSum::default();
    let frames = frames.max(2);
    for f in 0..frames {
        if f > 0 {
            renderer.update(look.clone(), settings(f));
        }
        halves[(f % 2) as usize].add(renderer.render());
        coverage.add(&renderer.coverage());
        progress(f + 1, start.elapsed().as_secs_f64());
    }
    let (half_a, half_b) = (halves[0].mean(), halves[1].mean());
    let image = Image::mean_of(&half_a, &half_b);
    Reference {
        image,
        half_a,
        half_b,
        coverage: coverage.mean(),
        frames,
        spp,
        secs: start.elapsed().as_secs_f64(),
        rays: renderer.stats().rays.total(),
    }
}

/// Writes the reference atomically: magic, header, then four images of f32 RGB.
pub fn save(path: &Path, r: &Reference) -> std::io::Result<()> {
    let mut bytes = Vec::with_capacity(64 + r.image.pixels.len() * 48);
    bytes.extend_from_slice(MAGIC);
    for v in [r.image.width, r.image.height, r.frames, r.spp] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&r.secs.to_le_bytes());
    bytes.extend_from_slice(&r.rays.to_le_bytes());
    for img in [&r.image, &r.half_a, &r.half_b, &r.coverage] {
        for p in &img.pixels {
            for v in p.to_array() {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    crate::io::write_atomically(path, &bytes)
}

/// Reads a reference saved by `save`; a file of the wrong size or kind is an error
/// naming what is wrong (the caller renders a new one).
pub fn load(path: &Path) -> Result<Reference, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let header = MAGIC.len() + 16 + 16;
    if bytes.len() < header || &bytes[..MAGIC.len()] != MAGIC {
        return Err("not a furgather reference of this version".into());
    }
    let u32_at =
        |o: usize| u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let u64_at = |o: usize| {
        let mut b = [0u8; 8];
        b.copy_from_slice(&bytes[o..o + 8]);
        u64::from_le_bytes(b)
    };
    let m = MAGIC.len();
    let (w, h, frames, spp) = (u32_at(m), u32_at(m + 4), u32_at(m + 8), u32_at(m + 12));
    let secs = f64::from_bits(u64_at(m + 16));
    let rays = u64_at(m + 24);
    let n = (w as usize)
        .checked_mul(h as usize)
        .ok_or("absurd image size")?;
    if bytes.len() != header + n * 48 {
        return Err(format!(
            "{} bytes where a {w}x{h} reference needs {}",
            bytes.len(),
            header + n * 48
        ));
    }
    let mut images = (0..4).map(|k| {
        let base = header + k * n * 12;
        Image {
            width: w,
            height: h,
            pixels: (0..n)
                .map(|i| {
                    let o = base + i * 12;
                    let f = |j: usize| f32::from_bits(u32_at(o + 4 * j));
                    Vec3::new(f(0), f(1), f(2))
                })
                .collect(),
        }
    });
    let mut next = || images.next().ok_or("truncated");
    Ok(Reference {
        image: next()?,
        half_a: next()?,
        half_b: next()?,
        coverage: next()?,
        frames,
        spp,
        secs,
        rays,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Reference {
        let mut img = Image::new(3, 2);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = Vec3::new(i as f32, 0.5, -1.0 / (i as f32 + 1.0));
        }
        Reference {
            image: img.clone(),
            half_a: img.clone(),
            half_b: img.clone(),
            coverage: img,
            frames: 8,
            spp: 16,
            secs: 1.25,
            rays: 123_456_789_012,
        }
    }

    #[test]
    fn a_saved_reference_loads_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = path_in(dir.path(), 42);
        save(&path, &tiny()).unwrap();
        assert_eq!(load(&path).unwrap(), tiny());
    }

    #[test]
    fn a_truncated_or_foreign_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.bin");
        save(&path, &tiny()).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
        assert!(load(&path).unwrap_err().contains("bytes where"));
        std::fs::write(&path, b"hello").unwrap();
        assert!(load(&path).is_err());
    }

    #[test]
    fn the_key_follows_content_and_budget() {
        let k = key(b"a = 1", 8, 16);
        assert_eq!(k, key(b"a = 1", 8, 16));
        assert_ne!(k, key(b"a = 2", 8, 16));
        assert_ne!(k, key(b"a = 1", 9, 16));
        assert_ne!(k, key(b"a = 1", 8, 32));
    }
}
