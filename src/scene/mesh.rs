//! Skin meshes: procedural sphere and plane, and glTF/GLB import.
//! A mesh is triangles with per-vertex normals; nothing here knows about fur or rays.

use std::path::Path;

use glam::{Mat3, Vec3};

use super::SceneError;

#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub indices: Vec<[u32; 3]>,
}

impl TriMesh {
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    pub fn area(&self, i: usize) -> f32 {
        let [a, b, c] = self.triangle(i);
        0.5 * (b - a).cross(c - a).length()
    }

    /// Shading normal at barycentric (u, v) of triangle i; the face normal where the
    /// interpolated one degenerates, so the result is always unit length.
    pub fn normal_at(&self, i: usize, u: f32, v: f32) -> Vec3 {
        let [ia, ib, ic] = self.indices[i];
        let n = self.normals[ia as usize] * (1.0 - u - v)
            + self.normals[ib as usize] * u
            + self.normals[ic as usize] * v;
        n.try_normalize().unwrap_or_else(|| self.face_normal(i))
    }

    pub fn face_normal(&self, i: usize) -> Vec3 {
        let [a, b, c] = self.triangle(i);
        (b - a).cross(c - a).try_normalize().unwrap_or(Vec3::Y)
    }

    /// A UV sphere with `rings` latitude bands and 2·rings longitude segments.
    pub fn sphere(center: Vec3, radius: f32, rings: u32) -> Self {
        let rings = rings.max(3);
        let segments = rings * 2;
        let mut mesh = TriMesh::default();
        for r in 0..=rings {
            let theta = std::f32::consts::PI * r as f32 / rings as f32;
            for s in 0..=segments {
                // The seam column and each pole's row repeat one point exactly (not
                // sin(2π) ≈ 1.7e-7 off), so the surface is closed: the skin's bounds
                // rely on that (accel::support).
                let phi = std::f32::consts::TAU * (s % segments) as f32 / segments as f32;
                let n = if r == 0 {
                    Vec3::Y
                } else if r == rings {
                    Vec3::NEG_Y
                } else {
                    Vec3::new(
                        theta.sin() * phi.cos(),
                        theta.cos(),
                        theta.sin() * phi.sin(),
                    )
                };
                mesh.positions.push(center + radius * n);
                mesh.normals.push(n);
            }
        }
        let row = segments + 1;
        for r in 0..rings {
            for s in 0..segments {
                let i0 = r * row + s;
                let i1 = i0 + 1;
                let i2 = i0 + row;
                let i3 = i2 + 1;
                // The pole rows would give zero-area triangles; leave them out so
                // area-weighted root placement never divides by zero.
                if r != 0 {
                    mesh.indices.push([i0, i1, i2]);
                }
                if r != rings - 1 {
                    mesh.indices.push([i1, i3, i2]);
                }
            }
        }
        mesh
    }

    /// A square in the XZ plane, normal +Y, `divisions`² quads.
    pub fn plane(center: Vec3, size: f32, divisions: u32) -> Self {
        let d = divisions.max(1);
        let mut mesh = TriMesh::default();
        for j in 0..=d {
            for i in 0..=d {
                let x = (i as f32 / d as f32 - 0.5) * size;
                let z = (j as f32 / d as f32 - 0.5) * size;
                mesh.positions.push(center + Vec3::new(x, 0.0, z));
                mesh.normals.push(Vec3::Y);
            }
        }
        let row = d + 1;
        for j in 0..d {
            for i in 0..d {
                let i0 = j * row + i;
                // Counter-clockwise seen from +Y.
                mesh.indices.push([i0, i0 + row, i0 + 1]);
                mesh.indices.push([i0 + 1, i0 + row, i0 + row + 1]);
            }
        }
        mesh
    }

    /// Loads every triangle primitive of every mesh in a glTF/GLB file, with node
    /// transforms applied, then `world_from_file` (scale, rotation, translation).
    /// A `.gltf` file's external buffers (`.bin`) are read beside it.
    pub fn load_gltf(path: &Path, world_from_file: glam::Affine3A) -> Result<Self, SceneError> {
        let shown = path.display().to_string();
        let err = |message: String| SceneError::Asset {
            path: shown.clone(),
            message,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let folder = path.parent().unwrap_or(Path::new("."));
        Self::from_gltf(&bytes, Some(folder), world_from_file).map_err(err)
    }

    /// A self-contained glTF (GLB, or .gltf with data: URIs) from memory.
    pub fn from_gltf_bytes(bytes: &[u8], world_from_file: glam::Affine3A) -> Result<Self, String> {
        Self::from_gltf(bytes, None, world_from_file)
    }

    /// `folder` is where external buffers are looked for; None refuses them.
    /// The glTF validator (gltf-json 1.4) indexes some arrays unchecked and
    /// panics on files that name missing accessors: that is caught and
    /// reported as a malformed file.
    fn from_gltf(
        bytes: &[u8],
        folder: Option<&Path>,
        world_from_file: glam::Affine3A,
    ) -> Result<Self, String> {
        crate::io::catch_reader_panic(|| Self::from_gltf_unguarded(bytes, folder, world_from_file))
            .unwrap_or_else(|| {
                Err("the glTF reader failed on this file (it is malformed: an index points past the arrays it names)".into())
            })
    }

    fn from_gltf_unguarded(
        bytes: &[u8],
        folder: Option<&Path>,
        world_from_file: glam::Affine3A,
    ) -> Result<Self, String> {
        const DRACO: &str = "KHR_draco_mesh_compression";
        let draco = || {
            format!("uses Draco mesh compression ({DRACO}), which is not supported: export it uncompressed")
        };
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| {
            // The validator refuses Draco as an unknown required extension; say why.
            if bytes.windows(DRACO.len()).any(|w| w == DRACO.as_bytes()) {
                draco()
            } else {
                format!("not a valid glTF/GLB: {}", e.to_string().replace('\n', " "))
            }
        })?;
        if let Some(ext) = gltf.extensions_required().next() {
            return Err(if ext == DRACO {
                draco()
            } else {
                format!("requires the unsupported extension {ext}")
            });
        }
        let buffers = load_buffers(&gltf, folder)?;
        let mut mesh = TriMesh::default();
        let scene = gltf
            .default_scene()
            .or_else(|| gltf.scenes().next())
            .ok_or("has no scene")?;
        for node in scene.nodes() {
            append_node(&node, glam::Mat4::IDENTITY, &buffers, &mut mesh)?;
        }
        if mesh.indices.is_empty() {
            return Err("contains no triangles".into());
        }
        mesh.transform(world_from_file);
        Ok(mesh)
    }

    /// Places a mesh read from a file: positions by `world_from_file`, normals by
    /// its inverse transpose (renormalised).
    pub fn transform(&mut self, world_from_file: glam::Affine3A) {
        let normal_from_file = Mat3::from(world_from_file.matrix3).inverse().transpose();
        for p in &mut self.positions {
            *p = world_from_file.transform_point3(*p);
        }
        for n in &mut self.normals {
            *n = (normal_from_file * *n).try_normalize().unwrap_or(Vec3::Y);
        }
    }
}

fn load_buffers(gltf: &gltf::Gltf, folder: Option<&Path>) -> Result<Vec<Vec<u8>>, String> {
    for buffer in gltf.buffers() {
        match buffer.source() {
            gltf::buffer::Source::Bin if gltf.blob.is_none() => {
                return Err("refers to a binary chunk it does not have".into());
            }
            gltf::buffer::Source::Uri(uri) if folder.is_none() && !uri.starts_with("data:") => {
                return Err(format!(
                    "refers to the external buffer '{uri}', which cannot be read from memory: load the file from disk"
                ));
            }
            _ => {}
        }
    }
    let data = gltf::import_buffers(&gltf.document, folder, gltf.blob.clone()).map_err(|e| {
        // gltf reports a missing .bin as a bare I/O error; name the buffers.
        let uris: Vec<String> = gltf
            .buffers()
            .filter_map(|b| match b.source() {
                gltf::buffer::Source::Uri(u) if !u.starts_with("data:") => Some(format!("'{u}'")),
                _ => None,
            })
            .collect();
        if uris.is_empty() {
            format!("cannot read its buffers: {e}")
        } else {
            format!("cannot read its external buffer {}: {e}", uris.join(", "))
        }
    })?;
    Ok(data.into_iter().map(|d| d.0).collect())
}

fn append_node(
    node: &gltf::Node,
    parent_from_node: glam::Mat4,
    buffers: &[Vec<u8>],
    mesh: &mut TriMesh,
) -> Result<(), String> {
    let world_from_node =
        parent_from_node * glam::Mat4::from_cols_array_2d(&node.transform().matrix());
    if let Some(m) = node.mesh() {
        let normal_from_node = Mat3::from_mat4(world_from_node).inverse().transpose();
        for (pi, prim) in m.primitives().enumerate() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let name = format!("mesh {} primitive {pi}", m.index());
            let reader = prim.reader(|b| buffers.get(b.index()).map(|v| v.as_slice()));
            let positions: Vec<Vec3> = reader
                .read_positions()
                .ok_or_else(|| format!("{name} has no POSITION attribute"))?
                .map(Vec3::from)
                .collect();
            let normals: Vec<Vec3> = reader
                .read_normals()
                .ok_or_else(|| format!("{name} has no NORMAL attribute"))?
                .map(Vec3::from)
                .collect();
            if normals.len() != positions.len() {
                return Err(format!(
                    "{name} has {} normals for {} positions",
                    normals.len(),
                    positions.len()
                ));
            }
            let indices: Vec<u32> = match reader.read_indices() {
                Some(ix) => ix.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            if !indices.len().is_multiple_of(3) {
                return Err(format!(
                    "{name} has {} indices, not a multiple of 3",
                    indices.len()
                ));
            }
            let base = mesh.positions.len() as u32;
            for &i in &indices {
                if i as usize >= positions.len() {
                    return Err(format!(
                        "{name} has index {i} past its {} vertices",
                        positions.len()
                    ));
                }
            }
            for (p, n) in positions.iter().zip(&normals) {
                let p = world_from_node.transform_point3(*p);
                if !p.is_finite() || !n.is_finite() {
                    return Err(format!("{name} has a non-finite position or normal"));
                }
                mesh.positions.push(p);
                mesh.normals
                    .push((normal_from_node * *n).try_normalize().unwrap_or(Vec3::Y));
            }
            for t in indices.chunks_exact(3) {
                mesh.indices.push([base + t[0], base + t[1], base + t[2]]);
            }
        }
    }
    for child in node.children() {
        append_node(&child, world_from_node, buffers, mesh)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_area_approaches_four_pi_r_squared() {
        let m = TriMesh::sphere(Vec3::ZERO, 2.0, 64);
        let area: f32 = (0..m.triangle_count()).map(|i| m.area(i)).sum();
        let exact = 4.0 * std::f32::consts::PI * 4.0;
        assert!((area / exact - 1.0).abs() < 2e-3, "area {area} vs {exact}");
        assert!((0..m.triangle_count()).all(|i| m.area(i) > 0.0));
    }

    #[test]
    fn plane_faces_up() {
        let m = TriMesh::plane(Vec3::ZERO, 1.0, 2);
        for i in 0..m.triangle_count() {
            assert!(m.face_normal(i).dot(Vec3::Y) > 0.999);
        }
    }
}
