//! `KHR_draco_mesh_compression`: a primitive whose attributes and indices
//! are one Draco bitstream in a buffer view (Blender's *Compression* export,
//! `draco_transcoder`), decoded by the pure-Rust `draco-core`. The decoded
//! vertex attributes become the same arrays the uncompressed reader gives.

use draco_core::{DecoderBuffer, Mesh, MeshDecoder, PointAttribute};
use serde_json::Value;

/// What a Draco primitive decodes to (the loader's `PrimitiveData` fields).
pub(super) struct Decoded {
    pub positions: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    pub uv: [Option<Vec<[f32; 2]>>; 2],
    pub colors: Option<Vec<[f32; 4]>>,
    pub tangents: Option<Vec<[f32; 4]>>,
    pub indices: Vec<u32>,
}

/// Decodes the primitive's bitstream: `ext` is its extension object, `view`
/// the bytes of the buffer view it names. The error is the problem's text.
pub(super) fn decode(prim: &gltf::Primitive<'_>, ext: &Value, view: &[u8]) -> Result<Decoded, String> {
    if prim.mode() != gltf::mesh::Mode::Triangles {
        return Err(format!("a Draco primitive must be TRIANGLES, not {:?}", prim.mode()));
    }
    let mut mesh = Mesh::new();
    MeshDecoder::new()
        .decode(&mut DecoderBuffer::new(view), &mut mesh)
        .map_err(|e| format!("its Draco bitstream does not decode ({e})"))?;
    let ids = ext.get("attributes").and_then(Value::as_object).ok_or("KHR_draco_mesh_compression has no attributes")?;
    let n = mesh.num_points();
    let attribute = |name: &str| -> Result<Option<(&PointAttribute, bool)>, String> {
        let Some(id) = ids.get(name) else { return Ok(None) };
        let id = id.as_u64().filter(|&i| i <= u32::MAX as u64).ok_or(format!("its {name} id is not a number"))?;
        let a = mesh
            .attribute_by_unique_id(id as u32)
            .ok_or(format!("its Draco bitstream has no attribute {id} (its {name})"))?;
        let normalized = prim.get(&semantic(name)).is_some_and(|acc| acc.normalized()) || a.normalized();
        Ok(Some((a, normalized)))
    };
    let read = |name: &str, components: usize| -> Result<Option<Vec<f32>>, String> {
        Ok(attribute(name)?.map(|(a, normalized)| {
            let mut v = a.read_f32s(n, components);
            if normalized {
                // a normalised integer attribute keeps glTF's meaning
                if let Some((bits, signed)) = integer_width(a.data_type()) {
                    v.iter_mut().for_each(|c| *c = super::quantized::unnormalize(*c, bits, signed));
                }
            }
            v
        }))
    };
    let arrays = |v: Vec<f32>| -> Vec<[f32; 3]> { v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect() };
    let positions = arrays(read("POSITION", 3)?.ok_or("its Draco extension has no POSITION")?);
    let normals = read("NORMAL", 3)?.map(arrays);
    let uv = |set: u32| -> Result<Option<Vec<[f32; 2]>>, String> {
        Ok(read(&format!("TEXCOORD_{set}"), 2)?.map(|v| v.chunks_exact(2).map(|c| [c[0], c[1]]).collect()))
    };
    let four = |v: Vec<f32>| -> Vec<[f32; 4]> { v.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect() };
    let colors = match attribute("COLOR_0")? {
        None => None,
        Some((a, _)) => {
            let rgb = a.num_components() == 3;
            read("COLOR_0", 4)?.map(|v| {
                let mut c = four(v);
                if rgb {
                    c.iter_mut().for_each(|c| c[3] = 1.0);
                }
                c
            })
        }
    };
    let tangents = read("TANGENT", 4)?.map(four);
    let indices = mesh.faces().iter().flat_map(|f| f.map(|p| p.0)).collect();
    Ok(Decoded { positions, normals, uv: [uv(0)?, uv(1)?], colors, tangents, indices })
}

fn semantic(name: &str) -> gltf::Semantic {
    match name {
        "POSITION" => gltf::Semantic::Positions,
        "NORMAL" => gltf::Semantic::Normals,
        "TANGENT" => gltf::Semantic::Tangents,
        "COLOR_0" => gltf::Semantic::Colors(0),
        "TEXCOORD_1" => gltf::Semantic::TexCoords(1),
        _ => gltf::Semantic::TexCoords(0),
    }
}

/// The bits and signedness of an integer type a normalised attribute may
/// have; None for floats.
fn integer_width(t: draco_core::draco_types::DataType) -> Option<(u32, bool)> {
    use draco_core::draco_types::DataType as T;
    Some(match t {
        T::Uint8 => (8, false),
        T::Int8 => (8, true),
        T::Uint16 => (16, false),
        T::Int16 => (16, true),
        _ => return None,
    })
}
