//! Environment lighting seen by rays that escape: an equirectangular map, a
//! procedural sky (gradient and sun disc) or a constant colour.
//!
//! Map convention (+Y up, row 0 at the top): u = atan2(x, −z) / 2π wrapped into
//! [0, 1), v = acos(y) / π. A rotation turns the map about +Y.

use std::f32::consts::{PI, TAU};
use std::path::Path;

use glam::Vec3;

use super::SceneError;

/// The brightest texel a map keeps (a real sun is about 1e9): brighter ones
/// are clamped, so that sums over 2²⁸ texels stay finite in f32.
pub const MAX_RADIANCE: f32 = 1e20;

#[derive(Clone, Debug)]
pub struct EnvMap {
    pub width: usize,
    pub height: usize,
    /// Linear radiance, row-major, row 0 at the top.
    pub texels: Vec<Vec3>,
}

#[derive(Clone, Debug)]
pub struct Sky {
    pub zenith: Vec3,
    pub horizon: Vec3,
    pub ground: Vec3,
    pub sun_direction: Vec3,
    pub sun_cos_radius: f32,
    pub sun_radiance: Vec3,
}

#[derive(Clone, Debug)]
pub enum EnvKind {
    Map(EnvMap),
    Sky(Sky),
    Constant(Vec3),
}

#[derive(Clone, Debug)]
pub struct Environment {
    pub kind: EnvKind,
    pub intensity: f32,
    /// Rotation of the map about +Y, radians.
    pub rotation_rad: f32,
}

impl EnvMap {
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let bytes = std::fs::read(path).map_err(|e| SceneError::Asset {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_bytes(&bytes).map_err(|message| SceneError::Asset {
            path: path.display().to_string(),
            message,
        })
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<Self, String> {
        // The decoders reserve what a header claims before they read the data:
        // refuse a size that the file's bytes could not hold at deflate's
        // largest ratio (1032:1) in half floats, so a damaged header cannot
        // make them reserve gigabytes.
        let (w, h) = image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| format!("cannot decode image: {e}"))?
            .into_dimensions()
            .map_err(|e| format!("cannot decode image: {e}"))?;
        // An EXR's display window (what `into_dimensions` gives) need not be
        // its data: every part's data window and channels count.
        let raw = if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
            let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false)
                .map_err(|e| format!("cannot decode image: {e}"))?;
            meta.headers
                .iter()
                .map(|h| {
                    (h.layer_size.0 as u64)
                        .saturating_mul(h.layer_size.1 as u64)
                        .saturating_mul(h.channels.bytes_per_pixel.max(1) as u64)
                })
                .fold(0u64, u64::saturating_add)
        } else {
            (w as u64 * h as u64).saturating_mul(6)
        };
        if raw > bytes.len() as u64 * 1100 + (6 << 20) {
            return Err(format!(
                "claims {w}x{h} texels ({raw} bytes of samples) in {} bytes, more than any encoding holds: the file is damaged",
                bytes.len()
            ));
        }
        let img =
            image::load_from_memory(bytes).map_err(|e| format!("cannot decode image: {e}"))?;
        let rgb = img.into_rgb32f();
        let (w, h) = (rgb.width() as usize, rgb.height() as usize);
        if w < 2 || h < 1 {
            return Err(format!("{w}x{h} is too small for an environment map"));
        }
        let texels: Vec<Vec3> = rgb
            .pixels()
            .map(|p| {
                let v = Vec3::from(p.0);
                // Negative or non-finite texels (broken encoders) would poison every
                // estimate that sees them; clamp to black. Finite ones past
                // MAX_RADIANCE would overflow the sampling tables' sums.
                if v.is_finite() {
                    v.clamp(Vec3::ZERO, Vec3::splat(MAX_RADIANCE))
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        Ok(Self {
            width: w,
            height: h,
            texels,
        })
    }

    /// Continuous texel coordinates of a unit direction in map space.
    pub fn coords(&self, dir: Vec3) -> (f32, f32) {
        let (u, v) = direction_to_uv(dir);
        (u * self.width as f32, v * self.height as f32)
    }

    /// Bilinear lookup, wrapping in u and clamping in v.
    pub fn lookup(&self, dir: Vec3) -> Vec3 {
        let (x, y) = self.coords(dir);
        let x = x - 0.5;
        let y = (y - 0.5).clamp(0.0, (self.height - 1) as f32);
        let x0 = x.floor();
        let y0 = y.floor();
        let fx = x - x0;
        let fy = y - y0;
        let w = self.width as i64;
        // x0 lies in [−1, width − 1] for any u in [0, 1): wrap it by comparison
        // rather than by the two integer divisions of a general remainder, which
        // stays for anything else (a NaN direction reads texel 0, as before).
        let xi = x0 as i64;
        let xi0 = match xi {
            -1 => self.width - 1,
            _ if (0..w).contains(&xi) => xi as usize,
            _ => xi.rem_euclid(w) as usize,
        };
        let xi1 = if xi0 + 1 == self.width { 0 } else { xi0 + 1 };
        let yi0 = y0 as usize;
        let yi1 = (yi0 + 1).min(self.height - 1);
        let t = |xi: usize, yi: usize| self.texels[yi * self.width + xi];
        let top = t(xi0, yi0).lerp(t(xi1, yi0), fx);
        let bottom = t(xi0, yi1).lerp(t(xi1, yi1), fx);
        top.lerp(bottom, fy)
    }

    /// Mean radiance over the sphere (texels weighted by their solid angle).
    pub fn mean_radiance(&self) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let mut weight = 0.0f32;
        for row in 0..self.height {
            let theta = PI * (row as f32 + 0.5) / self.height as f32;
            let w = theta.sin();
            let mut row_sum = Vec3::ZERO;
            for col in 0..self.width {
                row_sum += self.texels[row * self.width + col];
            }
            sum += row_sum * w;
            weight += w * self.width as f32;
        }
        sum / weight.max(f32::MIN_POSITIVE)
    }
}

/// u = atan2(x, −z) / 2π in [0, 1), v = acos(y) / π in [0, 1].
pub fn direction_to_uv(dir: Vec3) -> (f32, f32) {
    let mut u = dir.x.atan2(-dir.z) / TAU;
    if u < 0.0 {
        u += 1.0;
    }
    if u >= 1.0 {
        u = 0.0;
    }
    let v = dir.y.clamp(-1.0, 1.0).acos() / PI;
    (u, v)
}

/// Inverse of [`direction_to_uv`].
pub fn uv_to_direction(u: f32, v: f32) -> Vec3 {
    let phi = u * TAU;
    let theta = v * PI;
    Vec3::new(
        theta.sin() * phi.sin(),
        theta.cos(),
        -theta.sin() * phi.cos(),
    )
}

impl Sky {
    fn radiance(&self, dir: Vec3) -> Vec3 {
        let y = dir.y;
        let base = if y >= 0.0 {
            // Smooth towards the zenith: most of the change happens near the horizon.
            self.horizon.lerp(self.zenith, y.sqrt())
        } else {
            self.horizon.lerp(self.ground, (-y).sqrt().min(1.0))
        };
        if dir.dot(self.sun_direction) >= self.sun_cos_radius {
            base + self.sun_radiance
        } else {
            base
        }
    }
}

impl Environment {
    pub fn constant(color: Vec3) -> Self {
        Self {
            kind: EnvKind::Constant(color),
            intensity: 1.0,
            rotation_rad: 0.0,
        }
    }

    /// True when every direction sees the same radiance: shading needs no lookups.
    pub fn is_constant(&self) -> bool {
        matches!(self.kind, EnvKind::Constant(_))
    }

    fn to_map_space(&self, dir: Vec3) -> Vec3 {
        if self.rotation_rad == 0.0 {
            return dir;
        }
        // The map turned by +rotation about Y: look it up at the direction turned back.
        let (s, c) = (-self.rotation_rad).sin_cos();
        Vec3::new(c * dir.x + s * dir.z, dir.y, -s * dir.x + c * dir.z)
    }

    /// Radiance arriving from world direction `dir` (unit).
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        let l = match &self.kind {
            EnvKind::Constant(c) => *c,
            EnvKind::Map(m) => m.lookup(self.to_map_space(dir)),
            EnvKind::Sky(s) => s.radiance(self.to_map_space(dir)),
        };
        l * self.intensity
    }

    /// The sky's sun disc in world space (rotation applied), sampled on its own by
    /// the environment's sampler. None for maps (found by their luminance
    /// instead), constants and a sky without a sun.
    pub fn sun_cap(&self) -> Option<super::env_sampling::SunCap> {
        let EnvKind::Sky(s) = &self.kind else {
            return None;
        };
        if s.sun_radiance.max_element() <= 0.0 || self.intensity <= 0.0 {
            return None;
        }
        // The map turned by +rotation about Y carries its sun along.
        let (sn, c) = self.rotation_rad.sin_cos();
        let d = s.sun_direction;
        let world = Vec3::new(c * d.x + sn * d.z, d.y, -sn * d.x + c * d.z);
        super::env_sampling::SunCap::new(world, s.sun_cos_radius.clamp(-1.0, 1.0).acos())
    }

    /// Mean radiance over all directions (the preview shading's ambient term).
    pub fn mean_radiance(&self) -> Vec3 {
        let l = match &self.kind {
            EnvKind::Constant(c) => *c,
            EnvKind::Map(m) => m.mean_radiance(),
            EnvKind::Sky(s) => {
                // Quadrature over the sphere; the sky is cheap to evaluate.
                let (nu, nv) = (64, 32);
                let mut sum = Vec3::ZERO;
                let mut wsum = 0.0;
                for j in 0..nv {
                    let v = (j as f32 + 0.5) / nv as f32;
                    let w = (v * PI).sin();
                    for i in 0..nu {
                        let u = (i as f32 + 0.5) / nu as f32;
                        sum += s.radiance(uv_to_direction(u, v)) * w;
                        wsum += w;
                    }
                }
                sum / wsum
            }
        };
        l * self.intensity
    }

    pub fn describe(&self) -> String {
        match &self.kind {
            EnvKind::Constant(c) => format!(
                "constant ({:.3}, {:.3}, {:.3}): no texture lookups",
                c.x, c.y, c.z
            ),
            EnvKind::Map(m) => format!("equirectangular map {}x{}", m.width, m.height),
            EnvKind::Sky(_) => "procedural sky (gradient + sun disc)".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map whose every texel holds its own (column, row), so a lookup says which
    /// texel it landed on.
    fn index_map(w: usize, h: usize) -> EnvMap {
        let mut texels = Vec::new();
        for row in 0..h {
            for col in 0..w {
                texels.push(Vec3::new(col as f32, row as f32, 0.0));
            }
        }
        EnvMap {
            width: w,
            height: h,
            texels,
        }
    }

    #[test]
    fn direction_lands_on_the_predicted_texel() {
        let (w, h) = (64usize, 32usize);
        let map = index_map(w, h);
        // Texel centres, mapped to directions by the convention written out by hand.
        for &(col, row) in &[
            (0usize, 0usize),
            (16, 8),
            (32, 16),
            (47, 20),
            (63, 31),
            (5, 30),
        ] {
            let u = (col as f32 + 0.5) / w as f32;
            let v = (row as f32 + 0.5) / h as f32;
            let phi = u * TAU;
            let theta = v * PI;
            // u = atan2(x, −z)/2π ⇒ x = sin φ, −z = cos φ.
            let dir = Vec3::new(
                theta.sin() * phi.sin(),
                theta.cos(),
                -theta.sin() * phi.cos(),
            );
            let (x, y) = map.coords(dir);
            assert_eq!(
                (x.floor() as usize, y.floor() as usize),
                (col, row),
                "dir {dir}"
            );
        }
        // Named directions: −Z is u = 0 (left edge), +X is a quarter across, +Z is the
        // middle, +Y the top row, −Y the bottom.
        assert!(map.coords(Vec3::new(1e-4, 0.0, -1.0).normalize()).0 < 0.1);
        assert!((map.coords(Vec3::X).0 - 16.0).abs() < 1e-3);
        assert!((map.coords(Vec3::Z).0 - 32.0).abs() < 1e-3);
        assert!(map.coords(Vec3::Y).1 < 1e-3);
        assert!((map.coords(Vec3::NEG_Y).1 - 32.0).abs() < 1e-3);
    }

    #[test]
    fn uv_round_trip() {
        for &(u, v) in &[(0.1f32, 0.2f32), (0.7, 0.9), (0.5, 0.5), (0.99, 0.01)] {
            let (u2, v2) = direction_to_uv(uv_to_direction(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
        }
    }

    #[test]
    fn rotation_turns_the_map_about_y() {
        let env = Environment {
            kind: EnvKind::Map(index_map(64, 32)),
            intensity: 1.0,
            rotation_rad: PI / 2.0,
        };
        // Turned by +90° about +Y, the map's +Z (u = 1/2) now lies at +X.
        let unrotated = Environment {
            rotation_rad: 0.0,
            ..env.clone()
        };
        assert_eq!(env.radiance(Vec3::X), unrotated.radiance(Vec3::Z));
        assert!((env.radiance(Vec3::X).x - 31.5).abs() < 1e-3);
    }

    #[test]
    fn mean_of_a_uniform_map_is_its_value() {
        let map = EnvMap {
            width: 8,
            height: 4,
            texels: vec![Vec3::splat(2.5); 32],
        };
        assert!((map.mean_radiance() - Vec3::splat(2.5)).abs().max_element() < 1e-5);
    }

    #[test]
    fn shipped_exr_decodes() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/studio.exr");
        let map = EnvMap::load(&path).unwrap();
        assert_eq!((map.width, map.height), (512, 256));
        assert!(map.mean_radiance().max_element() > 0.0);
        assert!(map.texels.iter().all(|t| t.is_finite()));
    }
}
