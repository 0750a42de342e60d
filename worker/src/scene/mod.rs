//! glTF 2.0 → triangles, materials, emitters and camera (DESIGN §5).
//!
//! The only module that reads scene files. Everything it does not model is
//! reported here, once per kind, as a warning in [`Scene::warnings`]; every
//! malformed input is a [`SceneError`] naming the file, the element and the
//! problem. Conventions follow `../shared/oracle/README.md` so that the same
//! glTF means the same image in both renderers.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, Vec3A};

pub mod camera;
pub mod light;
pub mod material;
pub mod texture;

use camera::Camera;
use material::Material;

/// A world-space triangle with its front-face (counter-clockwise) normal.
#[derive(Clone, Copy, Debug)]
pub struct Triangle {
    pub v0: Vec3A,
    pub v1: Vec3A,
    pub v2: Vec3A,
    pub material: u32,
}

impl Triangle {
    /// Unnormalised front-face normal (v1 − v0) × (v2 − v0); its length is
    /// twice the area.
    pub fn cross(&self) -> Vec3A {
        (self.v1 - self.v0).cross(self.v2 - self.v0)
    }
    pub fn area(&self) -> f32 {
        0.5 * self.cross().length()
    }
}

/// Everything the renderer needs from a scene file.
#[derive(Clone, Debug)]
pub struct Scene {
    pub triangles: Vec<Triangle>,
    pub materials: Vec<Material>,
    pub camera: Camera,
    pub bounds_min: Vec3A,
    pub bounds_max: Vec3A,
    /// One line per unmodelled feature the file uses.
    pub warnings: Vec<String>,
}

impl Scene {
    pub fn diagonal(&self) -> f32 {
        (self.bounds_max - self.bounds_min).length()
    }
}

/// How to choose the camera when the scene has several.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum CameraChoice {
    /// The first perspective camera in a depth-first walk of the default scene.
    #[default]
    First,
    /// The n-th camera node (0-based) in that walk.
    Index(usize),
    /// The camera node whose node name or camera name is this.
    Name(String),
}

impl std::str::FromStr for CameraChoice {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s.parse::<usize>() {
            Ok(i) => CameraChoice::Index(i),
            Err(_) => CameraChoice::Name(s.to_string()),
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not valid glTF 2.0: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {element}: {problem}")]
    Invalid { path: PathBuf, element: String, problem: String },
    #[error("{path}: no perspective camera in the default scene's node tree (add one, or pick one with --camera)")]
    NoCamera { path: PathBuf },
    #[error("{path}: camera {choice} not found; cameras in the scene: {available}")]
    CameraNotFound { path: PathBuf, choice: String, available: String },
    #[error("{path}: the scene has no triangles to render")]
    NoGeometry { path: PathBuf },
}

/// A camera found in the node walk: node index, node name, camera name,
/// world transform and the glTF camera.
struct CameraNode<'a> {
    node: usize,
    node_name: Option<String>,
    camera_name: Option<String>,
    world: DMat4,
    camera: gltf::Camera<'a>,
}

struct Loader<'a> {
    path: &'a Path,
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    warnings: BTreeSet<String>,
    triangles: Vec<Triangle>,
    /// glTF material index → our material index (the default material last).
    material_of: Vec<u32>,
    materials: Vec<Material>,
    cameras: Vec<CameraNode<'a>>,
}

impl<'a> Loader<'a> {
    fn invalid(&self, element: impl Into<String>, problem: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: self.path.to_path_buf(), element: element.into(), problem: problem.into() }
    }

    fn warn(&mut self, msg: String) {
        self.warnings.insert(msg);
    }

    fn load_materials(&mut self) {
        for m in self.doc.materials() {
            let mat = Material::from_gltf(&m, &mut |w| {
                self.warnings.insert(w);
            });
            self.material_of.push(self.materials.len() as u32);
            self.materials.push(mat);
        }
        // glTF's default material: white, metallic 1, roughness 1 → diffuse.
        self.materials.push(Material::default_gltf());
    }

    fn walk(&mut self, node: gltf::Node<'a>, parent: DMat4) -> Result<(), SceneError> {
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        let name = node.name().map(str::to_string);
        if !world.is_finite() {
            return Err(self.invalid(
                format!("node {} ({})", node.index(), name.as_deref().unwrap_or("unnamed")),
                "transform has NaN or infinite entries",
            ));
        }
        if node.skin().is_some() {
            self.warn("skins are not modelled: skinned meshes are drawn in their bind pose".into());
        }
        if let Some(cam) = node.camera() {
            self.cameras.push(CameraNode {
                node: node.index(),
                node_name: name.clone(),
                camera_name: cam.name().map(str::to_string),
                world,
                camera: cam,
            });
        }
        if let Some(mesh) = node.mesh() {
            self.load_mesh(&mesh, world)?;
        }
        for child in node.children() {
            self.walk(child, world)?;
        }
        Ok(())
    }

    fn load_mesh(&mut self, mesh: &gltf::Mesh<'a>, world: DMat4) -> Result<(), SceneError> {
        let flip = world.determinant() < 0.0;
        let mesh_name = format!("mesh {} ({})", mesh.index(), mesh.name().unwrap_or("unnamed"));
        if mesh.weights().is_some() {
            self.warn("morph targets are not modelled: meshes use their base shape".into());
        }
        for (pi, prim) in mesh.primitives().enumerate() {
            let element = format!("{mesh_name}, primitive {pi}");
            use gltf::mesh::Mode;
            let mode = prim.mode();
            if matches!(mode, Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip) {
                self.warn(format!("{mode:?} primitives are not modelled and were skipped"));
                continue;
            }
            for (sem, _) in prim.attributes() {
                use gltf::Semantic;
                match sem {
                    Semantic::Positions | Semantic::TexCoords(_) => {}
                    Semantic::Normals => {
                        self.warn("NORMAL attributes are not modelled: flat face normals are used".into())
                    }
                    Semantic::Colors(_) => self.warn("vertex colours are not modelled".into()),
                    _ => {}
                }
            }
            if prim.morph_targets().next().is_some() {
                self.warn("morph targets are not modelled: meshes use their base shape".into());
            }
            let pos_acc = prim
                .get(&gltf::Semantic::Positions)
                .ok_or_else(|| self.invalid(&element, "has no POSITION attribute"))?;
            check_accessor(self, &pos_acc, &element, "POSITION")?;
            if pos_acc.dimensions() != gltf::accessor::Dimensions::Vec3
                || pos_acc.data_type() != gltf::accessor::DataType::F32
            {
                return Err(self.invalid(
                    &element,
                    format!(
                        "POSITION accessor {} must be VEC3 of FLOAT, found {:?} of {:?}",
                        pos_acc.index(),
                        pos_acc.dimensions(),
                        pos_acc.data_type()
                    ),
                ));
            }
            let buffers = self.buffers;
            let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let positions: Vec<[f32; 3]> =
                reader.read_positions().ok_or_else(|| self.invalid(&element, "POSITION data is missing"))?.collect();
            if let Some((i, _)) = positions.iter().enumerate().find(|(_, p)| !p.iter().all(|c| c.is_finite())) {
                return Err(self.invalid(&element, format!("vertex {i} has a NaN or infinite position")));
            }
            let indices: Vec<u32> = match prim.indices() {
                Some(acc) => {
                    check_accessor(self, &acc, &element, "indices")?;
                    if acc.dimensions() != gltf::accessor::Dimensions::Scalar
                        || !matches!(
                            acc.data_type(),
                            gltf::accessor::DataType::U8
                                | gltf::accessor::DataType::U16
                                | gltf::accessor::DataType::U32
                        )
                    {
                        return Err(self.invalid(
                            &element,
                            format!("indices accessor {} must be SCALAR unsigned integers", acc.index()),
                        ));
                    }
                    reader
                        .read_indices()
                        .ok_or_else(|| self.invalid(&element, "index data is missing"))?
                        .into_u32()
                        .collect()
                }
                None => (0..positions.len() as u32).collect(),
            };
            if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                return Err(self.invalid(
                    &element,
                    format!("index {bad} is out of range: the primitive has {} vertices", positions.len()),
                ));
            }
            let tris = assemble_triangles(mode, &indices);
            let material = match prim.material().index() {
                Some(i) => self.material_of[i],
                None => (self.materials.len() - 1) as u32,
            };
            let to_world = |i: u32| -> Vec3A {
                let p = positions[i as usize];
                let w = world.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
                Vec3A::new(w.x as f32, w.y as f32, w.z as f32)
            };
            for [a, b, c] in tris {
                let (a, b) = if flip { (b, a) } else { (a, b) };
                let t = Triangle { v0: to_world(a), v1: to_world(b), v2: to_world(c), material };
                if !(t.v0.is_finite() && t.v1.is_finite() && t.v2.is_finite()) {
                    return Err(self.invalid(&element, "a vertex is not finite after the node transform"));
                }
                // Degenerate triangles have no area: they can never be hit or
                // sampled, so dropping them keeps NaN out of normals and pdfs.
                if t.area() > 0.0 && t.cross().normalize_or_zero() != Vec3A::ZERO {
                    self.triangles.push(t);
                }
            }
        }
        Ok(())
    }
}

/// Index triples of a triangle list, strip or fan (glTF 2.0 §3.7.2.1).
fn assemble_triangles(mode: gltf::mesh::Mode, idx: &[u32]) -> Vec<[u32; 3]> {
    use gltf::mesh::Mode;
    match mode {
        Mode::TriangleStrip => (2..idx.len())
            .map(|i| if i % 2 == 0 { [idx[i - 2], idx[i - 1], idx[i]] } else { [idx[i - 1], idx[i - 2], idx[i]] })
            .collect(),
        Mode::TriangleFan => (2..idx.len()).map(|i| [idx[0], idx[i - 1], idx[i]]).collect(),
        _ => idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}

/// Checks that an accessor's bytes lie inside its buffer view and buffer,
/// so that reading it can neither panic nor read garbage.
fn check_accessor(l: &Loader<'_>, acc: &gltf::Accessor<'_>, element: &str, what: &str) -> Result<(), SceneError> {
    if acc.sparse().is_some() {
        return Err(l.invalid(element, format!("{what} accessor {} is sparse, which is not supported", acc.index())));
    }
    let view =
        acc.view().ok_or_else(|| l.invalid(element, format!("{what} accessor {} has no bufferView", acc.index())))?;
    let elem = acc.size();
    let stride = view.stride().unwrap_or(elem);
    let count = acc.count();
    let need = if count == 0 { 0 } else { acc.offset() + stride * (count - 1) + elem };
    if need > view.length() {
        return Err(l.invalid(
            element,
            format!(
                "{what} accessor {} needs {need} bytes but bufferView {} has {}",
                acc.index(),
                view.index(),
                view.length()
            ),
        ));
    }
    let buf = view.buffer().index();
    let have = l.buffers.get(buf).map(|b| b.0.len()).unwrap_or(0);
    if view.offset() + view.length() > have {
        return Err(l.invalid(
            element,
            format!(
                "bufferView {} ends at byte {} but buffer {buf} has {have} bytes",
                view.index(),
                view.offset() + view.length()
            ),
        ));
    }
    Ok(())
}

/// Loads a `.gltf` (with `data:` URIs or files beside it) or `.glb` file.
pub fn load(path: &Path, choice: &CameraChoice) -> Result<Scene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
    load_bytes(&bytes, path.parent(), path, choice)
}

/// Loads a scene from memory; `base` is where relative buffer URIs resolve
/// (None for self-contained files). `path` is only used in messages.
pub fn load_bytes(bytes: &[u8], base: Option<&Path>, path: &Path, choice: &CameraChoice) -> Result<Scene, SceneError> {
    let parse = |message: String| SceneError::Parse { path: path.to_path_buf(), message };
    let gltf::Gltf { document, blob } = gltf::Gltf::from_slice(bytes).map_err(|e| parse(e.to_string()))?;
    let buffers = gltf::import_buffers(&document, base, blob).map_err(|e| match e {
        gltf::Error::Io(err) => parse(format!("a buffer could not be read: {err}")),
        other => parse(format!("a buffer could not be loaded: {other}")),
    })?;
    let mut l = Loader {
        path,
        doc: &document,
        buffers: &buffers,
        warnings: BTreeSet::new(),
        triangles: Vec::new(),
        material_of: Vec::new(),
        materials: Vec::new(),
        cameras: Vec::new(),
    };
    for ext in document.extensions_used() {
        if ext != "KHR_materials_emissive_strength" {
            l.warn(format!("extension {ext} is not modelled and was ignored"));
        }
    }
    if document.animations().next().is_some() {
        l.warn("animations are not modelled: the scene is rendered at rest".into());
    }
    l.load_materials();
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| SceneError::NoGeometry { path: path.to_path_buf() })?;
    for node in scene.nodes() {
        l.walk(node, DMat4::IDENTITY)?;
    }
    if l.triangles.is_empty() {
        return Err(SceneError::NoGeometry { path: path.to_path_buf() });
    }
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    for t in &l.triangles {
        for v in [t.v0, t.v1, t.v2] {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let camera = pick_camera(&mut l, choice)?;
    let warnings: Vec<String> = l.warnings.into_iter().collect();
    Ok(Scene { triangles: l.triangles, materials: l.materials, camera, bounds_min: lo, bounds_max: hi, warnings })
}

fn pick_camera(l: &mut Loader<'_>, choice: &CameraChoice) -> Result<Camera, SceneError> {
    let path = l.path.to_path_buf();
    let describe = |c: &CameraNode<'_>, i: usize| {
        format!(
            "{i} (node {} {:?}, camera {:?})",
            c.node,
            c.node_name.as_deref().unwrap_or(""),
            c.camera_name.as_deref().unwrap_or("")
        )
    };
    let available = l.cameras.iter().enumerate().map(|(i, c)| describe(c, i)).collect::<Vec<_>>().join(", ");
    let found = match choice {
        CameraChoice::First => {
            l.cameras.iter().find(|c| matches!(c.camera.projection(), gltf::camera::Projection::Perspective(_)))
        }
        CameraChoice::Index(i) => l.cameras.get(*i),
        CameraChoice::Name(n) => l
            .cameras
            .iter()
            .find(|c| c.node_name.as_deref() == Some(n.as_str()) || c.camera_name.as_deref() == Some(n.as_str())),
    };
    let Some(CameraNode { node, world, camera: cam, .. }) = found else {
        return Err(match choice {
            CameraChoice::First => SceneError::NoCamera { path },
            CameraChoice::Index(i) => SceneError::CameraNotFound {
                path,
                choice: i.to_string(),
                available: if available.is_empty() { "none".into() } else { available },
            },
            CameraChoice::Name(n) => SceneError::CameraNotFound {
                path,
                choice: format!("{n:?}"),
                available: if available.is_empty() { "none".into() } else { available },
            },
        });
    };
    let gltf::camera::Projection::Perspective(p) = cam.projection() else {
        return Err(SceneError::Invalid {
            path,
            element: format!("camera node {node}"),
            problem: "orthographic cameras are not modelled; choose a perspective camera with --camera".into(),
        });
    };
    let yfov = p.yfov();
    if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
        return Err(SceneError::Invalid {
            path,
            element: format!("camera node {node}"),
            problem: format!("yfov {yfov} must be in (0, π) radians"),
        });
    }
    Camera::from_world(*world, yfov, p.znear(), p.zfar(), p.aspect_ratio()).map_err(|problem| SceneError::Invalid {
        path,
        element: format!("camera node {node}"),
        problem,
    })
}
