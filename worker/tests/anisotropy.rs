//! `KHR_materials_anisotropy` in whole renders: a brushed metal floor seen
//! straight down, lit only by a long emitter bar running along +x beside
//! the mirror direction. A lobe stretched across the bar (along +z)
//! reaches it; one stretched along it (along +x, the tangent) or an
//! isotropic one does not. So the rotation, the direction texture (in
//! tangent space, with the bitangent's handedness), the strength texture
//! and the tangents MikkTSpace makes for an anisotropic material without
//! TANGENT all show in one number.

mod common;

use common::*;
use serde_json::{json, Value};
use worker::scene::CameraChoice;
use worker::testing::{GltfBuilder, TestMaterial};
use worker::{Rect, World};

/// The metal floor (mesh 0, roughness 0.1, planar UVs) and the bar at
/// height 1, z ∈ [0.3, 0.7], facing down; the camera 0.5 up, looking down.
fn brushed_floor() -> Value {
    let mut b = GltfBuilder::default();
    let metal = b.material(TestMaterial::pbr([1.0; 3], 1.0, 0.1));
    let lamp = b.material(TestMaterial::emitter([0.0; 3], [1.0; 3], 1.0));
    b.quad(metal, [-50.0, 0.0, 50.0], [50.0, 0.0, 50.0], [50.0, 0.0, -50.0], [-50.0, 0.0, -50.0]);
    b.quad_facing(lamp, [[-50.0, 1.0, 0.3], [50.0, 1.0, 0.3], [50.0, 1.0, 0.7], [-50.0, 1.0, 0.7]], [0.0, 0.0, 0.5]);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    b.camera([0.0, 0.5, 0.0], [-s, 0.0, 0.0, s], 0.02);
    let mut v = doc(&b);
    add_planar_uv(&mut v, 0);
    v
}

fn anisotropy(v: &mut Value, a: Value) {
    set_extension(v, 0, "KHR_materials_anisotropy", a);
}

/// The mean radiance (R) of a 4×4 image at 256 spp.
fn seen(v: &Value) -> f64 {
    let s = load(v, CameraChoice::First).unwrap();
    mean_rgb(&render(&World::new(s), &uniform(4, 256, 3), Rect { x0: 0, y0: 0, width: 4, height: 4 }))[0]
}

#[test]
fn the_lobe_stretches_along_the_rotated_tangent() {
    let mut v = brushed_floor();
    let isotropic = seen(&v);
    anisotropy(&mut v, json!({"anisotropyStrength": 1.0}));
    let along_bar = seen(&v);
    anisotropy(&mut v, json!({"anisotropyStrength": 1.0, "anisotropyRotation": std::f64::consts::FRAC_PI_2}));
    let across_bar = seen(&v);
    assert!(across_bar > 0.05, "stretched toward the bar: {across_bar}");
    assert!(
        across_bar > 20.0 * isotropic.max(along_bar),
        "across {across_bar}, along {along_bar}, isotropic {isotropic}"
    );
    // half the strength is α_x = mix(α, 1, ¼) ≈ 0.26: a narrower lobe that
    // still reaches the bar (26.6° off the mirror direction), brighter
    // there than the full strength's α_x = 1, which spreads to the horizon
    anisotropy(&mut v, json!({"anisotropyStrength": 0.5, "anisotropyRotation": std::f64::consts::FRAC_PI_2}));
    let half = seen(&v);
    assert!(half > 1.2 * across_bar && half > 20.0 * isotropic, "half strength: {half}, full {across_bar}");
    // the extension's default strength is 0: no anisotropy
    anisotropy(&mut v, json!({"anisotropyRotation": 1.0}));
    assert!(load(&v, CameraChoice::First).unwrap().materials[0].anisotropy.is_none());
    assert_eq!(seen(&v), isotropic);
}

#[test]
fn the_texture_gives_direction_in_tangent_space_and_strength_in_blue() {
    let mut v = brushed_floor();
    anisotropy(&mut v, json!({"anisotropyStrength": 1.0, "anisotropyRotation": std::f64::consts::FRAC_PI_2}));
    let across_bar = seen(&v);
    // direction (0, 1): along the bitangent, +z here (MikkTSpace's tangent
    // is +x, dP/du; the bitangent n × t = +z... as the handedness says)
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[128, 255, 255, 255])}]);
    v["textures"] = json!([{"source": 0}]);
    anisotropy(&mut v, json!({"anisotropyStrength": 1.0, "anisotropyTexture": {"index": 0}}));
    let textured = seen(&v);
    assert!(
        (textured - across_bar).abs() < 0.03 * across_bar,
        "texture (0, 1): {textured}, rotation 90°: {across_bar}"
    );
    // direction (1, 0), the tangent: along the bar
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[255, 128, 255, 255])}]);
    let along = seen(&v);
    assert!(along < across_bar / 20.0, "texture (1, 0): {along}");
    // blue 0: no strength, whatever the direction
    v["images"] = json!([{"uri": png_data_uri(1, 1, &[128, 255, 0, 255])}]);
    let weak = seen(&v);
    assert!(weak < across_bar / 20.0, "strength texel 0: {weak}");
}

#[test]
fn a_broken_anisotropy_is_named_and_a_good_one_loads_without_a_warning() {
    let mut v = brushed_floor();
    v["materials"][0]["name"] = json!("brushed");
    anisotropy(&mut v, json!({"anisotropyStrength": "strong"}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("brushed") && e.contains("anisotropyStrength") && e.contains("number"), "{e}");
    anisotropy(&mut v, json!({"anisotropyStrength": 0.5, "anisotropyTexture": {"index": 2}}));
    let e = load(&v, CameraChoice::First).unwrap_err().to_string();
    assert!(e.contains("brushed") && e.contains("texture that does not exist"), "{e}");
    anisotropy(&mut v, json!({"anisotropyStrength": 0.5}));
    v["extensionsRequired"] = json!(["KHR_materials_anisotropy"]);
    let s = load(&v, CameraChoice::First).unwrap();
    assert!(s.warnings.iter().all(|w| !w.contains("anisotropy")), "{:?}", s.warnings);
    // the material needs tangents, so the floor got MikkTSpace's
    assert!(s.vertices.tangent.iter().any(|t| t.x > 0.99), "no tangent along +x");
}
