//! Point-lit shading: Kajiya-Kay hair and Lambert skin under the scene's distant
//! lights, plus an optional ambient term. No rays. This is the reference of the
//! talk's comparison (with no ambient) and a quick preview (with the environment's
//! mean radiance as ambient).

use glam::Vec3;

use super::kajiya_kay::{self, SpecularNorm};
use super::Look;
use crate::scene::DirectionalLight;

/// Hair radiance toward `eye` (unit, toward the eye) at tangent `t`, in the
/// gathered model's terms (`kajiya_kay::SpecularNorm`): the specular lobe
/// normalised by its integral, `norm` of this look's exponent (needed only
/// where the look has a specular; without it there is none).
pub fn hair(
    look: &Look,
    norm: Option<&SpecularNorm>,
    tint: Vec3,
    t: Vec3,
    eye: Vec3,
    lights: &[DirectionalLight],
    ambient: Vec3,
) -> Vec3 {
    let kd = look.hair_color * tint;
    let mut diffuse = ambient;
    let mut spec = Vec3::ZERO;
    let norm = norm.filter(|_| look.specular > 0.0);
    for l in lights {
        diffuse += l.radiance * kajiya_kay::diffuse(t, l.direction);
        if norm.is_some() {
            spec += l.radiance * kajiya_kay::specular(t, l.direction, eye, look.specular_exponent);
        }
    }
    if let Some(norm) = norm {
        spec *= norm.at(t.dot(eye));
    }
    kd * diffuse + look.specular * spec
}

/// Lambert skin with normal `n`: (albedo/π)·E, with each light's E = π²·r·cos
/// (the light stands for an emitter of L·Ω = π²·r, as for the hair), and
/// `ambient` the radiance of a uniform surround (E = π·ambient).
pub fn skin(look: &Look, n: Vec3, lights: &[DirectionalLight], ambient: Vec3) -> Vec3 {
    let mut e = ambient;
    for l in lights {
        e += std::f32::consts::PI * l.radiance * n.dot(l.direction).max(0.0);
    }
    look.skin_color * e
}
