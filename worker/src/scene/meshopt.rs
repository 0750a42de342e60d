//! `EXT_meshopt_compression` (gltfpack's `-c`, gltf-transform's `meshopt`,
//! Blender's exporter): buffer views whose bytes are meshoptimizer streams
//! in another buffer, decoded at load by the pure-Rust `meshoptimizer-rs`
//! into the view's own bytes, so that everything after reads them as an
//! uncompressed file. The *fallback* buffers such a file leaves without
//! data start as zeros and are filled by the decoding.

use gltf::buffer::Data;
use meshoptimizer_rs::codec::{decode_buffer_view, Filter, Mode};
use meshoptimizer_rs::{Limits, Workspace};
use serde_json::Value;

const EXT: &str = "EXT_meshopt_compression";

/// The file's buffers (`import_buffers` of the `gltf` crate, but a meshopt
/// fallback buffer without a `uri` gets `byteLength` zeros instead of
/// failing as a missing binary chunk), with every compressed view decoded.
pub(super) fn import_buffers(
    document: &gltf::Document,
    base: Option<&std::path::Path>,
    mut blob: Option<Vec<u8>>,
) -> Result<Vec<Data>, String> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let fallback = buffer.extension_value(EXT).and_then(|e| e.get("fallback")).and_then(Value::as_bool);
        let data = match (buffer.source(), fallback) {
            (gltf::buffer::Source::Bin, Some(true)) => Data(vec![0; buffer.length().next_multiple_of(4)]),
            (source, _) => Data::from_source_and_blob(source, base, &mut blob).map_err(|e| match e {
                gltf::Error::Io(err) => format!("a buffer could not be read: {err}"),
                other => format!("a buffer could not be loaded: {other}"),
            })?,
        };
        if data.len() < buffer.length() {
            return Err(format!("buffer {} has {} bytes of its {}", buffer.index(), data.len(), buffer.length()));
        }
        buffers.push(data);
    }
    decode_views(document, &mut buffers)?;
    Ok(buffers)
}

/// Decodes each compressed view into its own bytes.
fn decode_views(document: &gltf::Document, buffers: &mut [Data]) -> Result<(), String> {
    let mut workspace = Workspace::new(Limits::default());
    for view in document.views() {
        let Some(ext) = view.extension_value(EXT) else { continue };
        let what = || format!("bufferView {} ({EXT})", view.index());
        let number = |k: &str| ext.get(k).and_then(Value::as_u64).map(|n| n as usize);
        let (source_buffer, offset, length, stride, count) = match (
            number("buffer"),
            number("byteOffset").unwrap_or(0),
            number("byteLength"),
            number("byteStride"),
            number("count"),
        ) {
            (Some(b), o, Some(l), Some(s), Some(c)) => (b, o, l, s, c),
            _ => return Err(format!("{} needs buffer, byteLength, byteStride and count", what())),
        };
        let mode = match ext.get("mode").and_then(Value::as_str) {
            Some("ATTRIBUTES") => Mode::Attributes,
            Some("TRIANGLES") => Mode::Triangles,
            Some("INDICES") => Mode::Indices,
            other => return Err(format!("{} has mode {other:?}: ATTRIBUTES, TRIANGLES or INDICES", what())),
        };
        let filter = match ext.get("filter").and_then(Value::as_str).unwrap_or("NONE") {
            "NONE" => Filter::None,
            "OCTAHEDRAL" => Filter::Octahedral,
            "QUATERNION" => Filter::Quaternion,
            "EXPONENTIAL" => Filter::Exponential,
            other => {
                return Err(format!("{} has filter {other:?}: NONE, OCTAHEDRAL, QUATERNION or EXPONENTIAL", what()))
            }
        };
        let source = buffers
            .get(source_buffer)
            .and_then(|b| b.0.get(offset..offset.checked_add(length)?))
            .ok_or_else(|| format!("{}'s compressed bytes lie outside buffer {source_buffer}", what()))?;
        let decoded = decode_buffer_view(mode, filter, count, stride, source, &mut workspace)
            .map_err(|e| format!("{} does not decode ({e:?})", what()))?;
        if decoded.len() != view.length() {
            return Err(format!("{} decodes to {} bytes for its byteLength {}", what(), decoded.len(), view.length()));
        }
        let target = buffers
            .get_mut(view.buffer().index())
            .and_then(|b| b.0.get_mut(view.offset()..view.offset().checked_add(view.length())?))
            .ok_or_else(|| format!("{} lies outside buffer {}", what(), view.buffer().index()))?;
        target.copy_from_slice(&decoded);
    }
    Ok(())
}
