//! Small glTF documents built in code, for tests and benchmarks: a scene is
//! a list of quads/triangles with materials and one camera, written as
//! self-contained glTF JSON (buffers as `data:` URIs). Not a scene format of
//! its own; only what the tests need.

use std::fmt::Write;

/// A material as glTF states it.
#[derive(Clone, Debug)]
pub struct TestMaterial {
    pub base: [f32; 3],
    pub metallic: f32,
    pub roughness: f32,
    pub emission: [f32; 3],
    pub strength: f32,
    /// KHR_materials_specular's factor: 0 makes a diffuse material Lambertian.
    pub specular: f32,
}

impl TestMaterial {
    /// Lambertian (no specular layer).
    pub fn diffuse(base: [f32; 3]) -> Self {
        Self { base, metallic: 0.0, roughness: 1.0, emission: [0.0; 3], strength: 1.0, specular: 0.0 }
    }
    pub fn emitter(base: [f32; 3], emission: [f32; 3], strength: f32) -> Self {
        Self { base, metallic: 0.0, roughness: 1.0, emission, strength, specular: 0.0 }
    }
    pub fn mirror(base: [f32; 3]) -> Self {
        Self { base, metallic: 1.0, roughness: 0.0, emission: [0.0; 3], strength: 1.0, specular: 1.0 }
    }
    /// The glTF material as written: metallic-roughness with its dielectric layer.
    pub fn pbr(base: [f32; 3], metallic: f32, roughness: f32) -> Self {
        Self { base, metallic, roughness, emission: [0.0; 3], strength: 1.0, specular: 1.0 }
    }
}

/// Builds a glTF scene: triangles (counter-clockwise = front) per material,
/// and a camera at `eye` looking down −Z (rotated by `camera_rotation`, a
/// glTF quaternion x, y, z, w).
#[derive(Clone, Debug, Default)]
pub struct GltfBuilder {
    pub materials: Vec<TestMaterial>,
    /// (material, triangles)
    pub meshes: Vec<(usize, Vec<[[f32; 3]; 3]>)>,
    /// Optional index list for mesh i (else non-indexed).
    pub indices: Vec<(usize, Vec<u16>)>,
    pub camera: Option<([f32; 3], [f32; 4], f32)>,
}

impl GltfBuilder {
    pub fn material(&mut self, m: TestMaterial) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    /// A quad a, b, c, d (counter-clockwise seen from its front).
    pub fn quad(&mut self, material: usize, a: [f32; 3], b: [f32; 3], c: [f32; 3], d: [f32; 3]) {
        self.meshes.push((material, vec![[a, b, c], [a, c, d]]));
    }

    pub fn triangles(&mut self, material: usize, tris: Vec<[[f32; 3]; 3]>) {
        self.meshes.push((material, tris));
    }

    /// A camera with vertical field of view `yfov` (radians).
    pub fn camera(&mut self, eye: [f32; 3], rotation: [f32; 4], yfov: f32) {
        self.camera = Some((eye, rotation, yfov));
    }

    /// An axis-aligned box [-h, h]³ whose faces all face inwards.
    pub fn inward_box(&mut self, material: usize, h: f32) {
        let c = |x: f32, y: f32, z: f32| [x * h, y * h, z * h];
        let faces = [
            [c(-1., -1., -1.), c(1., -1., -1.), c(1., -1., 1.), c(-1., -1., 1.)],
            [c(-1., 1., -1.), c(1., 1., -1.), c(1., 1., 1.), c(-1., 1., 1.)],
            [c(-1., -1., -1.), c(1., -1., -1.), c(1., 1., -1.), c(-1., 1., -1.)],
            [c(-1., -1., 1.), c(1., -1., 1.), c(1., 1., 1.), c(-1., 1., 1.)],
            [c(-1., -1., -1.), c(-1., 1., -1.), c(-1., 1., 1.), c(-1., -1., 1.)],
            [c(1., -1., -1.), c(1., 1., -1.), c(1., 1., 1.), c(1., -1., 1.)],
        ];
        for [a, b, cc, d] in faces {
            self.quad_facing(material, [a, b, cc, d], [0.0; 3]);
        }
    }

    /// A quad wound so that its front faces the point `towards`.
    pub fn quad_facing(&mut self, material: usize, q: [[f32; 3]; 4], towards: [f32; 3]) {
        let [a, b, c, d] = q;
        let sub = |p: [f32; 3], q: [f32; 3]| [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
        let (e1, e2) = (sub(b, a), sub(c, a));
        let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        let to = sub(towards, a);
        if n[0] * to[0] + n[1] * to[1] + n[2] * to[2] >= 0.0 {
            self.quad(material, a, b, c, d);
        } else {
            self.quad(material, a, d, c, b);
        }
    }

    /// The glTF JSON. Positions are written non-indexed.
    pub fn to_json(&self) -> String {
        let mut blob: Vec<u8> = Vec::new();
        let mut accessors = String::new();
        let mut views = String::new();
        let mut meshes = String::new();
        let mut nodes = String::new();
        let mut extra_views: Vec<String> = Vec::new();
        let mut extra_accessors: Vec<String> = Vec::new();
        for (i, (mat, tris)) in self.meshes.iter().enumerate() {
            let off = blob.len();
            let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
            for t in tris {
                for v in t {
                    for k in 0..3 {
                        blob.extend_from_slice(&v[k].to_le_bytes());
                        lo[k] = lo[k].min(v[k]);
                        hi[k] = hi[k].max(v[k]);
                    }
                }
            }
            let sep = if i == 0 { "" } else { "," };
            let index_accessor = self.indices.iter().find(|(m, _)| *m == i).map(|(_, idx)| {
                let ioff = blob.len();
                for v in idx {
                    blob.extend_from_slice(&v.to_le_bytes());
                }
                while !blob.len().is_multiple_of(4) {
                    blob.push(0);
                }
                (ioff, idx.len())
            });
            let pos_len = 12 * tris.len() * 3;
            let _ = write!(views, "{sep}{{\"buffer\":0,\"byteOffset\":{off},\"byteLength\":{pos_len}}}");
            let num = |x: f32| if x.is_finite() { format!("{x}") } else { "0".to_string() };
            let _ = write!(
                accessors,
                "{sep}{{\"bufferView\":{i},\"componentType\":5126,\"count\":{},\"type\":\"VEC3\",\"min\":[{},{},{}],\"max\":[{},{},{}]}}",
                tris.len() * 3,
                num(lo[0]),
                num(lo[1]),
                num(lo[2]),
                num(hi[0]),
                num(hi[1]),
                num(hi[2])
            );
            let indices = match index_accessor {
                Some((ioff, n)) => {
                    extra_views.push(format!("{{\"buffer\":0,\"byteOffset\":{ioff},\"byteLength\":{}}}", 2 * n));
                    let view = self.meshes.len() + extra_views.len() - 1;
                    extra_accessors.push(format!(
                        "{{\"bufferView\":{view},\"componentType\":5123,\"count\":{n},\"type\":\"SCALAR\"}}"
                    ));
                    format!(",\"indices\":{}", self.meshes.len() + extra_accessors.len() - 1)
                }
                None => String::new(),
            };
            let _ = write!(
                meshes,
                "{sep}{{\"primitives\":[{{\"attributes\":{{\"POSITION\":{i}}},\"material\":{mat}{indices}}}]}}"
            );
            let _ = write!(nodes, "{sep}{{\"mesh\":{i}}}");
        }
        for v in &extra_views {
            views.push(',');
            views.push_str(v);
        }
        for a in &extra_accessors {
            accessors.push(',');
            accessors.push_str(a);
        }
        let mut node_count = self.meshes.len();
        let cameras = self.camera_json(&mut nodes, &mut node_count);
        let mats = self.materials_json();
        let scene_nodes: Vec<String> = (0..node_count).map(|i| i.to_string()).collect();
        format!(
            "{{\"asset\":{{\"version\":\"2.0\"}},\"extensionsUsed\":[\"KHR_materials_emissive_strength\",\"KHR_materials_specular\"],\"scene\":0,\"scenes\":[{{\"nodes\":[{}]}}],\"nodes\":[{nodes}],{cameras}\"meshes\":[{meshes}],\"materials\":[{}],\"accessors\":[{accessors}],\"bufferViews\":[{views}],\"buffers\":[{{\"byteLength\":{},\"uri\":\"data:application/octet-stream;base64,{}\"}}]}}",
            scene_nodes.join(","),
            mats.join(","),
            blob.len(),
            base64(&blob)
        )
    }
    /// The camera's node (appended to `nodes`) and the `cameras` member.
    fn camera_json(&self, nodes: &mut String, node_count: &mut usize) -> String {
        let mut cameras = String::new();
        if let Some((eye, rot, yfov)) = self.camera {
            let sep = if *node_count == 0 { "" } else { "," };
            let _ = write!(
                nodes,
                "{sep}{{\"name\":\"cam\",\"camera\":0,\"translation\":[{},{},{}],\"rotation\":[{},{},{},{}]}}",
                eye[0], eye[1], eye[2], rot[0], rot[1], rot[2], rot[3]
            );
            cameras = format!(
                "\"cameras\":[{{\"type\":\"perspective\",\"perspective\":{{\"yfov\":{yfov},\"znear\":0.001}}}}],"
            );
            *node_count += 1;
        }
        cameras
    }

    fn materials_json(&self) -> Vec<String> {
        self
            .materials
            .iter()
            .map(|m| {
                format!(
                    "{{\"pbrMetallicRoughness\":{{\"baseColorFactor\":[{},{},{},1],\"metallicFactor\":{},\"roughnessFactor\":{}}},\"emissiveFactor\":[{},{},{}],\"extensions\":{{\"KHR_materials_emissive_strength\":{{\"emissiveStrength\":{}}},\"KHR_materials_specular\":{{\"specularFactor\":{}}}}}}}",
                    m.base[0], m.base[1], m.base[2], m.metallic, m.roughness, m.emission[0], m.emission[1], m.emission[2], m.strength, m.specular
                )
            })
            .collect()
    }
}

fn base64(data: &[u8]) -> String {
    use base64::Engine;
    base64::engine::general_purpose::STANDARD.encode(data)
}
