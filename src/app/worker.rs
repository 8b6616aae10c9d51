//! The render worker: one thread that owns a `Renderer` per pane and runs their
//! passes in turn. The UI thread only posts parameters and takes the latest finished
//! frames; it never waits on a pass. A new post cancels the pass in flight (between
//! work items) and the renderers restart only the stages the change invalidated.
//!
//! What a change throws away: colours re-resolve; β_s regathers the specular lobe,
//! β_d the diffuse, and ρ, the mode or the sampler both; cache densities relay the
//! cache, keeping every surviving node; the camera redoes primary visibility; a
//! groom change regrows the fur (and the hair BVH only if something traces hair);
//! an environment change rebuilds its sampling table. Until the first full pass
//! after a change lands, a one-ray preview at full resolution shows it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;

use crate::preset::{EnvironmentSection, FurSection, Preset};
use crate::render::metrics::PassVariance;
use crate::render::{Invalidation, RenderSettings, Renderer};
use crate::scene::{Camera, Scene};
use crate::shading::{Look, Occlusion};

/// The preview after a change gathers one ray at every n-th cache node along a
/// strand (diffuse, specular) and interpolates between: diffuse radiance varies
/// slowly along a strand, specular less so. This keeps the first updated image
/// after a β change under 100 ms on default.toml (`bench --viewer`).
const PREVIEW_NODE_STRIDE: [usize; 2] = [6, 3];
/// How much coarser per axis a fresh frame's preview is (a regrown groom):
/// primary visibility and the cache layout are redone for it, and both scale
/// with the pixels (`Renderer::preview_coarse`).
pub(super) const FRESH_PREVIEW_FACTOR: u32 = 3;
/// A fresh frame's preview draws one strand in this many, as many times as wide
/// (`Fur::simplified`): its visibility, layout and per-node setup scale with the
/// strands, and at a third of the resolution a strand of default.toml is a third
/// of a pixel wide, so two drawn as one still sit inside a pixel.
pub(super) const FRESH_PREVIEW_STRAND_STRIDE: usize = 2;
/// What the preview's gathers (hits and nodes) may take, at the speed the pane's
/// passes ran: bigger scenes (or a busier machine) widen the strides to keep to it.
/// With the rest of a preview (save, resolve, publish), this keeps a β change
/// inside the 100 ms the viewer is held to.
const PREVIEW_GATHER_SECS: f64 = 0.02;
/// The share of `PREVIEW_GATHER_SECS` the nodes keep however many hits there are,
/// so a scene of mostly uncached hits still gets a coarse node preview.
const PREVIEW_NODE_SHARE_MIN: f64 = 0.25;
/// The widest stride a preview takes: on default.toml the β_d preview's luminance
/// rRMSE against 16 passes is 0.74 gathering every node, 0.82 at 6, 0.99 at 24 and
/// 1.17 at 44 (the β_s preview is set by one-ray noise: 0.83–0.86 at any stride).
const PREVIEW_STRIDE_MAX: usize = 24;

/// The strides of a pane's preview: the base strides, widened in proportion when
/// the nodes the change reset would take longer than what `PREVIEW_GATHER_SECS`
/// leaves after the hits the preview must shade (strides do not thin those), at
/// this renderer's measured seconds per gather ray.
fn preview_strides(r: &Renderer, inv: &Invalidation) -> [usize; 2] {
    let stats = r.stats();
    let rays = stats.rays.gather();
    let (Some(secs), Some(cache)) = (stats.secs("gather"), r.plan().cache) else {
        return PREVIEW_NODE_STRIDE;
    };
    if rays == 0 {
        return PREVIEW_NODE_STRIDE;
    }
    let reset = [
        if inv.diffuse { cache.diffuse_nodes } else { 0 },
        if inv.specular {
            cache.specular_nodes
        } else {
            0
        },
    ];
    let gathers: f64 = (0..2)
        .map(|l| reset[l] as f64 / PREVIEW_NODE_STRIDE[l] as f64)
        .sum();
    let (skin_hits, strand_hits) = r.preview_hits();
    let hit_rays =
        (inv.diffuse as usize) * (skin_hits + strand_hits) + (inv.specular as usize) * strand_hits;
    let secs_per_ray = secs / rays as f64;
    let node_secs = (PREVIEW_GATHER_SECS - hit_rays as f64 * secs_per_ray)
        .max(PREVIEW_NODE_SHARE_MIN * PREVIEW_GATHER_SECS);
    let widen = (gathers * secs_per_ray / node_secs).max(1.0);
    PREVIEW_NODE_STRIDE.map(|b| ((b as f64 * widen).ceil() as usize).min(PREVIEW_STRIDE_MAX))
}

/// Everything a pane's image depends on, as the UI last set it.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    pub look: Look,
    pub settings: RenderSettings,
    pub camera: Camera,
    /// One pane per mode, in order.
    pub modes: Vec<Occlusion>,
    /// Passes after which a pane stops refining.
    pub max_passes: u32,
    /// Estimated per-pixel rRMSE under which a pane stops refining (None: never).
    pub target_error: Option<f64>,
    /// The groom the fur is grown from: a change regrows it.
    pub groom: FurSection,
    /// The environment: a change rebuilds its sampling table and restarts the sums.
    pub environment: EnvironmentSection,
    /// The folder the preset's paths resolve against (a save moves it).
    pub base_dir: Option<std::path::PathBuf>,
}

/// The image a pane last published: encoded once per `version`.
#[derive(Clone, Debug, Default)]
struct Shown {
    version: u64,
    /// sRGB, exposure applied.
    rgba: Arc<Vec<u8>>,
    /// Its estimated per-pixel rRMSE.
    error: Option<f64>,
    /// The same image in linear light.
    linear: Arc<crate::render::Image>,
}

/// One pane's latest image, ready to upload.
#[derive(Clone, Debug)]
pub struct PaneFrame {
    pub mode: Occlusion,
    pub width: usize,
    pub height: usize,
    /// sRGB, exposure applied, 4 bytes a pixel (shared: the UI reads it every frame).
    pub rgba: Arc<Vec<u8>>,
    /// The same image in linear light, before exposure (what "save image" writes
    /// to an .exr).
    pub linear: Arc<crate::render::Image>,
    /// Changes whenever `rgba` shows a different image: what the UI re-uploads on.
    pub version: u64,
    pub passes: u32,
    pub estimated_error: Option<f64>,
    pub gather_rays: u64,
    pub gather_secs: f64,
    /// What the last change threw away in this pane.
    pub invalidation: Invalidation,
    /// A one-ray preview of a change, shown until the first full pass lands.
    pub preview: bool,
    /// (seconds since the change, estimated rRMSE) after each full pass.
    pub error_history: Vec<(f64, f64)>,
}

/// What the UI reads back.
#[derive(Clone, Debug, Default)]
pub struct Snapshot {
    pub panes: Vec<PaneFrame>,
    /// The params generation these frames belong to.
    pub generation: u64,
    /// Seconds since the last parameter change.
    pub elapsed_secs: f64,
    /// From the last change to the first updated image of pane 0 (a regrown
    /// groom's is coarser: `FRESH_PREVIEW_FACTOR`).
    pub update_latency_secs: Option<f64>,
    pub plan: String,
    pub error: Option<String>,
    /// Every pane has reached the pass limit: nothing is running.
    pub idle: bool,
}

struct Shared {
    params: Params,
    generation: u64,
    /// A new scene to build (preset opened); replaces every pane.
    scene: Option<Box<Preset>>,
    latest: Snapshot,
    quit: bool,
}

pub struct Worker {
    shared: Arc<(Mutex<Shared>, Condvar)>,
    cancel: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

struct Pane {
    mode: Occlusion,
    renderer: Renderer,
    /// A one-ray preview after a change, shown instead of the renderer's own image
    /// until the first full pass lands.
    preview: Option<crate::render::Image>,
    variance: PassVariance,
    coverage: Vec<bool>,
    invalidation: Invalidation,
    /// Bumped whenever the image the pane shows changes.
    version: u64,
    /// The image last published, encoded, and the version it shows: a pane whose
    /// image did not change is not encoded again, and a pane whose image a change
    /// has just dropped keeps showing its last one until the new one is ready.
    shown: Option<Shown>,
    /// (seconds since the change, estimated rRMSE) after each full pass.
    history: Vec<(f64, f64)>,
}

impl Pane {
    /// At the pass limit, or under the target error (estimated from at least four
    /// passes: fewer say little about the variance).
    fn done(&self, p: &Params) -> bool {
        let passes = self.renderer.passes_done();
        let under_target = p.target_error.is_some_and(|target| {
            passes >= 4
                && self
                    .shown
                    .as_ref()
                    .and_then(|s| s.error)
                    .is_some_and(|e| e <= target)
        });
        passes >= p.max_passes || under_target
    }
}

impl Worker {
    /// Starts the worker on `preset`; `repaint` is called whenever a frame is ready.
    pub fn start(preset: Preset, params: Params, repaint: impl Fn() + Send + 'static) -> Self {
        let shared = Arc::new((
            Mutex::new(Shared {
                params,
                generation: 1,
                scene: Some(Box::new(preset)),
                latest: Snapshot::default(),
                quit: false,
            }),
            Condvar::new(),
        ));
        let cancel = Arc::new(AtomicBool::new(false));
        let thread = {
            let shared = shared.clone();
            let cancel = cancel.clone();
            std::thread::Builder::new()
                .name("furgather render".into())
                .spawn(move || work(&shared, &cancel, &repaint))
                .ok()
        };
        Self {
            shared,
            cancel,
            thread,
        }
    }

    /// Posts new parameters (no-op when unchanged). Cancels the pass in flight.
    pub fn post(&self, params: &Params) {
        let (lock, cv) = &*self.shared;
        let Ok(mut s) = lock.lock() else { return };
        if s.params == *params {
            return;
        }
        s.params = params.clone();
        s.generation += 1;
        self.cancel.store(true, Ordering::Relaxed);
        cv.notify_all();
    }

    /// Replaces the scene (a preset was opened).
    pub fn open(&self, preset: Preset, params: &Params) {
        let (lock, cv) = &*self.shared;
        let Ok(mut s) = lock.lock() else { return };
        s.params = params.clone();
        s.scene = Some(Box::new(preset));
        s.generation += 1;
        self.cancel.store(true, Ordering::Relaxed);
        cv.notify_all();
    }

    /// The latest frames (cheap: the UI calls this every frame).
    pub fn snapshot(&self) -> Snapshot {
        let (lock, _) = &*self.shared;
        lock.lock().map(|s| s.latest.clone()).unwrap_or_default()
    }

    /// The generation of the latest frames and pane 0's passes, without copying
    /// frames (for polling).
    pub fn progress(&self) -> (u64, Option<u32>, Option<String>) {
        let (lock, _) = &*self.shared;
        lock.lock()
            .map(|s| {
                (
                    s.latest.generation,
                    s.latest.panes.first().map(|p| p.passes),
                    s.latest.error.clone(),
                )
            })
            .unwrap_or((0, None, None))
    }

    pub fn generation(&self) -> u64 {
        let (lock, _) = &*self.shared;
        lock.lock().map(|s| s.generation).unwrap_or(0)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        {
            let (lock, cv) = &*self.shared;
            if let Ok(mut s) = lock.lock() {
                s.quit = true;
            }
            self.cancel.store(true, Ordering::Relaxed);
            cv.notify_all();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn pane_look(look: &Look, mode: Occlusion) -> Look {
    Look {
        occlusion: mode,
        ..look.clone()
    }
}

fn work(shared: &(Mutex<Shared>, Condvar), cancel: &AtomicBool, repaint: &dyn Fn()) {
    let (lock, cv) = shared;
    let mut scene: Option<Scene> = None;
    let mut panes: Vec<Pane> = Vec::new();
    let mut applied = 0u64;
    let mut params: Option<Params> = None;
    let mut changed_at = Instant::now();
    let mut first_update: Option<f64> = None;
    let mut error: Option<String> = None;
    // The preset the scene was built from, and the groom its fur was grown with.
    let mut grower: Option<Preset> = None;
    loop {
        // Take what the UI posted; sleep while everything has converged.
        let (generation, new_scene) = {
            let Ok(mut s) = lock.lock() else { return };
            loop {
                if s.quit {
                    return;
                }
                let idle = params
                    .as_ref()
                    .is_some_and(|p| panes.iter().all(|pane| pane.done(p)));
                if s.generation != applied || !(idle || error.is_some()) {
                    break;
                }
                s.latest.idle = true;
                s = match cv.wait(s) {
                    Ok(s) => s,
                    Err(_) => return,
                };
            }
            if s.generation != applied {
                params = Some(s.params.clone());
                cancel.store(false, Ordering::Relaxed);
            }
            (s.generation, s.scene.take())
        };
        let Some(p) = params.clone() else { continue };
        if let Some(preset) = new_scene {
            panes.clear();
            error = None;
            match preset.scene() {
                Ok(s) => scene = Some(s),
                Err(e) => {
                    scene = None;
                    error = Some(e.to_string());
                }
            }
            grower = Some(*preset);
        }
        let mut regrown = false;
        // The panes hold only the strands a fresh preview draws (`Fur::simplified`):
        // the whole groom is grown once the previews are shown.
        let mut whole_fur_pending = false;
        if let (Some(base), Some(g)) = (scene.as_mut(), grower.as_mut()) {
            // The preset as the UI now has it. A save moves its folder and rebases
            // its paths: the same files under new names are no change.
            let mut next = g.clone();
            next.base_dir = p.base_dir.clone();
            next.file.fur = p.groom.clone();
            next.file.environment = p.environment.clone();
            let fur_changed = fur_differs(g, &next);
            let env_changed = environment_differs(g, &next);
            // A rotation or an intensity keeps the loaded map; anything else
            // (another map, sky colours) reads it again.
            let mut placed = next.clone();
            placed.file.environment.rotation_deg = g.file.environment.rotation_deg;
            placed.file.environment.intensity = g.file.environment.intensity;
            let only_placement = !environment_differs(g, &placed);
            *g = next;
            if fur_changed {
                regrown = true;
                // A grown groom in panes that draw it by coverage alone (no hair
                // BVH to build twice): grow first only the strands their fresh
                // previews draw, and the whole groom once those are shown.
                let quick = g.grows_fur()
                    && !panes.is_empty()
                    && panes.iter().all(|pane| !pane.renderer.plan().hair_bvh)
                    && p.modes.iter().all(|m| panes.iter().any(|x| x.mode == *m));
                let stride = if quick {
                    FRESH_PREVIEW_STRAND_STRIDE
                } else {
                    1
                };
                match g.fur_every(base.skin.as_ref(), stride) {
                    Ok(fur) => {
                        error = None;
                        set_fur(&mut panes, base, fur, quick);
                        whole_fur_pending = quick;
                    }
                    Err(e) => error = Some(e.to_string()),
                }
            }
            if env_changed {
                // A dome light's own turn and intensity are read with it.
                let env = if only_placement && g.file.environment.usd.is_none() {
                    let mut env = base.environment.clone();
                    env.rotation_rad = p.environment.rotation_deg.to_radians();
                    env.intensity = p.environment.intensity;
                    Ok(env)
                } else {
                    g.environment()
                };
                match env {
                    Ok(env) => {
                        error = None;
                        for pane in &mut panes {
                            let inv = pane.renderer.set_environment(env.clone());
                            if !regrown {
                                pane.invalidation = inv;
                            }
                            pane.variance.reset();
                        }
                        base.environment = env;
                        regrown = true;
                    }
                    Err(e) => error = Some(e.to_string()),
                }
            }
        }
        let Some(base) = scene.as_ref() else {
            publish(lock, generation, &mut [], &p, 0.0, None, error.clone());
            applied = generation;
            continue;
        };
        if generation != applied {
            applied = generation;
            changed_at = Instant::now();
            first_update = None;
            for pane in &mut panes {
                pane.history.clear();
            }
            apply(&mut panes, base, &p, regrown);
            // Show the change at once, pane by pane: a re-resolve when no sums were
            // reset (a colour), else a one-ray look at the new β or ρ at full
            // resolution while the full pass runs.
            for i in 0..panes.len() {
                if cancel.load(Ordering::Relaxed) {
                    break;
                }
                let pane = &mut panes[i];
                let strides = preview_strides(&pane.renderer, &pane.invalidation);
                // A regrown groom (or any fresh frame) previews at a coarser
                // resolution, of one strand in FRESH_PREVIEW_STRAND_STRIDE: its
                // visibility and cache layout are redone too. Panes that hold
                // only those strands already draw them as they are.
                let strand_stride = if whole_fur_pending {
                    1
                } else {
                    FRESH_PREVIEW_STRAND_STRIDE
                };
                pane.preview = pane.renderer.preview_coarse(
                    FRESH_PREVIEW_FACTOR,
                    strand_stride,
                    1,
                    strides,
                    Some(cancel),
                );
                if cancel.load(Ordering::Relaxed) {
                    break;
                }
                let shows = if pane.preview.is_some() {
                    true
                } else if pane.renderer.passes_done() > 0 {
                    // The sums survived the change: resolving them is the update.
                    pane.renderer.resolve();
                    true
                } else {
                    // Nothing gathers (another model or output): a pass shows it.
                    false
                };
                if shows {
                    pane.version += 1;
                    let secs = changed_at.elapsed().as_secs_f64();
                    if i == 0 {
                        first_update.get_or_insert(secs);
                    }
                    publish(
                        lock,
                        generation,
                        &mut panes,
                        &p,
                        secs,
                        first_update,
                        error.clone(),
                    );
                    repaint();
                }
            }
        }
        if whole_fur_pending {
            if let (Some(base), Some(g)) = (scene.as_mut(), grower.as_ref()) {
                match g.fur(base.skin.as_ref()) {
                    Ok(fur) => set_fur(&mut panes, base, fur, false),
                    Err(e) => error = Some(e.to_string()),
                }
            }
        }
        // One pass for each pane, in turn, publishing after each.
        for i in 0..panes.len() {
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            let pane = &mut panes[i];
            if pane.done(&p) {
                continue;
            }
            pane.renderer.run_pass_cancellable(Some(cancel));
            if cancel.load(Ordering::Relaxed) {
                break;
            }
            let passes = pane.renderer.passes_done();
            let image = pane.renderer.resolve().clone();
            pane.preview = None;
            pane.version += 1;
            if pane.coverage.len() != image.pixels.len() {
                let cov = pane.renderer.coverage();
                pane.coverage = cov.pixels.iter().map(|c| c.x > 0.999).collect();
            }
            pane.variance.add(&image, passes);
            let secs = changed_at.elapsed().as_secs_f64();
            if let Some(e) = pane.variance.relative_error(|k| pane.coverage[k]) {
                pane.history.push((secs, e));
            }
            if i == 0 {
                first_update.get_or_insert(secs);
            }
            publish(
                lock,
                generation,
                &mut panes,
                &p,
                secs,
                first_update,
                error.clone(),
            );
            repaint();
        }
    }
}

/// Gives every pane and the scene new panes are made from `fur`: each pane's
/// frame, sums and pass-to-pass variance start over. `preview`: the fur is the
/// fresh preview's, the whole groom to follow (`Renderer::set_preview_fur`).
fn set_fur(panes: &mut [Pane], base: &mut Scene, fur: crate::scene::Fur, preview: bool) {
    for pane in panes {
        pane.invalidation = if preview {
            pane.renderer.set_preview_fur(fur.clone())
        } else {
            pane.renderer.set_fur(fur.clone())
        };
        pane.variance.reset();
        pane.coverage.clear();
    }
    base.fur = fur;
}

/// Do two presets grow different fur (a different groom, or another .hair file)?
fn fur_differs(a: &Preset, b: &Preset) -> bool {
    section_differs(a, b, |f| &f.fur, |f| vec![&mut f.hair_file, &mut f.usd])
}

/// Do two presets light with different environments (another map file counts,
/// the same file under a rebased path does not)?
fn environment_differs(a: &Preset, b: &Preset) -> bool {
    section_differs(a, b, |f| &f.environment, |e| vec![&mut e.map, &mut e.usd])
}

/// Whether a section of two presets differs, its file path compared by the file it
/// points to. Equal sections under one folder need no look at the disk.
fn section_differs<T: Clone + PartialEq>(
    a: &Preset,
    b: &Preset,
    section: impl Fn(&crate::preset::PresetFile) -> &T,
    files: impl Fn(&mut T) -> Vec<&mut Option<String>>,
) -> bool {
    let (sa, sb) = (section(&a.file), section(&b.file));
    if sa == sb && a.base_dir == b.base_dir {
        return false;
    }
    let (mut ra, mut rb) = (sa.clone(), sb.clone());
    let fa: Vec<Option<String>> = files(&mut ra).into_iter().map(Option::take).collect();
    let fb: Vec<Option<String>> = files(&mut rb).into_iter().map(Option::take).collect();
    ra != rb
        || fa.into_iter().zip(fb).any(|pair| match pair {
            (Some(x), Some(y)) => a.locate(&x) != b.locate(&y),
            (None, None) => false,
            _ => true,
        })
}

/// Brings the panes to `p`: keeps a pane per mode that stays, updates it in place
/// (invalidating only what changed), builds panes for new modes.
/// `regrown`: the panes' fur or environment was just replaced, which already threw
/// away what the change makes stale.
fn apply(panes: &mut Vec<Pane>, scene: &Scene, p: &Params, regrown: bool) {
    let mut kept: Vec<Pane> = Vec::new();
    for &mode in &p.modes {
        let look = pane_look(&p.look, mode);
        match panes.iter().position(|x| x.mode == mode) {
            Some(i) => {
                let mut pane = panes.swap_remove(i);
                if pane.renderer.scene.camera != p.camera {
                    pane.renderer.set_camera(p.camera.clone());
                    pane.coverage.clear();
                }
                let inv = pane.renderer.update(look, p.settings.clone());
                if !regrown {
                    pane.invalidation = inv;
                }
                // Pass-to-pass differences across a change are not noise.
                if pane.invalidation.image {
                    pane.variance.reset();
                }
                kept.push(pane);
            }
            None => {
                let mut s = scene.clone();
                s.camera = p.camera.clone();
                kept.push(Pane {
                    mode,
                    renderer: Renderer::new(s, look, p.settings.clone()),
                    preview: None,
                    variance: PassVariance::default(),
                    coverage: Vec::new(),
                    version: 0,
                    shown: None,
                    history: Vec::new(),
                    invalidation: Invalidation::ALL,
                });
            }
        }
    }
    *panes = kept;
}

#[allow(clippy::too_many_arguments)]
fn publish(
    lock: &Mutex<Shared>,
    generation: u64,
    panes: &mut [Pane],
    p: &Params,
    elapsed_secs: f64,
    update_latency_secs: Option<f64>,
    error: Option<String>,
) {
    let frames: Vec<PaneFrame> = panes
        .iter_mut()
        .map(|pane| {
            let r = &pane.renderer;
            let (width, height) = (r.scene.camera.width, r.scene.camera.height);
            let exposure = p.settings.exposure_stops;
            let stale = pane
                .shown
                .as_ref()
                .is_none_or(|s| s.version != pane.version);
            let image = pane.preview.as_ref().or(r.image());
            let fits = |rgba: &Arc<Vec<u8>>| rgba.len() == 4 * (width * height) as usize;
            match (&pane.shown, image) {
                (_, Some(image)) if stale => {
                    let rgba = image.to_srgba8(exposure, true);
                    let error = pane
                        .variance
                        .relative_error(|k| pane.coverage.get(k).copied().unwrap_or(false));
                    pane.shown = Some(Shown {
                        version: pane.version,
                        rgba: Arc::new(rgba),
                        error,
                        linear: Arc::new(image.clone()),
                    });
                }
                (Some(shown), _) if fits(&shown.rgba) => {}
                _ => {
                    let black = crate::render::Image::new(width, height);
                    let blank = black.to_srgba8(0.0, true);
                    pane.shown = Some(Shown {
                        version: pane.version,
                        rgba: Arc::new(blank),
                        error: None,
                        linear: Arc::new(black),
                    });
                }
            }
            let Shown {
                version,
                rgba,
                error: estimated_error,
                linear,
            } = pane.shown.clone().unwrap_or_default();
            PaneFrame {
                mode: pane.mode,
                width: width as usize,
                height: height as usize,
                rgba,
                linear,
                version,
                passes: r.passes_done(),
                estimated_error,
                gather_rays: r.stats().rays.gather(),
                gather_secs: r.stats().secs("gather").unwrap_or(0.0),
                invalidation: pane.invalidation,
                preview: pane.preview.is_some(),
                error_history: pane.history.clone(),
            }
        })
        .collect();
    let plan = panes
        .first()
        .map(|pane| pane.renderer.plan().to_string())
        .unwrap_or_default();
    if let Ok(mut s) = lock.lock() {
        if s.generation != generation {
            // Stale: a newer change is already waiting; keep the last frames.
            return;
        }
        s.latest = Snapshot {
            panes: frames,
            generation,
            elapsed_secs,
            update_latency_secs,
            plan,
            error,
            idle: false,
        };
    }
}
