//! The fuzz targets, their seeds, and what one run of an input checks.

use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

use prost::Message;
use proto as pb;
use worker::net::wire::{job_from_wire, job_to_wire, lease_from_wire, lease_to_wire, output_from_wire, output_to_wire};
use worker::scene::{load_bytes, CameraChoice};
use worker::{render_tile, Budget, JobSettings, Rect, Renderer, SamplerKind, TileCache, Work, WorkItem, World};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    Gltf,
    Wire,
    /// The binary chunk of a compressed GLB (Draco, meshopt) under its
    /// fixed JSON: the mutations land in the compressed streams, which
    /// whole-file mutation mostly never reaches past a broken JSON chunk.
    Compressed,
}

static LAST: Mutex<Vec<u8>> = Mutex::new(Vec::new());

pub fn set_last(input: &[u8]) {
    if let Ok(mut l) = LAST.lock() {
        l.clear();
        l.extend_from_slice(input);
    }
}

pub fn last_input() -> Option<Vec<u8>> {
    LAST.try_lock().ok().map(|l| l.clone())
}

impl Target {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "gltf" => Ok(Target::Gltf),
            "wire" => Ok(Target::Wire),
            "compressed" => Ok(Target::Compressed),
            _ => Err(format!("unknown target {s:?}: expected gltf, wire or compressed")),
        }
    }

    pub fn seeds(self) -> Vec<Vec<u8>> {
        match self {
            Target::Gltf => gltf_seeds(),
            Target::Wire => wire_seeds(),
            Target::Compressed => compressed_files().iter().map(|(_, bin)| bin.clone()).collect(),
        }
    }

    /// Runs one input; returns a short name of what happened (distinct
    /// outcomes are counted). Panics are the failures being looked for.
    pub fn run(self, input: &[u8]) -> String {
        match self {
            Target::Gltf => run_gltf(input),
            Target::Wire => run_wire(input),
            Target::Compressed => {
                // each seed file's JSON in turn, the input as its binary chunk
                let files = compressed_files();
                let (json, _) = &files[input.len() % files.len()];
                run_gltf(&glb_with_bin(json, input))
            }
        }
    }
}

/// The compressed test files as (JSON chunk, BIN chunk).
fn compressed_files() -> &'static [(serde_json::Value, Vec<u8>)] {
    static FILES: OnceLock<Vec<(serde_json::Value, Vec<u8>)>> = OnceLock::new();
    FILES.get_or_init(|| {
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        ["cornell-box-draco.glb", "textured-draco.glb", "textured-meshopt.glb"]
            .iter()
            .map(|name| {
                let glb = std::fs::read(data.join(name)).expect("worker/tests/data has the compressed files");
                let g = gltf::Glb::from_slice(&glb).unwrap();
                (serde_json::from_slice(&g.json).unwrap(), g.bin.unwrap_or_default().into_owned())
            })
            .collect()
    })
}

/// A GLB of `json` (its buffer's length set to the chunk's) and `bin`.
fn glb_with_bin(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut json = json.clone();
    json["buffers"][0]["byteLength"] = bin.len().into();
    let header = gltf::binary::Header { magic: *b"glTF", version: 2, length: 0 };
    let g = gltf::Glb { header, json: serde_json::to_vec(&json).unwrap().into(), bin: Some(bin.into()) };
    g.to_vec().unwrap()
}

fn outcome<E: std::fmt::Display>(r: Result<(), E>) -> String {
    match r {
        Ok(()) => "ok".into(),
        // the message's first words name the kind of problem
        Err(e) => e.to_string().split_whitespace().take(4).collect::<Vec<_>>().join(" "),
    }
}

fn gltf_seeds() -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut seeds = Vec::new();
    for name in
        ["cornell-box.gltf", "cornell-mirror.gltf", "features.gltf", "glass.gltf", "materials.gltf", "textured.gltf"]
    {
        if let Ok(b) = std::fs::read(dir.join(name)) {
            seeds.push(glb(&b));
            seeds.push(b);
        }
    }
    // compressed meshes (Draco, meshopt), already GLB
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    for name in ["cornell-box-draco.glb", "textured-draco.glb", "textured-meshopt.glb"] {
        if let Ok(b) = std::fs::read(data.join(name)) {
            seeds.push(b);
        }
    }
    seeds
}

/// The JSON as a GLB container (its buffers stay data URIs).
fn glb(json: &[u8]) -> Vec<u8> {
    let mut chunk = json.to_vec();
    while !chunk.len().is_multiple_of(4) {
        chunk.push(b' ');
    }
    let mut out = Vec::with_capacity(chunk.len() + 20);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(12 + 8 + chunk.len() as u32).to_le_bytes());
    out.extend_from_slice(&(chunk.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&chunk);
    out
}

fn run_gltf(input: &[u8]) -> String {
    let scene = match load_bytes(input, None, Path::new("fuzz.gltf"), &CameraChoice::First) {
        Ok(s) => s,
        Err(e) => return outcome::<_>(Err(e)),
    };
    render_tiny(World::new(scene));
    // the same file with every mesh used twice or more kept instanced: the
    // two-level BVH and the instance-space shading meet the mutations too
    let opts = worker::scene::LoadOptions { instances: worker::scene::Instancing::Keep, ..Default::default() };
    // (it may refuse what flattening took: an instance's box, not its
    // vertices, is held to the coordinate limit)
    if let Ok(kept) = worker::scene::load_with(input, None, Path::new("fuzz.gltf"), &opts) {
        render_tiny(World::new(kept));
    }
    "rendered".into()
}

fn render_tiny(world: World) {
    let job = JobSettings { width: 4, height: 4, max_depth: 4, budget: Budget::Spp(1), ..Default::default() };
    let r = render_tile(&world, &job, Rect { x0: 0, y0: 0, width: 4, height: 4 }, None, &mut TileCache::default());
    assert!(
        r.radiance.iter().flatten().all(|c| c.is_finite() && *c >= 0.0),
        "a loaded scene rendered a non-finite or negative pixel"
    );
}

/// The jobs results are validated against, one per kind of result.
fn jobs() -> &'static [JobSettings] {
    static JOBS: OnceLock<Vec<JobSettings>> = OnceLock::new();
    JOBS.get_or_init(|| {
        let base = JobSettings { width: 16, height: 16, max_depth: 3, ..Default::default() };
        vec![
            JobSettings { sampler: SamplerKind::Uniform, budget: Budget::Spp(2), ..base.clone() },
            JobSettings { sampler: SamplerKind::Adaptive, budget: Budget::Spp(16), ..base.clone() },
            JobSettings {
                sampler: SamplerKind::parse("entropy").unwrap(),
                budget: Budget::Threshold(0.0),
                ..base.clone()
            },
            JobSettings { sampler: SamplerKind::Variance, budget: Budget::Threshold(0.0), ..base },
        ]
    })
}

fn items() -> [WorkItem; 2] {
    let rect = Rect { x0: 0, y0: 0, width: 8, height: 8 };
    [WorkItem { tile: 0, rect, work: Work::Uniform }, WorkItem { tile: 0, rect, work: Work::Pilot }]
}

fn wire_seeds() -> Vec<Vec<u8>> {
    let world = {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/cornell-box.gltf");
        Arc::new(World::new(worker::scene::load(&dir, &CameraChoice::First).expect("the shipped box loads")))
    };
    let mut seeds = Vec::new();
    let tag = |kind: u8, msg: &dyn Fn(&mut Vec<u8>)| {
        let mut v = vec![kind];
        msg(&mut v);
        v
    };
    for job in jobs() {
        let spec = job_to_wire(job, "sha256:00/0", None);
        seeds.push(tag(0, &|v| spec.encode(v).unwrap()));
        let renderer = Renderer::new(world.clone(), job.clone());
        for item in items() {
            // uniform has no pilot; the others' first item is their pilot
            if (item.work == Work::Pilot) == (job.sampler == SamplerKind::Uniform) {
                continue;
            }
            let lease = lease_to_wire(7, &item, 1000);
            seeds.push(tag(1, &|v| lease.encode(v).unwrap()));
            let out = renderer.run(&item);
            let submit = pb::SubmitRequest {
                worker_id: 1,
                attempt: 7,
                tile: 0,
                result: Some(output_to_wire(&out)),
                job_id: String::new(),
            };
            seeds.push(tag(2, &|v| submit.encode(v).unwrap()));
        }
    }
    seeds
}

fn run_wire(input: &[u8]) -> String {
    let Some((&kind, body)) = input.split_first() else { return "empty".into() };
    let pilot_pixels = worker::sampler::pilot::pilot_pixels(16, 16);
    match kind % 3 {
        0 => match pb::JobSpec::decode(body) {
            Ok(spec) => outcome(job_from_wire(&spec).map(|_| ())),
            Err(_) => "undecodable".into(),
        },
        1 => match pb::Lease::decode(body) {
            Ok(lease) => {
                jobs().iter().map(|j| outcome(lease_from_wire(&lease, j).map(|_| ()))).collect::<Vec<_>>().join("|")
            }
            Err(_) => "undecodable".into(),
        },
        _ => match pb::SubmitRequest::decode(body) {
            Ok(r) => {
                let mut names = Vec::new();
                for job in jobs() {
                    for item in items() {
                        let got = output_from_wire(r.result.as_ref(), &item, job, &pilot_pixels);
                        if let Ok(out) = &got {
                            // what validation lets through must re-encode to the same values
                            let again = output_from_wire(Some(&output_to_wire(out)), &item, job, &pilot_pixels);
                            assert_eq!(again.as_ref().ok(), Some(out), "a validated result does not round-trip");
                        }
                        names.push(outcome(got.map(|_| ())));
                    }
                }
                names.join("|")
            }
            Err(_) => "undecodable".into(),
        },
    }
}
