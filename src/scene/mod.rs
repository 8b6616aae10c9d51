//! What is rendered: skin, fur, environment, lights and camera. Loading and
//! generation live here; nothing here traces rays.

pub mod camera;
pub mod closest;
pub mod emitter_sampling;
pub mod env;
pub mod env_draws;
pub mod env_sampling;
pub mod fur;
pub mod hair_file;
pub mod mesh;
pub mod octahedral;
pub mod usd;

use glam::Vec3;

pub use camera::{Camera, CameraMove};
pub use env::Environment;
pub use fur::{Fur, GrowParams};
pub use mesh::TriMesh;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// A file that could not be read or understood: `path: message`.
    #[error("{path}: {message}")]
    Asset { path: String, message: String },
    #[error("{0}")]
    Invalid(String),
}

/// A distant light for the preview shading and the Kajiya-Kay reference.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectionalLight {
    /// Unit direction from the scene toward the light.
    pub direction: Vec3,
    pub radiance: Vec3,
}

/// An emissive object: triangles that gather rays see with a constant radiance
/// (both faces). Camera rays do not see them: they light the fur, not the frame.
#[derive(Clone, Debug)]
pub struct Emitter {
    pub mesh: TriMesh,
    pub radiance: Vec3,
}

impl Emitter {
    /// A rectangle centred at `center` facing `normal`, `width` × `height`.
    pub fn quad(center: Vec3, normal: Vec3, width: f32, height: f32, radiance: Vec3) -> Self {
        let n = normal.try_normalize().unwrap_or(Vec3::Y);
        let (u, v) = n.any_orthonormal_pair();
        let (hu, hv) = (u * 0.5 * width, v * 0.5 * height);
        let positions = vec![
            center - hu - hv,
            center + hu - hv,
            center + hu + hv,
            center - hu + hv,
        ];
        Self {
            mesh: TriMesh {
                normals: vec![n; 4],
                positions,
                indices: vec![[0, 1, 2], [0, 2, 3]],
            },
            radiance,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub skin: Option<TriMesh>,
    pub emitters: Vec<Emitter>,
    pub fur: Fur,
    pub environment: Environment,
    pub lights: Vec<DirectionalLight>,
    pub camera: Camera,
}

impl Scene {
    /// Bounding sphere radius of skin and fur, for scale-relative epsilons.
    pub fn extent(&self) -> f32 {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        if let Some(skin) = &self.skin {
            for p in &skin.positions {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        for p in &self.fur.points {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if lo.x > hi.x {
            return 1.0;
        }
        (0.5 * (hi - lo).length()).max(1e-6)
    }
}
