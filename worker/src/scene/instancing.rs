//! Which meshes stay instanced: one object-space copy (a prototype) and a
//! transform per instance, traced through a two-level BVH, instead of one
//! world-space copy per instance.
//!
//! Flattening keeps one BVH walk per ray, the faster walk (a field of
//! 20,000 overlapping rocks traced 1.5–1.8× faster flattened, BENCHMARKS.md
//! §25), and costs ~110 bytes per flattened triangle at its peak. So a
//! mesh stays instanced only where flattening would cost memory a laptop
//! feels: when its copies beyond the first add at least
//! [`KEEP_ABOVE_TRIANGLES`] triangles (about 2 GiB). Every shipped scene
//! and any scene below that is flattened exactly as before and pays
//! nothing. The rule reads only the file, so every worker of a job loads
//! it alike (images are bit-identical however the job is spread).
//! Emissive meshes are always flattened: the light table samples
//! world-space emitters.

use glam::{Affine3A, DMat4, Mat3A, Vec3A};

use super::{Loader, SceneError};

/// Copies beyond the first, in triangles, from which a mesh stays
/// instanced under [`Instancing::Auto`]: 2^24 ≈ 16.8 M flattened
/// triangles, about 2 GiB.
pub const KEEP_ABOVE_TRIANGLES: u64 = 1 << 24;

/// How instanced meshes (a mesh used by several nodes, or a node's
/// `EXT_mesh_gpu_instancing` instances) are loaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Instancing {
    /// Instanced where flattening would cost [`KEEP_ABOVE_TRIANGLES`] or more.
    #[default]
    Auto,
    /// One world-space copy per instance (one BVH walk).
    Flatten,
    /// Every non-emissive mesh with two or more instances stays instanced.
    Keep,
}

impl Instancing {
    pub fn name(self) -> &'static str {
        match self {
            Instancing::Auto => "auto",
            Instancing::Flatten => "flatten",
            Instancing::Keep => "keep",
        }
    }

    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Instancing::Auto),
            "flatten" => Ok(Instancing::Flatten),
            "keep" => Ok(Instancing::Keep),
            o => Err(format!("unknown --instances {o:?}; choose auto, flatten or keep")),
        }
    }

    /// Whether a mesh of `triangles` triangles used `count` times stays
    /// instanced (emissive meshes are never asked).
    pub fn keeps(self, count: u64, triangles: u64) -> bool {
        count >= 2
            && match self {
                Instancing::Auto => (count - 1).saturating_mul(triangles) >= KEEP_ABOVE_TRIANGLES,
                Instancing::Flatten => false,
                Instancing::Keep => true,
            }
    }
}

/// A prototype: the object-space faces `faces` of [`super::Scene::faces`]
/// (after the world-space ones) and their bounds.
#[derive(Clone, Debug)]
pub struct Prototype {
    pub faces: std::ops::Range<u32>,
    pub bounds_min: Vec3A,
    pub bounds_max: Vec3A,
}

impl Prototype {
    /// The world-space box around `instance`'s copy of this prototype.
    pub fn world_bounds(&self, instance: &Instance) -> (Vec3A, Vec3A) {
        instance.world_bounds(self.bounds_min, self.bounds_max)
    }
}

/// One placement of a prototype.
#[derive(Clone, Copy, Debug)]
pub struct Instance {
    pub prototype: u32,
    pub to_world: Affine3A,
    pub to_object: Affine3A,
    /// The inverse transpose of the linear part: object normals to world.
    pub normal: Mat3A,
    /// The transform mirrors (tangent handedness flips).
    pub mirrors: bool,
}

impl Instance {
    /// The instance of `prototype` at `world`, or None if the transform is
    /// singular (it would draw nothing).
    pub fn new(prototype: u32, world: DMat4) -> Option<Self> {
        let det = world.determinant();
        if !(det.abs() > 0.0) || !det.is_finite() {
            return None;
        }
        let to_world = Affine3A::from_mat4(world.as_mat4());
        let to_object = Affine3A::from_mat4(world.inverse().as_mat4());
        let lin = glam::DMat3::from_mat4(world);
        let normal = Mat3A::from(lin.inverse().transpose().as_mat3());
        let ok = to_world.is_finite() && to_object.is_finite() && normal.is_finite();
        ok.then_some(Self { prototype, to_world, to_object, normal, mirrors: det < 0.0 })
    }

    /// The world-space box around the prototype's object box `lo..hi`.
    pub fn world_bounds(&self, lo: Vec3A, hi: Vec3A) -> (Vec3A, Vec3A) {
        let (mut a, mut b) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
        for i in 0..8 {
            let c = Vec3A::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let w = self.to_world.transform_point3a(c);
            a = a.min(w);
            b = b.max(w);
        }
        (a, b)
    }

    /// An object-space unit normal (or direction to be normalised) in world space.
    #[inline]
    pub fn normal_to_world(&self, n: Vec3A) -> Vec3A {
        (self.normal * n).normalize_or_zero()
    }
}

impl<'a> Loader<'a> {
    /// Decides, before the walk, which meshes stay instanced: counts each
    /// mesh's instances over the scene's node tree (a node's
    /// `EXT_mesh_gpu_instancing` count, else one) and asks `policy`.
    pub(super) fn choose_kept(&mut self, scene: &gltf::Scene<'a>, policy: Instancing) {
        self.keep = vec![None; self.doc.meshes().len()];
        if policy == Instancing::Flatten {
            return;
        }
        let mut count = vec![0u64; self.doc.meshes().len()];
        let mut stack: Vec<(gltf::Node<'a>, usize)> = scene.nodes().map(|n| (n, 0)).collect();
        // a walk that visits each node once per path to it, bounded: a
        // cyclic or hostile hierarchy stops counting (the walk reports it)
        let mut visits = 0usize;
        while let Some((node, depth)) = stack.pop() {
            visits += 1;
            if depth > super::MAX_NODE_DEPTH || visits > 4 * self.doc.nodes().len() + 16 {
                return;
            }
            if let Some(mesh) = node.mesh() {
                count[mesh.index()] = count[mesh.index()].saturating_add(gpu_instances(self.doc, &node));
            }
            stack.extend(node.children().map(|c| (c, depth + 1)));
        }
        for mesh in self.doc.meshes() {
            let emissive = mesh.primitives().any(|p| self.materials[self.material_index(&p) as usize].is_emissive());
            if !emissive && policy.keeps(count[mesh.index()], mesh_triangles(&mesh)) {
                self.keep[mesh.index()] = Some(self.kept.len());
                self.kept.push((mesh.index(), Vec::new()));
            }
        }
    }

    /// After the walk: each kept mesh loaded once in object space (its
    /// faces after the world-space ones), and its instances.
    pub(super) fn load_kept(&mut self) -> Result<(Vec<Prototype>, Vec<Instance>), SceneError> {
        let (mut prototypes, mut instances) = (Vec::new(), Vec::new());
        for (mesh_index, transforms) in std::mem::take(&mut self.kept) {
            if transforms.is_empty() {
                continue;
            }
            let Some(mesh) = self.doc.meshes().nth(mesh_index) else { continue };
            let start = self.faces.len();
            self.load_mesh(&mesh, &[DMat4::IDENTITY])?;
            if self.faces.len() == start {
                continue;
            }
            let (lo, hi) = super::mesh::face_bounds(&self.faces[start..], &self.positions);
            let id = prototypes.len() as u32;
            let element = format!("mesh {mesh_index} ({})", mesh.name().unwrap_or("unnamed"));
            for world in transforms {
                let Some(inst) = Instance::new(id, world) else {
                    self.warn.add("instances with a singular transform are skipped", "mesh", &element);
                    continue;
                };
                let (a, b) = inst.world_bounds(lo, hi);
                if !(super::mesh::within_limit(a) && super::mesh::within_limit(b)) {
                    return Err(self.invalid(
                        &element,
                        format!(
                            "an instance lies beyond ±{:e} or is not finite after its transform",
                            super::mesh::MAX_COORDINATE
                        ),
                    ));
                }
                instances.push(inst);
            }
            prototypes.push(Prototype { faces: start as u32..self.faces.len() as u32, bounds_min: lo, bounds_max: hi });
        }
        Ok((prototypes, instances))
    }
}

/// A node's instance count: its `EXT_mesh_gpu_instancing` attributes'
/// longest accessor, else one (validated later, by the walk).
fn gpu_instances(doc: &gltf::Document, node: &gltf::Node<'_>) -> u64 {
    let Some(ext) = node.extension_value("EXT_mesh_gpu_instancing") else { return 1 };
    let Some(attrs) = ext.get("attributes").and_then(|a| a.as_object()) else { return 0 };
    ["TRANSLATION", "ROTATION", "SCALE"]
        .iter()
        .filter_map(|n| attrs.get(*n).and_then(|v| v.as_u64()))
        .filter_map(|i| doc.accessors().nth(i as usize).map(|a| a.count() as u64))
        .max()
        .unwrap_or(0)
}

/// A mesh's triangle count as its accessors declare it.
fn mesh_triangles(mesh: &gltf::Mesh<'_>) -> u64 {
    use gltf::mesh::Mode;
    mesh.primitives()
        .map(|p| {
            let n = p.indices().map(|a| a.count()).or_else(|| p.get(&gltf::Semantic::Positions).map(|a| a.count()));
            let n = n.unwrap_or(0) as u64;
            match p.mode() {
                Mode::Triangles => n / 3,
                Mode::TriangleStrip | Mode::TriangleFan => n.saturating_sub(2),
                _ => 0,
            }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DQuat, DVec3};

    #[test]
    fn auto_keeps_only_what_flattening_would_make_big() {
        let auto = Instancing::Auto;
        assert!(!auto.keeps(1, u64::MAX), "one use is not an instance");
        assert!(!auto.keeps(2, KEEP_ABOVE_TRIANGLES - 1));
        assert!(auto.keeps(2, KEEP_ABOVE_TRIANGLES));
        assert!(auto.keeps(4097, 4096), "4096 extra copies of 4096 triangles");
        assert!(!auto.keeps(4096, 4096));
        assert!(Instancing::Keep.keeps(2, 1) && !Instancing::Keep.keeps(1, 1));
        assert!(!Instancing::Flatten.keeps(u64::MAX, u64::MAX));
        for p in [Instancing::Auto, Instancing::Flatten, Instancing::Keep] {
            assert_eq!(Instancing::parse(p.name()), Ok(p));
        }
        assert!(Instancing::parse("two-level").unwrap_err().contains("auto, flatten or keep"));
    }

    #[test]
    fn transforms_round_trip_and_normals_stay_perpendicular() {
        let world = DMat4::from_scale_rotation_translation(
            DVec3::new(2.0, -0.5, 3.0),
            DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(-0.3),
            DVec3::new(1.0, 2.0, -4.0),
        );
        let inst = Instance::new(0, world).unwrap();
        assert!(inst.mirrors, "one negative scale mirrors");
        let p = Vec3A::new(0.3, -1.2, 0.8);
        let back = inst.to_object.transform_point3a(inst.to_world.transform_point3a(p));
        assert!((back - p).length() < 1e-5);
        // a tangent plane's normal maps to the mapped plane's normal
        let (t1, t2) = (Vec3A::new(1.0, 0.2, 0.0), Vec3A::new(0.0, 0.5, 1.0));
        let n = inst.normal_to_world(t1.cross(t2).normalize());
        for t in [t1, t2] {
            assert!(n.dot(inst.to_world.transform_vector3a(t)).abs() < 1e-5);
        }
        assert!(Instance::new(0, DMat4::from_scale(DVec3::new(1.0, 0.0, 1.0))).is_none(), "singular");
        let (lo, hi) = inst.world_bounds(Vec3A::ZERO, Vec3A::ONE);
        assert!(lo.cmple(inst.to_world.transform_point3a(Vec3A::splat(0.5))).all());
        assert!(hi.cmpge(inst.to_world.transform_point3a(Vec3A::splat(0.5))).all());
    }
}
