//! Bytes → a validated glTF document, its buffers and images. Before the
//! `gltf` crate sees the JSON we (1) refuse required extensions we do not
//! model, naming them, instead of the crate's "not valid glTF", (2) give a
//! scene without `nodes` an empty list (valid glTF 2.0 that gltf-json 1.4.1
//! rejects), and (3) clear `extensionsRequired` once checked, because the
//! crate refuses some the renderer models itself (EXT_mesh_gpu_instancing).

use std::path::Path;

use serde_json::Value;

use super::texture::{Texture, Wrap};
use super::warnings::Warnings;
use super::SceneError;

/// Extensions this renderer models, so files that require them render.
pub const SUPPORTED_EXTENSIONS: [&str; 18] = [
    "KHR_materials_emissive_strength",
    "KHR_lights_punctual",
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_materials_clearcoat",
    "KHR_materials_sheen",
    "KHR_materials_anisotropy",
    "KHR_materials_iridescence",
    "KHR_materials_dispersion",
    "KHR_materials_transmission",
    "KHR_materials_volume",
    "KHR_materials_unlit",
    "KHR_texture_transform",
    "EXT_mesh_gpu_instancing",
    "EXT_texture_webp",
    "KHR_mesh_quantization",
    "KHR_draco_mesh_compression",
    "EXT_meshopt_compression",
];

/// Extensions that may be used (not required): warned about elsewhere, or
/// harmless to ignore.
const IGNORED_QUIETLY: [&str; 1] = ["KHR_materials_variants"];

pub struct Parsed {
    pub document: gltf::Document,
    pub buffers: Vec<gltf::buffer::Data>,
}

const GLB_MAGIC: &[u8; 4] = b"glTF";

/// Parses `.gltf` JSON or a `.glb`; `base` resolves relative URIs.
pub fn parse(bytes: &[u8], base: Option<&Path>, path: &Path, warn: &mut Warnings) -> Result<Parsed, SceneError> {
    let parse_err = |message: String| SceneError::Parse { path: path.to_path_buf(), message };
    let (json, blob) = if bytes.starts_with(GLB_MAGIC) {
        // the gltf crate subtracts the header's size from this length unchecked
        let length = bytes.get(8..12).map(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]));
        if length.is_none_or(|l| l < 12) {
            return Err(parse_err(format!("the GLB header's length {length:?} is shorter than the header")));
        }
        let glb = gltf::Glb::from_slice(bytes).map_err(|e| parse_err(e.to_string()))?;
        (glb.json.into_owned(), glb.bin.map(|b| b.into_owned()))
    } else {
        (bytes.to_vec(), None)
    };
    let mut root: Value =
        serde_json::from_slice(&json).map_err(|e| parse_err(format!("the JSON is malformed: {e}")))?;
    check_extensions(&mut root, path, warn)?;
    use_webp_sources(&mut root);
    check_accessor_indices(&root).map_err(parse_err)?;
    check_what_the_reader_unwraps(&root).map_err(parse_err)?;
    if let Some(scenes) = root.get_mut("scenes").and_then(Value::as_array_mut) {
        for s in scenes.iter_mut().filter_map(Value::as_object_mut) {
            s.entry("nodes").or_insert_with(|| Value::Array(Vec::new()));
        }
    }
    let decoded = draco_decoded_accessors(&root);
    let root: gltf::json::Root = serde_json::from_value(root).map_err(|e| parse_err(e.to_string()))?;
    let document = validated(root, &decoded).map_err(|e| parse_err(e.to_string()))?;
    let buffers = super::meshopt::import_buffers(&document, base, blob).map_err(parse_err)?;
    Ok(Parsed { document, buffers })
}

/// The accessors whose data a `KHR_draco_mesh_compression` bitstream holds
/// (those of primitives with the extension), which need no bufferView.
fn draco_decoded_accessors(root: &Value) -> Vec<u64> {
    let meshes = root.get("meshes").and_then(Value::as_array).map(Vec::as_slice).unwrap_or(&[]);
    let prims = meshes.iter().filter_map(|m| m.get("primitives").and_then(Value::as_array)).flatten();
    let draco = prims.filter(|p| p.get("extensions").and_then(|e| e.get("KHR_draco_mesh_compression")).is_some());
    let mut out: Vec<u64> = draco
        .flat_map(|p| {
            let attributes = p.get("attributes").and_then(Value::as_object).into_iter().flat_map(|a| a.values());
            attributes.chain(p.get("indices")).filter_map(Value::as_u64).collect::<Vec<_>>()
        })
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The `gltf` crate's validation of `root`, less its one complaint that a
/// Draco-decoded accessor (`decoded`) has no bufferView: the extension
/// leaves them without one on purpose, and the crate does not know it.
fn validated(root: gltf::json::Root, decoded: &[u64]) -> Result<gltf::Document, gltf::Error> {
    use gltf::json::validation::{Error, Validate};
    let mut errors = Vec::new();
    root.validate(&root, gltf::json::Path::new, &mut |path, error| errors.push((path(), error)));
    errors.retain(|(path, error)| {
        let draco_view = decoded.iter().any(|i| path.as_str() == format!("accessors[{i}].bufferView"));
        !(draco_view && matches!(error, Error::Missing))
    });
    if errors.is_empty() {
        Ok(gltf::Document::from_json_without_validation(root))
    } else {
        Err(gltf::Error::Validation(errors))
    }
}

/// Every accessor a mesh primitive names exists: gltf-json 1.4.1's
/// validation indexes the POSITION accessor without a bounds check and
/// panics on a file that names a missing one.
fn check_accessor_indices(root: &Value) -> Result<(), String> {
    let n = root.get("accessors").and_then(Value::as_array).map_or(0, Vec::len) as u64;
    let meshes = root.get("meshes").and_then(Value::as_array).map(Vec::as_slice).unwrap_or(&[]);
    for (m, mesh) in meshes.iter().enumerate() {
        let prims = mesh.get("primitives").and_then(Value::as_array).map(Vec::as_slice).unwrap_or(&[]);
        for (p, prim) in prims.iter().enumerate() {
            let attrs = prim.get("attributes").and_then(Value::as_object);
            let targets = prim.get("targets").and_then(Value::as_array).map(Vec::as_slice).unwrap_or(&[]);
            let named = attrs
                .into_iter()
                .chain(targets.iter().filter_map(Value::as_object))
                .flat_map(|o| o.iter().map(|(k, v)| (k.as_str(), v)))
                .chain(prim.get("indices").map(|v| ("indices", v)));
            for (what, v) in named {
                match v.as_u64() {
                    Some(i) if i < n => {}
                    _ => {
                        return Err(format!(
                            "mesh {m} primitive {p}: {what} names accessor {v}, but the file has {n} accessors"
                        ))
                    }
                }
            }
        }
    }
    Ok(())
}

/// Rules of glTF 2.0 the `gltf` crate does not check but unwraps or
/// subtracts from: accessors hold at least one element (§5.1.1), an image
/// has a uri or a bufferView, and in a bufferView a mimeType (§5.18), and a relative URI
/// percent-decodes to UTF-8 (§2.8).
fn check_what_the_reader_unwraps(root: &Value) -> Result<(), String> {
    let list = |key: &str| root.get(key).and_then(Value::as_array).map(Vec::as_slice).unwrap_or(&[]).to_vec();
    for (i, a) in list("accessors").iter().enumerate() {
        if a.get("count").and_then(Value::as_u64) == Some(0) {
            return Err(format!("accessor {i} has count 0; glTF requires at least 1"));
        }
    }
    for (i, img) in list("images").iter().enumerate() {
        if img.get("bufferView").is_some() && img.get("mimeType").and_then(Value::as_str).is_none() {
            return Err(format!("image {i} is in a bufferView but has no mimeType"));
        }
        if img.get("bufferView").is_none() && img.get("uri").and_then(Value::as_str).is_none() {
            return Err(format!("image {i} has neither a uri nor a bufferView"));
        }
    }
    for (key, what) in [("buffers", "buffer"), ("images", "image")] {
        for (i, b) in list(key).iter().enumerate() {
            let Some(uri) = b.get("uri").and_then(Value::as_str) else { continue };
            if uri.starts_with("data:") {
                continue;
            }
            if std::str::from_utf8(&percent_decode_bytes(uri)).is_err() {
                return Err(format!("{what} {i}'s URI {uri:?} does not percent-decode to UTF-8"));
            }
        }
    }
    Ok(())
}

/// A texture's `EXT_texture_webp` image becomes its source: the extension
/// names the WebP image a client that decodes WebP should use, and keeps
/// `source` for a fallback (PNG or JPEG) or leaves it out (Blender's
/// exporter with *Image Format: WebP* and no fallback). The gltf crate
/// then sees a texture with a source and checks its index.
fn use_webp_sources(root: &mut Value) {
    let Some(textures) = root.get_mut("textures").and_then(Value::as_array_mut) else { return };
    for t in textures.iter_mut().filter_map(Value::as_object_mut) {
        let webp = t.get("extensions").and_then(|e| e.get("EXT_texture_webp")).and_then(|w| w.get("source")).cloned();
        if let Some(source) = webp {
            t.insert("source".into(), source);
        }
    }
}

fn strings(root: &Value, key: &str) -> Vec<String> {
    root.get(key)
        .and_then(Value::as_array)
        .map(|a| a.iter().filter_map(|v| v.as_str().map(str::to_string)).collect())
        .unwrap_or_default()
}

fn check_extensions(root: &mut Value, path: &Path, warn: &mut Warnings) -> Result<(), SceneError> {
    let required = strings(root, "extensionsRequired");
    let unsupported: Vec<&String> = required.iter().filter(|e| !SUPPORTED_EXTENSIONS.contains(&e.as_str())).collect();
    if let Some(ext) = unsupported.first() {
        return Err(SceneError::UnsupportedExtension {
            path: path.to_path_buf(),
            extension: ext.to_string(),
            also: unsupported.iter().skip(1).map(|s| s.as_str()).collect::<Vec<_>>().join(", "),
        });
    }
    for ext in strings(root, "extensionsUsed") {
        let known = SUPPORTED_EXTENSIONS.contains(&ext.as_str()) || IGNORED_QUIETLY.contains(&ext.as_str());
        // material extensions are reported per material by the material loader
        if !known && !ext.starts_with("KHR_materials_") {
            warn.add("extensions not modelled (ignored)", "extension", &ext);
        }
    }
    if let Some(obj) = root.as_object_mut() {
        obj.remove("extensionsRequired");
    }
    Ok(())
}

/// A decoded image: width, height, RGBA8 texels shared by its textures.
type Decoded = (u32, u32, std::sync::Arc<Vec<[u8; 4]>>);

/// Decodes every image once and makes one [`Texture`] per glTF texture
/// (image + sampler). An image in a format we cannot decode (KTX2, …)
/// becomes a 1×1 white texture with a warning, so factors still apply.
pub fn textures(
    parsed: &Parsed,
    base: Option<&Path>,
    path: &Path,
    warn: &mut Warnings,
) -> Result<Vec<Texture>, SceneError> {
    let doc = &parsed.document;
    let mut images: Vec<Option<Decoded>> = vec![None; doc.images().len()];
    let mut out = Vec::new();
    for tex in doc.textures() {
        let image = tex.source();
        let idx = image.index();
        if images[idx].is_none() {
            let name = image.name().map(str::to_string).unwrap_or_else(|| format!("image {idx}"));
            let decoded = match encoded_image(&image, base, &parsed.buffers) {
                Ok(bytes) => match image::load_from_memory(&bytes) {
                    Ok(img) => Some(to_rgba8(img)),
                    Err(e) => {
                        warn.add(
                            format!("images that cannot be decoded (PNG, JPEG and WebP are supported): {e}"),
                            "image",
                            &name,
                        );
                        None
                    }
                },
                Err(problem) => {
                    return Err(SceneError::Invalid { path: path.to_path_buf(), element: name, problem });
                }
            };
            let (w, h, texels) = decoded.unwrap_or((1, 1, vec![[255; 4]]));
            images[idx] = Some((w, h, std::sync::Arc::new(texels)));
        }
        let Some(img) = images[idx].clone() else { continue };
        let s = tex.sampler();
        let wrap = |w: gltf::texture::WrappingMode| match w {
            gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
            gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
            gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        };
        let (w, h, texels) = img;
        out.push(Texture {
            width: w,
            height: h,
            texels,
            wrap_s: wrap(s.wrap_s()),
            wrap_t: wrap(s.wrap_t()),
            nearest: s.mag_filter() == Some(gltf::texture::MagFilter::Nearest),
        });
    }
    Ok(out)
}

/// The encoded bytes of an image: a `data:` URI, a file beside the scene
/// (refused for self-contained scenes, `base` None) or a buffer view.
fn encoded_image(
    image: &gltf::Image<'_>,
    base: Option<&Path>,
    buffers: &[gltf::buffer::Data],
) -> Result<Vec<u8>, String> {
    use base64::Engine;
    match image.source() {
        gltf::image::Source::View { view, .. } => buffers
            .get(view.buffer().index())
            .and_then(|b| b.0.get(view.offset()..view.offset() + view.length()))
            .map(<[u8]>::to_vec)
            .ok_or_else(|| format!("bufferView {} lies outside its buffer", view.index())),
        gltf::image::Source::Uri { uri, .. } => {
            if let Some(rest) = uri.strip_prefix("data:") {
                let (_, data) = rest.split_once(";base64,").ok_or("the data: URI is not base64")?;
                return base64::engine::general_purpose::STANDARD.decode(data).map_err(|e| format!("bad base64: {e}"));
            }
            let base = base.ok_or("the image is a file reference, but the scene was given as bytes")?;
            let file = base.join(percent_decode(uri));
            std::fs::read(&file).map_err(|e| format!("cannot read {}: {e}", file.display()))
        }
    }
}

/// Percent-decoding of a relative URI, byte by byte (a multi-byte
/// character after `%` cannot panic a string slice).
pub fn percent_decode(uri: &str) -> String {
    String::from_utf8_lossy(&percent_decode_bytes(uri)).into_owned()
}

fn percent_decode_bytes(uri: &str) -> Vec<u8> {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let Some(v) = std::str::from_utf8(&b[i + 1..i + 3]).ok().and_then(|h| u8::from_str_radix(h, 16).ok()) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// Any decoded image → RGBA8 (16-bit channels keep their high byte).
fn to_rgba8(img: image::DynamicImage) -> (u32, u32, Vec<[u8; 4]>) {
    let rgba = img.into_rgba8();
    let (w, h) = rgba.dimensions();
    (w, h, rgba.pixels().map(|p| p.0).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percent_decoding_never_panics() {
        assert_eq!(percent_decode("a%20b.png"), "a b.png");
        // a multi-byte character right after % used to panic a str slice
        assert_eq!(percent_decode("x%é1.bin"), "x%é1.bin");
        assert_eq!(percent_decode("%"), "%");
        assert_eq!(percent_decode("%4"), "%4");
        assert_eq!(percent_decode("%zz"), "%zz");
    }
}
