//! furgather: fur look development after Neulander's "Fast Furry Ray Gathering".
//!
//! Pipeline (docs/design.md): `scene` (what is rendered) → `accel` (BVHs, ray–strand
//! intersection) → `shading` (models) → `cache` (the reflection cache) → `render`
//! (plan, primary pass, gather passes, resolve, outputs) → `preset` (files to
//! scenes) → `study`, `report`, `bench` (measurements on the renderer) → `app`
//! (the egui viewer, feature `gui`), which drives the same `Renderer` as the
//! command line (`src/cli/`). Each module uses only those before it
//! (`tests/layering.rs`); `rng` and `io` are open to all.

pub mod accel;
pub mod bench;
pub mod cache;
pub mod density;
pub mod fuzz;
pub mod io;
pub mod preset;
pub mod render;
pub mod report;
pub mod rng;
pub mod scene;
pub mod shading;
pub mod study;

#[cfg(test)]
pub(crate) mod testing;

#[cfg(feature = "gui")]
pub mod app;

pub use preset::{Preset, PresetError};
pub use render::{Aov, Image, Plan, RenderSettings, Renderer, Stats};
pub use scene::{Scene, SceneError};
pub use shading::Look;

/// Every error a user can meet, one line each.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Preset(#[from] PresetError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Output(#[from] render::image::OutputError),
    #[error("{0}")]
    Usage(String),
    /// Stopped (out of time) before the goal; the outputs are written.
    #[error("{0}")]
    Cancelled(String),
}

impl Error {
    /// The process exit code: 2 for a usage error, 3 for input that cannot be read
    /// or is invalid (a preset, a mesh, a map, a .hair file), 4 for an output that
    /// cannot be written, 5 for a render stopped by `--max-secs` before its goal
    /// (its outputs written).
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Usage(_) => 2,
            Error::Preset(_) | Error::Scene(_) => 3,
            Error::Output(_) => 4,
            Error::Cancelled(_) => 5,
        }
    }
}

/// Loads a preset from a path, or the embedded default when there is none.
pub fn load_preset(path: Option<&std::path::Path>) -> Result<Preset, Error> {
    Ok(match path {
        Some(p) => Preset::load(p)?,
        None => Preset::embedded_default()?,
    })
}
