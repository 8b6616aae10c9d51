//! Pinhole camera: position, target, up, vertical field of view, resolution.

use glam::{Mat3, Vec3};

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    pub fov_deg: f32,
    pub width: u32,
    pub height: u32,
}

/// Precomputed ray generation: camera space looks down −Z with +Y up.
#[derive(Clone, Debug)]
pub struct CameraRays {
    pub origin: Vec3,
    pub world_from_camera: Mat3,
    /// Half extents of the image plane at distance 1.
    pub half_width: f32,
    pub half_height: f32,
    pub width: u32,
    pub height: u32,
    /// Pixels per unit of image plane at distance 1 (the focal length in pixels).
    pub focal_px: f32,
}

impl Camera {
    pub fn rays(&self) -> CameraRays {
        let forward = (self.target - self.position)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z);
        let mut right = forward.cross(self.up);
        if right.length_squared() < 1e-12 {
            // Up parallel to the view: pick any perpendicular so the frame stays valid.
            right = forward.any_orthonormal_vector();
        }
        let right = right.normalize();
        let up = right.cross(forward);
        let half_height = (0.5 * self.fov_deg.to_radians()).tan();
        let aspect = self.width as f32 / self.height as f32;
        CameraRays {
            origin: self.position,
            world_from_camera: Mat3::from_cols(right, up, -forward),
            half_width: half_height * aspect,
            half_height,
            width: self.width,
            height: self.height,
            focal_px: 0.5 * self.height as f32 / half_height,
        }
    }
}

impl CameraRays {
    /// Unit direction through image position (x, y) in pixels, (0, 0) the top-left
    /// corner of the image.
    pub fn direction(&self, x: f32, y: f32) -> Vec3 {
        let sx = (2.0 * x / self.width as f32 - 1.0) * self.half_width;
        let sy = (1.0 - 2.0 * y / self.height as f32) * self.half_height;
        (self.world_from_camera * Vec3::new(sx, sy, -1.0)).normalize()
    }

    /// Distance along the view axis (camera-space depth) of a world point.
    pub fn view_depth(&self, p: Vec3) -> f32 {
        -(self.world_from_camera.transpose() * (p - self.origin)).z
    }

    /// Image position (pixels) of a world point in front of the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let c = self.world_from_camera.transpose() * (p - self.origin);
        if c.z >= 0.0 {
            return None;
        }
        let sx = c.x / -c.z / self.half_width;
        let sy = c.y / -c.z / self.half_height;
        Some((
            (sx + 1.0) * 0.5 * self.width as f32,
            (1.0 - sy) * 0.5 * self.height as f32,
        ))
    }

    /// As `project` (to within rounding: one division, not four) with the
    /// point's view depth, for the rasteriser's half a million fur points a frame.
    pub fn project_with_depth(&self, p: Vec3) -> Option<(f32, f32, f32)> {
        let c = self.world_from_camera.transpose() * (p - self.origin);
        if c.z >= 0.0 {
            return None;
        }
        let depth = -c.z;
        let inv = 1.0 / depth;
        Some((
            (c.x * inv * self.focal_px) + 0.5 * self.width as f32,
            0.5 * self.height as f32 - (c.y * inv * self.focal_px),
            depth,
        ))
    }
}

/// A camera move over `frames` frames: an orbit about the target's vertical axis
/// by `orbit_deg` in total and a dolly that scales the distance to the target by
/// `dolly` at the last frame (geometrically in between).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMove {
    pub frames: u32,
    pub orbit_deg: f32,
    pub dolly: f32,
}

impl CameraMove {
    pub fn camera(&self, base: &Camera, frame: u32) -> Camera {
        let s = if self.frames > 1 {
            frame as f32 / (self.frames - 1) as f32
        } else {
            0.0
        };
        let offset = base.position - base.target;
        let rotation = glam::Quat::from_axis_angle(
            base.up.normalize_or(glam::Vec3::Y),
            (self.orbit_deg * s).to_radians(),
        );
        let scale = self.dolly.powf(s);
        Camera {
            position: base.target + rotation * offset * scale,
            ..base.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera off every axis, on a non-square image.
    fn off_axis_camera() -> Camera {
        Camera {
            position: Vec3::new(1.0, 2.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 40.0,
            width: 320,
            height: 200,
        }
    }

    #[test]
    fn projection_with_depth_agrees_with_projection_and_view_depth() {
        let cam = off_axis_camera();
        let rays = cam.rays();
        for k in 0..200 {
            let t = k as f32 * 0.1;
            let p = Vec3::new(t.sin() * 1.5, (1.3 * t).cos(), 0.7 * (0.7 * t).sin());
            let (x, y) = rays.project(p).expect("in front");
            let (x1, y1, z) = rays.project_with_depth(p).expect("in front");
            assert!(
                (x - x1).abs() < 1e-3 && (y - y1).abs() < 1e-3,
                "{x},{y} vs {x1},{y1}"
            );
            assert_eq!(z, rays.view_depth(p));
        }
        assert!(rays.project_with_depth(Vec3::new(1.0, 2.0, 6.0)).is_none());
    }

    #[test]
    fn centre_pixel_looks_at_the_target_and_projection_inverts_it() {
        let cam = off_axis_camera();
        let rays = cam.rays();
        let d = rays.direction(160.0, 100.0);
        assert!(d.dot((cam.target - cam.position).normalize()) > 0.99999);
        let p = cam.position + rays.direction(37.0, 150.0) * 3.0;
        let (x, y) = rays.project(p).unwrap();
        assert!((x - 37.0).abs() < 1e-3 && (y - 150.0).abs() < 1e-3);
        // Row 0 is the top: a point above the target projects above the centre.
        assert!(rays.project(Vec3::new(0.0, 0.5, 0.0)).unwrap().1 < 100.0);
    }

    #[test]
    fn up_parallel_to_view_still_gives_a_frame() {
        let cam = Camera {
            position: Vec3::new(0.0, 5.0, 0.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 30.0,
            width: 10,
            height: 10,
        };
        assert!(cam.rays().direction(5.0, 5.0).is_finite());
    }
}
