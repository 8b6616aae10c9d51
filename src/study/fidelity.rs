//! Each occlusion mode against true hair at convergence (docs/design.md,
//! "what is measured"): two independent renders a mode and of true hair, with
//! different gather seeds over one primary pass, so `metrics::Fidelity` can take
//! both noises out and leave the bias; the time a pass takes; and, from the two
//! halves' spread, the time to a per-pixel error of 5% against true hair with the
//! bias included.

use std::time::Instant;

use crate::render::metrics::{self, luminance, Fidelity};
use crate::render::{Image, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::{Look, Model, Occlusion};

pub struct FidelityRow {
    pub mode: Occlusion,
    /// Against true hair; for true hair itself, against its own other half (0).
    pub fidelity: Fidelity,
    pub secs_per_pass: f64,
    /// Per-pixel rRMSE of one pass against its own converged image.
    pub noise_one_pass: f64,
    /// The mean of the two halves.
    pub image: Image,
}

impl FidelityRow {
    /// Seconds until the per-pixel error against true hair, bias² + noise²/n,
    /// is under `goal`; None where the bias alone is over it.
    pub fn secs_to(&self, goal: f64) -> Option<f64> {
        let bias2 = self.fidelity.pixel * self.fidelity.pixel;
        let room = goal * goal - bias2;
        (room > 0.0).then(|| {
            let passes = (self.noise_one_pass * self.noise_one_pass / room).max(1.0);
            passes.ceil() * self.secs_per_pass
        })
    }
}

/// The columns of a fidelity table (`cells`).
pub const COLUMNS: [&str; 8] = [
    "mode",
    "s/pass",
    "noise 1 pass",
    "bias per pixel",
    "bias 8×8 px",
    "bias 16×16 px",
    "mean / true hair",
    "s to 5% vs true hair",
];

/// A row's cells under `COLUMNS`.
pub fn cells(r: &FidelityRow) -> [String; 8] {
    let f = &r.fidelity;
    [
        r.mode.name().to_string(),
        format!("{:.3}", r.secs_per_pass),
        format!("{:.4}", r.noise_one_pass),
        format!("{:.4}", f.pixel),
        format!("{:.4}", f.block8),
        format!("{:.4}", f.block16),
        format!("{:.4}", f.mean_ratio),
        r.secs_to(0.05)
            .map_or("never".to_string(), |s| format!("{s:.2}")),
    ]
}

pub struct FidelityStudy {
    pub passes: u32,
    pub rows: Vec<FidelityRow>,
    /// Covered pixels (coverage > 0.999), the ones every figure reads.
    pub mask: Vec<bool>,
    /// True hair, mean of its halves (the ratio maps' denominator).
    pub reference: Image,
}

impl FidelityStudy {
    pub fn row(&self, mode: Occlusion) -> Option<&FidelityRow> {
        self.rows.iter().find(|r| r.mode == mode)
    }

    /// The ratio map of `mode` against true hair over 8 × 8 blocks, ±30% full scale.
    pub fn ratio_map(&self, mode: Occlusion) -> Option<Image> {
        let row = self.row(mode)?;
        Some(metrics::ratio_map(
            &row.image,
            &self.reference,
            |i| self.mask[i],
            8,
            0.3,
        ))
    }
}

/// Renders `modes` (true hair is added if missing) twice each at `passes`
/// passes with independent gather seeds, over one primary pass.
pub fn fidelity_study(
    scene: &Scene,
    look: &Look,
    settings: &RenderSettings,
    modes: &[Occlusion],
    passes: u32,
) -> FidelityStudy {
    let mut look = look.clone();
    look.model = Model::ConeShell;
    let mut modes = modes.to_vec();
    if !modes.contains(&Occlusion::TrueHair) {
        modes.push(Occlusion::TrueHair);
    }
    let mut settings = settings.clone();
    settings.passes = passes.max(1);
    let mut renderer = Renderer::new(scene.clone(), look.clone(), settings.clone());
    let coverage = renderer.coverage();
    let mask: Vec<bool> = coverage.pixels.iter().map(|c| c.x > 0.999).collect();
    let base_seed = settings.gather_seed;
    let mut halves: Vec<([Image; 2], f64)> = Vec::new();
    for &mode in &modes {
        let mut l = look.clone();
        l.occlusion = mode;
        let mut secs = 0.0;
        let mut half = |k: u64| {
            let mut s = settings.clone();
            s.gather_seed = base_seed ^ (0x5eed_0000_0000 + k * 0x9e37_79b9);
            renderer.update(l.clone(), s);
            let t = Instant::now();
            let img = renderer.render().clone();
            secs += t.elapsed().as_secs_f64();
            img
        };
        let (a, b) = (half(0), half(1));
        halves.push(([a, b], secs / (2.0 * settings.passes as f64)));
    }
    let truth = modes
        .iter()
        .position(|&m| m == Occlusion::TrueHair)
        .unwrap_or(0);
    let reference = Image::mean_of(&halves[truth].0[0], &halves[truth].0[1]);
    let (t1, t2) = (&halves[truth].0[0], &halves[truth].0[1]);
    let rows = modes
        .iter()
        .zip(&halves)
        .map(|(&mode, ([a1, a2], secs))| FidelityRow {
            mode,
            fidelity: Fidelity::measure([a1, a2], [t1, t2], |i| mask[i]),
            secs_per_pass: *secs,
            noise_one_pass: one_pass_noise(a1, a2, &mask, settings.passes),
            image: Image::mean_of(a1, a2),
        })
        .collect();
    FidelityStudy {
        passes: settings.passes,
        rows,
        mask,
        reference,
    }
}

/// rRMSE of one pass from two independent n-pass halves: each half's noise
/// variance is Σ(a₁ − a₂)²/2, and one pass has n times it.
fn one_pass_noise(a1: &Image, a2: &Image, mask: &[bool], passes: u32) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (i, (x, y)) in a1.pixels.iter().zip(&a2.pixels).enumerate() {
        if mask[i] {
            let (x, y) = (luminance(*x), luminance(*y));
            num += 0.5 * (x - y) * (x - y);
            den += x * y;
        }
    }
    if den > 0.0 {
        (passes as f64 * num / den).sqrt()
    } else {
        0.0
    }
}
