//! Shading models. Each is a pure function of geometry and look; nothing here traces
//! rays or knows about images.

pub mod cone_shell;
pub mod gather;
pub mod kajiya_kay;
pub mod point_lit;
pub mod sampling;

use glam::Vec3;

/// How gather rays are occluded (MODEL.md §4). Volumetric, combined and true-hair
/// modes come with the occlusion model; each adds a factor to the visibility V.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Occlusion {
    /// V = 1.
    None,
    /// V = 0 if the ray hits skin geometry, else 1 (ray traced).
    #[default]
    Skin,
}

impl Occlusion {
    pub fn name(self) -> &'static str {
        match self {
            Occlusion::None => "none",
            Occlusion::Skin => "skin",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [Occlusion::None, Occlusion::Skin]
            .into_iter()
            .find(|o| o.name() == s)
    }
}

/// Which hair model shades the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Model {
    /// Area-lit cone-shell gathering (the talk's model).
    #[default]
    ConeShell,
    /// Point-lit Kajiya-Kay under the scene's distant lights: the reference the
    /// talk compares against. No rays are gathered.
    KajiyaKay,
}

impl Model {
    pub fn name(self) -> &'static str {
        match self {
            Model::ConeShell => "cone-shell",
            Model::KajiyaKay => "kajiya-kay",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [Model::ConeShell, Model::KajiyaKay]
            .into_iter()
            .find(|o| o.name() == s)
    }
}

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
    /// β_d and β_s of the cone-shells, radians.
    pub blur_diffuse_rad: f32,
    pub blur_specular_rad: f32,
    pub occlusion: Occlusion,
    pub model: Model,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            blur_diffuse_rad: std::f32::consts::FRAC_PI_2,
            blur_specular_rad: 12f32.to_radians(),
            occlusion: Occlusion::Skin,
            model: Model::ConeShell,
            hair_color: Vec3::new(0.55, 0.38, 0.22),
            specular: 0.12,
            specular_exponent: 80.0,
            skin_color: Vec3::new(0.45, 0.34, 0.3),
        }
    }
}
