//! Helpers shared by the glTF test files: small documents built in code,
//! their loading, and renders of a few pixels.
#![allow(dead_code)]

use std::path::Path;

use serde_json::{json, Value};
use worker::scene::{load_with, CameraChoice, LoadOptions, Scene, SceneError};
use worker::testing::{GltfBuilder, TestMaterial};
use worker::{render_tile, Budget, JobSettings, Rect, SamplerKind, TileCache, World};

pub fn doc(b: &GltfBuilder) -> Value {
    serde_json::from_str(&b.to_json()).unwrap()
}

pub fn load(v: &Value, camera: CameraChoice) -> Result<Scene, SceneError> {
    let bytes = serde_json::to_vec(v).unwrap();
    load_with(&bytes, None, Path::new("t.gltf"), &LoadOptions { camera, aspect: (16, 16), ..LoadOptions::default() })
}

/// A unit Lambert floor quad at y = 0 of albedo `albedo`, camera 1 up looking down.
pub fn floor(albedo: f32) -> GltfBuilder {
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::diffuse([albedo; 3]));
    b.quad(m, [-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]);
    // look straight down: rotate −90° about X
    let s = std::f32::consts::FRAC_1_SQRT_2;
    b.camera([0.0, 1.0, 0.0], [-s, 0.0, 0.0, s], 0.02);
    b
}

pub fn render(world: &World, job: &JobSettings, rect: Rect) -> worker::TileResult {
    render_tile(world, job, rect, None, &mut TileCache::default())
}

pub fn mean_rgb(r: &worker::TileResult) -> [f64; 3] {
    let n = r.radiance.len() as f64;
    let mut m = [0.0; 3];
    for p in &r.radiance {
        for c in 0..3 {
            m[c] += p[c] as f64 / n;
        }
    }
    m
}

pub fn uniform(width: u32, spp: u32, depth: i32) -> JobSettings {
    JobSettings {
        width,
        height: width,
        max_depth: depth,
        sampler: SamplerKind::Uniform,
        budget: Budget::Spp(spp),
        ..Default::default()
    }
}

/// An RGBA8 image as a PNG `data:` URI.
pub fn png_data_uri(width: u32, height: u32, rgba: &[u8]) -> String {
    let mut png = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png, width, height);
        enc.set_color(png::ColorType::Rgba);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(rgba).unwrap();
    }
    use base64::Engine;
    format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(png))
}

/// A 2×1 texture: left texel black, right white (nearest filtering).
pub fn two_texel_png() -> String {
    png_data_uri(2, 1, &[0, 0, 0, 255, 255, 255, 255, 255])
}

/// Adds `bytes` as a new buffer and a view of it; returns the view.
pub fn add_view(v: &mut Value, bytes: &[u8]) -> usize {
    use base64::Engine;
    let uri =
        format!("data:application/octet-stream;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes));
    let buffers = v["buffers"].as_array_mut().unwrap();
    buffers.push(json!({"byteLength": bytes.len(), "uri": uri}));
    let buffer = buffers.len() - 1;
    let views = v["bufferViews"].as_array_mut().unwrap();
    views.push(json!({"buffer": buffer, "byteLength": bytes.len()}));
    views.len() - 1
}

/// Adds `bytes` as a new buffer, view and accessor; returns the accessor.
pub fn add_accessor(v: &mut Value, bytes: &[u8], component: u32, count: usize, kind: &str, normalized: bool) -> usize {
    let view = add_view(v, bytes);
    let accs = v["accessors"].as_array_mut().unwrap();
    accs.push(
        json!({"bufferView": view, "componentType": component, "count": count, "type": kind, "normalized": normalized}),
    );
    accs.len() - 1
}

/// Adds TEXCOORD_n (a constant uv for every vertex) to mesh 0's primitive.
pub fn add_uv(v: &mut Value, set: u32, uv: [f32; 2]) {
    let count = v["accessors"][v["meshes"][0]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize]
        ["count"]
        .as_u64()
        .unwrap() as usize;
    let bytes: Vec<u8> = (0..count).flat_map(|_| uv.iter().flat_map(|c| c.to_le_bytes())).collect();
    let acc = add_accessor(v, &bytes, 5126, count, "VEC2", false);
    v["meshes"][0]["primitives"][0]["attributes"][format!("TEXCOORD_{set}")] = json!(acc);
}

/// Planar texture coordinates (u along +x, v along +z, 100 units = 1) as
/// TEXCOORD_0 of mesh `mesh`'s first primitive: MikkTSpace then gives it
/// tangents along +x.
pub fn add_planar_uv(v: &mut Value, mesh: usize) {
    let position = v["meshes"][mesh]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize;
    let p = accessor_f32(v, position);
    let uv: Vec<u8> =
        p.chunks(3).flat_map(|q| [(q[0] + 50.0) / 100.0, (q[2] + 50.0) / 100.0]).flat_map(f32::to_le_bytes).collect();
    let acc = add_accessor(v, &uv, 5126, p.len() / 3, "VEC2", false);
    v["meshes"][mesh]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(acc);
}

/// Sets material `material`'s extension `ext` to `value`, naming it in
/// `extensionsUsed` once.
pub fn set_extension(v: &mut Value, material: usize, ext: &str, value: Value) {
    v["materials"][material]["extensions"][ext] = value;
    let used = v["extensionsUsed"].as_array_mut().unwrap();
    if !used.contains(&json!(ext)) {
        used.push(json!(ext));
    }
}

/// `s` under a uniform unit sky.
pub fn under_unit_sky(mut s: Scene) -> Scene {
    s.environment = Some(worker::scene::environment::Environment::new(1, 1, vec![[1.0; 3]], 1.0, 0.0).unwrap());
    s
}

/// The mean RGB of a 4×4 image of `s` at 16 spp, depth 2.
pub fn mean_4x4(s: Scene) -> [f64; 3] {
    mean_rgb(&render(&World::new(s), &uniform(4, 16, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }))
}

/// The unit floor textured with [`two_texel_png`] (nearest filtering) as
/// texture 0, not yet referenced by its material.
pub fn two_texel_floor() -> Value {
    let mut v = doc(&floor(1.0));
    v["images"] = json!([{"uri": two_texel_png()}]);
    v["samplers"] = json!([{"magFilter": 9728}]);
    v["textures"] = json!([{"source": 0, "sampler": 0}]);
    v
}

/// Accessor `i`'s floats (tightly packed, in a `data:` buffer).
pub fn accessor_f32(v: &Value, i: usize) -> Vec<f32> {
    use base64::Engine;
    let acc = &v["accessors"][i];
    let view = &v["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
    let uri = v["buffers"][view["buffer"].as_u64().unwrap() as usize]["uri"].as_str().unwrap();
    let data = base64::engine::general_purpose::STANDARD.decode(uri.split_once(";base64,").unwrap().1).unwrap();
    let start = view["byteOffset"].as_u64().unwrap_or(0) + acc["byteOffset"].as_u64().unwrap_or(0);
    let n = acc["count"].as_u64().unwrap() * if acc["type"] == "VEC3" { 3 } else { 2 };
    let at = |k: u64| (start + 4 * k) as usize;
    (0..n).map(|k| f32::from_le_bytes(data[at(k)..at(k) + 4].try_into().unwrap())).collect()
}
