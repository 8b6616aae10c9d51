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
use crate::scene::SceneError;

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

/// The layer's bytes in `format`, its units `meters_per_unit`.
pub fn encode_fur(fur: &Fur, format: UsdFormat, meters_per_unit: f64) -> Result<Vec<u8>, String> {
    let strands = fur.strand_count();
    let counts = (0..strands)
        .map(|s| i32::try_from(fur.point_range(s).len()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| "a strand has more than 2³¹ points".to_owned())?;
    let attributes: Vec<(&str, &str, Value, Option<&str>, bool)> = vec![
        // name, type, value, interpolation, uniform variability
        ("type", "token", Value::Token("linear".into()), None, true),
        (
            "wrap",
            "token",
            Value::Token("nonperiodic".into()),
            None,
            true,
        ),
        (
            "curveVertexCounts",
            "int[]",
            Value::IntVec(counts),
            None,
            false,
        ),
        (
            "points",
            "point3f[]",
            vec3s(fur.points.iter().copied()),
            None,
            false,
        ),
        (
            "extent",
            "float3[]",
            vec3s(extent(fur).into_iter()),
            None,
            false,
        ),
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
    ];

    let mut data = sdf::Data::new();
    let err = |e: anyhow::Error| one_line(&e);
    let root = data.create_spec(sdf::Path::abs_root(), SpecType::PseudoRoot);
    root.add(
        ChildrenKey::PrimChildren,
        Value::TokenVec(vec!["Fur".into()]),
    );
    root.add(FieldKey::DefaultPrim, Value::Token("Fur".into()));
    root.add("upAxis", Value::Token("Y".into()));
    root.add("metersPerUnit", Value::Double(meters_per_unit));
    root.add(
        FieldKey::Documentation,
        Value::String(format!(
            "furgather {} fur: {strands} strands",
            env!("CARGO_PKG_VERSION")
        )),
    );
    let fur_path = sdf::path("/Fur").map_err(err)?;
    let group = data.create_spec(fur_path, SpecType::Prim);
    group.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    group.add(FieldKey::TypeName, Value::Token("Xform".into()));
    group.add(
        ChildrenKey::PrimChildren,
        Value::TokenVec(vec!["Strands".into()]),
    );
    let strands_path = sdf::path("/Fur/Strands").map_err(err)?;
    let curves = data.create_spec(strands_path.clone(), SpecType::Prim);
    curves.add(FieldKey::Specifier, Value::Specifier(Specifier::Def));
    curves.add(FieldKey::TypeName, Value::Token("BasisCurves".into()));
    curves.add(
        ChildrenKey::PropertyChildren,
        Value::TokenVec(attributes.iter().map(|a| a.0.into()).collect()),
    );
    for (name, type_name, value, interp, uniform) in attributes {
        let path = strands_path.append_property(name).map_err(err)?;
        let spec = data.create_spec(path, SpecType::Attribute);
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

    let crate_bytes = |data: &sdf::Data| -> Result<Vec<u8>, String> {
        let mut out = Cursor::new(Vec::new());
        openusd::usdc::CrateWriter::write(data, &mut out).map_err(err)?;
        super::crate_fix::type_vector_fields(out.into_inner())
    };
    match format {
        UsdFormat::Text => {
            let mut out = Vec::new();
            openusd::usda::TextWriter::write(&data, &mut out).map_err(err)?;
            Ok(out)
        }
        UsdFormat::Crate => crate_bytes(&data),
        UsdFormat::Package => {
            let layer = crate_bytes(&data)?;
            let mut archive = openusd::usdz::ArchiveWriter::new(Cursor::new(Vec::new()));
            archive.add_layer("fur.usdc", &layer).map_err(err)?;
            Ok(archive.finish().map_err(err)?.into_inner())
        }
    }
}

/// Writes fur to a USD file, the format chosen by its extension, in units of
/// `meters_per_unit`; the file is replaced atomically.
pub fn write_fur(path: &Path, fur: &Fur, meters_per_unit: f64) -> Result<(), SceneError> {
    let format = UsdFormat::from_path(path)
        .ok_or_else(|| asset_error(path, "is not a USD file name (.usda, .usdc, .usd or .usdz)"))?;
    let bytes = encode_fur(fur, format, meters_per_unit).map_err(|m| asset_error(path, m))?;
    crate::io::write_atomically(path, &bytes).map_err(|e| asset_error(path, e.to_string()))
}
