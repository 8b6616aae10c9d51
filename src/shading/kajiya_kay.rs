//! Kajiya-Kay (SIGGRAPH '89) for point and distant lights: the reference that the
//! area-lit cone-shell model is compared against (MODEL.md §1).
//! E points from the shading point toward the eye, L toward the light.

use glam::Vec3;

/// sin(T, L) = sqrt(1 − (T·L)²), in the cancellation-free form.
#[inline]
pub fn diffuse(t: Vec3, l: Vec3) -> f32 {
    let c = t.dot(l).clamp(-1.0, 1.0);
    ((1.0 - c) * (1.0 + c)).max(0.0).sqrt()
}

/// [sin(T,L) sin(T,E) − (T·L)(T·E)]^p, clamped at 0: peaks on the mirror cone
/// T·L = −T·E.
#[inline]
pub fn specular(t: Vec3, l: Vec3, e: Vec3, exponent: f32) -> f32 {
    let tl = t.dot(l).clamp(-1.0, 1.0);
    let te = t.dot(e).clamp(-1.0, 1.0);
    let c = diffuse(t, l) * diffuse(t, e) - tl * te;
    c.max(0.0).powf(exponent)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specular_peaks_on_the_mirror_cone() {
        let t = Vec3::Y;
        let e = Vec3::new(0.6, 0.8, 0.0);
        let mirror = Vec3::new(0.6, -0.8, 0.0);
        assert!((specular(t, mirror, e, 50.0) - 1.0).abs() < 1e-5);
        // Any direction on the cone about T at the mirror angle is a peak too.
        let ring = Vec3::new(0.0, -0.8, 0.6);
        assert!((specular(t, ring, e, 50.0) - 1.0).abs() < 1e-5);
        assert!(specular(t, e, e, 50.0) < 1e-3);
    }

    #[test]
    fn diffuse_is_the_sine_to_the_tangent() {
        assert!((diffuse(Vec3::Y, Vec3::X) - 1.0).abs() < 1e-7);
        assert_eq!(diffuse(Vec3::Y, Vec3::Y), 0.0);
        assert!((diffuse(Vec3::Y, Vec3::new(0.6, 0.8, 0.0)) - 0.6).abs() < 1e-6);
    }
}
