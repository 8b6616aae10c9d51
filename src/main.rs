//! The `furgather` command: parses arguments and calls the library. Every failure
//! ends as one line on stderr and exit code 2; no panic trace reaches a user.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

mod render_cli;
mod report_cli;

use clap::{Parser, Subcommand};
use furgather::{Aov, Error, Preset, Renderer};

/// mimalloc keeps the pages of freed blocks for the next frame's, where glibc's
/// malloc hands large ones back and faults them in again: a coverage frame
/// allocates tens of megabytes of scratch and its fragment list (`bench` on
/// paper.toml, side by side: 119–122 → 103–106 ms).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(
    name = "furgather",
    version,
    about = "Fur look development: grow, light and render fur"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(clap::Args, Clone)]
struct SizeArgs {
    /// Override the preset's image width (keeps the aspect ratio if --height is not given).
    #[arg(long)]
    width: Option<u32>,
    /// Override the preset's image height (keeps the aspect ratio if --width is not given).
    #[arg(long)]
    height: Option<u32>,
    /// Override the preset's samples per pixel.
    #[arg(long)]
    spp: Option<u32>,
    /// Override the preset's number of progressive gather passes.
    #[arg(long)]
    passes: Option<u32>,
    /// Primary visibility: ray-traced samples or analytic strand coverage.
    #[arg(long, value_parser = ["rays", "coverage"])]
    primary: Option<String>,
    /// How coverage composites overlapping strands: sub-pixel masks or alpha.
    #[arg(long, value_parser = ["masks", "alpha"])]
    overlap: Option<String>,
    /// Override the preset's number of strands (grown fur only).
    #[arg(long)]
    strands: Option<u32>,
}

#[derive(clap::Args, Clone)]
struct CacheArgs {
    /// Reflection cache on or off (overrides the preset's cache.enabled).
    #[arg(long, value_parser = ["on", "off"])]
    cache: Option<String>,
    /// Nested lattices on, or off: nodes placed per frame from the current count
    /// (shows the popping the lattices remove).
    #[arg(long, value_parser = ["on", "off"])]
    lattice: Option<String>,
}

fn apply_cache(preset: &mut Preset, args: &CacheArgs) {
    if let Some(c) = &args.cache {
        preset.file.cache.enabled = c == "on";
    }
    if let Some(l) = &args.lattice {
        preset.file.cache.lattice = l == "on";
    }
}

#[derive(Subcommand)]
enum Command {
    /// Open the interactive viewer (needs the `gui` feature and a display).
    View {
        preset: Option<PathBuf>,
        /// Save a screenshot of the window here once every pane has
        /// --after-passes passes, then quit (for CI and documentation).
        #[arg(long)]
        screenshot: Option<PathBuf>,
        #[arg(long, default_value_t = 4)]
        after_passes: u32,
    },
    /// Render a preset (the embedded default if none) to an image.
    Render {
        preset: Option<PathBuf>,
        /// PNG output.
        #[arg(short, long, default_value = "render.png")]
        output: PathBuf,
        /// What to render.
        #[arg(long, default_value = "beauty",
              value_parser = ["beauty", "coverage", "depth", "tangent", "ao"])]
        aov: String,
        /// Also write OpenEXR: for beauty, one multi-layer file (RGBA premultiplied,
        /// Z, tangent, ao, diffuse, specular, skin, background); for another --aov,
        /// that output alone.
        #[arg(long)]
        exr: Option<PathBuf>,
        /// Optional EXR layers, comma-separated: coverage, id.
        #[arg(long, default_value = "")]
        layers: String,
        /// PNG of the fur alone with straight alpha = coverage (film transparent),
        /// instead of over the environment.
        #[arg(long)]
        transparent: bool,
        /// Refine until the estimated per-pixel rRMSE (from the spread of the
        /// passes, over covered pixels) is under this many percent, instead of
        /// running the preset's passes.
        #[arg(long)]
        target_error: Option<f64>,
        /// Stop after this many seconds of passes; when that comes before the
        /// passes or the target, the image is still written and the exit code is 5.
        #[arg(long)]
        max_secs: Option<f64>,
        /// Write plan, timings and ray counts as JSON.
        #[arg(long)]
        stats: Option<PathBuf>,
        /// Override ambient-occlusion rays per sample.
        #[arg(long)]
        ao_samples: Option<u32>,
        #[command(flatten)]
        cache: CacheArgs,
        /// Frames of the camera move (orbit, dolly): each frame renders on its own,
        /// as a farm would, into numbered outputs (render.0000.png, out.0000.exr,
        /// stats.0000.json).
        #[arg(long, default_value_t = 1)]
        frames: u32,
        /// Only these frames of the move, e.g. 10-19 (or 7): the same bits as the
        /// whole sequence's, in any order, on any machine.
        #[arg(long)]
        frame_range: Option<String>,
        /// Instead: render the frames in one process, one after the other, and print
        /// the flicker figure of each consecutive pair and their mean.
        #[arg(long)]
        flicker: bool,
        /// Orbit the camera about the target's vertical axis by this many degrees
        /// over the animation.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        orbit: f32,
        /// Dolly: scale the camera's distance to the target by this factor by the
        /// last frame (e.g. 0.8 moves 20% closer), changing every strand's pixel length.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        dolly: f32,
        #[command(flatten)]
        size: SizeArgs,
    },
    /// Render a preset once per shading model and write them side by side (the talk's
    /// point-lit Kajiya-Kay against area-lit cone-shell gathering).
    Compare {
        preset: Option<PathBuf>,
        /// Comma-separated models, in pane order: kajiya-kay, cone-shell.
        #[arg(long, default_value = "kajiya-kay,cone-shell",
              conflicts_with_all = ["modes", "cache", "visibility"])]
        models: String,
        /// Comma-separated occlusion modes instead (none, skin, volumetric, combined,
        /// true-hair), cone-shell gathering over one shared primary pass; rRMSE is
        /// reported against true-hair when it is among them.
        #[arg(long)]
        modes: Option<String>,
        /// Instead: cache off against cache on at the preset's passes, both scored
        /// against a converged cache-off reference, with gather rays and wall time.
        #[arg(long, conflicts_with_all = ["modes", "visibility"])]
        cache: bool,
        /// Passes of the cache study's reference (two independent halves).
        #[arg(long, default_value_t = 64, requires = "cache")]
        reference_passes: u32,
        /// Instead: primary visibility, ray-traced samples at a ladder of samples
        /// per pixel against analytic coverage, all point-lit (no gather noise),
        /// scored against a many-sample ray-traced reference, with time per frame.
        #[arg(long, conflicts_with = "modes")]
        visibility: bool,
        /// Samples per pixel of the visibility study's reference.
        #[arg(long, default_value_t = 256, requires = "visibility")]
        reference_spp: u32,
        /// Samples per pixel the visibility study tries for rays.
        #[arg(long, default_value = "1,2,4,8,16,32", requires = "visibility")]
        ladder: String,
        #[arg(short, long, default_value = "compare.png")]
        output: PathBuf,
        #[command(flatten)]
        size: SizeArgs,
    },
    /// Find the density exponent ρ that brings combined occlusion closest (rRMSE) to
    /// true-hair occlusion for this fur, printing the error curve.
    FitRho {
        preset: Option<PathBuf>,
        /// Largest ρ tried (the scan is geometric from ρ_max/256, plus ρ = 0).
        #[arg(long, default_value_t = 32.0)]
        rho_max: f32,
        /// Number of ρ values scanned.
        #[arg(long, default_value_t = 13)]
        steps: u32,
        #[command(flatten)]
        size: SizeArgs,
    },
    /// Error against run time: every configuration (samplers x cache x occlusion
    /// modes x primary method) along a ladder of budgets, against a ray-traced
    /// true-hair reference kept on disk; writes report.md, error_vs_time.csv and
    /// .png and the images into OUTPUT.
    Report {
        preset: Option<PathBuf>,
        #[arg(short, long, default_value = "report")]
        output: PathBuf,
        #[command(flatten)]
        report: report_cli::ReportArgs,
        #[command(flatten)]
        size: SizeArgs,
    },
    /// Write a preset's strands to a file: Cem Yuksel's .hair, or USD BasisCurves
    /// (.usda text, .usdc or .usd binary, .usdz package), by the output's extension.
    ExportHair {
        preset: Option<PathBuf>,
        #[arg(short, long, default_value = "fur.hair")]
        output: PathBuf,
    },
    /// Print what a preset would build and trace (the plan).
    Info {
        preset: Option<PathBuf>,
        #[command(flatten)]
        size: SizeArgs,
    },
    /// Measure primary visibility, BVH builds and fur generation on this machine.
    Bench {
        /// Preset to measure (default: presets/paper.toml).
        preset: Option<PathBuf>,
        /// Timed repetitions of each measurement.
        #[arg(long, default_value_t = 3)]
        repeat: u32,
        /// Also compare the ξ1 samplers' rRMSE at equal ray count on this preset
        /// (e.g. presets/default.toml) against a many-pass reference.
        #[arg(long, conflicts_with_all = ["viewer", "scaling"])]
        samplers: bool,
        /// Instead: the viewer's β change → updated image latency (no window).
        #[arg(long, conflicts_with = "scaling")]
        viewer: bool,
        /// Instead: time and peak memory of one coverage frame (primary, layout,
        /// one pass) at each of these strand counts, each in its own process.
        #[arg(long)]
        scaling: Option<String>,
        /// Instead: the gather noise of each of these presets (comma-separated) in its
        /// own configuration: error·√pass, seconds a pass, the brightest 1% of
        /// pixels' share, the share of each term, time to 5% and 1%.
        #[arg(long, num_args = 0..=1, default_missing_value = NOISE_PRESETS,
              conflicts_with_all = ["samplers", "viewer", "scaling"])]
        noise: Option<String>,
        /// With `--noise`: each preset once per light-sampling step, each step added
        /// to the one before, so each part is measured on its own.
        #[arg(long, requires = "noise")]
        ablation: bool,
        /// Passes each `--noise` render runs.
        #[arg(long, default_value_t = 32)]
        noise_passes: u32,
        #[command(flatten)]
        size: SizeArgs,
    },
}

/// The presets `bench --noise` measures when given none.
const NOISE_PRESETS: &str = "presets/sunlit.toml,presets/paper.toml,presets/bunny.toml";

fn apply_size(preset: &mut Preset, size: &SizeArgs) -> Result<(), Error> {
    let cam = &mut preset.file.camera;
    let aspect = cam.width as f64 / cam.height as f64;
    match (size.width, size.height) {
        (Some(w), Some(h)) => (cam.width, cam.height) = (w, h),
        (Some(w), None) => {
            (cam.width, cam.height) = (w, ((w as f64 / aspect).round() as u32).max(1))
        }
        (None, Some(h)) => {
            (cam.width, cam.height) = (((h as f64 * aspect).round() as u32).max(1), h)
        }
        (None, None) => {}
    }
    if let Some(spp) = size.spp {
        preset.file.render.samples_per_pixel = spp;
    }
    if let Some(passes) = size.passes {
        preset.file.render.passes = passes;
    }
    if let Some(n) = size.strands {
        preset.file.fur.strands = Some(n);
        preset.file.fur.density = None;
    }
    if let Some(m) = size
        .primary
        .as_deref()
        .and_then(furgather::render::PrimaryMethod::parse)
    {
        preset.file.render.primary = m;
    }
    if let Some(o) = size
        .overlap
        .as_deref()
        .and_then(furgather::render::coverage::Overlap::parse)
    {
        preset.file.render.overlap = o;
    }
    // The preset was valid as loaded: what fails now came from a flag.
    preset.validate().map_err(|e| Error::Usage(e.to_string()))?;
    Ok(())
}

fn load_scene(preset: &Preset) -> Result<(furgather::Scene, f64), Error> {
    let t = Instant::now();
    let scene = preset.scene()?;
    Ok((scene, t.elapsed().as_secs_f64()))
}

fn run(cli: Cli) -> Result<(), Error> {
    let command = cli.command.unwrap_or(Command::View {
        preset: None,
        screenshot: None,
        after_passes: 4,
    });
    match command {
        Command::View {
            preset,
            screenshot,
            after_passes,
        } => view(preset, screenshot, after_passes),
        Command::Render {
            preset,
            output,
            aov,
            exr,
            layers,
            transparent,
            target_error,
            max_secs,
            stats,
            ao_samples,
            cache,
            frames,
            frame_range,
            flicker,
            orbit,
            dolly,
            size,
        } => {
            let aov = Aov::parse(&aov).ok_or_else(|| {
                Error::Usage(format!(
                    "--aov {aov}: must be one of beauty, coverage, depth, tangent, ao"
                ))
            })?;
            let mut p = furgather::load_preset(preset.as_deref())?;
            if let Some(n) = ao_samples {
                p.file.render.ao_samples = n;
            }
            apply_size(&mut p, &size)?;
            apply_cache(&mut p, &cache);
            let dolly_ok = dolly.is_finite() && dolly > 0.0;
            if !(1..=10_000).contains(&frames) || !orbit.is_finite() || !dolly_ok {
                return Err(Error::Usage(format!(
                    "--frames {frames} --orbit {orbit} --dolly {dolly}: need 1..=10000 frames, a finite orbit and a dolly factor > 0"
                )));
            }
            let (scene, scene_secs) = load_scene(&p)?;
            let mut settings = p.render_settings();
            settings.aov = aov;
            if flicker {
                let renderer = Renderer::new(scene, p.look(), settings);
                return render_animation(
                    renderer,
                    furgather::render::animation::CameraMove {
                        frames,
                        orbit_deg: orbit,
                        dolly,
                    },
                    &output,
                    aov == Aov::Beauty,
                );
            }
            render_cli::catch_interrupts();
            let job = render_cli::Job {
                aov,
                output,
                exr,
                stats,
                extras: render_cli::parse_layers(&layers)?,
                transparent,
                target_error,
                max_secs,
            };
            match frame_range {
                None if frames == 1 => {
                    render_cli::render_frame(&p, scene, scene_secs, settings, &job)
                }
                range => render_cli::render_frames(
                    &p,
                    &scene,
                    settings,
                    &job,
                    furgather::render::animation::CameraMove {
                        frames,
                        orbit_deg: orbit,
                        dolly,
                    },
                    range.as_deref(),
                ),
            }
        }
        Command::Compare {
            preset,
            visibility: true,
            reference_spp,
            ladder,
            output,
            size,
            ..
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            compare_visibility(&p, reference_spp, &ladder, &output)
        }
        Command::Compare {
            preset,
            cache: true,
            reference_passes,
            output,
            size,
            ..
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            compare_cache(&p, reference_passes, &output)
        }
        Command::Compare {
            preset,
            models: _,
            modes: Some(modes),
            output,
            size,
            ..
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            compare_modes(&p, &modes, &output)
        }
        Command::Compare {
            preset,
            models,
            modes: None,
            output,
            size,
            ..
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            let models: Vec<furgather::shading::Model> = models
                .split(',')
                .map(|m| {
                    furgather::shading::Model::parse(m.trim()).ok_or_else(|| {
                        Error::Usage(format!("--models {m}: must be kajiya-kay or cone-shell"))
                    })
                })
                .collect::<Result<_, _>>()?;
            let (scene, _) = load_scene(&p)?;
            let p_exp = p.file.look.specular_exponent;
            println!(
                "Kajiya-Kay p = {p_exp} matches a specular blur of {:.2}° (cos β = 2·2^(−1/p) − 1); this look's β_s is {:.2}°",
                furgather::shading::cone_shell::blur_rad_for_exponent(p_exp).to_degrees(),
                p.file.look.blur_specular_deg
            );
            println!("{:<12} {:>10} {:>14}", "model", "wall s", "gather rays");
            let mut panes = Vec::new();
            for model in &models {
                let mut look = p.look();
                look.model = *model;
                let t = Instant::now();
                let mut r = Renderer::new(scene.clone(), look, p.render_settings());
                let img = r.render().clone();
                println!(
                    "{:<12} {:>10.3} {:>14}",
                    model.name(),
                    t.elapsed().as_secs_f64(),
                    r.stats().rays.gather()
                );
                panes.push((model.name(), img));
            }
            write_labelled_sheet(panes, &p, &output)?;
            Ok(())
        }
        Command::FitRho {
            preset,
            rho_max,
            steps,
            size,
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            if !(rho_max.is_finite() && rho_max > 0.0 && (2..=200).contains(&steps)) {
                return Err(Error::Usage(format!(
                    "--rho-max {rho_max} --steps {steps}: need a finite ρ_max > 0 and 2..=200 steps"
                )));
            }
            let fit = furgather::render::fit::fit_rho(
                &p.scene()?,
                &p.look(),
                &p.render_settings(),
                rho_max,
                steps,
            );
            println!("{:>10} {:>10}", "rho", "rRMSE");
            for (rho, err) in &fit.curve {
                println!(
                    "{rho:>10.4} {err:>10.4}{}",
                    if *rho == fit.best_rho {
                        "  <- best"
                    } else {
                        ""
                    }
                );
            }
            println!(
                "best rho = {:.4} (rRMSE {:.4} of combined against true-hair; the preset's rho {} gives {:.4})",
                fit.best_rho, fit.best_error, p.file.look.density_rho, fit.preset_error
            );
            Ok(())
        }
        Command::ExportHair { preset, output } => {
            let p = furgather::load_preset(preset.as_deref())?;
            let (scene, secs) = load_scene(&p)?;
            let hair = output
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("hair"));
            if furgather::scene::usd::is_usd_path(&output) {
                furgather::scene::usd::write_fur(&output, &scene.fur)?;
            } else if hair {
                furgather::scene::hair_file::write(&output, &scene.fur)?;
            } else {
                return Err(Error::Usage(format!(
                    "{}: unknown fur format: name the output .hair, .usda, .usdc, .usd or .usdz",
                    output.display()
                )));
            }
            println!(
                "wrote {} ({} strands, {} points; scene built in {secs:.3} s)",
                output.display(),
                scene.fur.strand_count(),
                scene.fur.points.len()
            );
            Ok(())
        }
        Command::Info { preset, size } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            let (scene, secs) = load_scene(&p)?;
            let plan = furgather::Plan::new(&scene, &p.look(), &p.render_settings());
            print!("{plan}");
            println!("scene built in {secs:.3} s");
            Ok(())
        }
        Command::Report {
            preset,
            output,
            report,
            size,
        } => {
            let mut p = furgather::load_preset(preset.as_deref())?;
            apply_size(&mut p, &size)?;
            report_cli::run(&p, &report, &output)
        }
        Command::Bench {
            noise: Some(list),
            noise_passes,
            ablation,
            size,
            ..
        } => {
            let mut runs = Vec::new();
            let steps: Vec<(&str, Option<furgather::render::LightSampling>)> = if ablation {
                furgather::report::noise::ablation_steps()
                    .into_iter()
                    .map(|(name, l)| (name, Some(l)))
                    .collect()
            } else {
                vec![("", None)]
            };
            for path in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
                let mut p = Preset::load(std::path::Path::new(path))?;
                apply_size(&mut p, &size)?;
                for (step, light) in &steps {
                    let mut run = furgather::report::noise::measure(&p, noise_passes, *light)?;
                    if !step.is_empty() {
                        run.name = format!("{} {step}", run.name);
                    }
                    eprintln!(
                        "{path} {step}: {:.3} error·√pass, {:.3} s a pass",
                        run.error_sqrt_pass, run.secs_per_pass
                    );
                    runs.push(run);
                }
            }
            print!("{}", furgather::report::noise::table(&runs));
            Ok(())
        }
        Command::Bench {
            preset,
            scaling: Some(counts),
            size,
            ..
        } => {
            let path = preset.unwrap_or_else(|| PathBuf::from("presets/paper.toml"));
            bench_scaling(&path, &counts, &size)
        }
        Command::Bench {
            preset,
            repeat,
            samplers,
            viewer: true,
            size,
            ..
        } => {
            let mut p = match preset {
                Some(path) => Preset::load(&path)?,
                None => Preset::embedded_default()?,
            };
            apply_size(&mut p, &size)?;
            let _ = samplers;
            print!("{}", bench_viewer(p, repeat.max(1) * 3)?);
            Ok(())
        }
        Command::Bench {
            preset,
            repeat,
            samplers,
            viewer: false,
            size,
            ..
        } => {
            let path = preset.unwrap_or_else(|| PathBuf::from("presets/paper.toml"));
            let mut p = Preset::load(&path)?;
            apply_size(&mut p, &size)?;
            let report = furgather::bench::run(&p, repeat.max(1))?;
            print!("{report}");
            if samplers {
                print!("{}", furgather::bench::samplers(&p)?);
            }
            Ok(())
        }
    }
}

/// Each strand count rendered by a child `furgather render` (coverage, one pass), so
/// each peak memory figure is that count's alone; wall time is the child's whole
/// run, fur generation and BVHs included.
fn bench_scaling(preset: &std::path::Path, counts: &str, size: &SizeArgs) -> Result<(), Error> {
    let counts: Vec<u32> = counts
        .split(',')
        .map(|c| c.trim().parse::<u32>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            Error::Usage(format!(
                "--scaling {counts}: need strand counts like 10000,100000"
            ))
        })?;
    let exe = std::env::current_exe()
        .map_err(|e| Error::Usage(format!("cannot find this program to run it again: {e}")))?;
    let dir = tempfile_dir()?;
    println!(
        "scaling of {} (coverage, one gather pass), each count in its own process:",
        preset.display()
    );
    let mut previous: Option<(u32, f64)> = None;
    for n in counts {
        let stats = dir.join(format!("stats_{n}.json"));
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("render")
            .arg(preset)
            .args(["--primary", "coverage", "--passes", "1", "-o"])
            .arg(dir.join("scaling.png"))
            .arg("--stats")
            .arg(&stats)
            .args(["--strands", &n.to_string()]);
        if let Some(w) = size.width {
            cmd.args(["--width", &w.to_string()]);
        }
        if let Some(h) = size.height {
            cmd.args(["--height", &h.to_string()]);
        }
        let t = Instant::now();
        let out = cmd
            .output()
            .map_err(|e| Error::Usage(format!("cannot run {}: {e}", exe.display())))?;
        let wall = t.elapsed().as_secs_f64();
        if !out.status.success() {
            return Err(Error::Usage(format!(
                "{n} strands: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let json: serde_json::Value = std::fs::read_to_string(&stats)
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or_default();
        let stage = |name: &str| json["timings_secs"][name].as_f64().unwrap_or(f64::NAN);
        let peak = json["peak_memory_bytes"].as_f64().unwrap_or(f64::NAN) / (1u64 << 20) as f64;
        let growth = previous.map_or(String::new(), |(m, t)| {
            format!(
                "; x{:.1} the time for x{:.1} the strands",
                wall / t,
                n as f64 / m as f64
            )
        });
        println!(
            "  {n:>8} strands  {wall:>7.2} s wall (primary {:.2} s, cache layout {:.2} s, gather {:.2} s)  peak {peak:>6.0} MiB{growth}",
            stage("primary"),
            stage("cache layout"),
            stage("gather"),
        );
        previous = Some((n, wall));
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

fn tempfile_dir() -> Result<PathBuf, Error> {
    let dir = std::env::temp_dir().join(format!("furgather-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)
        .map_err(|e| Error::Usage(format!("cannot create {}: {e}", dir.display())))?;
    Ok(dir)
}

/// Writes an animation as a numbered PNG sequence and prints each frame's flicker.
fn render_animation(
    mut renderer: Renderer,
    mv: furgather::render::animation::CameraMove,
    output: &std::path::Path,
    beauty: bool,
) -> Result<(), Error> {
    let exposure = if beauty {
        renderer.settings.exposure_stops
    } else {
        0.0
    };
    let t = Instant::now();
    println!(
        "{:>6} {:>9} {:>12} {:>14} {:>12} {:>10}",
        "frame", "wall s", "gather rays", "flicker |dY|", "relative", "raw |dY|"
    );
    let mut last = (Instant::now(), 0u64);
    let figures =
        furgather::render::animation::animate(&mut renderer, mv, |k, image, flicker, stats| {
            let path = render_cli::numbered(output, k);
            image.save_png(&path, exposure, beauty)?;
            let secs = last.0.elapsed().as_secs_f64();
            let rays = stats.rays.gather() - last.1;
            last = (Instant::now(), stats.rays.gather());
            match flicker {
                Some(f) => println!(
                    "{k:>6} {secs:>9.3} {rays:>12} {:>14.6} {:>12.5} {:>10.6}",
                    f.shading_abs, f.shading_rel, f.raw_abs
                ),
                None => println!("{k:>6} {secs:>9.3} {rays:>12}"),
            }
            Ok::<(), Error>(())
        })?;
    let mean = furgather::render::animation::mean_flicker(&figures);
    print!("{}", renderer.plan());
    println!(
        "flicker over {} frame pairs (cache {}): shading |dY| {:.6} (relative {:.5}) on {} px of cached fur at fixed visibility; raw consecutive frames |dY| {:.6}",
        figures.len(),
        renderer.plan().cache_mode,
        mean.shading_abs,
        mean.shading_rel,
        mean.pixels,
        mean.raw_abs
    );
    println!(
        "wrote {} … {} in {:.1} s",
        render_cli::numbered(output, 0).display(),
        render_cli::numbered(output, mv.frames - 1).display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Cache off against cache on at equal passes, against a converged reference.
fn compare_cache(p: &Preset, reference_passes: u32, output: &std::path::Path) -> Result<(), Error> {
    if !(2..=1 << 16).contains(&reference_passes) {
        return Err(Error::Usage(format!(
            "--reference-passes {reference_passes}: need 2..=65536"
        )));
    }
    let (scene, _) = load_scene(p)?;
    let study = furgather::render::cache_study::cache_study(
        &scene,
        &p.look(),
        &p.render_settings(),
        reference_passes,
    );
    println!(
        "reference: cache off, {} passes; two independent halves differ by rRMSE {:.4}",
        study.reference_passes, study.reference_noise
    );
    println!(
        "{:<10} {:>7} {:>9} {:>13} {:>9}",
        "config", "passes", "wall s", "gather rays", "rRMSE"
    );
    let mut table = String::from("| config | passes | wall s | gather rays | rRMSE vs converged cache-off |\n|---|---|---|---|---|\n");
    for r in &study.rows {
        println!(
            "{:<10} {:>7} {:>9.3} {:>13} {:>9.4}",
            r.label, r.passes, r.wall_secs, r.gather_rays, r.rrmse
        );
        table += &format!(
            "| {} | {} | {:.3} | {} | {:.4} |\n",
            r.label, r.passes, r.wall_secs, r.gather_rays, r.rrmse
        );
    }
    if let [off, on] = &study.rows[..] {
        let line = format!(
            "cache on: {:.2}x fewer gather rays, {:.2}x faster gathering, rRMSE {:+.4} against cache off",
            off.gather_rays as f64 / on.gather_rays.max(1) as f64,
            off.wall_secs / on.wall_secs.max(1e-9),
            on.rrmse - off.rrmse
        );
        println!("{line}");
        table += &format!("\n{line}\n");
    }
    write_table(output, &table)?;
    let panes = study
        .images
        .iter()
        .map(|(n, img)| (n.as_str(), img.clone()))
        .collect();
    write_labelled_sheet(panes, p, output)
}

/// One pane per occlusion mode, all from one primary pass, with a table of wall
/// time, gather rays and rRMSE against true-hair.
fn compare_modes(p: &Preset, modes: &str, output: &std::path::Path) -> Result<(), Error> {
    use furgather::shading::Occlusion;
    let modes: Vec<Occlusion> = modes
        .split(',')
        .map(|m| {
            Occlusion::parse(m.trim()).ok_or_else(|| {
                Error::Usage(format!(
                    "--modes {m}: must be none, skin, volumetric, combined or true-hair"
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let (scene, _) = load_scene(p)?;
    let mut look = p.look();
    look.model = furgather::shading::Model::ConeShell;
    let mut renderer = Renderer::new(scene, look.clone(), p.render_settings());
    let t = Instant::now();
    renderer.primary();
    println!(
        "shared: BVHs and primary pass in {:.3} s (built once for every mode)",
        t.elapsed().as_secs_f64()
    );
    let mut results = Vec::new();
    for mode in &modes {
        let mut l = look.clone();
        l.occlusion = *mode;
        renderer.set_look(l);
        let before = renderer.stats().rays.gather();
        let t = Instant::now();
        let img = renderer.render().clone();
        results.push((
            *mode,
            t.elapsed().as_secs_f64(),
            renderer.stats().rays.gather() - before,
            img,
        ));
    }
    let reference = results
        .iter()
        .find(|r| r.0 == Occlusion::TrueHair)
        .map(|r| r.3.clone());
    let coverage = renderer.coverage();
    println!(
        "{:<12} {:>9} {:>13} {:>12} {:>10}",
        "mode", "wall s", "gather rays", "ns/ray", "rRMSE"
    );
    let mut table = String::from(
        "| mode | wall s | gather rays | ns/ray | rRMSE vs true-hair |\n|---|---|---|---|---|\n",
    );
    for (mode, secs, rays, img) in &results {
        let err = reference
            .as_ref()
            .map(|r| {
                furgather::render::metrics::relative_rmse(img, r, |i| coverage.pixels[i].x > 0.999)
            })
            .map_or("-".to_string(), |e| format!("{e:.4}"));
        let ns_per_ray = secs * 1e9 / (*rays).max(1) as f64;
        println!(
            "{:<12} {secs:>9.3} {rays:>13} {ns_per_ray:>12.1} {err:>10}",
            mode.name()
        );
        table += &format!(
            "| {} | {secs:.3} | {rays} | {ns_per_ray:.1} | {err} |\n",
            mode.name()
        );
    }
    write_table(output, &table)?;
    let panes = results
        .into_iter()
        .map(|(mode, _, _, img)| (mode.name(), img))
        .collect();
    write_labelled_sheet(panes, p, output)?;
    Ok(())
}

/// Writes a study's markdown table beside its sheet (`sheet.png` → `sheet.md`).
fn compare_visibility(
    p: &Preset,
    reference_spp: u32,
    ladder: &str,
    output: &std::path::Path,
) -> Result<(), Error> {
    if !(32..=1 << 14).contains(&reference_spp) {
        return Err(Error::Usage(format!(
            "--reference-spp {reference_spp}: need 32..=16384"
        )));
    }
    let ladder: Vec<u32> = ladder
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<u32>()
                .ok()
                .filter(|n| (1..=1024).contains(n))
        })
        .collect::<Option<_>>()
        .ok_or_else(|| {
            Error::Usage(format!(
                "--ladder {ladder}: need comma-separated samples per pixel in 1..=1024"
            ))
        })?;
    let (scene, _) = load_scene(p)?;
    let study = furgather::render::primary_study::visibility_study(
        &scene,
        &p.look(),
        &p.render_settings(),
        reference_spp,
        &ladder,
    );
    println!(
        "reference: rays, {} samples/pixel, point-lit Kajiya-Kay; its own rRMSE {:.4} (from two halves); hair BVH build {:.3} s (rays only)",
        study.reference_spp, study.reference_noise, study.hair_bvh_secs
    );
    println!(
        "{:<18} {:>9} {:>10} {:>10} {:>9}",
        "primary", "wall s", "primary s", "fragments", "rRMSE"
    );
    let mut table = format!(
        "reference: rays, {} spp (own rRMSE {:.4}); hair BVH build {:.3} s, needed by rays only\n\n\
         | primary | wall s (primary + shading) | primary s | fragments | rRMSE vs reference |\n|---|---|---|---|---|\n",
        study.reference_spp, study.reference_noise, study.hair_bvh_secs
    );
    for r in &study.rows {
        println!(
            "{:<18} {:>9.3} {:>10.3} {:>10} {:>9.4}",
            r.label, r.wall_secs, r.primary_secs, r.fragments, r.rrmse
        );
        table += &format!(
            "| {} | {:.3} | {:.3} | {} | {:.4} |\n",
            r.label, r.wall_secs, r.primary_secs, r.fragments, r.rrmse
        );
    }
    for r in study
        .rows
        .iter()
        .filter(|r| r.label.starts_with("coverage"))
    {
        let line = match study.rays_rrmse_at(r.wall_secs) {
            Some(e) => format!(
                "{} at {:.3} s: rRMSE {:.4}; rays at the same time: {:.4} ({:.1}x the error)",
                r.label,
                r.wall_secs,
                r.rrmse,
                e,
                e / r.rrmse.max(1e-12)
            ),
            None => format!(
                "{} at {:.3} s: rRMSE {:.4}; outside the rays ladder's times",
                r.label, r.wall_secs, r.rrmse
            ),
        };
        println!("{line}");
        table += &format!("\n{line}\n");
    }
    write_table(output, &table)?;
    let panes = study
        .images
        .iter()
        .filter(|(n, _)| n == "reference" || n == "rays 4 spp" || n.starts_with("coverage"))
        .map(|(n, img)| (n.as_str(), img.clone()))
        .collect();
    write_labelled_sheet(panes, p, output)
}

fn write_table(sheet: &std::path::Path, table: &str) -> Result<(), Error> {
    let path = sheet.with_extension("md");
    furgather::io::write_atomically(&path, table.as_bytes())
        .map_err(|e| Error::Usage(format!("{}: {e}", path.display())))?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Exposes each pane as the preset asks, labels it, and writes them side by side.
fn write_labelled_sheet(
    panes: Vec<(&str, furgather::Image)>,
    p: &Preset,
    output: &std::path::Path,
) -> Result<(), Error> {
    let exposure = p.render_settings().exposure_stops.exp2();
    let label_scale = (p.file.camera.height / 180).max(1);
    let names: Vec<&str> = panes.iter().map(|(n, _)| *n).collect();
    let images: Vec<furgather::Image> = panes
        .into_iter()
        .map(|(name, mut img)| {
            for c in &mut img.pixels {
                *c *= exposure;
            }
            furgather::render::sheet::label(&mut img, name, label_scale);
            img
        })
        .collect();
    furgather::render::sheet::side_by_side(&images, 4).save_png(output, 0.0, true)?;
    println!(
        "wrote {} (panes left to right: {})",
        output.display(),
        names.join(", ")
    );
    Ok(())
}

#[cfg(feature = "gui")]
fn bench_viewer(p: Preset, trials: u32) -> Result<String, Error> {
    furgather::app::bench_beta_change(p, trials).map_err(Error::Usage)
}

#[cfg(not(feature = "gui"))]
fn bench_viewer(_p: Preset, _trials: u32) -> Result<String, Error> {
    Err(Error::Usage(
        "bench --viewer needs the viewer (built without the `gui` feature)".into(),
    ))
}

#[cfg(feature = "gui")]
fn view(
    preset: Option<PathBuf>,
    screenshot: Option<PathBuf>,
    after_passes: u32,
) -> Result<(), Error> {
    let restore_last = preset.is_none() && screenshot.is_none();
    let p = furgather::load_preset(preset.as_deref())?;
    let request = screenshot.map(|path| furgather::app::ScreenshotRequest {
        path,
        after_passes: after_passes.max(1),
    });
    furgather::app::run(p, request, restore_last).map_err(Error::Usage)
}

#[cfg(not(feature = "gui"))]
fn view(
    _preset: Option<PathBuf>,
    _screenshot: Option<PathBuf>,
    _after_passes: u32,
) -> Result<(), Error> {
    Err(Error::Usage(
        "this build has no viewer (built without the `gui` feature); use `furgather render PRESET -o out.png`".into(),
    ))
}

fn main() -> ExitCode {
    // A bug must still end as one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("furgather: internal error: {}{at}", msg.replace('\n', " "));
    }));
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if e.use_stderr() => {
            // One line, as every other failure: clap's own message spans several
            // (the value, the values allowed, a pointer to --help).
            let text = e.render().to_string();
            let line: Vec<&str> = text
                .lines()
                .map(str::trim)
                .filter(|l| !l.is_empty() && !l.starts_with("For more information"))
                .collect();
            eprintln!(
                "furgather: {}",
                line.join("; ").trim_start_matches("error: ")
            );
            return ExitCode::from(2);
        }
        Err(e) => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
    };
    match std::panic::catch_unwind(|| run(cli)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("furgather: {}", e.to_string().replace('\n', " "));
            ExitCode::from(e.exit_code())
        }
        Err(_) => ExitCode::from(101),
    }
}
