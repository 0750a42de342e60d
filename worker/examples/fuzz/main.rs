//! A coverage-guided mutation fuzzer for what the renderer reads from
//! outside: glTF/GLB bytes → scene → a rendered tile (`--target gltf`), and
//! every protobuf message a worker or the coordinator decodes → validated
//! domain value (`--target wire`).
//!
//! It runs on the stable toolchain. Built normally it mutates blindly from
//! its seeds; built with SanitizerCoverage it keeps every input that reaches
//! new edges (what libFuzzer does):
//!
//! ```sh
//! # short, fixed-seed run (CI)
//! cargo run -p worker --example fuzz -- --target gltf --seconds 25 --seed 1
//! # a long campaign with coverage feedback
//! RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=3 \
//!   -Cllvm-args=-sanitizer-coverage-trace-pc-guard" CARGO_TARGET_DIR=target/fuzz \
//!   cargo run --release --target x86_64-unknown-linux-gnu -p worker --example fuzz -- --target wire --seconds 600
//! ```
//!
//! A panic, a run over 10 s (hang) or more than 4 GiB allocated at once is
//! a failure: the input is written to `--crashes` and the run exits 1.

mod coverage;
mod mutate;
mod targets;

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;

#[derive(Parser, Debug)]
#[command(about = "Fuzz the scene loader or the wire decoding")]
struct Args {
    /// gltf or wire.
    #[arg(long)]
    target: String,
    #[arg(long, default_value_t = 60)]
    seconds: u64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where failing inputs are written.
    #[arg(long, default_value = "target/fuzz-crashes")]
    crashes: PathBuf,
    /// Run every file in this directory once (e.g. saved crashes) and stop.
    #[arg(long)]
    replay: Option<PathBuf>,
}

#[global_allocator]
static ALLOC: coverage::BoundedAlloc = coverage::BoundedAlloc;

/// Milliseconds since the start at which the current input began (0: idle).
static RUNNING_SINCE: AtomicU64 = AtomicU64::new(0);
const HANG_AFTER: Duration = Duration::from_secs(10);

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let target = match targets::Target::parse(&args.target) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    std::fs::create_dir_all(&args.crashes).ok();
    // quiet panics: they are counted and their inputs saved
    std::panic::set_hook(Box::new(|info| {
        eprintln!("panic: {info}");
    }));
    let start = Instant::now();
    watchdog(start, args.crashes.clone());
    if let Some(dir) = &args.replay {
        let mut failed = 0;
        let mut files: Vec<_> = std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.path()).collect();
        files.sort();
        for f in files {
            let input = std::fs::read(&f).unwrap_or_default();
            targets::set_last(&input);
            match std::panic::catch_unwind(|| target.run(&input)) {
                Ok(o) => println!("{}: {o}", f.display()),
                Err(_) => {
                    failed += 1;
                    println!("{}: PANIC", f.display());
                }
            }
        }
        return if failed > 0 { std::process::ExitCode::FAILURE } else { std::process::ExitCode::SUCCESS };
    }
    let mut corpus = target.seeds();
    let mut rng = mutate::Rng::new(args.seed);
    let (mut execs, mut failures, mut best_edges) = (0u64, 0u64, coverage::edges());
    let mut outcomes = std::collections::BTreeSet::new();
    let deadline = start + Duration::from_secs(args.seconds);
    let mut next_report = start + Duration::from_secs(10);
    while Instant::now() < deadline {
        let parent = &corpus[rng.below(corpus.len())];
        let other = &corpus[rng.below(corpus.len())];
        let input = mutate::mutate(parent, other, target, &mut rng);
        RUNNING_SINCE.store(start.elapsed().as_millis() as u64 + 1, Ordering::SeqCst);
        targets::set_last(&input);
        let result = std::panic::catch_unwind(|| target.run(&input));
        RUNNING_SINCE.store(0, Ordering::SeqCst);
        execs += 1;
        match result {
            Ok(outcome) => {
                outcomes.insert(outcome);
            }
            Err(_) => {
                failures += 1;
                save(&args.crashes, "panic", &input);
            }
        }
        let edges = coverage::edges();
        if edges > best_edges {
            best_edges = edges;
            corpus.push(input);
        }
        if Instant::now() >= next_report {
            report(start, execs, corpus.len(), best_edges, outcomes.len(), failures);
            next_report += Duration::from_secs(10);
        }
    }
    report(start, execs, corpus.len(), best_edges, outcomes.len(), failures);
    if failures > 0 {
        eprintln!("FAILED: {failures} inputs panicked (saved under {})", args.crashes.display());
        return std::process::ExitCode::FAILURE;
    }
    std::process::ExitCode::SUCCESS
}

fn report(start: Instant, execs: u64, corpus: usize, edges: u64, outcomes: usize, failures: u64) {
    let secs = start.elapsed().as_secs_f64();
    let cov = if coverage::instrumented() {
        format!("{edges} of {} edges", coverage::total_edges())
    } else {
        "no coverage (not instrumented)".to_string()
    };
    println!(
        "{secs:6.0} s  {execs} execs ({:.0}/s)  corpus {corpus}  {cov}  {outcomes} distinct outcomes  {failures} failures",
        execs as f64 / secs.max(1e-9)
    );
}

fn save(dir: &std::path::Path, kind: &str, input: &[u8]) {
    let name = format!("{kind}-{:016x}", worker::rng::hash_words(&input.iter().map(|&b| b as u64).collect::<Vec<_>>()));
    let path = dir.join(name);
    if std::fs::write(&path, input).is_ok() {
        eprintln!("saved {}", path.display());
    }
}

/// Ends the process when one input runs longer than [`HANG_AFTER`].
fn watchdog(start: Instant, crashes: PathBuf) {
    std::thread::spawn(move || loop {
        std::thread::sleep(Duration::from_millis(500));
        let since = RUNNING_SINCE.load(Ordering::SeqCst);
        if since > 0 && start.elapsed().as_millis() as u64 - (since - 1) > HANG_AFTER.as_millis() as u64 {
            eprintln!("FAILED: an input ran for more than {HANG_AFTER:?} (hang)");
            if let Some(input) = targets::last_input() {
                save(&crashes, "hang", &input);
            }
            std::process::exit(1);
        }
    });
}
