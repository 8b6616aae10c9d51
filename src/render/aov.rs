//! Outputs computed from the primary fragments: the preview beauty image and the
//! geometry AOVs (coverage, depth, tangent, ambient occlusion).

use glam::Vec3;
use rayon::prelude::*;

use super::image::Image;
use super::primary::{FragmentKind, PrimaryFrame};
use crate::accel::{offset_origin, SceneAccel};
use crate::rng::Rng;
use crate::scene::Scene;
use crate::shading::{point_lit, Look};

/// Fraction of each pixel's weight that hit hair or skin.
pub fn coverage(frame: &PrimaryFrame) -> Image {
    per_pixel(frame, |frags| {
        let c: f32 = frags
            .iter()
            .filter(|f| f.kind != FragmentKind::Background)
            .map(|f| f.weight)
            .sum();
        Vec3::splat(c)
    })
}

/// Nearest hit distance from `eye` (the camera's position) in the pixel (0
/// where nothing was hit).
pub fn depth(frame: &PrimaryFrame, eye: Vec3) -> Image {
    per_pixel(frame, |frags| {
        let d = frags
            .iter()
            .filter(|f| f.kind != FragmentKind::Background)
            .map(|f| f.distance(eye))
            .fold(f32::INFINITY, f32::min);
        Vec3::splat(if d.is_finite() { d } else { 0.0 })
    })
}

/// Weighted mean strand tangent over the pixel's strand fragments (zero elsewhere).
pub fn tangent(frame: &PrimaryFrame) -> Image {
    per_pixel(frame, |frags| {
        frags
            .iter()
            .filter(|f| f.kind == FragmentKind::Strand)
            .map(|f| f.surface.tangent * f.weight)
            .sum()
    })
}

/// Depth as a picture: near white, far dark, background black.
pub fn depth_for_display(depth: &Image) -> Image {
    let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
    for p in &depth.pixels {
        if p.x > 0.0 {
            lo = lo.min(p.x);
            hi = hi.max(p.x);
        }
    }
    let span = (hi - lo).max(1e-6);
    let mut out = depth.clone();
    for p in &mut out.pixels {
        *p = if p.x > 0.0 {
            Vec3::splat(1.0 - 0.8 * (p.x - lo) / span)
        } else {
            Vec3::ZERO
        };
    }
    out
}

/// Tangent as a picture: 0.5 + 0.5·T.
pub fn tangent_for_display(tangent: &Image) -> Image {
    let mut out = tangent.clone();
    for p in &mut out.pixels {
        *p = Vec3::splat(0.5) + 0.5 * *p;
    }
    out
}

/// Cosine-weighted unoccluded fraction of the hemisphere about the shading normal
/// at each fragment (radial normal on strands, skin normal on skin), traced against
/// hair and skin to infinity; background counts as 1. Returns the image and the
/// number of rays traced.
pub fn ambient_occlusion(
    scene: &Scene,
    accel: &SceneAccel,
    frame: &PrimaryFrame,
    rays_per_sample: u32,
    seed: u64,
) -> (Image, u64) {
    let extent = scene.extent();
    let rays_per_sample = rays_per_sample.max(1);
    let results: Vec<(Vec3, u64)> = (0..frame.pixel_count())
        .into_par_iter()
        .map(|i| {
            let mut rng = Rng::for_item(seed, i as u64, 0xa0, 0);
            let mut value = 0.0f32;
            let mut rays = 0u64;
            for f in frame.pixel(i) {
                if f.kind == FragmentKind::Background {
                    value += f.weight;
                    continue;
                }
                let origin = offset_origin(
                    f.surface.position,
                    f.surface.normal,
                    f.surface.radius,
                    extent,
                );
                let samples = (0..rays_per_sample).map(|_| (rng.next_f32(), rng.next_f32()));
                let open = open_directions(accel, origin, f.surface.normal, samples);
                rays += rays_per_sample as u64;
                value += f.weight * open as f32 / rays_per_sample as f32;
            }
            (Vec3::splat(value), rays)
        })
        .collect();
    let rays = results.iter().map(|r| r.1).sum();
    let mut img = Image::new(frame.width, frame.height);
    for (p, r) in img.pixels.iter_mut().zip(results) {
        *p = r.0;
    }
    (img, rays)
}

/// How many of the cosine-weighted directions about `normal` drawn from the unit
/// square samples reach infinity from `origin` past hair and skin: the ambient
/// occlusion estimator at one surface point (the tests feed it stratified samples).
pub fn open_directions(
    accel: &SceneAccel,
    origin: Vec3,
    normal: Vec3,
    samples: impl Iterator<Item = (f32, f32)>,
) -> u32 {
    samples
        .filter(|&(u1, u2)| {
            let d = crate::shading::sampling::cosine_hemisphere(normal, u1, u2);
            !accel.occluded(origin, d, 0.0, f32::INFINITY)
        })
        .count() as u32
}

/// The point-lit beauty image (Kajiya-Kay hair, Lambert skin under the distant
/// lights, plus `ambient`): each fragment shaded and weighted.
pub fn point_lit_beauty(scene: &Scene, look: &Look, frame: &PrimaryFrame, ambient: Vec3) -> Image {
    let lights = &scene.lights;
    let eye = scene.camera.position;
    // The normaliser's table is a quadrature per entry: made only for a look
    // with a specular (`point_lit::hair` reads it only then).
    let norm = (look.specular > 0.0)
        .then(|| crate::shading::kajiya_kay::SpecularNorm::new(look.specular_exponent));
    per_pixel(frame, |frags| {
        frags
            .iter()
            .map(|f| {
                let c = match f.kind {
                    FragmentKind::Background => scene.environment.radiance(f.view_dir(eye)),
                    FragmentKind::Skin => point_lit::skin(look, f.surface.normal, lights, ambient),
                    FragmentKind::Strand => {
                        let tint = scene.fur.colors[f.surface.strand as usize];
                        point_lit::hair(
                            look,
                            norm.as_ref(),
                            tint,
                            f.surface.tangent,
                            -f.view_dir(eye),
                            lights,
                            ambient,
                        )
                    }
                };
                c * f.weight
            })
            .sum()
    })
}

fn per_pixel(
    frame: &PrimaryFrame,
    f: impl Fn(&[super::primary::Fragment]) -> Vec3 + Sync,
) -> Image {
    let pixels: Vec<Vec3> = (0..frame.pixel_count())
        .into_par_iter()
        .map(|i| f(frame.pixel(i)))
        .collect();
    Image {
        width: frame.width,
        height: frame.height,
        pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_hemisphere_has_mean_cosine_two_thirds() {
        // E[cos θ] under cos θ/π is 2/3; Var = 1/2 − 4/9 = 1/18. 5 standard errors.
        let n = Vec3::new(0.3, -0.4, 0.866).normalize();
        let mut rng = Rng::new(2);
        let count = 100_000;
        let mut sum = 0.0f64;
        for _ in 0..count {
            let d = crate::shading::sampling::cosine_hemisphere(n, rng.next_f32(), rng.next_f32());
            assert!((d.length() - 1.0).abs() < 1e-5 && d.dot(n) >= -1e-6);
            sum += d.dot(n) as f64;
        }
        let se = (1.0 / 18.0 / count as f64).sqrt();
        assert!((sum / count as f64 - 2.0 / 3.0).abs() < 5.0 * se);
    }
}
