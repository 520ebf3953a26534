//! The event log: append-only JSON lines, one file per process run, so that concurrent
//! writers never share a file and need no lock. Status, history and provenance are derived
//! from it. A torn record (a crash mid-write) is skipped with a warning, never fatal.

use serde::{Deserialize, Serialize};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

use super::store::{io_err, Store, StoreError};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EventKind {
    Planned,
    Started,
    Progress,
    Checkpoint,
    Finished,
    Failed,
    CacheHit,
}

pub use super::key::KeyParts;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Seconds since the Unix epoch.
    pub t: f64,
    pub run: String,
    pub seq: u64,
    pub event: EventKind,
    /// The pipeline (its `[pipeline] name`) whose run wrote the record: stage names are
    /// scoped by it, since several pipelines may share a store (absent in old records).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline: Option<String>,
    /// The pipeline file that run read ([`pipeline_identity`]): two files of one name keep
    /// apart histories (absent in old records, which go by the name alone).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pipeline_file: Option<String>,
    /// The stage instance's name in its pipeline.
    pub stage: String,
    pub key: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<KeyParts>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub content: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Progress, or where a resumed run starts: (done, total) in the stage's own units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub progress: Option<(u64, u64)>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed: Option<bool>,
    /// Work done, in particle-steps for DEM stages.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub work: Option<f64>,
}

impl Event {
    pub fn new(event: EventKind, stage: &str, key: &str) -> Event {
        Event {
            t: 0.0,
            run: String::new(),
            seq: 0,
            event,
            pipeline: None,
            pipeline_file: None,
            stage: stage.to_string(),
            key: key.to_string(),
            parts: None,
            seconds: None,
            content: None,
            error: None,
            progress: None,
            resumed: None,
            work: None,
        }
    }
}

/// This process's event file.
pub struct EventLog {
    path: PathBuf,
    run: String,
    pipeline: std::sync::RwLock<Option<(String, String)>>,
    state: Mutex<(fs::File, u64)>,
}

/// How records name a pipeline file: its canonical path (the file as given when it cannot
/// be resolved, e.g. an embedded pipeline's name).
pub fn pipeline_identity(file: &Path) -> String {
    fs::canonicalize(file)
        .unwrap_or_else(|_| file.to_path_buf())
        .to_string_lossy()
        .into_owned()
}

impl EventLog {
    pub fn create(store: &Store) -> Result<EventLog, StoreError> {
        let now = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default();
        let run = format!(
            "{:013}-{}-{}",
            now.as_millis(),
            std::process::id(),
            &blake3::hash(&now.as_nanos().to_le_bytes()).to_hex()[..6]
        );
        let path = store.root.join("events").join(format!("{run}.jsonl"));
        let f = fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io_err(&path))?;
        Ok(EventLog {
            path,
            run,
            pipeline: std::sync::RwLock::new(None),
            state: Mutex::new((f, 0)),
        })
    }

    /// Names the pipeline this process runs; its records carry the name and the file from
    /// then on, until another is named (a bench runs one scene after another on one log).
    pub fn set_pipeline(&self, name: &str, file: &Path) {
        *self.pipeline.write().unwrap_or_else(|p| p.into_inner()) =
            Some((name.to_string(), pipeline_identity(file)));
    }

    pub fn run_id(&self) -> &str {
        &self.run
    }

    /// Appends one record (one write of one line; fsynced for the records that matter).
    pub fn append(&self, mut e: Event) -> Result<(), StoreError> {
        let mut g = self.state.lock().unwrap_or_else(|p| p.into_inner());
        e.run = self.run.clone();
        e.seq = g.1;
        if e.pipeline.is_none() {
            let named = self.pipeline.read().unwrap_or_else(|p| p.into_inner());
            if let Some((name, file)) = named.as_ref() {
                e.pipeline = Some(name.clone());
                e.pipeline_file = Some(file.clone());
            }
        }
        e.t = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default()
            .as_secs_f64();
        g.1 += 1;
        let mut line = serde_json::to_string(&e).expect("event serialises");
        line.push('\n');
        g.0.write_all(line.as_bytes()).map_err(io_err(&self.path))?;
        if matches!(
            e.event,
            EventKind::Finished | EventKind::Failed | EventKind::Started
        ) {
            g.0.sync_data().map_err(io_err(&self.path))?;
        }
        Ok(())
    }
}

/// Every readable event of the store in (file, line) order; torn or garbled lines are
/// reported through `warn` and skipped.
pub fn read_all(store: &Store, warn: &mut dyn FnMut(String)) -> Vec<Event> {
    let dir = store.root.join("events");
    let mut files: Vec<PathBuf> = match fs::read_dir(&dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
            .collect(),
        Err(_) => return Vec::new(),
    };
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let text = match fs::read(&f) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                warn(format!("event file {}: {e}", f.display()));
                continue;
            }
        };
        for (no, line) in text.split_inclusive('\n').enumerate() {
            let complete = line.ends_with('\n');
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            match serde_json::from_str::<Event>(line) {
                Ok(e) if complete && e.t.is_finite() => out.push(e),
                _ => warn(format!(
                    "event file {} line {}: {} record skipped",
                    f.display(),
                    no + 1,
                    if complete {
                        "unreadable"
                    } else {
                        "torn (unterminated)"
                    }
                )),
            }
        }
    }
    out.sort_by(|a, b| {
        a.t.total_cmp(&b.t)
            .then(a.run.cmp(&b.run))
            .then(a.seq.cmp(&b.seq))
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bench runs one scene after another on one log: each scene's records carry its own
    /// pipeline, not the first one's.
    #[test]
    fn records_carry_the_pipeline_named_last() {
        let dir = std::env::temp_dir().join(format!("memjam-events-{}", std::process::id()));
        let store = Store::open(&dir).unwrap();
        let log = EventLog::create(&store).unwrap();
        log.set_pipeline("a", Path::new("scene (a)"));
        log.append(Event::new(EventKind::Planned, "s", "k1"))
            .unwrap();
        log.set_pipeline("b", Path::new("scene (b)"));
        log.append(Event::new(EventKind::Planned, "s", "k2"))
            .unwrap();
        let got: Vec<(String, String)> = read_all(&store, &mut |_| {})
            .into_iter()
            .map(|e| (e.key, e.pipeline.unwrap_or_default()))
            .collect();
        assert_eq!(got, [("k1".into(), "a".into()), ("k2".into(), "b".into())]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
