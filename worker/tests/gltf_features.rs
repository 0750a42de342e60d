//! What real glTF files use: loader cases (required extensions, scenes
//! without nodes, cameras, texCoord 1), alpha pass-through, punctual-light
//! irradiance against its closed form, an environment furnace, and
//! bit-identical textured renders across tile sizes.

mod common;

use std::path::Path;

use common::*;
use glam::Vec3A;
use serde_json::{json, Value};
use worker::scene::camera::LookAt;
use worker::scene::{load_with, CameraChoice, LoadOptions, Scene, SceneError};
use worker::testing::TestMaterial;
use worker::{Rect, World};

#[test]
fn required_unsupported_extension_is_named_and_not_called_invalid() {
    let mut v = doc(&floor(0.5));
    v["extensionsUsed"] = json!(["KHR_materials_pbrSpecularGlossiness", "KHR_texture_basisu"]);
    v["extensionsRequired"] = json!(["KHR_texture_basisu"]);
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("KHR_texture_basisu") && e.contains("does not support"), "{e}");
    assert!(!e.contains("not valid"), "{e}");
    // a required extension we model loads
    v["extensionsRequired"] = json!(["KHR_materials_specular", "EXT_mesh_gpu_instancing"]);
    v["extensionsUsed"] = json!(["KHR_materials_specular", "EXT_mesh_gpu_instancing"]);
    assert!(load(&v, CameraChoice::First).is_ok());
}

#[test]
fn a_scene_without_nodes_is_empty_not_invalid() {
    let mut v = doc(&floor(0.5));
    v["scenes"] = json!([{"name": "empty"}]);
    match load(&v, CameraChoice::First) {
        Err(SceneError::NoGeometry { .. }) => {}
        other => panic!("expected an empty scene, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn cameras_default_command_line_and_orthographic() {
    // no camera: a default that frames the bounding box, with a warning
    let mut v = doc(&floor(0.5));
    v.as_object_mut().unwrap().remove("cameras");
    let nodes = v["nodes"].as_array_mut().unwrap();
    nodes.retain(|n| n.get("camera").is_none());
    let count = nodes.len();
    v["scenes"][0]["nodes"] = json!((0..count).collect::<Vec<_>>());
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().any(|w| w.contains("default one frames")), "{:?}", s.warnings);
    assert!(s.camera.origin.z > 50.0, "the default camera stands back on +Z: {}", s.camera.origin);
    // the command line's camera wins over the file's
    let look = LookAt { from: [1.0, 2.0, 3.0], at: [0.0, 0.0, 0.0], up: [0.0, 1.0, 0.0], fov_deg: 30.0 };
    let s = load(&doc(&floor(0.5)), CameraChoice::LookAt(look)).unwrap();
    assert!((s.camera.origin - glam::Vec3A::new(1.0, 2.0, 3.0)).length() < 1e-6);
    // and its text form (the wire's) round-trips through CameraChoice
    let text = CameraChoice::LookAt(look).to_string();
    assert_eq!(text.parse::<CameraChoice>().unwrap(), CameraChoice::LookAt(look));
    // an orthographic camera
    let mut v = doc(&floor(0.5));
    v["cameras"][0] =
        json!({"type": "orthographic", "orthographic": {"xmag": 2.0, "ymag": 2.0, "znear": 0.01, "zfar": 10.0}});
    let s = load(&v, CameraChoice::First).unwrap();
    assert_eq!(s.camera.ortho_half_height, Some(2.0));
}

#[test]
fn base_colour_texture_uses_its_tex_coord_set() {
    let mut v = two_texel_floor();
    add_uv(&mut v, 0, [0.25, 0.5]); // the black texel
    add_uv(&mut v, 1, [0.75, 0.5]); // the white texel
    v["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0, "texCoord": 1});
    let bright = load(&v, CameraChoice::First).unwrap();
    v["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0, "texCoord": 0});
    let dark = load(&v, CameraChoice::First).unwrap();
    // an environment lights the floor; texCoord 1 reads the white texel
    let lit = |s: Scene| mean_4x4(under_unit_sky(s))[0];
    let (b, d) = (lit(bright), lit(dark));
    assert!((b - 1.0).abs() < 0.02, "white texel under a unit sky: {b}");
    assert_eq!(d, 0.0, "black texel");
}

#[test]
fn quantized_instance_transforms_place_the_instances_their_floats_do() {
    // EXT_mesh_gpu_instancing under KHR_mesh_quantization: a rotation in
    // normalised shorts (a quarter turn about y), a translation in bytes
    const BYTE: u32 = 5120;
    const SHORT: u32 = 5122;
    const FLOAT: u32 = 5126;
    let mut v = doc(&floor(0.5));
    v["extensionsUsed"]
        .as_array_mut()
        .unwrap()
        .extend([json!("EXT_mesh_gpu_instancing"), json!("KHR_mesh_quantization")]);
    let node = v["nodes"].as_array().unwrap().iter().position(|n| n.get("mesh").is_some()).unwrap();
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let floats = |x: &[f32]| -> Vec<u8> { x.iter().flat_map(|f| f.to_le_bytes()).collect() };
    let instanced = |v: &mut Value, t: usize, r: usize| {
        v["nodes"][node]["extensions"] =
            json!({"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": t, "ROTATION": r}}});
    };
    let mut f = v.clone();
    let t = add_accessor(&mut f, &floats(&[0.0, 0.0, 0.0, 100.0, 0.0, 0.0]), FLOAT, 2, "VEC3", false);
    let r = add_accessor(&mut f, &floats(&[0.0, 0.0, 0.0, 1.0, 0.0, h, 0.0, h]), FLOAT, 2, "VEC4", false);
    instanced(&mut f, t, r);
    let expected = load(&f, CameraChoice::First).unwrap();
    let t = add_accessor(&mut v, &[0, 0, 0, 0, 100, 0, 0, 0], BYTE, 2, "VEC3", false);
    v["bufferViews"].as_array_mut().unwrap().last_mut().unwrap()["byteStride"] = json!(4);
    let q = (h * 32767.0).round() as i16;
    let r: Vec<u8> = [0i16, 0, 0, 32767, 0, q, 0, q].iter().flat_map(|c| c.to_le_bytes()).collect();
    let r = add_accessor(&mut v, &r, SHORT, 2, "VEC4", true);
    instanced(&mut v, t, r);
    let got = load(&v, CameraChoice::First).unwrap();
    assert_eq!(got.positions.len(), expected.positions.len());
    for (a, b) in got.positions.iter().zip(&expected.positions) {
        assert!((*a - *b).abs().max_element() < 1e-3, "{a:?} against {b:?}");
    }
    // a rotation in plain (unnormalised) shorts is not a rotation: named
    v["accessors"][r]["normalized"] = json!(false);
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("ROTATION") && e.contains("KHR_mesh_quantization"), "{e}");
}

#[test]
fn khr_texture_transform_moves_the_lookup() {
    // uv (0.25, 0.5) reads the black texel; an offset of half the texture
    // moves it to the white one, and the transform's own texCoord picks
    // the set (gltfpack dequantizes texture coordinates this way)
    let mut v = two_texel_floor();
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_texture_transform"));
    add_uv(&mut v, 0, [0.25, 0.5]);
    add_uv(&mut v, 1, [0.125, 0.5]);
    let lit = |v: &Value| mean_4x4(under_unit_sky(load(v, CameraChoice::First).unwrap()))[0];
    let texture = |v: &mut Value, transform: Value| {
        v["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] =
            json!({"index": 0, "extensions": {"KHR_texture_transform": transform}});
    };
    texture(&mut v, json!({}));
    assert_eq!(lit(&v), 0.0, "no offset: the black texel");
    texture(&mut v, json!({"offset": [0.5, 0.0]}));
    let white = lit(&v);
    assert!((white - 1.0).abs() < 0.02, "offset by half: the white texel, {white}");
    // set 1's u = 0.125, scaled by 6: 0.75
    texture(&mut v, json!({"scale": [6.0, 1.0], "texCoord": 1}));
    assert_eq!(lit(&v), white, "the transform's texCoord and scale");
    v["extensionsRequired"] = json!(["KHR_texture_transform"]);
    assert_eq!(lit(&v), white, "and required");
}

/// The same 2×1 texture as [`two_texel_png`] with its texels swapped
/// (left white, right black), as lossless WebP.
fn two_texel_webp_swapped() -> String {
    let mut webp = Vec::new();
    image::codecs::webp::WebPEncoder::new_lossless(&mut webp)
        .encode(&[255, 255, 255, 255, 0, 0, 0, 255], 2, 1, image::ExtendedColorType::Rgba8)
        .unwrap();
    use base64::Engine;
    format!("data:image/webp;base64,{}", base64::engine::general_purpose::STANDARD.encode(webp))
}

#[test]
fn a_webp_texture_is_decoded_and_preferred_to_its_fallback() {
    // EXT_texture_webp names a WebP image beside the texture's PNG fallback;
    // Blender's WebP export without a fallback leaves `source` out and
    // requires the extension
    let lit = |v: &Value| {
        let s = load(v, CameraChoice::First).unwrap();
        assert!(s.warnings.iter().all(|w| !w.contains("decoded")), "{:?}", s.warnings);
        mean_4x4(under_unit_sky(s))[0]
    };
    let mut v = doc(&floor(1.0));
    v["images"] = json!([{"uri": two_texel_png()}, {"uri": two_texel_webp_swapped()}]);
    v["samplers"] = json!([{"magFilter": 9728}]);
    add_uv(&mut v, 0, [0.25, 0.5]); // black in the PNG, white in the WebP
    v["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("EXT_texture_webp"));
    v["textures"] = json!([{"source": 0, "sampler": 0}]);
    assert_eq!(lit(&v), 0.0, "the PNG alone: its black texel");
    v["textures"] = json!([{"source": 0, "sampler": 0, "extensions": {"EXT_texture_webp": {"source": 1}}}]);
    let with_fallback = lit(&v);
    assert!((with_fallback - 1.0).abs() < 0.02, "the WebP's white texel, not the fallback's: {with_fallback}");
    v["textures"] = json!([{"sampler": 0, "extensions": {"EXT_texture_webp": {"source": 1}}}]);
    v["extensionsRequired"] = json!(["EXT_texture_webp"]);
    assert_eq!(lit(&v), with_fallback, "WebP only, the extension required");
    // an image index the file does not have is named, not a panic
    v["textures"] = json!([{"sampler": 0, "extensions": {"EXT_texture_webp": {"source": 7}}}]);
    assert!(load(&v, CameraChoice::First).is_err());
}

#[test]
fn quantized_attributes_load_as_the_floats_they_stand_for() {
    // KHR_mesh_quantization (gltfpack's default): positions in 16-bit
    // integers, plain or normalised under a node scale; normals in
    // normalised bytes; texture coordinates in normalised shorts
    const BYTE: u32 = 5120;
    const SHORT: u32 = 5122;
    let mut v = doc(&floor(0.5));
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_mesh_quantization"));
    v["extensionsRequired"] = json!(["KHR_mesh_quantization"]);
    let plain = load(&v, CameraChoice::First).unwrap();
    let pos = v["meshes"][0]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize;
    let floats = accessor_f32(&v, pos);
    let count = floats.len() / 3;
    let shorts = |scale: f32| -> Vec<u8> { floats.iter().flat_map(|&f| ((f * scale) as i16).to_le_bytes()).collect() };
    // POSITION needs its bounds (in the stored values)
    let bounded = |q: &mut Value, a: usize, scale: f32| {
        let axis = |k: usize| floats.iter().skip(k).step_by(3).map(|&f| (f * scale) as i16 as f32);
        let lo: Vec<f32> = (0..3).map(|k| axis(k).fold(f32::INFINITY, f32::min)).collect();
        let hi: Vec<f32> = (0..3).map(|k| axis(k).fold(f32::NEG_INFINITY, f32::max)).collect();
        q["accessors"][a]["min"] = json!(lo);
        q["accessors"][a]["max"] = json!(hi);
    };
    // the floor's ±50 as plain integers: the same positions, bit for bit
    let mut q = v.clone();
    let a = add_accessor(&mut q, &shorts(1.0), SHORT, count, "VEC3", false);
    bounded(&mut q, a, 1.0);
    q["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(a);
    assert_eq!(load(&q, CameraChoice::First).unwrap().positions, plain.positions);
    // normalised (±50 → ±32767) under a node scale of 50
    let a = add_accessor(&mut q, &shorts(32767.0 / 50.0), SHORT, count, "VEC3", true);
    bounded(&mut q, a, 32767.0 / 50.0);
    q["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(a);
    let node = q["nodes"].as_array().unwrap().iter().position(|n| n.get("mesh").is_some()).unwrap();
    q["nodes"][node]["scale"] = json!([50.0, 50.0, 50.0]);
    let scaled = load(&q, CameraChoice::First).unwrap();
    for (s, p) in scaled.positions.iter().zip(&plain.positions) {
        assert!((*s - *p).abs().max_element() < 1e-3, "{s:?} against {p:?}");
    }
    // normals (0, 127, 0) in normalised bytes, padded to 4 bytes a vertex,
    // and uv in normalised shorts: shading normals, the same light
    let normals: Vec<u8> = (0..count).flat_map(|_| [0u8, 127, 0, 0]).collect();
    let n = add_accessor(&mut q, &normals, BYTE, count, "VEC3", true);
    let views = q["bufferViews"].as_array_mut().unwrap();
    let last = views.len() - 1;
    views[last]["byteStride"] = json!(4);
    let uv: Vec<u8> = (0..count).flat_map(|_| [8192i16, 16384].into_iter().flat_map(i16::to_le_bytes)).collect();
    let t = add_accessor(&mut q, &uv, SHORT, count, "VEC2", true);
    q["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = json!(n);
    q["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(t);
    let attributed = load(&q, CameraChoice::First).unwrap();
    // read, not dropped: the unit normal and uv (0.25, 0.5) per vertex
    assert!(
        attributed.vertices.normal.iter().all(|n| (*n - Vec3A::Y).length() < 1e-6),
        "{:?}",
        attributed.vertices.normal
    );
    assert!(attributed.vertices.uv0.iter().all(|t| (t.x - 0.25).abs() < 1e-4 && (t.y - 0.5).abs() < 1e-4));
    assert!(!attributed.vertices.normal.is_empty() && !attributed.vertices.uv0.is_empty());
    let (with, without) = (mean_4x4(attributed), mean_4x4(plain));
    for c in 0..3 {
        assert!((with[c] - without[c]).abs() <= 1e-3 * without[c].abs().max(1e-3), "{with:?} against {without:?}");
    }
    // a 32-bit integer position is not quantization: named, not misread
    let a = add_accessor(&mut q, &vec![0u8; 12 * count], 5125, count, "VEC3", false);
    bounded(&mut q, a, 0.0);
    q["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(a);
    let e = load(&q, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("POSITION") && e.contains("KHR_mesh_quantization"), "{e}");
}

#[test]
fn point_light_irradiance_matches_the_closed_form() {
    // Lambert floor ρ under a point light of I cd at height h: L = ρ/π · I/h²
    // directly below (the camera looks at a tiny patch there)
    let (rho, intensity, h) = (0.5f64, 5.0f64, 2.0f64);
    let mut v = doc(&floor(rho as f32));
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_lights_punctual"));
    v["extensions"] =
        json!({"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": intensity, "color": [1, 1, 1]}]}});
    let nodes = v["nodes"].as_array_mut().unwrap();
    nodes.push(json!({"translation": [0.0, h, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let n = nodes.len() - 1;
    v["scenes"][0]["nodes"].as_array_mut().unwrap().push(json!(n));
    let w = World::new(load(&v, CameraChoice::First).unwrap());
    let m = mean_rgb(&render(&w, &uniform(4, 16, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }));
    // (the shadow ray starts ray_epsilon above the floor)
    let d = h - w.ray_epsilon as f64;
    let want = rho / std::f64::consts::PI * intensity / (d * d);
    assert!((m[0] / want - 1.0).abs() < 1e-4, "{} vs {want}", m[0]);
    // a spot pointing away: nothing; inner = outer: a hard edge, still finite
    v["extensions"]["KHR_lights_punctual"]["lights"][0] =
        json!({"type": "spot", "intensity": intensity, "spot": {"innerConeAngle": 0.5, "outerConeAngle": 0.5}});
    let w = World::new(load(&v, CameraChoice::First).unwrap());
    let m = mean_rgb(&render(&w, &uniform(4, 16, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }));
    assert_eq!(m[0], 0.0, "the spot points down −Z (its node is unrotated), away from the patch below");
}

#[test]
fn environment_furnace_on_a_lambert_plane() {
    // an open Lambert plane under a constant sky L reflects ρ·L
    let mut s = load(&doc(&floor(0.6)), CameraChoice::First).unwrap();
    s.environment =
        Some(worker::scene::environment::Environment::new(8, 4, vec![[2.0, 1.0, 0.5]; 32], 1.0, 30.0).unwrap());
    let w = World::new(s);
    let m = mean_rgb(&render(&w, &uniform(4, 64, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }));
    for (c, want) in m.iter().zip([1.2, 0.6, 0.3]) {
        assert!((c / want - 1.0).abs() < 0.01, "{m:?}");
    }
}

#[test]
fn the_bvh_tally_counts_every_walk() {
    // one quad: a single group under the root, so every ray, closest-hit
    // or shadow, tests the root once, and a ray can only hit after it has
    // tested the group
    let s = under_unit_sky(load(&doc(&floor(0.5)), CameraChoice::First).unwrap());
    let w = World::new(s);
    let r = render(&w, &uniform(4, 16, 3), Rect { x0: 0, y0: 0, width: 4, height: 4 });
    let st = r.stats;
    let rays = st.closest_rays + st.shadow_rays;
    assert!(st.shadow_rays > 0 && st.hits > 0, "{st:?}");
    assert_eq!(st.bvh.node_tests, rays, "{st:?}");
    assert!(st.bvh.group_tests >= st.hits && st.bvh.group_tests <= rays, "{st:?}");
    // the same tally for the same paths, however the image is tiled
    let mut halves = render(&w, &uniform(4, 16, 3), Rect { x0: 0, y0: 0, width: 4, height: 2 }).stats;
    halves.add(&render(&w, &uniform(4, 16, 3), Rect { x0: 0, y0: 2, width: 4, height: 2 }).stats);
    assert_eq!(halves, st);
}

#[test]
fn alpha_mask_lets_camera_and_shadow_rays_through() {
    // a masked quad (alpha 0.2 < cutoff 0.5) between the camera and the floor
    let mut b = floor(0.5);
    let blocker = b.material(TestMaterial::diffuse([0.0; 3]));
    b.quad(blocker, [-50.0, 0.5, 50.0], [50.0, 0.5, 50.0], [50.0, 0.5, -50.0], [-50.0, 0.5, -50.0]);
    let mut v = doc(&b);
    v["materials"][blocker]["alphaMode"] = json!("MASK");
    v["materials"][blocker]["pbrMetallicRoughness"]["baseColorFactor"] = json!([0, 0, 0, 0.2]);
    let s = under_unit_sky(load(&v, CameraChoice::First).unwrap());
    let w = World::new(s);
    let m = mean_rgb(&render(&w, &uniform(4, 16, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }));
    assert!((m[0] - 0.5).abs() < 0.02, "the cut-out is invisible to camera and light: {m:?}");
    // opaque again: the black blocker is all the camera sees
    v["materials"][blocker]["alphaMode"] = json!("OPAQUE");
    let s = under_unit_sky(load(&v, CameraChoice::First).unwrap());
    let m = mean_rgb(&render(&World::new(s), &uniform(4, 16, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }));
    assert_eq!(m[0], 0.0);
    // BLEND at alpha 0.2: stochastic, unbiased for the mean (0.8 of the floor)
    v["materials"][blocker]["alphaMode"] = json!("BLEND");
    let s = under_unit_sky(load(&v, CameraChoice::First).unwrap());
    let m = mean_rgb(&render(&World::new(s), &uniform(8, 256, 2), Rect { x0: 0, y0: 0, width: 8, height: 8 }));
    // camera through the pane (0.8) × light through the pane (0.8) × ρ
    assert!((m[0] - 0.5 * 0.8 * 0.8).abs() < 0.02, "{m:?}");
}

/// Attribute records exist for every face once any face has attributes
/// (the first face included), and not at all in a flat scene.
#[test]
fn attribute_records_cover_exactly_the_faces_that_have_attributes() {
    let flat = load(&doc(&floor(1.0)), CameraChoice::First).unwrap();
    assert!(flat.shading.is_empty() && flat.shading_of(0).flags == 0);
    let mut v = doc(&floor(1.0));
    add_uv(&mut v, 0, [0.25, 0.5]);
    let uv = load(&v, CameraChoice::First).unwrap();
    assert_eq!(uv.shading.len(), uv.faces.len());
    assert!((0..uv.faces.len()).all(|i| uv.shading_of(i).flags == worker::scene::mesh::flags::UV0));
    // a shipped scene: every face of a textured material can read its UVs
    let t = shipped("textured.gltf");
    for (i, f) in t.faces.iter().enumerate() {
        if t.materials[f.material as usize].is_textured() {
            assert_ne!(t.shading_of(i).flags & worker::scene::mesh::flags::UV0, 0, "face {i}");
        }
    }
}

/// A sparse accessor: here POSITION without a base view (zeros), every
/// element replaced by a sparse value, loads the same triangles as the
/// plain accessor; an inconsistent one is refused by name.
#[test]
fn sparse_accessors_load_and_bad_ones_are_named() {
    let plain = doc(&floor(1.0));
    let pos = plain["meshes"][0]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize;
    let acc = plain["accessors"][pos].clone();
    let count = acc["count"].as_u64().unwrap() as usize;
    let mut v = plain.clone();
    let indices: Vec<u8> = (0..count as u16).flat_map(|i| i.to_le_bytes()).collect();
    let index_view = add_view(&mut v, &indices);
    let a = &mut v["accessors"][pos];
    a["sparse"] = json!({
        "count": count,
        "indices": {"bufferView": index_view, "componentType": 5123},
        "values": {"bufferView": acc["bufferView"], "byteOffset": acc.get("byteOffset").cloned().unwrap_or(json!(0))}
    });
    a.as_object_mut().unwrap().remove("bufferView");
    a.as_object_mut().unwrap().remove("byteOffset");
    let (want, got) = (load(&plain, CameraChoice::First).unwrap(), load(&v, CameraChoice::First).unwrap());
    assert_eq!(got.faces, want.faces);
    assert_eq!(got.positions, want.positions);
    v["accessors"][pos]["sparse"]["count"] = json!(count + 1);
    let err = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(err.contains("sparse") && err.contains(&format!("{} values for its {count} elements", count + 1)), "{err}");
}

fn shipped(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name);
    let bytes = std::fs::read(&path).unwrap();
    load_with(
        &bytes,
        path.parent(),
        &path,
        &LoadOptions { camera: CameraChoice::First, aspect: (24, 24), ..LoadOptions::default() },
    )
    .unwrap()
}

#[test]
fn textured_scenes_are_bit_identical_across_tile_sizes() {
    for name in [
        "textured.gltf",
        "features.gltf",
        "coated.gltf",
        "sheen.gltf",
        "brushed.gltf",
        "iridescent.gltf",
        "dispersion.gltf",
    ] {
        let mut scene = shipped(name);
        if scene.punctual.is_empty() && scene.materials.iter().all(|m| !m.is_emissive()) {
            // the layered scenes are lit by an environment: a sky brighter near the zenith
            let texels = (0..32).map(|i| [4.0 - (i / 8) as f32; 3]).collect();
            scene.environment = Some(worker::scene::environment::Environment::new(8, 4, texels, 1.0, 0.0).unwrap());
        }
        let w = World::new(scene);
        let job = uniform(24, 4, 6);
        let whole = render(&w, &job, Rect { x0: 0, y0: 0, width: 24, height: 24 });
        for tile in [5u32, 8] {
            for y0 in (0..24).step_by(tile as usize) {
                for x0 in (0..24).step_by(tile as usize) {
                    let r = Rect { x0, y0, width: tile.min(24 - x0), height: tile.min(24 - y0) };
                    let part = render(&w, &job, r);
                    for py in 0..r.height {
                        for px in 0..r.width {
                            let a = part.radiance[(py * r.width + px) as usize];
                            let b = whole.radiance[((y0 + py) * 24 + x0 + px) as usize];
                            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "{name} tile {tile} pixel {px},{py}");
                        }
                    }
                }
            }
        }
        assert!(whole.radiance.iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
    }
}

#[test]
fn shipped_feature_scenes_load_what_they_use() {
    let t = shipped("textured.gltf");
    assert_eq!(t.punctual.len(), 2);
    assert_eq!(t.textures.len(), 4);
    assert!(t.warnings.is_empty(), "{:?}", t.warnings);
    let f = shipped("features.gltf");
    // 9 instances of a 12-triangle cube, the floor, colours, leaf and pane
    assert_eq!(f.faces.len(), 9 * 12 + 4 * 2);
    assert!(f.has_pass_through());
    let c = shipped("coated.gltf");
    assert!(c.warnings.iter().all(|w| w.contains("no lights")), "{:?}", c.warnings);
    let coats: Vec<_> = c.materials.iter().filter_map(|m| m.clearcoat.as_ref()).collect();
    assert_eq!(coats.len(), 5);
    assert_eq!(coats.iter().filter(|k| k.texture.is_some()).count(), 1);
    let s = shipped("sheen.gltf");
    assert!(s.warnings.iter().all(|w| w.contains("no lights")), "{:?}", s.warnings);
    let sheens: Vec<_> = s.materials.iter().filter_map(|m| m.sheen.as_ref()).collect();
    assert_eq!(sheens.len(), 5);
    assert_eq!(sheens.iter().filter(|k| k.color_texture.is_some()).count(), 1);
    assert_eq!(s.materials.iter().filter(|m| m.sheen.is_some() && m.clearcoat.is_some()).count(), 1);
    let b = shipped("brushed.gltf");
    assert!(b.warnings.iter().all(|w| w.contains("no lights")), "{:?}", b.warnings);
    assert_eq!(b.materials.iter().filter(|m| m.anisotropy.is_some()).count(), 5);
    // the spheres have no TANGENT: MikkTSpace made them for the anisotropy
    assert!(b.vertices.tangent.iter().filter(|t| t.truncate().length() > 0.5).count() > 5 * 64 * 32);
    let i = shipped("iridescent.gltf");
    assert!(i.warnings.iter().all(|w| w.contains("no lights")), "{:?}", i.warnings);
    let films: Vec<_> = i.materials.iter().filter_map(|m| m.iridescence.as_ref()).collect();
    assert_eq!(films.len(), 5);
    assert_eq!(films.iter().filter(|f| f.thickness_texture.is_some()).count(), 1);
    let d = shipped("dispersion.gltf");
    assert!(d.warnings.iter().all(|w| w.contains("no lights")), "{:?}", d.warnings);
    let mut dispersions: Vec<f32> = d.materials.iter().filter(|m| !m.thin).map(|m| m.dispersion).collect();
    dispersions.sort_by(f32::total_cmp);
    assert_eq!(dispersions, [0.0, 2.0, 10.0]);
}
