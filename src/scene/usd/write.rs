//! Fur → one `BasisCurves` prim, `/Fur/Strands` (defaultPrim `/Fur`, Y up,
//! `metersPerUnit` the scene's):
//! linear curves with their `extent`, `widths` per vertex (diameters, 2r), `primvars:displayColor`
//! per curve (the strand's tint), and furgather's own
//! `primvars:furgather:rootNormal` per curve, so that a groom read back is the
//! same fur bit for bit. Blender's, Houdini's and Maya's USD importers read the
//! standard attributes and ignore the extra primvar.

use std::io::Cursor;
use std::path::Path;

use openusd::gf;
use openusd::sdf::{self, ChildrenKey, FieldKey, SpecType, Specifier, Value};

use super::{asset_error, curves::ROOT_NORMAL_PRIMVAR, one_line};
use crate::scene::fur::Fur;
use crate::scene::{Camera, SceneError, TriMesh};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UsdFormat {
    /// Text (`.usda`).
    Text,
    /// Binary crate (`.usdc`, and `.usd` as USD writes new files).
    Crate,
    /// A zip package around one crate layer (`.usdz`).
    Package,
}

impl UsdFormat {
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "usda" => UsdFormat::Text,
            "usdc" | "usd" => UsdFormat::Crate,
            "usdz" => UsdFormat::Package,
            _ => return None,
        })
    }
}

fn vec3s(v: impl Iterator<Item = glam::Vec3>) -> Value {
    Value::Vec3fVec(
        v.map(|p| gf::Vec3f {
            x: p.x,
            y: p.y,
            z: p.z,
        })
        .collect(),
    )
}

/// The bounds of the strands, widths included, as UsdGeomBoundable wants them.
fn extent(fur: &Fur) -> [glam::Vec3; 2] {
    let mut lo = glam::Vec3::splat(f32::INFINITY);
    let mut hi = glam::Vec3::splat(f32::NEG_INFINITY);
    for (p, r) in fur.points.iter().zip(&fur.radii) {
        lo = lo.min(*p - *r);
        hi = hi.max(*p + *r);
    }
    if lo.x > hi.x {
        return [glam::Vec3::ZERO; 2];
    }
    [lo, hi]
}

/// One attribute: name, type, value, interpolation, uniform variability.
type Attr = (
    &'static str,
    &'static str,
    Value,
    Option<&'static str>,
    bool,
);

fn attr(name: &'static str, type_name: &'static str, value: Value) -> Attr {
    (name, type_name, value, None, false)
}

/// A layer being built: the pseudo-root's metadata, then prims with their
/// children and attributes.
struct Layer {
    data: sdf::Data,
}

impl Layer {
    fn new(default_prim: &str, meters_per_unit: f64, doc: String) -> Self {
        let mut data = sdf::Data::new();
        let root = data.create_spec(sdf::Path::abs_root(), SpecType::PseudoRoot);
        root.add(
            ChildrenKey::PrimChildren,
            Value::TokenVec(vec![default_prim.into()]),
        );
        root.add(FieldKey::DefaultPrim, Value::Token(default_prim.into()));
        root.add("upAxis", Value::Token("Y".into()));
        root.add("metersPerUnit", Value::Double(meters_per_unit));
        root.add(FieldKey::Documentation, Value::String(doc));
        Self { data }
    }

    /// Defines the prim at `path` (its parent's children list names it) with
    /// its `children` and `attributes`.
    fn prim(
        &mut self,
        path: &str,
        type_name: &str,
        children: &[&str],
        attributes: Vec<Attr>,
    ) -> Result<(), String> {
        let err = |e: anyhow::Error| one_line(&e);
        let at = sdf::path(path).map_err(err)?;
        let spec = self.data.create_spec(at.clone(), SpecType::Prim);
        spec.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
        spec.add(FieldKey::TypeName, Value::Token(type_name.into()));
        if !children.is_empty() {
            spec.add(
                ChildrenKey::PrimChildren,
                Value::TokenVec(children.iter().map(|c| (*c).into()).collect()),
            );
        }
        if !attributes.is_empty() {
            spec.add(
                ChildrenKey::PropertyChildren,
                Value::TokenVec(attributes.iter().map(|a| a.0.into()).collect()),
            );
        }
        for (name, type_name, value, interp, uniform) in attributes {
            let path = at.append_property(name).map_err(err)?;
            let spec = self.data.create_spec(path, SpecType::Attribute);
            spec.add(FieldKey::TypeName, Value::Token(type_name.into()));
            spec.add(FieldKey::Custom, Value::Bool(false));
            if uniform {
                spec.add(
                    FieldKey::Variability,
                    Value::Variability(sdf::Variability::Uniform),
                );
            }
            if let Some(i) = interp {
                spec.add("interpolation", Value::Token(i.into()));
            }
            spec.add(FieldKey::Default, value);
        }
        Ok(())
    }

    fn encode(self, format: UsdFormat) -> Result<Vec<u8>, String> {
        self.encode_with(format, &[])
    }

    /// The layer, and for a package these files beside it inside the archive.
    fn encode_with(self, format: UsdFormat, files: &[(&str, &[u8])]) -> Result<Vec<u8>, String> {
        let err = |e: anyhow::Error| one_line(&e);
        let crate_bytes = |data: &sdf::Data| -> Result<Vec<u8>, String> {
            let mut out = Cursor::new(Vec::new());
            openusd::usdc::CrateWriter::write(data, &mut out).map_err(err)?;
            super::crate_fix::type_vector_fields(out.into_inner())
        };
        match format {
            UsdFormat::Text => {
                let mut out = Vec::new();
                openusd::usda::TextWriter::write(&self.data, &mut out).map_err(err)?;
                Ok(out)
            }
            UsdFormat::Crate => crate_bytes(&self.data),
            UsdFormat::Package => {
                let layer = crate_bytes(&self.data)?;
                let mut archive = openusd::usdz::ArchiveWriter::new(Cursor::new(Vec::new()));
                archive.add_layer("layer.usdc", &layer).map_err(err)?;
                for (name, bytes) in files {
                    archive.add_layer(name, bytes).map_err(err)?;
                }
                Ok(archive.finish().map_err(err)?.into_inner())
            }
        }
    }
}

/// The BasisCurves attributes of `fur`.
fn fur_attributes(fur: &Fur) -> Result<Vec<Attr>, String> {
    let counts = (0..fur.strand_count())
        .map(|s| i32::try_from(fur.point_range(s).len()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| "a strand has more than 2³¹ points".to_owned())?;
    Ok(vec![
        ("type", "token", Value::Token("linear".into()), None, true),
        (
            "wrap",
            "token",
            Value::Token("nonperiodic".into()),
            None,
            true,
        ),
        attr("curveVertexCounts", "int[]", Value::IntVec(counts)),
        attr("points", "point3f[]", vec3s(fur.points.iter().copied())),
        attr("extent", "float3[]", vec3s(extent(fur).into_iter())),
        (
            "widths",
            "float[]",
            Value::FloatVec(fur.radii.iter().map(|r| 2.0 * r).collect()),
            Some("vertex"),
            false,
        ),
        (
            "primvars:displayColor",
            "color3f[]",
            vec3s(fur.colors.iter().copied()),
            Some("uniform"),
            false,
        ),
        (
            ROOT_NORMAL_PRIMVAR,
            "normal3f[]",
            vec3s(fur.root_normals.iter().copied()),
            Some("uniform"),
            false,
        ),
    ])
}

/// The layer's bytes in `format`, its units `meters_per_unit`.
pub fn encode_fur(fur: &Fur, format: UsdFormat, meters_per_unit: f64) -> Result<Vec<u8>, String> {
    let strands = fur.strand_count();
    let mut layer = Layer::new(
        "Fur",
        meters_per_unit,
        format!(
            "furgather {} fur: {strands} strands",
            env!("CARGO_PKG_VERSION")
        ),
    );
    layer.prim("/Fur", "Xform", &["Strands"], Vec::new())?;
    layer.prim("/Fur/Strands", "BasisCurves", &[], fur_attributes(fur)?)?;
    layer.encode(format)
}

/// The environment of a shot, as a dome light says it.
#[derive(Clone, Debug, PartialEq)]
pub struct DomeOut {
    /// The lat-long texture's path as the layer should author it (None: a
    /// constant dome).
    pub texture: Option<String>,
    pub intensity: f32,
    pub color: glam::Vec3,
    pub rotation_deg: f32,
    /// For a package: the texture's name and bytes, carried inside it (the
    /// layer then names it by that name).
    pub packaged: Option<(String, Vec<u8>)>,
}

/// A whole scene, as `export-hair --scene` writes it.
pub struct ShotOut<'a> {
    pub skin: Option<&'a TriMesh>,
    pub fur: &'a Fur,
    pub camera: &'a Camera,
    pub dome: DomeOut,
}

/// The focal length the exported camera is given; the apertures follow from
/// the field of view, so only their ratio to it matters.
const FOCAL_LENGTH: f64 = 50.0;

fn camera_attributes(c: &Camera) -> Vec<Attr> {
    let f = (c.target - c.position)
        .normalize_or(glam::Vec3::NEG_Z)
        .as_dvec3();
    let r = f.cross(c.up.as_dvec3()).normalize_or(glam::DVec3::X);
    let u = r.cross(f);
    let p = c.position.as_dvec3();
    // Row-vector convention (p' = p·M): rows are the camera's x, y, z axes
    // (z = −forward) and its position.
    let m = [
        r.x, r.y, r.z, 0.0, u.x, u.y, u.z, 0.0, -f.x, -f.y, -f.z, 0.0, p.x, p.y, p.z, 1.0,
    ];
    let v_ap = 2.0 * FOCAL_LENGTH * (0.5 * (c.fov_deg as f64).to_radians()).tan();
    let h_ap = v_ap * c.width as f64 / c.height as f64;
    let focus = (c.target - c.position).length() as f64;
    vec![
        (
            "xformOpOrder",
            "token[]",
            Value::TokenVec(vec!["xformOp:transform".into()]),
            None,
            true,
        ),
        attr(
            "xformOp:transform",
            "matrix4d",
            Value::Matrix4d(gf::Matrix4d(m)),
        ),
        attr("projection", "token", Value::Token("perspective".into())),
        attr("focalLength", "float", Value::Float(FOCAL_LENGTH as f32)),
        attr("verticalAperture", "float", Value::Float(v_ap as f32)),
        attr("horizontalAperture", "float", Value::Float(h_ap as f32)),
        attr("focusDistance", "float", Value::Float(focus as f32)),
    ]
}

fn dome_attributes(d: &DomeOut) -> Vec<Attr> {
    let mut a = vec![
        (
            "xformOpOrder",
            "token[]",
            Value::TokenVec(vec!["xformOp:rotateY".into()]),
            None,
            true,
        ),
        attr("xformOp:rotateY", "float", Value::Float(d.rotation_deg)),
        attr("inputs:intensity", "float", Value::Float(d.intensity)),
        attr(
            "inputs:color",
            "color3f",
            Value::Vec3f(gf::Vec3f {
                x: d.color.x,
                y: d.color.y,
                z: d.color.z,
            }),
        ),
    ];
    if let Some(t) = &d.texture {
        a.push(attr(
            "inputs:texture:file",
            "asset",
            Value::AssetPath(sdf::AssetPath::new(t.clone())),
        ));
        a.push(attr(
            "inputs:texture:format",
            "token",
            Value::Token("latlong".into()),
        ));
    }
    a
}

fn mesh_attributes(m: &TriMesh) -> Result<Vec<Attr>, String> {
    let indices = m
        .indices
        .iter()
        .flatten()
        .map(|&i| i32::try_from(i))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| "the skin has more than 2³¹ vertices".to_owned())?;
    let (mut lo, mut hi) = (
        glam::Vec3::splat(f32::INFINITY),
        glam::Vec3::splat(f32::NEG_INFINITY),
    );
    for p in &m.positions {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    Ok(vec![
        (
            "subdivisionScheme",
            "token",
            Value::Token("none".into()),
            None,
            true,
        ),
        attr(
            "faceVertexCounts",
            "int[]",
            Value::IntVec(vec![3; m.triangle_count()]),
        ),
        attr("faceVertexIndices", "int[]", Value::IntVec(indices)),
        attr("points", "point3f[]", vec3s(m.positions.iter().copied())),
        attr("extent", "float3[]", vec3s([lo, hi].into_iter())),
        (
            "normals",
            "normal3f[]",
            vec3s(m.normals.iter().copied()),
            Some("vertex"),
            false,
        ),
    ])
}

/// A whole scene as one layer (`/Shot`: `Skin`, `Fur/Strands`, `Camera`,
/// `Dome`), its units `meters_per_unit`: the reader's `read_mesh`,
/// `read_fur`, `read_camera` and `read_dome` read each back.
pub fn encode_shot(
    shot: &ShotOut<'_>,
    format: UsdFormat,
    meters_per_unit: f64,
) -> Result<Vec<u8>, String> {
    let mut layer = Layer::new(
        "Shot",
        meters_per_unit,
        format!(
            "furgather {} shot: {} strands",
            env!("CARGO_PKG_VERSION"),
            shot.fur.strand_count()
        ),
    );
    let mut children = vec!["Fur", "Camera", "Dome"];
    if shot.skin.is_some() {
        children.insert(0, "Skin");
    }
    layer.prim("/Shot", "Xform", &children, Vec::new())?;
    if let Some(skin) = shot.skin {
        layer.prim("/Shot/Skin", "Mesh", &[], mesh_attributes(skin)?)?;
    }
    layer.prim("/Shot/Fur", "Xform", &["Strands"], Vec::new())?;
    layer.prim(
        "/Shot/Fur/Strands",
        "BasisCurves",
        &[],
        fur_attributes(shot.fur)?,
    )?;
    layer.prim(
        "/Shot/Camera",
        "Camera",
        &[],
        camera_attributes(shot.camera),
    )?;
    let packaged = match (&shot.dome.packaged, format) {
        (Some((name, bytes)), UsdFormat::Package) => Some((name.as_str(), bytes.as_slice())),
        _ => None,
    };
    let mut dome = shot.dome.clone();
    if let Some((name, _)) = packaged {
        dome.texture = Some(name.to_owned());
    }
    layer.prim("/Shot/Dome", "DomeLight", &[], dome_attributes(&dome))?;
    layer.encode_with(format, &packaged.into_iter().collect::<Vec<_>>())
}

/// Writes a whole scene to a USD file (`encode_shot`), replaced atomically.
pub fn write_shot(path: &Path, shot: &ShotOut<'_>, meters_per_unit: f64) -> Result<(), SceneError> {
    let format = UsdFormat::from_path(path)
        .ok_or_else(|| asset_error(path, "is not a USD file name (.usda, .usdc, .usd or .usdz)"))?;
    let bytes = encode_shot(shot, format, meters_per_unit).map_err(|m| asset_error(path, m))?;
    crate::io::write_atomically(path, &bytes).map_err(|e| asset_error(path, e.to_string()))
}

/// Writes fur to a USD file, the format chosen by its extension, in units of
/// `meters_per_unit`; the file is replaced atomically.
pub fn write_fur(path: &Path, fur: &Fur, meters_per_unit: f64) -> Result<(), SceneError> {
    let format = UsdFormat::from_path(path)
        .ok_or_else(|| asset_error(path, "is not a USD file name (.usda, .usdc, .usd or .usdz)"))?;
    let bytes = encode_fur(fur, format, meters_per_unit).map_err(|m| asset_error(path, m))?;
    crate::io::write_atomically(path, &bytes).map_err(|e| asset_error(path, e.to_string()))
}
