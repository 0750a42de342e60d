//! The camera: (pixel, point in pixel) → ray. Pure.
//!
//! glTF camera space: the camera looks down local −Z, +Y is up, +X is the
//! image's right. Node scale is dropped. Perspective: the vertical field of
//! view is `yfov` and the horizontal one follows the requested width/height.
//! Orthographic: `ymag` is half the view's height, the width follows the
//! image. Image row 0 is the top. `znear`/`zfar` clip along the view axis,
//! as in Mitsuba. A camera can also come from the command line
//! ([`LookAt`]) or, for a file without one, frame the scene's bounds
//! ([`LookAt::framing`]).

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
    /// Orthographic: half the view's height (`ymag`); None = perspective.
    pub ortho_half_height: Option<f32>,
}

/// A camera given by position, target, up and vertical field of view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LookAt {
    pub from: [f64; 3],
    pub at: [f64; 3],
    pub up: [f64; 3],
    /// Vertical field of view in degrees.
    pub fov_deg: f64,
}

/// The default camera's vertical field of view (Blender's default 50 mm
/// lens on its 36 mm sensor gives 39.6° horizontally at 1:1).
pub const DEFAULT_FOV_DEG: f64 = 39.6;

impl LookAt {
    /// The camera a scene without one gets: on the +Z side of the bounding
    /// box's centre (glTF's front), 20° above the horizon, looking at the
    /// centre, far enough that the bounding sphere fits the narrower field
    /// of view with a 5 % margin.
    pub fn framing(lo: [f64; 3], hi: [f64; 3], width: u32, height: u32) -> Self {
        let c = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
        let r = (0..3).map(|i| (hi[i] - lo[i]).powi(2)).sum::<f64>().sqrt() * 0.5;
        let r = if r.is_finite() && r > 0.0 { r } else { 1.0 };
        let fov_y = DEFAULT_FOV_DEG.to_radians();
        let aspect = width as f64 / height.max(1) as f64;
        let fov_x = 2.0 * ((0.5 * fov_y).tan() * aspect).atan();
        let half = 0.5 * fov_y.min(fov_x);
        let dist = 1.05 * r / half.sin();
        let elev = 20f64.to_radians();
        let from = [c[0], c[1] + dist * elev.sin(), c[2] + dist * elev.cos()];
        Self { from, at: c, up: [0.0, 1.0, 0.0], fov_deg: DEFAULT_FOV_DEG }
    }

    /// The world matrix of a glTF camera node with this pose.
    pub fn world(&self) -> Result<DMat4, String> {
        let (from, at, up) = (DVec3::from_array(self.from), DVec3::from_array(self.at), DVec3::from_array(self.up));
        let fwd = (at - from).normalize_or_zero();
        if fwd == DVec3::ZERO || !fwd.is_finite() {
            return Err("--look-from and --look-at must be different points".into());
        }
        let right = fwd.cross(up).normalize_or_zero();
        if right == DVec3::ZERO || !right.is_finite() {
            return Err("--up must not be parallel to the view direction (--look-at minus --look-from)".into());
        }
        let true_up = right.cross(fwd);
        Ok(DMat4::from_cols(right.extend(0.0), true_up.extend(0.0), (-fwd).extend(0.0), from.extend(1.0)))
    }

    pub fn camera(&self) -> Result<Camera, String> {
        if !(self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg < 180.0) {
            return Err(format!("--fov {} must be in (0, 180) degrees", self.fov_deg));
        }
        Camera::from_world(self.world()?, self.fov_deg.to_radians() as f32, 0.0, None, None)
    }
}

impl std::fmt::Display for LookAt {
    /// `look-at:FX,FY,FZ:AX,AY,AZ:UX,UY,UZ:FOV`, exact (Rust prints f64s
    /// so that they parse back to the same bits).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = |a: [f64; 3]| format!("{},{},{}", a[0], a[1], a[2]);
        write!(f, "look-at:{}:{}:{}:{}", v(self.from), v(self.at), v(self.up), self.fov_deg)
    }
}

impl std::str::FromStr for LookAt {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let rest = s.strip_prefix("look-at:").ok_or_else(|| format!("{s:?} is not a look-at camera"))?;
        let parts: Vec<&str> = rest.split(':').collect();
        let [from, at, up, fov] = parts[..] else { return Err(format!("{s:?}: expected four ':'-separated parts")) };
        Ok(Self {
            from: parse_vec3(from, "--look-from")?,
            at: parse_vec3(at, "--look-at")?,
            up: parse_vec3(up, "--up")?,
            fov_deg: fov.parse().map_err(|_| format!("--fov {fov:?} is not a number"))?,
        })
    }
}

/// Parses "X,Y,Z" into three finite numbers; `flag` names it in errors.
pub fn parse_vec3(s: &str, flag: &str) -> Result<[f64; 3], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("{flag} {s:?} must be three comma-separated numbers, e.g. 0,1,5"))?;
    match parts[..] {
        [x, y, z] if parts.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("{flag} {s:?} must be three finite comma-separated numbers, e.g. 0,1,5")),
    }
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
            ortho_half_height: None,
        })
    }

    /// An orthographic camera: `ymag` is half the view's height.
    pub fn orthographic(world: DMat4, ymag: f32, znear: f32, zfar: f32) -> Result<Self, String> {
        if !(ymag.is_finite() && ymag > 0.0) {
            return Err(format!("orthographic ymag {ymag} must be a positive number"));
        }
        let mut c = Self::from_world(world, std::f32::consts::FRAC_PI_2, znear, Some(zfar), None)?;
        c.ortho_half_height = Some(ymag);
        Ok(c)
    }

    /// The primary ray through image point (x, y) of a width × height image
    /// (pixel (i, j) covers [i, i+1) × [j, j+1); row 0 is the top).
    #[inline]
    pub fn generate_ray(&self, width: u32, height: u32, x: f64, y: f64) -> Ray {
        // image coordinates in f64: a subpixel offset must survive in images
        // thousands of pixels wide
        if let Some(half) = self.ortho_half_height {
            let (h, w) = (half as f64, half as f64 * (width as f64 / height as f64));
            let sx = ((2.0 * x / width as f64 - 1.0) * w) as f32;
            let sy = ((1.0 - 2.0 * y / height as f64) * h) as f32;
            let origin = self.origin + self.right * sx + self.up * sy;
            return Ray { origin, dir: self.forward, tmin: self.znear, tmax: self.zfar };
        }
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
    fn orthographic_rays_are_parallel() {
        let c = Camera::orthographic(DMat4::IDENTITY, 2.0, 0.0, 100.0).unwrap();
        let a = c.generate_ray(10, 10, 0.0, 0.0);
        let b = c.generate_ray(10, 10, 10.0, 10.0);
        assert_eq!(a.dir, Vec3A::NEG_Z);
        assert_eq!(b.dir, Vec3A::NEG_Z);
        // the top-left corner is (−ymag·aspect, +ymag)
        assert!((a.origin - Vec3A::new(-2.0, 2.0, 0.0)).length() < 1e-6);
        assert!((b.origin - Vec3A::new(2.0, -2.0, 0.0)).length() < 1e-6);
    }

    #[test]
    fn look_at_camera_and_its_text_form() {
        let l = LookAt { from: [0.0, 0.0, 5.0], at: [0.0, 0.0, 0.0], up: [0.0, 1.0, 0.0], fov_deg: 90.0 };
        let c = l.camera().unwrap();
        assert!((c.forward - Vec3A::NEG_Z).length() < 1e-6 && (c.up - Vec3A::Y).length() < 1e-6);
        assert!((c.tan_half_fov_y - 1.0).abs() < 1e-6);
        let odd = LookAt { from: [0.1, -2.5e-7, 1e10], ..l };
        assert_eq!(odd.to_string().parse::<LookAt>().unwrap(), odd);
        assert!(LookAt { at: l.from, ..l }.camera().unwrap_err().contains("different"));
        assert!(LookAt { up: [0.0, 0.0, 1.0], ..l }.camera().unwrap_err().contains("--up"));
        assert!(LookAt { fov_deg: 180.0, ..l }.camera().unwrap_err().contains("--fov"));
        assert!(parse_vec3("1,2", "--look-at").unwrap_err().contains("--look-at"));
        assert!(parse_vec3("1,nan,2", "--up").is_err());
    }

    #[test]
    fn framing_sees_the_whole_box() {
        let (lo, hi) = ([-1.0, 0.0, -2.0], [3.0, 2.0, 2.0]);
        let l = LookAt::framing(lo, hi, 200, 100);
        let c = l.camera().unwrap();
        // every corner of the box projects inside the image
        for i in 0..8 {
            let p = Vec3A::new(
                if i & 1 == 0 { lo[0] } else { hi[0] } as f32,
                if i & 2 == 0 { lo[1] } else { hi[1] } as f32,
                if i & 4 == 0 { lo[2] } else { hi[2] } as f32,
            );
            let d = p - c.origin;
            let z = d.dot(c.forward);
            let (x, y) = (d.dot(c.right) / z / (c.tan_half_fov_y * 2.0), d.dot(c.up) / z / c.tan_half_fov_y);
            assert!(z > 0.0 && x.abs() < 1.0 && y.abs() < 1.0, "corner {p} at ({x}, {y})");
        }
    }

    #[test]
    fn singular_transform_is_an_error() {
        assert!(Camera::from_world(DMat4::ZERO, 1.0, 0.1, None, None).is_err());
    }
}
