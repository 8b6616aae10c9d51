//! Measure primary visibility, BVH builds and fur generation on this machine.

use std::path::PathBuf;
use std::time::Instant;

use furgather::{Error, Preset};

use super::common::{apply_size, SizeArgs};

/// The presets `bench --noise` measures when given none.
const NOISE_PRESETS: &str = "presets/sunlit.toml,presets/paper.toml,presets/bunny.toml";
/// The presets `bench --fidelity` measures when given none: every shipped one
/// that gathers.
const FIDELITY_PRESETS: &str = "presets/default.toml,presets/paper.toml,presets/bunny.toml,presets/sunlit.toml,presets/flattened.toml";

#[derive(clap::Args)]
pub struct Args {
    /// Preset to measure (default: presets/paper.toml).
    pub preset: Option<PathBuf>,
    /// Timed repetitions of each measurement.
    #[arg(long, default_value_t = 3)]
    pub repeat: u32,
    /// Also compare the ξ1 samplers' rRMSE at equal ray count on this preset
    /// (e.g. presets/default.toml) against a many-pass reference.
    #[arg(long, conflicts_with_all = ["viewer", "scaling"])]
    pub samplers: bool,
    /// Print the measurements as a markdown table (the README's performance table).
    #[arg(long, conflicts_with_all = ["viewer", "scaling", "noise"])]
    pub markdown: bool,
    /// Instead: the viewer's β change → updated image latency (no window).
    #[arg(long, conflicts_with = "scaling")]
    pub viewer: bool,
    /// Instead: time and peak memory of one coverage frame (primary, layout,
    /// one pass) at each of these strand counts, each in its own process.
    #[arg(long)]
    pub scaling: Option<String>,
    /// Instead: the gather noise of each of these presets (comma-separated) in its
    /// own configuration: error·√pass, seconds a pass, the brightest 1% of
    /// pixels' share, the share of each term, time to 5% and 1%.
    #[arg(long, num_args = 0..=1, default_missing_value = NOISE_PRESETS,
          conflicts_with_all = ["samplers", "viewer", "scaling"])]
    pub noise: Option<String>,
    /// With `--noise`: each preset once per light-sampling step, each step added
    /// to the one before, so each part is measured on its own.
    #[arg(long, requires = "noise")]
    pub ablation: bool,
    /// With `--noise`: instead of presets, the scene matrix (grooms × lights in
    /// the defaults a user gets, at 640×480 unless --width says otherwise);
    /// optionally only the cells whose names contain one of these
    /// comma-separated words (e.g. `short-dense,emitter`).
    #[arg(long, requires = "noise", num_args = 0..=1, default_missing_value = "")]
    pub matrix: Option<String>,
    /// Passes each `--noise` render runs.
    #[arg(long, default_value_t = 32)]
    pub noise_passes: u32,
    /// Instead: each fast occlusion mode against true hair at convergence (two
    /// independent halves a mode, both noises removed) on each of these presets
    /// (comma-separated; default every shipped preset that gathers), as a
    /// markdown table.
    #[arg(long, num_args = 0..=1, default_missing_value = FIDELITY_PRESETS,
          conflicts_with_all = ["samplers", "viewer", "scaling", "noise"])]
    pub fidelity: Option<String>,
    /// Passes of each half of a `--fidelity` mode.
    #[arg(long, default_value_t = 12)]
    pub fidelity_passes: u32,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args {
        preset,
        repeat,
        samplers,
        markdown,
        viewer,
        scaling,
        noise,
        ablation,
        matrix,
        noise_passes,
        fidelity,
        fidelity_passes,
        size,
    } = args;
    if let Some(filter) = matrix {
        return bench_matrix(&filter, noise_passes, &size);
    }
    if let Some(list) = fidelity {
        return bench_fidelity(&list, fidelity_passes, &size);
    }
    if let Some(list) = noise {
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
    } else if let Some(counts) = scaling {
        let path = preset.unwrap_or_else(|| PathBuf::from("presets/paper.toml"));
        bench_scaling(&path, &counts, &size)
    } else if viewer {
        let mut p = match preset {
            Some(path) => Preset::load(&path)?,
            None => Preset::embedded_default()?,
        };
        apply_size(&mut p, &size)?;
        let _ = samplers;
        print!("{}", bench_viewer(p, repeat.max(1) * 3)?);
        Ok(())
    } else {
        let path = preset.unwrap_or_else(|| PathBuf::from("presets/paper.toml"));
        let mut p = Preset::load(&path)?;
        apply_size(&mut p, &size)?;
        let report = furgather::bench::run(&p, repeat.max(1))?;
        if markdown {
            print!("{}", furgather::bench::markdown(&report));
        } else {
            print!("{report}");
        }
        if samplers {
            print!("{}", furgather::bench::samplers(&p)?);
        }
        Ok(())
    }
}

/// `bench --noise --matrix`: every cell of the scene matrix (or those matching
/// `filter`), one markdown table.
fn bench_matrix(filter: &str, passes: u32, size: &SizeArgs) -> Result<(), Error> {
    print!(
        "{}",
        super::common::scene_matrix(filter, size.width.unwrap_or(640), passes)?
    );
    Ok(())
}

/// `bench --fidelity`: combined and density-field against true hair on each
/// preset, one markdown table.
fn bench_fidelity(list: &str, passes: u32, size: &SizeArgs) -> Result<(), Error> {
    use furgather::shading::Occlusion;
    use furgather::study::fidelity::{cells, fidelity_study, COLUMNS};
    let mut out = format!(
        "| preset | {} |\n|{}\n",
        COLUMNS.join(" | "),
        "---|".repeat(9)
    );
    for path in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let mut p = Preset::load(std::path::Path::new(path))?;
        apply_size(&mut p, size)?;
        let scene = p.scene()?;
        let t = Instant::now();
        let study = fidelity_study(
            &scene,
            &p.look(),
            &p.render_settings(),
            &[Occlusion::Combined, Occlusion::DensityField],
            passes.max(1),
        );
        eprintln!("{path}: {:.1} s", t.elapsed().as_secs_f64());
        for row in &study.rows {
            out += &format!("| {} | {} |\n", p.file.name, cells(row).join(" | "));
        }
    }
    print!("{out}");
    Ok(())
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
    std::fs::create_dir_all(&dir).map_err(|e| {
        Error::Output(furgather::render::image::OutputError {
            path: dir.display().to_string(),
            message: e.to_string(),
        })
    })?;
    Ok(dir)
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
