//! Open the interactive viewer (needs the `gui` feature and a display).

use std::path::PathBuf;

use furgather::Error;

#[derive(clap::Args)]
pub struct Args {
    pub preset: Option<PathBuf>,
    /// Save a screenshot of the window here once every pane has
    /// --after-passes passes, then quit (for CI and documentation).
    #[arg(long)]
    pub screenshot: Option<PathBuf>,
    #[arg(long, default_value_t = 4)]
    pub after_passes: u32,
}

pub fn run(args: Args) -> Result<(), Error> {
    view(args.preset, args.screenshot, args.after_passes)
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
