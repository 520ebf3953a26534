//! The stage interface: a stage kind has a name, typed parameters, named inputs and a run
//! function that reads its inputs and writes its outputs only through a [`Ctx`].
//!
//! This file is in every stage's code closure, so it holds the interface and nothing else:
//! the store, the event log and the progress display are behind [`Host`], which the runner
//! implements (`pipeline/host.rs`, in no closure).

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use super::table::{ColumnSchema, Table, TableError, PROVENANCE};

#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("parameters: {0}")]
    Params(String),
    #[error("input: {0}")]
    Input(String),
    #[error(transparent)]
    Table(#[from] TableError),
    /// The store or the event log failed (a disk full, a permission).
    #[error("store: {0}")]
    Store(String),
    #[error("{0}")]
    Failed(String),
    /// An input's bytes do not match its manifest (or its object is gone): the scheduler
    /// quarantines it and recomputes it before this stage runs again.
    #[error("input {input} is corrupt: {why}")]
    CorruptInput { input: String, why: String },
    /// Asked to stop (SIGTERM): a checkpoint was written, the key stays unfinished.
    #[error("interrupted; resumable from its last checkpoint")]
    Interrupted,
}

/// Parameters of a stage kind: deserialised strictly, then checked for impossible values.
pub trait Params: DeserializeOwned + Serialize {
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

/// A kind of stage, as the registry knows it.
pub struct StageKind {
    pub name: &'static str,
    /// The named inputs it requires (each an upstream stage instance). An entry ending in
    /// `*` is a family: any number of inputs whose names start with what precedes the `*`
    /// (a global fit's many experiments).
    pub inputs: &'static [&'static str],
    /// Validates parameters and returns them normalised (defaults filled in), which is the
    /// form that enters the key.
    pub params: fn(&Value) -> Result<Value, String>,
    pub run: fn(&Value, &mut Ctx) -> Result<(), StageError>,
}

impl StageKind {
    /// Whether `input` is one of this kind's inputs or belongs to one of its families.
    pub fn accepts(&self, input: &str) -> bool {
        self.inputs.iter().any(|i| match i.strip_suffix('*') {
            Some(prefix) => input.starts_with(prefix) && input.len() > prefix.len(),
            None => *i == input,
        })
    }
}

/// Normalises parameters of type `P` (for [`StageKind::params`]).
pub fn normalise<P: Params>(v: &Value) -> Result<Value, String> {
    let p: P = serde_json::from_value(v.clone()).map_err(|e| e.to_string())?;
    p.check()?;
    Ok(serde_json::to_value(&p).expect("parameters serialise"))
}

/// Parses normalised parameters inside a run function.
pub fn parse<P: Params>(v: &Value) -> Result<P, StageError> {
    serde_json::from_value(v.clone()).map_err(|e| StageError::Params(e.to_string()))
}

/// Set by the SIGTERM handler: long stages checkpoint and return `Interrupted`.
pub static STOP: AtomicBool = AtomicBool::new(false);

/// What a running stage's [`Ctx`] asks of the pipeline.
pub trait Host {
    /// An input's file, checked against its manifest's size and blake3: a stage never
    /// computes on bytes other than those its key was made from.
    fn read(&self, input: &str, file: &str) -> Result<Vec<u8>, StageError>;
    /// Writes an output file where the stage's outputs are staged, durably.
    fn write(&mut self, file: &str, bytes: &[u8]) -> Result<(), StageError>;
    fn save_checkpoint(&mut self, bytes: &[u8], progress: (u64, u64)) -> Result<(), StageError>;
    /// Drops an unreadable checkpoint, saying why.
    fn drop_checkpoint(&mut self, why: &str);
    fn checkpoint_path(&self) -> PathBuf;
    fn progress(&mut self, done: u64, total: u64);
}

/// An input as a stage sees it: its object's key and kind, and its files' names.
#[derive(Clone, Debug)]
pub struct Input {
    pub key: String,
    pub kind: String,
    pub files: Vec<String>,
}

/// One file a stage wrote.
#[derive(Clone, Debug)]
pub struct Output {
    pub name: String,
    pub size: u64,
    pub blake3: String,
    /// Columns of a table (empty for other files).
    pub schema: Vec<ColumnSchema>,
    /// A table's data hash ([`Table::data_hash`]).
    pub data: Option<String>,
}

/// A running stage's window on its inputs, its outputs and its checkpoint.
pub struct Ctx<'a> {
    host: &'a mut (dyn Host + Send),
    inputs: BTreeMap<String, Input>,
    outputs: Vec<Output>,
    checkpoint: Option<Vec<u8>>,
    work: f64,
    threads: usize,
    /// What every table of the stage carries as file metadata: its kind, key, code hash,
    /// parameters and inputs' keys (all of them determined by the key, never by which
    /// pipeline or stage name ran it, so the bytes stay the key's).
    provenance: BTreeMap<String, String>,
}

/// What a finished stage leaves for the runner to commit.
pub struct Finished {
    pub outputs: Vec<Output>,
    /// Particle-steps counted by the stage.
    pub work: f64,
    /// Whether it still held its checkpoint (false if it dropped an unreadable one).
    pub had_checkpoint: bool,
}

impl<'a> Ctx<'a> {
    pub fn new(
        host: &'a mut (dyn Host + Send),
        inputs: BTreeMap<String, Input>,
        checkpoint: Option<Vec<u8>>,
        threads: usize,
        provenance: BTreeMap<String, String>,
    ) -> Ctx<'a> {
        Ctx {
            host,
            inputs,
            outputs: Vec::new(),
            checkpoint,
            work: 0.0,
            threads,
            provenance,
        }
    }

    pub fn finish(self) -> Finished {
        Finished {
            outputs: self.outputs,
            work: self.work,
            had_checkpoint: self.checkpoint.is_some(),
        }
    }

    fn input(&self, input: &str) -> Result<&Input, StageError> {
        self.inputs
            .get(input)
            .ok_or_else(|| StageError::Input(format!("no input named '{input}'")))
    }

    /// The inputs of a family (`prefix*` in the kind's inputs), in name order.
    pub fn inputs_with_prefix(&self, prefix: &str) -> Vec<String> {
        self.inputs
            .keys()
            .filter(|k| k.starts_with(prefix))
            .cloned()
            .collect()
    }

    /// Key of an input object (for provenance in outputs).
    pub fn input_key(&self, input: &str) -> Result<String, StageError> {
        Ok(self.input(input)?.key.clone())
    }

    pub fn input_table(&self, input: &str, table: &str) -> Result<Table, StageError> {
        let m = self.input(input)?;
        let name = format!("{table}.parquet");
        if !m.files.contains(&name) {
            return Err(StageError::Input(format!(
                "input '{input}' ({} {}) has no table '{table}'",
                m.kind,
                &m.key[..m.key.len().min(12)]
            )));
        }
        let bytes = self.host.read(input, &name)?;
        Ok(Table::from_parquet(&bytes)?.without_provenance())
    }

    /// The stage kind of an input's object.
    pub fn input_kind(&self, input: &str) -> Result<&str, StageError> {
        Ok(&self.input(input)?.kind)
    }

    /// Every table of an input, by name.
    pub fn input_tables(&self, input: &str) -> Result<BTreeMap<String, Table>, StageError> {
        let m = self.input(input)?;
        let mut out = BTreeMap::new();
        for f in &m.files {
            if let Some(name) = f.strip_suffix(".parquet") {
                let bytes = self.host.read(input, f)?;
                out.insert(
                    name.to_string(),
                    Table::from_parquet(&bytes)?.without_provenance(),
                );
            }
        }
        Ok(out)
    }

    pub fn input_json(&self, input: &str, doc: &str) -> Result<Value, StageError> {
        self.input(input)?;
        let bytes = self.host.read(input, &format!("{doc}.json"))?;
        serde_json::from_slice(&bytes).map_err(|e| StageError::Input(e.to_string()))
    }

    fn add_file(
        &mut self,
        name: String,
        bytes: &[u8],
        schema: Vec<ColumnSchema>,
        data: Option<String>,
    ) -> Result<(), StageError> {
        if self.outputs.iter().any(|f| f.name == name) {
            return Err(StageError::Failed(format!("output '{name}' written twice")));
        }
        self.host.write(&name, bytes)?;
        self.outputs.push(Output {
            name,
            size: bytes.len() as u64,
            blake3: blake3::hash(bytes).to_hex().to_string(),
            schema,
            data,
        });
        Ok(())
    }

    pub fn write_table(&mut self, name: &str, t: &Table) -> Result<(), StageError> {
        if let Some(k) = t.meta.keys().find(|k| k.starts_with(PROVENANCE)) {
            return Err(StageError::Failed(format!(
                "table '{name}' sets '{k}': metadata keys starting with '{PROVENANCE}' are the pipeline's"
            )));
        }
        let data = t.data_hash();
        let mut t = t.clone();
        t.meta.extend(self.provenance.clone());
        let bytes = t.to_parquet()?;
        self.add_file(format!("{name}.parquet"), &bytes, t.schema(), Some(data))
    }

    pub fn write_json(&mut self, name: &str, v: &Value) -> Result<(), StageError> {
        let mut text = serde_json::to_string_pretty(v).expect("JSON serialises");
        text.push('\n');
        self.add_file(format!("{name}.json"), text.as_bytes(), Vec::new(), None)
    }

    /// Any other output (a figure): a plain file name with an extension.
    pub fn write_file(&mut self, name: &str, bytes: &[u8]) -> Result<(), StageError> {
        // The host refuses what the store cannot hold (see `store::plain_file_name`).
        if !name.contains('.') || name.ends_with(".parquet") || name == "manifest.json" {
            return Err(StageError::Failed(format!(
                "output name '{name}' is not a plain file name (letters, digits, . _ - @; tables go through write_table)"
            )));
        }
        self.add_file(name.to_string(), bytes, Vec::new(), None)
    }

    /// The checkpoint left by an earlier, interrupted run of this key.
    pub fn checkpoint(&self) -> Option<&[u8]> {
        self.checkpoint.as_deref()
    }

    /// Drops a checkpoint the stage cannot read (torn, or written by other code): it is only
    /// a cache of progress, so the stage starts over.
    pub fn discard_checkpoint(&mut self, why: &str) {
        self.host.drop_checkpoint(why);
        self.checkpoint = None;
    }

    /// Where this key's checkpoint lives (for messages).
    pub fn checkpoint_path(&self) -> PathBuf {
        self.host.checkpoint_path()
    }

    pub fn save_checkpoint(
        &mut self,
        bytes: &[u8],
        progress: (u64, u64),
    ) -> Result<(), StageError> {
        self.host.save_checkpoint(bytes, progress)
    }

    /// Reports progress (the runner decides how often it shows and logs it).
    pub fn progress(&mut self, done: u64, total: u64) {
        self.host.progress(done, total);
    }

    /// Counts work (particle-steps) for the run-cost report.
    pub fn add_work(&mut self, w: f64) {
        self.work += w;
    }

    /// Whether the process was asked to stop (SIGTERM).
    pub fn should_stop(&self) -> bool {
        STOP.load(Ordering::Relaxed)
    }

    /// Threads this stage may use (the scheduler's share for it).
    pub fn threads(&self) -> usize {
        self.threads
    }
}
