//! Meshes kept instanced (one object-space copy, a transform per instance,
//! a two-level BVH) trace and shade as their flattened copies do: the same
//! closest hits and occlusion ray by ray, and the same images up to
//! rounding, for GPU instances under rotation and non-uniform scale and for
//! a normal-mapped mesh placed by several nodes, one of them mirrored.

use std::path::Path;

use glam::Vec3A;
use serde_json::{json, Value};
use worker::rng::SampleRng;
use worker::scene::{load_with, CameraChoice, Instancing, LoadOptions, Scene};
use worker::{render_tile, Budget, JobSettings, Rect, SamplerKind, TileCache, World};

fn shipped_json(name: &str) -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name);
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn load(v: &Value, instances: Instancing) -> Scene {
    let bytes = serde_json::to_vec(v).unwrap();
    let opts = LoadOptions { camera: CameraChoice::First, aspect: (32, 32), instances };
    load_with(&bytes, None, Path::new("t.gltf"), &opts).unwrap()
}

/// textured.gltf's normal-mapped ball placed twice more by nodes of its
/// own: mirrored and shrunk, and squashed and turned.
fn three_balls() -> Value {
    let mut v = shipped_json("textured.gltf");
    let nodes = v["nodes"].as_array_mut().unwrap();
    let first = nodes.len();
    nodes.push(json!({"name": "Mirrored", "mesh": 1, "translation": [-1.9, 0.0, 0.6], "scale": [-0.6, 0.6, 0.6]}));
    nodes.push(json!({"name": "Squashed", "mesh": 1, "translation": [1.9, 0.2, 0.4],
        "rotation": [0.0, 0.38268343, 0.0, 0.92387953], "scale": [0.5, 0.9, 0.35]}));
    v["scenes"][0]["nodes"].as_array_mut().unwrap().extend([json!(first), json!(first + 1)]);
    v
}

fn features() -> Value {
    shipped_json("features.gltf")
}

#[test]
fn the_policy_decides_what_stays_instanced() {
    let (flat, kept) = (load(&three_balls(), Instancing::Flatten), load(&three_balls(), Instancing::Keep));
    assert!(flat.instances.is_empty() && flat.prototypes.is_empty());
    assert_eq!(flat.flat_faces, flat.faces.len());
    assert_eq!(kept.instances.len(), 3, "the ball, placed three times");
    assert_eq!(kept.prototypes.len(), 1);
    assert_eq!(kept.flat_faces, 2, "the floor stays flat: it is used once");
    // flattening drops the triangles that are degenerate after the
    // transform, keeping drops those degenerate before it: the ball's pole
    // slivers round differently
    assert!(kept.drawn_triangles().abs_diff(flat.faces.len() as u64) <= 16);
    assert!(kept.instances.iter().filter(|i| i.mirrors).count() == 1);
    for (a, b) in [(kept.bounds_min, flat.bounds_min), (kept.bounds_max, flat.bounds_max)] {
        assert!((a - b).abs().max_element() < 1e-5, "{a} vs {b}");
    }
    // auto keeps nothing this small: every shipped scene is flattened as before
    let auto = load(&features(), Instancing::Auto);
    assert!(auto.instances.is_empty());
    assert_eq!(auto.faces.len(), 9 * 12 + 4 * 2);
    let kept = load(&features(), Instancing::Keep);
    assert_eq!((kept.instances.len(), kept.prototypes.len()), (9, 1));
    assert_eq!(kept.drawn_triangles(), auto.faces.len() as u64);
}

#[test]
fn emissive_meshes_are_always_flattened() {
    let mut v = three_balls();
    v["materials"][1]["emissiveFactor"] = json!([1.0, 0.5, 0.2]);
    let kept = load(&v, Instancing::Keep);
    assert!(kept.instances.is_empty(), "the light table samples world-space emitters");
}

#[test]
fn singular_instances_are_skipped_with_a_warning() {
    let mut v = three_balls();
    v["nodes"][5]["scale"] = json!([0.0, 1.0, 1.0]);
    let kept = load(&v, Instancing::Keep);
    assert_eq!(kept.instances.len(), 2);
    assert!(kept.warnings.iter().any(|w| w.contains("singular")), "{:?}", kept.warnings);
    // one instance left: a top level of a single leaf still finds it
    v["nodes"][6]["scale"] = json!([1.0, 0.0, 1.0]);
    let one = World::new(load(&v, Instancing::Keep));
    assert_eq!(one.scene.instances.len(), 1);
    let ball = one.scene.instances[0].to_world.transform_point3a(Vec3A::new(0.0, 1.0, 0.0));
    let from = ball + Vec3A::new(0.0, 0.0, 5.0);
    let hit = one.bvh.intersect(from, (ball - from).normalize(), 0.0, f32::INFINITY).expect("the ball");
    assert_eq!(hit.instance, 0);
    assert!(image(&one, 8).iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
}

/// Random rays through the scene's box: both worlds find the same closest
/// hits (distance, material, normal) and the same occlusion, but for rays
/// that graze an edge, where rounding may pick the other triangle.
fn hits_agree(v: &Value) {
    let (flat, kept) = (World::new(load(v, Instancing::Flatten)), World::new(load(v, Instancing::Keep)));
    let (lo, hi) = (flat.scene.bounds_min, flat.scene.bounds_max);
    let mut r = SampleRng::from_hash(11);
    let mut point = || lo + (hi - lo) * Vec3A::new(r.next_f32(), r.next_f32(), r.next_f32()) * 1.2 - (hi - lo) * 0.1;
    let (mut same, mut hits, rays) = (0, 0, 4000);
    for _ in 0..rays {
        let (o, target) = (point(), point());
        let d = (target - o).normalize_or_zero();
        if d == Vec3A::ZERO {
            continue;
        }
        let a = flat.bvh.intersect(o, d, 0.0, f32::INFINITY);
        let b = kept.bvh.intersect(o, d, 0.0, f32::INFINITY);
        let occluded = (flat.bvh.occluded(o, d, 0.0, 3.0), kept.bvh.occluded(o, d, 0.0, 3.0));
        let agree = match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => {
                hits += 1;
                let material = |w: &World, t: u32| w.scene.faces[t as usize].material;
                (a.t - b.t).abs() <= 1e-4 * a.t.max(1.0)
                    && material(&flat, a.triangle) == material(&kept, b.triangle)
                    && (a.normal - b.normal).length() < 1e-3
            }
            _ => false,
        };
        if agree && occluded.0 == occluded.1 {
            same += 1;
        }
    }
    assert!(hits > rays / 4, "{hits} hits");
    assert!(same as f64 >= 0.995 * rays as f64, "{same} of {rays} rays agree");
}

#[test]
fn kept_instances_are_hit_where_their_flattened_copies_are() {
    hits_agree(&three_balls());
    hits_agree(&features());
}

fn image(world: &World, size: u32) -> Vec<[f32; 3]> {
    let job = JobSettings {
        width: size,
        height: size,
        max_depth: 6,
        sampler: SamplerKind::Uniform,
        budget: Budget::Spp(8),
        ..Default::default()
    };
    render_tile(world, &job, Rect { x0: 0, y0: 0, width: size, height: size }, None, &mut TileCache::default()).radiance
}

#[test]
fn kept_instances_render_as_their_flattened_copies() {
    for (name, v) in [("three balls", three_balls()), ("features", features())] {
        let (flat, kept) = (World::new(load(&v, Instancing::Flatten)), World::new(load(&v, Instancing::Keep)));
        let (a, b) = (image(&flat, 32), image(&kept, 32));
        let (mut err, mut mean, mut close) = (0.0f64, 0.0f64, 0usize);
        for (p, q) in a.iter().zip(&b) {
            assert!(q.iter().all(|c| c.is_finite() && *c >= 0.0), "{name}: {q:?}");
            let mut near = true;
            for c in 0..3 {
                let (x, y) = (p[c] as f64, q[c] as f64);
                err += (x - y).powi(2) / (x * x + 1e-2);
                mean += x;
                near &= (x - y).abs() <= 1e-3 * x.max(1e-2);
            }
            close += near as usize;
        }
        let relmse = err / (3 * a.len()) as f64;
        assert!(mean > 0.0, "{name}: a black image proves nothing");
        // the same paths, but for the few a rounding difference sends elsewhere
        assert!(relmse < 1e-3, "{name}: relMSE {relmse:e} between the two loads");
        assert!(close as f64 >= 0.9 * a.len() as f64, "{name}: {close} of {} pixels alike", a.len());
    }
}
