//! Gather passes (docs/design.md step 4): each pass adds N_d diffuse and N_s specular
//! cone-shell rays to every active cache node and to every hair hit whose strand is
//! not cached for that lobe, and N skin rays (cosine-weighted) to every skin hit,
//! refining running sums. Every shading point counts its own passes, so a point that
//! a look change reset (or a cancelled pass skipped) catches up while the rest wait.
//! `resolve` turns the sums into pixels; `preview` runs a thinned pass for a quick look.

use std::sync::atomic::{AtomicBool, Ordering};

use glam::Vec3;
use rayon::prelude::*;

use super::primary::{Fragment, FragmentKind, PrimaryFrame};
use super::resolve::fragment_taps;
use super::RenderSettings;
use crate::accel::support::SkinBound;
use crate::accel::SceneAccel;
use crate::cache::{CacheLayout, CacheLobe, Node, Taps};
use crate::density::{DensityField, OwnStrand};
use crate::scene::env_draws::PassDraws;
use crate::scene::Scene;
use crate::shading::cone_shell::{ConeShell, Lobe};
use crate::shading::gather::{
    gather_lobe_mis, CosineLobe, GatherLobe, Incident, Lights, LobeSum, ShellLobe, Stream,
};
use crate::shading::pool::{gather_pool_mis, PoolScratch};
use crate::shading::{occlusion, Look, Occlusion};

/// Running sums of one fragment: diffuse (or skin irradiance) and specular.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FragmentSums {
    pub diffuse: LobeSum,
    pub specular: LobeSum,
}

impl FragmentSums {
    pub fn lobe_mut(&mut self, lobe: CacheLobe) -> &mut LobeSum {
        match lobe {
            CacheLobe::Diffuse => &mut self.diffuse,
            CacheLobe::Specular => &mut self.specular,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct GatherRays {
    pub diffuse: u64,
    pub specular: u64,
    pub skin: u64,
}

impl GatherRays {
    pub fn total(&self) -> u64 {
        self.diffuse + self.specular + self.skin
    }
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
    /// Where hair lobes also sample the environment (the plan's choice).
    env: Option<&'a crate::scene::env_sampling::EnvSampler>,
    /// Each pass's draws from `env`'s table, shared by every point.
    draws: Option<&'a PassDraws<'a>>,
    /// Where gathers also sample the emitters by area.
    emitters: Option<&'a crate::scene::emitter_sampling::EmitterSampler>,
    occlusion: Occlusion,
    rho: f32,
    /// The groom's density field and its scale ρ_f, in density-field mode.
    field: Option<&'a DensityField>,
    field_rho: f32,
}

/// Where a gather ray starts in the fur coat: height h_O and occlusion normal N_O.
#[derive(Clone, Copy)]
struct CoatPoint {
    height: f32,
    normal: Vec3,
    /// A plane the skin lies below, for rays that provably miss it.
    skin: SkinBound,
    /// The strand the ray leaves from: true-hair occlusion ignores it, since the
    /// cone-shell weight already holds the strand's own shadowing (docs/model.md
    /// §4); so does the density field, which takes its share out.
    strand: Option<u32>,
    /// Where rays start, and the strand's own piece there as the density field
    /// holds it (only in density-field mode, on strands).
    origin: Vec3,
    own: Option<OwnStrand>,
}

impl<'a> Lighting<'a> {
    /// V·L along `dir` from the coat point, and where the ray meets an emitter first
    /// with the emitter strategy's density of `dir` (for MIS); `env` is the
    /// environment's radiance along `dir` where a draw already holds it.
    #[inline]
    fn incident(&self, dir: Vec3, coat: CoatPoint, env: Option<Vec3>) -> Incident {
        let origin = coat.origin;
        let emitted = self
            .accel
            .objects
            .as_ref()
            .and_then(|o| o.closest(origin, dir, 0.0, f32::INFINITY));
        let tmax = emitted.map_or(f32::INFINITY, |e| e.t);
        let emitter = emitted.map(|h| {
            let pdf = self
                .emitters
                .map_or(0.0, |s| s.pdf(h.emitter, h.t, dir, h.normal));
            (h.t, pdf)
        });
        let dark = Incident {
            radiance: Vec3::ZERO,
            emitter,
        };
        if self.blocked(dir, coat, tmax) {
            return dark;
        }
        let v = self.volume_visibility(dir, coat, tmax);
        if v == 0.0 {
            return dark;
        }
        let l = match emitted {
            Some(h) => self.scene.emitters[h.emitter as usize].radiance,
            None => env.unwrap_or_else(|| self.scene.environment.radiance(dir)),
        };
        Incident {
            radiance: l * v,
            emitter,
        }
    }

    /// For a pool, which meets no emitter: V·L along `dir` with nothing traced
    /// in the way, the environment's radiance along `dir` kept in `env` for the
    /// other points of the pool.
    #[inline]
    fn open_incident(&self, dir: Vec3, coat: CoatPoint, env: &mut Option<Vec3>) -> Vec3 {
        let v = self.volume_visibility(dir, coat, f32::INFINITY);
        if v == 0.0 {
            return Vec3::ZERO;
        }
        v * *env.get_or_insert_with(|| self.scene.environment.radiance(dir))
    }

    /// Whether the skin or a hair (as the mode traces them) is in the way along
    /// `dir` from the coat point, before `tmax`.
    #[inline]
    fn blocked(&self, dir: Vec3, coat: CoatPoint, tmax: f32) -> bool {
        let origin = coat.origin;
        let occ = self.occlusion;
        (occ.traces_skin()
            && self
                .accel
                .skin_occluded_beyond(&coat.skin, origin, dir, tmax))
            || (occ.traces_hair()
                && self
                    .accel
                    .hair_occluded_except(origin, dir, 0.0, tmax, coat.strand))
    }

    /// The volume model's V along `dir` from the coat point, or the density
    /// field's up to `tmax` (1 where the mode has neither).
    #[inline]
    fn volume_visibility(&self, dir: Vec3, coat: CoatPoint, tmax: f32) -> f32 {
        if self.occlusion.volumetric() {
            occlusion::visibility(self.rho, coat.height, coat.normal, dir)
        } else if let Some(field) = self.field {
            // A strand point keeps its key (strand, arc length) as the camera
            // moves; a skin point has only its position.
            let key = match coat.strand {
                Some(s) => (u64::from(s) << 32) | u64::from(coat.height.to_bits()),
                None => crate::density::point_key(coat.origin),
            };
            field.transmittance(
                coat.origin,
                dir,
                tmax,
                coat.own.as_ref(),
                self.field_rho,
                key,
            )
        } else {
            1.0
        }
    }

    /// The strand's own piece at a point, where the density field needs it.
    fn own_strand(&self, strand: u32, t: f32, tangent: Vec3, radius: f32) -> Option<OwnStrand> {
        let field = self.field?;
        let length = self.scene.fur.strand_length(strand as usize);
        Some(OwnStrand::new(field, length, t, tangent, radius))
    }

    /// The light sampled from `origin` above a skin of this `normal` in the
    /// point's pass `pass`: the environment's table for that normal
    /// (`EnvSampler::oriented`) and its sun, the pass's draws where they are of
    /// that table, and the emitters as seen from there.
    fn lights(&self, origin: Vec3, normal: Vec3, pass: u32) -> Lights<'a> {
        let env = self.env.map(|e| e.oriented(normal));
        let draws = self
            .draws
            .filter(|d| env.is_some_and(|t| std::ptr::eq(t, d.table())))
            .and_then(|d| d.pass(pass));
        Lights {
            env,
            draws,
            emitters: self.emitters.map(|e| (e, origin)),
        }
    }
}

/// What one pass did: rays by kind, and how far behind the goal the shading points
/// still are (a cancelled pass, or points reset by a look change, catch up first).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassOutcome {
    pub rays: GatherRays,
    /// Active shading points (hit lobes and cache nodes) still below the goal.
    pub behind: u64,
    /// Fewest passes of any active shading point (u32::MAX when there is none).
    pub min_passes: u32,
    /// Cache nodes gathered in this pass, by lobe.
    pub nodes: [u64; 2],
}

impl PassOutcome {
    pub(super) fn merge(mut self, o: Self) -> Self {
        self.rays += o.rays;
        self.behind += o.behind;
        self.min_passes = self.min_passes.min(o.min_passes);
        self.nodes[0] += o.nodes[0];
        self.nodes[1] += o.nodes[1];
        self
    }

    fn empty() -> Self {
        Self {
            rays: GatherRays::default(),
            behind: 0,
            min_passes: u32::MAX,
            nodes: [0; 2],
        }
    }

    /// Books one active shading point after the pass.
    fn count(&mut self, passes: u32, goal: u32) {
        self.min_passes = self.min_passes.min(passes);
        if passes < goal {
            self.behind += 1;
        }
    }
}

/// The inputs of a pass that every shading point shares.
pub struct PassContext<'a> {
    pub scene: &'a Scene,
    pub look: &'a Look,
    pub settings: &'a RenderSettings,
    pub accel: &'a SceneAccel,
    /// Every active shading point below this many passes gets one more.
    pub goal: u32,
    /// Checked between work items: a set flag ends the pass early, leaving every
    /// point either untouched or one pass further (the sums stay consistent).
    pub cancel: Option<&'a AtomicBool>,
    /// The passes' shared draws from the environment's table (`scene::env_draws`),
    /// where the settings use them.
    pub draws: Option<&'a PassDraws<'a>>,
}

impl PassContext<'_> {
    fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }

    fn specular_rays(&self) -> u32 {
        if self.look.specular > 0.0 {
            self.settings.specular_rays
        } else {
            0
        }
    }

    fn lighting(&self) -> Lighting<'_> {
        Lighting {
            scene: self.scene,
            accel: self.accel,
            env: self
                .accel
                .env
                .as_ref()
                .filter(|_| self.settings.env_sampling),
            draws: self.draws,
            emitters: self
                .accel
                .emitters
                .as_ref()
                .filter(|_| self.settings.light.emitters),
            occlusion: self.look.occlusion,
            rho: self.look.density_rho,
            field: self
                .accel
                .density
                .as_ref()
                .filter(|_| self.look.occlusion.density_field()),
            field_rho: self.look.field_rho,
        }
    }
}

/// Sample stream of one shading point's pass: keyed by what the point is, never by
/// thread or order, so renders are bit-identical for any thread count and a cache
/// node keeps its stream from frame to frame.
fn point_stream(settings: &RenderSettings, item: u64, tag: u64, pass: u32) -> Stream {
    Stream::new(
        settings.gather_seed,
        item,
        tag,
        pass,
        settings.light.low_discrepancy,
    )
}

const TAG_HIT_DIFFUSE: u64 = 0x6a7e_0001;
const TAG_HIT_SPECULAR: u64 = 0x6a7e_0002;
const TAG_SKIN: u64 = 0x6a7e_0003;
const TAG_NODE: [u64; 2] = [0x0006_a7e1 << 44, 0x0006_a7e2 << 44];

/// Adds one pass of gather rays to every active shading point below the goal: the
/// lobes of hits whose strand is not cached for that lobe, skin hits, and every
/// cache node.
pub fn run_pass(
    ctx: &PassContext,
    frame: &PrimaryFrame,
    layout: &mut CacheLayout,
    sums: &mut [FragmentSums],
    shaded: &[u32],
) -> PassOutcome {
    let hits = run_hits(ctx, frame, layout, sums, shaded);
    let nodes = run_nodes(ctx, layout, [None, None]);
    hits.merge(nodes)
}

/// Where every fragment reads the cache, and which fragments are shaded at the hit:
/// both follow the layout, so they are made together.
pub fn fragment_reads(frame: &PrimaryFrame, layout: &CacheLayout) -> (Vec<[Taps; 2]>, Vec<u32>) {
    (fragment_taps(frame, layout), shaded_hits(frame, layout))
}

/// The fragments a pass shades at the hit (`run_hits`): skin hits, and strand hits
/// with a lobe their strand does not cache. Listing them once per layout spares
/// every pass a walk over all fragments, most of which only read the cache.
pub fn shaded_hits(frame: &PrimaryFrame, layout: &CacheLayout) -> Vec<u32> {
    let shaded = |f: &Fragment| match f.kind {
        FragmentKind::Background => false,
        FragmentKind::Skin => true,
        FragmentKind::Strand => CacheLobe::BOTH
            .iter()
            .any(|&lobe| !layout.is_cached(f.surface.strand, lobe)),
    };
    (0..frame.fragments.len() as u32)
        .into_par_iter()
        .filter(|&i| shaded(&frame.fragments[i as usize]))
        .collect()
}

/// Fragments per work item of `run_hits`: fixed, so the split never depends on
/// the thread count.
const HIT_CHUNK: usize = 4096;

pub(super) fn run_hits(
    ctx: &PassContext,
    frame: &PrimaryFrame,
    layout: &CacheLayout,
    sums: &mut [FragmentSums],
    shaded: &[u32],
) -> PassOutcome {
    let lighting = ctx.lighting();
    let extent = ctx.scene.extent();
    let rays = (
        ctx.settings.diffuse_rays,
        ctx.specular_rays(),
        ctx.settings.skin_rays,
    );
    sums.par_chunks_mut(HIT_CHUNK)
        .enumerate()
        .map_init(Vec::new, |scratch, (c, chunk)| {
            let mut out = PassOutcome::empty();
            let base = c * HIT_CHUNK;
            let lo = shaded.partition_point(|&h| (h as usize) < base);
            let hi = shaded.partition_point(|&h| (h as usize) < base + chunk.len());
            for &h in &shaded[lo..hi] {
                let (f, s) = (&frame.fragments[h as usize], &mut chunk[h as usize - base]);
                let item = h as u64;
                let cancelled = ctx.cancelled();
                let point = HitPoint {
                    f,
                    lighting: &lighting,
                    extent,
                };
                match f.kind {
                    FragmentKind::Background => {}
                    FragmentKind::Strand => {
                        let strand = f.surface.strand;
                        let lobes = [
                            (Lobe::Diffuse, CacheLobe::Diffuse, rays.0, TAG_HIT_DIFFUSE),
                            (
                                Lobe::Specular,
                                CacheLobe::Specular,
                                rays.1,
                                TAG_HIT_SPECULAR,
                            ),
                        ];
                        for (lobe, cache_lobe, n, tag) in lobes {
                            if n == 0 || layout.is_cached(strand, cache_lobe) {
                                continue;
                            }
                            let sum = match lobe {
                                Lobe::Diffuse => &mut s.diffuse,
                                Lobe::Specular => &mut s.specular,
                            };
                            if sum.passes < ctx.goal && !cancelled {
                                let mut stream = point_stream(ctx.settings, item, tag, sum.passes);
                                let traced =
                                    point.gather_strand(ctx, lobe, n, sum, &mut stream, scratch)
                                        as u64;
                                match lobe {
                                    Lobe::Diffuse => out.rays.diffuse += traced,
                                    Lobe::Specular => out.rays.specular += traced,
                                }
                            }
                            out.count(sum.passes, ctx.goal);
                        }
                    }
                    FragmentKind::Skin => {
                        if rays.2 == 0 {
                            continue;
                        }
                        let sum = &mut s.diffuse;
                        if sum.passes < ctx.goal && !cancelled {
                            let mut stream = point_stream(ctx.settings, item, TAG_SKIN, sum.passes);
                            out.rays.skin +=
                                point.gather_skin(ctx, rays.2, sum, &mut stream, scratch) as u64;
                        }
                        out.count(sum.passes, ctx.goal);
                    }
                }
            }
            out
        })
        .reduce(PassOutcome::empty, PassOutcome::merge)
}

/// Gathers the cache nodes below the goal; with a mask, only those it marks.
/// Without a mask, runs of `node_pool` neighbouring nodes of a strand share
/// their rays (`shading::pool`); a masked (coarse) pass gathers node by node.
pub(super) fn run_nodes(
    ctx: &PassContext,
    layout: &mut CacheLayout,
    masks: [Option<&[bool]>; 2],
) -> PassOutcome {
    let lighting = ctx.lighting();
    let mut total = PassOutcome::empty();
    for cache_lobe in CacheLobe::BOTH {
        let (lobe, n, blur) = match cache_lobe {
            CacheLobe::Diffuse => (
                Lobe::Diffuse,
                ctx.settings.diffuse_rays,
                ctx.look.blur_diffuse_rad,
            ),
            CacheLobe::Specular => (
                Lobe::Specular,
                ctx.specular_rays(),
                ctx.look.blur_specular_rad,
            ),
        };
        if n == 0 {
            continue;
        }
        let gather = NodeGather {
            ctx,
            lighting: &lighting,
            extent: ctx.scene.extent(),
            lobe,
            cache_lobe,
            n,
            blur,
            tag: TAG_NODE[cache_lobe as usize],
        };
        let mask = masks[cache_lobe as usize];
        let pool = ctx.settings.light.node_pool as usize;
        let out = if mask.is_none() && pool > 1 {
            let runs = layout.node_runs(cache_lobe, pool);
            let cache = layout.lobe_mut(cache_lobe);
            let nodes = &cache.nodes;
            let mut parts = Vec::with_capacity(runs.len());
            let mut rest = cache.sums.as_mut_slice();
            let mut at = 0;
            for run in runs {
                // Runs are in storage order; skip any node no strand lists.
                let (_, tail) = rest.split_at_mut(run.start - at);
                let (part, tail) = tail.split_at_mut(run.len());
                parts.push((&nodes[run.clone()], part));
                rest = tail;
                at = run.end;
            }
            parts
                .into_par_iter()
                .with_min_len(16)
                .map_init(NodeScratch::default, |scratch, (nodes, sums)| {
                    gather.pool(nodes, sums, scratch)
                })
                .reduce(PassOutcome::empty, PassOutcome::merge)
        } else {
            let cache = layout.lobe_mut(cache_lobe);
            cache
                .nodes
                .par_iter()
                .zip(cache.sums.par_iter_mut())
                .enumerate()
                .with_min_len(64)
                .map_init(NodeScratch::default, |scratch, (i, (node, sum))| {
                    let mut out = PassOutcome::empty();
                    if mask.is_some_and(|m| !m[i]) {
                        return out;
                    }
                    if sum.passes < ctx.goal && !ctx.cancelled() {
                        gather.one(node, sum, &mut scratch.points, &mut out);
                    }
                    out.count(sum.passes, ctx.goal);
                    out
                })
                .reduce(PassOutcome::empty, PassOutcome::merge)
        };
        total = total.merge(out);
    }
    total
}

/// Buffers a worker reuses from node to node.
#[derive(Default)]
struct NodeScratch {
    points: Vec<(f32, f32)>,
    pool: PoolScratch,
}

/// One lobe's gather at cache nodes in one pass.
struct NodeGather<'a> {
    ctx: &'a PassContext<'a>,
    lighting: &'a Lighting<'a>,
    extent: f32,
    lobe: Lobe,
    cache_lobe: CacheLobe,
    n: u32,
    blur: f32,
    tag: u64,
}

impl NodeGather<'_> {
    fn stream(&self, node: &Node, passes: u32) -> Stream {
        point_stream(
            self.ctx.settings,
            node.strand as u64,
            self.tag | node.key,
            passes,
        )
    }

    fn origin(&self, node: &Node) -> Vec3 {
        crate::accel::offset_origin(node.position, node.normal, node.radius, self.extent)
    }

    fn coat(&self, node: &Node) -> CoatPoint {
        let normal = self.ctx.scene.fur.root_normals[node.strand as usize];
        CoatPoint {
            height: node.t,
            normal,
            skin: self.ctx.accel.skin_plane(normal),
            strand: Some(node.strand),
            origin: self.origin(node),
            own: self
                .lighting
                .own_strand(node.strand, node.t, node.tangent, node.radius),
        }
    }

    fn shell(&self, node: &Node) -> ConeShell {
        ConeShell::new(self.lobe, node.tangent, node.eye, self.blur)
    }

    /// Counts `nodes` nodes gathered with `traced` rays between them.
    fn book(&self, traced: u64, nodes: u64, out: &mut PassOutcome) {
        match self.cache_lobe {
            CacheLobe::Diffuse => out.rays.diffuse += traced,
            CacheLobe::Specular => out.rays.specular += traced,
        }
        out.nodes[self.cache_lobe as usize] += nodes;
    }

    /// One node's gather on its own.
    fn one(
        &self,
        node: &Node,
        sum: &mut LobeSum,
        points: &mut Vec<(f32, f32)>,
        out: &mut PassOutcome,
    ) {
        let mut stream = self.stream(node, sum.passes);
        let (coat, shell) = (self.coat(node), self.shell(node));
        let lighting = self.lighting;
        let traced = gather_lobe_mis(
            &ShellLobe {
                shell: &shell,
                sampler: &self.ctx.settings.sampler,
            },
            &lighting.lights(coat.origin, coat.normal, sum.passes),
            self.n,
            &mut stream,
            points,
            |d, env| lighting.incident(d, coat, env),
            sum,
        );
        self.book(traced as u64, 1, out);
    }

    /// A run of neighbouring nodes: those below the goal share their rays, or
    /// gather one by one where the pool cannot share.
    fn pool(&self, nodes: &[Node], sums: &mut [LobeSum], scratch: &mut NodeScratch) -> PassOutcome {
        let ctx = self.ctx;
        let mut out = PassOutcome::empty();
        let mut active: Vec<usize> = if ctx.cancelled() {
            Vec::new()
        } else {
            (0..nodes.len())
                .filter(|&j| sums[j].passes < ctx.goal)
                .collect()
        };
        // A pool's rays meet no emitter (its open and blocked parts assume so).
        if active.len() >= 2 && self.lighting.accel.objects.is_none() {
            let shells: Vec<ConeShell> = active.iter().map(|&j| self.shell(&nodes[j])).collect();
            let lobes: Vec<ShellLobe> = shells
                .iter()
                .map(|shell| ShellLobe {
                    shell,
                    sampler: &ctx.settings.sampler,
                })
                .collect();
            let mut streams: Vec<Stream> = active
                .iter()
                .map(|&j| self.stream(&nodes[j], sums[j].passes))
                .collect();
            let points: Vec<CoatPoint> = active.iter().map(|&j| self.coat(&nodes[j])).collect();
            let lighting = self.lighting;
            let mut blocked = |k: usize, d: Vec3| lighting.blocked(d, points[k], f32::INFINITY);
            let traces = lighting.occlusion.traces_skin() || lighting.occlusion.traces_hair();
            let shared = gather_pool_mis(
                &lobes,
                &mut streams,
                &lighting.lights(points[0].origin, points[0].normal, sums[active[0]].passes),
                self.n,
                &mut scratch.pool,
                |k, d, env| lighting.open_incident(d, points[k], env),
                if traces { Some(&mut blocked) } else { None },
            );
            if let Some(traced) = shared {
                for (k, &j) in active.iter().enumerate() {
                    let sum = &mut sums[j];
                    sum.radiance += scratch.pool.radiance[k];
                    sum.weight += lobes[k].integral() as f32;
                    sum.passes += 1;
                }
                self.book(traced as u64, active.len() as u64, &mut out);
                // Gathered: none is left to gather on its own.
                active.clear();
            }
        }
        for &j in &active {
            self.one(&nodes[j], &mut sums[j], &mut scratch.points, &mut out);
        }
        for sum in sums.iter() {
            out.count(sum.passes, ctx.goal);
        }
        out
    }
}

/// A primary hit about to be shaded directly.
struct HitPoint<'a> {
    f: &'a Fragment,
    lighting: &'a Lighting<'a>,
    extent: f32,
}

impl HitPoint<'_> {
    fn origin(&self) -> Vec3 {
        let s = &self.f.surface;
        crate::accel::offset_origin(s.position, s.normal, s.radius, self.extent)
    }

    fn gather_strand(
        &self,
        ctx: &PassContext,
        lobe: Lobe,
        n: u32,
        sum: &mut LobeSum,
        stream: &mut Stream,
        scratch: &mut Vec<(f32, f32)>,
    ) -> u32 {
        let f = self.f;
        let origin = self.origin();
        let normal = self.lighting.scene.fur.root_normals[f.surface.strand as usize];
        let coat = CoatPoint {
            height: f.surface.strand_t,
            normal,
            skin: self.lighting.accel.skin_plane(normal),
            strand: Some(f.surface.strand),
            origin,
            own: self.lighting.own_strand(
                f.surface.strand,
                f.surface.strand_t,
                f.surface.tangent,
                f.surface.radius,
            ),
        };
        let blur = match lobe {
            Lobe::Diffuse => ctx.look.blur_diffuse_rad,
            Lobe::Specular => ctx.look.blur_specular_rad,
        };
        let eye = self.lighting.scene.camera.position;
        let shell = ConeShell::new(lobe, f.surface.tangent, -f.view_dir(eye), blur);
        let lighting = self.lighting;
        gather_lobe_mis(
            &ShellLobe {
                shell: &shell,
                sampler: &ctx.settings.sampler,
            },
            &lighting.lights(origin, coat.normal, sum.passes),
            n,
            stream,
            scratch,
            |d, env| lighting.incident(d, coat, env),
            sum,
        )
    }

    /// Lambert: the cosine-weighted mean of incident radiance (E/π), its rays drawn
    /// from the cosine lobe and, where the settings say so, from the light as the
    /// hair's lobes draw them.
    fn gather_skin(
        &self,
        ctx: &PassContext,
        n: u32,
        sum: &mut LobeSum,
        stream: &mut Stream,
        scratch: &mut Vec<(f32, f32)>,
    ) -> u32 {
        let origin = self.origin();
        let normal = self.f.surface.normal;
        // Skin lies at the bottom of the coat: h_O = 0 over its own normal.
        // A skin point lies on the skin, never above a plane bounding it.
        let coat = CoatPoint {
            height: 0.0,
            normal,
            skin: SkinBound::NONE,
            strand: None,
            origin,
            own: None,
        };
        let lighting = self.lighting;
        let lights = if ctx.settings.light.skin {
            lighting.lights(origin, normal, sum.passes)
        } else {
            Lights::default()
        };
        gather_lobe_mis(
            &CosineLobe { normal },
            &lights,
            n,
            stream,
            scratch,
            |d, env| lighting.incident(d, coat, env),
            sum,
        )
    }
}
