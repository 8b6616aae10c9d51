//! Cem Yuksel's .hair format: a 128-byte header, then optional arrays of segment
//! counts (u16 per strand), points (3×f32), thickness (f32), transparency (f32) and
//! colour (3×f32) per point, all little-endian.
//!
//! furgather writes segments, points, thickness (= 2 × radius, a diameter) and
//! colour. The format has no root normals, so on reading N_O is the direction of
//! each strand's first segment (grown fur starts along its skin normal).

use std::path::Path;

use glam::Vec3;

use super::fur::Fur;
use super::SceneError;

const HAS_SEGMENTS: u32 = 1;
const HAS_POINTS: u32 = 2;
const HAS_THICKNESS: u32 = 4;
const HAS_TRANSPARENCY: u32 = 8;
const HAS_COLOR: u32 = 16;
const HEADER_BYTES: usize = 128;
/// Refuse headers that would allocate absurd amounts before the size check runs.
const MAX_POINTS: u64 = 1 << 28;

pub fn encode(fur: &Fur) -> Result<Vec<u8>, String> {
    let strands = fur.strand_count();
    let mut out = Vec::with_capacity(HEADER_BYTES + strands * 2 + fur.points.len() * 28);
    out.extend_from_slice(b"HAIR");
    out.extend_from_slice(&(strands as u32).to_le_bytes());
    out.extend_from_slice(&(fur.points.len() as u32).to_le_bytes());
    out.extend_from_slice(&(HAS_SEGMENTS | HAS_POINTS | HAS_THICKNESS | HAS_COLOR).to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes()); // default segments (unused: array present)
    out.extend_from_slice(&1.0f32.to_le_bytes()); // default thickness
    out.extend_from_slice(&0.0f32.to_le_bytes()); // default transparency
    for _ in 0..3 {
        out.extend_from_slice(&1.0f32.to_le_bytes()); // default colour
    }
    let mut info = [0u8; 88];
    let text = b"furgather";
    info[..text.len()].copy_from_slice(text);
    out.extend_from_slice(&info);
    debug_assert_eq!(out.len(), HEADER_BYTES);
    for s in 0..strands {
        let segments = fur.point_range(s).len() - 1;
        let segments = u16::try_from(segments).map_err(|_| {
            format!("strand {s} has {segments} segments; the .hair format allows at most 65535")
        })?;
        out.extend_from_slice(&segments.to_le_bytes());
    }
    for p in &fur.points {
        for c in p.to_array() {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    for r in &fur.radii {
        out.extend_from_slice(&(2.0 * r).to_le_bytes());
    }
    for s in 0..strands {
        for _ in fur.point_range(s) {
            for c in fur.colors[s].to_array() {
                out.extend_from_slice(&c.to_le_bytes());
            }
        }
    }
    Ok(out)
}

pub fn write(path: &Path, fur: &Fur) -> Result<(), SceneError> {
    let err = |message: String| SceneError::Asset {
        path: path.display().to_string(),
        message,
    };
    let bytes = encode(fur).map_err(err)?;
    crate::io::write_atomically(path, &bytes).map_err(|e| err(e.to_string()))
}

pub fn read(path: &Path) -> Result<Fur, SceneError> {
    let err = |message: String| SceneError::Asset {
        path: path.display().to_string(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
    decode(&bytes).map_err(err)
}

struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                format!(
                    "file ends after {} bytes, inside the {what} (needs {} more)",
                    self.bytes.len(),
                    self.at + n - self.bytes.len()
                )
            })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32(&mut self, what: &str) -> Result<f32, String> {
        Ok(f32::from_bits(self.u32(what)?))
    }
    fn vec3(&mut self, what: &str) -> Result<Vec3, String> {
        Ok(Vec3::new(self.f32(what)?, self.f32(what)?, self.f32(what)?))
    }
}

pub fn decode(bytes: &[u8]) -> Result<Fur, String> {
    let mut c = Cursor { bytes, at: 0 };
    if c.take(4, "header")? != b"HAIR" {
        return Err("does not start with the HAIR signature".into());
    }
    let strands = c.u32("header")? as u64;
    let points = c.u32("header")? as u64;
    let flags = c.u32("header")?;
    let default_segments = c.u32("header")?;
    let default_thickness = c.f32("header")?;
    let _default_transparency = c.f32("header")?;
    let default_color = c.vec3("header")?;
    c.take(88, "header")?;
    if flags & HAS_POINTS == 0 {
        return Err("header says the file has no points array".into());
    }
    if points > MAX_POINTS || strands > MAX_POINTS {
        return Err(format!("header says {strands} strands and {points} points: more than this reader accepts ({MAX_POINTS})"));
    }
    // The arrays the header announces fix the file's length: check it before
    // allocating anything, so a short file cannot make the reader reserve
    // what its header claims.
    let per_point = 12
        + if flags & HAS_THICKNESS != 0 { 4 } else { 0 }
        + if flags & HAS_TRANSPARENCY != 0 { 4 } else { 0 }
        + if flags & HAS_COLOR != 0 { 12 } else { 0 };
    let expected = 128
        + points * per_point
        + if flags & HAS_SEGMENTS != 0 {
            strands * 2
        } else {
            0
        };
    if bytes.len() as u64 != expected {
        return Err(format!(
            "is {} bytes, but its header's {strands} strands and {points} points need {expected}",
            bytes.len()
        ));
    }
    if flags & HAS_SEGMENTS == 0 && strands * (default_segments as u64 + 1) != points {
        return Err(format!(
            "header says {points} points but {strands} strands of {default_segments} segments need {}",
            strands * (default_segments as u64 + 1)
        ));
    }
    let segments: Vec<u64> = if flags & HAS_SEGMENTS != 0 {
        let raw = c.take(strands as usize * 2, "segments array")?;
        raw.chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]) as u64)
            .collect()
    } else {
        vec![default_segments as u64; strands as usize]
    };
    let implied: u64 = segments.iter().map(|s| s + 1).sum();
    if implied != points {
        return Err(format!(
            "header says {points} points but the segment counts of its {strands} strands need {implied}"
        ));
    }
    if let Some(s) = segments.iter().position(|&s| s == 0) {
        return Err(format!("strand {s} has no segments"));
    }
    let n = points as usize;
    let mut pts = Vec::with_capacity(n);
    for _ in 0..n {
        let p = c.vec3("points array")?;
        if !p.is_finite() {
            return Err(format!("point {} is not finite", pts.len()));
        }
        pts.push(p);
    }
    let thickness: Vec<f32> = if flags & HAS_THICKNESS != 0 {
        (0..n)
            .map(|_| c.f32("thickness array"))
            .collect::<Result<_, _>>()?
    } else {
        vec![default_thickness; n]
    };
    if let Some(i) = thickness.iter().position(|t| !t.is_finite() || *t < 0.0) {
        return Err(format!(
            "thickness of point {i} is {}: must be finite and >= 0",
            thickness[i]
        ));
    }
    if flags & HAS_TRANSPARENCY != 0 {
        c.take(n * 4, "transparency array")?;
    }
    let colors: Vec<Vec3> = if flags & HAS_COLOR != 0 {
        (0..n)
            .map(|_| c.vec3("colour array"))
            .collect::<Result<_, _>>()?
    } else {
        vec![default_color; n]
    };
    if c.at != bytes.len() {
        return Err(format!(
            "{} bytes follow the last array",
            bytes.len() - c.at
        ));
    }
    let mut list = Vec::with_capacity(strands as usize);
    let mut start = 0usize;
    for &s in &segments {
        let end = start + s as usize + 1;
        let p = pts[start..end].to_vec();
        let radii = thickness[start..end].iter().map(|t| 0.5 * t).collect();
        let first = p[1] - p[0];
        let root_normal = first.try_normalize().unwrap_or(Vec3::Y);
        list.push((p, radii, root_normal, colors[start]));
        start = end;
    }
    Ok(Fur::from_polylines(list))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::mesh::TriMesh;

    fn sample_fur() -> Fur {
        let skin = TriMesh::sphere(Vec3::ZERO, 1.0, 16);
        Fur::grow(&skin, &crate::scene::fur::tests::params(300))
    }

    #[test]
    fn round_trip_is_exact() {
        let fur = sample_fur();
        let back = decode(&encode(&fur).unwrap()).unwrap();
        assert_eq!(back.first_point, fur.first_point);
        assert_eq!(back.points, fur.points);
        assert_eq!(back.radii, fur.radii);
        assert_eq!(back.colors, fur.colors);
        assert_eq!(back.arc_t, fur.arc_t);
        // N_O is re-derived from the first segment; it stays close to the skin normal.
        for (a, b) in back.root_normals.iter().zip(&fur.root_normals) {
            assert!(a.dot(*b) > 0.9);
        }
        // A second trip is the identity on everything, normals included.
        let again = decode(&encode(&back).unwrap()).unwrap();
        assert_eq!(again, back);
    }

    #[test]
    fn truncated_file_is_an_error_at_every_length() {
        let bytes = encode(&sample_fur()).unwrap();
        for cut in [
            0,
            3,
            4,
            60,
            127,
            128,
            129,
            700,
            bytes.len() / 2,
            bytes.len() - 1,
        ] {
            let e = decode(&bytes[..cut]).unwrap_err();
            assert!(!e.contains('\n'), "one line: {e}");
        }
    }

    #[test]
    fn inconsistent_header_is_an_error() {
        let mut bytes = encode(&sample_fur()).unwrap();
        bytes[8..12].copy_from_slice(&12345u32.to_le_bytes());
        let e = decode(&bytes).unwrap_err();
        assert!(e.contains("12345 points"), "{e}");
        let mut bytes = encode(&sample_fur()).unwrap();
        bytes[0] = b'X';
        assert!(decode(&bytes).unwrap_err().contains("signature"));
        let mut bytes = encode(&sample_fur()).unwrap();
        bytes.push(0);
        let e = decode(&bytes).unwrap_err();
        assert!(e.contains("bytes") && e.contains("need"), "{e}");
        // A bare header that claims 2²⁷ strands of default segments is refused
        // by its length, before anything of that size is reserved.
        let mut header = encode(&sample_fur()).unwrap()[..128].to_vec();
        header[4..8].copy_from_slice(&(1u32 << 27).to_le_bytes());
        header[8..12].copy_from_slice(&(1u32 << 28).to_le_bytes());
        header[12..16].copy_from_slice(&2u32.to_le_bytes()); // points only
        header[16..20].copy_from_slice(&1u32.to_le_bytes());
        let e = decode(&header).unwrap_err();
        assert!(e.contains("128 bytes"), "{e}");
        let mut bytes = encode(&sample_fur()).unwrap();
        bytes[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(decode(&bytes).is_err());
    }

    #[test]
    fn non_finite_point_is_refused() {
        let mut fur = sample_fur();
        fur.points[7].y = f32::NAN;
        let e = decode(&encode(&fur).unwrap()).unwrap_err();
        assert!(e.contains("point 7"), "{e}");
    }
}
