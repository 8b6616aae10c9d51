//! Shading models. Each is a pure function of geometry and look; nothing here traces
//! rays or knows about images.

pub mod cone_shell;
pub mod gather;
pub mod kajiya_kay;
pub mod occlusion;
pub mod point_lit;
pub mod pool;
pub mod sampling;

use glam::Vec3;

/// How gather rays are occluded (docs/model.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Occlusion {
    /// V = 1.
    None,
    /// V = 0 if the ray hits skin geometry, else 1 (ray traced).
    Skin,
    /// V = exp(−ρ d): the volume model, no rays traced.
    Volumetric,
    /// Skin × volumetric: the talk's production mode.
    #[default]
    Combined,
    /// Ray traced against every strand and the skin: the reference.
    TrueHair,
    /// Skin as in combined, hair by the groom's own density field: V = exp(−ρ_f ∫σ)
    /// along the ray (docs/model.md §7), no strand traced.
    DensityField,
}

impl Occlusion {
    pub const ALL: [Occlusion; 6] = [
        Occlusion::None,
        Occlusion::Skin,
        Occlusion::Volumetric,
        Occlusion::Combined,
        Occlusion::TrueHair,
        Occlusion::DensityField,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Occlusion::None => "none",
            Occlusion::Skin => "skin",
            Occlusion::Volumetric => "volumetric",
            Occlusion::Combined => "combined",
            Occlusion::TrueHair => "true-hair",
            Occlusion::DensityField => "density-field",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Occlusion::ALL.into_iter().find(|o| o.name() == s)
    }

    /// Gather rays are traced against skin.
    pub fn traces_skin(self) -> bool {
        matches!(
            self,
            Occlusion::Skin | Occlusion::Combined | Occlusion::TrueHair | Occlusion::DensityField
        )
    }

    /// Gather rays are traced against every strand.
    pub fn traces_hair(self) -> bool {
        self == Occlusion::TrueHair
    }

    /// The volume model attenuates gather rays.
    pub fn volumetric(self) -> bool {
        matches!(self, Occlusion::Volumetric | Occlusion::Combined)
    }

    /// Gather rays march through the groom's density field.
    pub fn density_field(self) -> bool {
        self == Occlusion::DensityField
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

    pub const ALL: [Model; 2] = [Model::ConeShell, Model::KajiyaKay];

    pub fn parse(s: &str) -> Option<Self> {
        Model::ALL.into_iter().find(|o| o.name() == s)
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
    /// ρ, the volumetric density exponent (≥ 0).
    pub density_rho: f32,
    /// ρ_f, the density field's scale (≥ 0): 1 is the groom's physical density.
    pub field_rho: f32,
    pub model: Model,
}

impl Default for Look {
    fn default() -> Self {
        Self {
            blur_diffuse_rad: std::f32::consts::FRAC_PI_2,
            blur_specular_rad: 12f32.to_radians(),
            occlusion: Occlusion::DensityField,
            density_rho: 2.0,
            field_rho: 1.0,
            model: Model::ConeShell,
            hair_color: Vec3::new(0.55, 0.38, 0.22),
            specular: 0.12,
            specular_exponent: 80.0,
            skin_color: Vec3::new(0.45, 0.34, 0.3),
        }
    }
}
