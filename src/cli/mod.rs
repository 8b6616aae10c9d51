//! The `furgather` command line: one file per subcommand, each with its flags
//! (`Args`) and its `run`; `common` holds the flags several share.

mod bench;
mod common;
mod compare;
mod export_hair;
mod fit_rho;
mod info;
mod render;
mod render_job;
mod report;
mod view;

use clap::{Parser, Subcommand};
use furgather::Error;

#[derive(Parser)]
#[command(
    name = "furgather",
    version,
    about = "Fur look development: grow, light and render fur"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Open the interactive viewer (needs the `gui` feature and a display).
    View(view::Args),
    /// Render a preset (the embedded default if none) to an image.
    Render(render::Args),
    /// Render a preset once per shading model and write them side by side (the talk's
    /// point-lit Kajiya-Kay against area-lit cone-shell gathering).
    Compare(compare::Args),
    /// Find the density exponent ρ that brings combined occlusion closest (rRMSE) to
    /// true-hair occlusion for this fur, printing the error curve.
    FitRho(fit_rho::Args),
    /// Error against run time: every configuration (samplers x cache x occlusion
    /// modes x primary method) along a ladder of budgets, against a ray-traced
    /// true-hair reference kept on disk; writes report.md, error_vs_time.csv and
    /// .png and the images into OUTPUT.
    Report(report::Args),
    /// Write a preset's strands to a file: Cem Yuksel's .hair, or USD BasisCurves
    /// (.usda text, .usdc or .usd binary, .usdz package), by the output's extension.
    ExportHair(export_hair::Args),
    /// Print what a preset would build and trace (the plan).
    Info(info::Args),
    /// Measure primary visibility, BVH builds and fur generation on this machine.
    Bench(bench::Args),
}

/// Runs the command line's subcommand (the viewer when none is given).
pub fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        None => view::run(view::Args {
            preset: None,
            screenshot: None,
            after_passes: 4,
        }),
        Some(Command::View(args)) => view::run(args),
        Some(Command::Render(args)) => render::run(args),
        Some(Command::Compare(args)) => compare::run(args),
        Some(Command::FitRho(args)) => fit_rho::run(args),
        Some(Command::Report(args)) => report::run(args),
        Some(Command::ExportHair(args)) => export_hair::run(args),
        Some(Command::Info(args)) => info::run(args),
        Some(Command::Bench(args)) => bench::run(args),
    }
}
