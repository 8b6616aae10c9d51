//! `furgather render`: one frame, or frames of a camera move each rendered on its
//! own (a farm's job array gets the same bits frame by frame in any order).

use std::path::{Path, PathBuf};
use std::time::Instant;

use furgather::render::layers::{self, Extras};
use furgather::scene::CameraMove;
use furgather::{Aov, Error, Preset, RenderSettings, Renderer, Scene};

/// What one `render` writes and when it stops.
pub struct Job {
    pub aov: Aov,
    pub output: PathBuf,
    pub exr: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    pub extras: Extras,
    pub transparent: bool,
    pub target_error: Option<f64>,
    pub max_secs: Option<f64>,
}

/// Renders one frame: passes until the stop rule, then the PNG, the EXR (every
/// layer for a cone-shell beauty) and the stats. Stopped by `--max-secs` before its
/// goal, it still writes everything and returns `Error::Cancelled`.
pub fn render_frame(
    p: &Preset,
    scene: Scene,
    scene_secs: f64,
    settings: RenderSettings,
    job: &Job,
) -> Result<(), Error> {
    let aov = job.aov;
    let exposure = settings.exposure_stops;
    let mut renderer = Renderer::new(scene, p.look(), settings);
    renderer
        .stats_mut()
        .timings_secs
        .insert(0, ("scene".into(), scene_secs));
    let layered = aov == Aov::Beauty && p.look().model == furgather::shading::Model::ConeShell;
    if job.transparent && !layered {
        return Err(Error::Usage(
            "--transparent needs a cone-shell beauty render".into(),
        ));
    }
    let stop = StopRule::new(job.target_error, job.max_secs, renderer.plan().passes)?;
    let (estimated_error, stopped) = run_passes(&mut renderer, &stop);
    renderer.stats_mut().estimated_error = estimated_error;
    let (display, srgb) = renderer.display_resolved();
    print!("{}", renderer.plan());
    let layers = match (&job.exr, job.transparent) {
        (None, false) => None,
        _ if layered => Some(renderer.layers(job.extras).map_err(Error::Usage)?),
        _ => None,
    };
    match (&layers, job.transparent) {
        (Some(l), true) => l.save_transparent_png(&job.output, exposure)?,
        _ => display.save_png(
            &job.output,
            if aov == Aov::Beauty { exposure } else { 0.0 },
            srgb,
        )?,
    }
    if let Some(path) = &job.exr {
        match &layers {
            Some(l) => l.write_exr(
                path,
                &layers::Metadata {
                    preset_hash: layers::content_hash(&p.content_bytes()),
                    passes: renderer.passes_done(),
                    samples_per_pixel: p.file.render.samples_per_pixel,
                    estimated_error,
                    camera: renderer.scene.camera.clone(),
                },
            )?,
            None => renderer.resolve().save_exr(path)?,
        }
    }
    print!("{}", renderer.stats().summary());
    println!("wrote {}", job.output.display());
    if let Some(path) = &job.exr {
        println!("wrote {}", path.display());
    }
    if let Some(path) = &job.stats {
        let json = stats_json(&renderer, p, &stop, stopped);
        furgather::io::write_atomically(path, json.as_bytes())
            .map_err(|e| output_error(path, e))?;
        println!("wrote {}", path.display());
    }
    if stopped == Stopped::Interrupted {
        return Err(Error::Cancelled(format!(
            "interrupted after {} passes; the image is written",
            renderer.passes_done()
        )));
    }
    if stopped == Stopped::OutOfTime {
        return Err(Error::Cancelled(format!(
            "--max-secs {}: stopped after {} passes, before {}; the image is written",
            stop.max_secs.unwrap_or(0.0),
            renderer.passes_done(),
            match stop.target {
                Some(t) => format!("the target of {:.3}%", 100.0 * t),
                None => format!("the preset's {} passes", stop.passes),
            }
        )));
    }
    Ok(())
}

/// `A-B` or `K` within `0..frames`.
pub fn parse_frame_range(range: Option<&str>, frames: u32) -> Result<(u32, u32), Error> {
    let Some(text) = range else {
        return Ok((0, frames - 1));
    };
    let bad = || {
        Error::Usage(format!(
            "--frame-range {text}: need A-B (or one frame K) within 0..={} (--frames {frames})",
            frames - 1
        ))
    };
    let (a, b) = match text.split_once('-') {
        Some((a, b)) => (a.trim().parse::<u32>(), b.trim().parse::<u32>()),
        None => (text.trim().parse::<u32>(), text.trim().parse::<u32>()),
    };
    match (a, b) {
        (Ok(a), Ok(b)) if a <= b && b < frames => Ok((a, b)),
        _ => Err(bad()),
    }
}

/// `dir/name.ext` as `dir/name.0007.ext`.
pub fn numbered(path: &Path, frame: u32) -> PathBuf {
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let stem = path.with_extension("");
    PathBuf::from(format!("{}.{frame:04}{ext}", stem.display()))
}

/// Frames `range` of the camera move, each a fresh renderer on the frame's camera:
/// a frame's bits depend on its number alone. A frame out of time does not stop
/// the others; the exit code says so at the end.
pub fn render_frames(
    p: &Preset,
    scene: &Scene,
    settings: RenderSettings,
    job: &Job,
    mv: CameraMove,
    range: Option<&str>,
) -> Result<(), Error> {
    let (first, last) = parse_frame_range(range, mv.frames)?;
    let base = scene.camera.clone();
    let mut cancelled = None;
    for k in first..=last {
        let mut frame_scene = scene.clone();
        frame_scene.camera = mv.camera(&base, k);
        let mut frame_preset = p.clone();
        let c = &frame_scene.camera;
        frame_preset.file.camera.position = c.position.to_array();
        let frame_job = Job {
            output: numbered(&job.output, k),
            exr: job.exr.as_deref().map(|e| numbered(e, k)),
            stats: job.stats.as_deref().map(|s| numbered(s, k)),
            ..*job
        };
        eprintln!("frame {k} of {first}-{last}");
        match render_frame(
            &frame_preset,
            frame_scene,
            0.0,
            settings.clone(),
            &frame_job,
        ) {
            Err(Error::Cancelled(m)) => cancelled = Some(format!("frame {k}: {m}")),
            other => other?,
        }
        if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
    }
    match cancelled {
        Some(m) => Err(Error::Cancelled(m)),
        None => Ok(()),
    }
}

/// When a headless render stops refining.
pub struct StopRule {
    /// Fraction (not percent).
    target: Option<f64>,
    max_secs: Option<f64>,
    /// Passes to run without a target; with one, the most it may take.
    passes: u32,
}

/// Most passes a render with a target error may take.
const MAX_TARGET_PASSES: u32 = 1 << 16;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stopped {
    Passes,
    Target,
    OutOfTime,
    /// Ctrl+C (SIGINT) or SIGTERM: the pass in flight stops, the outputs are written.
    Interrupted,
}

/// Set by Ctrl+C or SIGTERM: the passes stop, the outputs are still written and the
/// exit code is 5. A second interrupt while writing ends the process at once.
static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Installs the interrupt handler (once; later calls keep the first).
pub fn catch_interrupts() {
    use std::sync::atomic::Ordering;
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
    });
}

impl Stopped {
    fn name(self) -> &'static str {
        match self {
            Stopped::Passes => "passes",
            Stopped::Target => "target_error",
            Stopped::OutOfTime => "max_secs",
            Stopped::Interrupted => "interrupted",
        }
    }
}

impl StopRule {
    fn new(target_pct: Option<f64>, max_secs: Option<f64>, passes: u32) -> Result<Self, Error> {
        if let Some(t) = target_pct {
            if !(t.is_finite() && t > 0.0 && t < 100.0) {
                return Err(Error::Usage(format!(
                    "--target-error {t}: must be a percentage in (0, 100)"
                )));
            }
        }
        if let Some(m) = max_secs {
            if !(m.is_finite() && m > 0.0) {
                return Err(Error::Usage(format!(
                    "--max-secs {m}: must be a positive number of seconds"
                )));
            }
        }
        Ok(StopRule {
            target: target_pct.map(|t| t / 100.0),
            max_secs,
            passes: if target_pct.is_some() {
                MAX_TARGET_PASSES
            } else {
                passes
            },
        })
    }
}

/// Runs passes one at a time until the rule says stop, tracking the spread of the
/// passes (the estimated error; a target needs at least four passes to trust it)
/// and printing progress on stderr: a bar redrawn in place on a terminal, a line a
/// second otherwise.
fn run_passes(renderer: &mut Renderer, stop: &StopRule) -> (Option<f64>, Stopped) {
    use std::io::{IsTerminal, Write};
    let terminal = std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut last_line = 0.0f64;
    let mut variance = furgather::render::metrics::PassVariance::default();
    let mut covered: Vec<bool> = Vec::new();
    let mut error = None;
    let stopped = loop {
        if renderer.passes_done() >= stop.passes {
            break Stopped::Passes;
        }
        let reached = stop.target.zip(error).is_some_and(|(t, e)| e <= t);
        if reached && renderer.passes_done() >= 4 {
            break Stopped::Target;
        }
        if stop
            .max_secs
            .is_some_and(|m| started.elapsed().as_secs_f64() >= m)
        {
            break Stopped::OutOfTime;
        }
        renderer.run_pass_cancellable(Some(&INTERRUPTED));
        if INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed) {
            break Stopped::Interrupted;
        }
        let passes = renderer.passes_done();
        let image = renderer.resolve().clone();
        if covered.len() != image.pixels.len() {
            covered = renderer
                .coverage()
                .pixels
                .iter()
                .map(|c| c.x > 0.999)
                .collect();
        }
        variance.add(&image, passes);
        error = variance.relative_error(|k| covered[k]);
        let secs = started.elapsed().as_secs_f64();
        let err = error.map_or("–".to_string(), |e| format!("{:.2}%", 100.0 * e));
        let goal = match stop.target {
            Some(t) => format!("target {:.2}%", 100.0 * t),
            None => format!("{} passes", stop.passes),
        };
        let mut out = std::io::stderr();
        if terminal {
            let done = match stop.target {
                Some(t) => error.map_or(0.0, |e| (t / e).powi(2).min(1.0)),
                None => passes as f64 / stop.passes.max(1) as f64,
            };
            let filled = ((30.0 * done).round() as usize).min(30);
            let _ = write!(
                out,
                "\r[{}{}] pass {passes}, {secs:.1} s, est. error {err} ({goal})",
                "#".repeat(filled),
                " ".repeat(30 - filled)
            );
            let _ = out.flush();
        } else if secs - last_line >= 1.0 {
            last_line = secs;
            let _ = writeln!(out, "pass {passes}, {secs:.1} s, est. error {err} ({goal})");
        }
    };
    if terminal {
        let _ = writeln!(std::io::stderr());
    }
    (error, stopped)
}

/// The stats JSON: a schema version, the tool, what was rendered (the preset's
/// content hash), why it stopped, the estimated error, and timings as an object.
fn stats_json(renderer: &Renderer, preset: &Preset, stop: &StopRule, stopped: Stopped) -> String {
    let mut v: serde_json::Value =
        serde_json::from_str(&renderer.stats().to_json()).unwrap_or_default();
    let timings: serde_json::Map<String, serde_json::Value> = renderer
        .stats()
        .timings_secs
        .iter()
        .map(|(k, t)| (k.clone(), serde_json::json!(t)))
        .collect();
    if let Some(o) = v.as_object_mut() {
        o.insert("schema_version".into(), serde_json::json!(2));
        o.insert(
            "tool".into(),
            serde_json::json!({"name": "furgather", "version": env!("CARGO_PKG_VERSION")}),
        );
        o.insert(
            "preset_hash".into(),
            serde_json::json!(furgather::render::layers::content_hash(
                &preset.content_bytes()
            )),
        );
        o.insert("timings_secs".into(), serde_json::Value::Object(timings));
        o.insert(
            "stop".into(),
            serde_json::json!({
                "target_error": stop.target,
                "max_secs": stop.max_secs,
                "stopped_by": stopped.name(),
            }),
        );
    }
    serde_json::to_string_pretty(&v).unwrap_or_default()
}

/// The optional EXR layers named in `--layers`.
pub fn parse_layers(list: &str) -> Result<furgather::render::layers::Extras, Error> {
    let mut extras = furgather::render::layers::Extras::default();
    for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match name {
            "ao" => extras.ao = true,
            "coverage" => extras.coverage = true,
            "id" => extras.id = true,
            _ => {
                return Err(Error::Usage(format!(
                    "--layers {name}: must be ao, coverage or id (the others are always written)"
                )))
            }
        }
    }
    Ok(extras)
}

/// An output that could not be written, as the exit code for it reports.
fn output_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output(furgather::render::image::OutputError {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}
