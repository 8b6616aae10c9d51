//! `furgather report`: argument parsing and the progress bar around
//! `furgather::report`.
//!
//! Error against run time: every configuration (samplers x cache x occlusion
//! modes x primary method) along a ladder of budgets, against a ray-traced
//! true-hair reference kept on disk; writes report.md, error_vs_time.csv and
//! .png and the images into OUTPUT.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use furgather::preset::{Named, SamplerKind};
use furgather::render::PrimaryMethod;
use furgather::report::{self, Event, Options};
use furgather::shading::Occlusion;
use furgather::{Error, Preset};

use super::common::{apply_size, SizeArgs};

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    #[arg(short, long, default_value = "report")]
    pub output: PathBuf,
    #[command(flatten)]
    pub report: ReportArgs,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let mut p = furgather::load_preset(args.preset.as_deref())?;
    apply_size(&mut p, &args.size)?;
    report(&p, &args.report, &args.output)
}

#[derive(clap::Args, Clone)]
pub struct ReportArgs {
    /// Budgets scored: gather passes (coverage) or ray-traced frames (rays).
    #[arg(long, default_value = "1,2,4,8,16")]
    ladder: String,
    /// Each configuration's converged image is at this times the ladder's top.
    #[arg(long, default_value_t = 4)]
    converged_factor: u32,
    /// Stop a configuration at its first pass or frame past this many seconds.
    #[arg(long, default_value_t = 60.0)]
    max_secs: f64,
    /// Frames of the reference (two halves alternate, to show its noise).
    #[arg(long, default_value_t = 16)]
    reference_frames: u32,
    /// Samples per pixel of each reference frame.
    #[arg(long, default_value_t = 16)]
    reference_spp: u32,
    /// Primary visibility methods compared.
    #[arg(long, default_value = "coverage,rays")]
    primaries: String,
    /// Reflection cache settings compared (on, off).
    #[arg(long, default_value = "on,off")]
    caches: String,
    /// Occlusion modes compared.
    #[arg(
        long,
        default_value = "density-field,combined,volumetric,skin,true-hair"
    )]
    modes: String,
    /// ξ1 samplers compared.
    #[arg(long, default_value = "raised-triangle,uniform,semicircle")]
    samplers: String,
    /// Where references are kept between reports (default: the user's cache folder).
    #[arg(long)]
    reference_dir: Option<PathBuf>,
    /// Passes of each of the noise section's renders of the preset's own
    /// configuration (0 leaves the section out).
    #[arg(long, default_value_t = 16)]
    noise_passes: u32,
    /// Also measure the scene matrix (grooms × lights in the defaults, as `bench
    /// --noise --matrix`; optionally only the cells whose names contain one of
    /// these comma-separated words) into OUTPUT/matrix.md, at the noise section's
    /// passes (at least 4) and the preset's width.
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    matrix: Option<String>,
}

fn list<T>(
    flag: &str,
    s: &str,
    parse: impl Fn(&str) -> Option<T>,
    allowed: &str,
) -> Result<Vec<T>, Error> {
    s.split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(|x| {
            parse(x)
                .ok_or_else(|| Error::Usage(format!("--{flag} {s}: {x:?} is not one of {allowed}")))
        })
        .collect()
}

fn default_reference_dir(output: &Path) -> PathBuf {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")));
    match cache {
        Some(c) => c.join("furgather").join("references"),
        None => output.join(".references"),
    }
}

pub fn options(args: &ReportArgs, preset: &Preset, output: &Path) -> Result<Options, Error> {
    let base = preset.render_settings();
    let mut o = Options::full(
        base.sampler,
        args.reference_dir
            .clone()
            .unwrap_or_else(|| default_reference_dir(output)),
    );
    o.ladder = list(
        "ladder",
        &args.ladder,
        |x| x.parse().ok(),
        "positive integers",
    )?;
    o.converged_factor = args.converged_factor;
    o.noise_passes = args.noise_passes;
    o.max_config_secs = args.max_secs;
    o.reference_frames = args.reference_frames;
    o.reference_spp = args.reference_spp;
    o.primaries = list(
        "primaries",
        &args.primaries,
        PrimaryMethod::parse,
        "rays, coverage",
    )?;
    o.caches = list(
        "caches",
        &args.caches,
        |x| match x {
            "on" => Some(true),
            "off" => Some(false),
            _ => None,
        },
        "on, off",
    )?;
    o.occlusions = list("modes", &args.modes, Occlusion::parse, &Occlusion::names())?;
    // By name among the full set, which carries the preset's raise.
    let all_samplers = o.samplers.clone();
    o.samplers = list(
        "samplers",
        &args.samplers,
        |x| all_samplers.iter().copied().find(|s| s.kind().name() == x),
        &SamplerKind::names(),
    )?;
    o.validate()?;
    Ok(o)
}

/// One line on stderr: redrawn in place on a terminal, else printed when the
/// stage changes (so CI logs stay short).
struct Progress {
    start: Instant,
    tty: bool,
    last_line: String,
    configs_started: Option<Instant>,
}

impl Progress {
    fn show(&mut self, event: Event) {
        let elapsed = self.start.elapsed().as_secs_f64();
        let (line, key) = match event {
            Event::Reference {
                frame,
                frames,
                elapsed_secs,
            } => {
                let left = elapsed_secs / frame as f64 * (frames - frame) as f64;
                (
                    format!(
                        "{} reference frame {frame}/{frames}, ~{} left",
                        bar(frame as f64 / frames as f64),
                        duration(left)
                    ),
                    format!("reference {}", frame * 4 / frames),
                )
            }
            Event::Configuration {
                index,
                count,
                label,
                step,
            } => {
                let started = *self.configs_started.get_or_insert_with(Instant::now);
                let within = step.budget as f64 / step.goal.max(1) as f64;
                let done = (index as f64 + within) / count as f64;
                let spent = started.elapsed().as_secs_f64();
                let left = if done > 0.0 {
                    spent / done * (1.0 - done)
                } else {
                    0.0
                };
                (
                    format!(
                        "{} {}/{count} {label}: {}/{}, ~{} left",
                        bar(done),
                        index + 1,
                        step.budget,
                        step.goal,
                        duration(left)
                    ),
                    format!("config {index}"),
                )
            }
        };
        let mut err = std::io::stderr();
        if self.tty {
            let _ = write!(err, "\r\x1b[2K{line} [{}]", duration(elapsed));
            let _ = err.flush();
        } else if key != self.last_line {
            let _ = writeln!(err, "{line} [{}]", duration(elapsed));
            self.last_line = key;
        }
    }
}

fn bar(f: f64) -> String {
    let n = (f.clamp(0.0, 1.0) * 20.0).round() as usize;
    format!("[{}{}]", "#".repeat(n), ".".repeat(20 - n))
}

fn duration(s: f64) -> String {
    if s < 60.0 {
        format!("{s:.0}s")
    } else {
        format!("{}m{:02.0}s", (s / 60.0).floor(), s % 60.0)
    }
}

fn report(preset: &Preset, args: &ReportArgs, output: &Path) -> Result<(), Error> {
    let options = options(args, preset, output)?;
    report::Report::prepare(output)?;
    let count = options.configurations().len();
    println!(
        "report {}: {} configurations, ladder {:?}, reference {} frames x {} spp (kept in {})",
        preset.file.name,
        count,
        options.ladder,
        options.reference_frames,
        options.reference_spp,
        options.reference_dir.display()
    );
    let mut progress = Progress {
        start: Instant::now(),
        tty: std::io::stderr().is_terminal(),
        last_line: String::new(),
        configs_started: None,
    };
    let report = report::run(preset, &options, |e| progress.show(e))?;
    if progress.tty {
        eprintln!();
    }
    let written = report.write(output, preset.render_settings().sampler)?;
    println!(
        "reference noise {:.3}%, smallest error {:.3}%{}",
        100.0 * report.reference_noise,
        100.0 * report.smallest_error(),
        if report.reference_reused.is_some() {
            " (reference reused)"
        } else {
            ""
        }
    );
    for p in written.iter().take(3) {
        println!("wrote {}", p.display());
    }
    if let Some(filter) = &args.matrix {
        let table = super::common::scene_matrix(
            filter,
            preset.file.camera.width,
            args.noise_passes.max(4),
        )?;
        let path = output.join("matrix.md");
        let text = format!(
            "# Scene matrix\n\nGrooms × lights in the defaults a user gets ({} px wide, {} passes; `furgather bench --noise --matrix`).\n\n{table}",
            preset.file.camera.width,
            args.noise_passes.max(4)
        );
        furgather::io::write_atomically(&path, text.as_bytes()).map_err(|e| {
            Error::Output(furgather::render::image::OutputError {
                path: path.display().to_string(),
                message: e.to_string(),
            })
        })?;
        println!("wrote {}", path.display());
    }
    println!(
        "wrote {} images in {}",
        written.len().saturating_sub(3),
        output.join("images").display()
    );
    Ok(())
}
