//! Starting and stopping real `coordinator` and `worker` processes on
//! loopback, with time bounds and cleanup (processes are killed on drop).

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The workspace's binaries, built (or found up to date) by Cargo for this
/// test run with escargot, never whatever an earlier build left in target/.
pub fn bins() -> &'static (PathBuf, PathBuf) {
    static BINS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    BINS.get_or_init(|| {
        let build = |pkg: &str, bin: &str| {
            escargot::CargoBuild::new()
                .package(pkg)
                .bin(bin)
                .manifest_path(Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml"))
                .run()
                .unwrap_or_else(|e| panic!("building {bin}: {e}"))
                .path()
                .to_path_buf()
        };
        (build("coordinator", "coordinator"), build("worker", "worker"))
    })
}

pub fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name)
}

pub fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("et-it-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A child process that is killed when dropped; its stderr is collected.
pub struct Proc {
    pub child: Child,
    pub log: Arc<Mutex<String>>,
    pub name: String,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Proc {
    pub fn spawn(name: &str, mut cmd: Command) -> Proc {
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).stdin(Stdio::null());
        let mut child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let log = Arc::new(Mutex::new(String::new()));
        for stream in [
            child.stderr.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
        ]
        .into_iter()
        .flatten()
        {
            let log = log.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    if let Ok(mut l) = log.lock() {
                        l.push_str(&line);
                        l.push('\n');
                    }
                }
            });
        }
        Proc { child, log, name: name.to_string() }
    }

    pub fn log(&self) -> String {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// Waits for exit, failing the test (with the log) after `limit`.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                // let the reader threads drain
                std::thread::sleep(Duration::from_millis(50));
                return s;
            }
            if t0.elapsed() > limit {
                let _ = self.child.kill();
                panic!("{} did not finish within {limit:?}; its output:\n{}", self.name, self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits until the log contains `needle`; returns the line holding it.
    pub fn wait_for(&mut self, needle: &str, limit: Duration) -> String {
        let t0 = Instant::now();
        loop {
            if let Some(line) = self.log().lines().find(|l| l.contains(needle)) {
                return line.to_string();
            }
            if let Some(s) = self.child.try_wait().expect("try_wait") {
                std::thread::sleep(Duration::from_millis(50));
                panic!("{} exited ({s}) before printing {needle:?}:\n{}", self.name, self.log());
            }
            if t0.elapsed() > limit {
                panic!("{} did not print {needle:?} within {limit:?}:\n{}", self.name, self.log());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// `coordinator render SCENE -o OUT args…`.
pub fn coordinator(scene: &Path, out: &Path, args: &[&str]) -> Proc {
    let mut c = Command::new(&bins().0);
    c.arg("render").arg(scene).arg("-o").arg(out).args(args).arg("-q");
    c.env("RUST_LOG", "warn");
    Proc::spawn("coordinator", c)
}

/// Starts a coordinator and returns it with its `http://127.0.0.1:PORT`.
pub fn served_coordinator(scene: &Path, out: &Path, args: &[&str]) -> (Proc, String) {
    let mut p = coordinator(scene, out, args);
    let line = p.wait_for("listening on ", Duration::from_secs(60));
    let url = line.split("listening on ").nth(1).expect("address").trim().to_string();
    (p, url)
}

pub fn worker(url: &str, args: &[&str]) -> Proc {
    let mut c = Command::new(&bins().1);
    c.arg("--coordinator").arg(url).args(args).args(["--give-up-after", "20"]);
    c.env("RUST_LOG", "warn").env_remove("ENTROPY_TREE_TOKEN");
    Proc::spawn("worker", c)
}

/// Pixels (as bits) and sample counts of an EXR.
pub fn image(path: &Path) -> (Vec<u32>, Vec<u32>) {
    let (img, _) = coordinator::output::read_exr(path).unwrap_or_else(|e| panic!("{e}"));
    (img.rgb.iter().flatten().map(|v| v.to_bits()).collect(), img.samples)
}

pub const LIMIT: Duration = Duration::from_secs(120);

/// A port on 127.0.0.1 that was free a moment ago (for a process that must
/// listen on a known port, e.g. to be restarted on it).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The image of an embedded render (in-process workers) with `args`.
pub fn embedded_image(dir: &Path, tag: &str, scene: &Path, args: &[&str]) -> (Vec<u32>, Vec<u32>) {
    let out = dir.join(format!("{tag}-embedded.exr"));
    let mut p = coordinator(scene, &out, args);
    assert!(p.wait(LIMIT).success(), "embedded render failed:\n{}", p.log());
    image(&out)
}
