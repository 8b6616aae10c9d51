//! `UsdGeomBasisCurves` → fur.
//!
//! - `type` linear keeps each curve's vertices; cubic (`bezier`, `bspline`,
//!   `catmullRom`; `nonperiodic` or `pinned` wrap) is tessellated span by span so
//!   that the polyline stays within the tolerance of the curve (`basis`): by
//!   default a quarter of the curve's thinnest width, at most
//!   [`MAX_PIECES_PER_SPAN`](super::MAX_PIECES_PER_SPAN) pieces a span. Periodic (closed) curves, the hermite
//!   basis and NurbsCurves are refused: strands are open curves.
//! - `widths` are diameters (constant, uniform, varying or vertex; vertex widths
//!   of cubic curves follow the basis, varying ones are linear along each span);
//!   without widths, radii ramp from the preset's root to tip radius.
//! - `primvars:displayColor` (constant, uniform, or per vertex/varying, where the
//!   root's value is the strand's) is the strand's tint, multiplied by the look's
//!   hair colour; indexed primvars are resolved.
//! - The root normal N_O is `primvars:furgather:rootNormal` where the file carries
//!   it (furgather's export does), else the skin's normal at the nearest point to
//!   the root where a skin is given, else the first segment's direction.

use std::path::Path;

use glam::{DMat4, Vec3};
use openusd::usd::{Prim, Stage};

use super::basis::{bezier, pieces, Basis};
use super::{
    attr_value, float_array, guarded, int_array, interpolation, open_stage, prims_of_type,
    token_of, transform_normals, transform_points, vec3_array, width_scale, world_from_prim,
};
use crate::scene::closest::ClosestPoint;
use crate::scene::fur::Fur;
use crate::scene::mesh::TriMesh;
use crate::scene::SceneError;

/// Refuse files that would allocate absurd amounts (the .hair reader's limit).
const MAX_POINTS: usize = 1 << 28;
pub const ROOT_NORMAL_PRIMVAR: &str = "primvars:furgather:rootNormal";

#[derive(Clone, Debug, Default, PartialEq)]
pub struct CurveOptions {
    /// Read only this BasisCurves prim (else every one in the stage).
    pub prim: Option<String>,
    /// Largest distance of the polyline from a cubic curve, in scene units
    /// (else a quarter of each curve's thinnest width).
    pub tolerance: Option<f32>,
    /// Root and tip radius for curves without widths.
    pub root_radius: f32,
    pub tip_radius: f32,
    /// The scene's units, into which the stage's `metersPerUnit` is scaled
    /// (None: read in the file's units).
    pub meters_per_unit: Option<f64>,
}

type Strand = (Vec<Vec3>, Vec<f32>, Vec3, Vec3);

/// Reads every strand of a USD file's BasisCurves (module doc).
pub fn read_fur(
    path: &Path,
    options: &CurveOptions,
    skin: Option<&TriMesh>,
) -> Result<Fur, SceneError> {
    guarded(path, || {
        let stage = open_stage(path)?;
        let prims = prims_of_type(&stage, "BasisCurves", options.prim.as_deref())?;
        if prims.is_empty() {
            let nurbs = prims_of_type(&stage, "NurbsCurves", None)?;
            return Err(if nurbs.is_empty() {
                "has no BasisCurves prim: export the groom as USD curves".to_owned()
            } else {
                format!(
                    "has NurbsCurves ({}) but no BasisCurves: NURBS curves are not supported, export the groom as linear or cubic BasisCurves",
                    nurbs[0].path().as_str()
                )
            });
        }
        let nearest = skin.map(ClosestPoint::new);
        let mut strands = Vec::new();
        let mut total = 0usize;
        for prim in &prims {
            read_prim(
                &stage,
                prim,
                options,
                skin.zip(nearest.as_ref()),
                &mut strands,
                &mut total,
            )
            .map_err(|m| format!("{}: {m}", prim.path().as_str()))?;
        }
        Ok(Fur::from_polylines(strands))
    })
}

/// Per-curve lookup of a primvar authored with one of USD's interpolations.
struct Primvar<T> {
    values: Vec<T>,
    interpolation: String,
}

impl<T: Copy> Primvar<T> {
    /// Checks the count against what the interpolation needs.
    fn check(
        &self,
        what: &str,
        curves: usize,
        vertices: usize,
        varying: usize,
    ) -> Result<(), String> {
        let need = match self.interpolation.as_str() {
            "constant" => 1,
            "uniform" => curves,
            "vertex" => vertices,
            "varying" => varying,
            other => {
                return Err(format!(
                    "{what} has {other} interpolation, which curves do not have"
                ))
            }
        };
        if self.values.len() != need {
            return Err(format!(
                "{what} has {} values but {} interpolation over {curves} curves needs {need}",
                self.values.len(),
                self.interpolation
            ));
        }
        Ok(())
    }

    /// The values for curve `c`, whose vertices start at `vertex` and whose
    /// varying values start at `vary` (`count` vertices, `vary_count` varying).
    fn for_curve(
        &self,
        c: usize,
        vertex: usize,
        count: usize,
        vary: usize,
        vary_count: usize,
    ) -> Values<'_, T> {
        match self.interpolation.as_str() {
            "constant" => Values::One(self.values[0]),
            "uniform" => Values::One(self.values[c]),
            "vertex" => Values::Vertex(&self.values[vertex..vertex + count]),
            _ => Values::Varying(&self.values[vary..vary + vary_count]),
        }
    }
}

enum Values<'a, T> {
    One(T),
    Vertex(&'a [T]),
    Varying(&'a [T]),
}

impl<T: Copy> Values<'_, T> {
    fn first(&self) -> T {
        match self {
            Values::One(v) => *v,
            Values::Vertex(v) | Values::Varying(v) => v[0],
        }
    }
}

fn read_primvar<T: Copy>(
    prim: &Prim,
    name: &str,
    default_interpolation: &str,
    decode: impl Fn(&openusd::sdf::Value, &str) -> Result<Vec<T>, String>,
) -> Result<Option<Primvar<T>>, String> {
    let Some(v) = attr_value(prim, name)? else {
        return Ok(None);
    };
    let mut values = decode(&v, name)?;
    let indices_name = format!("{name}:indices");
    if let Some(ix) = attr_value(prim, &indices_name)? {
        let ix = int_array(&ix, &indices_name)?;
        values = ix
            .iter()
            .map(|&i| {
                usize::try_from(i)
                    .ok()
                    .and_then(|i| values.get(i).copied())
                    .ok_or_else(|| {
                        format!("{indices_name} holds {i}, past its {} values", values.len())
                    })
            })
            .collect::<Result<_, _>>()?;
    }
    Ok(Some(Primvar {
        values,
        interpolation: interpolation(prim, name, default_interpolation),
    }))
}

fn read_prim(
    stage: &Stage,
    prim: &Prim,
    options: &CurveOptions,
    skin: Option<(&TriMesh, &ClosestPoint)>,
    out: &mut Vec<Strand>,
    total: &mut usize,
) -> Result<(), String> {
    let kind = token_of(attr_value(prim, "type")?.as_ref()).unwrap_or_else(|| "cubic".into());
    let basis_name =
        token_of(attr_value(prim, "basis")?.as_ref()).unwrap_or_else(|| "bezier".into());
    let wrap = token_of(attr_value(prim, "wrap")?.as_ref()).unwrap_or_else(|| "nonperiodic".into());
    let basis = match (kind.as_str(), basis_name.as_str()) {
        ("linear", _) => None,
        ("cubic", "bezier") => Some(Basis::Bezier),
        ("cubic", "bspline") => Some(Basis::Bspline),
        ("cubic", "catmullRom") => Some(Basis::CatmullRom),
        ("cubic", other) => {
            return Err(format!(
                "has the {other} basis, which is not supported (bezier, bspline, catmullRom)"
            ))
        }
        (other, _) => return Err(format!("has type {other}, not linear or cubic")),
    };
    let pinned = match wrap.as_str() {
        "nonperiodic" => false,
        "pinned" => true,
        "periodic" => {
            return Err(
                "has periodic (closed) curves, which are not supported: strands are open".into(),
            )
        }
        other => {
            return Err(format!(
                "has wrap {other}, not nonperiodic, pinned or periodic"
            ))
        }
    };
    let points = attr_value(prim, "points")?.ok_or("has no points")?;
    let points = vec3_array(&points, "points")?;
    let counts = attr_value(prim, "curveVertexCounts")?.ok_or("has no curveVertexCounts")?;
    let counts = int_array(&counts, "curveVertexCounts")?;
    let mut sum = 0usize;
    let mut spans = Vec::with_capacity(counts.len());
    for (c, &n) in counts.iter().enumerate() {
        let n = usize::try_from(n).map_err(|_| format!("curve {c} has {n} vertices"))?;
        sum = sum.checked_add(n).ok_or("curveVertexCounts overflow")?;
        spans.push(match basis {
            None if n >= 2 => n - 1,
            None => {
                return Err(format!(
                    "curve {c} has {n} vertices; a linear curve needs 2"
                ))
            }
            Some(b) => b
                .span_count(n, pinned)
                .map_err(|m| format!("curve {c}: {m}"))?,
        });
    }
    if sum != points.len() {
        return Err(format!(
            "curveVertexCounts add up to {sum} vertices but points has {}",
            points.len()
        ));
    }
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(format!("point {i} is not finite"));
    }
    let varying_total: usize = spans.iter().map(|s| s + 1).sum();
    let curves = counts.len();
    let widths = read_primvar(prim, "widths", "vertex", float_array)?;
    if let Some(w) = &widths {
        w.check("widths", curves, sum, varying_total)?;
        if let Some(i) = w.values.iter().position(|x| !x.is_finite() || *x < 0.0) {
            return Err(format!(
                "width {i} is {}: must be finite and >= 0",
                w.values[i]
            ));
        }
    }
    let colors = read_primvar(prim, "primvars:displayColor", "constant", vec3_array)?;
    if let Some(c) = &colors {
        c.check("primvars:displayColor", curves, sum, varying_total)?;
    }
    let root_normals = read_primvar(prim, ROOT_NORMAL_PRIMVAR, "uniform", vec3_array)?;
    if let Some(n) = &root_normals {
        n.check(ROOT_NORMAL_PRIMVAR, curves, sum, varying_total)?;
    }
    let world = world_from_prim(stage, prim, options.meters_per_unit)?;
    let scale = width_scale(&world) as f32;
    // The preset's radii and tolerance are in scene units; the curve is cut
    // and its default radii ramped in the file's, then scaled with it.
    let in_file = |v: f32| if scale > 0.0 { v / scale } else { v };
    let options = &CurveOptions {
        tolerance: options.tolerance.map(in_file),
        root_radius: in_file(options.root_radius),
        tip_radius: in_file(options.tip_radius),
        ..options.clone()
    };

    let (mut vertex, mut vary) = (0usize, 0usize);
    for (c, &n) in counts.iter().enumerate() {
        let n = n as usize;
        let cps = &points[vertex..vertex + n];
        let w = widths
            .as_ref()
            .map(|w| w.for_curve(c, vertex, n, vary, spans[c] + 1));
        let (mut pts, mut radii) = tessellate(basis, pinned, cps, w.as_ref(), spans[c], options);
        if *total + pts.len() > MAX_POINTS {
            return Err(format!(
                "holds more than {MAX_POINTS} points after tessellation"
            ));
        }
        *total += pts.len();
        transform_points(&world, &mut pts);
        if scale != 1.0 {
            for r in &mut radii {
                *r *= scale;
            }
        }
        let color = colors
            .as_ref()
            .map(|p| p.for_curve(c, vertex, n, vary, spans[c] + 1).first())
            .unwrap_or(Vec3::ONE);
        let normal = root_normal(
            &world,
            root_normals.as_ref(),
            c,
            vertex,
            n,
            vary,
            spans[c],
            &pts,
            skin,
        );
        out.push((pts, radii, normal, color.max(Vec3::ZERO)));
        vertex += n;
        vary += spans[c] + 1;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn root_normal(
    world: &DMat4,
    authored: Option<&Primvar<Vec3>>,
    c: usize,
    vertex: usize,
    n: usize,
    vary: usize,
    spans: usize,
    pts: &[Vec3],
    skin: Option<(&TriMesh, &ClosestPoint)>,
) -> Vec3 {
    let first_segment = (pts[1] - pts[0]).try_normalize().unwrap_or(Vec3::Y);
    if let Some(p) = authored {
        let mut v = [p.for_curve(c, vertex, n, vary, spans + 1).first()];
        transform_normals(world, &mut v);
        if let Some(unit) = v[0].try_normalize() {
            // Bit for bit where the file's normal is already unit (an export).
            return if (v[0].length_squared() - 1.0).abs() < 1e-6 {
                v[0]
            } else {
                unit
            };
        }
    }
    if let Some((mesh, grid)) = skin {
        if let Some(hit) = grid.nearest(pts[0]) {
            return mesh.normal_at(hit.triangle, hit.u, hit.v);
        }
    }
    first_segment
}

/// One curve's polyline and radii. Linear curves keep their vertices (and their
/// per-vertex widths); cubic ones are cut per span by the flatness bound.
fn tessellate(
    basis: Option<Basis>,
    pinned: bool,
    cps: &[Vec3],
    widths: Option<&Values<'_, f32>>,
    spans: usize,
    options: &CurveOptions,
) -> (Vec<Vec3>, Vec<f32>) {
    let Some(basis) = basis else {
        let pts = cps.to_vec();
        let radii = match widths {
            Some(Values::One(w)) => vec![0.5 * w; pts.len()],
            Some(Values::Vertex(w)) | Some(Values::Varying(w)) => {
                w.iter().map(|w| 0.5 * w).collect()
            }
            None => ramp(options, &super::super::fur::normalised_arc_length(&pts)),
        };
        return (pts, radii);
    };
    let thinnest = match widths {
        Some(Values::One(w)) => *w,
        Some(Values::Vertex(w)) | Some(Values::Varying(w)) => {
            w.iter().copied().fold(f32::INFINITY, f32::min)
        }
        None => 2.0 * options.root_radius.min(options.tip_radius),
    };
    let length: f32 = cps.windows(2).map(|w| (w[1] - w[0]).length()).sum();
    let tol = options
        .tolerance
        .unwrap_or(0.25 * thinnest)
        .max(1e-6 * length)
        .max(f32::MIN_POSITIVE);
    let mut pts = Vec::with_capacity(spans * 4 + 1);
    let mut widths_out = Vec::with_capacity(spans * 4 + 1);
    for s in 0..spans {
        let b = basis.span(cps, s, pinned);
        let k = pieces(b, tol);
        let wb = match widths {
            Some(Values::Vertex(w)) => Some(basis.span(w, s, pinned)),
            _ => None,
        };
        let start = if s == 0 { 0 } else { 1 };
        for j in start..=k {
            let t = j as f32 / k as f32;
            pts.push(bezier(b, t));
            widths_out.push(match (widths, wb) {
                (_, Some(wb)) => bezier(wb, t).max(0.0),
                (Some(Values::One(w)), _) => *w,
                (Some(Values::Varying(w)), _) => w[s] + (w[s + 1] - w[s]) * t,
                _ => f32::NAN,
            });
        }
    }
    let radii = if widths.is_some() {
        widths_out.iter().map(|w| 0.5 * w).collect()
    } else {
        ramp(options, &super::super::fur::normalised_arc_length(&pts))
    };
    (pts, radii)
}

fn ramp(options: &CurveOptions, t: &[f32]) -> Vec<f32> {
    t.iter()
        .map(|t| options.root_radius + (options.tip_radius - options.root_radius) * t)
        .collect()
}
