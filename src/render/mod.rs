//! The frame pipeline (docs/design.md): plan, primary pass, shading/outputs, stats. The
//! CLI and the viewer drive the same `Renderer`.

pub mod aov;
pub mod coverage;
pub mod image;
pub mod layers;
pub mod metrics;
pub mod passes;
pub mod plan;
mod preview;
pub mod primary;
pub mod resolve;
pub mod stats;

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::accel::SceneAccel;
use crate::cache::{CacheLayout, CacheLobe, CacheSettings};
use crate::scene::env_draws::PassDraws;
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

/// How the primary pass finds what each pixel sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PrimaryMethod {
    /// Stratified ray-traced sub-pixel samples (the reference).
    #[default]
    Rays,
    /// Analytic strand coverage, composited (`coverage`).
    Coverage,
}

impl PrimaryMethod {
    pub const ALL: [PrimaryMethod; 2] = [PrimaryMethod::Rays, PrimaryMethod::Coverage];

    pub fn name(self) -> &'static str {
        match self {
            PrimaryMethod::Rays => "rays",
            PrimaryMethod::Coverage => "coverage",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Primary visibility: ray-traced samples or analytic coverage.
    pub primary: PrimaryMethod,
    /// How coverage fragments overlapping in a pixel are composited.
    pub overlap: coverage::Overlap,
    /// Ray-traced sub-pixel samples (primary = rays).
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
    /// The reflection cache's densities and lattice mode (docs/design.md step 3).
    pub cache: CacheSettings,
    /// Gather half the rays from the environment's own density (MIS with the
    /// cone-shell's), where the environment is not constant.
    pub env_sampling: bool,
    /// What the light sampling does beyond that (each part can be turned off to
    /// measure it on its own; all are on by default).
    pub light: LightSampling,
}

/// The parts of light sampling that `bench --noise --ablation` measures one by one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LightSampling {
    /// Split the environment's sun off and sample its cap on its own.
    pub sun_split: bool,
    /// The skin's Lambert gather samples the light (MIS) as the hair's lobes do.
    pub skin: bool,
    /// Low-discrepancy points continued across passes instead of independent ones.
    pub low_discrepancy: bool,
    /// Emissive objects sampled by area (MIS), not only found by the lobes' rays.
    pub emitters: bool,
    /// The environment's table reads each cell at its centre and corners (else at
    /// its centre alone).
    pub table_corners: bool,
    /// Cache nodes, neighbours along one strand, that share every ray they draw
    /// (`shading::pool`); 1 shares none.
    pub node_pool: u32,
    /// The table's rays of a pass take its shared draws (`scene::env_draws`)
    /// instead of sampling the table each.
    pub env_draws: bool,
    /// Each point samples the environment's table for its skin normal
    /// (`EnvSampler::oriented`), not the whole sphere's. Off by default: it lowers
    /// the noise under the sky with a sun, on the bunny and on the default preset,
    /// but raises it under the forest map (`bench --noise --ablation`), and no
    /// preset may get noisier.
    pub oriented_tables: bool,
}

impl Default for LightSampling {
    fn default() -> Self {
        Self {
            sun_split: true,
            skin: true,
            low_discrepancy: true,
            emitters: true,
            table_corners: true,
            node_pool: NODE_POOL,
            oriented_tables: false,
            env_draws: true,
        }
    }
}

/// Cache nodes share no rays by default (1). Pools of `SHARED_NODE_POOL` gather
/// less noise per second on stills (`bench --noise --ablation`), but the lattice
/// nodes they gather flicker more under a moving camera (tests/cache.rs), so they
/// are not on by default.
pub const NODE_POOL: u32 = 1;

/// The pool size measured against the default.
pub const SHARED_NODE_POOL: u32 = 4;

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            primary: PrimaryMethod::Rays,
            overlap: coverage::Overlap::Masks,
            samples_per_pixel: 4,
            passes: 4,
            diffuse_rays: 8,
            specular_rays: 8,
            skin_rays: 4,
            sampler: Sampler::RaisedTriangle {
                raise: crate::shading::sampling::TALK_RAISE,
            },
            ao_samples: 8,
            seed: 1,
            gather_seed: 1,
            exposure_stops: 0.0,
            aov: Aov::Beauty,
            cache: CacheSettings::default(),
            env_sampling: true,
            light: LightSampling::default(),
        }
    }
}

pub struct Renderer {
    pub scene: Scene,
    pub look: Look,
    pub settings: RenderSettings,
    accel: SceneAccel,
    stats: Stats,
    frame: FrameState,
    cache: CacheUse,
    /// Running sums of every fragment (only the hits shaded at the hit write them).
    sums: Vec<passes::FragmentSums>,
    progress: Progress,
    image: Option<Image>,
    /// Buffers a preview saves the sums into, kept between previews.
    preview_saved: preview::Saved,
    /// Lattice points per mean strand length of the density field to build:
    /// the full resolution, or a coarse one for fur a preview draws first.
    field_voxels_per_length: f32,
}

/// Primary visibility and what depends on it alone; redone with the camera, the
/// pixel samples or the groom.
#[derive(Default)]
struct FrameState {
    primary: Option<PrimaryFrame>,
    /// The last primary frame's fragment list, emptied, for the next coverage
    /// frame to build in: as the camera moves, each new frame reuses its memory.
    spare_fragments: Vec<primary::Fragment>,
    /// Per pixel, the environment its background fragments see.
    background: Vec<glam::Vec3>,
}

/// The cache layout and the per-fragment lists made from it; redone together.
#[derive(Default)]
struct CacheUse {
    layout: Option<CacheLayout>,
    /// Where each fragment reads the cache.
    taps: Vec<[crate::cache::Taps; 2]>,
    /// The fragments shaded at the hit rather than read from the cache.
    shaded: Vec<u32>,
    /// The hits a preview shades at the hit (a subset of `shaded`).
    coarse: preview::CoarseHits,
}

impl CacheUse {
    /// Builds the per-fragment lists of `layout` for `frame` and keeps them.
    fn set(&mut self, frame: &PrimaryFrame, layout: CacheLayout) {
        (self.taps, self.shaded) = passes::fragment_reads(frame, &layout);
        self.coarse = preview::CoarseHits::new(frame, &self.shaded);
        self.layout = Some(layout);
    }
}

/// How far the passes have come: a small value a preview copies and puts back.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Progress {
    /// The pass count every active shading point is brought to.
    pass_goal: u32,
    /// Points below the goal after the last pass (u64::MAX: unknown, after a reset).
    behind: u64,
    /// Passes every active shading point has received.
    passes_done: u32,
}

impl Progress {
    /// Some points were reset: they catch up to the goal before it moves on.
    fn catch_up(&mut self) {
        self.behind = u64::MAX;
        self.passes_done = 0;
    }
}

/// Which stages a change threw away (docs/design.md: invalidation by stage).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Invalidation {
    /// Primary visibility (and everything after it).
    pub primary: bool,
    /// The cache layout was redone (surviving nodes keep their sums).
    pub layout: bool,
    /// Diffuse (and skin) sums reset.
    pub diffuse: bool,
    /// Specular sums reset.
    pub specular: bool,
    /// The image must be resolved again (nothing regathered when only this is set).
    pub image: bool,
    /// Cache nodes whose sums a relayout kept (both lobes).
    pub carried_nodes: usize,
}

impl Invalidation {
    /// Everything thrown away: new visibility (a new pane, a regrown groom).
    pub const ALL: Invalidation = Invalidation {
        primary: true,
        layout: true,
        diffuse: true,
        specular: true,
        image: true,
        carried_nodes: 0,
    };
}

/// The cache settings a frame actually lays out: no specular nodes when k_s = 0,
/// none at all outside cone-shell beauty.
pub(crate) fn effective_cache(look: &Look, settings: &RenderSettings) -> Option<CacheSettings> {
    let gathering = settings.aov == Aov::Beauty && look.model == crate::shading::Model::ConeShell;
    let mut c = settings.cache;
    if !gathering || !c.enabled {
        return None;
    }
    if look.specular <= 0.0 || settings.specular_rays == 0 {
        c.specular_density = 0.0;
    }
    if settings.diffuse_rays == 0 {
        c.diffuse_density = 0.0;
    }
    Some(c)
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
            coverage: None,
            peak_memory_bytes: None,
            estimated_error: None,
        };
        if stats.plan.object_bvh {
            let t = Instant::now();
            accel.objects = crate::accel::ObjectBvh::build(&scene.emitters);
            accel.emitters = crate::scene::emitter_sampling::EmitterSampler::build(&scene.emitters);
            stats.time("object bvh", t.elapsed().as_secs_f64());
        }
        if accel.hair.is_some() {
            stats.time("hair bvh", accel.hair_build_secs);
        }
        if accel.skin.is_some() {
            stats.time("skin bvh", accel.skin_build_secs);
        }
        let mut renderer = Self {
            scene,
            look,
            settings,
            accel,
            stats,
            frame: FrameState::default(),
            cache: CacheUse::default(),
            sums: Vec::new(),
            progress: Progress::default(),
            image: None,
            preview_saved: Default::default(),
            field_voxels_per_length: crate::density::VOXELS_PER_LENGTH,
        };
        // What the BVH build above leaves to the plan's later needs (the
        // environment's table), built where a settings change builds it too.
        renderer.build_missing_bvhs();
        renderer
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
        let spare = &mut self.frame.spare_fragments;
        self.frame.primary.get_or_insert_with(|| {
            let t = Instant::now();
            let frame = match settings.primary {
                PrimaryMethod::Rays => {
                    // Only coverage builds in the spare list; rays free it.
                    drop(std::mem::take(spare));
                    let frame =
                        primary::trace(scene, accel, settings.samples_per_pixel, settings.seed);
                    stats.rays.primary += frame.fragments.len() as u64;
                    frame
                }
                PrimaryMethod::Coverage => {
                    let (frame, c) = coverage::rasterise_reusing(
                        scene,
                        accel,
                        settings.overlap,
                        std::mem::take(spare),
                    );
                    stats.rays.primary += c.rays;
                    stats.coverage = Some(c);
                    frame
                }
            };
            stats.time("primary", t.elapsed().as_secs_f64());
            frame
        })
    }

    /// Whether passes gather at all: cone-shell beauty only.
    fn gathers(&self) -> bool {
        self.stats.plan.aov == Aov::Beauty
            && self.stats.plan.model == crate::shading::Model::ConeShell.name()
    }

    /// The skin's bounds, built on the first pass whose rays meet the skin rather
    /// than with the BVH: a frame that never traces skin occlusion never pays for them.
    fn ensure_skin_bounds(&mut self) {
        if !(self.gathers() && self.look.occlusion.traces_skin()) {
            return;
        }
        if let Some(secs) = self
            .scene
            .skin
            .as_ref()
            .and_then(|mesh| self.accel.build_skin_bounds(mesh))
        {
            self.stats.time("skin bounds", secs);
        }
    }

    fn ensure_layout(&mut self) {
        if self.cache.layout.is_some() {
            return;
        }
        self.primary();
        let Some(frame) = self.frame.primary.as_ref() else {
            return;
        };
        let t = Instant::now();
        let visible = primary::visible_strands(frame);
        let layout = CacheLayout::build(
            &self.scene.fur,
            &self.scene.camera.rays(),
            &visible,
            effective_cache(&self.look, &self.settings),
        );
        self.stats.plan.cache = Some(layout.summary());
        self.cache.set(frame, layout);
        self.stats.time("cache layout", t.elapsed().as_secs_f64());
    }

    /// Changes the look, keeping geometry, BVHs and primary visibility; resets only
    /// the sums the change makes stale.
    pub fn set_look(&mut self, look: Look) -> Invalidation {
        let settings = self.settings.clone();
        self.update(look, settings)
    }

    /// Changes look and settings together, throwing away only the stages that
    /// depend on what changed (docs/design.md): colours re-resolve; β_d or β_s reset
    /// their lobe; ρ, occlusion mode, sampler or gather seed reset both; cache
    /// densities relay the cache, keeping every surviving node's sums; pixel samples
    /// or the primary seed redo primary visibility.
    pub fn update(&mut self, look: Look, settings: RenderSettings) -> Invalidation {
        let (old_look, old_settings) = (&self.look, &self.settings);
        let mut inv = Invalidation {
            primary: settings.samples_per_pixel != old_settings.samples_per_pixel
                || settings.seed != old_settings.seed
                || settings.primary != old_settings.primary
                || settings.overlap != old_settings.overlap,
            ..Default::default()
        };
        let both = look.occlusion != old_look.occlusion
            || look.density_rho != old_look.density_rho
            || look.field_rho != old_look.field_rho
            || settings.sampler != old_settings.sampler
            || settings.env_sampling != old_settings.env_sampling
            || settings.light != old_settings.light
            || settings.gather_seed != old_settings.gather_seed;
        inv.diffuse = both || look.blur_diffuse_rad != old_look.blur_diffuse_rad;
        inv.specular = both || look.blur_specular_rad != old_look.blur_specular_rad;
        inv.layout = effective_cache(&look, &settings) != effective_cache(old_look, old_settings);
        inv.image = inv.primary
            || inv.layout
            || inv.diffuse
            || inv.specular
            || look != *old_look
            || settings != *old_settings;
        let specular_was_off =
            effective_cache(old_look, old_settings).is_none() || old_look.specular <= 0.0;
        let tables = |l: &LightSampling| (l.sun_split, l.table_corners, l.oriented_tables);
        if tables(&settings.light) != tables(&old_settings.light) {
            // The table is built with or without the sun split off.
            self.accel.env = None;
        }
        self.look = look;
        self.settings = settings;
        self.stats.plan = Plan::new(&self.scene, &self.look, &self.settings);
        self.build_missing_bvhs();
        if inv.primary {
            self.reset_primary();
            return Invalidation {
                layout: true,
                diffuse: true,
                specular: true,
                ..inv
            };
        }
        if inv.layout {
            inv.carried_nodes = self.relayout();
        }
        if inv.diffuse {
            self.reset_lobe(CacheLobe::Diffuse);
        }
        if inv.specular {
            self.reset_lobe(CacheLobe::Specular);
        }
        if inv.diffuse || inv.specular || inv.layout || specular_was_off {
            // Some points may now be below the goal: let them catch up first.
            self.progress.catch_up();
            self.stats.passes = 0;
        }
        if let Some(layout) = &self.cache.layout {
            self.stats.plan.cache = Some(layout.summary());
        }
        if inv.image {
            self.image = None;
        }
        inv
    }

    /// A change of settings may need a BVH the first plan left out (rays after
    /// coverage, true-hair occlusion) or the environment's sampling table: build it
    /// now, once.
    fn build_missing_bvhs(&mut self) {
        if self.stats.plan.hair_bvh && self.accel.hair.is_none() && !self.scene.fur.is_empty() {
            let t = Instant::now();
            self.accel.hair = Some(crate::accel::HairBvh::build(&self.scene.fur));
            self.stats.time("hair bvh", t.elapsed().as_secs_f64());
        }
        if self.stats.plan.density_field && self.accel.density.is_none() {
            self.accel.density = crate::density::DensityField::build_at(
                &self.scene.fur,
                self.field_voxels_per_length,
            );
            if let Some(f) = &self.accel.density {
                self.stats.time("density field", f.build_secs);
            }
        }
        if self.stats.plan.env_sampling && self.accel.env.is_none() {
            let t = Instant::now();
            let env = &self.scene.environment;
            let light = self.settings.light;
            self.accel.env = crate::scene::env_sampling::EnvSampler::build_full(
                env,
                light.sun_split,
                light.table_corners,
                light.oriented_tables,
            );
            self.stats.time("env sampler", t.elapsed().as_secs_f64());
        }
        if self.stats.plan.env_sampling {
            self.stats.plan.light_sampling = self.accel.env.as_ref().map(|e| e.describe());
        }
    }

    /// Moves the camera: primary visibility and everything after it are redone; the
    /// BVHs stay.
    pub fn set_camera(&mut self, camera: crate::scene::Camera) {
        self.scene.camera = camera;
        self.stats.plan = Plan::new(&self.scene, &self.look, &self.settings);
        self.build_missing_bvhs();
        self.reset_primary();
    }

    /// Replaces the fur (a regrown groom): the hair BVH is rebuilt only if the plan
    /// traces hair, and primary visibility and everything after it are redone; the
    /// skin and object BVHs and the environment's table stay.
    pub fn set_fur(&mut self, fur: crate::scene::Fur) -> Invalidation {
        self.field_voxels_per_length = crate::density::VOXELS_PER_LENGTH;
        self.install_fur(fur)
    }

    /// As `set_fur`, for fur that a preview draws until the whole groom follows
    /// (`Fur::simplified`'s strands): its density field, where the plan needs
    /// one, is built at half the lattice points per length (an eighth of the
    /// points), so a groom edit reaches its first image within the preview's
    /// budget; the whole groom's `set_fur` builds the full one.
    pub fn set_preview_fur(&mut self, fur: crate::scene::Fur) -> Invalidation {
        self.field_voxels_per_length = 0.5 * crate::density::VOXELS_PER_LENGTH;
        self.install_fur(fur)
    }

    fn install_fur(&mut self, fur: crate::scene::Fur) -> Invalidation {
        self.scene.fur = fur;
        self.accel.hair = None;
        self.accel.density = None;
        self.stats.plan = Plan::new(&self.scene, &self.look, &self.settings);
        self.build_missing_bvhs();
        self.reset_primary();
        Invalidation::ALL
    }

    /// Replaces the environment (another map, a rotation, an intensity): its
    /// sampling table is rebuilt and every gathered sum restarts; visibility, the
    /// cache layout and the BVHs stay.
    pub fn set_environment(&mut self, environment: crate::scene::Environment) -> Invalidation {
        self.scene.environment = environment;
        self.accel.env = None;
        self.stats.plan = Plan::new(&self.scene, &self.look, &self.settings);
        self.build_missing_bvhs();
        for lobe in CacheLobe::BOTH {
            self.reset_lobe(lobe);
        }
        if let Some(layout) = &self.cache.layout {
            self.stats.plan.cache = Some(layout.summary());
        }
        self.frame.background.clear();
        self.progress.catch_up();
        self.stats.passes = 0;
        self.image = None;
        Invalidation {
            primary: false,
            layout: false,
            diffuse: true,
            specular: true,
            image: true,
            carried_nodes: 0,
        }
    }

    fn reset_primary(&mut self) {
        if let Some(frame) = self.frame.primary.take() {
            self.frame.spare_fragments = frame.fragments;
            self.frame.spare_fragments.clear();
        }
        self.frame.background.clear();
        self.cache = CacheUse::default();
        self.sums.clear();
        self.progress = Progress::default();
        self.stats.passes = 0;
        self.image = None;
    }

    fn relayout(&mut self) -> usize {
        let Some(old) = self.cache.layout.take() else {
            return 0;
        };
        let Some(frame) = self.frame.primary.as_ref() else {
            return 0;
        };
        let t = Instant::now();
        let mut layout = CacheLayout::build(
            &self.scene.fur,
            &self.scene.camera.rays(),
            &primary::visible_strands(frame),
            effective_cache(&self.look, &self.settings),
        );
        let carried = layout.carry_sums_from(&old);
        // Hits whose lobe has just left the cache hold sums from before: start over.
        // Hits whose lobe has just entered it forget theirs too, so only hits shaded
        // at the hit ever hold sums (what `reset_lobe` relies on): a read of nodes
        // not yet gathered falls back to the hit's own sums, which must not be stale.
        if self.sums.len() == frame.fragments.len() {
            for (f, s) in frame.fragments.iter().zip(self.sums.iter_mut()) {
                if f.kind != primary::FragmentKind::Strand {
                    continue;
                }
                let strand = f.surface.strand;
                for lobe in CacheLobe::BOTH {
                    if old.is_cached(strand, lobe) != layout.is_cached(strand, lobe) {
                        *s.lobe_mut(lobe) = Default::default();
                    }
                }
            }
        }
        self.cache.set(frame, layout);
        self.stats.time("cache layout", t.elapsed().as_secs_f64());
        carried
    }

    fn reset_lobe(&mut self, lobe: CacheLobe) {
        if self.cache.layout.is_some() {
            // Only the hits shaded at the hit hold sums a pass wrote; the others read
            // the cache (a relayout resets a hit whose lobe leaves it). Touching just
            // these spares a β change a walk over every fragment.
            for &h in &self.cache.shaded {
                if let Some(s) = self.sums.get_mut(h as usize) {
                    *s.lobe_mut(lobe) = Default::default();
                }
            }
        } else {
            for s in &mut self.sums {
                *s.lobe_mut(lobe) = Default::default();
            }
        }
        if let Some(layout) = &mut self.cache.layout {
            layout.reset(lobe);
        }
    }

    /// Coverage of every pixel, from this renderer's own primary pass (no new
    /// rays): the mask studies use to score only the pixels the object covers.
    pub fn coverage(&mut self) -> Image {
        aov::coverage(self.primary())
    }

    /// Fragments of the primary frame (0 before the primary pass).
    pub fn fragment_count(&self) -> usize {
        self.frame.primary.as_ref().map_or(0, |f| f.fragments.len())
    }

    /// Passes every active shading point has received.
    pub fn passes_done(&self) -> u32 {
        self.progress.passes_done
    }

    /// Adds one progressive gather pass (cone-shell beauty only; other outputs are
    /// complete after the primary pass).
    pub fn run_pass(&mut self) -> Option<passes::PassOutcome> {
        self.run_pass_cancellable(None)
    }

    /// One pass that stops early when `cancel` is set; what it did stays valid and
    /// the next pass completes the points it skipped.
    pub fn run_pass_cancellable(
        &mut self,
        cancel: Option<&std::sync::atomic::AtomicBool>,
    ) -> Option<passes::PassOutcome> {
        self.gather_pass(cancel, None)
    }

    /// One pass; with strides (per lobe), only every stride-th cache node along a strand is
    /// gathered and the rest interpolated (a preview).
    fn gather_pass(
        &mut self,
        cancel: Option<&std::sync::atomic::AtomicBool>,
        node_stride: Option<[usize; 2]>,
    ) -> Option<passes::PassOutcome> {
        self.ensure_layout();
        let gathering = self.gathers();
        self.ensure_skin_bounds();
        let Renderer {
            scene,
            look,
            settings,
            accel,
            frame,
            cache,
            sums,
            progress,
            image,
            stats,
            ..
        } = self;
        let (Some(frame), Some(layout)) = (frame.primary.as_ref(), cache.layout.as_mut()) else {
            return None;
        };
        let mut outcome = None;
        if gathering {
            if sums.len() != frame.fragments.len() {
                *sums = vec![passes::FragmentSums::default(); frame.fragments.len()];
            }
            let goal = if progress.behind > 0 {
                progress.pass_goal
            } else {
                progress.pass_goal + 1
            };
            let draws = accel
                .env
                .as_ref()
                .filter(|_| settings.env_sampling && settings.light.env_draws)
                .map(|table| PassDraws::new(table, &scene.environment, settings.gather_seed, goal));
            let ctx = passes::PassContext {
                scene,
                look,
                settings,
                accel,
                goal,
                cancel,
                draws: draws.as_ref(),
            };
            let t = Instant::now();
            let out = match node_stride {
                Some(stride) => {
                    preview::run_coarse_pass(&ctx, frame, layout, sums, &cache.coarse, stride)
                }
                None => passes::run_pass(&ctx, frame, layout, sums, &cache.shaded),
            };
            stats.rays.diffuse += out.rays.diffuse;
            stats.rays.specular += out.rays.specular;
            stats.rays.skin += out.rays.skin;
            stats.time("gather", t.elapsed().as_secs_f64());
            progress.pass_goal = goal.max(1);
            progress.behind = out.behind;
            progress.passes_done = if out.min_passes == u32::MAX {
                progress.pass_goal
            } else {
                out.min_passes
            };
            outcome = Some(out);
        } else {
            progress.pass_goal += 1;
            progress.passes_done = progress.pass_goal;
        }
        stats.passes = progress.passes_done;
        *image = None;
        outcome
    }

    /// Renders the frame's output (the plan's AOV) and returns it, linear: runs the
    /// planned passes that have not run yet, then resolves.
    pub fn render(&mut self) -> &Image {
        while self.progress.passes_done < self.stats.plan.passes {
            self.run_pass();
        }
        self.resolve()
    }

    /// Forgets the resolved image so the next `resolve` runs again (benchmarks).
    pub fn forget_image(&mut self) {
        self.image = None;
    }

    /// Hits a preview shades at the hit: (skin, strand). Skin hits gather the
    /// diffuse lobe only, strand hits both; node strides do not thin them.
    pub fn preview_hits(&self) -> (usize, usize) {
        (self.cache.coarse.skin, self.cache.coarse.strands())
    }

    /// The image resolved last, if nothing has changed since.
    pub fn image(&self) -> Option<&Image> {
        self.image.as_ref()
    }

    /// The primary frame, cache layout and hit sums as they stand (after `resolve`),
    /// for studies that read shading at fixed visibility (the flicker figure).
    pub fn shading_state(&self) -> Option<(&PrimaryFrame, &CacheLayout, &[passes::FragmentSums])> {
        Some((
            self.frame.primary.as_ref()?,
            self.cache.layout.as_ref()?,
            &self.sums,
        ))
    }

    /// The output as it should look in a PNG: tone-mapped beauty, or the AOV mapped
    /// to [0, 1] for display. Returns the image and whether it is sRGB-encoded.
    pub fn display_image(&mut self) -> (Image, bool) {
        self.render();
        self.display_resolved()
    }

    /// As `display_image`, from the passes run so far (a render stopped early).
    pub fn display_resolved(&mut self) -> (Image, bool) {
        let aov = self.settings.aov;
        let img = self.resolve().clone();
        match aov {
            Aov::Beauty => (img, true),
            Aov::Depth => (aov::depth_for_display(&img), false),
            Aov::Tangent => (aov::tangent_for_display(&img), false),
            Aov::Coverage | Aov::Ao => (img, false),
        }
    }
}
