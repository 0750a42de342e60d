//! `KHR_materials_iridescence` in whole renders: a smooth black dielectric
//! floor seen straight down under a uniform unit sky shows exactly its
//! Fresnel at normal incidence — 0.04 bare, the film's reflectance
//! through a film — so the factor, the thickness range and both textures
//! show in one pixel; and the loader's errors for a broken film.

mod common;

use common::*;
use glam::Vec3A;
use serde_json::{json, Value};
use worker::scene::CameraChoice;
use worker::trace::iridescence::{film_fresnel, IridescenceParams};

/// The two-texel floor (left black, right white; nearest), black and
/// smooth under a full dielectric layer.
fn black_glossy_floor() -> Value {
    let mut v = two_texel_floor();
    v["materials"][0]["pbrMetallicRoughness"] =
        json!({"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.0});
    // the test builder's diffuse material turns the dielectric layer off
    v["materials"][0]["extensions"]["KHR_materials_specular"] = json!({"specularFactor": 1.0});
    add_uv(&mut v, 0, [0.75, 0.5]); // the white texel
    add_uv(&mut v, 1, [0.25, 0.5]); // the black texel
    v
}

fn film(v: &mut Value, f: Value) {
    set_extension(v, 0, "KHR_materials_iridescence", f);
}

fn lit(v: &Value) -> [f64; 3] {
    mean_4x4(under_unit_sky(load(v, CameraChoice::First).unwrap()))
}

/// The film's reflectance at normal incidence over F0 0.04, mixed by `factor`.
fn expected(factor: f32, thickness: f32) -> [f64; 3] {
    let f = film_fresnel(&IridescenceParams { factor, ior: 1.3, thickness }, 1.0, Vec3A::splat(0.04));
    let mixed = Vec3A::splat(0.04) + (f - Vec3A::splat(0.04)) * factor;
    mixed.to_array().map(f64::from)
}

fn assert_near(got: [f64; 3], want: [f64; 3], what: &str) {
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 2e-4, "{what}: {got:?} against {want:?}");
    }
}

#[test]
fn the_film_replaces_the_fresnel_by_its_factor_and_thickness() {
    let mut v = black_glossy_floor();
    let bare = lit(&v);
    assert_near(bare, [0.04; 3], "no film");
    // without a thickness texture the film is the maximum thick (400 nm)
    film(&mut v, json!({"iridescenceFactor": 1.0}));
    let full = lit(&v);
    assert_near(full, expected(1.0, 400.0), "a 400 nm film");
    let spread = full.iter().cloned().fold(f64::MIN, f64::max) - full.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.005, "a film colours the reflection: {full:?}");
    film(&mut v, json!({"iridescenceFactor": 0.5, "iridescenceThicknessMaximum": 250.0}));
    assert_near(lit(&v), expected(0.5, 250.0), "half a 250 nm film");
    // factor 0 (the default) is no film
    film(&mut v, json!({"iridescenceThicknessMaximum": 250.0}));
    assert!(load(&v, CameraChoice::First).unwrap().materials[0].iridescence.is_none());
    assert_eq!(lit(&v), bare);
}

#[test]
fn the_textures_weigh_the_factor_by_red_and_pick_the_thickness_by_green() {
    let mut v = black_glossy_floor();
    // a black factor texel: no film
    film(&mut v, json!({"iridescenceFactor": 1.0, "iridescenceTexture": {"index": 0, "texCoord": 1}}));
    assert_near(lit(&v), [0.04; 3], "factor texel 0");
    // a black thickness texel: the minimum (here 300 nm); white: the maximum
    let range =
        json!({"iridescenceFactor": 1.0, "iridescenceThicknessMinimum": 300.0, "iridescenceThicknessMaximum": 500.0});
    let mut f = range.clone();
    f["iridescenceThicknessTexture"] = json!({"index": 0, "texCoord": 1});
    film(&mut v, f);
    assert_near(lit(&v), expected(1.0, 300.0), "thickness texel 0");
    let mut f = range;
    f["iridescenceThicknessTexture"] = json!({"index": 0});
    film(&mut v, f);
    assert_near(lit(&v), expected(1.0, 500.0), "thickness texel 1");
}

#[test]
fn a_broken_film_is_named_and_a_good_one_loads_without_a_warning() {
    let mut v = black_glossy_floor();
    v["materials"][0]["name"] = json!("bubble");
    film(&mut v, json!({"iridescenceFactor": 1.0, "iridescenceIor": 0.5}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("bubble") && e.contains("iridescenceIor") && e.contains("at least 1"), "{e}");
    film(&mut v, json!({"iridescenceFactor": 1.0, "iridescenceThicknessMinimum": -5.0}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("bubble") && e.contains("thickness") && e.contains("negative"), "{e}");
    film(&mut v, json!({"iridescenceFactor": 1.0, "iridescenceThicknessTexture": {"texCoord": 0}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("bubble") && e.contains("iridescenceThicknessTexture") && e.contains("index"), "{e}");
    film(&mut v, json!({"iridescenceFactor": 1.0}));
    v["extensionsRequired"] = json!(["KHR_materials_iridescence"]);
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().all(|w| !w.contains("iridescence")), "{:?}", s.warnings);
}
