//! Image error metrics shared by tests, the benchmark and (later) the report and the
//! viewer's live estimate.

use super::image::Image;

/// Rec. 709 luminance.
pub fn luminance(c: glam::Vec3) -> f64 {
    0.2126 * c.x as f64 + 0.7152 * c.y as f64 + 0.0722 * c.z as f64
}

/// Relative RMSE of luminance over the pixels where `mask` is true:
/// sqrt(Σ (x − r)² / Σ r²).
pub fn relative_rmse(image: &Image, reference: &Image, mask: impl Fn(usize) -> bool) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for (i, (x, r)) in image.pixels.iter().zip(&reference.pixels).enumerate() {
        if mask(i) {
            let (lx, lr) = (luminance(*x), luminance(*r));
            num += (lx - lr) * (lx - lr);
            den += lr * lr;
        }
    }
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        0.0
    }
}

/// How far a mode's converged image lies from a reference's, with both images'
/// noise taken out: from two independent renders of each (a₁, a₂ and b₁, b₂),
/// E[(a₁ − b₁)(a₂ − b₂)] = (a − b)², the squared bias alone, and E[b₁ b₂] = b².
/// Each figure is sqrt(Σ (a₁ − b₁)(a₂ − b₂) / Σ b₁ b₂) of luminance, over
/// covered pixels, or over the means of blocks of k × k pixels (those with at
/// least half their pixels covered), so strand-scale error and regional error
/// are told apart.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Fidelity {
    pub pixel: f64,
    pub block8: f64,
    pub block16: f64,
    /// Σ(a₁ + a₂) / Σ(b₁ + b₂) over covered pixels.
    pub mean_ratio: f64,
}

impl Fidelity {
    pub fn measure(a: [&Image; 2], b: [&Image; 2], mask: impl Fn(usize) -> bool) -> Self {
        let lum = |img: &Image| -> Vec<f64> { img.pixels.iter().map(|p| luminance(*p)).collect() };
        let (a1, a2, b1, b2) = (lum(a[0]), lum(a[1]), lum(b[0]), lum(b[1]));
        let covered: Vec<bool> = (0..a1.len()).map(&mask).collect();
        let (w, h) = (a[0].width as usize, a[0].height as usize);
        let at = |k: usize| debiased_block_rmse([&a1, &a2, &b1, &b2], &covered, w, h, k);
        let (mut sa, mut sb) = (0.0f64, 0.0f64);
        for i in (0..a1.len()).filter(|&i| covered[i]) {
            sa += a1[i] + a2[i];
            sb += b1[i] + b2[i];
        }
        Self {
            pixel: at(1),
            block8: at(8),
            block16: at(16),
            mean_ratio: if sb > 0.0 { sa / sb } else { 0.0 },
        }
    }
}

/// sqrt(Σ (a₁ − b₁)(a₂ − b₂) / Σ b₁ b₂) over k × k block means (0 where the
/// noise outweighs the bias so the sum goes negative).
fn debiased_block_rmse(
    [a1, a2, b1, b2]: [&[f64]; 4],
    covered: &[bool],
    width: usize,
    height: usize,
    k: usize,
) -> f64 {
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for by in (0..height).step_by(k) {
        for bx in (0..width).step_by(k) {
            let (mut m, mut n, mut total) = ([0.0f64; 4], 0usize, 0usize);
            for y in by..(by + k).min(height) {
                for x in bx..(bx + k).min(width) {
                    total += 1;
                    let i = y * width + x;
                    if covered[i] {
                        n += 1;
                        for (s, img) in m.iter_mut().zip([a1, a2, b1, b2]) {
                            *s += img[i];
                        }
                    }
                }
            }
            if n == 0 || 2 * n < total {
                continue;
            }
            let m = m.map(|s| s / n as f64);
            num += (m[0] - m[2]) * (m[1] - m[3]);
            den += m[2] * m[3];
        }
    }
    if den > 0.0 {
        (num.max(0.0) / den).sqrt()
    } else {
        0.0
    }
}

/// The ratio a / b of block means (each image the mean of its two halves) as a
/// picture: white where they agree, red where `a` is brighter, blue where
/// darker, full colour at ±`full_scale` (e.g. 0.3 for ±30%); black where a block
/// is not covered.
pub fn ratio_map(
    a: &Image,
    b: &Image,
    mask: impl Fn(usize) -> bool,
    k: usize,
    full_scale: f64,
) -> Image {
    let (w, h) = (a.width as usize, a.height as usize);
    let mut out = Image::new(a.width, a.height);
    for by in (0..h).step_by(k) {
        for bx in (0..w).step_by(k) {
            let (mut sa, mut sb, mut n, mut total) = (0.0f64, 0.0f64, 0usize, 0usize);
            for y in by..(by + k).min(h) {
                for x in bx..(bx + k).min(w) {
                    total += 1;
                    let i = y * w + x;
                    if mask(i) {
                        n += 1;
                        sa += luminance(a.pixels[i]);
                        sb += luminance(b.pixels[i]);
                    }
                }
            }
            let colour = if n == 0 || 2 * n < total || sb.is_nan() || sb <= 0.0 {
                glam::Vec3::ZERO
            } else {
                let f = ((sa / sb - 1.0) / full_scale).clamp(-1.0, 1.0) as f32;
                if f >= 0.0 {
                    glam::Vec3::new(1.0, 1.0 - f, 1.0 - f)
                } else {
                    glam::Vec3::new(1.0 + f, 1.0 + f, 1.0)
                }
            };
            for y in by..(by + k).min(h) {
                for x in bx..(bx + k).min(w) {
                    out.pixels[y * w + x] = colour;
                }
            }
        }
    }
    out
}

/// Relative MSE of luminance over `mask`: the mean of (x − r)² / (r² + ε), with
/// ε = 0.01 so dark pixels do not dominate (the usual relMSE of the denoising
/// literature).
pub fn relative_mse(image: &Image, reference: &Image, mask: impl Fn(usize) -> bool) -> f64 {
    let (mut sum, mut n) = (0.0f64, 0usize);
    for (i, (x, r)) in image.pixels.iter().zip(&reference.pixels).enumerate() {
        if mask(i) {
            let (lx, lr) = (luminance(*x), luminance(*r));
            sum += (lx - lr) * (lx - lr) / (lr * lr + 0.01);
            n += 1;
        }
    }
    if n > 0 {
        sum / n as f64
    } else {
        0.0
    }
}

/// The render's own error estimate, from the spread of its passes: pass k's own
/// estimate is k·I_k − (k − 1)·I_(k−1) (exact for plain means, and close for the
/// self-normalised sums), and the variance of the mean of n passes is the sample
/// variance over n. The figure is the same relative RMSE as `relative_rmse`, with
/// the expected squared error in the numerator, over the same kind of mask.
#[derive(Clone, Debug, Default)]
pub struct PassVariance {
    previous: Vec<f64>,
    previous_passes: u32,
    mean: Vec<f64>,
    m2: Vec<f64>,
    n: u32,
}

impl PassVariance {
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Feeds the image after `passes` passes. Images that are not exactly one pass
    /// after the last (a restart, a catch-up) start the estimate over from there.
    pub fn add(&mut self, image: &Image, passes: u32) {
        let lum: Vec<f64> = image.pixels.iter().map(|p| luminance(*p)).collect();
        let follows = passes == self.previous_passes + 1 && self.previous.len() == lum.len();
        if passes == 1 || follows {
            let k = passes as f64;
            if self.mean.len() != lum.len() {
                self.mean = vec![0.0; lum.len()];
                self.m2 = vec![0.0; lum.len()];
                self.n = 0;
            }
            self.n += 1;
            let n = self.n as f64;
            for (i, l) in lum.iter().enumerate() {
                let prev = if passes == 1 { 0.0 } else { self.previous[i] };
                let x = k * l - (k - 1.0) * prev;
                let d = x - self.mean[i];
                self.mean[i] += d / n;
                self.m2[i] += d * (x - self.mean[i]);
            }
        } else {
            self.mean.clear();
            self.m2.clear();
            self.n = 0;
        }
        self.previous = lum;
        self.previous_passes = passes;
    }

    /// Estimated rRMSE of the current image over pixels where `mask` holds; None
    /// until two consecutive passes have been seen.
    pub fn relative_error(&self, mask: impl Fn(usize) -> bool) -> Option<f64> {
        if self.n < 2 {
            return None;
        }
        let n = self.n as f64;
        let (mut num, mut den) = (0.0f64, 0.0f64);
        for (i, (m, v)) in self.mean.iter().zip(&self.m2).enumerate() {
            if mask(i) {
                num += v / (n - 1.0) / n;
                den += m * m;
            }
        }
        (den > 0.0).then(|| (num / den).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    #[test]
    fn rmse_of_a_scaled_image_is_the_scale_error() {
        let mut r = Image::new(4, 1);
        r.pixels = vec![
            Vec3::ONE,
            Vec3::splat(2.0),
            Vec3::splat(3.0),
            Vec3::splat(4.0),
        ];
        let mut x = r.clone();
        for p in &mut x.pixels {
            *p *= 1.1;
        }
        assert!((relative_rmse(&x, &r, |_| true) - 0.1).abs() < 1e-6);
        assert_eq!(relative_rmse(&r, &r, |_| true), 0.0);
        // relMSE of a 10% error on luminance l is 0.01·l²/(l² + 0.01), per pixel.
        let expected: f64 = [1.0f64, 2.0, 3.0, 4.0]
            .iter()
            .map(|l| 0.01 * l * l / (l * l + 0.01))
            .sum::<f64>()
            / 4.0;
        assert!((relative_mse(&x, &r, |_| true) - expected).abs() < 1e-6);
        assert_eq!(relative_mse(&r, &r, |_| true), 0.0);
    }

    /// Independent noise on both sides must not show as bias: a mode equal to
    /// the reference reads ~0 however noisy, and a mode 10% brighter reads 0.1
    /// at every scale with a mean ratio of 1.1.
    #[test]
    fn fidelity_takes_the_noise_out_and_keeps_the_bias() {
        let (w, h) = (64u32, 48u32);
        let mut rng = crate::rng::Rng::for_item(3, 1, 4, 1);
        let truth: Vec<f32> = (0..w * h)
            .map(|i| 0.5 + 0.4 * ((i % 97) as f32 / 97.0))
            .collect();
        let mut noisy = |scale: f32| {
            let mut img = Image::new(w, h);
            for (p, t) in img.pixels.iter_mut().zip(&truth) {
                // Noise of 20% per pixel.
                let n = 1.0 + 0.2 * 3f32.sqrt() * (2.0 * rng.next_f32() - 1.0);
                *p = Vec3::splat(t * scale * n);
            }
            img
        };
        let (b1, b2, a1, a2) = (noisy(1.0), noisy(1.0), noisy(1.0), noisy(1.0));
        let same = Fidelity::measure([&a1, &a2], [&b1, &b2], |_| true);
        // Σ of 3072 products of independent 20%-noises about 0: its spread,
        // relative to Σ b², is about 0.2²·sqrt(2/3072) ≈ 1e-3, so the rRMSE
        // estimate stays below sqrt(5e-3) ≈ 0.07 at 5σ.
        assert!(same.pixel < 0.07, "{same:?}");
        assert!((same.mean_ratio - 1.0).abs() < 0.01);
        let (c1, c2) = (noisy(1.1), noisy(1.1));
        let bright = Fidelity::measure([&c1, &c2], [&b1, &b2], |_| true);
        for e in [bright.pixel, bright.block8, bright.block16] {
            assert!((e - 0.1).abs() < 0.02, "{bright:?}");
        }
        assert!((bright.mean_ratio - 1.1).abs() < 0.01);
        // Against the plain rRMSE, which keeps the noise of both.
        assert!(relative_rmse(&c1, &b1, |_| true) > 0.25);
    }

    /// Passes whose pixels are i.i.d. with known variance: the estimate must match
    /// the true rRMSE of the running mean within its own sampling spread.
    #[test]
    fn pass_variance_estimates_the_error_of_the_mean() {
        let mut rng = crate::rng::Rng::for_item(7, 1, 2, 3);
        let (pixels, passes) = (4000, 16);
        let sigma = 0.3f64;
        let mut est = PassVariance::default();
        let mut sum = vec![0.0f64; pixels];
        for k in 1..=passes {
            for s in sum.iter_mut() {
                // Uniform noise of standard deviation σ about 1.
                *s += 1.0 + sigma * 3f64.sqrt() * (2.0 * rng.next_f32() as f64 - 1.0);
            }
            let img = Image {
                width: pixels as u32,
                height: 1,
                pixels: sum
                    .iter()
                    .map(|s| Vec3::splat((s / k as f64) as f32))
                    .collect(),
            };
            est.add(&img, k);
        }
        let got = est.relative_error(|_| true).unwrap();
        let expected = sigma / (passes as f64).sqrt();
        // The estimate pools 4000 pixels of 15-degree-of-freedom variances: its
        // relative spread is about sqrt(2 / (4000 · 15)) ≈ 0.6%; allow 5σ.
        assert!((got / expected - 1.0).abs() < 0.03, "{got} vs {expected}");
        // A jump in passes restarts the estimate.
        est.add(&Image::new(pixels as u32, 1), passes + 3);
        assert_eq!(est.relative_error(|_| true), None);
    }
}
