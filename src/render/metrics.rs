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
    }
}
