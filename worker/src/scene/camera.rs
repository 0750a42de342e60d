//! The scene's perspective camera: (pixel, point in pixel) → ray. Pure.
//!
//! glTF camera space: the camera looks down local −Z, +Y is up, +X is the
//! image's right. Node scale is dropped. The vertical field of view is `yfov`;
//! the horizontal one follows the requested width/height. Image row 0 is the
//! top. `znear`/`zfar` clip along the view axis, as in Mitsuba.

use glam::{DMat4, DVec3, Vec3A};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub origin: Vec3A,
    pub forward: Vec3A,
    pub up: Vec3A,
    pub right: Vec3A,
    pub tan_half_fov_y: f32,
    pub znear: f32,
    /// f32::INFINITY when the camera has no far plane.
    pub zfar: f32,
    /// The camera's own aspect ratio, if it states one (only used for a warning).
    pub aspect_ratio: Option<f32>,
}

/// A ray with its valid parameter interval.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3A,
    pub dir: Vec3A,
    pub tmin: f32,
    pub tmax: f32,
}

impl Camera {
    /// Builds the camera frame from a node's world matrix (scale and shear
    /// removed by orthonormalising). Errors name the problem.
    pub fn from_world(
        world: DMat4,
        yfov: f32,
        znear: f32,
        zfar: Option<f32>,
        aspect_ratio: Option<f32>,
    ) -> Result<Self, String> {
        let origin = world.w_axis.truncate();
        let lin = glam::DMat3::from_mat4(world);
        let forward = (lin * DVec3::NEG_Z).normalize_or_zero();
        let up_raw = lin * DVec3::Y;
        let up = (up_raw - forward * up_raw.dot(forward)).normalize_or_zero();
        if forward == DVec3::ZERO || up == DVec3::ZERO {
            return Err("the camera node's transform is singular (zero scale?)".into());
        }
        let right = forward.cross(up);
        let v = |d: DVec3| Vec3A::new(d.x as f32, d.y as f32, d.z as f32);
        if !(znear.is_finite() && znear >= 0.0) {
            return Err(format!("znear {znear} must be a finite non-negative distance"));
        }
        let zfar = zfar.unwrap_or(f32::INFINITY);
        if !(zfar > znear) {
            return Err(format!("zfar {zfar} must be greater than znear {znear}"));
        }
        Ok(Self {
            origin: v(origin),
            forward: v(forward),
            up: v(up),
            right: v(right),
            tan_half_fov_y: libm::tanf(0.5 * yfov),
            znear,
            zfar,
            aspect_ratio,
        })
    }

    /// The primary ray through image point (x, y) of a width × height image
    /// (pixel (i, j) covers [i, i+1) × [j, j+1); row 0 is the top).
    #[inline]
    pub fn generate_ray(&self, width: u32, height: u32, x: f64, y: f64) -> Ray {
        // image coordinates in f64: a subpixel offset must survive in images
        // thousands of pixels wide
        let tan_y = self.tan_half_fov_y as f64;
        let tan_x = tan_y * (width as f64 / height as f64);
        let sx = ((2.0 * x / width as f64 - 1.0) * tan_x) as f32;
        let sy = ((1.0 - 2.0 * y / height as f64) * tan_y) as f32;
        let d = self.right * sx + self.up * sy + self.forward;
        let len = d.length();
        // `d` has unit depth along the view axis, so a clip plane at depth z
        // lies at distance z·|d| along the normalised ray.
        Ray { origin: self.origin, dir: d / len, tmin: self.znear * len, tmax: self.zfar * len }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::from_world(DMat4::IDENTITY, std::f32::consts::FRAC_PI_2, 0.0, None, None).unwrap()
    }

    #[test]
    fn centre_ray_looks_down_minus_z() {
        let r = cam().generate_ray(10, 10, 5.0, 5.0);
        assert!((r.dir - Vec3A::NEG_Z).length() < 1e-6);
    }

    #[test]
    fn orientation_left_right_up() {
        let c = cam();
        // column 0 is the left (−X), row 0 the top (+Y)
        assert!(c.generate_ray(10, 10, 0.5, 5.0).dir.x < 0.0);
        assert!(c.generate_ray(10, 10, 9.5, 5.0).dir.x > 0.0);
        assert!(c.generate_ray(10, 10, 5.0, 0.5).dir.y > 0.0);
        assert!(c.generate_ray(10, 10, 5.0, 9.5).dir.y < 0.0);
    }

    #[test]
    fn fov_edges() {
        // yfov 90°: the top edge ray is 45° up
        let r = cam().generate_ray(10, 10, 5.0, 0.0);
        assert!((r.dir.y - r.dir.z.abs()).abs() < 1e-6);
        // wide image: the horizontal extent follows width/height
        let r = cam().generate_ray(20, 10, 0.0, 5.0);
        assert!((r.dir.x / r.dir.z - 2.0).abs() < 1e-5);
    }

    #[test]
    fn node_scale_dropped_and_clip_planes() {
        let world = DMat4::from_scale(DVec3::splat(3.0));
        let c = Camera::from_world(world, 1.0, 0.5, Some(10.0), None).unwrap();
        assert!((c.forward - Vec3A::NEG_Z).length() < 1e-6);
        let r = c.generate_ray(1, 1, 0.5, 0.5);
        assert!((r.tmin - 0.5).abs() < 1e-6 && (r.tmax - 10.0).abs() < 1e-5);
    }

    #[test]
    fn singular_transform_is_an_error() {
        assert!(Camera::from_world(DMat4::ZERO, 1.0, 0.1, None, None).is_err());
    }
}
