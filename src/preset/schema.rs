//! The preset file's schema: one struct per TOML section, field for field, and the
//! enumerated fields as types. Each enumeration has one list of names
//! ([`Named::ALL`]) that parsing, validation, the viewer's menus and the error
//! messages all read.

use serde::{Deserialize, Serialize};

use crate::cache::CacheSettings;
use crate::render::RenderSettings;
pub use crate::shading::sampling::SamplerKind;
use crate::shading::{Look, Model, Occlusion};

/// A field that takes one of a fixed list of names.
pub trait Named: Copy + PartialEq + 'static {
    /// Every value, in the order menus and messages list them.
    const ALL: &'static [Self];
    /// The key the field has in a preset (for messages).
    const KEY: &'static str;
    fn name(self) -> &'static str;

    fn from_name(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == s)
    }

    /// "a, b, c": the names, for messages and `--help`.
    fn names() -> String {
        Self::ALL
            .iter()
            .map(|v| v.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// Serde for a [`Named`] field: its name as a string; an unknown name is refused
/// with the key, the value and the list (`skin.shape = "cube": must be one of
/// sphere, plane, mesh, none`).
pub mod named {
    use super::Named;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: Named, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.name())
    }

    pub fn deserialize<'de, T: Named, D: Deserializer<'de>>(d: D) -> Result<T, D::Error> {
        let s = String::deserialize(d)?;
        T::from_name(&s).ok_or_else(|| {
            serde::de::Error::custom(format!("{} = {s:?}: must be one of {}", T::KEY, T::names()))
        })
    }
}

/// The skin: a built-in shape, a mesh file, or none.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkinShape {
    Sphere,
    Plane,
    Mesh,
    None,
}

impl Named for SkinShape {
    const ALL: &'static [Self] = &[Self::Sphere, Self::Plane, Self::Mesh, Self::None];
    const KEY: &'static str = "skin.shape";
    fn name(self) -> &'static str {
        match self {
            Self::Sphere => "sphere",
            Self::Plane => "plane",
            Self::Mesh => "mesh",
            Self::None => "none",
        }
    }
}

/// The environment: an equirectangular map, the procedural sky, or a constant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvironmentKind {
    Map,
    Sky,
    Constant,
}

impl Named for EnvironmentKind {
    const ALL: &'static [Self] = &[Self::Map, Self::Sky, Self::Constant];
    const KEY: &'static str = "environment.kind";
    fn name(self) -> &'static str {
        match self {
            Self::Map => "map",
            Self::Sky => "sky",
            Self::Constant => "constant",
        }
    }
}

/// An emissive object's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EmitterShape {
    Quad,
    Mesh,
}

impl Named for EmitterShape {
    const ALL: &'static [Self] = &[Self::Quad, Self::Mesh];
    const KEY: &'static str = "emissive.shape";
    fn name(self) -> &'static str {
        match self {
            Self::Quad => "quad",
            Self::Mesh => "mesh",
        }
    }
}

impl Named for Occlusion {
    const ALL: &'static [Self] = &Occlusion::ALL;
    const KEY: &'static str = "look.occlusion";
    fn name(self) -> &'static str {
        Occlusion::name(self)
    }
}

impl Named for Model {
    const ALL: &'static [Self] = &Model::ALL;
    const KEY: &'static str = "look.model";
    fn name(self) -> &'static str {
        Model::name(self)
    }
}

impl Named for SamplerKind {
    const ALL: &'static [Self] = &SamplerKind::ALL;
    const KEY: &'static str = "render.sampler";
    fn name(self) -> &'static str {
        SamplerKind::name(self)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkinSection {
    #[serde(with = "named")]
    pub shape: SkinShape,
    pub center: [f32; 3],
    pub radius: f32,
    pub rings: u32,
    pub size: f32,
    /// glTF (.glb, or .gltf with its .bin buffers) or USD (.usda, .usdc, .usd,
    /// .usdz) file, for shape = "mesh".
    pub mesh: Option<String>,
    /// The USD Mesh prim to read (e.g. "/World/Body"); every Mesh when absent.
    pub mesh_prim: Option<String>,
    /// Uniform scale, then rotation about +Y, then translation by `center`.
    pub scale: f32,
    pub rotate_y_deg: f32,
}

impl Default for SkinSection {
    fn default() -> Self {
        Self {
            shape: SkinShape::Sphere,
            center: [0.0; 3],
            radius: 1.0,
            rings: 64,
            size: 2.0,
            mesh: None,
            mesh_prim: None,
            scale: 1.0,
            rotate_y_deg: 0.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FurSection {
    /// Strand count; or give `density` (strands per unit skin area) instead.
    pub strands: Option<u32>,
    pub density: Option<f32>,
    pub segments: u32,
    pub length: f32,
    pub length_variation: f32,
    pub root_radius: f32,
    pub tip_radius: f32,
    pub bend_direction: [f32; 3],
    pub bend: f32,
    pub curl_radius: f32,
    pub curl_turns: f32,
    pub jitter_deg: f32,
    pub color_variation: f32,
    pub seed: u64,
    /// Load strands from a Cem Yuksel .hair file instead of growing them.
    pub hair_file: Option<String>,
    /// Load strands from a USD file's BasisCurves (.usda, .usdc, .usd, .usdz).
    pub usd: Option<String>,
    /// The BasisCurves prim to read (e.g. "/Groom/Fur"); every one when absent.
    pub usd_prim: Option<String>,
    /// Largest distance of a tessellated cubic curve from the curve, scene units;
    /// a quarter of each curve's thinnest width when absent.
    pub curve_tolerance: Option<f32>,
}

impl FurSection {
    /// The file strands are read from instead of grown, if any.
    pub fn strand_file(&self) -> Option<&str> {
        self.hair_file.as_deref().or(self.usd.as_deref())
    }

    /// How the ρ that `fit-rho` finds scales with the groom: as (n·w̄)^0.57·L^0.21,
    /// for n strands per unit² (or the count, on one skin), mean width w̄ = root
    /// plus tip radius and length L. n and w̄ enter alike, as in the coat's optical
    /// depth n·w̄·L, but the image-space fit grows slower than that depth. The
    /// exponents are the least-squares fit of the minima (parabolic between grid
    /// points) of `fit-rho --width 160 --rho-max 16 --steps 41` on default.toml
    /// at half and twice the strands, twice the radii, 1.5 times the length, and
    /// twice the strands with 1.5 times the length, and on bunny.toml at twice the
    /// density: ρ 1.23, 2.01, 2.83, 2.80, 2.28, 3.10 and 1.48 → 2.21, which the law
    /// predicts within 6% but at half the strands (10%). None for strands read
    /// from a file, or a groom with no strands, width or length.
    pub fn fitted_rho_scale(&self) -> Option<f64> {
        if self.strand_file().is_some() {
            return None;
        }
        let count = match (self.strands, self.density) {
            (Some(n), _) => n as f64,
            (None, Some(d)) => d as f64,
            (None, None) => return None,
        };
        let width = (self.root_radius + self.tip_radius) as f64;
        let length = self.length as f64;
        if !(count > 0.0 && width > 0.0 && length > 0.0) {
            return None;
        }
        let scale = (count * width).powf(0.57) * length.powf(0.21);
        scale.is_finite().then_some(scale)
    }
}

impl Default for FurSection {
    fn default() -> Self {
        Self {
            strands: None,
            density: None,
            segments: 8,
            length: 0.25,
            length_variation: 0.2,
            root_radius: 0.003,
            tip_radius: 0.0008,
            bend_direction: [0.0, -1.0, 0.0],
            bend: 0.3,
            curl_radius: 0.0,
            curl_turns: 0.0,
            jitter_deg: 4.0,
            color_variation: 0.15,
            seed: 1,
            hair_file: None,
            usd: None,
            usd_prim: None,
            curve_tolerance: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    pub position: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fov_deg: f32,
    pub width: u32,
    pub height: u32,
    /// A USD shot whose `UsdGeomCamera` sets position, target, up, fov_deg and
    /// height (from `width` and the aperture's aspect) when the preset loads.
    pub usd: Option<String>,
    /// The Camera prim to read, where the stage has several.
    pub usd_prim: Option<String>,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            position: [0.0, 0.5, 5.0],
            target: [0.0; 3],
            up: [0.0, 1.0, 0.0],
            fov_deg: 30.0,
            width: 480,
            height: 360,
            usd: None,
            usd_prim: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSection {
    #[serde(with = "named")]
    pub kind: EnvironmentKind,
    pub map: Option<String>,
    /// A USD shot whose `UsdLuxDomeLight` is the environment (in place of
    /// `kind`): its texture, colour · intensity · 2^exposure and turn about +Y,
    /// times `intensity` and turned further by `rotation_deg`.
    pub usd: Option<String>,
    /// The DomeLight prim to read, where the stage has several.
    pub usd_prim: Option<String>,
    pub rotation_deg: f32,
    pub intensity: f32,
    pub color: [f32; 3],
    pub zenith: [f32; 3],
    pub horizon: [f32; 3],
    pub ground: [f32; 3],
    pub sun_direction: [f32; 3],
    pub sun_angle_deg: f32,
    pub sun_intensity: f32,
}

impl Default for EnvironmentSection {
    fn default() -> Self {
        Self {
            kind: EnvironmentKind::Constant,
            map: None,
            usd: None,
            usd_prim: None,
            rotation_deg: 0.0,
            intensity: 1.0,
            color: [1.0; 3],
            zenith: [0.25, 0.45, 0.9],
            horizon: [0.9, 0.9, 0.95],
            ground: [0.25, 0.22, 0.2],
            sun_direction: [0.4, 0.8, 0.45],
            sun_angle_deg: 0.53,
            sun_intensity: 2000.0,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSection {
    /// Direction from the scene toward the light (normalised on load).
    pub direction: [f32; 3],
    pub radiance: [f32; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LookSection {
    pub hair_color: [f32; 3],
    pub specular: f32,
    pub specular_exponent: f32,
    pub skin_color: [f32; 3],
    /// β_d and β_s, degrees.
    pub blur_diffuse_deg: f32,
    pub blur_specular_deg: f32,
    #[serde(with = "named")]
    pub occlusion: Occlusion,
    /// ρ: apparent fur density of the volumetric model (≥ 0).
    pub density_rho: f32,
    /// ρ_f: scale of the density-field occlusion (≥ 0); 1 is the groom's
    /// physical density.
    pub field_rho: f32,
    /// Area-lit cone-shell gathering, or point-lit Kajiya-Kay (the reference).
    #[serde(with = "named")]
    pub model: Model,
}

impl Default for LookSection {
    fn default() -> Self {
        let l = Look::default();
        Self {
            hair_color: l.hair_color.to_array(),
            specular: l.specular,
            specular_exponent: l.specular_exponent,
            skin_color: l.skin_color.to_array(),
            blur_diffuse_deg: l.blur_diffuse_rad.to_degrees(),
            blur_specular_deg: l.blur_specular_rad.to_degrees(),
            occlusion: l.occlusion,
            density_rho: l.density_rho,
            field_rho: l.field_rho,
            model: l.model,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmissiveSection {
    /// A quad (center, normal, width, height) or a mesh (mesh, scale, center).
    #[serde(with = "named")]
    pub shape: EmitterShape,
    pub radiance: [f32; 3],
    #[serde(default)]
    pub center: [f32; 3],
    #[serde(default = "default_up")]
    pub normal: [f32; 3],
    #[serde(default = "one")]
    pub width: f32,
    #[serde(default = "one")]
    pub height: f32,
    #[serde(default)]
    pub mesh: Option<String>,
    #[serde(default = "one")]
    pub scale: f32,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

fn one() -> f32 {
    1.0
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// "rays" (stratified ray-traced samples) or "coverage" (analytic strand coverage).
    pub primary: crate::render::PrimaryMethod,
    /// How coverage composites overlapping fragments: "masks" or "alpha".
    pub overlap: crate::render::coverage::Overlap,
    pub samples_per_pixel: u32,
    pub passes: u32,
    pub diffuse_rays: u32,
    pub specular_rays: u32,
    pub skin_rays: u32,
    #[serde(with = "named")]
    pub sampler: SamplerKind,
    /// The raised triangle's end density a ∈ (0, 1]; the talk's is 8/9.
    pub raise: f32,
    pub ao_samples: u32,
    pub seed: u64,
    pub exposure_stops: f32,
    /// Send half the gather rays toward the environment's bright parts (MIS).
    pub env_sampling: bool,
}

impl Default for RenderSection {
    fn default() -> Self {
        let r = RenderSettings::default();
        Self {
            // A preset that does not choose gets analytic coverage: antialiased
            // without sub-pixel noise, no hair BVH, and to a given gather noise
            // sooner than 4-spp rays (`bench --noise --primary`; `info` says
            // so). The library's own default stays the ray-traced reference.
            primary: crate::render::PrimaryMethod::Coverage,
            overlap: r.overlap,
            samples_per_pixel: r.samples_per_pixel,
            passes: r.passes,
            diffuse_rays: r.diffuse_rays,
            specular_rays: r.specular_rays,
            skin_rays: r.skin_rays,
            sampler: SamplerKind::RaisedTriangle,
            raise: crate::shading::sampling::TALK_RAISE,
            ao_samples: r.ao_samples,
            seed: r.seed,
            exposure_stops: r.exposure_stops,
            env_sampling: r.env_sampling,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PresetFile {
    pub name: String,
    /// The scene's units, in metres per unit: USD files are scaled into them
    /// from their `metersPerUnit`, and USD exports say them. Absent: the skin
    /// file's units (a USD stage's `metersPerUnit`, a glTF's metres), else the
    /// USD groom's, else metres.
    pub meters_per_unit: Option<f64>,
    pub skin: SkinSection,
    pub fur: FurSection,
    pub camera: CameraSection,
    pub environment: EnvironmentSection,
    pub lights: Vec<LightSection>,
    pub emissive: Vec<EmissiveSection>,
    pub look: LookSection,
    /// The reflection cache section is the renderer's own settings, field for field.
    pub cache: CacheSettings,
    pub render: RenderSection,
}
