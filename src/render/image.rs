//! Linear float images, tone mapping to 8-bit sRGB, and PNG/EXR files written
//! atomically.

use std::path::Path;

use glam::Vec3;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    /// Linear RGB, row-major, row 0 at the top.
    pub pixels: Vec<Vec3>,
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct OutputError {
    pub path: String,
    pub message: String,
}

/// sRGB transfer function of a linear value in [0, 1].
pub fn srgb_encode(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// The 8-bit code of a linear value: round(255 · srgb_encode(x)).
fn srgb_code(x: f32) -> u8 {
    (srgb_encode(x) * 255.0 + 0.5) as u8
}

/// For each code c ≥ 1, the least linear value in [0, 1] whose code is at least c,
/// found by bisection on the f32 values themselves (non-negative floats order like
/// their bits), so looking a value up in it gives exactly `srgb_code`'s answer
/// without a `powf` per channel.
fn srgb_thresholds() -> &'static [f32; 255] {
    static TABLE: std::sync::OnceLock<[f32; 255]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut table = [0.0f32; 255];
        for (k, slot) in table.iter_mut().enumerate() {
            let c = k as u8 + 1;
            let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if srgb_code(f32::from_bits(mid)) >= c {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *slot = f32::from_bits(lo);
        }
        table
    })
}

impl Image {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            pixels: vec![Vec3::ZERO; (width * height) as usize],
        }
    }

    /// 8-bit sRGB after scaling by 2^exposure (non-finite values show as magenta so
    /// they can never hide in a picture).
    pub fn to_srgb8(&self, exposure_stops: f32, encode: bool) -> Vec<u8> {
        self.to_8bit::<3>(exposure_stops, encode)
    }

    /// As `to_srgb8`, with an opaque alpha byte after each pixel (a UI texture).
    pub fn to_srgba8(&self, exposure_stops: f32, encode: bool) -> Vec<u8> {
        self.to_8bit::<4>(exposure_stops, encode)
    }

    /// `N` bytes per pixel: the three channels, then 255 (alpha) if N is 4. In
    /// parallel: the viewer encodes a full image after every change.
    fn to_8bit<const N: usize>(&self, exposure_stops: f32, encode: bool) -> Vec<u8> {
        use rayon::prelude::*;
        let scale = exposure_stops.exp2();
        let thresholds = srgb_thresholds();
        let mut out = vec![255u8; self.pixels.len() * N];
        out.par_chunks_mut(N)
            .zip(self.pixels.par_iter())
            .with_min_len(4096)
            .for_each(|(bytes, p)| {
                let c = if p.is_finite() {
                    *p * scale
                } else {
                    Vec3::new(1.0, 0.0, 1.0)
                };
                for (byte, v) in bytes.iter_mut().zip(c.to_array()) {
                    let v = v.clamp(0.0, 1.0);
                    *byte = if encode {
                        thresholds.partition_point(|&t| t <= v) as u8
                    } else {
                        (v * 255.0 + 0.5) as u8
                    };
                }
            });
        out
    }

    pub fn save_png(
        &self,
        path: &Path,
        exposure_stops: f32,
        encode_srgb: bool,
    ) -> Result<(), OutputError> {
        let rgb = self.to_srgb8(exposure_stops, encode_srgb);
        crate::io::write_png(path, self.width, self.height, 3, &rgb).map_err(|e| err(path, e))
    }

    pub fn save_exr(&self, path: &Path) -> Result<(), OutputError> {
        let raw: Vec<f32> = self.pixels.iter().flat_map(|p| p.to_array()).collect();
        let buf = image::Rgb32FImage::from_raw(self.width, self.height, raw)
            .ok_or_else(|| err(path, "image size does not match its pixels".into()))?;
        let mut bytes = std::io::Cursor::new(Vec::new());
        buf.write_to(&mut bytes, image::ImageFormat::OpenExr)
            .map_err(|e| err(path, e.to_string()))?;
        crate::io::write_atomically(path, bytes.get_ref()).map_err(|e| err(path, e.to_string()))
    }

    /// The pixel-wise mean of two images of one size (two halves of a reference).
    pub fn mean_of(a: &Image, b: &Image) -> Image {
        Image {
            width: a.width,
            height: a.height,
            pixels: a
                .pixels
                .iter()
                .zip(&b.pixels)
                .map(|(a, b)| 0.5 * (*a + *b))
                .collect(),
        }
    }

    pub fn mean(&self) -> Vec3 {
        let sum: glam::DVec3 = self.pixels.iter().map(|p| p.as_dvec3()).sum();
        (sum / self.pixels.len().max(1) as f64).as_vec3()
    }

    /// Enlarged `factor` times to `width` × `height`, interpolating bilinearly
    /// between pixel centres (and holding the edge pixels beyond the outer
    /// centres): a coarse preview reads as a soft image, not as blocks.
    pub fn enlarged(&self, factor: u32, width: u32, height: u32) -> Image {
        let mut out = Image::new(width, height);
        if self.width == 0 || self.height == 0 || factor == 0 {
            return out;
        }
        // Output pixel centre x + ½ lies at (x + ½)/factor in source pixels, so
        // between source centres i and i + 1 at t = (x + ½)/factor − ½ − i.
        let axis = |x: u32, n: u32| {
            let s = ((x as f32 + 0.5) / factor as f32 - 0.5).clamp(0.0, (n - 1) as f32);
            let i = (s as u32).min(n - 1);
            (i, (i + 1).min(n - 1), s - i as f32)
        };
        for y in 0..height {
            let (y0, y1, ty) = axis(y, self.height);
            for x in 0..width {
                let (x0, x1, tx) = axis(x, self.width);
                let at = |x: u32, y: u32| self.pixels[(y * self.width + x) as usize];
                let top = at(x0, y0).lerp(at(x1, y0), tx);
                let bottom = at(x0, y1).lerp(at(x1, y1), tx);
                out.pixels[(y * width + x) as usize] = top.lerp(bottom, ty);
            }
        }
        out
    }
}

/// A running sum of images in f64, so the mean of a thousand frames does not drift.
#[derive(Clone, Debug, Default)]
pub struct ImageSum {
    sum: Vec<glam::DVec3>,
    width: u32,
    height: u32,
    count: u32,
}

impl ImageSum {
    /// Adds a frame; a frame of another size starts the sum over from it.
    pub fn add(&mut self, img: &Image) {
        if self.sum.len() != img.pixels.len() {
            self.sum = vec![glam::DVec3::ZERO; img.pixels.len()];
            (self.width, self.height, self.count) = (img.width, img.height, 0);
        }
        for (s, p) in self.sum.iter_mut().zip(&img.pixels) {
            *s += p.as_dvec3();
        }
        self.count += 1;
    }

    /// The mean of the frames added (black before any).
    pub fn mean(&self) -> Image {
        let n = self.count.max(1) as f64;
        Image {
            width: self.width,
            height: self.height,
            pixels: self.sum.iter().map(|s| (*s / n).as_vec3()).collect(),
        }
    }
}

fn err(path: &Path, message: String) -> OutputError {
    OutputError {
        path: path.display().to_string(),
        message,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_sum_means_its_frames_and_restarts_on_a_new_size() {
        let mut sum = ImageSum::default();
        for v in [1.0, 2.0, 6.0] {
            let mut img = Image::new(2, 1);
            img.pixels.fill(Vec3::splat(v));
            sum.add(&img);
        }
        assert_eq!(sum.mean().pixels, vec![Vec3::splat(3.0); 2]);
        let mut other = Image::new(1, 1);
        other.pixels[0] = Vec3::ONE;
        sum.add(&other);
        assert_eq!((sum.mean().width, sum.mean().pixels), (1, vec![Vec3::ONE]));
        let halves = Image::mean_of(&sum.mean(), &Image::new(1, 1));
        assert_eq!(halves.pixels, vec![Vec3::splat(0.5)]);
    }

    #[test]
    fn exr_round_trip_keeps_linear_floats() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.exr");
        let mut img = Image::new(3, 2);
        img.pixels[0] = Vec3::new(0.25, 7.5, 1234.0);
        img.pixels[5] = Vec3::new(1e-4, 0.0, 2.0);
        img.save_exr(&path).unwrap();
        let back = image::open(&path).unwrap().into_rgb32f();
        assert_eq!(back.get_pixel(0, 0).0, [0.25, 7.5, 1234.0]);
        assert_eq!(back.get_pixel(2, 1).0, [1e-4, 0.0, 2.0]);
    }

    #[test]
    fn rgba_bytes_are_the_rgb_bytes_with_opaque_alpha() {
        let mut img = Image::new(37, 5);
        for (k, p) in img.pixels.iter_mut().enumerate() {
            *p = Vec3::new(k as f32 / 185.0, 0.5, 2.0);
        }
        img.pixels[3] = Vec3::new(f32::NAN, 0.0, 0.0);
        for encode in [true, false] {
            let rgb = img.to_srgb8(0.5, encode);
            let rgba = img.to_srgba8(0.5, encode);
            assert_eq!(rgba.len(), 4 * img.pixels.len());
            for (c3, c4) in rgb.chunks_exact(3).zip(rgba.chunks_exact(4)) {
                assert_eq!(c3, &c4[..3]);
                assert_eq!(c4[3], 255);
            }
        }
    }

    #[test]
    fn srgb_encoding_hits_its_anchor_points() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.4614).abs() < 1e-3);
    }

    #[test]
    fn srgb_table_gives_the_formulas_code() {
        // Random values, values crowded near black, and both sides of every threshold.
        let mut rng = crate::rng::Rng::new(3);
        let t = srgb_thresholds();
        for k in 0..200_000 {
            let x = if k % 2 == 0 {
                rng.next_f32()
            } else {
                rng.next_f32().powi(6)
            };
            assert_eq!(
                t.partition_point(|&b| b <= x) as u8,
                srgb_code(x),
                "x = {x}"
            );
        }
        for &b in t.iter() {
            let below = f32::from_bits(b.to_bits() - 1);
            assert_eq!(srgb_code(b), t.partition_point(|&c| c <= b) as u8);
            assert_eq!(srgb_code(below), t.partition_point(|&c| c <= below) as u8);
        }
    }

    #[test]
    fn an_enlarged_image_interpolates_between_pixel_centres() {
        let small = Image {
            width: 2,
            height: 1,
            pixels: vec![Vec3::ZERO, Vec3::splat(4.0)],
        };
        let big = small.enlarged(4, 8, 3);
        assert_eq!((big.width, big.height), (8, 3));
        // Source centres at output x = 1.5 and 5.5: held outside, linear between.
        let row: Vec<f32> = (0..8).map(|x| big.pixels[x].x).collect();
        assert_eq!(row, [0.0, 0.0, 0.5, 1.5, 2.5, 3.5, 4.0, 4.0]);
        assert!(big.pixels.chunks(8).all(|r| r == &big.pixels[..8]));
        // A constant image stays constant, for any factor and crop.
        let flat = Image {
            width: 3,
            height: 2,
            pixels: vec![Vec3::splat(0.7); 6],
        };
        let e = flat.enlarged(3, 8, 5);
        assert!(e.pixels.iter().all(|&p| p == Vec3::splat(0.7)));
    }
}
