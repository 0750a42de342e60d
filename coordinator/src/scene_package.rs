//! Makes the job's scene self-contained, so workers need nothing but the
//! bytes the coordinator streams: a `.gltf` whose buffers or images live in
//! files beside it becomes one GLB (JSON + one BIN chunk); files that are
//! already self-contained (data: URIs, or a GLB without external files) are
//! served as they are. The coordinator never serves any other file.

use std::path::Path;

use base64::Engine;
use serde_json::{json, Value};

const GLB_MAGIC: u32 = 0x4654_6C67;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

fn split_glb(bytes: &[u8]) -> Option<(Value, Option<Vec<u8>>)> {
    let word = |o: usize| bytes.get(o..o + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    if word(0)? != GLB_MAGIC {
        return None;
    }
    let mut off = 12;
    let (mut doc, mut bin) = (None, None);
    while off + 8 <= bytes.len() {
        let (len, kind) = (word(off)? as usize, word(off + 4)?);
        let data = bytes.get(off + 8..off + 8 + len)?;
        match kind {
            CHUNK_JSON if doc.is_none() => doc = serde_json::from_slice(data).ok(),
            CHUNK_BIN if bin.is_none() => bin = Some(data.to_vec()),
            _ => {}
        }
        off += 8 + len;
    }
    Some((doc?, bin))
}

fn is_external(uri: &str) -> bool {
    !uri.starts_with("data:")
}

fn decode_uri(uri: &str, base: Option<&Path>, what: &str) -> Result<Vec<u8>, String> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest.split_once(";base64,").ok_or_else(|| format!("{what}: data URI is not base64"))?;
        return base64::engine::general_purpose::STANDARD.decode(data).map_err(|e| format!("{what}: bad base64: {e}"));
    }
    let decoded = worker::scene::document::percent_decode(uri);
    if decoded.contains("..") || decoded.starts_with('/') {
        return Err(format!("{what}: {uri:?} points outside the scene's folder"));
    }
    let path = base.unwrap_or(Path::new(".")).join(&decoded);
    std::fs::read(&path).map_err(|e| format!("{what}: cannot read {}: {e}", path.display()))
}

/// An environment map to carry inside the package (see
/// `worker::scene::ENVIRONMENT_EXTRA`).
#[derive(Clone, Debug)]
pub struct EnvironmentMap {
    pub width: u32,
    pub height: u32,
    /// Row-major linear RGB, row 0 at the top.
    pub rgb: Vec<[f32; 3]>,
    pub strength: f32,
    pub rotation_deg: f32,
}

/// The bytes to serve for the scene file `path` (already read as `bytes`),
/// with the environment map inside when there is one.
pub fn package(path: &Path, bytes: Vec<u8>, environment: Option<&EnvironmentMap>) -> Result<Vec<u8>, String> {
    let (mut doc, glb_bin) = match split_glb(&bytes) {
        Some(x) => x,
        None => (serde_json::from_slice(&bytes).map_err(|e| format!("{}: not glTF JSON: {e}", path.display()))?, None),
    };
    let uris = |key: &str| -> Vec<String> {
        doc.get(key)
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
            .filter_map(|b| b.get("uri")?.as_str().map(str::to_string))
            .collect()
    };
    let external = uris("buffers").iter().chain(uris("images").iter()).any(|u| is_external(u));
    if !external && environment.is_none() {
        return Ok(bytes);
    }
    let base = path.parent();
    // one BIN: every buffer, 4-byte aligned, then external images, then the environment
    let mut blob: Vec<u8> = Vec::new();
    let fallbacks = merge_buffers(&mut doc, glb_bin, base, &mut blob)?;
    embed_images(&mut doc, base, &mut blob)?;
    if let Some(env) = environment {
        embed_environment(&mut doc, env, &mut blob)?;
    }
    align4(&mut blob);
    let mut buffers = vec![json!({"byteLength": blob.len()})];
    buffers.extend(fallbacks);
    doc["buffers"] = Value::Array(buffers);
    write_glb(&doc, &blob)
}

fn align4(blob: &mut Vec<u8>) {
    while !blob.len().is_multiple_of(4) {
        blob.push(0);
    }
}

/// `EXT_meshopt_compression`'s fallback buffer: no data of its own (the
/// loader fills it by decoding the compressed views), so not merged.
fn is_meshopt_fallback(b: &Value) -> bool {
    b.get("uri").is_none()
        && b.get("extensions").and_then(|e| e.get("EXT_meshopt_compression")).and_then(|m| m.get("fallback"))
            == Some(&Value::Bool(true))
}

/// Every buffer into `blob`, and every bufferView (and every compressed
/// view's source, `EXT_meshopt_compression`) pointed at its new place;
/// returns the meshopt fallback buffers, which stay buffers 1, 2, … without
/// data.
fn merge_buffers(
    doc: &mut Value,
    glb_bin: Option<Vec<u8>>,
    base: Option<&Path>,
    blob: &mut Vec<u8>,
) -> Result<Vec<Value>, String> {
    // where each old buffer went: (new buffer, offset in it)
    let mut placed = Vec::new();
    let mut fallbacks = Vec::new();
    let mut glb_bin = glb_bin;
    for (i, b) in doc["buffers"].as_array().cloned().unwrap_or_default().iter().enumerate() {
        if is_meshopt_fallback(b) {
            fallbacks.push(b.clone());
            placed.push((fallbacks.len() as u64, 0));
            continue;
        }
        align4(blob);
        placed.push((0, blob.len() as u64));
        let data = match b.get("uri").and_then(Value::as_str) {
            Some(uri) => decode_uri(uri, base, &format!("buffer {i}"))?,
            None => {
                glb_bin.take().ok_or_else(|| format!("buffer {i} has no uri and the file has no BIN chunk for it"))?
            }
        };
        blob.extend_from_slice(&data);
    }
    let moved = |v: &mut Value| -> Result<(), String> {
        let b = v.get("buffer").and_then(Value::as_u64).unwrap_or(0) as usize;
        let (to, base_off) =
            *placed.get(b).ok_or_else(|| format!("a bufferView names buffer {b}, which does not exist"))?;
        let off = v.get("byteOffset").and_then(Value::as_u64).unwrap_or(0);
        v["buffer"] = json!(to);
        v["byteOffset"] = json!(base_off + off);
        Ok(())
    };
    if let Some(views) = doc.get_mut("bufferViews").and_then(Value::as_array_mut) {
        for v in views {
            moved(v)?;
            if let Some(m) = v.get_mut("extensions").and_then(|e| e.get_mut("EXT_meshopt_compression")) {
                moved(m)?;
            }
        }
    }
    Ok(fallbacks)
}

/// External image files into `blob`, each behind a new bufferView.
fn embed_images(doc: &mut Value, base: Option<&Path>, blob: &mut Vec<u8>) -> Result<(), String> {
    let images = doc.get("images").and_then(Value::as_array).cloned().unwrap_or_default();
    let mut new_images = Vec::new();
    for (i, mut img) in images.into_iter().enumerate() {
        if let Some(uri) = img.get("uri").and_then(Value::as_str).map(str::to_string) {
            if is_external(&uri) {
                let data = decode_uri(&uri, base, &format!("image {i}"))?;
                align4(blob);
                let views = doc["bufferViews"].as_array_mut().ok_or("images need bufferViews")?;
                views.push(json!({"buffer": 0, "byteOffset": blob.len(), "byteLength": data.len()}));
                let view = views.len() - 1;
                blob.extend_from_slice(&data);
                let mime = image_mime(&data, &uri);
                img.as_object_mut().map(|o| o.remove("uri"));
                img["bufferView"] = json!(view);
                img["mimeType"] = json!(mime);
            }
        }
        new_images.push(img);
    }
    if !new_images.is_empty() {
        doc["images"] = Value::Array(new_images);
    }
    Ok(())
}

/// An embedded image's `mimeType` (glTF requires one for an image in a
/// bufferView): what its first bytes say it is, else what its file name
/// says (a file we cannot decode is warned about when loaded, not here).
fn image_mime(data: &[u8], uri: &str) -> &'static str {
    let name = uri.to_ascii_lowercase();
    if data.starts_with(b"\x89PNG") {
        "image/png"
    } else if data.starts_with(&[0xff, 0xd8, 0xff]) {
        "image/jpeg"
    } else if data.len() >= 12 && &data[0..4] == b"RIFF" && &data[8..12] == b"WEBP" {
        "image/webp"
    } else if data.starts_with(b"\xabKTX 20") || name.ends_with(".ktx2") {
        "image/ktx2"
    } else if name.ends_with(".png") {
        "image/png"
    } else if name.ends_with(".webp") {
        "image/webp"
    } else {
        "image/jpeg"
    }
}

/// The environment map's texels into `blob`, described in the scene's extras.
fn embed_environment(doc: &mut Value, env: &EnvironmentMap, blob: &mut Vec<u8>) -> Result<(), String> {
    align4(blob);
    let start = blob.len();
    for c in &env.rgb {
        for v in c {
            blob.extend_from_slice(&v.to_le_bytes());
        }
    }
    if doc.get("bufferViews").and_then(Value::as_array).is_none() {
        doc["bufferViews"] = json!([]);
    }
    let views = doc["bufferViews"].as_array_mut().ok_or("bufferViews is not an array")?;
    views.push(json!({"buffer": 0, "byteOffset": start, "byteLength": blob.len() - start}));
    let view = views.len() - 1;
    if !doc.get("extras").is_some_and(Value::is_object) {
        doc["extras"] = json!({});
    }
    doc["extras"][worker::scene::ENVIRONMENT_EXTRA] = json!({"environment": {
        "bufferView": view, "width": env.width, "height": env.height,
        "strength": env.strength, "rotation": env.rotation_deg,
    }});
    Ok(())
}

/// A GLB container of `doc` and `blob` (already 4-byte aligned).
fn write_glb(doc: &Value, blob: &[u8]) -> Result<Vec<u8>, String> {
    let mut json_bytes = serde_json::to_vec(doc).map_err(|e| e.to_string())?;
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + blob.len();
    let mut out = Vec::with_capacity(total);
    for w in [GLB_MAGIC, 2, total as u32, json_bytes.len() as u32, CHUNK_JSON] {
        out.extend_from_slice(&w.to_le_bytes());
    }
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(blob.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(blob);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use worker::scene::{load_bytes, CameraChoice};

    #[test]
    fn external_buffers_become_one_glb_that_loads_identically() {
        let shipped = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.gltf")).unwrap();
        // self-contained: served as is
        assert_eq!(package(Path::new("x.gltf"), shipped.clone(), None).unwrap(), shipped);
        // move its buffer to a .bin beside it
        let mut doc: Value = serde_json::from_slice(&shipped).unwrap();
        let uri = doc["buffers"][0]["uri"].as_str().unwrap().to_string();
        let data = decode_uri(&uri, None, "b").unwrap();
        let dir = std::env::temp_dir().join(format!("package-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("box data.bin"), &data).unwrap();
        doc["buffers"][0]["uri"] = json!("box%20data.bin");
        let path = dir.join("box.gltf");
        let bytes = serde_json::to_vec(&doc).unwrap();
        std::fs::write(&path, &bytes).unwrap();
        let glb = package(&path, bytes, None).unwrap();
        assert_eq!(&glb[0..4], b"glTF");
        let a = load_bytes(&shipped, None, Path::new("a"), &CameraChoice::First).unwrap();
        let b = load_bytes(&glb, None, Path::new("b"), &CameraChoice::First).unwrap();
        assert_eq!(a.faces, b.faces);
        assert_eq!(a.positions, b.positions);
        // an external image gets the mimeType its bytes say, whatever its name
        let webp = [b"RIFF".as_slice(), &[0; 4], b"WEBPVP8L"].concat();
        assert_eq!(image_mime(&webp, "t.png"), "image/webp");
        assert_eq!(image_mime(b"\x89PNG\r\n\x1a\n", "t.jpg"), "image/png");
        assert_eq!(image_mime(&[0xff, 0xd8, 0xff, 0xe0], "t"), "image/jpeg");
        assert_eq!(image_mime(b"????", "t.WebP"), "image/webp");
        // a path escaping the folder is refused
        doc["buffers"][0]["uri"] = json!("../../etc/passwd");
        assert!(package(&path, serde_json::to_vec(&doc).unwrap(), None).unwrap_err().contains("outside"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_meshopt_file_packaged_with_an_environment_loads_identically() {
        // gltfpack -cc output: the compressed views' sources move with the
        // merged buffer, the fallback buffer stays a buffer without data
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../worker/tests/data/textured-meshopt.glb");
        let bytes = std::fs::read(&path).unwrap();
        let env =
            EnvironmentMap { width: 2, height: 1, rgb: vec![[1.0; 3], [0.5; 3]], strength: 1.0, rotation_deg: 0.0 };
        let glb = package(&path, bytes.clone(), Some(&env)).unwrap();
        let (doc, _) = split_glb(&glb).unwrap();
        let buffers = doc["buffers"].as_array().unwrap();
        assert_eq!(buffers.len(), 2);
        assert!(is_meshopt_fallback(&buffers[1]), "{:?}", buffers[1]);
        let a = load_bytes(&bytes, None, Path::new("a"), &CameraChoice::First).unwrap();
        let b = load_bytes(&glb, None, Path::new("b"), &CameraChoice::First).unwrap();
        assert_eq!(a.faces, b.faces);
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.vertices.normal, b.vertices.normal);
        assert!(a.environment.is_none() && b.environment.is_some());
    }
}
