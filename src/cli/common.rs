//! Flags several subcommands share, and how they edit a preset.

use std::time::Instant;

use furgather::{Error, Preset};

#[derive(clap::Args, Clone)]
pub struct SizeArgs {
    /// Override the preset's image width (keeps the aspect ratio if --height is not given).
    #[arg(long)]
    pub width: Option<u32>,
    /// Override the preset's image height (keeps the aspect ratio if --width is not given).
    #[arg(long)]
    pub height: Option<u32>,
    /// Override the preset's samples per pixel.
    #[arg(long)]
    pub spp: Option<u32>,
    /// Override the preset's number of progressive gather passes.
    #[arg(long)]
    pub passes: Option<u32>,
    /// Primary visibility: ray-traced samples or analytic strand coverage.
    #[arg(long, value_parser = ["rays", "coverage"])]
    pub primary: Option<String>,
    /// How coverage composites overlapping strands: sub-pixel masks or alpha.
    #[arg(long, value_parser = ["masks", "alpha"])]
    pub overlap: Option<String>,
    /// Override the preset's number of strands (grown fur only).
    #[arg(long)]
    pub strands: Option<u32>,
}

#[derive(clap::Args, Clone)]
pub struct CacheArgs {
    /// Reflection cache on or off (overrides the preset's cache.enabled).
    #[arg(long, value_parser = ["on", "off"])]
    pub cache: Option<String>,
    /// Nested lattices on, or off: nodes placed per frame from the current count
    /// (shows the popping the lattices remove).
    #[arg(long, value_parser = ["on", "off"])]
    pub lattice: Option<String>,
}

pub fn apply_cache(preset: &mut Preset, args: &CacheArgs) {
    if let Some(c) = &args.cache {
        preset.file.cache.enabled = c == "on";
    }
    if let Some(l) = &args.lattice {
        preset.file.cache.lattice = l == "on";
    }
}

pub fn apply_size(preset: &mut Preset, size: &SizeArgs) -> Result<(), Error> {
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

/// Builds the scene, timing it.
pub fn load_scene(preset: &Preset) -> Result<(furgather::Scene, f64), Error> {
    let t = Instant::now();
    let scene = preset.scene()?;
    Ok((scene, t.elapsed().as_secs_f64()))
}

/// The scene matrix's table (`bench --noise --matrix`, `report --matrix`): the
/// cells whose names contain one of `filter`'s comma-separated words (all, if
/// none) at `width` px, `passes` passes each, from the project's folder (it reads
/// presets/ and assets/), each cell reported on stderr as it is done.
pub fn scene_matrix(filter: &str, width: u32, passes: u32) -> Result<String, Error> {
    use furgather::report::matrix;
    let root = std::env::current_dir().map_err(|e| Error::Usage(e.to_string()))?;
    if !root.join("presets").is_dir() || !root.join("assets").is_dir() {
        return Err(Error::Usage(
            "--matrix: run it from the project's folder (it reads presets/ and assets/)".into(),
        ));
    }
    let inputs = matrix::Inputs::new(&root, &std::env::temp_dir().join("furgather-matrix"))?;
    let filters: Vec<&str> = filter
        .split(',')
        .map(str::trim)
        .filter(|f| !f.is_empty())
        .collect();
    let runs = matrix::measure(&inputs, &filters, width, passes, |r| {
        eprintln!(
            "{}: {:.3} error·√pass, {:.3} s a pass, to 5% {:.1} s",
            r.cell.name(),
            r.run.error_sqrt_pass,
            r.run.secs_per_pass,
            r.run.secs_to(0.05)
        );
    })?;
    if runs.is_empty() {
        return Err(Error::Usage(format!(
            "--matrix {filter}: no cell's name contains that"
        )));
    }
    Ok(matrix::table(&runs))
}
