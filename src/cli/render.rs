//! `furgather render`: the flags, then one frame, frames of a camera move
//! (`render_job`), or the one-process flicker study.

use std::path::PathBuf;
use std::time::Instant;

use furgather::scene::CameraMove;
use furgather::{Aov, Error, Renderer};

use super::common::{apply_cache, apply_size, load_scene, CacheArgs, SizeArgs};
use super::render_job;

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    /// PNG output.
    #[arg(short, long, default_value = "render.png")]
    pub output: PathBuf,
    /// What to render.
    #[arg(long, default_value = "beauty",
          value_parser = ["beauty", "coverage", "depth", "tangent", "ao"])]
    pub aov: String,
    /// Also write OpenEXR: for beauty, one multi-layer file (RGBA premultiplied,
    /// Z, tangent, diffuse, specular, skin, background, and the --layers asked
    /// for); for another --aov, that output alone.
    #[arg(long)]
    pub exr: Option<PathBuf>,
    /// Optional EXR layers, comma-separated: ao (ambient occlusion: traces its own
    /// rays against a hair BVH, so it costs a second or more), coverage, id.
    #[arg(long, default_value = "")]
    pub layers: String,
    /// PNG of the fur alone with straight alpha = coverage (film transparent),
    /// instead of over the environment.
    #[arg(long)]
    pub transparent: bool,
    /// Refine until the estimated per-pixel rRMSE (from the spread of the
    /// passes, over covered pixels) is under this many percent, instead of
    /// running the preset's passes.
    #[arg(long)]
    pub target_error: Option<f64>,
    /// Stop after this many seconds of passes; when that comes before the
    /// passes or the target, the image is still written and the exit code is 5.
    #[arg(long)]
    pub max_secs: Option<f64>,
    /// Write plan, timings and ray counts as JSON.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Override ambient-occlusion rays per sample.
    #[arg(long)]
    pub ao_samples: Option<u32>,
    #[command(flatten)]
    pub cache: CacheArgs,
    /// Frames of the camera move (orbit, dolly): each frame renders on its own,
    /// as a farm would, into numbered outputs (render.0000.png, out.0000.exr,
    /// stats.0000.json).
    #[arg(long, default_value_t = 1)]
    pub frames: u32,
    /// Only these frames of the move, e.g. 10-19 (or 7): the same bits as the
    /// whole sequence's, in any order, on any machine.
    #[arg(long)]
    pub frame_range: Option<String>,
    /// Instead: render the frames in one process, one after the other, and print
    /// the flicker figure of each consecutive pair and their mean.
    #[arg(long)]
    pub flicker: bool,
    /// Orbit the camera about the target's vertical axis by this many degrees
    /// over the animation.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub orbit: f32,
    /// Dolly: scale the camera's distance to the target by this factor by the
    /// last frame (e.g. 0.8 moves 20% closer), changing every strand's pixel length.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub dolly: f32,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args {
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
    } = args;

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
            CameraMove {
                frames,
                orbit_deg: orbit,
                dolly,
            },
            &output,
            aov == Aov::Beauty,
        );
    }
    render_job::catch_interrupts();
    let job = render_job::Job {
        aov,
        output,
        exr,
        stats,
        extras: render_job::parse_layers(&layers)?,
        transparent,
        target_error,
        max_secs,
    };
    match frame_range {
        None if frames == 1 => render_job::render_frame(&p, scene, scene_secs, settings, &job),
        range => render_job::render_frames(
            &p,
            &scene,
            settings,
            &job,
            CameraMove {
                frames,
                orbit_deg: orbit,
                dolly,
            },
            range.as_deref(),
        ),
    }
}

/// Writes an animation as a numbered PNG sequence and prints each frame's flicker.
fn render_animation(
    mut renderer: Renderer,
    mv: CameraMove,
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
        furgather::study::flicker::animate(&mut renderer, mv, |k, image, flicker, stats| {
            let path = render_job::numbered(output, k);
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
    let mean = furgather::study::flicker::mean_flicker(&figures);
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
        render_job::numbered(output, 0).display(),
        render_job::numbered(output, mv.frames - 1).display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
