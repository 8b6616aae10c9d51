//! Grooms and skins from USD: `UsdGeomBasisCurves` in as fur, `UsdGeomMesh` in as
//! skin, and fur out as BasisCurves, in text (`.usda`), binary (`.usdc`, `.usd`)
//! or packaged (`.usdz`) layers, through the pure-Rust `openusd` reader.
//!
//! What is read, and how:
//! - the composed stage (references, payloads, variants resolved by openusd) at
//!   its earliest time sample, or the default value where none is sampled;
//! - every prim of the type asked for under the default traversal (active,
//!   defined, loaded), instanceable prims' contents included (instance
//!   proxies, as a renderer draws them), or only the prim path a preset names;
//! - each prim's local-to-world transform (its `xformOp`s and its ancestors',
//!   honouring `!resetXformStack!`), then a Z-up stage is turned Y-up as
//!   furgather's scenes are (−90° about X), then scaled from the stage's
//!   `metersPerUnit` into the scene's units where both are known (a stage that
//!   does not author it is read in the scene's units, not at USD's 0.01
//!   fallback: hand-written layers rarely say, and their numbers are meant as
//!   they stand).
//!
//! Every failure is one line naming the file and what is wrong. The reader is a
//! young dependency: a panic inside it on a malformed file is caught and
//! reported as such rather than reaching the user.

mod basis;
mod crate_check;
mod crate_fix;
mod curves;
mod mesh;
mod shot;
mod write;

#[cfg(test)]
mod tests;

use std::path::Path;

use glam::{DMat4, DVec3, Vec3};
use openusd::schemas::geom::{Imageable, Xformable};
use openusd::usd::{Prim, SchemaBase, SchemaKind, Stage};
use openusd::{sdf, usd};

use super::SceneError;

pub use basis::MAX_PIECES_PER_SPAN;
pub use curves::{read_fur, CurveOptions};
pub use mesh::read_mesh;
pub use shot::{read_camera, read_dome, Dome, ShotCamera};
pub use write::{encode_fur, encode_shot, write_fur, write_shot, DomeOut, ShotOut, UsdFormat};

/// Whether a path names a USD layer by its extension (case-insensitive).
pub fn is_usd_path(path: &Path) -> bool {
    UsdFormat::from_path(path).is_some()
}

fn asset_error(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Asset {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// An openusd error chain on one line.
fn one_line(e: &anyhow::Error) -> String {
    format!("{e:#}").replace(['\n', '\r'], " ")
}

/// Runs a read against the reader, turning its errors and panics into one line.
fn guarded<T>(path: &Path, read: impl FnOnce() -> Result<T, String>) -> Result<T, SceneError> {
    match crate::io::catch_reader_panic(read) {
        Some(result) => result.map_err(|m| asset_error(path, m)),
        None => Err(asset_error(
            path,
            "the USD reader failed on this file (it is malformed or uses a feature the reader does not handle)",
        )),
    }
}

fn open_stage(path: &Path) -> Result<Stage, String> {
    if !path.is_file() {
        return Err(if path.exists() {
            "is not a file".into()
        } else {
            "No such file or directory".into()
        });
    }
    let shown = path
        .to_str()
        .ok_or("its path is not valid UTF-8, which the USD reader needs")?;
    check_layer_sizes(path)?;
    let stage =
        Stage::open(shown).map_err(|e| format!("not a readable USD layer: {}", one_line(&e)))?;
    Ok(stage)
}

/// The prims of `type_name` to read: the one at `prim` (which must have that
/// type), or every such prim in traversal order.
fn prims_of_type(stage: &Stage, type_name: &str, prim: Option<&str>) -> Result<Vec<Prim>, String> {
    if let Some(at) = prim {
        let path =
            sdf::path(at).map_err(|e| format!("'{at}' is not a prim path: {}", one_line(&e)))?;
        let p = stage.prim(path);
        if !p.is_valid().unwrap_or(false) {
            return Err(format!("has no prim at {at}"));
        }
        let t = p.type_name().map_err(|e| one_line(&e))?;
        let t = t.as_ref().map(|t| t.as_str()).unwrap_or("(untyped)");
        if t != type_name {
            return Err(format!("the prim at {at} is a {t}, not a {type_name}"));
        }
        return Ok(vec![p]);
    }
    let mut paths = Vec::new();
    stage
        .traverse(usd::PrimPredicate::DEFAULT_PROXIES, |p| {
            paths.push(p.clone())
        })
        .map_err(|e| one_line(&e))?;
    let mut out = Vec::new();
    for path in paths {
        let p = stage.prim(path);
        let t = p.type_name().map_err(|e| one_line(&e))?;
        if t.as_ref().is_some_and(|t| t.as_str() == type_name) {
            out.push(p);
        }
    }
    Ok(out)
}

/// Any prim read as `Xformable`: one without `xformOpOrder` is the identity,
/// which is what USD composes for Scopes and untyped prims too.
struct AnyXformable(Prim);

impl SchemaBase for AnyXformable {
    const KIND: SchemaKind = SchemaKind::AbstractTyped;
    fn prim(&self) -> &Prim {
        &self.0
    }
}
impl Imageable for AnyXformable {}
impl Xformable for AnyXformable {}

/// A crate layer, or each crate layer of a package, within the sizes its
/// bytes can hold (`crate_check`), before the reader reserves what they claim.
fn check_layer_sizes(path: &Path) -> Result<(), String> {
    use std::io::Read;
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    if bytes.starts_with(b"PXR-USDC") {
        return crate_check::check(&bytes);
    }
    if !bytes.starts_with(b"PK") {
        return crate_check::check_text(&bytes);
    }
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes.as_slice()))
        .map_err(|e| format!("not a readable USD package: {e}"))?;
    for i in 0..zip.len() {
        let entry = zip
            .by_index(i)
            .map_err(|e| format!("not a readable USD package: {e}"))?;
        let name = entry.name().to_owned();
        if !(name.ends_with(".usdc") || name.ends_with(".usda") || name.ends_with(".usd")) {
            continue;
        }
        let mut layer = Vec::new();
        entry
            .take(bytes.len() as u64)
            .read_to_end(&mut layer)
            .map_err(|e| format!("not a readable USD package: {e}"))?;
        let checked = if layer.starts_with(b"PXR-USDC") {
            crate_check::check(&layer)
        } else {
            crate_check::check_text(&layer)
        };
        checked.map_err(|m| format!("{name} inside it {m}"))?;
    }
    Ok(())
}

/// The stage's authored `metersPerUnit`, if it is a positive finite number.
fn stage_meters_per_unit(stage: &Stage) -> Option<f64> {
    stage
        .stage_metadata("metersPerUnit")
        .ok()
        .flatten()
        .and_then(|v| v.try_as_double())
        .filter(|m| m.is_finite() && *m > 0.0)
}

/// The `metersPerUnit` a USD file authors (None where it does not say).
///
/// A preset asks for its files' units each time it builds a part of the scene
/// (skin, fur, emitters, camera), often of one shot file: the answer is kept
/// per file, its size and modification time, so the stage is composed for it
/// once, not once a part.
pub fn meters_per_unit(path: &Path) -> Result<Option<f64>, SceneError> {
    use std::collections::HashMap;
    use std::sync::Mutex;
    type Stamp = (std::path::PathBuf, u64, Option<std::time::SystemTime>);
    static KNOWN: Mutex<Option<HashMap<Stamp, Option<f64>>>> = Mutex::new(None);
    let stamp = std::fs::metadata(path)
        .ok()
        .map(|m| (path.to_path_buf(), m.len(), m.modified().ok()));
    if let Some(stamp) = &stamp {
        let known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(m) = known.as_ref().and_then(|k| k.get(stamp)) {
            return Ok(*m);
        }
    }
    let m = guarded(path, || Ok(stage_meters_per_unit(&open_stage(path)?)))?;
    if let Some(stamp) = stamp {
        let mut known = KNOWN.lock().unwrap_or_else(|e| e.into_inner());
        known.get_or_insert_with(HashMap::new).insert(stamp, m);
    }
    Ok(m)
}

/// World from the prim's object space, in furgather's column-vector convention,
/// with a Z-up stage turned Y-up and the stage's units scaled into
/// `scene_meters_per_unit` (where both are known).
fn world_from_prim(
    stage: &Stage,
    prim: &Prim,
    scene_meters_per_unit: Option<f64>,
) -> Result<DMat4, String> {
    let mut world = DMat4::IDENTITY;
    let mut at = Some(prim.clone());
    while let Some(p) = at {
        if p.path().is_abs_root() {
            break;
        }
        let x = AnyXformable(p.clone());
        let local = x
            .local_to_parent_transform(usd::TimeCode::EARLIEST)
            .map_err(|e| format!("{}: {}", p.path().as_str(), one_line(&e)))?;
        // USD's matrices are row-major for row vectors (p' = p·M): the same 16
        // numbers read column-major are the column-vector matrix.
        world = DMat4::from_cols_array(&local.0) * world;
        if x.resets_xform_stack().unwrap_or(false) {
            break;
        }
        at = p.path().parent().map(|parent| stage.prim(parent));
    }
    let up = stage
        .stage_metadata("upAxis")
        .ok()
        .flatten()
        .and_then(|v| v.as_str().map(str::to_owned));
    if up.as_deref() == Some("Z") {
        world = DMat4::from_rotation_x(-std::f64::consts::FRAC_PI_2) * world;
    }
    if let (Some(file), Some(scene)) = (stage_meters_per_unit(stage), scene_meters_per_unit) {
        world = DMat4::from_scale(DVec3::splat(file / scene)) * world;
    }
    if !world.is_finite() {
        return Err(format!(
            "{} has a non-finite transform",
            prim.path().as_str()
        ));
    }
    Ok(world)
}

/// Applies a transform to points, leaving them bit for bit when it is the
/// identity (an exported groom read back must be the same fur).
fn transform_points(world: &DMat4, points: &mut [Vec3]) {
    if *world == DMat4::IDENTITY {
        return;
    }
    for p in points {
        *p = world.transform_point3(p.as_dvec3()).as_vec3();
    }
}

/// The normal matrix of a transform: inverse transpose of its linear part.
fn transform_normals(world: &DMat4, normals: &mut [Vec3]) {
    if *world == DMat4::IDENTITY {
        return;
    }
    let m = glam::DMat3::from_mat4(*world).inverse().transpose();
    for n in normals {
        *n = (m * n.as_dvec3()).normalize_or(DVec3::Y).as_vec3();
    }
}

/// The mean scale of a transform's linear part, for widths (diameters).
fn width_scale(world: &DMat4) -> f64 {
    let m = glam::DMat3::from_mat4(*world);
    m.determinant().abs().cbrt()
}

/// Decodes the value kinds a point or colour array may be authored in.
fn vec3_array(v: &sdf::Value, what: &str) -> Result<Vec<Vec3>, String> {
    Ok(match v {
        sdf::Value::Vec3fVec(a) => a.iter().map(|p| Vec3::new(p.x, p.y, p.z)).collect(),
        sdf::Value::Vec3dVec(a) => a
            .iter()
            .map(|p| Vec3::new(p.x as f32, p.y as f32, p.z as f32))
            .collect(),
        sdf::Value::Vec3hVec(a) => a
            .iter()
            .map(|p| Vec3::new(p.x.to_f32(), p.y.to_f32(), p.z.to_f32()))
            .collect(),
        other => {
            return Err(format!(
                "{what} is a {}, not a 3-vector array",
                value_kind(other)
            ))
        }
    })
}

fn float_array(v: &sdf::Value, what: &str) -> Result<Vec<f32>, String> {
    Ok(match v {
        sdf::Value::FloatVec(a) => a.clone(),
        sdf::Value::DoubleVec(a) => a.iter().map(|&x| x as f32).collect(),
        sdf::Value::HalfVec(a) => a.iter().map(|x| x.to_f32()).collect(),
        sdf::Value::Float(x) => vec![*x],
        sdf::Value::Double(x) => vec![*x as f32],
        other => {
            return Err(format!(
                "{what} is a {}, not a float array",
                value_kind(other)
            ))
        }
    })
}

fn int_array(v: &sdf::Value, what: &str) -> Result<Vec<i64>, String> {
    Ok(match v {
        sdf::Value::IntVec(a) => a.iter().map(|&x| x as i64).collect(),
        sdf::Value::Int64Vec(a) => a.clone(),
        sdf::Value::UintVec(a) => a.iter().map(|&x| x as i64).collect(),
        other => {
            return Err(format!(
                "{what} is a {}, not an int array",
                value_kind(other)
            ))
        }
    })
}

fn value_kind(v: &sdf::Value) -> String {
    let debug = format!("{v:?}");
    debug
        .split(['(', ' ', '{'])
        .next()
        .unwrap_or("value")
        .to_owned()
}

/// An attribute's value at the earliest sample (or its default), if authored.
fn attr_value(prim: &Prim, name: &str) -> Result<Option<sdf::Value>, String> {
    let attr = prim.attribute(name);
    let value = attr
        .get_at::<sdf::Value>(usd::TimeCode::EARLIEST)
        .map_err(|e| format!("{}.{name}: {}", prim.path().as_str(), one_line(&e)))?;
    Ok(match value {
        Some(v) => Some(v),
        None => attr
            .get::<sdf::Value>()
            .map_err(|e| format!("{}.{name}: {}", prim.path().as_str(), one_line(&e)))?,
    })
}

/// An attribute's token value (`type`, `basis`, `interpolation`, …).
fn token_of(v: Option<&sdf::Value>) -> Option<String> {
    v.and_then(|v| v.as_str().map(str::to_owned))
}

/// A primvar's `interpolation` metadata, or `default` where it is not authored.
fn interpolation(prim: &Prim, name: &str, default: &str) -> String {
    prim.attribute(name)
        .get_metadata::<sdf::Value>("interpolation")
        .ok()
        .flatten()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_else(|| default.to_owned())
}

/// Whether a USD file holds any BasisCurves (a groom) rather than only meshes;
/// false for a file that does not open.
pub fn has_curves(path: &Path) -> bool {
    guarded(path, || {
        let stage = open_stage(path)?;
        Ok(!prims_of_type(&stage, "BasisCurves", None)?.is_empty())
    })
    .unwrap_or(false)
}
