//! Vertex attributes as `f32`, whatever `KHR_mesh_quantization` lets a
//! file store them as: positions and texture coordinates in 8- or 16-bit
//! integers, normalised or not, normals and tangents in normalised 8- or
//! 16-bit integers (what `gltfpack` writes by default). The `gltf` crate's
//! reader reads positions, normals and tangents only as floats.

use gltf::accessor::{DataType, Item, Iter};

/// The component types an attribute may have with the quantized ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Storage {
    /// FLOAT or normalised BYTE / SHORT (quantized NORMAL, TANGENT).
    FloatOrNormalizedSigned,
    /// FLOAT or any 8- or 16-bit integer, normalised or not (quantized
    /// POSITION and TEXCOORD).
    FloatOrInteger,
}

impl Storage {
    /// Whether an accessor of `data` (`normalized`) may hold the attribute.
    pub(super) fn allows(self, data: DataType, normalized: bool) -> bool {
        use DataType as D;
        match self {
            Storage::FloatOrNormalizedSigned => data == D::F32 || (normalized && matches!(data, D::I8 | D::I16)),
            Storage::FloatOrInteger => matches!(data, D::F32 | D::I8 | D::U8 | D::I16 | D::U16),
        }
    }
}

/// The accessor's elements as floats: a normalised integer c becomes
/// c / (2^bits − 1) unsigned and max(c / (2^(bits−1) − 1), −1) signed (glTF
/// 2.0 §3.11; the unsigned ones by the `gltf` crate's own formula, so that
/// normalised texture coordinates keep their bits), an unnormalised one
/// its value. None for another component type or unreadable data.
pub(super) fn read<'a, const N: usize, F>(acc: gltf::Accessor<'a>, get: F) -> Option<Vec<[f32; N]>>
where
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'a [u8]>,
    [f32; N]: Item,
    [i8; N]: Item,
    [u8; N]: Item,
    [i16; N]: Item,
    [u16; N]: Item,
{
    let normalized = acc.normalized();
    match acc.data_type() {
        DataType::F32 => Some(Iter::<[f32; N]>::new(acc, get)?.collect()),
        DataType::I8 if normalized => each(acc, get, |c: i8| unnormalize(c as f32, 8, true)),
        DataType::I16 if normalized => each(acc, get, |c: i16| unnormalize(c as f32, 16, true)),
        DataType::U8 if normalized => each(acc, get, |c: u8| unnormalize(c as f32, 8, false)),
        DataType::U16 if normalized => each(acc, get, |c: u16| unnormalize(c as f32, 16, false)),
        DataType::I8 => each(acc, get, |c: i8| c as f32),
        DataType::I16 => each(acc, get, |c: i16| c as f32),
        DataType::U8 => each(acc, get, |c: u8| c as f32),
        DataType::U16 => each(acc, get, |c: u16| c as f32),
        DataType::U32 => None,
    }
}

/// A normalised integer `c` of `bits` bits as the float it stands for:
/// c / (2^bits − 1) unsigned, max(c / (2^(bits−1) − 1), −1) signed.
#[inline]
pub(super) fn unnormalize(c: f32, bits: u32, signed: bool) -> f32 {
    let max = if signed { (1u32 << (bits - 1)) - 1 } else { (1u32 << bits) - 1 };
    let v = c * (max as f32).recip();
    if signed {
        v.max(-1.0)
    } else {
        v
    }
}

fn each<'a, T, const N: usize, F>(acc: gltf::Accessor<'a>, get: F, to_f32: impl Fn(T) -> f32) -> Option<Vec<[f32; N]>>
where
    T: Copy,
    [T; N]: Item,
    F: Clone + Fn(gltf::Buffer<'a>) -> Option<&'a [u8]>,
{
    Some(Iter::<[T; N]>::new(acc, get)?.map(|v| v.map(&to_f32)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantized_storage_is_allowed_where_the_extension_allows_it() {
        use DataType as D;
        assert!(Storage::FloatOrNormalizedSigned.allows(D::I8, true));
        assert!(!Storage::FloatOrNormalizedSigned.allows(D::I8, false));
        assert!(!Storage::FloatOrNormalizedSigned.allows(D::U16, true));
        assert!(Storage::FloatOrInteger.allows(D::U16, false) && !Storage::FloatOrInteger.allows(D::U32, false));
    }
}
