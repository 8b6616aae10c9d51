//! A shot's camera and dome light from USD: a `UsdGeomCamera` as furgather's
//! pinhole camera, a `UsdLuxDomeLight` as its environment.
//!
//! - Camera: its local-to-world transform (as for every prim here: Z-up stages
//!   turned Y-up, units scaled into the scene's) gives the position, the view
//!   direction (camera space looks down −Z, +Y up) and the up vector; the
//!   vertical field of view is 2·atan(verticalAperture / (2·focalLength))
//!   (both in the same units, so only their ratio counts); the image aspect is
//!   horizontalAperture / verticalAperture. The target is `focusDistance`
//!   along the view, else the point of the view line nearest the origin (the
//!   viewer orbits about it). Orthographic cameras are refused.
//! - Dome light: radiance = colour · intensity · 2^exposure times the
//!   texture (`inputs:texture:file`, lat-long, resolved against the layer that
//!   authored it), a constant without one. The texture follows OpenEXR's
//!   lat-long convention with +Y the pole, which is furgather's own, so an
//!   untransformed dome is the map at rotation 0; the dome's transform may turn
//!   it about the vertical (a tilted dome is refused: environments here turn
//!   only about +Y).

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec3};
use openusd::sdf;

use super::{attr_value, guarded, open_stage, prims_of_type, world_from_prim};
use crate::scene::SceneError;

/// What a `UsdGeomCamera` says, in furgather's terms.
#[derive(Clone, Debug, PartialEq)]
pub struct ShotCamera {
    pub position: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_deg: f32,
    /// Width over height.
    pub aspect: f32,
}

/// What a `UsdLuxDomeLight` says.
#[derive(Clone, Debug, PartialEq)]
pub struct Dome {
    /// The lat-long texture, resolved to a file path (None: a constant dome).
    pub texture: Option<PathBuf>,
    /// The texture's bytes, where it lies inside the .usdz package the dome
    /// came from (then `texture` names it as `package.usdz[entry]`).
    pub texture_bytes: Option<Vec<u8>>,
    /// intensity · 2^exposure.
    pub intensity: f32,
    pub color: Vec3,
    /// The turn about +Y of the texture (furgather's `environment.rotation_deg`).
    pub rotation_deg: f32,
}

fn number(prim: &openusd::usd::Prim, name: &str, default: f64) -> Result<f64, String> {
    let v = match attr_value(prim, name)? {
        None => return Ok(default),
        Some(v) => v,
    };
    let x = match v {
        sdf::Value::Float(x) => x as f64,
        sdf::Value::Double(x) => x,
        sdf::Value::Half(x) => f64::from(f32::from(x)),
        other => {
            return Err(format!(
                "{}.{name} is a {}, not a number",
                prim.path().as_str(),
                super::value_kind(&other)
            ))
        }
    };
    if !x.is_finite() {
        return Err(format!("{}.{name} is {x}", prim.path().as_str()));
    }
    Ok(x)
}

/// The one prim of `type_name` (or the one named), with a message otherwise.
fn only_prim(
    stage: &openusd::usd::Stage,
    type_name: &str,
    prim: Option<&str>,
) -> Result<openusd::usd::Prim, String> {
    let mut prims = prims_of_type(stage, type_name, prim)?;
    match prims.len() {
        0 => Err(format!("has no {type_name} prim")),
        1 => Ok(prims.remove(0)),
        n => Err(format!(
            "has {n} {type_name} prims ({}, …): name one with the preset's usd_prim",
            prims[0].path().as_str()
        )),
    }
}

/// Reads a shot camera (module doc), in units of `scene_meters_per_unit`.
pub fn read_camera(
    path: &Path,
    prim: Option<&str>,
    scene_meters_per_unit: Option<f64>,
) -> Result<ShotCamera, SceneError> {
    guarded(path, || {
        let stage = open_stage(path)?;
        let cam = only_prim(&stage, "Camera", prim)?;
        let at = cam.path().as_str().to_owned();
        if let Some(p) = super::token_of(attr_value(&cam, "projection")?.as_ref()) {
            if p != "perspective" {
                return Err(format!(
                    "{at} has a {p} projection; only perspective cameras are read"
                ));
            }
        }
        let focal = number(&cam, "focalLength", 50.0)?;
        let h_ap = number(&cam, "horizontalAperture", 20.955)?;
        let v_ap = number(&cam, "verticalAperture", 15.2908)?;
        if focal <= 0.0 || h_ap <= 0.0 || v_ap <= 0.0 {
            return Err(format!(
                "{at}: focalLength {focal}, horizontalAperture {h_ap} and verticalAperture {v_ap} must be positive"
            ));
        }
        let world = world_from_prim(&stage, &cam, scene_meters_per_unit)?;
        let position = world.transform_point3(DVec3::ZERO);
        let forward = world.transform_vector3(DVec3::NEG_Z).normalize_or_zero();
        let up = world.transform_vector3(DVec3::Y).normalize_or_zero();
        if forward == DVec3::ZERO || up == DVec3::ZERO || forward.cross(up).length() < 1e-6 {
            return Err(format!("{at} has a degenerate transform"));
        }
        let focus = number(&cam, "focusDistance", 0.0)?;
        let scale = super::width_scale(&world);
        let along = if focus > 0.0 {
            focus * scale
        } else {
            (-position)
                .dot(forward)
                .max(1e-3 * position.length().max(1.0))
        };
        Ok(ShotCamera {
            position: position.as_vec3(),
            target: (position + forward * along).as_vec3(),
            up: up.as_vec3(),
            fov_deg: (2.0 * (v_ap / (2.0 * focal)).atan()).to_degrees() as f32,
            aspect: (h_ap / v_ap) as f32,
        })
    })
}

/// Reads a dome light (module doc).
pub fn read_dome(path: &Path, prim: Option<&str>) -> Result<Dome, SceneError> {
    guarded(path, || {
        let stage = open_stage(path)?;
        let dome = only_prim(&stage, "DomeLight", prim)?;
        let at = dome.path().as_str().to_owned();
        let intensity = number(&dome, "inputs:intensity", 1.0)?;
        let exposure = number(&dome, "inputs:exposure", 0.0)?;
        let color = match attr_value(&dome, "inputs:color")? {
            None => Vec3::ONE,
            Some(sdf::Value::Vec3f(c)) => Vec3::new(c.x, c.y, c.z),
            Some(sdf::Value::Vec3d(c)) => DVec3::new(c.x, c.y, c.z).as_vec3(),
            Some(other) => {
                return Err(format!(
                    "{at}.inputs:color is a {}, not a colour",
                    super::value_kind(&other)
                ))
            }
        };
        if !color.is_finite() || color.min_element() < 0.0 {
            return Err(format!("{at}.inputs:color {color} must be finite and >= 0"));
        }
        let radiance = intensity * exposure.exp2();
        if !(0.0..=1e9).contains(&radiance) {
            return Err(format!(
                "{at}: intensity {intensity} at exposure {exposure} is {radiance}, outside 0..=1e9"
            ));
        }
        if let Some(f) = super::token_of(attr_value(&dome, "inputs:texture:format")?.as_ref()) {
            if f != "latlong" && f != "automatic" {
                return Err(format!(
                    "{at} has a {f} texture; only lat-long maps are read"
                ));
            }
        }
        let packaged = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("usdz"));
        let mut texture_bytes = None;
        let texture = match attr_value(&dome, "inputs:texture:file")? {
            None => None,
            Some(sdf::Value::AssetPath(a)) if a.as_str().is_empty() => None,
            Some(sdf::Value::AssetPath(a)) if packaged => {
                // A package's assets are named relative to its root.
                let entry = a.as_str().trim_start_matches("./").to_owned();
                texture_bytes = Some(package_entry(path, &entry)?);
                Some(PathBuf::from(format!("{}[{entry}]", path.display())))
            }
            Some(sdf::Value::AssetPath(a)) => Some(match a.resolved_path() {
                Some(r) if !r.is_empty() => PathBuf::from(r),
                _ => path.parent().unwrap_or(Path::new(".")).join(a.as_str()),
            }),
            Some(other) => {
                return Err(format!(
                    "{at}.inputs:texture:file is a {}, not an asset path",
                    super::value_kind(&other)
                ))
            }
        };
        // Units do not matter for a direction.
        let world = world_from_prim(&stage, &dome, None)?;
        let pole = world.transform_vector3(DVec3::Y).normalize_or_zero();
        if pole.dot(DVec3::Y) < 1.0 - 1e-6 {
            return Err(format!(
                "{at} is tilted (its pole points along {pole:.3}): environments here turn only about +Y"
            ));
        }
        let front = world.transform_vector3(DVec3::Z);
        Ok(Dome {
            texture,
            texture_bytes,
            intensity: radiance as f32,
            color,
            rotation_deg: front.x.atan2(front.z).to_degrees() as f32,
        })
    })
}

/// The bytes of `entry` inside the .usdz package at `package`.
fn package_entry(package: &Path, entry: &str) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let file = std::fs::File::open(package).map_err(|e| e.to_string())?;
    let limit = file.metadata().map_err(|e| e.to_string())?.len();
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| format!("not a readable USD package: {e}"))?;
    let f = zip
        .by_name(entry)
        .map_err(|_| format!("its dome light names {entry}, which the package does not hold"))?;
    let mut bytes = Vec::new();
    f.take(limit)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("{entry} inside it: {e}"))?;
    Ok(bytes)
}
