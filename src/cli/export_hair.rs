//! Write a preset's strands to a file: Cem Yuksel's .hair, or USD BasisCurves
//! (.usda text, .usdc or .usd binary, .usdz package), by the output's extension;
//! with `--scene`, the whole shot as USD (skin, fur, camera, dome light).

use std::path::{Path, PathBuf};

use furgather::{Error, Preset, Scene};

use super::common::load_scene;

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    #[arg(short, long, default_value = "fur.hair")]
    pub output: PathBuf,
    /// Write the whole scene as one USD layer: the skin as a Mesh, the fur,
    /// the camera and the environment as a DomeLight (a map or a constant;
    /// emissive objects and Kajiya-Kay lights are left out, and said so).
    #[arg(long)]
    pub scene: bool,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args {
        preset,
        output,
        scene: whole,
    } = args;

    let p = furgather::load_preset(preset.as_deref())?;
    let (scene, secs) = load_scene(&p)?;
    if whole {
        return export_scene(&p, &scene, &output, secs);
    }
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
    written.map_err(|e| output_error(&output, e))?;
    println!(
        "wrote {} ({} strands, {} points; scene built in {secs:.3} s)",
        output.display(),
        scene.fur.strand_count(),
        scene.fur.points.len()
    );
    Ok(())
}

/// A file that cannot be written is an output error (exit 4), as for images.
fn output_error(output: &Path, e: furgather::SceneError) -> Error {
    let message = match e {
        furgather::SceneError::Asset { message, .. } => message,
        other => other.to_string(),
    };
    Error::Output(furgather::render::image::OutputError {
        path: output.display().to_string(),
        message,
    })
}

fn export_scene(p: &Preset, scene: &Scene, output: &Path, secs: f64) -> Result<(), Error> {
    use furgather::scene::env::EnvKind;
    use furgather::scene::usd::{write_shot, DomeOut, ShotOut};
    if !furgather::scene::usd::is_usd_path(output) {
        return Err(Error::Usage(format!(
            "{}: --scene writes USD: name the output .usda, .usdc, .usd or .usdz",
            output.display()
        )));
    }
    let package = furgather::scene::usd::UsdFormat::from_path(output)
        == Some(furgather::scene::usd::UsdFormat::Package);
    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let env = &scene.environment;
    let e = &p.file.environment;
    let dome = match &env.kind {
        EnvKind::Map(_) if e.usd.is_some() => {
            return Err(Error::Usage(
                "the environment is already a USD dome light: export its stage with the USD tools".into(),
            ))
        }
        // A package carries its map inside; a layer names the file beside it.
        EnvKind::Map(_) if package => DomeOut {
            texture: None,
            intensity: env.intensity,
            color: glam::Vec3::ONE,
            rotation_deg: e.rotation_deg,
            packaged: p.map_file()?,
        },
        EnvKind::Map(_) => DomeOut {
            texture: p.map_path_from(&dir)?,
            intensity: env.intensity,
            color: glam::Vec3::ONE,
            rotation_deg: e.rotation_deg,
            packaged: None,
        },
        EnvKind::Constant(c) => DomeOut {
            texture: None,
            intensity: env.intensity,
            color: *c,
            rotation_deg: 0.0,
            packaged: None,
        },
        EnvKind::Sky(_) => {
            return Err(Error::Usage(
                "environment.kind = \"sky\" has no USD dome light: light the shot with a map or a constant to export it".into(),
            ))
        }
    };
    let camera = p.camera();
    let shot = ShotOut {
        skin: scene.skin.as_ref(),
        fur: &scene.fur,
        camera: &camera,
        dome,
    };
    write_shot(output, &shot, p.meters_per_unit()?).map_err(|e| output_error(output, e))?;
    let left_out = scene.emitters.len() + p.file.lights.len();
    println!(
        "wrote {} ({}{} strands, camera, dome light{}; scene built in {secs:.3} s)",
        output.display(),
        if scene.skin.is_some() { "skin, " } else { "" },
        scene.fur.strand_count(),
        if left_out > 0 {
            format!("; {left_out} emissive objects and lights left out")
        } else {
            String::new()
        }
    );
    Ok(())
}
