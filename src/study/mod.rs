//! Studies built on the renderer, for the command line and the report: cache off
//! against on (`cache`), primary visibility methods (`visibility`), the fit of
//! the volumetric density ρ to true-hair occlusion (`fit_rho`), and flicker over
//! a camera move (`flicker`). Nothing in the frame pipeline depends on them.

pub mod cache;
pub mod fidelity;
pub mod fit_rho;
pub mod flicker;
pub mod visibility;
