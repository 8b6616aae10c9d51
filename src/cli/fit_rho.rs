//! Find the density exponent ρ that brings combined occlusion closest (rRMSE) to
//! true-hair occlusion for this fur, printing the error curve.

use std::path::PathBuf;

use furgather::Error;

use super::common::{apply_size, SizeArgs};

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    /// Largest ρ tried (the scan is geometric from ρ_max/256, plus ρ = 0).
    #[arg(long, default_value_t = 32.0)]
    pub rho_max: f32,
    /// Number of ρ values scanned.
    #[arg(long, default_value_t = 13)]
    pub steps: u32,
    #[command(flatten)]
    pub size: SizeArgs,
}

pub fn run(args: Args) -> Result<(), Error> {
    let Args {
        preset,
        rho_max,
        steps,
        size,
    } = args;

    let mut p = furgather::load_preset(preset.as_deref())?;
    apply_size(&mut p, &size)?;
    if !(rho_max.is_finite() && rho_max > 0.0 && (2..=200).contains(&steps)) {
        return Err(Error::Usage(format!(
            "--rho-max {rho_max} --steps {steps}: need a finite ρ_max > 0 and 2..=200 steps"
        )));
    }
    let fit = furgather::study::fit_rho::fit_rho(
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
