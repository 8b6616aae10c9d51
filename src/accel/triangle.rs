//! Ray–triangle intersection returning barycentrics (Möller–Trumbore, both faces).

use glam::Vec3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub t: f32,
    pub u: f32,
    pub v: f32,
}

#[inline]
pub fn intersect(v: &[Vec3; 3], origin: Vec3, dir: Vec3, tmin: f32, tmax: f32) -> Option<TriHit> {
    let e1 = v[1] - v[0];
    let e2 = v[2] - v[0];
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = origin - v[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let w = dir.dot(q) * inv;
    if w < 0.0 || u + w > 1.0 {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t > tmin && t < tmax).then_some(TriHit { t, u, v: w })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_inside_and_misses_outside() {
        let tri = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let h = intersect(&tri, Vec3::new(0.25, 0.25, 1.0), Vec3::NEG_Z, 0.0, 10.0).unwrap();
        assert!((h.t - 1.0).abs() < 1e-6 && (h.u - 0.25).abs() < 1e-6 && (h.v - 0.25).abs() < 1e-6);
        assert!(intersect(&tri, Vec3::new(0.75, 0.75, 1.0), Vec3::NEG_Z, 0.0, 10.0).is_none());
        assert!(intersect(&tri, Vec3::new(0.25, 0.25, 1.0), Vec3::Z, 0.0, 10.0).is_none());
        // Edge-on: no hit and no NaN.
        assert!(intersect(&tri, Vec3::new(-1.0, 0.2, 0.0), Vec3::X, 0.0, 10.0).is_none());
    }
}
