//! The frame plan (docs/design.md step 1): from the scene, look and settings, decide which
//! structures and passes this frame needs, so nothing else is built or traced. It is
//! printed by the CLI and written into the stats, so tests assert on it.

use serde::Serialize;

use super::{Aov, RenderSettings};
use crate::cache::CacheSummary;
use crate::scene::Scene;
use crate::shading::{Look, Model};

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Plan {
    pub width: u32,
    pub height: u32,
    /// "rays" or "coverage (masks|alpha)".
    pub primary: String,
    pub samples_per_pixel: u32,
    pub strands: usize,
    pub segments: usize,
    pub skin_triangles: usize,
    /// BVH over strand segments: only when there is fur and something traces it
    /// (ray-traced primary visibility, true-hair occlusion, ambient occlusion).
    pub hair_bvh: bool,
    /// BVH over skin triangles: only when there is skin.
    pub skin_bvh: bool,
    /// BVH over emissive objects (and their area sampler): only when there are some.
    pub object_bvh: bool,
    pub environment: String,
    /// Environment texture lookups happen only for a map or sky.
    pub env_lookups: bool,
    /// Half of each lobe's gather rays drawn from the environment (MIS): only when
    /// gathering under a map or sky with the setting on.
    pub env_sampling: bool,
    /// What the environment's sampler split off (filled in when it is built).
    pub light_sampling: Option<String>,
    pub aov: Aov,
    /// Ambient-occlusion rays per primary sample (0 unless the ao output is asked for).
    pub ao_rays_per_sample: u32,
    /// Specular evaluated (rays gathered, or Kajiya-Kay evaluated) only when k_s > 0.
    pub specular: bool,
    pub lights: usize,
    pub emitters: usize,
    pub model: String,
    pub occlusion: String,
    pub sampler: String,
    pub passes: u32,
    /// Gather rays per hit and pass: 0 where the plan leaves a lobe out.
    pub diffuse_rays: u32,
    pub specular_rays: u32,
    pub skin_rays: u32,
    /// Skin-occlusion traversal of gather rays: only in skin, combined and true-hair
    /// modes with skin present.
    pub skin_occlusion_rays: bool,
    /// Hair-occlusion traversal of gather rays: only for a true-hair image.
    pub hair_occlusion_rays: bool,
    /// The groom's density field, marched by gather rays: only for a
    /// density-field image.
    pub density_field: bool,
    pub density_rho: f32,
    /// The reflection cache as set: "off", or lattice mode and densities.
    pub cache_mode: String,
    /// What the cache laid out (filled in once primary visibility is known).
    pub cache: Option<CacheSummary>,
}

impl Plan {
    pub fn new(scene: &Scene, look: &Look, settings: &RenderSettings) -> Self {
        let skin_triangles = scene.skin.as_ref().map_or(0, |m| m.triangle_count());
        let gathering = settings.aov == Aov::Beauty && look.model == Model::ConeShell;
        let specular = look.specular > 0.0 && settings.aov == Aov::Beauty;
        let emitters = scene
            .emitters
            .iter()
            .filter(|e| e.mesh.triangle_count() > 0)
            .count();
        Plan {
            width: scene.camera.width,
            height: scene.camera.height,
            primary: match settings.primary {
                super::PrimaryMethod::Rays => "rays".into(),
                super::PrimaryMethod::Coverage => {
                    format!("coverage ({})", settings.overlap.name())
                }
            },
            samples_per_pixel: settings.samples_per_pixel,
            strands: scene.fur.strand_count(),
            segments: scene.fur.segment_count(),
            skin_triangles,
            hair_bvh: !scene.fur.is_empty()
                && (settings.primary == super::PrimaryMethod::Rays
                    || settings.aov == Aov::Ao
                    || (gathering && look.occlusion.traces_hair())),
            skin_bvh: skin_triangles > 0,
            object_bvh: gathering && emitters > 0,
            environment: scene.environment.describe(),
            env_lookups: !scene.environment.is_constant(),
            env_sampling: gathering && settings.env_sampling && !scene.environment.is_constant(),
            light_sampling: None,
            aov: settings.aov,
            ao_rays_per_sample: if settings.aov == Aov::Ao {
                settings.ao_samples
            } else {
                0
            },
            specular,
            lights: scene.lights.len(),
            emitters,
            model: look.model.name().into(),
            occlusion: look.occlusion.name().into(),
            sampler: settings.sampler.name(),
            passes: if gathering { settings.passes } else { 1 },
            diffuse_rays: if gathering { settings.diffuse_rays } else { 0 },
            specular_rays: if gathering && specular {
                settings.specular_rays
            } else {
                0
            },
            skin_rays: if gathering && skin_triangles > 0 {
                settings.skin_rays
            } else {
                0
            },
            skin_occlusion_rays: gathering && skin_triangles > 0 && look.occlusion.traces_skin(),
            hair_occlusion_rays: gathering && !scene.fur.is_empty() && look.occlusion.traces_hair(),
            density_field: gathering && !scene.fur.is_empty() && look.occlusion.density_field(),
            density_rho: look.density_rho,
            cache_mode: match super::effective_cache(look, settings) {
                None => "off".into(),
                Some(c) => format!(
                    "{}, diffuse {}/px, specular {}/px, strands under {} px shaded per hit",
                    if c.lattice {
                        "nested lattices"
                    } else {
                        "per-frame nodes (lattice off)"
                    },
                    c.diffuse_density,
                    c.specular_density,
                    c.min_pixel_length
                ),
            },
            cache: None,
        }
    }
}

impl std::fmt::Display for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let yes_no = |b: bool| if b { "build" } else { "skip" };
        writeln!(f, "plan:")?;
        if self.primary == "rays" {
            writeln!(
                f,
                "  image        {}x{}, primary rays, {} samples/pixel",
                self.width, self.height, self.samples_per_pixel
            )?;
        } else {
            writeln!(
                f,
                "  image        {}x{}, primary {}",
                self.width, self.height, self.primary
            )?;
        }
        writeln!(
            f,
            "  hair BVH     {} ({} strands, {} segments)",
            yes_no(self.hair_bvh),
            self.strands,
            self.segments
        )?;
        writeln!(
            f,
            "  skin BVH     {} ({} triangles)",
            yes_no(self.skin_bvh),
            self.skin_triangles
        )?;
        writeln!(
            f,
            "  object BVH   {}",
            if self.object_bvh {
                "build (emissive objects, also sampled by area)"
            } else {
                "skip (no emissive objects)"
            }
        )?;
        writeln!(f, "  environment  {}", self.environment)?;
        writeln!(f, "  output       {}", self.aov.name())?;
        match self.aov {
            Aov::Ao => writeln!(
                f,
                "  ao rays      {} per sample, against hair and skin",
                self.ao_rays_per_sample
            )?,
            Aov::Beauty if self.model == "kajiya-kay" => writeln!(
                f,
                "  shading      point-lit Kajiya-Kay hair, Lambert skin, {} distant light(s){}",
                self.lights,
                if self.specular { "" } else { ", no specular" }
            )?,
            Aov::Beauty => {
                writeln!(
                    f,
                    "  shading      cone-shell gathering, {} sampler, occlusion {}",
                    self.sampler, self.occlusion
                )?;
                writeln!(
                    f,
                    "  gather       {} passes x ({} diffuse + {} specular per hair hit, {} per skin hit){}",
                    self.passes,
                    self.diffuse_rays,
                    self.specular_rays,
                    self.skin_rays,
                    match (self.skin_occlusion_rays, self.hair_occlusion_rays) {
                        (true, true) => ", traced against skin and every strand",
                        (true, false) => ", traced against skin",
                        (false, true) => ", traced against every strand",
                        (false, false) => ", no occlusion rays",
                    }
                )?;
                let lights = [
                    (
                        self.env_sampling,
                        "the environment's table, a sun on its own",
                    ),
                    (self.object_bvh, "emitters by area"),
                ]
                .iter()
                .filter(|(on, _)| *on)
                .map(|(_, what)| *what)
                .collect::<Vec<_>>();
                if !lights.is_empty() {
                    writeln!(
                        f,
                        "               hair and skin gathers sample the light too (MIS): {}",
                        lights.join("; ")
                    )?;
                }
                if let Some(s) = &self.light_sampling {
                    writeln!(f, "               {s}")?;
                }
                writeln!(f, "  cache        {}", self.cache_mode)?;
                if let Some(c) = &self.cache {
                    writeln!(
                        f,
                        "               {} visible strands: {} cached, {} shaded per hit; {} diffuse + {} specular nodes (level ≤ {}), {:.2} MiB",
                        c.visible_strands,
                        c.cached_strands,
                        c.uncached_strands,
                        c.diffuse_nodes,
                        c.specular_nodes,
                        c.max_level,
                        c.memory_bytes as f64 / (1024.0 * 1024.0)
                    )?;
                }
            }
            _ => writeln!(f, "  shading      none (geometry output)")?,
        }
        Ok(())
    }
}
