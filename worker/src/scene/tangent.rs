//! Tangents for normal maps when the file has none: MikkTSpace, as the
//! glTF specification requires (bevy_mikktspace, a byte-identical port of
//! the reference implementation). Results are per triangle corner, so the
//! caller un-indexes the primitive.

use glam::Vec3;

struct Corners<'a> {
    positions: &'a [[f32; 3]],
    normals: Option<&'a [[f32; 3]]>,
    uv: &'a [[f32; 2]],
    triangles: &'a [[u32; 3]],
    out: Vec<[f32; 4]>,
}

impl Corners<'_> {
    fn vertex(&self, face: usize, vert: usize) -> usize {
        self.triangles[face][vert] as usize
    }
    fn face_normal(&self, face: usize) -> [f32; 3] {
        let p = |v| Vec3::from_array(self.positions[self.vertex(face, v)]);
        (p(1) - p(0)).cross(p(2) - p(0)).normalize_or_zero().to_array()
    }
}

impl bevy_mikktspace::Geometry for Corners<'_> {
    fn num_faces(&self) -> usize {
        self.triangles.len()
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.positions[self.vertex(face, vert)]
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        match self.normals {
            Some(n) => n[self.vertex(face, vert)],
            None => self.face_normal(face),
        }
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        // MikkTSpace works in the OpenGL convention, v up the image; glTF's
        // v runs down it (Blender flips v on import for the same reason), so
        // the bitangent points up the image, glTF's "+Y is up" for normal maps
        let [u, v] = self.uv[self.vertex(face, vert)];
        [u, 1.0 - v]
    }
    fn set_tangent(&mut self, t: Option<bevy_mikktspace::TangentSpace>, face: usize, vert: usize) {
        // a corner the algorithm cannot give a tangent (degenerate UVs with
        // no neighbour) gets none: the shading frame falls back to the normal's
        self.out[face * 3 + vert] = t.map(|t| t.tangent_encoded()).unwrap_or([0.0; 4]);
    }
}

/// MikkTSpace tangents (xyz, w = handedness) per triangle corner:
/// entry 3·f + k belongs to corner k of triangle f.
pub fn generate(
    positions: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
    uv: &[[f32; 2]],
    triangles: &[[u32; 3]],
) -> Vec<[f32; 4]> {
    let mut g = Corners { positions, normals, uv, triangles, out: vec![[0.0; 4]; triangles.len() * 3] };
    if bevy_mikktspace::generate_tangents(&mut g).is_err() {
        return vec![[0.0; 4]; triangles.len() * 3];
    }
    g.out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangent_follows_increasing_u() {
        // a unit quad in the xy plane facing +z, u along +x and v along −y
        // (glTF's v runs down the image): the tangent is +x
        let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]];
        let normals = [[0.0, 0.0, 1.0]; 4];
        let uv = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        let tris = [[0, 1, 2], [0, 2, 3]];
        let t = generate(&positions, Some(&normals), &uv, &tris);
        for c in &t {
            assert!((c[0] - 1.0).abs() < 1e-5 && c[1].abs() < 1e-5 && c[2].abs() < 1e-5, "{c:?}");
            assert_eq!(c[3].abs(), 1.0);
        }
        // mirrored u: the tangent flips to −x
        let uv_m = [[1.0, 1.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]];
        let t = generate(&positions, Some(&normals), &uv_m, &tris);
        assert!(t.iter().all(|c| (c[0] + 1.0).abs() < 1e-5), "{t:?}");
    }

    #[test]
    fn degenerate_uvs_do_not_produce_nan() {
        let positions = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let uv = [[0.5, 0.5]; 3];
        let t = generate(&positions, None, &uv, &[[0, 1, 2]]);
        assert!(t.iter().flatten().all(|c| c.is_finite()));
    }
}
