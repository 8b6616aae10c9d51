//! What primary visibility costs in error and time: ray-traced samples at a ladder
//! of samples per pixel, and analytic coverage (both overlap rules), all shaded the
//! same deterministic way (point-lit Kajiya-Kay, no gather noise), against a
//! ray-traced reference with many samples per pixel. With shading noise out of the
//! picture the error left is visibility's alone: noise for rays, bias for coverage.

use std::time::Instant;

use crate::render::coverage::Overlap;
use crate::render::{metrics, Image, PrimaryMethod, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::{Look, Model};

#[derive(Clone, Debug, PartialEq)]
pub struct VisibilityRow {
    pub label: String,
    /// Primary pass and shading of one frame (BVH builds apart).
    pub wall_secs: f64,
    pub primary_secs: f64,
    pub fragments: usize,
    /// Per-pixel luminance rRMSE against the reference over the object's pixels.
    pub rrmse: f64,
}

pub struct VisibilityStudy {
    pub rows: Vec<VisibilityRow>,
    pub reference_spp: u32,
    /// rRMSE of the reference itself (half the rRMSE between its two halves).
    pub reference_noise: f64,
    pub hair_bvh_secs: f64,
    pub images: Vec<(String, Image)>,
}

/// Samples per pixel of one reference frame: the reference averages frames so its
/// fragments never all sit in memory at once.
const REFERENCE_FRAME_SPP: u32 = 16;

pub fn visibility_study(
    scene: &Scene,
    look: &Look,
    settings: &RenderSettings,
    reference_spp: u32,
    ladder: &[u32],
) -> VisibilityStudy {
    let mut look = look.clone();
    look.model = Model::KajiyaKay;
    let mut base = settings.clone();
    base.primary = PrimaryMethod::Rays;
    let mut renderer = Renderer::new(scene.clone(), look.clone(), base.clone());
    let hair_bvh_secs = renderer.stats().secs("hair bvh").unwrap_or(0.0);

    let mut run = |s: RenderSettings| -> (Image, f64, f64, usize) {
        renderer.update(look.clone(), s);
        let before = renderer.stats().secs("primary").unwrap_or(0.0);
        let t = Instant::now();
        let img = renderer.render().clone();
        let wall = t.elapsed().as_secs_f64();
        let primary = renderer.stats().secs("primary").unwrap_or(0.0) - before;
        let fragments = renderer.fragment_count();
        (img, wall, primary, fragments)
    };

    // Reference: independent frames of REFERENCE_FRAME_SPP, in two halves.
    let frames = (reference_spp / REFERENCE_FRAME_SPP).max(2) & !1;
    let mut halves = [None::<Image>, None::<Image>];
    for k in 0..frames {
        let (img, ..) = run(RenderSettings {
            samples_per_pixel: REFERENCE_FRAME_SPP,
            seed: settings.seed.wrapping_add(1000 + k as u64),
            ..base.clone()
        });
        let half = &mut halves[(k % 2) as usize];
        match half {
            Some(h) => h
                .pixels
                .iter_mut()
                .zip(&img.pixels)
                .for_each(|(a, b)| *a += *b),
            None => *half = Some(img),
        }
    }
    let [Some(mut a), Some(mut b)] = halves else {
        unreachable!("frames is at least two")
    };
    let per_half = (frames / 2) as f32;
    a.pixels.iter_mut().for_each(|p| *p /= per_half);
    b.pixels.iter_mut().for_each(|p| *p /= per_half);
    let reference = Image::mean_of(&a, &b);
    // The object's pixels: where the reference's coverage is not nil.
    let (coverage, ..) = run(RenderSettings {
        samples_per_pixel: REFERENCE_FRAME_SPP,
        aov: crate::render::Aov::Coverage,
        ..base.clone()
    });
    let object = |i: usize| coverage.pixels[i].x > 0.01;
    let reference_noise = 0.5 * metrics::relative_rmse(&a, &b, object);

    let mut rows = Vec::new();
    let mut images = vec![("reference".to_string(), reference.clone())];
    let mut score = |label: String, s: RenderSettings, rows: &mut Vec<VisibilityRow>| {
        let (img, wall, primary, fragments) = run(s);
        rows.push(VisibilityRow {
            rrmse: metrics::relative_rmse(&img, &reference, object),
            label: label.clone(),
            wall_secs: wall,
            primary_secs: primary,
            fragments,
        });
        images.push((label, img));
    };
    for &spp in ladder {
        let s = RenderSettings {
            samples_per_pixel: spp,
            ..base.clone()
        };
        score(format!("rays {spp} spp"), s, &mut rows);
    }
    for overlap in Overlap::ALL {
        let s = RenderSettings {
            primary: PrimaryMethod::Coverage,
            overlap,
            ..base.clone()
        };
        score(format!("coverage ({})", overlap.name()), s, &mut rows);
    }
    VisibilityStudy {
        rows,
        reference_spp: frames * REFERENCE_FRAME_SPP,
        reference_noise,
        hair_bvh_secs,
        images,
    }
}

impl VisibilityStudy {
    /// Rays' error at `secs`, on the log-log line through the two ladder rungs
    /// around it (None outside the ladder).
    pub fn rays_rrmse_at(&self, secs: f64) -> Option<f64> {
        let rays: Vec<&VisibilityRow> = self
            .rows
            .iter()
            .filter(|r| r.label.starts_with("rays"))
            .collect();
        rays.windows(2).find_map(|w| {
            let (a, b) = (w[0], w[1]);
            if !(a.wall_secs <= secs && secs <= b.wall_secs) || b.wall_secs <= a.wall_secs {
                return None;
            }
            let f = (secs.ln() - a.wall_secs.ln()) / (b.wall_secs.ln() - a.wall_secs.ln());
            Some((a.rrmse.ln() + f * (b.rrmse.ln() - a.rrmse.ln())).exp())
        })
    }
}
