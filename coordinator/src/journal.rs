//! The journal of accepted results, beside the output (`OUT.exr.journal`),
//! so that a coordinator that dies can resume the same job without
//! re-rendering what it had accepted.
//!
//! Format: a text line `entropy-tree journal v1`, a JSON line with the job's
//! settings, then records framed as `[u32 length][u32 CRC-32][payload]`, the
//! payload a prost-encoded `JournalRecord` (the wire form of a work item and
//! its output: the protocol's own encoding, validated again on the way
//! back). Callers see domain values only: `append` takes a `WorkItem` and
//! its `WorkOutput`, `open` returns them decoded and validated against the
//! job. Records are written straight to
//! the file (so a killed process loses nothing the OS has), and synced to
//! disk in groups (a machine crash may lose the last unsynced records, which
//! are then rendered again). A truncated or corrupt tail is ignored and cut
//! off on resume.

use std::collections::{BTreeMap, HashMap};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use prost::Message;
use proto as pb;
use worker::net::wire::{lease_from_wire, lease_to_wire, output_from_wire, output_to_wire};
use worker::{JobSettings, WorkItem, WorkOutput};

const MAGIC: &str = "entropy-tree journal v1";
/// Sync to disk at least this often while records arrive.
pub const SYNC_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error(
        "journal {path} belongs to a different job: {setting} is {theirs} there but {ours} here; \
         use --fresh to discard it, or -o to write elsewhere"
    )]
    OtherJob { path: PathBuf, setting: String, theirs: String, ours: String },
    #[error("{path} is not a journal of this program; remove it or use --fresh")]
    NotAJournal { path: PathBuf },
}

/// A record read back on resume: an accepted output and the item it was for.
#[derive(Clone, Debug)]
pub struct Entry {
    pub phase: u32,
    pub item: WorkItem,
    pub output: WorkOutput,
}

/// The framed payload of one record.
fn encode(phase: u32, item: &WorkItem, output: &WorkOutput) -> Vec<u8> {
    let result = pb::SubmitRequest { tile: item.tile, result: Some(output_to_wire(output)), ..Default::default() };
    pb::JournalRecord { phase, work: Some(lease_to_wire(0, item, 0)), result: Some(result) }.encode_to_vec()
}

/// A record's payload as domain values, validated as a worker's result is.
fn decode(payload: &[u8], job: &JobSettings, pilot_pixels: &[(u32, u32)]) -> Option<Result<Entry, String>> {
    let rec = pb::JournalRecord::decode(payload).ok()?;
    let (Some(work), Some(result)) = (rec.work, rec.result) else { return None };
    Some((|| {
        let item = lease_from_wire(&work, job).map_err(|e| e.0)?;
        let output = output_from_wire(result.result.as_ref(), &item, job, pilot_pixels).map_err(|e| e.0)?;
        Ok(Entry { phase: rec.phase, item, output })
    })())
}

pub struct Journal {
    path: PathBuf,
    file: File,
    last_sync: Instant,
    unsynced: usize,
    pub appended: u64,
}

/// `OUT.exr` → `OUT.exr.journal`.
pub fn journal_path(output: &Path) -> PathBuf {
    let mut s = output.as_os_str().to_owned();
    s.push(".journal");
    PathBuf::from(s)
}

impl Journal {
    /// Opens the journal for `header`'s job: resumes a matching one (its
    /// valid records are returned), refuses another job's, or starts afresh.
    pub fn open(
        path: &Path,
        header: &BTreeMap<String, String>,
        fresh: bool,
        job: &JobSettings,
    ) -> Result<(Self, Vec<Entry>), JournalError> {
        let io = |e: std::io::Error| JournalError::Io { path: path.to_path_buf(), message: e.to_string() };
        if fresh || !path.exists() {
            let mut file = File::create(path).map_err(io)?;
            let json = serde_json::to_string(header)
                .map_err(|e| JournalError::Io { path: path.to_path_buf(), message: e.to_string() })?;
            writeln!(file, "{MAGIC}\n{json}").map_err(io)?;
            file.sync_all().map_err(io)?;
            return Ok((
                Self { path: path.to_path_buf(), file, last_sync: Instant::now(), unsynced: 0, appended: 0 },
                Vec::new(),
            ));
        }
        let mut reader = BufReader::new(File::open(path).map_err(io)?);
        let mut magic = String::new();
        let mut json = String::new();
        reader.read_line(&mut magic).map_err(io)?;
        reader.read_line(&mut json).map_err(io)?;
        if magic.trim_end() != MAGIC {
            return Err(JournalError::NotAJournal { path: path.to_path_buf() });
        }
        let theirs: BTreeMap<String, String> = serde_json::from_str(json.trim_end())
            .map_err(|_| JournalError::NotAJournal { path: path.to_path_buf() })?;
        for (k, ours) in header {
            let t = theirs.get(k).cloned().unwrap_or_else(|| "(absent)".into());
            if &t != ours {
                return Err(JournalError::OtherJob {
                    path: path.to_path_buf(),
                    setting: k.clone(),
                    theirs: t,
                    ours: ours.clone(),
                });
            }
        }
        let mut good_end = (magic.len() + json.len()) as u64;
        let mut entries = Vec::new();
        let pilot_pixels = worker::sampler::pilot::pilot_pixels(job.width, job.height);
        loop {
            let mut head = [0u8; 8];
            if reader.read_exact(&mut head).is_err() {
                break;
            }
            let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
            let crc = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
            if len > pb::MAX_MESSAGE_BYTES {
                break;
            }
            let mut payload = vec![0u8; len];
            if reader.read_exact(&mut payload).is_err() || crc32fast::hash(&payload) != crc {
                break;
            }
            match decode(&payload, job, &pilot_pixels) {
                None => break,
                Some(Ok(e)) => entries.push(e),
                // intact but not for this job's items (the header matched,
                // so this is a bug): the tile is rendered again
                Some(Err(e)) => tracing::warn!(path = %path.display(), "a journal record is not usable: {e}"),
            }
            good_end += 8 + len as u64;
        }
        let mut file = OpenOptions::new().write(true).open(path).map_err(io)?;
        // cut off a torn tail so new records follow the last good one
        file.set_len(good_end).map_err(io)?;
        file.seek(SeekFrom::End(0)).map_err(io)?;
        Ok((Self { path: path.to_path_buf(), file, last_sync: Instant::now(), unsynced: 0, appended: 0 }, entries))
    }

    pub fn append(&mut self, phase: u32, item: &WorkItem, output: &WorkOutput) -> Result<(), JournalError> {
        let payload = encode(phase, item, output);
        let mut buf = Vec::with_capacity(payload.len() + 8);
        buf.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        buf.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        buf.extend_from_slice(&payload);
        self.file.write_all(&buf).map_err(|e| JournalError::Io { path: self.path.clone(), message: e.to_string() })?;
        self.appended += 1;
        self.unsynced += 1;
        if self.last_sync.elapsed() >= SYNC_EVERY {
            self.sync()?;
        }
        Ok(())
    }

    /// Group commit: everything appended so far reaches the disk.
    pub fn sync(&mut self) -> Result<(), JournalError> {
        if self.unsynced > 0 {
            self.file.sync_data().map_err(|e| JournalError::Io { path: self.path.clone(), message: e.to_string() })?;
            self.unsynced = 0;
        }
        self.last_sync = Instant::now();
        Ok(())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

enum Msg {
    Record(u32, Box<WorkItem>, Box<WorkOutput>),
    Sync(std::sync::mpsc::Sender<Result<(), String>>),
}

/// The journal on its own thread: the gRPC handlers hand records over a
/// channel and never wait for the disk; the thread writes them as they come
/// and syncs at least every [`SYNC_EVERY`] (a group commit), and whenever
/// [`JournalWriter::sync`] asks (at the end of each phase).
pub struct JournalWriter {
    tx: std::sync::mpsc::Sender<Msg>,
    path: PathBuf,
    appended: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl JournalWriter {
    pub fn spawn(mut journal: Journal) -> Self {
        let (tx, rx) = std::sync::mpsc::channel::<Msg>();
        let path = journal.path.clone();
        let appended = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let count = appended.clone();
        let spawned = std::thread::Builder::new().name("journal".into()).spawn(move || loop {
            match rx.recv_timeout(SYNC_EVERY) {
                // encoded here, off the gRPC handlers
                Ok(Msg::Record(phase, item, output)) => match journal.append(phase, &item, &output) {
                    Ok(()) => {
                        count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    }
                    Err(e) => tracing::error!("{e}; the tile stays accepted but would be rendered again on resume"),
                },
                Ok(Msg::Sync(reply)) => {
                    let _ = reply.send(journal.sync().map_err(|e| e.to_string()));
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(e) = journal.sync() {
                        tracing::error!("{e}");
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    let _ = journal.sync();
                    return;
                }
            }
        });
        if let Err(e) = spawned {
            tracing::error!("the journal thread could not start ({e}); accepted tiles are not journaled");
        }
        Self { tx, path, appended }
    }

    /// Queues a record; never blocks.
    pub fn append(&self, phase: u32, item: WorkItem, output: WorkOutput) {
        if self.tx.send(Msg::Record(phase, Box::new(item), Box::new(output))).is_err() {
            tracing::error!(
                "the journal thread is gone; the tile stays accepted but would be rendered again on resume"
            );
        }
    }

    /// Waits until every record queued so far is on disk.
    pub fn sync(&self) -> Result<(), JournalError> {
        let io = |message: String| JournalError::Io { path: self.path.clone(), message };
        let (reply, done) = std::sync::mpsc::channel();
        self.tx.send(Msg::Sync(reply)).map_err(|_| io("the journal thread is gone".into()))?;
        done.recv().map_err(|_| io("the journal thread is gone".into()))?.map_err(io)
    }

    /// Records written so far.
    pub fn appended(&self) -> u64 {
        self.appended.load(std::sync::atomic::Ordering::Relaxed)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Journal entries indexed by (phase, tile), for the executor's lookups.
pub fn index(entries: Vec<Entry>) -> HashMap<(u32, u32), Entry> {
    entries.into_iter().map(|e| ((e.phase, e.item.tile), e)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(sampler: &str) -> BTreeMap<String, String> {
        [("sampler".to_string(), sampler.to_string()), ("seed".into(), "0".into())].into_iter().collect()
    }

    fn job() -> JobSettings {
        JobSettings { width: 8, height: 1, budget: worker::Budget::Spp(1), ..Default::default() }
    }

    fn rec(tile: u32) -> (WorkItem, WorkOutput) {
        let rect = worker::Rect { x0: tile, y0: 0, width: 1, height: 1 };
        let output = WorkOutput::Tile(worker::TileResult {
            rect,
            radiance: vec![[tile as f32; 3]],
            samples: vec![1],
            traced: 1,
            stats: worker::PathStats::default(),
        });
        (WorkItem { tile, rect, work: worker::Work::Uniform }, output)
    }

    #[test]
    fn resume_refuse_and_torn_tail() {
        let dir = std::env::temp_dir().join(format!("journal-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.exr.journal");
        let (mut j, e) = Journal::open(&path, &header("entropy"), true, &job()).unwrap();
        assert!(e.is_empty());
        for t in 0..3 {
            let (w, r) = rec(t);
            j.append(1, &w, &r).unwrap();
        }
        j.sync().unwrap();
        drop(j);
        // a torn last record: append half a frame
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&[200, 0, 0, 0, 1, 2]).unwrap();
        drop(f);
        let (mut j, e) = Journal::open(&path, &header("entropy"), false, &job()).unwrap();
        assert_eq!(e.len(), 3);
        assert_eq!((e[2].item.clone(), e[2].output.clone()), rec(2), "domain values in, the same out");
        let (w, r) = rec(3);
        j.append(2, &w, &r).unwrap();
        drop(j);
        let (_, e) = Journal::open(&path, &header("entropy"), false, &job()).unwrap();
        assert_eq!(e.len(), 4, "the record after the cut tail is readable");
        // another job's journal is refused, naming the setting
        let err = Journal::open(&path, &header("classic"), false, &job()).err().unwrap().to_string();
        assert!(err.contains("sampler is entropy there but classic here") && err.contains("--fresh"), "{err}");
        // --fresh discards it
        let (_, e) = Journal::open(&path, &header("classic"), true, &job()).unwrap();
        assert!(e.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_writer_thread_persists_what_it_is_handed() {
        let dir = std::env::temp_dir().join(format!("journal-writer-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.exr.journal");
        let (j, _) = Journal::open(&path, &header("uniform"), true, &job()).unwrap();
        let w = JournalWriter::spawn(j);
        for t in 0..5 {
            let (item, output) = rec(t);
            w.append(1, item, output);
        }
        w.sync().unwrap();
        assert_eq!(w.appended(), 5);
        let (_, e) = Journal::open(&path, &header("uniform"), false, &job()).unwrap();
        assert_eq!(e.iter().map(|e| e.item.tile).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_record_that_does_not_fit_the_job_is_skipped_not_trusted() {
        let dir = std::env::temp_dir().join(format!("journal-skip-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.exr.journal");
        let (mut j, _) = Journal::open(&path, &header("uniform"), true, &job()).unwrap();
        for t in [1, 9, 2] {
            let (w, r) = rec(t);
            j.append(1, &w, &r).unwrap();
        }
        drop(j);
        // tile 9 lies outside the 8-pixel image: validated away, the rest kept
        let (_, e) = Journal::open(&path, &header("uniform"), false, &job()).unwrap();
        assert_eq!(e.iter().map(|e| e.item.tile).collect::<Vec<_>>(), vec![1, 2]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
