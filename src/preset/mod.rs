//! Presets: one look per TOML file (scene reference, camera, look, render settings).
//! Parsing (`schema`) refuses unknown keys and unknown names of enumerated fields;
//! validation (`validate`) refuses out-of-range and non-finite values, naming the
//! key and its allowed range; `build` turns a valid preset into a scene; saving
//! (`save`) is atomic.
//!
//! Paths inside a preset are relative to the preset file's folder. The embedded
//! default preset resolves its assets from copies embedded in the binary.

use std::path::{Path, PathBuf};

use crate::scene::SceneError;

mod build;
mod defaults;
mod save;
mod schema;
mod validate;
pub use defaults::DefaultInUse;
pub use save::Saved;
pub use schema::*;

pub const DEFAULT_PRESET_TOML: &str = include_str!("../../presets/default.toml");
const DEFAULT_PRESET_NAME: &str = "<embedded default preset>";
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
pub(super) const MAX_STRANDS: u32 = 20_000_000;
pub(super) const MAX_SEGMENTS: u32 = 256;
pub(super) const MAX_POINTS: u64 = 200_000_000;
pub(super) const MAX_SIDE_PX: u32 = 16_384;
pub(super) const MAX_SAMPLES_TOTAL: u64 = 1 << 27;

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
        let mut preset = Preset {
            file,
            base_dir,
            origin: origin.to_string(),
            source: Some(text.to_string()),
        };
        preset.validate()?;
        preset.apply_shot_camera()?;
        Ok(preset)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.file).unwrap_or_default()
    }

    /// Everything that decides what this preset renders: its saved text and the
    /// bytes of every file it reads (a path that cannot be read stands for itself).
    /// Studies key cached results on it.
    pub fn content_bytes(&self) -> Vec<u8> {
        let mut out = self.to_toml().into_bytes();
        let f = &self.file;
        let mut paths: Vec<&str> = Vec::new();
        if f.environment.kind == EnvironmentKind::Map {
            paths.extend(f.environment.map.as_deref());
        }
        if f.skin.shape == SkinShape::Mesh {
            paths.extend(f.skin.mesh.as_deref());
        }
        paths.extend(f.fur.strand_file());
        for e in &f.emissive {
            if e.shape == EmitterShape::Mesh {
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

    pub(super) fn resolve(&self, rel: &str) -> PathBuf {
        match &self.base_dir {
            Some(base) => base.join(rel),
            None => PathBuf::from(rel),
        }
    }

    pub(super) fn embedded(&self, rel: &str) -> Option<&'static [u8]> {
        if self.base_dir.is_some() || Path::new(rel).is_absolute() {
            return None;
        }
        let name = Path::new(rel).file_name()?.to_str()?;
        EMBEDDED_ASSETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
    }
}

/// toml's errors span several lines with a source excerpt; keep one line with the
/// position and the message.
fn one_line_toml_error(text: &str, e: &toml::de::Error) -> String {
    let mut msg = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            // A named field of an [[emissive]] table is refused as `emissive.shape`:
            // name the table as validation does, `emissive[i].shape`.
            if let Some(rest) = msg.strip_prefix("emissive.") {
                let i = before.matches("[[emissive]]").count().saturating_sub(1);
                msg = format!("emissive[{i}].{rest}");
            }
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

    /// Every enumerated field takes exactly the names of its list, saves them back
    /// as they were, and refuses any other with the key, the value and the list.
    #[test]
    fn enumerated_fields_take_exactly_their_listed_names() {
        fn check<T: Named + std::fmt::Debug>(table: &str, get: impl Fn(&PresetFile) -> T) {
            let key = T::KEY.rsplit('.').next().unwrap();
            for &v in T::ALL {
                let text = format!("{table}\n{key} = \"{}\"\n", v.name());
                let file: PresetFile = toml::from_str(&text).unwrap();
                assert_eq!(get(&file), v);
                let saved = toml::to_string(&file).unwrap();
                assert!(
                    saved.contains(&format!("{key} = \"{}\"", v.name())),
                    "{saved}"
                );
            }
            let text = format!("[fur]\nstrands = 10\n{table}\n{key} = \"nonsense\"\n");
            let e = parse(&text).unwrap_err().to_string();
            let key = match T::KEY {
                "emissive.shape" => "emissive[0].shape",
                k => k,
            };
            let want = format!("{key} = \"nonsense\": must be one of {}", T::names());
            assert!(e.ends_with(&want), "{e}");
        }
        check::<SkinShape>("[skin]", |f| f.skin.shape);
        check::<EnvironmentKind>("[environment]", |f| f.environment.kind);
        check::<crate::shading::Occlusion>("[look]", |f| f.look.occlusion);
        check::<crate::shading::Model>("[look]", |f| f.look.model);
        check::<SamplerKind>("[render]", |f| f.render.sampler);
        check::<EmitterShape>("[[emissive]]\nradiance = [1, 1, 1]", |f| {
            f.emissive[0].shape
        });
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
