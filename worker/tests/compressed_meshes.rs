//! Compressed meshes: `KHR_draco_mesh_compression` files made by Google's
//! `draco_transcoder` and an `EXT_meshopt_compression` file made by
//! `gltfpack -cc` (`tests/data/README.md`) load as the uncompressed scenes
//! they came from, up to the quantization they were written with, and
//! broken ones are named.

mod common;

use std::path::Path;

use common::{mean_rgb, render, uniform};
use glam::Vec3A;
use worker::scene::environment::Environment;
use worker::scene::{load_with, CameraChoice, LoadOptions, Scene, SceneError};
use worker::{Rect, World};

fn file(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap()
}

fn load(bytes: &[u8]) -> Result<Scene, SceneError> {
    load_with(bytes, None, Path::new("t.glb"), &LoadOptions { camera: CameraChoice::First, ..LoadOptions::default() })
}

fn bounds(s: &Scene) -> (Vec3A, Vec3A) {
    let lo = s.positions.iter().fold(Vec3A::splat(f32::MAX), |a, p| a.min(Vec3A::from(*p)));
    let hi = s.positions.iter().fold(Vec3A::splat(f32::MIN), |a, p| a.max(Vec3A::from(*p)));
    (lo, hi)
}

/// The mean RGB of a 16×16 render at 64 spp, depth 4.
fn mean_16(s: Scene) -> [f64; 3] {
    mean_rgb(&render(&World::new(s), &uniform(16, 64, 4), Rect { x0: 0, y0: 0, width: 16, height: 16 }))
}

fn assert_close(a: [f64; 3], b: [f64; 3], tolerance: f64, what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert!((x / y - 1.0).abs() < tolerance, "{what}: {a:?} against {b:?}");
    }
}

#[test]
fn a_draco_compressed_box_loads_as_the_original() {
    let original = load(&file("../scenes/cornell-box.gltf")).unwrap();
    let draco = load(&file("tests/data/cornell-box-draco.glb")).unwrap();
    assert_eq!(draco.faces.len(), original.faces.len());
    // 11-bit positions over the box's 0.56 m: steps of 2.7e-4
    let ((a, b), (c, d)) = (bounds(&draco), bounds(&original));
    assert!((a - c).abs().max_element() < 3e-4 && (b - d).abs().max_element() < 3e-4, "{a} {b} against {c} {d}");
    assert_close(mean_16(draco), mean_16(original), 0.01, "the box's image");
}

#[test]
fn draco_normals_and_texture_coordinates_shade_as_the_originals() {
    // the transcoded file has no lights (the transcoder refuses punctual
    // ones): both are lit by the same sky
    let sky = |mut s: Scene| {
        s.punctual.clear();
        let texels = (0..32).map(|i| [3.0 - (i / 8) as f32 * 0.5; 3]).collect();
        s.environment = Some(Environment::new(8, 4, texels, 1.0, 0.0).unwrap());
        s
    };
    let original = sky(load(&file("../scenes/textured.gltf")).unwrap());
    let draco = sky(load(&file("tests/data/textured-draco.glb")).unwrap());
    assert!(!draco.vertices.uv0.is_empty() && !draco.vertices.normal.is_empty(), "UVs and normals decoded");
    assert_eq!(draco.textures.len(), original.textures.len());
    assert_close(mean_16(draco), mean_16(original), 0.02, "the textured sphere's image");
}

/// The GLB's JSON chunk, edited by `edit`, with the same BIN chunk.
fn edited(glb: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let mut g = gltf::Glb::from_slice(glb).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&g.json).unwrap();
    edit(&mut json);
    g.json = serde_json::to_vec(&json).unwrap().into();
    g.to_vec().unwrap()
}

#[test]
fn broken_draco_primitives_are_named() {
    let glb = file("tests/data/cornell-box-draco.glb");
    let draco = |p: &mut serde_json::Value| -> serde_json::Value {
        p["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"].clone()
    };
    // a bitstream cut short
    let cut = edited(&glb, |j| {
        let view = draco(j)["bufferView"].as_u64().unwrap() as usize;
        j["bufferViews"][view]["byteLength"] = 9.into();
    });
    let e = load(&cut).unwrap_err().to_string();
    assert!(e.contains("Draco bitstream does not decode"), "{e}");
    // a bufferView the file does not have
    let missing = edited(&glb, |j| {
        j["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"] = 99.into()
    });
    let e = load(&missing).unwrap_err().to_string();
    assert!(e.contains("names no bufferView"), "{e}");
    // an attribute id the bitstream does not have
    let unknown = edited(&glb, |j| {
        j["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["attributes"]["POSITION"] = 7.into()
    });
    let e = load(&unknown).unwrap_err().to_string();
    assert!(e.contains("no attribute 7") && e.contains("POSITION"), "{e}");
    // an accessor without data that no Draco primitive decodes stays invalid
    let plain = edited(&glb, |j| {
        j["meshes"][0]["primitives"][0]["extensions"].as_object_mut().unwrap().clear();
    });
    let e = load(&plain).unwrap_err().to_string();
    assert!(e.contains("bufferView"), "{e}");
}

#[test]
fn a_meshopt_compressed_scene_renders_as_the_original() {
    // gltfpack -cc: positions, normals (octahedral filter), texture
    // coordinates (under KHR_texture_transform) and indices in meshopt
    // streams, a fallback buffer without data; lights and camera kept
    let original = load(&file("../scenes/textured.gltf")).unwrap();
    let packed = load(&file("tests/data/textured-meshopt.glb")).unwrap();
    // gltfpack drops the sphere's degenerate triangles at its poles
    let (n, m) = (packed.faces.len(), original.faces.len());
    assert!(n <= m && n + 8 >= m, "{n} triangles of {m}");
    assert_eq!(packed.punctual.len(), 2);
    let ((a, b), (c, d)) = (bounds(&packed), bounds(&original));
    assert!((a - c).abs().max_element() < 1e-3 && (b - d).abs().max_element() < 1e-3, "{a} {b} against {c} {d}");
    assert_close(mean_16(packed), mean_16(original), 0.01, "the textured scene's image");
}

#[test]
fn broken_meshopt_views_are_named() {
    let glb = file("tests/data/textured-meshopt.glb");
    let compressed = |j: &serde_json::Value| -> usize {
        j["bufferViews"].as_array().unwrap().iter().position(|v| v.get("extensions").is_some()).unwrap()
    };
    // a stream whose claimed length is cut short
    let cut = edited(&glb, |j| {
        let v = compressed(j);
        j["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]["byteLength"] = 3.into();
    });
    let e = load(&cut).unwrap_err().to_string();
    assert!(e.contains("EXT_meshopt_compression") && e.contains("does not decode"), "{e}");
    // an unknown filter, and a count that does not fill the view
    let filter = edited(&glb, |j| {
        let v = compressed(j);
        j["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]["filter"] = "ZIGZAG".into();
    });
    let e = load(&filter).unwrap_err().to_string();
    assert!(e.contains("ZIGZAG"), "{e}");
    let count = edited(&glb, |j| {
        let v = compressed(j);
        let c = j["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]["count"].as_u64().unwrap();
        j["bufferViews"][v]["extensions"]["EXT_meshopt_compression"]["count"] = (c + 3).into();
    });
    assert!(load(&count).is_err());
}
