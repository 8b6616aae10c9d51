//! `furgather report`: error against run time for every configuration of the
//! renderer's approximations, against one ground truth (`reference`), each run
//! along a ladder of budgets (`study`), summed up as times to 5, 2 and 1% and bias
//! floors (`summary`), written as markdown, CSV, a log-log plot (`plot`) and images.
//!
//! The metrics are `render::metrics`, the same code as the viewer's live estimate,
//! and the CSV carries that estimate beside the measured noise so the two can be
//! checked against each other.

pub mod matrix;
pub mod noise;
pub mod plot;
pub mod reference;
pub mod sheet;
pub mod study;
pub mod summary;

use std::fmt::Write;
use std::path::{Path, PathBuf};

use crate::render::{Image, PrimaryMethod};
use crate::shading::sampling::{Sampler, TALK_RAISE};
use crate::shading::Occlusion;
use crate::{Error, Preset};
pub use study::{Configuration, Run};

#[derive(Clone, Debug)]
pub struct Options {
    /// Budgets (passes over the coverage frame, or ray-traced frames) scored.
    pub ladder: Vec<u32>,
    /// The converged image's budget is this times the ladder's top.
    pub converged_factor: u32,
    /// A configuration stops at its first pass or frame past this many seconds.
    pub max_config_secs: f64,
    pub reference_frames: u32,
    pub reference_spp: u32,
    pub primaries: Vec<PrimaryMethod>,
    pub caches: Vec<bool>,
    pub occlusions: Vec<Occlusion>,
    pub samplers: Vec<Sampler>,
    /// Where references are kept between reports.
    pub reference_dir: PathBuf,
    /// Passes of the preset's own noise run (`noise::measure`); 0 leaves it out.
    pub noise_passes: u32,
}

impl Options {
    /// Every configuration the issue asks for, over `base_sampler`'s raise.
    pub fn full(base_sampler: Sampler, reference_dir: PathBuf) -> Self {
        let raise = match base_sampler {
            Sampler::RaisedTriangle { raise } => raise,
            _ => TALK_RAISE,
        };
        Self {
            ladder: vec![1, 2, 4, 8, 16],
            converged_factor: 4,
            max_config_secs: 60.0,
            reference_frames: 16,
            reference_spp: 16,
            primaries: vec![PrimaryMethod::Coverage, PrimaryMethod::Rays],
            caches: vec![true, false],
            occlusions: vec![
                Occlusion::DensityField,
                Occlusion::Combined,
                Occlusion::Volumetric,
                Occlusion::Skin,
                Occlusion::TrueHair,
            ],
            samplers: vec![
                Sampler::RaisedTriangle { raise },
                Sampler::Uniform,
                Sampler::Semicircle,
            ],
            reference_dir,
            noise_passes: 16,
        }
    }

    pub fn configurations(&self) -> Vec<Configuration> {
        let mut out = Vec::new();
        for &primary in &self.primaries {
            for &cache in &self.caches {
                for &occlusion in &self.occlusions {
                    for &sampler in &self.samplers {
                        out.push(Configuration {
                            primary,
                            cache,
                            occlusion,
                            sampler,
                        });
                    }
                }
            }
        }
        out
    }

    pub fn validate(&self) -> Result<(), Error> {
        let bad = |m: String| Err(Error::Usage(m));
        if self.ladder.is_empty() || self.ladder.iter().any(|&b| b == 0 || b > 100_000) {
            return bad(format!(
                "--ladder {:?}: needs budgets from 1 to 100000",
                self.ladder
            ));
        }
        if !(1..=1000).contains(&self.converged_factor) {
            return bad(format!(
                "--converged-factor {}: must be 1 to 1000",
                self.converged_factor
            ));
        }
        if !(self.max_config_secs.is_finite() && self.max_config_secs > 0.0) {
            return bad(format!(
                "--max-secs {}: must be a positive number of seconds",
                self.max_config_secs
            ));
        }
        if !(2..=100_000).contains(&self.reference_frames)
            || !(1..=4096).contains(&self.reference_spp)
        {
            return bad(format!(
                "--reference-frames {} --reference-spp {}: need 2 to 100000 frames of 1 to 4096 samples",
                self.reference_frames, self.reference_spp
            ));
        }
        if self.configurations().is_empty() {
            return bad("the filters leave no configuration to run".into());
        }
        Ok(())
    }
}

/// What the report is running, for a progress display.
pub enum Event<'a> {
    Reference {
        frame: u32,
        frames: u32,
        elapsed_secs: f64,
    },
    Configuration {
        index: usize,
        count: usize,
        label: &'a str,
        step: study::Step,
    },
}

pub struct Report {
    pub preset_name: String,
    pub width: u32,
    pub height: u32,
    pub strands: usize,
    pub threads: usize,
    pub exposure_stops: f32,
    /// Samples per pixel of a ray-traced configuration's frame (the preset's).
    pub frame_spp: u32,
    pub reference: reference::Reference,
    /// Where the reference came from: rendered now, or read from this file.
    pub reference_reused: Option<PathBuf>,
    pub reference_noise: f64,
    pub scored_pixels: usize,
    pub runs: Vec<Run>,
    pub options: Options,
    /// The preset's own configuration: noise per pass, its budget by term, and
    /// times to 5% and 1% against its own converged image.
    pub noise: Option<noise::NoiseRun>,
}

pub fn run(
    preset: &Preset,
    options: &Options,
    mut progress: impl FnMut(Event),
) -> Result<Report, Error> {
    options.validate()?;
    let scene = preset.scene()?;
    let look = preset.look();
    let base = preset.render_settings();
    let key = reference::key(
        &preset.content_bytes(),
        options.reference_frames,
        options.reference_spp,
    );
    let path = reference::path_in(&options.reference_dir, key);
    let (reference, reused) = match reference::load(&path) {
        Ok(r) if r.image.width == scene.camera.width && r.image.height == scene.camera.height => {
            (r, Some(path))
        }
        _ => {
            let frames = options.reference_frames;
            let r = reference::render(
                &scene,
                &look,
                &base,
                frames,
                options.reference_spp,
                |frame, elapsed_secs| {
                    progress(Event::Reference {
                        frame,
                        frames,
                        elapsed_secs,
                    })
                },
            );
            reference::save(&path, &r).map_err(|e| output_error(&path, e))?;
            (r, None)
        }
    };
    let mask = reference.mask();
    let reference_noise = reference.noise(&mask);
    let top = options.ladder.iter().copied().max().unwrap_or(1);
    let limits = study::Limits {
        ladder: &options.ladder,
        converged_budget: top.saturating_mul(options.converged_factor),
        max_secs: options.max_config_secs,
    };
    let configurations = options.configurations();
    let count = configurations.len();
    let mut runs = Vec::with_capacity(count);
    for (index, config) in configurations.into_iter().enumerate() {
        let label = config.label();
        runs.push(study::run(
            &scene,
            &look,
            &base,
            config,
            &limits,
            &study::Truth {
                image: &reference.image,
                mask: &mask,
            },
            |step| {
                progress(Event::Configuration {
                    index,
                    count,
                    label: &label,
                    step,
                })
            },
        ));
    }
    let noise = if options.noise_passes > 0 {
        Some(noise::measure(preset, options.noise_passes, None)?)
    } else {
        None
    };
    Ok(Report {
        noise,
        preset_name: preset.file.name.clone(),
        width: scene.camera.width,
        height: scene.camera.height,
        strands: scene.fur.strand_count(),
        threads: rayon::current_num_threads(),
        exposure_stops: base.exposure_stops,
        frame_spp: base.samples_per_pixel,
        scored_pixels: mask.iter().filter(|m| **m).count(),
        reference,
        reference_reused: reused,
        reference_noise,
        runs,
        options: options.clone(),
    })
}

impl Report {
    /// The smallest error against the reference of any point.
    pub fn smallest_error(&self) -> f64 {
        self.runs
            .iter()
            .flat_map(|r| r.points.iter().map(|p| p.rrmse))
            .fold(f64::INFINITY, f64::min)
    }

    /// The speed goal's configuration (coverage, cache on, combined) with the
    /// preset's own sampler if it ran, else the first such.
    fn headline(&self, sampler: Option<Sampler>) -> Option<&Run> {
        let is_goal = |r: &&Run| {
            let c = &r.configuration;
            c.primary == PrimaryMethod::Coverage && c.cache && c.occlusion == Occlusion::Combined
        };
        self.runs
            .iter()
            .filter(is_goal)
            .find(|r| Some(r.configuration.sampler) == sampler)
            .or_else(|| self.runs.iter().find(is_goal))
    }

    pub fn markdown(&self, preset_sampler: Sampler) -> String {
        let mut out = String::new();
        let r = &self.reference;
        let _ = writeln!(out, "# Error against run time: {}\n", self.preset_name);
        let _ = writeln!(
            out,
            "{}x{}, {} strands, {} threads. Error is per-pixel luminance rRMSE over the {} pixels the object covers (≥ 1% coverage in the reference); relMSE is in the CSV.\n",
            self.width, self.height, self.strands, self.threads, self.scored_pixels
        );
        let _ = writeln!(
            out,
            "**Reference** (true-hair occlusion, cache off, ray-traced primary visibility): {} frames of {} samples per pixel and one gather pass each, {} rays, {} ({}). Its own noise, half the rRMSE between its two halves, is **{:.3}%**; the smallest error any configuration reaches below is {:.3}%.\n",
            r.frames,
            r.spp,
            r.rays,
            summary::format_secs(r.secs),
            match &self.reference_reused {
                Some(p) => format!("reused from {}", p.display()),
                None => "rendered for this report and kept for the next".into(),
            },
            100.0 * self.reference_noise,
            100.0 * self.smallest_error()
        );
        let o = &self.options;
        let _ = writeln!(
            out,
            "**Budgets**: coverage refines by gather passes over its one (deterministic) frame; rays refine by independent frames of {} spp, one pass each, averaged. Ladder {:?}; each configuration's converged image is at {}x the top of it, or where it passes {} s. Time is wall time of a render at that budget: BVHs, primary, cache layout, passes, one resolve.\n",
            self.frame_spp,
            o.ladder,
            o.converged_factor,
            o.max_config_secs
        );
        let _ = writeln!(
            out,
            "**Columns**: *5% / 2% / 1%*: time to reach that rRMSE against the reference (log-log interpolation between points; past the last, noise falling as 1/√time above the bias floor, marked extrap.; *never* when the floor is above it). *own*: the same against the configuration's own converged image, which is its noise alone. *bias floor*: √(E² − n² − r²) of the converged image, its error with its noise and the reference's taken out: what that approximation costs however long it runs.\n"
        );
        out.push_str(&summary::table(&self.runs, self.reference_noise));
        if let Some(h) = self.headline(Some(preset_sampler)) {
            let s = summary::summarise(h, self.reference_noise);
            let cell = |i: usize| s.against_own[i].cell();
            // A goal is met only by a measured time, never by an extrapolated one.
            let verdict = |i: usize, goal: f64| match s.against_own[i] {
                summary::Reach::Measured(t) if t <= goal => "met",
                summary::Reach::Extrapolated(t) if t <= goal => {
                    "not measured; extrapolated under it"
                }
                _ => "not met",
            };
            let _ = writeln!(
                out,
                "\n**Speed goals** (set for paper.toml at 640x480; {}; error against its own converged image): 5% in {} (goal ≤ 2 s: {}), 1% in {} (goal ≤ 30 s: {}).",
                h.configuration.label(),
                cell(0),
                verdict(0, 2.0),
                cell(2),
                verdict(2, 30.0)
            );
        }
        if let Some(n) = &self.noise {
            let _ = writeln!(
                out,
                "\n## Noise of the preset's own configuration\n\n{} independent renders of {} passes (gather seeds apart): per-pixel luminance rRMSE of one render over the covered pixels, from their spread, which is its error against its own converged image; the share of that squared error held by the brightest 1% of pixels and by each term; times to 5% and 1% from the measured errors (1/√passes past the last).\n\n{}",
                noise::REPLICATES,
                n.passes,
                noise::table(std::slice::from_ref(n))
            );
        }
        if self.preset_name == "paper" {
            let _ = writeln!(
                out,
                "\n**The talk's figures** for this scene (2-core Athlon64 5600): 3.8 M rays, about 53 s a frame; 6.2 M rays, 76 s for the caching figure."
            );
        }
        let _ = writeln!(
            out,
            "\nFiles: `error_vs_time.csv` (every point), `error_vs_time.png` (error against the reference, log-log; dashed lines are ray-traced primary visibility), `images/reference.png` and each configuration's converged image in `images/`."
        );
        out
    }

    /// Makes the folder the report is written into (before any work, so a
    /// folder that cannot be made fails at once).
    pub fn prepare(dir: &Path) -> Result<(), Error> {
        let images = dir.join("images");
        std::fs::create_dir_all(&images).map_err(|e| output_error(&images, e))
    }

    /// Writes report.md, the CSV, the plot and the images into `dir`.
    pub fn write(&self, dir: &Path, preset_sampler: Sampler) -> Result<Vec<PathBuf>, Error> {
        let images = dir.join("images");
        std::fs::create_dir_all(&images).map_err(|e| output_error(&images, e))?;
        let mut written = Vec::new();
        let mut put = |name: &str, bytes: &[u8]| -> Result<(), Error> {
            let path = dir.join(name);
            crate::io::write_atomically(&path, bytes).map_err(|e| output_error(&path, e))?;
            written.push(path);
            Ok(())
        };
        put("report.md", self.markdown(preset_sampler).as_bytes())?;
        put(
            "error_vs_time.csv",
            summary::csv(&self.runs, self.reference_noise).as_bytes(),
        )?;
        let lines: Vec<plot::Line> = self
            .runs
            .iter()
            .map(|r| plot::Line {
                label: r.configuration.label(),
                points: r.points.iter().map(|p| (p.wall_secs, p.rrmse)).collect(),
                dashed: r.configuration.primary == PrimaryMethod::Rays,
            })
            .collect();
        let title = format!(
            "{}  rRMSE against the reference / wall seconds",
            self.preset_name
        );
        let figure = plot::error_vs_time(&lines, &title, &summary::TARGETS);
        let path = dir.join("error_vs_time.png");
        figure.save_png(&path, 0.0, true)?;
        written.push(path);
        let mut save = |name: String, img: &Image| -> Result<(), Error> {
            let path = images.join(name);
            img.save_png(&path, self.exposure_stops, true)?;
            written.push(path);
            Ok(())
        };
        save("reference.png".into(), &self.reference.image)?;
        for r in &self.runs {
            save(format!("{}.png", r.configuration.slug()), &r.converged)?;
        }
        Ok(written)
    }
}

/// A file or folder of the report that cannot be written: exit code 4.
fn output_error(path: &Path, e: std::io::Error) -> Error {
    Error::Output(crate::render::image::OutputError {
        path: path.display().to_string(),
        message: e.to_string(),
    })
}
