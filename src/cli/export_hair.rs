//! Write a preset's strands to a file: Cem Yuksel's .hair, or USD BasisCurves
//! (.usda text, .usdc or .usd binary, .usdz package), by the output's extension.

use std::path::PathBuf;

use furgather::Error;

use super::common::load_scene;

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    #[arg(short, long, default_value = "fur.hair")]
    pub output: PathBuf,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args { preset, output } = args;

    let p = furgather::load_preset(preset.as_deref())?;
    let (scene, secs) = load_scene(&p)?;
    let hair = output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("hair"));
    let written = if furgather::scene::usd::is_usd_path(&output) {
        furgather::scene::usd::write_fur(&output, &scene.fur, p.meters_per_unit()?)
    } else if hair {
        furgather::scene::hair_file::write(&output, &scene.fur)
    } else {
        return Err(Error::Usage(format!(
            "{}: unknown fur format: name the output .hair, .usda, .usdc, .usd or .usdz",
            output.display()
        )));
    };
    // A file that cannot be written is an output error (exit 4), as for images.
    written.map_err(|e| {
        let message = match e {
            furgather::SceneError::Asset { message, .. } => message,
            other => other.to_string(),
        };
        Error::Output(furgather::render::image::OutputError {
            path: output.display().to_string(),
            message,
        })
    })?;
    println!(
        "wrote {} ({} strands, {} points; scene built in {secs:.3} s)",
        output.display(),
        scene.fur.strand_count(),
        scene.fur.points.len()
    );
    Ok(())
}
