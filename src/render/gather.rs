//! Gather passes (DESIGN.md step 4): each pass adds N_d diffuse and N_s specular
//! cone-shell rays to every hair fragment and N skin rays (cosine-weighted) to every
//! skin fragment, refining running sums. The image after k passes is the estimate
//! with k× the rays. Resolve (step 5) turns the sums into pixels.

use glam::Vec3;
use rayon::prelude::*;

use super::image::Image;
use super::primary::{Fragment, FragmentKind, PrimaryFrame};
use super::RenderSettings;
use crate::accel::SceneAccel;
use crate::rng::Rng;
use crate::scene::Scene;
use crate::shading::cone_shell::{ConeShell, Lobe};
use crate::shading::gather::{gather_lobe, LobeSum};
use crate::shading::{occlusion, Look, Occlusion};

/// Running sums of one fragment: diffuse (or skin irradiance) and specular.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FragmentSums {
    pub diffuse: LobeSum,
    pub specular: LobeSum,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct GatherRays {
    pub diffuse: u64,
    pub specular: u64,
    pub skin: u64,
}

impl std::ops::AddAssign for GatherRays {
    fn add_assign(&mut self, o: Self) {
        self.diffuse += o.diffuse;
        self.specular += o.specular;
        self.skin += o.skin;
    }
}

/// What one gather ray sees: emitters, then the environment, under the occlusion mode.
struct Lighting<'a> {
    scene: &'a Scene,
    accel: &'a SceneAccel,
    occlusion: Occlusion,
    rho: f32,
}

/// Where a gather ray starts in the fur coat: height h_O and occlusion normal N_O.
#[derive(Clone, Copy)]
struct CoatPoint {
    height: f32,
    normal: Vec3,
}

impl Lighting<'_> {
    #[inline]
    fn incident(&self, origin: Vec3, dir: Vec3, coat: CoatPoint) -> Vec3 {
        let emitted = self
            .accel
            .objects
            .as_ref()
            .and_then(|o| o.closest(origin, dir, 0.0, f32::INFINITY));
        let tmax = emitted.map_or(f32::INFINITY, |e| e.0);
        let occ = self.occlusion;
        if occ.traces_skin() && self.accel.skin_occluded(origin, dir, 0.0, tmax) {
            return Vec3::ZERO;
        }
        if occ.traces_hair() && self.accel.hair_occluded(origin, dir, 0.0, tmax) {
            return Vec3::ZERO;
        }
        let v = if occ.volumetric() {
            occlusion::visibility(self.rho, coat.height, coat.normal, dir)
        } else {
            1.0
        };
        if v == 0.0 {
            return Vec3::ZERO;
        }
        let l = match emitted {
            Some((_, e)) => self.scene.emitters[e as usize].radiance,
            None => self.scene.environment.radiance(dir),
        };
        l * v
    }
}

/// Splits `sums` into one slice per pixel, following the frame's fragment lists.
fn per_pixel_slices<'a>(
    frame: &PrimaryFrame,
    mut rest: &'a mut [FragmentSums],
) -> Vec<&'a mut [FragmentSums]> {
    let mut out = Vec::with_capacity(frame.pixel_count());
    for i in 0..frame.pixel_count() {
        let len = (frame.first[i + 1] - frame.first[i]) as usize;
        let (a, b) = rest.split_at_mut(len);
        out.push(a);
        rest = b;
    }
    out
}

/// Adds one pass of gather rays to `sums` (one entry per fragment). Each pixel draws
/// from a stream keyed by (seed, pixel, pass): bit-identical for any thread count.
#[allow(clippy::too_many_arguments)]
pub fn run_pass(
    scene: &Scene,
    look: &Look,
    settings: &RenderSettings,
    accel: &SceneAccel,
    frame: &PrimaryFrame,
    sums: &mut [FragmentSums],
    pass: u32,
) -> GatherRays {
    let lighting = Lighting {
        scene,
        accel,
        occlusion: look.occlusion,
        rho: look.density_rho,
    };
    let extent = scene.extent();
    let n_d = settings.diffuse_rays;
    let n_s = if look.specular > 0.0 {
        settings.specular_rays
    } else {
        0
    };
    let n_skin = settings.skin_rays;
    let sampler = settings.sampler;
    let slices = per_pixel_slices(frame, sums);
    slices
        .into_par_iter()
        .enumerate()
        .map(|(i, pixel_sums)| {
            let mut rng = Rng::for_item(settings.gather_seed, i as u64, 0x6a7e, pass as u64);
            let mut scratch = Vec::new();
            let mut rays = GatherRays::default();
            for (f, s) in frame.pixel(i).iter().zip(pixel_sums.iter_mut()) {
                shade_fragment(
                    f,
                    s,
                    &lighting,
                    look,
                    &sampler,
                    (n_d, n_s, n_skin),
                    extent,
                    &mut rng,
                    &mut scratch,
                    &mut rays,
                );
            }
            rays
        })
        .reduce(GatherRays::default, |mut a, b| {
            a += b;
            a
        })
}

#[allow(clippy::too_many_arguments)]
#[inline]
fn shade_fragment(
    f: &Fragment,
    s: &mut FragmentSums,
    lighting: &Lighting,
    look: &Look,
    sampler: &crate::shading::sampling::Sampler,
    (n_d, n_s, n_skin): (u32, u32, u32),
    extent: f32,
    rng: &mut Rng,
    scratch: &mut Vec<(f32, f32)>,
    rays: &mut GatherRays,
) {
    let origin = super::aov::offset_origin(
        f.surface.position,
        f.surface.normal,
        f.surface.radius,
        extent,
    );
    match f.kind {
        FragmentKind::Background => {}
        FragmentKind::Strand => {
            let t = f.surface.tangent;
            let eye = -f.view_dir;
            let coat = CoatPoint {
                height: f.surface.strand_t,
                normal: lighting.scene.fur.root_normals[f.surface.strand as usize],
            };
            let incident = |d: Vec3| lighting.incident(origin, d, coat);
            if n_d > 0 {
                let shell = ConeShell::new(Lobe::Diffuse, t, eye, look.blur_diffuse_rad);
                gather_lobe(&shell, sampler, n_d, rng, scratch, incident, &mut s.diffuse);
                rays.diffuse += n_d as u64;
            }
            if n_s > 0 {
                let shell = ConeShell::new(Lobe::Specular, t, eye, look.blur_specular_rad);
                gather_lobe(
                    &shell,
                    sampler,
                    n_s,
                    rng,
                    scratch,
                    incident,
                    &mut s.specular,
                );
                rays.specular += n_s as u64;
            }
        }
        FragmentKind::Skin => {
            // Lambert: cosine-weighted directions make every ray's weight equal.
            let n = f.surface.normal;
            // Skin lies at the bottom of the coat: h_O = 0 over its own normal.
            let coat = CoatPoint {
                height: 0.0,
                normal: n,
            };
            crate::rng::stratified_2d(n_skin, rng, scratch);
            for &(u1, u2) in scratch.iter() {
                let d = super::aov::cosine_hemisphere(n, u1, u2);
                s.diffuse.add(1.0, lighting.incident(origin, d, coat));
            }
            rays.skin += n_skin as u64;
        }
    }
}

/// Pixels from the running sums: k_d·tint·D + k_s·S on hair, albedo·E on skin, the
/// environment behind.
pub fn resolve(scene: &Scene, look: &Look, frame: &PrimaryFrame, sums: &[FragmentSums]) -> Image {
    let pixels: Vec<Vec3> = (0..frame.pixel_count())
        .into_par_iter()
        .map(|i| {
            let start = frame.first[i] as usize;
            frame
                .pixel(i)
                .iter()
                .zip(&sums[start..])
                .map(|(f, s)| {
                    let c = match f.kind {
                        FragmentKind::Background => scene.environment.radiance(f.view_dir),
                        FragmentKind::Skin => look.skin_color * s.diffuse.mean(),
                        FragmentKind::Strand => {
                            let tint = scene.fur.colors[f.surface.strand as usize];
                            look.hair_color * tint * s.diffuse.mean()
                                + look.specular * s.specular.mean()
                        }
                    };
                    c * f.weight
                })
                .sum()
        })
        .collect();
    Image {
        width: frame.width,
        height: frame.height,
        pixels,
    }
}
