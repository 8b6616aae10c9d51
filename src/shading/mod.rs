//! Shading models. Each is a pure function of geometry and look; nothing here traces
//! rays or knows about images.

pub mod kajiya_kay;
pub mod preview;

use glam::Vec3;

/// The art-directed look: what an artist changes without regrowing fur or redoing
/// primary visibility.
#[derive(Clone, Debug, PartialEq)]
pub struct Look {
    /// k_d: base hair colour; each strand multiplies it by its own tint.
    pub hair_color: Vec3,
    /// k_s: specular weight (grey).
    pub specular: f32,
    /// Kajiya-Kay specular exponent p of the point-lit preview and reference.
    pub specular_exponent: f32,
    pub skin_color: Vec3,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            hair_color: Vec3::new(0.55, 0.38, 0.22),
            specular: 0.12,
            specular_exponent: 80.0,
            skin_color: Vec3::new(0.45, 0.34, 0.3),
        }
    }
}
