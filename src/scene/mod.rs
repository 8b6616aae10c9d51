//! What is rendered: skin, fur, environment, lights and camera. Loading and
//! generation live here; nothing here traces rays.

pub mod camera;
pub mod env;
pub mod fur;
pub mod hair_file;
pub mod mesh;

use glam::Vec3;

pub use camera::Camera;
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

#[derive(Clone, Debug)]
pub struct Scene {
    pub skin: Option<TriMesh>,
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
