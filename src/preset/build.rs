//! Scene building: the validated preset's look, render settings, skin, fur,
//! environment, camera and emitters, with every relative path resolved against
//! the preset's folder (or the embedded assets, for the embedded default).

use std::path::Path;

use glam::Vec3;

use super::{EmitterShape, EnvironmentKind, Preset, PresetError, SkinShape, MAX_STRANDS};
use crate::render::RenderSettings;
use crate::scene::env::{EnvKind, EnvMap, Sky};
use crate::scene::{
    DirectionalLight, Emitter, Environment, Fur, GrowParams, Scene, SceneError, TriMesh,
};
use crate::shading::Look;

/// A skin or emitter mesh file, by its extension: USD or glTF.
fn load_mesh(
    path: &Path,
    prim: Option<&str>,
    world_from_file: glam::Affine3A,
    meters_per_unit: f64,
) -> Result<TriMesh, SceneError> {
    if crate::scene::usd::is_usd_path(path) {
        crate::scene::usd::read_mesh(path, prim, world_from_file, Some(meters_per_unit))
    } else {
        TriMesh::load_gltf(path, world_from_file)
    }
}

impl Preset {
    /// The scene's units in metres (`meters_per_unit`, documented in the
    /// schema): the key, else the skin file's, else the USD groom's, else 1.
    pub fn meters_per_unit(&self) -> Result<f64, PresetError> {
        use crate::scene::usd::{is_usd_path, meters_per_unit};
        if let Some(m) = self.file.meters_per_unit {
            return Ok(m);
        }
        let skin = &self.file.skin;
        if let (SkinShape::Mesh, Some(rel)) = (skin.shape, &skin.mesh) {
            let path = self.resolve(rel);
            if !is_usd_path(&path) {
                // glTF's unit is the metre.
                return Ok(1.0);
            }
            if let Some(m) = meters_per_unit(&path)? {
                return Ok(m);
            }
        }
        if let Some(rel) = &self.file.fur.usd {
            if let Some(m) = meters_per_unit(&self.resolve(rel))? {
                return Ok(m);
            }
        }
        Ok(1.0)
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
            occlusion: l.occlusion,
            density_rho: l.density_rho,
            field_rho: l.field_rho,
            model: l.model,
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
            sampler: r.sampler.with_raise(r.raise),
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
        Ok(match s.shape {
            SkinShape::Sphere => Some(TriMesh::sphere(center, s.radius, s.rings)),
            SkinShape::Plane => Some(TriMesh::plane(center, s.size, s.rings)),
            SkinShape::Mesh => {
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
                    self.meters_per_unit()?,
                )?)
            }
            SkinShape::None => None,
        })
    }

    pub fn fur(&self, skin: Option<&TriMesh>) -> Result<Fur, PresetError> {
        self.fur_every(skin, 1)
    }

    /// Whether the fur is grown from the groom's parameters (not read from a file).
    pub fn grows_fur(&self) -> bool {
        self.file.fur.strand_file().is_none()
    }

    /// `fur(skin)?.simplified(stride)` (`Fur::simplified`); a grown groom grows
    /// only the strands it keeps (`Fur::grow_every`).
    pub fn fur_every(&self, skin: Option<&TriMesh>, stride: usize) -> Result<Fur, PresetError> {
        let f = &self.file.fur;
        if !self.grows_fur() && stride > 1 {
            return Ok(self.fur(skin)?.simplified(stride));
        }
        if let Some(rel) = &f.hair_file {
            return Ok(crate::scene::hair_file::read(&self.resolve(rel))?);
        }
        if let Some(rel) = &f.usd {
            let options = crate::scene::usd::CurveOptions {
                prim: f.usd_prim.clone(),
                tolerance: f.curve_tolerance,
                root_radius: f.root_radius,
                tip_radius: f.tip_radius,
                meters_per_unit: Some(self.meters_per_unit()?),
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
        Ok(Fur::grow_every(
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
            stride,
        ))
    }

    pub fn environment(&self) -> Result<Environment, PresetError> {
        let e = &self.file.environment;
        if let Some(rel) = &e.usd {
            let dome = crate::scene::usd::read_dome(&self.resolve(rel), e.usd_prim.as_deref())?;
            let kind = match &dome.texture {
                Some(path) => {
                    let mut map = match &dome.texture_bytes {
                        Some(bytes) => {
                            EnvMap::from_bytes(bytes).map_err(|message| SceneError::Asset {
                                path: path.display().to_string(),
                                message,
                            })?
                        }
                        None => EnvMap::load(path)?,
                    };
                    if dome.color != Vec3::ONE {
                        map.texels.iter_mut().for_each(|t| *t *= dome.color);
                    }
                    EnvKind::Map(map)
                }
                None => EnvKind::Constant(dome.color),
            };
            return Ok(Environment {
                kind,
                intensity: e.intensity * dome.intensity,
                rotation_rad: (e.rotation_deg + dome.rotation_deg).to_radians(),
            });
        }
        let kind = match e.kind {
            EnvironmentKind::Map => {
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
            EnvironmentKind::Sky => EnvKind::Sky(Sky {
                zenith: e.zenith.into(),
                horizon: e.horizon.into(),
                ground: e.ground.into(),
                sun_direction: Vec3::from(e.sun_direction).normalize(),
                sun_cos_radius: e.sun_angle_deg.to_radians().cos(),
                sun_radiance: Vec3::splat(e.sun_intensity),
            }),
            EnvironmentKind::Constant => EnvKind::Constant(e.color.into()),
        };
        Ok(Environment {
            kind,
            intensity: e.intensity,
            rotation_rad: e.rotation_deg.to_radians(),
        })
    }

    /// With `camera.usd`, sets the camera section from the shot's camera
    /// (`crate::scene::usd::read_camera`): done once, as the preset loads.
    pub(super) fn apply_shot_camera(&mut self) -> Result<(), PresetError> {
        let Some(rel) = self.file.camera.usd.clone() else {
            return Ok(());
        };
        let units = self.meters_per_unit()?;
        let c = crate::scene::usd::read_camera(
            &self.resolve(&rel),
            self.file.camera.usd_prim.as_deref(),
            Some(units),
        )?;
        let section = &mut self.file.camera;
        section.position = c.position.into();
        section.target = c.target.into();
        section.up = c.up.into();
        section.fov_deg = c.fov_deg;
        section.height = ((section.width as f32 / c.aspect).round() as u32).max(1);
        self.validate()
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
            emitters.push(match e.shape {
                EmitterShape::Mesh => {
                    let rel = e.mesh.as_deref().unwrap_or_default();
                    let world_from_file = glam::Affine3A::from_scale_rotation_translation(
                        Vec3::splat(e.scale),
                        glam::Quat::IDENTITY,
                        center,
                    );
                    Emitter {
                        mesh: load_mesh(
                            &self.resolve(rel),
                            None,
                            world_from_file,
                            self.meters_per_unit()?,
                        )?,
                        radiance,
                    }
                }
                EmitterShape::Quad => {
                    Emitter::quad(center, Vec3::from(e.normal), e.width, e.height, radiance)
                }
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
