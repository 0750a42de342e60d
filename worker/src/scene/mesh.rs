//! glTF primitives → world-space vertex positions, faces that index them,
//! and per-vertex shading data (normals, two UV sets, vertex colours,
//! tangents). A scene that has none of these pays nothing at render time,
//! neither memory (no per-face attribute records) nor time (the integrator
//! never interpolates).

use glam::{DMat3, DMat4, DVec3, Vec2, Vec3, Vec3A, Vec4};

use super::{Face, Loader, SceneError};

/// Which per-vertex attributes a triangle has.
pub mod flags {
    pub const NORMAL: u8 = 1;
    pub const UV0: u8 = 2;
    pub const UV1: u8 = 4;
    pub const COLOR: u8 = 8;
    pub const TANGENT: u8 = 16;
}

/// A triangle's vertices in [`VertexData`] and which attributes they have.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TriangleShading {
    pub v: [u32; 3],
    pub flags: u8,
}

/// World-space vertex attributes, one entry per vertex of every primitive
/// that has any (defaults where a primitive lacks one).
#[derive(Clone, Debug, Default)]
pub struct VertexData {
    pub normal: Vec<Vec3A>,
    pub uv0: Vec<Vec2>,
    pub uv1: Vec<Vec2>,
    pub color: Vec<Vec4>,
    /// xyz world tangent, w = ±1 handedness.
    pub tangent: Vec<Vec4>,
}

/// A primitive's attributes in object space, as read.
struct PrimitiveData {
    positions: Vec<[f32; 3]>,
    normals: Option<Vec<[f32; 3]>>,
    uv: [Option<Vec<[f32; 2]>>; 2],
    colors: Option<Vec<[f32; 4]>>,
    tangents: Option<Vec<[f32; 4]>>,
    triangles: Vec<[u32; 3]>,
}

impl<'a> Loader<'a> {
    /// Adds a node's mesh once per instance transform.
    pub(super) fn load_mesh(&mut self, mesh: &gltf::Mesh<'a>, instances: &[DMat4]) -> Result<(), SceneError> {
        let mesh_name = format!("mesh {} ({})", mesh.index(), mesh.name().unwrap_or("unnamed"));
        if mesh.weights().is_some() || mesh.primitives().any(|p| p.morph_targets().next().is_some()) {
            self.warn.add("morph targets are not modelled (the base shape is used)", "mesh", &mesh_name);
        }
        for (pi, prim) in mesh.primitives().enumerate() {
            let element = format!("{mesh_name}, primitive {pi}");
            use gltf::mesh::Mode;
            let mode = prim.mode();
            if matches!(mode, Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip) {
                self.warn.add(format!("{mode:?} primitives are not modelled (skipped)"), "mesh", &mesh_name);
                continue;
            }
            let Some(data) = self.read_primitive(&prim, &element)? else { continue };
            let material = self.material_index(&prim);
            let data = self.with_tangents(data, material);
            for world in instances {
                self.add_primitive(&data, material, *world, &element)?;
            }
        }
        Ok(())
    }

    /// Our material index of a primitive (glTF's default material last).
    pub(super) fn material_index(&self, prim: &gltf::Primitive<'_>) -> u32 {
        match prim.material().index() {
            Some(i) => self.material_of[i],
            None => (self.materials.len() - 1) as u32,
        }
    }

    /// POSITION is VEC3 (of FLOAT, or of the integers KHR_mesh_quantization
    /// allows) and every attribute has the shape glTF allows (the reader
    /// trusts them; it asserts them only in debug builds).
    fn check_attribute_shapes(&mut self, prim: &gltf::Primitive<'a>, element: &str) -> Result<(), SceneError> {
        use super::quantized::Storage;
        let pos_acc =
            prim.get(&gltf::Semantic::Positions).ok_or_else(|| self.invalid(element, "has no POSITION attribute"))?;
        self.check_accessor(&pos_acc, element, "POSITION")?;
        if pos_acc.dimensions() != gltf::accessor::Dimensions::Vec3
            || !Storage::FloatOrInteger.allows(pos_acc.data_type(), pos_acc.normalized())
        {
            return Err(self.invalid(
                element,
                format!(
                    "POSITION accessor {} must be VEC3 of FLOAT (or of 8- or 16-bit integers, KHR_mesh_quantization), found {:?} of {:?}",
                    pos_acc.index(),
                    pos_acc.dimensions(),
                    pos_acc.data_type()
                ),
            ));
        }
        for (sem, acc) in prim.attributes() {
            use gltf::accessor::{DataType as D, Dimensions as V};
            use gltf::Semantic as S;
            // the reader trusts these shapes (it asserts them only in debug builds)
            let (dims, data, normalized) = (acc.dimensions(), acc.data_type(), acc.normalized());
            let shape_ok = match sem {
                S::Normals => dims == V::Vec3 && Storage::FloatOrNormalizedSigned.allows(data, normalized),
                S::Tangents => dims == V::Vec4 && Storage::FloatOrNormalizedSigned.allows(data, normalized),
                S::TexCoords(_) => dims == V::Vec2 && Storage::FloatOrInteger.allows(data, normalized),
                S::Colors(_) => matches!(dims, V::Vec3 | V::Vec4) && matches!(data, D::F32 | D::U8 | D::U16),
                _ => true,
            };
            if !shape_ok {
                return Err(self.invalid(
                    element,
                    format!("{sem:?} accessor {} cannot be {dims:?} of {data:?} (glTF 2.0 §3.7.2.1)", acc.index()),
                ));
            }
            match sem {
                S::Normals | S::TexCoords(0 | 1) | S::Colors(0) | S::Tangents => {
                    self.check_accessor(&acc, element, &format!("{sem:?}"))?
                }
                S::TexCoords(n) => self.warn.add(format!("TEXCOORD_{n} is not used (0 and 1 are)"), "mesh", element),
                S::Colors(n) => self.warn.add(format!("COLOR_{n} is not used (COLOR_0 is)"), "mesh", element),
                _ => {}
            }
        }
        Ok(())
    }

    /// The primitive's indices (or 0..n when it has none), shape-checked.
    fn read_indices<'s, F>(
        &self,
        prim: &gltf::Primitive<'a>,
        reader: &gltf::mesh::Reader<'a, 's, F>,
        n: usize,
        element: &str,
    ) -> Result<Vec<u32>, SceneError>
    where
        F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'s [u8]>,
    {
        Ok(match prim.indices() {
            Some(acc) => {
                self.check_accessor(&acc, element, "indices")?;
                use gltf::accessor::DataType as D;
                if acc.dimensions() != gltf::accessor::Dimensions::Scalar
                    || !matches!(acc.data_type(), D::U8 | D::U16 | D::U32)
                {
                    return Err(self.invalid(
                        element,
                        format!("indices accessor {} must be SCALAR unsigned integers", acc.index()),
                    ));
                }
                reader
                    .read_indices()
                    .ok_or_else(|| self.invalid(element, "index data is missing"))?
                    .into_u32()
                    .collect()
            }
            None => (0..n as u32).collect(),
        })
    }

    fn read_primitive(
        &mut self,
        prim: &gltf::Primitive<'a>,
        element: &str,
    ) -> Result<Option<PrimitiveData>, SceneError> {
        if let Some(ext) = prim.extension_value("KHR_draco_mesh_compression") {
            return self.read_draco_primitive(prim, ext, element).map(Some);
        }
        self.check_attribute_shapes(prim, element)?;
        let buffers = self.buffers;
        let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(|d| &d.0[..]);
        let reader = prim.reader(get);
        let attribute = |sem: gltf::Semantic| prim.get(&sem);
        let positions: Vec<[f32; 3]> = attribute(gltf::Semantic::Positions)
            .and_then(|a| super::quantized::read(a, get))
            .ok_or_else(|| self.invalid(element, "POSITION data is missing"))?;
        self.check_finite(&positions, element)?;
        let n = positions.len();
        let indices = self.read_indices(prim, &reader, n, element)?;
        self.check_in_range(&indices, n, element)?;
        // attributes of the wrong length are malformed; say which
        let sized = |len: usize, what: &str| -> Result<(), SceneError> {
            if len == n {
                Ok(())
            } else {
                Err(self.invalid(element, format!("{what} has {len} entries for {n} vertices")))
            }
        };
        use gltf::Semantic as S;
        let normals: Option<Vec<[f32; 3]>> = attribute(S::Normals).and_then(|a| super::quantized::read(a, get));
        let uv = |set| attribute(S::TexCoords(set)).and_then(|a| super::quantized::read::<2, _>(a, get));
        let (uv0, uv1) = (uv(0), uv(1));
        let colors: Option<Vec<[f32; 4]>> = reader.read_colors(0).map(|r| r.into_rgba_f32().collect());
        let tangents: Option<Vec<[f32; 4]>> = attribute(S::Tangents).and_then(|a| super::quantized::read(a, get));
        for (len, what) in [
            (normals.as_ref().map(Vec::len), "NORMAL"),
            (uv0.as_ref().map(Vec::len), "TEXCOORD_0"),
            (uv1.as_ref().map(Vec::len), "TEXCOORD_1"),
            (colors.as_ref().map(Vec::len), "COLOR_0"),
            (tangents.as_ref().map(Vec::len), "TANGENT"),
        ] {
            if let Some(len) = len {
                sized(len, what)?;
            }
        }
        let triangles = assemble_triangles(prim.mode(), &indices);
        Ok(Some(PrimitiveData { positions, normals, uv: [uv0, uv1], colors, tangents, triangles }))
    }

    /// Every position is finite.
    fn check_finite(&self, positions: &[[f32; 3]], element: &str) -> Result<(), SceneError> {
        match positions.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            Some(i) => Err(self.invalid(element, format!("vertex {i} has a NaN or infinite position"))),
            None => Ok(()),
        }
    }

    /// Every index names one of the primitive's `n` vertices.
    fn check_in_range(&self, indices: &[u32], n: usize, element: &str) -> Result<(), SceneError> {
        match indices.iter().find(|&&i| i as usize >= n) {
            Some(bad) => {
                Err(self.invalid(element, format!("index {bad} is out of range: the primitive has {n} vertices")))
            }
            None => Ok(()),
        }
    }

    /// A `KHR_draco_mesh_compression` primitive: its bitstream decoded,
    /// then the checks the uncompressed reader makes on what it read.
    fn read_draco_primitive(
        &mut self,
        prim: &gltf::Primitive<'a>,
        ext: &serde_json::Value,
        element: &str,
    ) -> Result<PrimitiveData, SceneError> {
        let view = ext
            .get("bufferView")
            .and_then(|v| v.as_u64())
            .and_then(|i| self.doc.views().nth(i as usize))
            .ok_or_else(|| self.invalid(element, "KHR_draco_mesh_compression names no bufferView of the file"))?;
        let bytes = self
            .buffers
            .get(view.buffer().index())
            .and_then(|b| b.0.get(view.offset()..view.offset().checked_add(view.length())?))
            .ok_or_else(|| {
                self.invalid(element, format!("Draco bufferView {} lies outside its buffer", view.index()))
            })?;
        let d = super::draco::decode(prim, ext, bytes).map_err(|problem| self.invalid(element, problem))?;
        self.check_finite(&d.positions, element)?;
        self.check_in_range(&d.indices, d.positions.len(), element)?;
        let triangles = assemble_triangles(gltf::mesh::Mode::Triangles, &d.indices);
        let (normals, uv, colors, tangents) = (d.normals, d.uv, d.colors, d.tangents);
        Ok(PrimitiveData { positions: d.positions, normals, uv, colors, tangents, triangles })
    }

    /// Normal-mapped or anisotropic primitives without TANGENT get
    /// MikkTSpace tangents (the glTF specification's rule), computed in
    /// object space.
    fn with_tangents(&mut self, mut d: PrimitiveData, material: u32) -> PrimitiveData {
        let Some(set) = self.materials[material as usize].tangent_uv_set() else { return d };
        if d.tangents.is_some() {
            return d;
        }
        let Some(uv) = d.uv[set.min(1) as usize].clone() else { return d };
        let tangents = super::tangent::generate(&d.positions, d.normals.as_deref(), &uv, &d.triangles);
        // tangents are per corner: un-index the primitive
        let corners: Vec<usize> = d.triangles.iter().flat_map(|t| t.map(|i| i as usize)).collect();
        let pick = |v: &Vec<[f32; 2]>| corners.iter().map(|&i| v[i]).collect::<Vec<_>>();
        d.positions = corners.iter().map(|&i| d.positions[i]).collect();
        d.normals = d.normals.map(|n| corners.iter().map(|&i| n[i]).collect());
        d.uv = [d.uv[0].as_ref().map(pick), d.uv[1].as_ref().map(pick)];
        d.colors = d.colors.map(|c| corners.iter().map(|&i| c[i]).collect());
        d.tangents = Some(tangents);
        d.triangles = (0..d.triangles.len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
        d
    }

    fn add_primitive(
        &mut self,
        d: &PrimitiveData,
        material: u32,
        world: DMat4,
        element: &str,
    ) -> Result<(), SceneError> {
        let flip = world.determinant() < 0.0;
        let mut f = 0u8;
        for (has, bit) in [
            (d.normals.is_some(), flags::NORMAL),
            (d.uv[0].is_some(), flags::UV0),
            (d.uv[1].is_some(), flags::UV1),
            (d.colors.is_some(), flags::COLOR),
            (d.tangents.is_some(), flags::TANGENT),
        ] {
            if has {
                f |= bit;
            }
        }
        // only materials that read them need UVs; normals and colours always shade
        let base = self.vertices.normal.len() as u32;
        if f != 0 {
            self.push_vertices(d, world)?;
        }
        let first = self.positions.len() as u32;
        self.positions.extend(d.positions.iter().map(|p| {
            let w = world.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            Vec3::new(w.x as f32, w.y as f32, w.z as f32)
        }));
        for &[a, b, c] in &d.triangles {
            let (a, b) = if flip { (b, a) } else { (a, b) };
            let face = Face { v: [first + a, first + b, first + c], material };
            let t = face.triangle(&self.positions);
            if !(within_limit(t.v0) && within_limit(t.v1) && within_limit(t.v2)) {
                return Err(self.invalid(
                    element,
                    format!("a vertex is not finite or lies beyond ±{MAX_COORDINATE:e} after the node transform"),
                ));
            }
            // Degenerate triangles have no area: they can never be hit or
            // sampled, so dropping them keeps NaN out of normals and pdfs.
            if t.area() > 0.0 && t.cross().normalize_or_zero() != Vec3A::ZERO {
                // attribute records exist from the first face that has any
                // (the faces before it get flat ones)
                if f != 0 || !self.shading.is_empty() {
                    self.shading.resize(self.faces.len(), TriangleShading::default());
                    self.shading.push(TriangleShading { v: [base + a, base + b, base + c], flags: f });
                }
                self.faces.push(face);
            }
        }
        Ok(())
    }

    fn push_vertices(&mut self, d: &PrimitiveData, world: DMat4) -> Result<(), SceneError> {
        let lin = DMat3::from_mat4(world);
        let normal_m = lin.inverse().transpose();
        let handed = if world.determinant() < 0.0 { -1.0 } else { 1.0 };
        let v3 = |p: DVec3| Vec3A::new(p.x as f32, p.y as f32, p.z as f32);
        let vd = &mut self.vertices;
        for i in 0..d.positions.len() {
            let n = d.normals.as_ref().map(|n| {
                let v = normal_m * DVec3::new(n[i][0] as f64, n[i][1] as f64, n[i][2] as f64);
                v3(v).normalize_or_zero()
            });
            vd.normal.push(n.filter(|n| n.is_finite()).unwrap_or(Vec3A::ZERO));
            for (set, out) in [(0, &mut vd.uv0), (1, &mut vd.uv1)] {
                let uv = d.uv[set].as_ref().map(|u| Vec2::new(u[i][0], u[i][1])).unwrap_or(Vec2::ZERO);
                out.push(if uv.is_finite() { uv } else { Vec2::ZERO });
            }
            let c = d.colors.as_ref().map(|c| Vec4::from_array(c[i])).unwrap_or(Vec4::ONE);
            vd.color.push(if c.is_finite() { c.max(Vec4::ZERO) } else { Vec4::ONE });
            let t = d.tangents.as_ref().map(|t| {
                let v = lin * DVec3::new(t[i][0] as f64, t[i][1] as f64, t[i][2] as f64);
                let w = if t[i][3] < 0.0 { -1.0 } else { 1.0 };
                v3(v).normalize_or_zero().extend(w * handed)
            });
            vd.tangent.push(t.filter(|t| t.is_finite()).unwrap_or(Vec4::ZERO));
        }
        Ok(())
    }
}

/// The world transforms of a node's mesh: the node's own, or one per
/// `EXT_mesh_gpu_instancing` instance (TRANSLATION, ROTATION, SCALE).
pub(super) fn instance_transforms(
    l: &Loader<'_>,
    node: &gltf::Node<'_>,
    world: DMat4,
) -> Result<Vec<DMat4>, SceneError> {
    let Some(ext) = node.extension_value("EXT_mesh_gpu_instancing") else { return Ok(vec![world]) };
    let element = format!("node {} EXT_mesh_gpu_instancing", node.index());
    let attrs = ext.get("attributes").and_then(|a| a.as_object());
    let accessor = |name: &str| -> Result<Option<gltf::Accessor<'_>>, SceneError> {
        let Some(i) = attrs.and_then(|a| a.get(name)).and_then(|v| v.as_u64()) else { return Ok(None) };
        let acc = l
            .doc
            .accessors()
            .nth(i as usize)
            .ok_or_else(|| l.invalid(&element, format!("{name} names accessor {i}, which does not exist")))?;
        l.check_accessor(&acc, &element, name)?;
        // FLOAT, or what KHR_mesh_quantization allows: a rotation in
        // normalised 8- or 16-bit integers, a translation or scale in any
        use super::quantized::Storage;
        let storage = if name == "ROTATION" { Storage::FloatOrNormalizedSigned } else { Storage::FloatOrInteger };
        if !storage.allows(acc.data_type(), acc.normalized()) {
            return Err(l.invalid(
                &element,
                format!(
                    "{name} cannot be {:?}{} (FLOAT, or the integers KHR_mesh_quantization allows)",
                    acc.data_type(),
                    if acc.normalized() { " normalized" } else { "" }
                ),
            ));
        }
        let want = if name == "ROTATION" { gltf::accessor::Dimensions::Vec4 } else { gltf::accessor::Dimensions::Vec3 };
        if acc.dimensions() != want {
            return Err(l.invalid(&element, format!("{name} must be {want:?}, found {:?}", acc.dimensions())));
        }
        Ok(Some(acc))
    };
    let buffers = l.buffers;
    let get = |b: gltf::Buffer<'_>| buffers.get(b.index()).map(|d| &d.0[..]);
    let t = accessor("TRANSLATION")?.and_then(|a| super::quantized::read::<3, _>(a, get));
    let s = accessor("SCALE")?.and_then(|a| super::quantized::read::<3, _>(a, get));
    let r = accessor("ROTATION")?.and_then(|a| super::quantized::read::<4, _>(a, get));
    let n = [t.as_ref().map(Vec::len), s.as_ref().map(Vec::len), r.as_ref().map(Vec::len)]
        .into_iter()
        .flatten()
        .max()
        .unwrap_or(0);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let tr = t.as_ref().and_then(|v| v.get(i)).copied().unwrap_or([0.0; 3]);
        let sc = s.as_ref().and_then(|v| v.get(i)).copied().unwrap_or([1.0; 3]);
        let ro = r.as_ref().and_then(|v| v.get(i)).copied().unwrap_or([0.0, 0.0, 0.0, 1.0]);
        let d = |a: [f32; 3]| DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
        let q = glam::DQuat::from_xyzw(ro[0] as f64, ro[1] as f64, ro[2] as f64, ro[3] as f64).normalize();
        let m = world * DMat4::from_scale_rotation_translation(d(sc), q, d(tr));
        if !m.is_finite() {
            return Err(l.invalid(&element, format!("instance {i} has a NaN or infinite transform")));
        }
        out.push(m);
    }
    Ok(out)
}

/// The largest coordinate accepted: far beyond any real scene (in metres,
/// 7 AU), and small enough that the BVH's box areas and costs stay finite
/// in f32 (obvhs misbuilds trees whose bounds overflow).
pub const MAX_COORDINATE: f32 = 1e12;

/// Finite and within ±[`MAX_COORDINATE`].
pub(super) fn within_limit(v: Vec3A) -> bool {
    v.is_finite() && v.abs().max_element() <= MAX_COORDINATE
}

/// The box around the corners of `faces` (+∞ / −∞ for none).
pub(super) fn face_bounds(faces: &[Face], positions: &[Vec3]) -> (Vec3A, Vec3A) {
    let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
    for f in faces {
        for v in f.v {
            let v = Vec3A::from(positions[v as usize]);
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo, hi)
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
