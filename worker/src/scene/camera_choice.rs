//! Which camera renders: the file's (the first in a depth-first walk, or
//! one named or numbered with `--camera`), one from the command line, or —
//! for a file without any — a default framing of the scene, with a warning.

use glam::{DMat4, Vec3A};

use std::path::Path;

use super::camera::{Camera, LookAt};
use super::SceneError;

/// How to choose the camera.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum CameraChoice {
    /// The first camera in a depth-first walk of the default scene (a
    /// default framing of the scene when there is none).
    #[default]
    First,
    /// The n-th camera node (0-based) in that walk.
    Index(usize),
    /// The camera node whose node name or camera name is this.
    Name(String),
    /// A camera from the command line (--look-from/--look-at/--up/--fov).
    LookAt(LookAt),
}

impl std::str::FromStr for CameraChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.starts_with("look-at:") {
            return s.parse().map(CameraChoice::LookAt);
        }
        Ok(match s.parse::<usize>() {
            Ok(i) => CameraChoice::Index(i),
            Err(_) => CameraChoice::Name(s.to_string()),
        })
    }
}

impl std::fmt::Display for CameraChoice {
    /// The text form `FromStr` reads back (the wire's `camera` field).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CameraChoice::First => Ok(()),
            CameraChoice::Index(i) => write!(f, "{i}"),
            CameraChoice::Name(n) => write!(f, "{n}"),
            CameraChoice::LookAt(l) => write!(f, "{l}"),
        }
    }
}

/// A camera found in the node walk: node index, node name, camera name,
/// world transform and the glTF projection, owned, so that a world kept
/// across jobs can take another camera without the file.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraNode {
    pub(super) node: usize,
    pub(super) node_name: Option<String>,
    pub(super) camera_name: Option<String>,
    pub(super) world: DMat4,
    pub(super) projection: Projection,
}

/// The glTF camera's projection, as the file gives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Projection {
    Perspective { yfov: f32, znear: f32, zfar: Option<f32>, aspect: Option<f32> },
    Orthographic { ymag: f32, znear: f32, zfar: f32 },
}

impl Projection {
    pub(super) fn of(cam: &gltf::Camera<'_>) -> Self {
        match cam.projection() {
            gltf::camera::Projection::Perspective(p) => {
                Self::Perspective { yfov: p.yfov(), znear: p.znear(), zfar: p.zfar(), aspect: p.aspect_ratio() }
            }
            gltf::camera::Projection::Orthographic(o) => {
                Self::Orthographic { ymag: o.ymag(), znear: o.znear(), zfar: o.zfar() }
            }
        }
    }
}

/// The camera `choice` picks among the file's `cameras` for an image of
/// `width × height`, and, when it is a default framing of the bounds
/// (`lo`, `hi`) because the file has none, the note that says so.
pub(super) fn pick_camera(
    cameras: &[CameraNode],
    path: &Path,
    choice: &CameraChoice,
    (lo, hi): (Vec3A, Vec3A),
    (width, height): (u32, u32),
) -> Result<(Camera, Option<String>), SceneError> {
    let invalid = |element: String, problem: String| SceneError::Invalid { path: path.to_path_buf(), element, problem };
    if let CameraChoice::LookAt(look) = choice {
        return look.camera().map(|c| (c, None)).map_err(|p| invalid("the command-line camera".into(), p));
    }
    let describe = |c: &CameraNode, i: usize| {
        format!(
            "{i} (node {} {:?}, camera {:?})",
            c.node,
            c.node_name.as_deref().unwrap_or(""),
            c.camera_name.as_deref().unwrap_or("")
        )
    };
    let available = cameras.iter().enumerate().map(|(i, c)| describe(c, i)).collect::<Vec<_>>().join(", ");
    let found = match choice {
        CameraChoice::First | CameraChoice::LookAt(_) => cameras.first(),
        CameraChoice::Index(i) => cameras.get(*i),
        CameraChoice::Name(n) => cameras
            .iter()
            .find(|c| c.node_name.as_deref() == Some(n.as_str()) || c.camera_name.as_deref() == Some(n.as_str())),
    };
    let Some(CameraNode { node, world, projection, .. }) = found else {
        let not_found = |choice: String| SceneError::CameraNotFound {
            path: path.to_path_buf(),
            choice,
            available: if available.is_empty() { "none".into() } else { available.clone() },
        };
        return match choice {
            CameraChoice::Index(i) => Err(not_found(i.to_string())),
            CameraChoice::Name(n) => Err(not_found(format!("{n:?}"))),
            _ => {
                let v = |a: Vec3A| [a.x as f64, a.y as f64, a.z as f64];
                let framing = LookAt::framing(v(lo), v(hi), width, height);
                let note = format!(
                    "the scene has no camera, so a default one frames its bounding box (from the +Z side, 20° up, \
                     {:.1}° field of view: --look-from {:.3},{:.3},{:.3} --look-at {:.3},{:.3},{:.3}); \
                     to use yours, export it from Blender with Export › Include › Cameras, or set one with --look-from/--look-at",
                    framing.fov_deg, framing.from[0], framing.from[1], framing.from[2], framing.at[0], framing.at[1], framing.at[2]
                );
                framing.camera().map(|c| (c, Some(note))).map_err(|p| invalid("the default camera".into(), p))
            }
        };
    };
    let element = format!("camera node {node}");
    match *projection {
        Projection::Perspective { yfov, znear, zfar, aspect } => {
            if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
                return Err(invalid(element, format!("yfov {yfov} must be in (0, π) radians")));
            }
            Camera::from_world(*world, yfov, znear, zfar, aspect).map_err(|p| invalid(element, p))
        }
        Projection::Orthographic { ymag, znear, zfar } => {
            Camera::orthographic(*world, ymag.abs(), znear, zfar).map_err(|p| invalid(element, p))
        }
    }
    .map(|c| (c, None))
}
