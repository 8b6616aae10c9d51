//! The frame pipeline (DESIGN.md): plan, primary pass, shading/outputs, stats. The
//! CLI and the viewer drive the same `Renderer`.

pub mod aov;
pub mod fit;
pub mod gather;
pub mod image;
pub mod metrics;
pub mod plan;
pub mod primary;
pub mod sheet;
pub mod stats;

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::accel::SceneAccel;
use crate::scene::Scene;
use crate::shading::sampling::Sampler;
use crate::shading::Look;
pub use image::Image;
pub use plan::Plan;
pub use primary::PrimaryFrame;
pub use stats::Stats;

/// Which picture a render produces.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Aov {
    #[default]
    Beauty,
    Coverage,
    Depth,
    Tangent,
    Ao,
}

impl Aov {
    pub const ALL: [Aov; 5] = [
        Aov::Beauty,
        Aov::Coverage,
        Aov::Depth,
        Aov::Tangent,
        Aov::Ao,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Aov::Beauty => "beauty",
            Aov::Coverage => "coverage",
            Aov::Depth => "depth",
            Aov::Tangent => "tangent",
            Aov::Ao => "ao",
        }
    }

    pub fn parse(s: &str) -> Option<Aov> {
        Aov::ALL.into_iter().find(|a| a.name() == s)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub samples_per_pixel: u32,
    /// Progressive passes a render runs; each adds the rays below to every hit.
    pub passes: u32,
    pub diffuse_rays: u32,
    pub specular_rays: u32,
    pub skin_rays: u32,
    pub sampler: Sampler,
    pub ao_samples: u32,
    /// Seed of the primary pass (sub-pixel positions) and ambient occlusion.
    pub seed: u64,
    /// Seed of the gather rays, apart from `seed` so a study can redraw the shading
    /// noise over the same primary visibility.
    pub gather_seed: u64,
    pub exposure_stops: f32,
    pub aov: Aov,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            samples_per_pixel: 4,
            passes: 4,
            diffuse_rays: 4,
            specular_rays: 4,
            skin_rays: 4,
            sampler: Sampler::RaisedTriangle {
                raise: crate::shading::sampling::TALK_RAISE,
            },
            ao_samples: 8,
            seed: 1,
            gather_seed: 1,
            exposure_stops: 0.0,
            aov: Aov::Beauty,
        }
    }
}

pub struct Renderer {
    pub scene: Scene,
    pub look: Look,
    pub settings: RenderSettings,
    accel: SceneAccel,
    primary: Option<PrimaryFrame>,
    sums: Vec<gather::FragmentSums>,
    passes_done: u32,
    image: Option<Image>,
    stats: Stats,
}

impl Renderer {
    /// Plans the frame and builds only the structures it needs.
    pub fn new(scene: Scene, look: Look, settings: RenderSettings) -> Self {
        let plan = Plan::new(&scene, &look, &settings);
        let mut accel = SceneAccel::build(
            &scene.fur,
            scene.skin.as_ref(),
            plan.hair_bvh,
            plan.skin_bvh,
        );
        let mut stats = Stats {
            timings_secs: Vec::new(),
            rays: Default::default(),
            passes: 0,
            plan,
        };
        if stats.plan.object_bvh {
            let t = Instant::now();
            accel.objects = crate::accel::ObjectBvh::build(&scene.emitters);
            stats.time("object bvh", t.elapsed().as_secs_f64());
        }
        if accel.hair.is_some() {
            stats.time("hair bvh", accel.hair_build_secs);
        }
        if accel.skin.is_some() {
            stats.time("skin bvh", accel.skin_build_secs);
        }
        Self {
            scene,
            look,
            settings,
            accel,
            primary: None,
            sums: Vec::new(),
            passes_done: 0,
            image: None,
            stats,
        }
    }

    pub fn plan(&self) -> &Plan {
        &self.stats.plan
    }

    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    pub fn stats_mut(&mut self) -> &mut Stats {
        &mut self.stats
    }

    pub fn accel(&self) -> &SceneAccel {
        &self.accel
    }

    /// Runs the primary pass if it has not run for this camera and resolution.
    pub fn primary(&mut self) -> &PrimaryFrame {
        let (scene, accel, settings, stats) =
            (&self.scene, &self.accel, &self.settings, &mut self.stats);
        self.primary.get_or_insert_with(|| {
            let t = Instant::now();
            let frame = primary::trace(scene, accel, settings.samples_per_pixel, settings.seed);
            stats.rays.primary += frame.fragments.len() as u64;
            stats.time("primary", t.elapsed().as_secs_f64());
            frame
        })
    }

    /// Changes the look, keeping geometry, BVHs and primary visibility. The gather
    /// sums restart (finer invalidation by parameter comes with the cache).
    pub fn set_look(&mut self, look: Look) {
        let plan = Plan::new(&self.scene, &look, &self.settings);
        self.look = look;
        self.stats.plan = plan;
        self.sums.clear();
        self.passes_done = 0;
        self.stats.passes = 0;
        self.image = None;
    }

    /// Coverage of every pixel, from this renderer's own primary pass (no new
    /// rays): the mask studies use to score only the pixels the object covers.
    pub fn coverage(&mut self) -> Image {
        aov::coverage(self.primary())
    }

    pub fn passes_done(&self) -> u32 {
        self.passes_done
    }

    /// Adds one progressive gather pass (cone-shell beauty only; other outputs are
    /// complete after the primary pass).
    pub fn run_pass(&mut self) {
        self.primary();
        let Renderer {
            scene,
            look,
            settings,
            accel,
            primary,
            sums,
            passes_done,
            image,
            stats,
        } = self;
        let Some(frame) = primary.as_ref() else {
            return;
        };
        if stats.plan.aov == Aov::Beauty
            && stats.plan.model == crate::shading::Model::ConeShell.name()
        {
            if sums.len() != frame.fragments.len() {
                *sums = vec![gather::FragmentSums::default(); frame.fragments.len()];
            }
            let t = Instant::now();
            let rays = gather::run_pass(scene, look, settings, accel, frame, sums, *passes_done);
            stats.rays.diffuse += rays.diffuse;
            stats.rays.specular += rays.specular;
            stats.rays.skin += rays.skin;
            stats.time("gather", t.elapsed().as_secs_f64());
        }
        *passes_done += 1;
        stats.passes = *passes_done;
        *image = None;
    }

    /// Renders the frame's output (the plan's AOV) and returns it, linear: runs the
    /// planned passes that have not run yet, then resolves.
    pub fn render(&mut self) -> &Image {
        while self.passes_done < self.stats.plan.passes {
            self.run_pass();
        }
        self.resolve()
    }

    /// The image from the passes run so far.
    pub fn resolve(&mut self) -> &Image {
        self.primary();
        let Renderer {
            scene,
            look,
            settings,
            accel,
            primary,
            sums,
            image,
            stats,
            ..
        } = self;
        image.get_or_insert_with(|| {
            let Some(frame) = primary.as_ref() else {
                return Image::new(scene.camera.width, scene.camera.height);
            };
            let t = Instant::now();
            let (img, stage) = match settings.aov {
                Aov::Beauty => match look.model {
                    crate::shading::Model::ConeShell => {
                        if sums.len() != frame.fragments.len() {
                            *sums = vec![gather::FragmentSums::default(); frame.fragments.len()];
                        }
                        (gather::resolve(scene, look, frame, sums), "resolve")
                    }
                    crate::shading::Model::KajiyaKay => (
                        aov::point_lit_beauty(scene, look, frame, glam::Vec3::ZERO),
                        "shade",
                    ),
                },
                Aov::Coverage => (aov::coverage(frame), "coverage"),
                Aov::Depth => (aov::depth(frame), "depth"),
                Aov::Tangent => (aov::tangent(frame), "tangent"),
                Aov::Ao => {
                    let (img, rays) = aov::ambient_occlusion(
                        scene,
                        accel,
                        frame,
                        settings.ao_samples,
                        settings.seed,
                    );
                    stats.rays.ao += rays;
                    (img, "ao")
                }
            };
            stats.time(stage, t.elapsed().as_secs_f64());
            img
        })
    }

    /// The output as it should look in a PNG: tone-mapped beauty, or the AOV mapped
    /// to [0, 1] for display. Returns the image and whether it is sRGB-encoded.
    pub fn display_image(&mut self) -> (Image, bool) {
        let aov = self.settings.aov;
        let img = self.render().clone();
        match aov {
            Aov::Beauty => (img, true),
            Aov::Depth => (aov::depth_for_display(&img), false),
            Aov::Tangent => (aov::tangent_for_display(&img), false),
            Aov::Coverage | Aov::Ao => (img, false),
        }
    }
}
