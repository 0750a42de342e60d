//! `KHR_materials_clearcoat` in whole renders: the coat's Fresnel share
//! over a black base, energy over a white one, its weight texture, its
//! normal (the unmapped one unless it has its own map), and the loader's
//! errors for a coat's broken texture references.

mod common;

use common::*;
use serde_json::{json, Value};
use worker::scene::environment::Environment;
use worker::scene::{CameraChoice, Scene};

/// Sets material 0's clear coat.
fn coat(v: &mut Value, coat: Value) {
    v["materials"][0]["extensions"]["KHR_materials_clearcoat"] = coat;
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_materials_clearcoat"));
}

fn lit(v: &Value) -> [f64; 3] {
    mean_4x4(under_unit_sky(load(v, CameraChoice::First).unwrap()))
}

#[test]
fn a_smooth_coat_over_black_reflects_its_fresnel_share_of_the_sky() {
    // the camera looks straight down (fov 0.02 rad): F_c = 0.04 to 1e-9
    for (factor, want) in [(1.0, 0.04), (0.5, 0.02)] {
        let mut v = doc(&floor(0.0));
        coat(&mut v, json!({"clearcoatFactor": factor}));
        for c in lit(&v) {
            assert!((c - want).abs() < 1e-5, "clearcoat {factor}: {c} against {want}");
        }
    }
    // factor 0 switches the layer off, whatever else it says
    let mut v = doc(&floor(0.0));
    coat(&mut v, json!({"clearcoatFactor": 0.0, "clearcoatRoughnessFactor": 0.5}));
    assert!(load(&v, CameraChoice::First).unwrap().materials[0].clearcoat.is_none());
    assert_eq!(lit(&v), [0.0; 3]);
}

#[test]
fn a_coat_over_white_keeps_the_furnace_lit() {
    // what the coat reflects the base no longer does: a white Lambert floor
    // under a smooth coat still returns the unit sky, a rough one a little less
    let mut v = doc(&floor(1.0));
    coat(&mut v, json!({"clearcoatFactor": 1.0}));
    for c in lit(&v) {
        assert!((c - 1.0).abs() < 0.01, "smooth coat over white: {c}");
    }
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.6}));
    let m = lit(&v);
    for c in m {
        assert!(c > 0.97 && c < 1.01, "rough coat over white: {m:?}");
    }
}

#[test]
fn the_coat_texture_weighs_it_by_its_red_channel() {
    let mut v = two_texel_floor();
    v["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = json!([0.0, 0.0, 0.0, 1.0]);
    add_uv(&mut v, 0, [0.75, 0.5]); // the white texel
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatTexture": {"index": 0}}));
    assert!((lit(&v)[0] - 0.04).abs() < 1e-5);
    add_uv(&mut v, 1, [0.25, 0.5]); // the black texel
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatTexture": {"index": 0, "texCoord": 1}}));
    assert_eq!(lit(&v), [0.0; 3]);
}

/// The floor with planar texture coordinates (u along +x, v along +z) and
/// a 1×1 normal map tilting normals 45° towards the tangent as texture 0.
fn floor_with_tilting_map() -> Value {
    let mut v = doc(&floor(0.0));
    let position = v["meshes"][0]["primitives"][0]["attributes"]["POSITION"].as_u64().unwrap() as usize;
    let p = accessor_f32(&v, position);
    let uv: Vec<u8> =
        p.chunks(3).flat_map(|q| [(q[0] + 50.0) / 100.0, (q[2] + 50.0) / 100.0]).flat_map(f32::to_le_bytes).collect();
    let acc = add_accessor(&mut v, &uv, 5126, p.len() / 3, "VEC2", false);
    v["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = json!(acc);
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[218, 128, 218, 255])}]);
    v["textures"] = json!([{"source": 0}]);
    v
}

/// `s` under a sky that is bright (10) only within 45° of straight up.
fn under_a_bright_zenith(mut s: Scene) -> Scene {
    let texels = (0..32).map(|i| if i < 8 { [10.0; 3] } else { [0.0; 3] }).collect();
    s.environment = Some(Environment::new(8, 4, texels, 1.0, 0.0).unwrap());
    s
}

#[test]
fn the_coat_keeps_the_unmapped_normal_unless_it_has_its_own_map() {
    // a smooth coat over black, looked at from straight above, mirrors the
    // zenith (0.04 × 10) about an untilted normal, the horizon (dark) about
    // a normal tilted 45°
    let seen = |v: &Value| mean_4x4(under_a_bright_zenith(load(v, CameraChoice::First).unwrap()))[0];
    let mut v = floor_with_tilting_map();
    coat(&mut v, json!({"clearcoatFactor": 1.0}));
    let plain = seen(&v);
    assert!((plain - 0.4).abs() < 1e-3, "no maps: {plain}");
    v["materials"][0]["normalTexture"] = json!({"index": 0});
    let base_mapped = seen(&v);
    assert!((base_mapped - 0.4).abs() < 1e-3, "the base's map leaves the coat's normal alone: {base_mapped}");
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatNormalTexture": {"index": 0}}));
    let own = seen(&v);
    assert!(own < 0.01, "the coat's own map tilts it to the dark horizon: {own}");
}

#[test]
fn a_coat_with_a_broken_texture_is_named() {
    let mut v = doc(&floor(0.5));
    v["materials"][0]["name"] = json!("lacquer");
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatRoughnessTexture": {"texCoord": 0}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("lacquer") && e.contains("clearcoatRoughnessTexture") && e.contains("index"), "{e}");
    coat(&mut v, json!({"clearcoatFactor": 1.0, "clearcoatTexture": {"index": 3}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("lacquer") && e.contains("texture that does not exist"), "{e}");
    // required, and modelled: it loads without a warning
    coat(&mut v, json!({"clearcoatFactor": 1.0}));
    v["extensionsRequired"] = json!(["KHR_materials_clearcoat"]);
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().all(|w| !w.contains("clearcoat")), "{:?}", s.warnings);
}
