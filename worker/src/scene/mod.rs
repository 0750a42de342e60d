//! glTF 2.0 → triangles, shading data, materials, textures, lights and
//! camera (DESIGN §5).
//!
//! The only module that reads scene files. What a file uses and we do not
//! model is reported once per feature, aggregated ([`warnings`]); every
//! malformed input is a [`SceneError`] naming the file, the element and the
//! problem. Conventions follow `../shared/oracle/README.md` so that the same
//! glTF means the same image in every renderer.
//!
//! - [`document`]: bytes → validated document, buffers, decoded textures
//! - [`mesh`], [`tangent`]: primitives → triangles and vertex attributes
//! - [`material`], [`texture`]: the glTF material and its texture lookups
//! - [`light`], [`environment`]: emitters, punctual lights, the environment
//! - [`camera`]: the file's camera, a command-line one, or a default framing

use std::path::{Path, PathBuf};

use glam::{DMat4, Vec3, Vec3A};

pub mod camera;
mod camera_choice;
pub mod document;
mod draco;
pub mod environment;
pub mod instancing;
pub mod layers;
pub mod light;
pub mod material;
pub mod mesh;
mod meshopt;
mod quantized;
pub mod tangent;
pub mod texture;
pub mod warnings;

use camera::Camera;
pub use camera_choice::CameraChoice;
pub use camera_choice::CameraNode;
use camera_choice::{pick_camera, Projection};
use environment::Environment;
pub use environment::ENVIRONMENT_EXTRA;
pub use instancing::{Instance, Instancing, Prototype};
use light::{PunctualKind, PunctualLight};
use material::Material;
pub use mesh::{TriangleShading, VertexData};
use texture::Texture;
use warnings::Warnings;

/// A triangle as the scene stores it: its corners in [`Scene::positions`]
/// (counter-clockwise = front) and its material. 16 bytes, against 64 for
/// three aligned corners: at millions of triangles memory is geometry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Face {
    pub v: [u32; 3],
    pub material: u32,
}

impl Face {
    /// The face's corners, read from `positions`.
    #[inline]
    pub fn triangle(&self, positions: &[Vec3]) -> Triangle {
        let corner = |k: usize| Vec3A::from(positions[self.v[k] as usize]);
        Triangle { v0: corner(0), v1: corner(1), v2: corner(2), material: self.material }
    }
}

/// A world-space triangle with its front-face (counter-clockwise) normal,
/// as computed from a [`Face`] ([`Scene::triangle`]).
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
    /// Vertex positions, shared by the faces of a primitive: world space
    /// for the first [`Scene::flat_faces`] faces, object space for the
    /// prototypes' faces after them.
    pub positions: Vec<Vec3>,
    pub faces: Vec<Face>,
    /// Faces `0..flat_faces` are in world space (the BVH's own triangles
    /// and the light table's); the rest belong to [`Scene::prototypes`].
    pub flat_faces: usize,
    /// Meshes kept instanced ([`instancing`]): empty unless some mesh is.
    pub prototypes: Vec<Prototype>,
    pub instances: Vec<Instance>,
    /// The policy the scene was loaded with.
    pub instancing: Instancing,
    /// Per face: its vertices' attributes (flags 0 = flat, nothing to
    /// interpolate); empty while no face has any ([`Scene::shading_of`]).
    pub shading: Vec<TriangleShading>,
    pub vertices: VertexData,
    pub materials: Vec<Material>,
    /// One per glTF texture (image + sampler), decoded once.
    pub textures: Vec<Texture>,
    pub punctual: Vec<PunctualLight>,
    pub environment: Option<Environment>,
    /// The camera the load options chose.
    pub camera: Camera,
    /// The file's cameras, for [`Scene::camera_for`].
    pub cameras: Vec<CameraNode>,
    pub bounds_min: Vec3A,
    pub bounds_max: Vec3A,
    /// One line per unmodelled feature the file uses.
    pub warnings: Vec<String>,
}

impl Scene {
    /// Face `i`'s corners.
    #[inline]
    pub fn triangle(&self, i: usize) -> Triangle {
        self.faces[i].triangle(&self.positions)
    }

    /// Every world-space face's corners, in face order (the prototypes'
    /// object-space faces are not among them).
    pub fn triangles(&self) -> impl ExactSizeIterator<Item = Triangle> + '_ {
        (0..self.flat_faces).map(|i| self.triangle(i))
    }

    /// Triangles the scene draws: its world-space faces and every
    /// instance's copy of its prototype's.
    pub fn drawn_triangles(&self) -> u64 {
        let proto = |i: &Instance| self.prototypes[i.prototype as usize].faces.len() as u64;
        self.flat_faces as u64 + self.instances.iter().map(proto).sum::<u64>()
    }

    /// Face `i`'s attribute record (flat if the scene has none).
    #[inline]
    pub fn shading_of(&self, i: usize) -> TriangleShading {
        self.shading.get(i).copied().unwrap_or_default()
    }

    pub fn diagonal(&self) -> f32 {
        (self.bounds_max - self.bounds_min).length()
    }

    /// The camera `choice` picks for an image of `aspect` = (width,
    /// height): what loading with those options would have chosen, without
    /// the file (errors name `path`).
    pub fn camera_for(&self, path: &Path, choice: &CameraChoice, aspect: (u32, u32)) -> Result<Camera, SceneError> {
        pick_camera(&self.cameras, path, choice, (self.bounds_min, self.bounds_max), aspect).map(|(c, _)| c)
    }

    /// Some material lets rays through (alpha mask/blend, unlit).
    pub fn has_pass_through(&self) -> bool {
        self.materials.iter().any(Material::may_pass_through)
    }
}

/// What loading needs besides the bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadOptions {
    pub camera: CameraChoice,
    /// width / height of the image, for the default camera's framing.
    pub aspect: (u32, u32),
    /// Which instanced meshes stay instanced.
    pub instances: Instancing,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self { camera: CameraChoice::First, aspect: (1, 1), instances: Instancing::Auto }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("cannot read scene {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not valid glTF 2.0: {message}")]
    Parse { path: PathBuf, message: String },
    #[error(
        "{path} requires the glTF extension {extension}{}, which this renderer does not support: the file is valid, \
         but it cannot be rendered as its author meant. Export it without that feature (in Blender, change the material \
         or disable the option that adds it), or remove the extension from extensionsRequired if it is optional for your scene",
        if also.is_empty() { String::new() } else { format!(" (and {also})") }
    )]
    UnsupportedExtension { path: PathBuf, extension: String, also: String },
    #[error("{path}: {element}: {problem}")]
    Invalid { path: PathBuf, element: String, problem: String },
    #[error("{path}: camera {choice} not found; cameras in the scene: {available}")]
    CameraNotFound { path: PathBuf, choice: String, available: String },
    #[error("{path}: the scene has no triangles to render")]
    NoGeometry { path: PathBuf },
}

pub(crate) struct Loader<'a> {
    path: &'a Path,
    doc: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    warn: Warnings,
    positions: Vec<Vec3>,
    faces: Vec<Face>,
    shading: Vec<TriangleShading>,
    vertices: VertexData,
    /// glTF material index → our material index (the default material last).
    material_of: Vec<u32>,
    materials: Vec<Material>,
    cameras: Vec<CameraNode>,
    punctual: Vec<PunctualLight>,
    /// Nodes on the current path of the walk (cycle detection).
    on_path: Vec<bool>,
    /// Per glTF mesh: its slot in `kept` if it stays instanced.
    keep: Vec<Option<usize>>,
    /// The meshes that stay instanced and their instances' transforms, in
    /// the order the walk met them.
    kept: Vec<(usize, Vec<DMat4>)>,
}

/// Deepest node hierarchy accepted (beyond it, a file is hostile or broken).
const MAX_NODE_DEPTH: usize = 1024;

impl<'a> Loader<'a> {
    fn invalid(&self, element: impl Into<String>, problem: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: self.path.to_path_buf(), element: element.into(), problem: problem.into() }
    }

    fn load_materials(&mut self, textures: usize) -> Result<(), SceneError> {
        for m in self.doc.materials() {
            let mat = Material::from_gltf(&m, &mut self.warn).map_err(|problem| {
                let name = m.name().map_or_else(|| format!("{}", m.index().unwrap_or(0)), |n| format!("'{n}'"));
                self.invalid(format!("material {name}"), problem)
            })?;
            for t in mat.texture_refs() {
                if t.texture as usize >= textures {
                    return Err(self.invalid(format!("material '{}'", mat.name), "names a texture that does not exist"));
                }
                if t.tex_coord > 1 {
                    self.warn.add(
                        format!("TEXCOORD_{} for textures (set 0 is used)", t.tex_coord),
                        "material",
                        &mat.name,
                    );
                }
            }
            self.material_of.push(self.materials.len() as u32);
            self.materials.push(mat);
        }
        // glTF's default material: white, metallic 1, roughness 1
        self.materials.push(Material::default_gltf());
        Ok(())
    }

    fn walk(&mut self, node: gltf::Node<'a>, parent: DMat4, depth: usize) -> Result<(), SceneError> {
        let name = node.name().map(str::to_string);
        let element = || format!("node {} ({})", node.index(), name.as_deref().unwrap_or("unnamed"));
        if self.on_path[node.index()] || depth > MAX_NODE_DEPTH {
            return Err(self.invalid(element(), "the node hierarchy has a cycle (a node is its own ancestor)"));
        }
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        if !world.is_finite() {
            return Err(self.invalid(element(), "transform has NaN or infinite entries"));
        }
        if node.skin().is_some() {
            self.warn.add("skins are not modelled (bind pose drawn)", "node", &element());
        }
        if let Some(cam) = node.camera() {
            self.cameras.push(CameraNode {
                node: node.index(),
                node_name: name.clone(),
                camera_name: cam.name().map(str::to_string),
                world,
                projection: Projection::of(&cam),
            });
        }
        if let Some(light) = node.light() {
            self.add_light(&light, world);
        }
        if let Some(mesh) = node.mesh() {
            let instances = mesh::instance_transforms(self, &node, world)?;
            match self.keep.get(mesh.index()).copied().flatten() {
                Some(slot) => self.kept[slot].1.extend(instances),
                None => self.load_mesh(&mesh, &instances)?,
            }
        }
        self.on_path[node.index()] = true;
        for child in node.children() {
            self.walk(child, world, depth + 1)?;
        }
        self.on_path[node.index()] = false;
        Ok(())
    }

    fn add_light(&mut self, light: &gltf::khr_lights_punctual::Light<'_>, world: DMat4) {
        let c = light.color();
        let i = light.intensity();
        let ok = |x: f32| if x.is_finite() { x.max(0.0) } else { 0.0 };
        let intensity = Vec3A::new(ok(c[0]), ok(c[1]), ok(c[2])) * ok(i);
        let p = world.w_axis.truncate();
        let d = glam::DMat3::from_mat4(world) * glam::DVec3::NEG_Z;
        let v = |x: glam::DVec3| Vec3A::new(x.x as f32, x.y as f32, x.z as f32);
        let direction = v(d).normalize_or_zero();
        let kind = match light.kind() {
            gltf::khr_lights_punctual::Kind::Point => PunctualKind::Point,
            gltf::khr_lights_punctual::Kind::Directional => PunctualKind::Directional,
            gltf::khr_lights_punctual::Kind::Spot { inner_cone_angle, outer_cone_angle } => {
                let outer = ok(outer_cone_angle).min(std::f32::consts::FRAC_PI_2);
                let inner = ok(inner_cone_angle).min(outer);
                let (co, ci) = (libm::cosf(outer), libm::cosf(inner));
                PunctualKind::Spot { cos_outer: co, scale: 1.0 / (ci - co).max(0.001) }
            }
        };
        if light.range().is_some() {
            self.warn.add(
                "light range is ignored (inverse-square falloff everywhere)",
                "light",
                light.name().unwrap_or("unnamed"),
            );
        }
        if direction == Vec3A::ZERO && kind != PunctualKind::Point {
            self.warn.add(
                "lights with a singular node transform are skipped",
                "light",
                light.name().unwrap_or("unnamed"),
            );
            return;
        }
        if intensity.max_element() > 0.0 && p.is_finite() {
            self.punctual.push(PunctualLight { kind, position: v(p), direction, intensity });
        }
    }

    /// Checks that an accessor's bytes lie inside its buffer views and
    /// buffers, so that reading it can neither panic nor read garbage. A
    /// sparse accessor's base is its bufferView, or zeros without one; its
    /// indices and values are checked the same way.
    fn check_accessor(&self, acc: &gltf::Accessor<'_>, element: &str, what: &str) -> Result<(), SceneError> {
        let elem = acc.size();
        let count = acc.count();
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            if n == 0 || n > count {
                return Err(self.invalid(
                    element,
                    format!("{what} accessor {} is sparse with {n} values for its {count} elements", acc.index()),
                ));
            }
            let (indices, values) = (sparse.indices(), sparse.values());
            let index_size = indices.index_type().size();
            let label = format!("{what} accessor {}'s sparse indices", acc.index());
            self.check_view(&indices.view(), indices.offset(), index_size, n, element, &label)?;
            let label = format!("{what} accessor {}'s sparse values", acc.index());
            self.check_view(&values.view(), values.offset(), elem, n, element, &label)?;
            if acc.view().is_none() {
                return Ok(());
            }
        }
        let view = acc
            .view()
            .ok_or_else(|| self.invalid(element, format!("{what} accessor {} has no bufferView", acc.index())))?;
        self.check_view(&view, acc.offset(), elem, count, element, &format!("{what} accessor {}", acc.index()))
    }

    /// `count` elements of `elem` bytes from `offset` (at the view's stride)
    /// lie inside `view`, and the view inside its buffer.
    fn check_view(
        &self,
        view: &gltf::buffer::View<'_>,
        offset: usize,
        elem: usize,
        count: usize,
        element: &str,
        what: &str,
    ) -> Result<(), SceneError> {
        let stride = view.stride().unwrap_or(elem);
        let need = if count == 0 { 0 } else { offset + stride * (count - 1) + elem };
        if need > view.length() {
            return Err(self.invalid(
                element,
                format!("{what} needs {need} bytes but bufferView {} has {}", view.index(), view.length()),
            ));
        }
        let buf = view.buffer().index();
        let have = self.buffers.get(buf).map(|b| b.0.len()).unwrap_or(0);
        if view.offset() + view.length() > have {
            return Err(self.invalid(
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
}

/// Loads a `.gltf` (with `data:` URIs or files beside it) or `.glb` file.
pub fn load(path: &Path, choice: &CameraChoice) -> Result<Scene, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io { path: path.to_path_buf(), source })?;
    load_bytes(&bytes, path.parent(), path, choice)
}

/// [`load_with`] for a square image.
pub fn load_bytes(bytes: &[u8], base: Option<&Path>, path: &Path, choice: &CameraChoice) -> Result<Scene, SceneError> {
    load_with(bytes, base, path, &LoadOptions { camera: choice.clone(), ..LoadOptions::default() })
}

/// Loads a scene from memory; `base` is where relative URIs resolve (None
/// for self-contained files). `path` is only used in messages.
pub fn load_with(bytes: &[u8], base: Option<&Path>, path: &Path, opts: &LoadOptions) -> Result<Scene, SceneError> {
    let mut warn = Warnings::default();
    let parsed = document::parse(bytes, base, path, &mut warn)?;
    let textures = document::textures(&parsed, base, path, &mut warn)?;
    let document = &parsed.document;
    let mut l = Loader {
        path,
        doc: document,
        buffers: &parsed.buffers,
        warn,
        positions: Vec::new(),
        faces: Vec::new(),
        shading: Vec::new(),
        vertices: VertexData::default(),
        material_of: Vec::new(),
        materials: Vec::new(),
        cameras: Vec::new(),
        punctual: Vec::new(),
        on_path: vec![false; document.nodes().len()],
        keep: Vec::new(),
        kept: Vec::new(),
    };
    if document.animations().next().is_some() {
        l.warn.note("animations are not modelled: the scene is rendered at rest");
    }
    l.load_materials(textures.len())?;
    let scene = document
        .default_scene()
        .or_else(|| document.scenes().next())
        .ok_or_else(|| SceneError::NoGeometry { path: path.to_path_buf() })?;
    l.choose_kept(&scene, opts.instances);
    for node in scene.nodes() {
        l.walk(node, DMat4::IDENTITY, 0)?;
    }
    let flat_faces = l.faces.len();
    let (prototypes, instances) = l.load_kept()?;
    if flat_faces == 0 && instances.is_empty() {
        return Err(SceneError::NoGeometry { path: path.to_path_buf() });
    }
    // the bounds of the vertices faces use (a primitive may list others)
    let (mut lo, mut hi) = mesh::face_bounds(&l.faces[..flat_faces], &l.positions);
    for i in &instances {
        let (a, b) = prototypes[i.prototype as usize].world_bounds(i);
        lo = lo.min(a);
        hi = hi.max(b);
    }
    let (camera, note) = pick_camera(&l.cameras, path, &opts.camera, (lo, hi), opts.aspect)?;
    if let Some(note) = note {
        l.warn.note(note);
    }
    let environment = environment::from_document(document, &parsed.buffers, path)?;
    let has_emitters = l.materials.iter().any(|m| m.is_emissive());
    if !has_emitters && l.punctual.is_empty() && environment.is_none() {
        l.warn.note(
            "the scene has no lights (no emissive material, no KHR_lights_punctual light) and no environment: \
             the image will be black unless --background or --environment lights it \
             (in Blender: Export › Include › Punctual Lights)",
        );
    }
    Ok(Scene {
        positions: l.positions,
        faces: l.faces,
        flat_faces,
        prototypes,
        instances,
        instancing: opts.instances,
        shading: l.shading,
        vertices: l.vertices,
        materials: l.materials,
        textures,
        punctual: l.punctual,
        environment,
        camera,
        cameras: l.cameras,
        bounds_min: lo,
        bounds_max: hi,
        warnings: l.warn.lines(),
    })
}
