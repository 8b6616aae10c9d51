//! Presets: one look per TOML file (scene reference, camera, look, render settings).
//! Parsing refuses unknown keys; validation refuses out-of-range and non-finite
//! values, naming the key and its allowed range. Saving is atomic.
//!
//! Paths inside a preset are relative to the preset file's folder. The embedded
//! default preset resolves its assets from copies embedded in the binary.

use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::cache::CacheSettings;
use crate::render::RenderSettings;
use crate::scene::env::{EnvKind, EnvMap, Sky};
use crate::scene::{
    DirectionalLight, Emitter, Environment, Fur, GrowParams, Scene, SceneError, TriMesh,
};
use crate::shading::sampling::Sampler;
use crate::shading::{Look, Model, Occlusion};

mod save;
pub use save::Saved;

pub const DEFAULT_PRESET_TOML: &str = include_str!("../../presets/default.toml");
const DEFAULT_PRESET_NAME: &str = "<embedded default preset>";
/// A skin or emitter mesh file, by its extension: USD or glTF.
fn load_mesh(
    path: &Path,
    prim: Option<&str>,
    world_from_file: glam::Affine3A,
) -> Result<TriMesh, SceneError> {
    if crate::scene::usd::is_usd_path(path) {
        crate::scene::usd::read_mesh(path, prim, world_from_file)
    } else {
        TriMesh::load_gltf(path, world_from_file)
    }
}

/// Assets the embedded default preset can use without files on disk.
const EMBEDDED_ASSETS: &[(&str, &[u8])] = &[("city.exr", include_bytes!("../../assets/city.exr"))];

#[derive(Debug, thiserror::Error)]
pub enum PresetError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: {key} = {value}: {rule}")]
    Invalid {
        file: String,
        key: String,
        value: String,
        rule: String,
    },
    #[error("{file}: {message}")]
    Io { file: String, message: String },
    #[error("{0}")]
    Scene(#[from] SceneError),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkinSection {
    /// "sphere", "plane", "mesh" or "none".
    pub shape: String,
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
            shape: "sphere".into(),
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
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvironmentSection {
    /// "map", "sky" or "constant".
    pub kind: String,
    pub map: Option<String>,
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
            kind: "constant".into(),
            map: None,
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
    /// "none", "skin", "volumetric", "combined" or "true-hair".
    pub occlusion: String,
    /// ρ: apparent fur density of the volumetric model (≥ 0).
    pub density_rho: f32,
    /// "cone-shell" (area-lit gathering) or "kajiya-kay" (point-lit reference).
    pub model: String,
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
            occlusion: l.occlusion.name().into(),
            density_rho: l.density_rho,
            model: l.model.name().into(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmissiveSection {
    /// "quad" (center, normal, width, height) or "mesh" (mesh, scale, center).
    pub shape: String,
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
    /// "uniform", "raised-triangle" or "semicircle".
    pub sampler: String,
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
            primary: r.primary,
            overlap: r.overlap,
            samples_per_pixel: r.samples_per_pixel,
            passes: r.passes,
            diffuse_rays: r.diffuse_rays,
            specular_rays: r.specular_rays,
            skin_rays: r.skin_rays,
            sampler: "raised-triangle".into(),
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

/// A parsed, validated preset and where it came from (for resolving its paths).
#[derive(Clone, Debug, PartialEq)]
pub struct Preset {
    pub file: PresetFile,
    /// Folder that relative paths resolve against; None for the embedded default.
    pub base_dir: Option<PathBuf>,
    /// How errors name this preset.
    pub origin: String,
    /// The text it was parsed from: saving edits it, so comments and key order survive.
    pub source: Option<String>,
}

// Limits that keep a typo from asking for terabytes.
const MAX_STRANDS: u32 = 20_000_000;
const MAX_SEGMENTS: u32 = 256;
const MAX_POINTS: u64 = 200_000_000;
const MAX_SIDE_PX: u32 = 16_384;
const MAX_SAMPLES_TOTAL: u64 = 1 << 27;

impl Preset {
    pub fn embedded_default() -> Result<Self, PresetError> {
        Self::from_toml(DEFAULT_PRESET_TOML, DEFAULT_PRESET_NAME, None)
    }

    pub fn load(path: &Path) -> Result<Self, PresetError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| PresetError::Io {
            file: origin.clone(),
            message: e.to_string(),
        })?;
        let base = path.parent().map(|p| p.to_path_buf()).unwrap_or_default();
        Self::from_toml(&text, &origin, Some(base))
    }

    pub fn from_toml(
        text: &str,
        origin: &str,
        base_dir: Option<PathBuf>,
    ) -> Result<Self, PresetError> {
        let file: PresetFile = toml::from_str(text).map_err(|e| PresetError::Parse {
            file: origin.to_string(),
            message: one_line_toml_error(text, &e),
        })?;
        let preset = Preset {
            file,
            base_dir,
            origin: origin.to_string(),
            source: Some(text.to_string()),
        };
        preset.validate()?;
        Ok(preset)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.file).unwrap_or_default()
    }

    fn invalid(
        &self,
        key: &str,
        value: impl std::fmt::Display,
        rule: impl Into<String>,
    ) -> PresetError {
        PresetError::Invalid {
            file: self.origin.clone(),
            key: key.to_string(),
            value: value.to_string(),
            rule: rule.into(),
        }
    }

    fn check_range(&self, key: &str, v: f32, lo: f32, hi: f32) -> Result<(), PresetError> {
        if !v.is_finite() {
            return Err(self.invalid(key, v, "must be a finite number"));
        }
        if v < lo || v > hi {
            return Err(self.invalid(key, v, format!("must be within {lo}..={hi}")));
        }
        Ok(())
    }

    fn check_vec(&self, key: &str, v: [f32; 3], lo: f32, hi: f32) -> Result<(), PresetError> {
        for (i, c) in v.iter().enumerate() {
            if !c.is_finite() || *c < lo || *c > hi {
                return Err(self.invalid(
                    key,
                    format!("{v:?}"),
                    format!("component {i} must be a finite number within {lo}..={hi}"),
                ));
            }
        }
        Ok(())
    }

    fn check_int(&self, key: &str, v: u64, lo: u64, hi: u64) -> Result<(), PresetError> {
        if v < lo || v > hi {
            return Err(self.invalid(key, v, format!("must be within {lo}..={hi}")));
        }
        Ok(())
    }

    fn check_direction(&self, key: &str, v: [f32; 3]) -> Result<(), PresetError> {
        self.check_vec(key, v, -1e6, 1e6)?;
        if Vec3::from(v).length_squared() < 1e-12 {
            return Err(self.invalid(key, format!("{v:?}"), "must be a non-zero direction"));
        }
        Ok(())
    }

    pub fn validate(&self) -> Result<(), PresetError> {
        let f = &self.file;
        const BIG: f32 = 1e6;
        match f.skin.shape.as_str() {
            "sphere" | "plane" | "none" => {}
            "mesh" => {
                if f.skin.mesh.is_none() {
                    return Err(self.invalid(
                        "skin.mesh",
                        "(missing)",
                        "shape = \"mesh\" needs a mesh file",
                    ));
                }
            }
            other => {
                return Err(self.invalid(
                    "skin.shape",
                    format!("{other:?}"),
                    "must be one of sphere, plane, mesh, none",
                ))
            }
        }
        if let Some(prim) = &f.skin.mesh_prim {
            let usd = f.skin.shape == "mesh"
                && f.skin
                    .mesh
                    .as_deref()
                    .is_some_and(|m| crate::scene::usd::is_usd_path(Path::new(m)));
            if !usd {
                return Err(self.invalid(
                    "skin.mesh_prim",
                    prim,
                    "names a prim of a USD skin.mesh (shape = \"mesh\", mesh = \"….usda\")",
                ));
            }
        }
        self.check_vec("skin.center", f.skin.center, -BIG, BIG)?;
        self.check_range("skin.radius", f.skin.radius, 1e-6, BIG)?;
        self.check_int("skin.rings", f.skin.rings as u64, 3, 4096)?;
        self.check_range("skin.size", f.skin.size, 1e-6, BIG)?;
        self.check_range("skin.scale", f.skin.scale, 1e-9, BIG)?;
        self.check_range("skin.rotate_y_deg", f.skin.rotate_y_deg, -360.0, 360.0)?;

        let fur = &f.fur;
        if fur.hair_file.is_some() && fur.usd.is_some() {
            return Err(self.invalid(
                "fur.usd",
                fur.usd.as_deref().unwrap_or_default(),
                "give fur.hair_file or fur.usd, not both",
            ));
        }
        if fur.usd_prim.is_some() && fur.usd.is_none() {
            return Err(self.invalid(
                "fur.usd_prim",
                fur.usd_prim.as_deref().unwrap_or_default(),
                "names a prim of fur.usd, which is not given",
            ));
        }
        if let Some(t) = fur.curve_tolerance {
            self.check_range("fur.curve_tolerance", t, 1e-9, BIG)?;
        }
        match (fur.strands, fur.density, fur.strand_file()) {
            (Some(_), Some(_), _) => {
                return Err(self.invalid(
                    "fur.density",
                    fur.density.unwrap_or(0.0),
                    "give fur.strands or fur.density, not both",
                ))
            }
            (Some(n), None, _) => self.check_int("fur.strands", n as u64, 0, MAX_STRANDS as u64)?,
            (None, Some(d), _) => self.check_range("fur.density", d, 0.0, 1e9)?,
            (None, None, None) if f.skin.shape != "none" => {
                return Err(self.invalid(
                    "fur.strands",
                    "(missing)",
                    "give fur.strands, fur.density, fur.hair_file or fur.usd",
                ))
            }
            _ => {}
        }
        self.check_int("fur.segments", fur.segments as u64, 1, MAX_SEGMENTS as u64)?;
        if let Some(n) = fur.strands {
            let points = n as u64 * (fur.segments as u64 + 1);
            if points > MAX_POINTS {
                return Err(self.invalid(
                    "fur.strands",
                    n,
                    format!(
                        "with {} segments that is {points} points; at most {MAX_POINTS}",
                        fur.segments
                    ),
                ));
            }
        }
        self.check_range("fur.length", fur.length, 0.0, BIG)?;
        self.check_range("fur.length_variation", fur.length_variation, 0.0, 1.0)?;
        self.check_range("fur.root_radius", fur.root_radius, 0.0, BIG)?;
        self.check_range("fur.tip_radius", fur.tip_radius, 0.0, BIG)?;
        self.check_direction("fur.bend_direction", fur.bend_direction)?;
        self.check_range("fur.bend", fur.bend, 0.0, 1.0)?;
        self.check_range("fur.curl_radius", fur.curl_radius, 0.0, BIG)?;
        self.check_range("fur.curl_turns", fur.curl_turns, 0.0, 1000.0)?;
        self.check_range("fur.jitter_deg", fur.jitter_deg, 0.0, 90.0)?;
        self.check_range("fur.color_variation", fur.color_variation, 0.0, 1.0)?;

        let c = &f.camera;
        self.check_vec("camera.position", c.position, -BIG, BIG)?;
        self.check_vec("camera.target", c.target, -BIG, BIG)?;
        self.check_direction("camera.up", c.up)?;
        if Vec3::from(c.position).distance_squared(Vec3::from(c.target)) < 1e-12 {
            return Err(self.invalid(
                "camera.target",
                format!("{:?}", c.target),
                "must differ from camera.position",
            ));
        }
        self.check_range("camera.fov_deg", c.fov_deg, 0.01, 179.0)?;
        self.check_int("camera.width", c.width as u64, 1, MAX_SIDE_PX as u64)?;
        self.check_int("camera.height", c.height as u64, 1, MAX_SIDE_PX as u64)?;

        let e = &f.environment;
        match e.kind.as_str() {
            "constant" | "sky" => {}
            "map" => {
                if e.map.is_none() {
                    return Err(self.invalid(
                        "environment.map",
                        "(missing)",
                        "kind = \"map\" needs a map file",
                    ));
                }
            }
            other => {
                return Err(self.invalid(
                    "environment.kind",
                    format!("{other:?}"),
                    "must be one of map, sky, constant",
                ))
            }
        }
        self.check_range("environment.rotation_deg", e.rotation_deg, -360.0, 360.0)?;
        self.check_range("environment.intensity", e.intensity, 0.0, BIG)?;
        self.check_vec("environment.color", e.color, 0.0, BIG)?;
        self.check_vec("environment.zenith", e.zenith, 0.0, BIG)?;
        self.check_vec("environment.horizon", e.horizon, 0.0, BIG)?;
        self.check_vec("environment.ground", e.ground, 0.0, BIG)?;
        self.check_direction("environment.sun_direction", e.sun_direction)?;
        self.check_range("environment.sun_angle_deg", e.sun_angle_deg, 0.0, 90.0)?;
        self.check_range("environment.sun_intensity", e.sun_intensity, 0.0, 1e9)?;

        for (i, l) in f.lights.iter().enumerate() {
            self.check_direction(&format!("lights[{i}].direction"), l.direction)?;
            self.check_vec(&format!("lights[{i}].radiance"), l.radiance, 0.0, BIG)?;
        }

        let l = &f.look;
        self.check_vec("look.hair_color", l.hair_color, 0.0, 1.0)?;
        self.check_range("look.specular", l.specular, 0.0, 1.0)?;
        self.check_range("look.specular_exponent", l.specular_exponent, 1.0, 1e5)?;
        self.check_vec("look.skin_color", l.skin_color, 0.0, 1.0)?;
        self.check_range("look.blur_diffuse_deg", l.blur_diffuse_deg, 0.0, 90.0)?;
        self.check_range("look.blur_specular_deg", l.blur_specular_deg, 0.0, 90.0)?;
        self.check_range("look.density_rho", l.density_rho, 0.0, f32::MAX)?;
        if Occlusion::parse(&l.occlusion).is_none() {
            return Err(self.invalid(
                "look.occlusion",
                format!("{:?}", l.occlusion),
                "must be one of none, skin, volumetric, combined, true-hair",
            ));
        }
        if Model::parse(&l.model).is_none() {
            return Err(self.invalid(
                "look.model",
                format!("{:?}", l.model),
                "must be one of cone-shell, kajiya-kay",
            ));
        }
        for (i, e) in f.emissive.iter().enumerate() {
            let key = |k: &str| format!("emissive[{i}].{k}");
            match e.shape.as_str() {
                "quad" => {}
                "mesh" if e.mesh.is_some() => {}
                "mesh" => {
                    return Err(self.invalid(
                        &key("mesh"),
                        "(missing)",
                        "shape = \"mesh\" needs a mesh file",
                    ))
                }
                other => {
                    return Err(self.invalid(
                        &key("shape"),
                        format!("{other:?}"),
                        "must be one of quad, mesh",
                    ))
                }
            }
            self.check_vec(&key("radiance"), e.radiance, 0.0, 1e9)?;
            self.check_vec(&key("center"), e.center, -BIG, BIG)?;
            self.check_direction(&key("normal"), e.normal)?;
            self.check_range(&key("width"), e.width, 1e-9, BIG)?;
            self.check_range(&key("height"), e.height, 1e-9, BIG)?;
            self.check_range(&key("scale"), e.scale, 1e-9, BIG)?;
        }

        let k = &f.cache;
        self.check_range("cache.diffuse_density", k.diffuse_density, 0.0, 1e6)?;
        self.check_range("cache.specular_density", k.specular_density, 0.0, 1e6)?;
        self.check_range("cache.min_pixel_length", k.min_pixel_length, 0.0, 1e6)?;

        let r = &f.render;
        self.check_int("render.passes", r.passes as u64, 1, 1 << 20)?;
        self.check_int("render.diffuse_rays", r.diffuse_rays as u64, 0, 4096)?;
        self.check_int("render.specular_rays", r.specular_rays as u64, 0, 4096)?;
        self.check_int("render.skin_rays", r.skin_rays as u64, 0, 4096)?;
        if !["uniform", "raised-triangle", "semicircle"].contains(&r.sampler.as_str()) {
            return Err(self.invalid(
                "render.sampler",
                format!("{:?}", r.sampler),
                "must be one of uniform, raised-triangle, semicircle",
            ));
        }
        self.check_range("render.raise", r.raise, 1e-3, 1.0)?;
        self.check_int(
            "render.samples_per_pixel",
            r.samples_per_pixel as u64,
            1,
            4096,
        )?;
        self.check_int("render.ao_samples", r.ao_samples as u64, 1, 4096)?;
        self.check_range("render.exposure_stops", r.exposure_stops, -30.0, 30.0)?;
        self.check_sample_budget(c.width, c.height, r.samples_per_pixel)
    }

    /// Refuses a resolution × samples product too large to hold in memory.
    pub fn check_sample_budget(
        &self,
        width: u32,
        height: u32,
        spp: u32,
    ) -> Result<(), PresetError> {
        let total = width as u64 * height as u64 * spp as u64;
        if total > MAX_SAMPLES_TOTAL {
            return Err(self.invalid(
                "render.samples_per_pixel",
                spp,
                format!("{width}x{height} at {spp} samples is {total} samples; at most {MAX_SAMPLES_TOTAL}"),
            ));
        }
        Ok(())
    }

    /// Everything that decides what this preset renders: its saved text and the
    /// bytes of every file it reads (a path that cannot be read stands for itself).
    /// Studies key cached results on it.
    pub fn content_bytes(&self) -> Vec<u8> {
        let mut out = self.to_toml().into_bytes();
        let f = &self.file;
        let mut paths: Vec<&str> = Vec::new();
        if f.environment.kind == "map" {
            paths.extend(f.environment.map.as_deref());
        }
        if f.skin.shape == "mesh" {
            paths.extend(f.skin.mesh.as_deref());
        }
        paths.extend(f.fur.strand_file());
        for e in &f.emissive {
            if e.shape == "mesh" {
                paths.extend(e.mesh.as_deref());
            }
        }
        for rel in paths {
            out.extend_from_slice(rel.as_bytes());
            match self.embedded(rel) {
                Some(bytes) => out.extend_from_slice(bytes),
                None => {
                    if let Ok(bytes) = std::fs::read(self.resolve(rel)) {
                        out.extend_from_slice(&bytes);
                    }
                }
            }
        }
        out
    }

    fn resolve(&self, rel: &str) -> PathBuf {
        match &self.base_dir {
            Some(base) => base.join(rel),
            None => PathBuf::from(rel),
        }
    }

    fn embedded(&self, rel: &str) -> Option<&'static [u8]> {
        if self.base_dir.is_some() || Path::new(rel).is_absolute() {
            return None;
        }
        let name = Path::new(rel).file_name()?.to_str()?;
        EMBEDDED_ASSETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
    }

    pub fn look(&self) -> Look {
        let l = &self.file.look;
        Look {
            hair_color: l.hair_color.into(),
            specular: l.specular,
            specular_exponent: l.specular_exponent,
            skin_color: l.skin_color.into(),
            blur_diffuse_rad: l.blur_diffuse_deg.to_radians(),
            blur_specular_rad: l.blur_specular_deg.to_radians(),
            occlusion: Occlusion::parse(&l.occlusion).unwrap_or_default(),
            density_rho: l.density_rho,
            model: Model::parse(&l.model).unwrap_or_default(),
        }
    }

    pub fn render_settings(&self) -> RenderSettings {
        let r = &self.file.render;
        RenderSettings {
            primary: r.primary,
            overlap: r.overlap,
            samples_per_pixel: r.samples_per_pixel,
            passes: r.passes,
            diffuse_rays: r.diffuse_rays,
            specular_rays: r.specular_rays,
            skin_rays: r.skin_rays,
            sampler: match r.sampler.as_str() {
                "uniform" => Sampler::Uniform,
                "semicircle" => Sampler::Semicircle,
                _ => Sampler::RaisedTriangle { raise: r.raise },
            },
            ao_samples: r.ao_samples,
            seed: r.seed,
            gather_seed: r.seed,
            exposure_stops: r.exposure_stops,
            env_sampling: r.env_sampling,
            cache: self.file.cache,
            ..RenderSettings::default()
        }
    }

    pub fn skin(&self) -> Result<Option<TriMesh>, PresetError> {
        let s = &self.file.skin;
        let center = Vec3::from(s.center);
        Ok(match s.shape.as_str() {
            "sphere" => Some(TriMesh::sphere(center, s.radius, s.rings)),
            "plane" => Some(TriMesh::plane(center, s.size, s.rings)),
            "mesh" => {
                let rel = s.mesh.as_deref().unwrap_or_default();
                let world_from_file = glam::Affine3A::from_scale_rotation_translation(
                    Vec3::splat(s.scale),
                    glam::Quat::from_rotation_y(s.rotate_y_deg.to_radians()),
                    center,
                );
                Some(load_mesh(
                    &self.resolve(rel),
                    s.mesh_prim.as_deref(),
                    world_from_file,
                )?)
            }
            _ => None,
        })
    }

    pub fn fur(&self, skin: Option<&TriMesh>) -> Result<Fur, PresetError> {
        let f = &self.file.fur;
        if let Some(rel) = &f.hair_file {
            return Ok(crate::scene::hair_file::read(&self.resolve(rel))?);
        }
        if let Some(rel) = &f.usd {
            let options = crate::scene::usd::CurveOptions {
                prim: f.usd_prim.clone(),
                tolerance: f.curve_tolerance,
                root_radius: f.root_radius,
                tip_radius: f.tip_radius,
            };
            return Ok(crate::scene::usd::read_fur(
                &self.resolve(rel),
                &options,
                skin,
            )?);
        }
        let Some(skin) = skin else {
            return Ok(Fur::from_polylines(Vec::new()));
        };
        let strands = match (f.strands, f.density) {
            (Some(n), _) => n,
            (None, Some(d)) => {
                let area: f64 = (0..skin.triangle_count())
                    .map(|i| skin.area(i) as f64)
                    .sum();
                let n = (d as f64 * area).round();
                if n > MAX_STRANDS as f64 {
                    return Err(self.invalid(
                        "fur.density",
                        d,
                        format!("on {area:.3} units² of skin that is {n} strands; at most {MAX_STRANDS}"),
                    ));
                }
                n as u32
            }
            (None, None) => 0,
        };
        Ok(Fur::grow(
            skin,
            &GrowParams {
                strands,
                segments: f.segments,
                length: f.length,
                length_variation: f.length_variation,
                root_radius: f.root_radius,
                tip_radius: f.tip_radius,
                bend_direction: Vec3::from(f.bend_direction).normalize(),
                bend: f.bend,
                curl_radius: f.curl_radius,
                curl_turns: f.curl_turns,
                jitter_rad: f.jitter_deg.to_radians(),
                color_variation: f.color_variation,
                seed: f.seed,
            },
        ))
    }

    pub fn environment(&self) -> Result<Environment, PresetError> {
        let e = &self.file.environment;
        let kind = match e.kind.as_str() {
            "map" => {
                let rel = e.map.as_deref().unwrap_or_default();
                let map = match self.embedded(rel) {
                    Some(bytes) => {
                        EnvMap::from_bytes(bytes).map_err(|message| SceneError::Asset {
                            path: rel.to_string(),
                            message,
                        })?
                    }
                    None => EnvMap::load(&self.resolve(rel))?,
                };
                EnvKind::Map(map)
            }
            "sky" => EnvKind::Sky(Sky {
                zenith: e.zenith.into(),
                horizon: e.horizon.into(),
                ground: e.ground.into(),
                sun_direction: Vec3::from(e.sun_direction).normalize(),
                sun_cos_radius: e.sun_angle_deg.to_radians().cos(),
                sun_radiance: Vec3::splat(e.sun_intensity),
            }),
            _ => EnvKind::Constant(e.color.into()),
        };
        Ok(Environment {
            kind,
            intensity: e.intensity,
            rotation_rad: e.rotation_deg.to_radians(),
        })
    }

    pub fn camera(&self) -> crate::scene::Camera {
        let c = &self.file.camera;
        crate::scene::Camera {
            position: c.position.into(),
            target: c.target.into(),
            up: Vec3::from(c.up).normalize(),
            fov_deg: c.fov_deg,
            width: c.width,
            height: c.height,
        }
    }

    /// Loads and grows everything the preset describes.
    pub fn scene(&self) -> Result<Scene, PresetError> {
        let skin = self.skin()?;
        let fur = self.fur(skin.as_ref())?;
        let mut emitters = Vec::new();
        for e in &self.file.emissive {
            let center = Vec3::from(e.center);
            let radiance = Vec3::from(e.radiance);
            emitters.push(match e.shape.as_str() {
                "mesh" => {
                    let rel = e.mesh.as_deref().unwrap_or_default();
                    let world_from_file = glam::Affine3A::from_scale_rotation_translation(
                        Vec3::splat(e.scale),
                        glam::Quat::IDENTITY,
                        center,
                    );
                    Emitter {
                        mesh: load_mesh(&self.resolve(rel), None, world_from_file)?,
                        radiance,
                    }
                }
                _ => Emitter::quad(center, Vec3::from(e.normal), e.width, e.height, radiance),
            });
        }
        Ok(Scene {
            fur,
            skin,
            emitters,
            environment: self.environment()?,
            lights: self
                .file
                .lights
                .iter()
                .map(|l| DirectionalLight {
                    direction: Vec3::from(l.direction).normalize(),
                    radiance: l.radiance.into(),
                })
                .collect(),
            camera: self.camera(),
        })
    }
}

/// toml's errors span several lines with a source excerpt; keep one line with the
/// position and the message.
fn one_line_toml_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let col = before
                .rfind('\n')
                .map_or(before.len(), |i| before.len() - i - 1)
                + 1;
            format!("line {line}, column {col}: {msg}")
        }
        None => msg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Preset, PresetError> {
        Preset::from_toml(text, "test.toml", Some(PathBuf::from(".")))
    }

    #[test]
    fn embedded_default_parses_and_validates() {
        let p = Preset::embedded_default().unwrap();
        assert!(p.file.fur.strands.unwrap() > 0);
    }

    #[test]
    fn unknown_key_is_refused_with_its_name_and_line() {
        let e = parse("[fur]\nstrands = 10\nlenght = 0.3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("lenght") && e.contains("line 3") && e.starts_with("test.toml"),
            "{e}"
        );
        assert!(!e.contains('\n'), "one line: {e}");
        let e = parse("[furr]\n").unwrap_err().to_string();
        assert!(e.contains("furr"), "{e}");
    }

    #[test]
    fn out_of_range_values_name_key_value_and_range() {
        let e = parse("[fur]\nstrands = 10\n[look]\nspecular = -3\n")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "test.toml: look.specular = -3: must be within 0..=1");
        let e = parse("[fur]\nstrands = 10\n[camera]\nwidth = 0\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("camera.width = 0: must be within 1..=16384"),
            "{e}"
        );
        let e = parse("[fur]\nstrands = 10\n[skin]\nshape = \"cube\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("skin.shape") && e.contains("sphere, plane, mesh, none"),
            "{e}"
        );
    }

    #[test]
    fn non_finite_values_are_refused() {
        for (key, text) in [
            ("fur.length", "[fur]\nstrands = 10\nlength = nan\n"),
            (
                "camera.fov_deg",
                "[fur]\nstrands = 10\n[camera]\nfov_deg = inf\n",
            ),
            (
                "camera.position",
                "[fur]\nstrands = 10\n[camera]\nposition = [0, nan, 1]\n",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(key) && e.contains("finite"), "{e}");
        }
    }

    #[test]
    fn look_and_render_keys_of_gathering_are_validated() {
        for (key, text) in [
            (
                "look.occlusion",
                "[fur]\nstrands = 10\n[look]\nocclusion = \"fog\"\n",
            ),
            (
                "look.model",
                "[fur]\nstrands = 10\n[look]\nmodel = \"phong\"\n",
            ),
            (
                "look.blur_specular_deg",
                "[fur]\nstrands = 10\n[look]\nblur_specular_deg = 91\n",
            ),
            (
                "look.blur_diffuse_deg",
                "[fur]\nstrands = 10\n[look]\nblur_diffuse_deg = -1\n",
            ),
            (
                "render.sampler",
                "[fur]\nstrands = 10\n[render]\nsampler = \"sobol\"\n",
            ),
            ("render.raise", "[fur]\nstrands = 10\n[render]\nraise = 0\n"),
            (
                "render.passes",
                "[fur]\nstrands = 10\n[render]\npasses = 0\n",
            ),
            (
                "emissive[0].shape",
                "[fur]\nstrands = 10\n[[emissive]]\nshape = \"disc\"\nradiance = [1, 1, 1]\n",
            ),
            (
                "emissive[0].radiance",
                "[fur]\nstrands = 10\n[[emissive]]\nshape = \"quad\"\nradiance = [1, nan, 1]\n",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(key), "{key}: {e}");
        }
    }

    #[test]
    fn absurd_sizes_are_refused() {
        let e = parse("[fur]\nstrands = 4000000000\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("fur.strands"), "{e}");
        let e = parse("[fur]\nstrands = 10\n[camera]\nwidth = 16000\nheight = 16000\n[render]\nsamples_per_pixel = 64\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("render.samples_per_pixel"), "{e}");
        let e = parse("[fur]\nstrands = 10000000\nsegments = 200\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("points"), "{e}");
    }

    #[test]
    fn save_and_load_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.toml");
        let mut p = Preset::embedded_default().unwrap();
        p.file.look.specular = 0.33;
        let saved = p.save_as(&path).unwrap();
        let back = Preset::load(&path).unwrap();
        assert_eq!(back.file, saved.preset.file);
        assert_eq!(back.file.look.specular, 0.33);
    }

    #[test]
    fn missing_asset_names_the_file() {
        let p =
            parse("[skin]\nshape = \"mesh\"\nmesh = \"nope.glb\"\n[fur]\nstrands = 1\n").unwrap();
        let e = p.scene().unwrap_err().to_string();
        assert!(e.contains("nope.glb"), "{e}");
    }
}
