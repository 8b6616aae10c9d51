//! `UsdGeomMesh` → skin: every Mesh prim (or the one named), polygons fanned into
//! triangles, `leftHanded` orientation reversed, each prim's transform applied.
//! Authored `normals` (vertex, varying, faceVarying or uniform) are used; where
//! none are authored the normals are the area-weighted average of the faces
//! around each point, the smooth surface a subdivision mesh stands for.

use std::path::Path;

use glam::Vec3;
use openusd::usd::{Prim, Stage};

use super::{
    attr_value, guarded, int_array, interpolation, open_stage, prims_of_type, token_of,
    transform_normals, transform_points, vec3_array, world_from_prim,
};
use crate::scene::mesh::TriMesh;
use crate::scene::SceneError;

/// Reads a USD file's meshes into one triangle mesh, then `world_from_file`.
pub fn read_mesh(
    path: &Path,
    prim: Option<&str>,
    world_from_file: glam::Affine3A,
    meters_per_unit: Option<f64>,
) -> Result<TriMesh, SceneError> {
    guarded(path, || {
        let stage = open_stage(path)?;
        let prims = prims_of_type(&stage, "Mesh", prim)?;
        if prims.is_empty() {
            return Err("has no Mesh prim".into());
        }
        let mut mesh = TriMesh::default();
        for p in &prims {
            append_prim(&stage, p, meters_per_unit, &mut mesh)
                .map_err(|m| format!("{}: {m}", p.path().as_str()))?;
        }
        if mesh.indices.is_empty() {
            return Err("contains no triangles".into());
        }
        mesh.transform(world_from_file);
        Ok(mesh)
    })
}

fn append_prim(
    stage: &Stage,
    prim: &Prim,
    meters_per_unit: Option<f64>,
    mesh: &mut TriMesh,
) -> Result<(), String> {
    let mut points = vec3_array(
        &attr_value(prim, "points")?.ok_or("has no points")?,
        "points",
    )?;
    let counts = int_array(
        &attr_value(prim, "faceVertexCounts")?.ok_or("has no faceVertexCounts")?,
        "faceVertexCounts",
    )?;
    let indices = int_array(
        &attr_value(prim, "faceVertexIndices")?.ok_or("has no faceVertexIndices")?,
        "faceVertexIndices",
    )?;
    let total: i64 = counts.iter().try_fold(0i64, |acc, &n| {
        if n < 0 {
            Err(format!("a face has {n} vertices"))
        } else {
            Ok(acc + n)
        }
    })?;
    if total as usize != indices.len() {
        return Err(format!(
            "faceVertexCounts add up to {total} but faceVertexIndices has {}",
            indices.len()
        ));
    }
    if let Some(&i) = indices
        .iter()
        .find(|&&i| i < 0 || i as usize >= points.len())
    {
        return Err(format!(
            "faceVertexIndices holds {i}, past its {} points",
            points.len()
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(format!("point {i} is not finite"));
    }
    let left_handed =
        token_of(attr_value(prim, "orientation")?.as_ref()).as_deref() == Some("leftHanded");
    let normals = match attr_value(prim, "normals")? {
        Some(v) => {
            let n = vec3_array(&v, "normals")?;
            let interp = interpolation(prim, "normals", "vertex");
            let need = match interp.as_str() {
                "vertex" | "varying" => points.len(),
                "faceVarying" => indices.len(),
                "uniform" => counts.len(),
                "constant" => 1,
                other => return Err(format!("normals have {other} interpolation")),
            };
            if n.len() != need {
                return Err(format!(
                    "normals has {} values but {interp} interpolation needs {need}",
                    n.len()
                ));
            }
            Some((n, interp))
        }
        None => None,
    };
    let world = world_from_prim(stage, prim, meters_per_unit)?;
    transform_points(&world, &mut points);

    // Corners: (point index, normal) per face vertex.
    let corner_normal = |face: usize, corner: usize, point: usize, smooth: &[Vec3]| -> Vec3 {
        match &normals {
            Some((n, interp)) => match interp.as_str() {
                "vertex" | "varying" => n[point],
                "faceVarying" => n[corner],
                "uniform" => n[face],
                _ => n[0],
            },
            None => smooth[point],
        }
    };
    let smooth = if normals.is_none() {
        // A left-handed mesh's faces point the other way round their vertices.
        let sign = if left_handed { -1.0 } else { 1.0 };
        smooth_normals(&points, &counts, &indices)
            .into_iter()
            .map(|n| n * sign)
            .collect()
    } else {
        Vec::new()
    };
    let mut corner = 0usize;
    for (face, &n) in counts.iter().enumerate() {
        let n = n as usize;
        if n >= 3 {
            let base = mesh.positions.len() as u32;
            for k in 0..n {
                let point = indices[corner + k] as usize;
                mesh.positions.push(points[point]);
                let mut normal = [corner_normal(face, corner + k, point, &smooth)];
                if normals.is_some() {
                    transform_normals(&world, &mut normal);
                }
                mesh.normals
                    .push(normal[0].try_normalize().unwrap_or(Vec3::Y));
            }
            for k in 1..n - 1 {
                let (b, c) = (base + k as u32, base + k as u32 + 1);
                mesh.indices.push(if left_handed {
                    [base, c, b]
                } else {
                    [base, b, c]
                });
            }
        }
        corner += n;
    }
    Ok(())
}

/// Area-weighted point normals: the sum of each fan triangle's unnormalised
/// normal (twice its area along its normal) over the triangles at a point.
fn smooth_normals(points: &[Vec3], counts: &[i64], indices: &[i64]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; points.len()];
    let mut corner = 0usize;
    for &n in counts {
        let n = n as usize;
        for k in 1..n.saturating_sub(1) {
            let [a, b, c] = [
                indices[corner],
                indices[corner + k],
                indices[corner + k + 1],
            ]
            .map(|i| i as usize);
            let face = (points[b] - points[a]).cross(points[c] - points[a]);
            for i in [a, b, c] {
                acc[i] += face;
            }
        }
        corner += n;
    }
    acc.iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y))
        .collect()
}
