//! Print what a preset would build and trace (the plan).

use std::path::PathBuf;

use furgather::Error;

use super::common::{apply_size, load_scene, SizeArgs};

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args { preset, size } = args;

    let mut p = furgather::load_preset(preset.as_deref())?;
    apply_size(&mut p, &size)?;
    let (scene, secs) = load_scene(&p)?;
    let plan = furgather::Plan::new(&scene, &p.look(), &p.render_settings());
    print!("{plan}");
    let defaults = p.defaults_in_use();
    if !defaults.is_empty() {
        println!("defaults (not set in the preset; each the best measured):");
        for d in &defaults {
            println!("  {} = {}: {}", d.key, d.value, d.why);
        }
    }
    println!("scene built in {secs:.3} s");
    Ok(())
}
