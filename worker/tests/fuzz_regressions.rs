//! Inputs the fuzzer (worker/examples/fuzz) once crashed on: each must now
//! load with a clear error or render, never panic.

use std::path::Path;

use worker::scene::{load_bytes, CameraChoice};
use worker::{render_tile, Budget, JobSettings, Rect, TileCache, World};

#[test]
fn scene_inputs_that_once_panicked_are_refused_or_render() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions/gltf");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("regression inputs") {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        n += 1;
        match load_bytes(&bytes, None, Path::new("fuzz.gltf"), &CameraChoice::First) {
            Err(e) => assert!(!e.to_string().is_empty(), "{}", path.display()),
            Ok(scene) => {
                let world = World::new(scene);
                let job =
                    JobSettings { width: 4, height: 4, max_depth: 4, budget: Budget::Spp(1), ..Default::default() };
                let r = render_tile(
                    &world,
                    &job,
                    Rect { x0: 0, y0: 0, width: 4, height: 4 },
                    None,
                    &mut TileCache::default(),
                );
                assert!(r.radiance.iter().flatten().all(|c| c.is_finite()), "{}", path.display());
            }
        }
    }
    assert!(n > 0);
}
