//! `KHR_materials_sheen` in whole renders, under a uniform unit sky seen
//! straight down (n·v = 1): the sheen alone reflects its directional albedo
//! (checked against an independent numpy quadrature of the extension's
//! lobe), it takes from the base what it reflects, its textures, and the
//! loader's errors for a broken sheen.

mod common;

use common::*;
use serde_json::{json, Value};
use worker::scene::CameraChoice;
use worker::{Rect, World};

fn sheen(v: &mut Value, sheen: Value) {
    set_extension(v, 0, "KHR_materials_sheen", sheen);
}

/// The mean RGB of a 4×4 image under the unit sky at 256 spp.
fn lit(v: &Value) -> [f64; 3] {
    let s = under_unit_sky(load(v, CameraChoice::First).unwrap());
    mean_rgb(&render(&World::new(s), &uniform(4, 256, 2), Rect { x0: 0, y0: 0, width: 4, height: 4 }))
}

/// E(n·v = 1) of the Charlie lobe at roughness 1 and 0.5, by numpy
/// (2000 × 1000 midpoints, cos θi = x³), not by the renderer's table.
const E_NORMAL_ROUGH_1: f64 = 0.16377;
const E_NORMAL_ROUGH_05: f64 = 0.02698;

#[test]
fn a_sheen_over_black_reflects_its_directional_albedo_in_its_colour() {
    let mut v = doc(&floor(0.0));
    sheen(&mut v, json!({"sheenColorFactor": [1.0, 0.5, 0.0], "sheenRoughnessFactor": 1.0}));
    let c = lit(&v);
    for (got, want) in c.iter().zip([E_NORMAL_ROUGH_1, E_NORMAL_ROUGH_1 * 0.5, 0.0]) {
        assert!((got - want).abs() < 0.03 * E_NORMAL_ROUGH_1, "roughness 1: {c:?}, E {E_NORMAL_ROUGH_1}");
    }
    sheen(&mut v, json!({"sheenColorFactor": [1.0, 1.0, 1.0], "sheenRoughnessFactor": 0.5}));
    let c = lit(&v)[0];
    assert!((c - E_NORMAL_ROUGH_05).abs() < 0.05 * E_NORMAL_ROUGH_05, "roughness 0.5: {c}, E {E_NORMAL_ROUGH_05}");
    // black switches the layer off (the extension's default colour)
    sheen(&mut v, json!({"sheenRoughnessFactor": 0.5}));
    assert!(load(&v, CameraChoice::First).unwrap().materials[0].sheen.is_none());
    assert_eq!(lit(&v), [0.0; 3]);
}

#[test]
fn a_sheen_takes_from_the_base_what_it_reflects() {
    // white Lambert under a white sheen seen straight down returns
    // E(1) + ∫ min(1 − E(1), 1 − E(n·l))·cos/π = 1 − ∫ max(0, E(n·l) − E(1))·cos/π:
    // the extension's minimum of the two sides' scalings loses what a
    // sheen reflects more of toward the horizon (numpy: 0.928 at roughness
    // 0.3, 0.864 at 1); never more than the sky
    let mut v = doc(&floor(1.0));
    let bare = lit(&v)[0];
    for (r, want) in [(0.3, 0.9282), (1.0, 0.8642)] {
        sheen(&mut v, json!({"sheenColorFactor": [1.0, 1.0, 1.0], "sheenRoughnessFactor": r}));
        let c = lit(&v)[0];
        assert!((c - want * bare).abs() < 0.01, "sheen roughness {r} over white: {c} (bare {bare}, want {want})");
    }
}

#[test]
fn the_sheen_textures_scale_colour_by_rgb_and_roughness_by_alpha() {
    let mut v = two_texel_floor();
    v["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = json!([0.0, 0.0, 0.0, 1.0]);
    add_uv(&mut v, 0, [0.75, 0.5]); // the white texel
    add_uv(&mut v, 1, [0.25, 0.5]); // the black texel
    let plain = json!({"sheenColorFactor": [1.0, 1.0, 1.0], "sheenRoughnessFactor": 1.0});
    sheen(&mut v, plain.clone());
    let untextured = lit(&v);
    let mut with = plain.clone();
    with["sheenColorTexture"] = json!({"index": 0});
    sheen(&mut v, with);
    assert_eq!(lit(&v), untextured, "a white colour texel is the factor");
    let mut with = plain.clone();
    with["sheenColorTexture"] = json!({"index": 0, "texCoord": 1});
    sheen(&mut v, with);
    assert_eq!(lit(&v), [0.0; 3], "a black colour texel: no sheen");
    // the two-texel image is opaque (alpha 1) everywhere: roughness unchanged
    let mut with = plain.clone();
    with["sheenRoughnessTexture"] = json!({"index": 0, "texCoord": 1});
    sheen(&mut v, with);
    assert_eq!(lit(&v), untextured, "roughness comes from alpha, not RGB");
    // an alpha of 128/255 halves the roughness
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[255, 255, 255, 128])}]);
    let mut with = plain;
    with["sheenRoughnessTexture"] = json!({"index": 0});
    sheen(&mut v, with);
    let half = lit(&v)[0];
    assert!((half - E_NORMAL_ROUGH_05).abs() < 0.06 * E_NORMAL_ROUGH_05, "alpha ½: {half}");
}

#[test]
fn a_broken_sheen_is_named_and_a_good_one_loads_without_a_warning() {
    let mut v = doc(&floor(0.5));
    v["materials"][0]["name"] = json!("velvet");
    sheen(&mut v, json!({"sheenColorFactor": [1.0, 1.0]}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("velvet") && e.contains("sheenColorFactor") && e.contains("three numbers"), "{e}");
    sheen(&mut v, json!({"sheenColorFactor": [1.0, 1.0, 1.0], "sheenColorTexture": {"texCoord": 0}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("velvet") && e.contains("sheenColorTexture") && e.contains("index"), "{e}");
    sheen(&mut v, json!({"sheenColorFactor": [1.0, 1.0, 1.0], "sheenRoughnessTexture": {"index": 4}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("velvet") && e.contains("texture that does not exist"), "{e}");
    sheen(&mut v, json!({"sheenColorFactor": [0.5, 0.5, 0.5], "sheenRoughnessFactor": 0.4}));
    v["extensionsRequired"] = json!(["KHR_materials_sheen"]);
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().all(|w| !w.contains("sheen")), "{:?}", s.warnings);
}
