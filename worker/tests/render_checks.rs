//! Analytic checks of the path tracer that need no reference renderer, and
//! the scene loader's handling of malformed files.

use std::path::Path;
use std::sync::Arc;

use worker::scene::{load_bytes, CameraChoice};
use worker::testing::{GltfBuilder, TestMaterial};
use worker::{render_tile, Budget, JobSettings, Rect, SamplerKind, TileCache, World};

/// Quaternion for a camera looking down −Z (glTF's default).
const LOOK_DOWN_MINUS_Z: [f32; 4] = [0.0, 0.0, 0.0, 1.0];

fn world(b: &GltfBuilder) -> World {
    let json = b.to_json();
    let scene =
        load_bytes(json.as_bytes(), None, Path::new("test.gltf"), &CameraChoice::First).expect("test scene loads");
    World::new(scene)
}

fn render(world: &World, job: &JobSettings) -> worker::TileResult {
    render_tile(
        world,
        job,
        Rect { x0: 0, y0: 0, width: job.width, height: job.height },
        None,
        &mut TileCache::default(),
    )
}

fn mean(r: &worker::TileResult) -> [f64; 3] {
    let mut m = [0.0; 3];
    for p in &r.radiance {
        for c in 0..3 {
            m[c] += p[c] as f64 / r.radiance.len() as f64;
        }
    }
    m
}

#[test]
fn furnace_converges_to_le_over_one_minus_rho() {
    // closed box, every face albedo ρ and emission Le facing inwards:
    // L = Le + ρ L ⇒ L = Le / (1 − ρ)
    let (rho, le) = (0.5f32, 1.0f32);
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::emitter([rho; 3], [le; 3], 1.0));
    b.inward_box(m, 1.0);
    b.camera([0.0, 0.0, 0.3], LOOK_DOWN_MINUS_Z, 1.2);
    let w = world(&b);
    let job = JobSettings { width: 8, height: 8, max_depth: -1, budget: Budget::Spp(256), ..Default::default() };
    let r = render(&w, &job);
    let expect = (le / (1.0 - rho)) as f64;
    for c in mean(&r) {
        assert!((c - expect).abs() / expect < 0.01, "furnace mean {c}, expected {expect}");
    }
    assert_eq!(r.stats.discarded, 0);
}

#[test]
fn directly_seen_emitter_returns_its_radiance() {
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::emitter([0.5; 3], [1.0, 0.5, 0.25], 4.0));
    // a big quad at z = −1 facing +z (towards the camera)
    b.quad(m, [-10.0, -10.0, -1.0], [10.0, -10.0, -1.0], [10.0, 10.0, -1.0], [-10.0, 10.0, -1.0]);
    b.camera([0.0, 0.0, 0.0], LOOK_DOWN_MINUS_Z, 0.8);
    let w = world(&b);
    let job = JobSettings { width: 4, height: 4, max_depth: 1, budget: Budget::Spp(4), ..Default::default() };
    let r = render(&w, &job);
    for p in &r.radiance {
        assert_eq!(*p, [4.0, 2.0, 1.0]);
    }
    // seen from behind, a front-face emitter is dark
    let mut b2 = GltfBuilder::default();
    let m = b2.material(TestMaterial::emitter([0.5; 3], [1.0; 3], 1.0));
    b2.quad(m, [-10.0, -10.0, -1.0], [-10.0, 10.0, -1.0], [10.0, 10.0, -1.0], [10.0, -10.0, -1.0]);
    b2.camera([0.0, 0.0, 0.0], LOOK_DOWN_MINUS_Z, 0.8);
    let r = render(&world(&b2), &job);
    assert!(r.radiance.iter().all(|p| *p == [0.0; 3]));
}

#[test]
fn image_orientation_red_left_green_right_blue_top() {
    let mut b = GltfBuilder::default();
    let red = b.material(TestMaterial::emitter([0.0; 3], [1.0, 0.0, 0.0], 1.0));
    let green = b.material(TestMaterial::emitter([0.0; 3], [0.0, 1.0, 0.0], 1.0));
    let blue = b.material(TestMaterial::emitter([0.0; 3], [0.0, 0.0, 1.0], 1.0));
    // quads at z = −2 facing +z: red at −X, green at +X, blue at +Y
    let q = |b: &mut GltfBuilder, m, x0: f32, x1: f32, y0: f32, y1: f32| {
        b.quad(m, [x0, y0, -2.0], [x1, y0, -2.0], [x1, y1, -2.0], [x0, y1, -2.0])
    };
    q(&mut b, red, -3.0, -0.5, -0.4, 0.4);
    q(&mut b, green, 0.5, 3.0, -0.4, 0.4);
    q(&mut b, blue, -0.4, 0.4, 0.5, 3.0);
    b.camera([0.0, 0.0, 0.0], LOOK_DOWN_MINUS_Z, 1.5);
    let w = world(&b);
    let job = JobSettings { width: 9, height: 9, max_depth: 1, budget: Budget::Spp(1), ..Default::default() };
    let r = render(&w, &job);
    let px = |x: usize, y: usize| r.radiance[y * 9 + x];
    assert_eq!(px(0, 4), [1.0, 0.0, 0.0], "red on the left");
    assert_eq!(px(8, 4), [0.0, 1.0, 0.0], "green on the right");
    assert_eq!(px(4, 0), [0.0, 0.0, 1.0], "blue at the top");
    assert_eq!(px(4, 8), [0.0, 0.0, 0.0], "nothing at the bottom");
}

#[test]
fn closed_mirror_box_terminates_and_stays_finite() {
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::mirror([1.0; 3]));
    b.inward_box(m, 1.0);
    let e = b.material(TestMaterial::emitter([0.0; 3], [1.0; 3], 1.0));
    b.quad_facing(e, [[-0.1, 0.99, -0.1], [-0.1, 0.99, 0.1], [0.1, 0.99, 0.1], [0.1, 0.99, -0.1]], [0.0; 3]);
    b.camera([0.0, 0.0, 0.0], LOOK_DOWN_MINUS_Z, 1.0);
    let w = world(&b);
    for max_depth in [-1, 50] {
        let job = JobSettings { width: 4, height: 4, max_depth, budget: Budget::Spp(4), ..Default::default() };
        let r = render(&w, &job);
        assert!(r.radiance.iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
        // a perfect mirror box never absorbs: only the hard cap or roulette ends paths
        assert!(r.stats.closest_rays >= 16 * 4);
    }
}

#[test]
fn camera_inside_geometry_and_degenerate_triangles_are_sound() {
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::emitter([0.8; 3], [1.0; 3], 1.0));
    b.inward_box(m, 1.0);
    // degenerate triangles: a repeated vertex and a collinear triple
    b.triangles(m, vec![[[0.0; 3], [0.0; 3], [1.0, 0.0, 0.0]], [[0.0; 3], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]]);
    // the camera sits on a wall, looking along it
    b.camera([0.0, -1.0, 0.0], LOOK_DOWN_MINUS_Z, 1.0);
    let w = world(&b);
    assert_eq!(w.scene.faces.len(), 12, "degenerate triangles are dropped");
    for sampler in [SamplerKind::Uniform, SamplerKind::Tree(worker::refine::Criterion::Entropy)] {
        let budget = if sampler.is_adaptive() { Budget::Threshold(0.0) } else { Budget::Spp(16) };
        let job = JobSettings { width: 6, height: 6, max_depth: 6, sampler, budget, ..Default::default() };
        let pass = sampler.pass(0.0, worker::refine::ImageMeans { luminance: 1.0, g: 1.0 });
        let r =
            render_tile(&w, &job, Rect { x0: 0, y0: 0, width: 6, height: 6 }, pass.as_ref(), &mut TileCache::default());
        assert!(r.radiance.iter().flatten().all(|c| c.is_finite() && *c >= 0.0));
    }
}

fn load_err(json: &str) -> String {
    match load_bytes(json.as_bytes(), None, Path::new("bad.gltf"), &CameraChoice::First) {
        Ok(_) => panic!("malformed scene was accepted"),
        Err(e) => e.to_string(),
    }
}

fn simple() -> GltfBuilder {
    let mut b = GltfBuilder::default();
    let m = b.material(TestMaterial::diffuse([0.5; 3]));
    b.quad(m, [-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [1.0, 1.0, -1.0], [-1.0, 1.0, -1.0]);
    b.camera([0.0, 0.0, 0.0], LOOK_DOWN_MINUS_Z, 1.0);
    b
}

#[test]
fn malformed_scenes_name_the_problem() {
    let ok = simple().to_json();
    assert!(load_bytes(ok.as_bytes(), None, Path::new("ok.gltf"), &CameraChoice::First).is_ok());

    // not JSON at all
    assert!(load_err("{not json").contains("bad.gltf"));
    // a buffer file that does not exist
    let missing =
        ok.replace(&ok[ok.find("\"uri\":\"data:").unwrap()..ok.rfind('"').unwrap() + 1], "\"uri\":\"missing.bin\"");
    let e = match load_bytes(
        missing.as_bytes(),
        Some(Path::new("/nonexistent")),
        Path::new("bad.gltf"),
        &CameraChoice::First,
    ) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("missing buffer accepted"),
    };
    assert!(e.contains("buffer"), "{e}");
    // POSITION of the wrong type
    let wrong_type = ok.replacen("\"type\":\"VEC3\"", "\"type\":\"VEC2\"", 1);
    let e = load_err(&wrong_type);
    assert!(e.contains("POSITION") || e.contains("accessor"), "{e}");
    // NaN position: patch the first float of the buffer to NaN
    let mut b = simple();
    b.meshes[0].1[0][0][0] = f32::NAN;
    let e = load_err(&b.to_json());
    assert!(e.contains("NaN"), "{e}");
    // no camera: a default one frames the scene, with a warning that says how to add one
    let mut b = simple();
    b.camera = None;
    let s = load_bytes(b.to_json().as_bytes(), None, Path::new("x.gltf"), &CameraChoice::First).unwrap();
    assert!(
        s.warnings.iter().any(|w| w.contains("no camera") && w.contains("Export › Include › Cameras")),
        "{:?}",
        s.warnings
    );
    // no geometry
    let mut b = simple();
    b.meshes.clear();
    let e = load_err(&b.to_json());
    assert!(e.contains("no triangles") || e.contains("not valid"), "{e}");
    // a camera that is not there
    let e = match load_bytes(ok.as_bytes(), None, Path::new("x.gltf"), &CameraChoice::Name("nope".into())) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("unknown camera accepted"),
    };
    assert!(e.contains("nope") && e.contains("cam"), "{e}");
}

#[test]
fn out_of_range_index_is_an_error() {
    let mut b = simple();
    b.indices.push((0, vec![0, 1, 7]));
    let e = load_err(&b.to_json());
    assert!(e.contains("index 7"), "{e}");
}

#[test]
fn unmodelled_features_warn_once() {
    let b = simple();
    let json = b
        .to_json()
        .replace(
            "\"extensionsUsed\":[",
            "\"extensionsUsed\":[\"EXT_lights_image_based\",\"KHR_materials_pbrSpecularGlossiness\",",
        )
        .replacen("\"extensions\":{", "\"extensions\":{\"KHR_materials_pbrSpecularGlossiness\":{},", 2);
    let s = load_bytes(json.as_bytes(), None, Path::new("w.gltf"), &CameraChoice::First).unwrap();
    assert!(s.warnings.iter().any(|w| w.contains("EXT_lights_image_based")), "{:?}", s.warnings);
    // one aggregated line for the feature, with the count
    let spec_gloss: Vec<_> = s.warnings.iter().filter(|w| w.contains("specular-glossiness")).collect();
    assert_eq!(spec_gloss.len(), 1, "{:?}", s.warnings);
    assert!(spec_gloss[0].contains("1 material (material 0)"), "{spec_gloss:?}");
    let _ = Arc::new(World::new(s));
}
