//! The material's layers in whole renders: `KHR_materials_clearcoat` (the
//! coat's Fresnel share over a black base, energy over a white one, its
//! weight texture, its normal — the unmapped one unless it has its own
//! map —, the loader's errors for a coat's broken texture references) and
//! the textures of `KHR_materials_specular` and `_transmission`.

mod common;

use common::*;
use serde_json::{json, Value};
use worker::scene::environment::Environment;
use worker::scene::{CameraChoice, Scene};
use worker::{Rect, World};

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
    add_planar_uv(&mut v, 0);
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

/// The two-texel floor (left black, right white; nearest) with a black base
/// of roughness 0 under a full dielectric layer: all it shows of the unit
/// sky is its Fresnel reflection, F0 = 0.04 × specular colour × specular.
fn black_glossy_floor() -> Value {
    let mut v = two_texel_floor();
    let m = &mut v["materials"][0];
    m["pbrMetallicRoughness"] =
        json!({"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.0});
    m["extensions"]["KHR_materials_specular"] = json!({"specularFactor": 1.0});
    v
}

#[test]
fn the_specular_colour_texture_tints_the_dielectric_layer() {
    let mut v = black_glossy_floor();
    add_uv(&mut v, 0, [0.75, 0.5]); // the white texel
    add_uv(&mut v, 1, [0.25, 0.5]); // the black texel
    let plain = lit(&v);
    assert!((plain[0] - 0.04).abs() < 1e-4, "F0 of IOR 1.5 straight down: {plain:?}");
    let specular = |v: &mut Value, ext: Value| v["materials"][0]["extensions"]["KHR_materials_specular"] = ext;
    // specularColorTexture (sRGB RGB) × specularColorFactor, × specularFactor
    specular(&mut v, json!({"specularFactor": 1.0, "specularColorTexture": {"index": 0, "texCoord": 1}}));
    let black = lit(&v);
    assert!(black.iter().all(|c| *c < 1e-9), "a black specular colour texel: no reflection, {black:?}");
    specular(&mut v, json!({"specularFactor": 1.0, "specularColorTexture": {"index": 0}}));
    assert_eq!(lit(&v), plain, "a white one: the untextured reflection");
    specular(
        &mut v,
        json!({"specularFactor": 0.5, "specularColorFactor": [1.0, 0.5, 0.0], "specularColorTexture": {"index": 0}}),
    );
    let tinted = lit(&v);
    for (c, want) in tinted.iter().zip([0.02, 0.01, 0.0]) {
        assert!((c - want).abs() < 1e-4, "factor × texel: {tinted:?}");
    }
}

#[test]
fn the_specular_texture_reads_its_alpha() {
    // a 1×1 texture of alpha 0: specular 0, the dielectric layer gone
    let mut v = black_glossy_floor();
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[255, 255, 255, 0])}]);
    add_uv(&mut v, 0, [0.5, 0.5]);
    v["materials"][0]["extensions"]["KHR_materials_specular"] =
        json!({"specularFactor": 1.0, "specularTexture": {"index": 0}});
    assert_eq!(lit(&v), [0.0; 3]);
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[0, 0, 0, 255])}]);
    assert!((lit(&v)[0] - 0.04).abs() < 1e-4, "alpha 1 (its RGB is not read)");
}

#[test]
fn the_transmission_texture_reads_its_red_channel() {
    // a thin, smooth, white transmissive quad over a black floor, seen from
    // above under the unit sky: transmitting, it shows the black floor
    // through it (only its 4 % reflection is seen); not transmitting, its
    // white diffuse base reflects the sky
    let mut b = worker::testing::GltfBuilder::default();
    let pane = b.material(worker::testing::TestMaterial::pbr([1.0; 3], 0.0, 0.0));
    let black = b.material(worker::testing::TestMaterial::diffuse([0.0; 3]));
    b.quad(pane, [-50.0, 0.5, 50.0], [50.0, 0.5, 50.0], [50.0, 0.5, -50.0], [-50.0, 0.5, -50.0]);
    b.quad(black, [-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    b.camera([0.0, 1.0, 0.0], [-s, 0.0, 0.0, s], 0.02);
    let mut v = doc(&b);
    v["images"] = json!([{"uri": two_texel_png()}]);
    v["samplers"] = json!([{"magFilter": 9728}]);
    v["textures"] = json!([{"source": 0, "sampler": 0}]);
    add_uv(&mut v, 0, [0.75, 0.5]); // white: R = 1
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_materials_transmission"));
    let transmission = |v: &mut Value, t: Value| v["materials"][pane]["extensions"]["KHR_materials_transmission"] = t;
    transmission(&mut v, json!({"transmissionFactor": 1.0, "transmissionTexture": {"index": 0}}));
    let through = lit(&v)[0];
    transmission(&mut v, json!({"transmissionFactor": 1.0}));
    assert_eq!(lit(&v)[0], through, "a white texel is the factor");
    assert!(through < 0.05, "transmitting: {through}");
    add_uv(&mut v, 1, [0.25, 0.5]); // black: R = 0
    transmission(&mut v, json!({"transmissionFactor": 1.0, "transmissionTexture": {"index": 0, "texCoord": 1}}));
    let opaque = lit(&v)[0];
    assert!(opaque > 0.9, "a black texel: no transmission, the white base lit: {opaque}");
}

/// A scene lit only by a white emitter quad (radiance 1) facing the
/// camera straight on (`direct`), or, above the camera, a Lambert floor.
fn emitter_scene(direct: bool) -> Value {
    use worker::testing::{GltfBuilder, TestMaterial};
    let mut b = GltfBuilder::default();
    let lamp = b.material(TestMaterial::emitter([0.0; 3], [1.0; 3], 1.0));
    let s = std::f32::consts::FRAC_1_SQRT_2;
    if direct {
        let q = [[-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]];
        b.quad_facing(lamp, q, [0.0, 1.0, 0.0]);
        b.camera([0.0, 1.0, 0.0], [-s, 0.0, 0.0, s], 0.02);
    } else {
        let floor = b.material(TestMaterial::diffuse([1.0; 3]));
        b.quad(floor, [-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]);
        let q = [[-0.1, 1.0, 0.1], [0.1, 1.0, 0.1], [0.1, 1.0, -0.1], [-0.1, 1.0, -0.1]];
        b.quad_facing(lamp, q, [0.0, 0.0, 0.0]);
        b.camera([0.0, 0.5, 0.0], [-s, 0.0, 0.0, s], 0.02);
    }
    let mut v = doc(&b);
    v["extensionsUsed"].as_array_mut().unwrap().push(json!("KHR_materials_clearcoat"));
    v
}

#[test]
fn a_clear_coat_darkens_the_emission_under_it_on_both_sides_of_mis() {
    // coated_emission = emission × (1 − c·F_c(n·v)): seen straight on
    // (camera rays), 0.96 of it under a full coat
    let seen = |v: &Value| mean_4x4(load(v, CameraChoice::First).unwrap());
    let mut v = emitter_scene(true);
    let bare = seen(&v)[0];
    assert!((bare - 1.0).abs() < 1e-6, "{bare}");
    v["materials"][0]["extensions"]["KHR_materials_clearcoat"] = json!({"clearcoatFactor": 1.0});
    let coated = seen(&v)[0];
    assert!((coated - 0.96).abs() < 1e-5, "straight on: {coated}");
    // and light sampling darkens it as the hit does: a floor lit from 1 m
    // by a 0.2 m lamp (within 8° of its normal, where F_c < 0.0401)
    let mut v = emitter_scene(false);
    let lit = |v: &Value| {
        let w = World::new(load(v, CameraChoice::First).unwrap());
        mean_rgb(&render(&w, &uniform(4, 256, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }))[0]
    };
    let bare = lit(&v);
    v["materials"][0]["extensions"]["KHR_materials_clearcoat"] = json!({"clearcoatFactor": 1.0});
    let ratio = lit(&v) / bare;
    assert!((ratio - 0.96).abs() < 2e-3, "the floor under a coated lamp: {ratio} of its light");
}
