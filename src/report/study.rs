//! One configuration of the study, run along its budget ladder.
//!
//! A budget is the unit in which a configuration refines: a gather pass over the
//! one coverage frame (coverage is deterministic, so only shading noise is left to
//! refine), or one more independent ray-traced frame (new sub-pixel positions and
//! gather rays, one pass) averaged into the image, which is how a ray-traced
//! renderer refines visibility and shading together. Either way the image at budget
//! b is a running mean of b independent estimates, which is what the noise-alone
//! figure below relies on.

use std::time::Instant;

use crate::render::image::ImageSum;
use crate::render::{metrics, Image, PrimaryMethod, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::sampling::Sampler;
use crate::shading::{Look, Occlusion};

/// What is varied between the study's lines.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Configuration {
    pub primary: PrimaryMethod,
    pub cache: bool,
    pub occlusion: Occlusion,
    pub sampler: Sampler,
}

impl Configuration {
    /// Primary method, cache on/off, occlusion mode and sampler, as the CLI names
    /// them: what labels, file names and CSV columns are made of.
    pub fn names(&self) -> [&'static str; 4] {
        [
            self.primary.name(),
            if self.cache { "on" } else { "off" },
            self.occlusion.name(),
            self.sampler.kind().name(),
        ]
    }

    pub fn label(&self) -> String {
        let [p, c, o, s] = self.names();
        format!("{p} / cache {c} / {o} / {s}")
    }

    /// A file-name-safe form of the label.
    pub fn slug(&self) -> String {
        let [p, c, o, s] = self.names();
        format!("{p}-cache-{c}-{o}-{s}")
    }

    /// The settings of budget `budget`'s frame `frame` (rays) or of the one frame
    /// (coverage): seeds move per frame so frames are independent.
    pub fn settings(&self, base: &RenderSettings, frame: u64) -> RenderSettings {
        let mut s = base.clone();
        s.primary = self.primary;
        s.cache.enabled = self.cache;
        s.sampler = self.sampler;
        s.passes = 1;
        s.aov = crate::render::Aov::Beauty;
        s.seed = base.seed.wrapping_add(frame.wrapping_mul(0x9e37_79b9));
        s.gather_seed = base
            .gather_seed
            .wrapping_add(frame.wrapping_mul(0x85eb_ca6b));
        s
    }

    pub fn look(&self, base: &Look) -> Look {
        let mut l = base.clone();
        l.model = crate::shading::Model::ConeShell;
        l.occlusion = self.occlusion;
        l
    }
}

/// One point of a configuration's curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub budget: u32,
    /// Wall time a render at this budget takes: setup (BVHs), primary, cache layout,
    /// every pass or frame up to here, and one resolve (the resolves of earlier
    /// points, which such a render would not do, are left out).
    pub wall_secs: f64,
    pub rays: u64,
    /// Luminance rRMSE and relMSE against the reference over the object's pixels.
    pub rrmse: f64,
    pub relmse: f64,
    /// rRMSE against the configuration's own converged image, corrected for the
    /// samples both share (noise alone); None at the converged point itself.
    pub rrmse_own: Option<f64>,
    /// The render's own estimate of its error from the spread of its passes or
    /// frames (the viewer's status-line figure), None before two have run.
    pub estimated_rrmse: Option<f64>,
}

/// A configuration's curve and its converged image.
pub struct Run {
    pub configuration: Configuration,
    pub points: Vec<Point>,
    /// Budget of the converged image (the last pass or frame run).
    pub converged_budget: u32,
    pub converged_secs: f64,
    /// rRMSE of the converged image against the reference.
    pub converged_rrmse: f64,
    pub converged: Image,
}

/// Where a run stands, for a progress display.
pub struct Step {
    pub budget: u32,
    pub goal: u32,
    pub elapsed_secs: f64,
}

pub struct Limits<'a> {
    pub ladder: &'a [u32],
    /// The converged image's budget (≥ the ladder's top).
    pub converged_budget: u32,
    /// A configuration stops at the first pass or frame past this; what it reached is
    /// its converged image.
    pub max_secs: f64,
}

/// What points are scored against: the reference over the pixels of `mask`.
pub struct Truth<'a> {
    pub image: &'a Image,
    pub mask: &'a [bool],
}

/// Runs `config` along its ladder, scoring each point against the truth. Frames
/// of a ray-traced configuration use the preset's samples per pixel.
pub fn run(
    scene: &Scene,
    look: &Look,
    base: &RenderSettings,
    config: Configuration,
    limits: &Limits,
    truth: &Truth,
    mut progress: impl FnMut(Step),
) -> Run {
    let (reference, mask) = (truth.image, truth.mask);
    let inside = |i: usize| mask[i];
    let look = config.look(look);
    let goal = limits.converged_budget.max(1);
    let start = Instant::now();
    let mut renderer = Renderer::new(scene.clone(), look.clone(), config.settings(base, 0));
    let rays_at_start = renderer.stats().rays.total();
    let mut frames = ImageSum::default();
    let mut estimate = metrics::PassVariance::default();
    // Time spent on work a render at this budget would not do: the resolves of
    // earlier ladder points and this study's own scoring.
    let mut overhead_secs = 0.0;
    let mut kept: Vec<(Point, Image)> = Vec::new();
    let mut budget = 0u32;
    let mut image = Image::new(0, 0);
    let mut last_secs = 0.0;
    while budget < goal {
        budget += 1;
        match config.primary {
            PrimaryMethod::Coverage => {
                renderer.run_pass();
                let t = Instant::now();
                image = renderer.resolve().clone();
                last_secs = start.elapsed().as_secs_f64() - overhead_secs;
                // The estimate reads every pass, which a plain render would not resolve.
                estimate.add(&image, budget);
                overhead_secs += t.elapsed().as_secs_f64();
            }
            PrimaryMethod::Rays => {
                if budget > 1 {
                    renderer.update(look.clone(), config.settings(base, budget as u64));
                }
                let frame = renderer.render().clone();
                let t = Instant::now();
                frames.add(&frame);
                image = frames.mean();
                estimate.add(&image, budget);
                last_secs = start.elapsed().as_secs_f64() - overhead_secs;
                overhead_secs += t.elapsed().as_secs_f64();
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        let stop = elapsed > limits.max_secs;
        if limits.ladder.contains(&budget) {
            let t = Instant::now();
            let point = Point {
                budget,
                wall_secs: last_secs,
                rays: renderer.stats().rays.total() - rays_at_start,
                rrmse: metrics::relative_rmse(&image, reference, inside),
                relmse: metrics::relative_mse(&image, reference, inside),
                rrmse_own: None,
                estimated_rrmse: estimate.relative_error(inside),
            };
            kept.push((point, image.clone()));
            overhead_secs += t.elapsed().as_secs_f64();
        }
        progress(Step {
            budget,
            goal,
            elapsed_secs: elapsed,
        });
        if stop {
            break;
        }
    }
    let converged_budget = budget;
    // Ladder point b is a prefix of the converged mean over C budgets, so their
    // difference has variance σ²(1/b − 1/C): dividing by (1 − b/C) gives the
    // noise of the point alone (exact for plain means, which frames are; close for
    // the self-normalised pass sums).
    let points = kept
        .into_iter()
        .map(|(mut p, img)| {
            if p.budget < converged_budget {
                let shared = 1.0 - p.budget as f64 / converged_budget as f64;
                p.rrmse_own = Some(metrics::relative_rmse(&img, &image, inside) / shared.sqrt());
            }
            p
        })
        .collect();
    Run {
        configuration: config,
        points,
        converged_budget,
        converged_secs: last_secs,
        converged_rrmse: metrics::relative_rmse(&image, reference, inside),
        converged: image,
    }
}
