//! Fitting the volumetric density ρ to true-hair occlusion: render the true-hair
//! reference once, then combined occlusion for a scan of ρ over the same primary
//! pass and gather seeds, and keep the ρ of least rRMSE over covered pixels.

use crate::render::{metrics, Image, RenderSettings, Renderer};
use crate::scene::Scene;
use crate::shading::{Look, Model, Occlusion};

pub struct RhoFit {
    /// (ρ, rRMSE of combined against true-hair), in scan order.
    pub curve: Vec<(f32, f64)>,
    pub best_rho: f32,
    pub best_error: f64,
    /// rRMSE at the look's own ρ.
    pub preset_error: f64,
}

pub fn fit_rho(
    scene: &Scene,
    look: &Look,
    settings: &RenderSettings,
    rho_max: f32,
    steps: u32,
) -> RhoFit {
    let mut look = look.clone();
    look.model = Model::ConeShell;
    let mut renderer = Renderer::new(scene.clone(), look.clone(), settings.clone());
    let coverage = renderer.coverage();
    let mask = |i: usize| coverage.pixels[i].x > 0.999;
    let mut render_with = |occlusion: Occlusion, rho: f32| -> Image {
        let mut l = look.clone();
        l.occlusion = occlusion;
        l.density_rho = rho;
        renderer.set_look(l);
        renderer.render().clone()
    };
    let reference = render_with(Occlusion::TrueHair, 0.0);
    let mut rhos = vec![0.0f32];
    for i in 0..steps.saturating_sub(1) {
        let f = i as f32 / (steps.saturating_sub(2)).max(1) as f32;
        rhos.push(rho_max * 256f32.powf(f - 1.0));
    }
    let curve: Vec<(f32, f64)> = rhos
        .iter()
        .map(|&rho| {
            (
                rho,
                metrics::relative_rmse(&render_with(Occlusion::Combined, rho), &reference, mask),
            )
        })
        .collect();
    let (best_rho, best_error) = curve
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((look.density_rho, f64::INFINITY));
    let preset_error = metrics::relative_rmse(
        &render_with(Occlusion::Combined, look.density_rho),
        &reference,
        mask,
    );
    RhoFit {
        curve,
        best_rho,
        best_error,
        preset_error,
    }
}
