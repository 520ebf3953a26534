//! The runner's side of a stage's [`Ctx`]: verified reads from the store, durable writes into
//! the staging folder, checkpoints, and progress as a terminal bar, log lines and events.
//! In no stage's code closure: how a run stores and reports never changes what it computes.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use super::events::{Event, EventKind, EventLog};
use super::progress::Lines;
use super::stage::{Host, Input, Output, StageError};
use super::store::{plain_file_name, write_synced, FileEntry, Manifest, Store, StoreError};

pub struct StoreHost<'a> {
    pub store: &'a Store,
    pub log: &'a EventLog,
    pub stage: String,
    pub key: String,
    pub staged: PathBuf,
    pub inputs: &'a BTreeMap<String, Manifest>,
    /// A terminal progress bar, when stderr is a terminal.
    pub bar: Option<indicatif::ProgressBar>,
    /// Progress as lines, when it is not.
    pub lines: Option<Lines>,
    pub last_progress_event: Option<Instant>,
}

/// What a stage sees of its inputs' manifests.
pub fn inputs_of(inputs: &BTreeMap<String, Manifest>) -> BTreeMap<String, Input> {
    inputs
        .iter()
        .map(|(n, m)| {
            (
                n.clone(),
                Input {
                    key: m.key.clone(),
                    kind: m.kind.clone(),
                    files: m.files.iter().map(|f| f.name.clone()).collect(),
                },
            )
        })
        .collect()
}

/// A stage's outputs as manifest entries.
pub fn file_entries(outputs: Vec<Output>) -> Vec<FileEntry> {
    outputs
        .into_iter()
        .map(|o| FileEntry {
            name: o.name,
            size: o.size,
            blake3: o.blake3,
            schema: o.schema,
            data: o.data,
        })
        .collect()
}

fn store_error(e: impl std::fmt::Display) -> StageError {
    StageError::Store(e.to_string())
}

impl Host for StoreHost<'_> {
    fn read(&self, input: &str, file: &str) -> Result<Vec<u8>, StageError> {
        let m = self
            .inputs
            .get(input)
            .ok_or_else(|| StageError::Input(format!("no input named '{input}'")))?;
        self.store.read_verified(m, file).map_err(|e| match e {
            StoreError::Corrupt { why, .. } => StageError::CorruptInput {
                input: input.to_string(),
                why,
            },
            StoreError::NoObject(_) => StageError::CorruptInput {
                input: input.to_string(),
                why: "its object is no longer in the store".into(),
            },
            other => store_error(other),
        })
    }

    fn write(&mut self, file: &str, bytes: &[u8]) -> Result<(), StageError> {
        if !plain_file_name(file) {
            return Err(StageError::Failed(format!(
                "output name '{file}' is not a plain file name (letters, digits, . _ - @; tables go through write_table)"
            )));
        }
        write_synced(&self.staged.join(file), bytes).map_err(store_error)
    }

    fn save_checkpoint(&mut self, bytes: &[u8], progress: (u64, u64)) -> Result<(), StageError> {
        self.store
            .save_checkpoint(&self.key, bytes)
            .map_err(store_error)?;
        let mut e = Event::new(EventKind::Checkpoint, &self.stage, &self.key);
        e.progress = Some(progress);
        self.log.append(e).map_err(store_error)
    }

    fn drop_checkpoint(&mut self, why: &str) {
        eprintln!(
            "{}: its checkpoint is unreadable ({why}); it was dropped and the stage starts over",
            self.stage
        );
        self.store.drop_checkpoint(&self.key);
    }

    fn checkpoint_path(&self) -> PathBuf {
        self.store.root.join("checkpoints").join(&self.key)
    }

    /// The terminal bar follows every call; the event log gets a record at most every 30 s,
    /// and so does stderr outside a terminal.
    fn progress(&mut self, done: u64, total: u64) {
        if let Some(b) = &self.bar {
            b.set_length(total);
            b.set_position(done);
        }
        if let Some(l) = &mut self.lines {
            l.progress(&self.stage, done, total);
        }
        let due = self
            .last_progress_event
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(30));
        if due {
            let mut e = Event::new(EventKind::Progress, &self.stage, &self.key);
            e.progress = Some((done, total));
            let _ = self.log.append(e);
            self.last_progress_event = Some(Instant::now());
        }
    }
}
