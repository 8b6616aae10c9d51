//! `furgather compare`: panes side by side with a table, per shading model, per
//! occlusion mode (`--modes`), cache off against on (`--cache`), or primary
//! visibility methods (`--visibility`).

use std::path::PathBuf;
use std::time::Instant;

use furgather::preset::Named;
use furgather::{Error, Preset, Renderer};

use super::common::{apply_size, load_scene, SizeArgs};

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    /// Comma-separated models, in pane order: kajiya-kay, cone-shell.
    #[arg(long, default_value = "kajiya-kay,cone-shell",
          conflicts_with_all = ["modes", "cache", "visibility"])]
    pub models: String,
    /// Comma-separated occlusion modes instead (none, skin, volumetric, combined,
    /// true-hair, density-field), cone-shell gathering over one shared primary
    /// pass, each rendered twice (independent seeds, --passes each) and scored
    /// against true hair with both noises removed; ratio maps beside the sheet.
    #[arg(long)]
    pub modes: Option<String>,
    /// Instead: cache off against cache on at the preset's passes, both scored
    /// against a converged cache-off reference, with gather rays and wall time.
    #[arg(long, conflicts_with_all = ["modes", "visibility"])]
    pub cache: bool,
    /// Passes of the cache study's reference (two independent halves).
    #[arg(long, default_value_t = 64, requires = "cache")]
    pub reference_passes: u32,
    /// Instead: primary visibility, ray-traced samples at a ladder of samples
    /// per pixel against analytic coverage, all point-lit (no gather noise),
    /// scored against a many-sample ray-traced reference, with time per frame.
    #[arg(long, conflicts_with = "modes")]
    pub visibility: bool,
    /// Samples per pixel of the visibility study's reference.
    #[arg(long, default_value_t = 256, requires = "visibility")]
    pub reference_spp: u32,
    /// Samples per pixel the visibility study tries for rays.
    #[arg(long, default_value = "1,2,4,8,16,32", requires = "visibility")]
    pub ladder: String,
    #[arg(short, long, default_value = "compare.png")]
    pub output: PathBuf,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let mut p = furgather::load_preset(args.preset.as_deref())?;
    apply_size(&mut p, &args.size)?;
    if args.visibility {
        compare_visibility(&p, args.reference_spp, &args.ladder, &args.output)
    } else if args.cache {
        compare_cache(&p, args.reference_passes, &args.output)
    } else if let Some(modes) = &args.modes {
        compare_modes(&p, modes, &args.output)
    } else {
        compare_models(&p, &args.models, &args.output)
    }
}

/// One pane per shading model, with the p ↔ β match printed.
fn compare_models(p: &Preset, models: &str, output: &std::path::Path) -> Result<(), Error> {
    let models: Vec<furgather::shading::Model> = models
        .split(',')
        .map(|m| {
            furgather::shading::Model::parse(m.trim()).ok_or_else(|| {
                Error::Usage(format!(
                    "--models {m}: must be one of {}",
                    furgather::shading::Model::names()
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let (scene, _) = load_scene(p)?;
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
    write_labelled_sheet(panes, p, output)?;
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
    let study = furgather::study::cache::cache_study(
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

/// One pane per occlusion mode, all from one primary pass, each rendered twice
/// with independent gather seeds so its bias against true hair is measured with
/// both noises taken out (`study::fidelity`): per pixel, over 8- and 16-pixel
/// blocks, the mean ratio, a ratio map per mode, and the time to 5%.
fn compare_modes(p: &Preset, modes: &str, output: &std::path::Path) -> Result<(), Error> {
    use furgather::shading::Occlusion;
    let modes: Vec<Occlusion> = modes
        .split(',')
        .map(|m| {
            Occlusion::parse(m.trim()).ok_or_else(|| {
                Error::Usage(format!(
                    "--modes {m}: must be one of {}",
                    Occlusion::names()
                ))
            })
        })
        .collect::<Result<_, _>>()?;
    let (scene, _) = load_scene(p)?;
    let t = Instant::now();
    let study = furgather::study::fidelity::fidelity_study(
        &scene,
        &p.look(),
        &p.render_settings(),
        &modes,
        p.file.render.passes,
    );
    println!(
        "{} passes a half, two halves a mode, against true hair with both noises removed ({:.1} s in all)",
        study.passes,
        t.elapsed().as_secs_f64()
    );
    // Each row's cells once, printed as columns and written as markdown.
    let header = furgather::study::fidelity::COLUMNS.map(String::from);
    let rows: Vec<[String; 8]> = study
        .rows
        .iter()
        .map(furgather::study::fidelity::cells)
        .collect();
    let widths = header.each_ref().map(|h| h.chars().count());
    let mut table = format!("| {} |\n|{}\n", header.join(" | "), "---|".repeat(8));
    for cells in std::iter::once(&header).chain(&rows) {
        let line: Vec<String> = cells
            .iter()
            .zip(widths)
            .enumerate()
            .map(|(i, (c, w))| {
                if i == 0 {
                    format!("{c:<14}")
                } else {
                    format!("{c:>w$}")
                }
            })
            .collect();
        println!("{}", line.join(" "));
    }
    for cells in &rows {
        table += &format!("| {} |\n", cells.join(" | "));
    }
    write_table(output, &table)?;
    let stem = output.with_extension("");
    for r in study.rows.iter().filter(|r| r.mode != Occlusion::TrueHair) {
        if let Some(map) = study.ratio_map(r.mode) {
            let path =
                std::path::PathBuf::from(format!("{}-ratio-{}.png", stem.display(), r.mode.name()));
            map.save_png(&path, 0.0, false)?;
            println!(
                "wrote {} (8×8-px blocks of {} / true hair: white 1, red +30%, blue −30%)",
                path.display(),
                r.mode.name()
            );
        }
    }
    let panes = study
        .rows
        .iter()
        .filter(|r| modes.contains(&r.mode))
        .map(|r| (r.mode.name(), r.image.clone()))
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
    let study = furgather::study::visibility::visibility_study(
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
            furgather::report::sheet::label(&mut img, name, label_scale);
            img
        })
        .collect();
    furgather::report::sheet::side_by_side(&images, 4).save_png(output, 0.0, true)?;
    println!(
        "wrote {} (panes left to right: {})",
        output.display(),
        names.join(", ")
    );
    Ok(())
}
