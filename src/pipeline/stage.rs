//! The stage interface: a stage kind has a name, typed parameters, named inputs and a run
//! function that reads its inputs and writes its outputs only through a [`Ctx`].

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use super::events::{Event, EventKind, EventLog};
use super::short;
use super::store::{write_synced, FileEntry, Manifest, Store, StoreError};
use super::table::{Table, TableError, PROVENANCE};

#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("parameters: {0}")]
    Params(String),
    #[error("input: {0}")]
    Input(String),
    #[error(transparent)]
    Table(#[from] TableError),
    #[error(transparent)]
    Store(#[from] StoreError),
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
    /// Estimated work in particle-steps, when the kind can tell, from its parameters and
    /// those of the stages upstream of it (the particle count, the material and the
    /// prepared φ are set upstream of most DEM stages).
    pub cost: Option<fn(&CostInput) -> Option<f64>>,
}

/// What a cost model sees: the stage's normalised parameters and its upstream stages',
/// nearest first. The pipeline knows no physics: which parameter matters is the kind's
/// business.
pub struct CostInput<'a> {
    pub params: &'a Value,
    pub upstream: Vec<&'a Value>,
}

impl CostInput<'_> {
    /// `key` from the stage's own parameters, else from the nearest upstream stage's.
    pub fn inherited(&self, key: &str) -> Option<&Value> {
        self.params
            .get(key)
            .or_else(|| self.upstream.iter().find_map(|u| u.get(key)))
    }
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

/// A running stage's window on the store.
pub struct Ctx<'a> {
    pub(crate) store: &'a Store,
    pub(crate) log: &'a EventLog,
    pub(crate) stage: String,
    pub(crate) key: String,
    pub(crate) staged: PathBuf,
    pub(crate) inputs: BTreeMap<String, Manifest>,
    pub(crate) files: Vec<FileEntry>,
    pub(crate) checkpoint: Option<Vec<u8>>,
    pub(crate) work: f64,
    pub(crate) threads: usize,
    /// A terminal progress bar, when stderr is a terminal.
    pub(crate) bar: Option<indicatif::ProgressBar>,
    /// Progress as lines, when it is not.
    pub(crate) lines: Option<Lines>,
    pub(crate) last_progress_event: Option<std::time::Instant>,
    /// What every table of the stage carries as file metadata: its kind, key, code hash,
    /// parameters and inputs' keys (all of them determined by the key, never by which
    /// pipeline or stage name ran it, so the bytes stay the key's).
    pub(crate) provenance: BTreeMap<String, String>,
}

impl Ctx<'_> {
    fn input(&self, input: &str) -> Result<&Manifest, StageError> {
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
        if !m.files.iter().any(|f| f.name == name) {
            return Err(StageError::Input(format!(
                "input '{input}' ({} {}) has no table '{table}'",
                m.kind,
                short(&m.key)
            )));
        }
        let bytes = self.read(input, &name)?;
        Ok(Table::from_parquet(&bytes)?.without_provenance())
    }

    /// An input's file, checked against its manifest's size and blake3: a stage never
    /// computes on bytes other than those its key was made from.
    fn read(&self, input: &str, name: &str) -> Result<Vec<u8>, StageError> {
        let m = self.input(input)?;
        self.store.read_verified(m, name).map_err(|e| match e {
            StoreError::Corrupt { why, .. } => StageError::CorruptInput {
                input: input.to_string(),
                why,
            },
            StoreError::NoObject(_) => StageError::CorruptInput {
                input: input.to_string(),
                why: "its object is no longer in the store".into(),
            },
            other => StageError::Store(other),
        })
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
            if let Some(name) = f.name.strip_suffix(".parquet") {
                let bytes = self.read(input, &f.name)?;
                out.insert(
                    name.to_string(),
                    Table::from_parquet(&bytes)?.without_provenance(),
                );
            }
        }
        Ok(out)
    }

    pub fn input_json(&self, input: &str, doc: &str) -> Result<Value, StageError> {
        let bytes = self.read(input, &format!("{doc}.json"))?;
        serde_json::from_slice(&bytes).map_err(|e| StageError::Input(e.to_string()))
    }

    fn add_file(
        &mut self,
        name: String,
        bytes: &[u8],
        schema: Vec<super::table::ColumnSchema>,
        data: Option<String>,
    ) -> Result<(), StageError> {
        if self.files.iter().any(|f| f.name == name) {
            return Err(StageError::Failed(format!("output '{name}' written twice")));
        }
        write_synced(&self.staged.join(&name), bytes)?;
        self.files.push(FileEntry {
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
        let plain = name.contains('.') && super::store::plain_file_name(name);
        if !plain || name.ends_with(".parquet") || name == "manifest.json" {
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
    /// a cache of progress, so the stage starts over, and says so once on stderr.
    pub fn discard_checkpoint(&mut self, why: &str) {
        eprintln!(
            "{}: its checkpoint is unreadable ({why}); it was dropped and the stage starts over",
            self.stage
        );
        self.store.drop_checkpoint(&self.key);
        self.checkpoint = None;
    }

    /// Where this key's checkpoint lives (for messages).
    pub fn checkpoint_path(&self) -> std::path::PathBuf {
        self.store.root.join("checkpoints").join(&self.key)
    }

    pub fn save_checkpoint(
        &mut self,
        bytes: &[u8],
        progress: (u64, u64),
    ) -> Result<(), StageError> {
        self.store.save_checkpoint(&self.key, bytes)?;
        let mut e = Event::new(EventKind::Checkpoint, &self.stage, &self.key);
        e.progress = Some(progress);
        self.log.append(e)?;
        Ok(())
    }

    /// Reports progress: the terminal bar follows every call, the event log gets a record
    /// at most every 30 s, and so does stderr outside a terminal.
    pub fn progress(&mut self, done: u64, total: u64) {
        if let Some(b) = &self.bar {
            b.set_length(total);
            b.set_position(done);
        }
        if let Some(l) = &mut self.lines {
            l.progress(&self.stage, done, total);
        }
        let due = self
            .last_progress_event
            .is_none_or(|t| t.elapsed() >= std::time::Duration::from_secs(30));
        if due {
            let mut e = Event::new(EventKind::Progress, &self.stage, &self.key);
            e.progress = Some((done, total));
            let _ = self.log.append(e);
            self.last_progress_event = Some(std::time::Instant::now());
        }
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

/// Progress for a log file: a start line, then a line every 30 s with the fraction done and
/// an estimate of the time left (from this run's own pace).
pub struct Lines {
    position: (usize, usize),
    started: std::time::Instant,
    last: Option<std::time::Instant>,
    first: Option<(std::time::Instant, f64)>,
}

impl Lines {
    pub fn new(k: usize, of: usize) -> Lines {
        Lines {
            position: (k, of),
            started: std::time::Instant::now(),
            last: None,
            first: None,
        }
    }

    pub fn start(&self, stage: &str, kind: &str, resumed: bool) {
        let (k, n) = self.position;
        let from = if resumed {
            ", resuming its checkpoint"
        } else {
            ""
        };
        eprintln!(
            "{} start   {stage:<28} {kind:<14} stage {k} of {n}{from}",
            now_iso()
        );
    }

    fn progress(&mut self, stage: &str, done: u64, total: u64) {
        let now = std::time::Instant::now();
        let f = if total > 0 {
            done as f64 / total as f64
        } else {
            0.0
        };
        // The pace counts from the first report (a resumed stage starts part way).
        let (t0, f0) = *self.first.get_or_insert((now, f));
        let every = progress_every();
        let due = self
            .last
            .map_or(now.duration_since(self.started) >= every, |t| {
                now.duration_since(t) >= every
            });
        if !due {
            return;
        }
        self.last = Some(now);
        let pace = (f - f0) / now.duration_since(t0).as_secs_f64().max(1e-9);
        let eta = if pace > 0.0 {
            format!("eta {}", human_seconds((1.0 - f) / pace))
        } else {
            "eta unknown".into()
        };
        eprintln!(
            "{} running {stage:<28} {:>5.1} % after {}, {eta}",
            now_iso(),
            100.0 * f,
            human_seconds(now.duration_since(self.started).as_secs_f64())
        );
    }
}

/// Seconds between two progress lines: `MEMJAM_PROGRESS_SECS`, default 30.
fn progress_every() -> std::time::Duration {
    let secs = std::env::var("MEMJAM_PROGRESS_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s >= 0.0)
        .unwrap_or(30.0);
    std::time::Duration::from_secs_f64(secs)
}

fn human_seconds(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..=99 => format!("{s} s"),
        100..=5999 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

/// Now as ISO 8601 in UTC, to the second (`2026-12-15T03:04:05Z`).
pub fn now_iso() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_secs_f64();
    iso8601(t, false)
}

/// Seconds since the Unix epoch as ISO 8601 in UTC, with milliseconds if asked.
pub fn iso8601(t: f64, millis: bool) -> String {
    if !t.is_finite() {
        return "-".into();
    }
    let whole = t.floor();
    let ms = ((t - whole) * 1000.0).floor() as u64;
    let secs = whole as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let (h, mi, s) = (rem / 3600, (rem % 3600) / 60, rem % 60);
    if millis {
        format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{ms:03}Z")
    } else {
        format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}Z")
    }
}

#[cfg(test)]
mod tests {
    use super::iso8601;

    #[test]
    fn iso_times_match_known_dates() {
        assert_eq!(iso8601(0.0, false), "1970-01-01T00:00:00Z");
        assert_eq!(iso8601(951_782_400.25, true), "2000-02-29T00:00:00.250Z");
        assert_eq!(iso8601(1_797_303_845.0, false), "2026-12-15T03:04:05Z");
        assert_eq!(iso8601(f64::NAN, false), "-");
    }
}
