//! The object store: immutable folders named by key, each with its files and a manifest.
//!
//! ```text
//! STORE/objects/KEY/       manifest.json + the stage's tables (Parquet) and documents (JSON)
//! STORE/tmp/               objects being written (garbage after a crash, never an object)
//! STORE/locks/KEY.lock     who is computing KEY (owner, heartbeat)
//! STORE/checkpoints/KEY/   the last checkpoint of an unfinished KEY
//! STORE/events/RUN.jsonl   one append-only event file per process run
//! STORE/quarantine/        objects `verify` found corrupt
//! ```
//! An object is written into tmp/, its files and manifest fsynced, and the folder renamed
//! into objects/ in one step: a key either has a whole object or none.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use super::table::ColumnSchema;
use super::{is_hash, short};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("store {path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    #[error("store: object {key} has a bad manifest: {why}")]
    BadManifest { key: String, why: String },
    #[error("store: no object {0}")]
    NoObject(String),
    #[error("store: object {key}, file {file}: {why}")]
    Corrupt {
        key: String,
        file: String,
        why: String,
    },
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |err| StoreError::Io {
        path: path.to_path_buf(),
        err,
    }
}

/// What a stage's object is and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: u32,
    pub key: String,
    /// The stage kind (e.g. `prepare`).
    pub kind: String,
    pub code_hash: String,
    pub params: serde_json::Value,
    pub inputs: BTreeMap<String, InputRef>,
    pub files: Vec<FileEntry>,
    /// blake3 over the files' names, sizes and hashes: what consumers key on.
    pub content: String,
    /// Each file's modification time when committed [ns since the epoch]: with its size, the
    /// cheap check of a cache hit ([`Store::hit_check`]). Not in any hash (a copy that does
    /// not keep times is re-hashed, not refused); absent in manifests of older versions.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub mtimes: BTreeMap<String, u64>,
}

/// What the cheap check of a cache hit found.
#[derive(Debug, PartialEq)]
pub enum HitCheck {
    /// Every file has its committed size and time.
    Same,
    /// Sizes as committed, but a time differs (touched, edited in place, or copied without
    /// times): re-hash before serving.
    Touched(String),
    /// A file missing or of another size: never served.
    Bad(String),
}

fn mtime_ns(md: &fs::Metadata) -> Option<u64> {
    let t = md.modified().ok()?;
    let d = t.duration_since(std::time::UNIX_EPOCH).ok()?;
    u64::try_from(d.as_nanos()).ok()
}

impl Manifest {
    /// Refuses a manifest that could not have been written by a commit of `key`: malformed
    /// hashes, file names that leave the object's folder, a content hash that is not its
    /// file list's. Everything that reads a manifest goes through here, so no reader needs
    /// to trust one.
    pub fn validate(&self, key: &str) -> Result<(), String> {
        if self.format != 1 {
            return Err(format!(
                "format {} (this memjam reads format 1)",
                self.format
            ));
        }
        if self.key != key {
            return Err(format!("it names key {}", short(&self.key)));
        }
        for (what, h) in [
            ("key", &self.key),
            ("code_hash", &self.code_hash),
            ("content", &self.content),
        ] {
            if !is_hash(h) {
                return Err(format!("{what} is not a 64-digit hex hash"));
            }
        }
        for (name, i) in &self.inputs {
            if !is_hash(&i.key) || !is_hash(&i.content) {
                return Err(format!(
                    "input {name}: key and content must be 64-digit hex hashes"
                ));
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        for f in &self.files {
            if !plain_file_name(&f.name) || f.name == "manifest.json" {
                return Err(format!("file name {:?} is not a plain file name", f.name));
            }
            if !is_hash(&f.blake3) || f.data.as_deref().is_some_and(|d| !is_hash(d)) {
                return Err(format!(
                    "file {}: blake3 and data must be 64-digit hex hashes",
                    f.name
                ));
            }
            if !seen.insert(&f.name) {
                return Err(format!("file {} is listed twice", f.name));
            }
        }
        if content_hash(&self.files) != self.content {
            return Err("its content hash does not match its file list".into());
        }
        // The key is the hash of what made the object: a manifest whose kind, code hash,
        // parameters or inputs were changed no longer hashes to its own key.
        let parts = super::key::KeyParts {
            kind: self.kind.clone(),
            code_hash: self.code_hash.clone(),
            params: self.params.clone(),
            inputs: self
                .inputs
                .iter()
                .map(|(n, i)| (n.clone(), i.content.clone()))
                .collect(),
        };
        if super::key::key_of(&parts) != self.key {
            return Err("its kind, code hash, parameters and inputs do not hash to its key".into());
        }
        Ok(())
    }
}

/// A file name an object may hold: letters, digits and `._-@`, not starting with a dot.
pub fn plain_file_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 255
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-@".contains(c))
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputRef {
    pub key: String,
    pub content: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FileEntry {
    pub name: String,
    pub size: u64,
    pub blake3: String,
    /// Columns of a table (empty for JSON documents).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub schema: Vec<ColumnSchema>,
    /// A table's data hash ([`super::table::Table::data_hash`]: its columns and its
    /// non-provenance metadata), which the content hash uses in place of the file's blake3:
    /// the provenance a file carries (its own key and parameters) must not reach the keys
    /// downstream, or a change that leaves the data alone would rerun everything after it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<String>,
}

pub fn content_hash(files: &[FileEntry]) -> String {
    let mut sorted: Vec<&FileEntry> = files.iter().collect();
    sorted.sort_by(|a, b| a.name.cmp(&b.name));
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-content-v1\0");
    for f in sorted {
        h.update(f.name.as_bytes());
        h.update(b"\0");
        match &f.data {
            Some(d) => {
                h.update(b"data\0");
                h.update(d.as_bytes());
            }
            None => {
                h.update(&f.size.to_le_bytes());
                h.update(f.blake3.as_bytes());
            }
        }
    }
    h.finalize().to_hex().to_string()
}

#[derive(Clone, Debug)]
pub struct Store {
    pub root: PathBuf,
}

impl Store {
    /// Opens (creating if needed) a store folder.
    pub fn open(root: impl Into<PathBuf>) -> Result<Store, StoreError> {
        let s = Store { root: root.into() };
        for d in [
            "objects",
            "tmp",
            "locks",
            "checkpoints",
            "events",
            "quarantine",
        ] {
            let p = s.root.join(d);
            fs::create_dir_all(&p).map_err(io_err(&p))?;
        }
        Ok(s)
    }

    /// A store only read, which may not exist yet (then every read finds nothing): `plan`
    /// before the first run. Nothing is created.
    pub fn view(root: impl Into<PathBuf>) -> Store {
        Store { root: root.into() }
    }

    /// `--store DIR`, else `MEMJAM_STORE`, else `.memjam` in the working directory.
    pub fn default_root(flag: Option<&Path>) -> PathBuf {
        match flag {
            Some(p) => p.to_path_buf(),
            None => match std::env::var_os("MEMJAM_STORE") {
                Some(p) if !p.is_empty() => PathBuf::from(p),
                _ => PathBuf::from(".memjam"),
            },
        }
    }

    pub fn object_dir(&self, key: &str) -> PathBuf {
        self.root.join("objects").join(key)
    }

    pub fn has(&self, key: &str) -> bool {
        self.object_dir(key).join("manifest.json").is_file()
    }

    /// Why the folder at `key` is not an object that can be served, if there is a folder
    /// there at all (a manifest missing, unreadable or not hashing to its key): `status`,
    /// `why`, `table` and `catalog` say so and point to `verify` instead of "not stored".
    pub fn corrupt(&self, key: &str) -> Option<String> {
        if !self.object_dir(key).is_dir() {
            return None;
        }
        self.manifest(key).err().map(|e| e.to_string())
    }

    pub fn manifest(&self, key: &str) -> Result<Manifest, StoreError> {
        let p = self.object_dir(key).join("manifest.json");
        if !p.is_file() {
            return Err(StoreError::NoObject(key.to_string()));
        }
        let bad = |why: String| StoreError::BadManifest {
            key: key.to_string(),
            why,
        };
        let bytes = fs::read(&p).map_err(io_err(&p))?;
        let m: Manifest = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
        m.validate(key).map_err(bad)?;
        Ok(m)
    }

    /// A file of a stored object, checked against its manifest (size and blake3).
    pub fn read_file(&self, key: &str, name: &str) -> Result<Vec<u8>, StoreError> {
        self.read_verified(&self.manifest(key)?, name)
    }

    /// A file of the object `m` describes, refused unless its bytes are the ones `m` lists.
    pub fn read_verified(&self, m: &Manifest, name: &str) -> Result<Vec<u8>, StoreError> {
        let corrupt = |why: String| StoreError::Corrupt {
            key: m.key.clone(),
            file: name.to_string(),
            why,
        };
        let entry = m
            .files
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| corrupt("the manifest lists no such file".into()))?;
        if !self.object_dir(&m.key).is_dir() {
            return Err(StoreError::NoObject(m.key.clone()));
        }
        let p = self.object_dir(&m.key).join(name);
        let bytes = fs::read(&p).map_err(io_err(&p))?;
        if bytes.len() as u64 != entry.size {
            return Err(corrupt(format!(
                "{} bytes, the manifest says {}",
                bytes.len(),
                entry.size
            )));
        }
        if blake3::hash(&bytes).to_hex().as_str() != entry.blake3 {
            return Err(corrupt(
                "contents do not match the manifest's blake3".into(),
            ));
        }
        Ok(bytes)
    }

    pub fn keys(&self) -> Result<Vec<String>, StoreError> {
        let dir = self.root.join("objects");
        let mut out = Vec::new();
        for e in fs::read_dir(&dir).map_err(io_err(&dir))? {
            let e = e.map_err(io_err(&dir))?;
            if let Some(name) = e.file_name().to_str() {
                if e.path().join("manifest.json").is_file() {
                    out.push(name.to_string());
                }
            }
        }
        out.sort();
        Ok(out)
    }

    /// Every entry of objects/, complete object or not (what `verify` must look at).
    pub fn entries(&self) -> Result<Vec<String>, StoreError> {
        let dir = self.root.join("objects");
        let mut out = Vec::new();
        for e in fs::read_dir(&dir).map_err(io_err(&dir))? {
            let e = e.map_err(io_err(&dir))?;
            out.push(e.file_name().to_string_lossy().into_owned());
        }
        out.sort();
        Ok(out)
    }

    /// Resolves a key prefix (at least 6 characters) to one stored key.
    pub fn resolve(&self, prefix: &str) -> Result<String, String> {
        if prefix.len() < 6 {
            return Err(format!(
                "key prefix '{prefix}' is too short (6 characters at least)"
            ));
        }
        let keys = self.keys().map_err(|e| e.to_string())?;
        let hits: Vec<&String> = keys.iter().filter(|k| k.starts_with(prefix)).collect();
        match hits.as_slice() {
            [one] => Ok((*one).clone()),
            [] => Err(format!(
                "no stored object has a key starting with '{prefix}'"
            )),
            _ => Err(format!(
                "key prefix '{prefix}' matches {} objects",
                hits.len()
            )),
        }
    }

    /// A fresh staging folder for an object being written.
    pub fn staging(&self, key: &str) -> Result<PathBuf, StoreError> {
        let p = self.root.join("tmp").join(tmp_name(key));
        fs::create_dir_all(&p).map_err(io_err(&p))?;
        Ok(p)
    }

    /// Seals a staged object: writes its manifest, fsyncs, renames it into place. If the key
    /// already exists (another process finished first) the staged copy is dropped; with
    /// `replace` (a forced rerun) the old object is moved aside first.
    pub fn commit(
        &self,
        staged: &Path,
        mut manifest: Manifest,
        replace: bool,
    ) -> Result<Manifest, StoreError> {
        manifest.content = content_hash(&manifest.files);
        // The times the files will keep: a rename moves them with the folder.
        manifest.mtimes = manifest
            .files
            .iter()
            .filter_map(|f| {
                let md = fs::metadata(staged.join(&f.name)).ok()?;
                Some((f.name.clone(), mtime_ns(&md)?))
            })
            .collect();
        let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
        write_synced(&staged.join("manifest.json"), text.as_bytes())?;
        sync_dir(staged)?;
        let dest = self.object_dir(&manifest.key);
        if dest.exists() {
            if !replace {
                if let Ok(m) = self.manifest(&manifest.key) {
                    let _ = fs::remove_dir_all(staged);
                    return Ok(m);
                }
                // In the way but not an object (its manifest is gone or unreadable): keep
                // it for inspection, out of objects/.
                self.quarantine(&manifest.key)?;
                fs::rename(staged, &dest).map_err(io_err(&dest))?;
                sync_dir(&self.root.join("objects"))?;
                return Ok(manifest);
            }
            let aside = self
                .root
                .join("tmp")
                .join(tmp_name(&format!("{}.old", manifest.key)));
            fs::rename(&dest, &aside).map_err(io_err(&dest))?;
            let _ = fs::remove_dir_all(&aside);
        }
        fs::rename(staged, &dest).map_err(io_err(&dest))?;
        sync_dir(&self.root.join("objects"))?;
        Ok(manifest)
    }

    /// A stat per file, cheap enough for every cache hit: a file missing or of another size
    /// than the manifest says is [`HitCheck::Bad`]; one whose time is not the committed one
    /// is [`HitCheck::Touched`] (the caller re-hashes it with [`Store::check`]).
    pub fn hit_check(&self, key: &str, m: &Manifest) -> HitCheck {
        let mut touched = None;
        for f in &m.files {
            match fs::metadata(self.object_dir(key).join(&f.name)) {
                Err(e) => return HitCheck::Bad(format!("{}: {e}", f.name)),
                Ok(md) if md.len() != f.size => {
                    return HitCheck::Bad(format!(
                        "{}: {} bytes, its manifest says {}",
                        f.name,
                        md.len(),
                        f.size
                    ))
                }
                Ok(md) => {
                    let now = mtime_ns(&md);
                    if touched.is_none() && m.mtimes.get(&f.name).is_some_and(|&t| now != Some(t)) {
                        touched = Some(format!("{}: modified since it was committed", f.name));
                    }
                }
            }
        }
        touched.map_or(HitCheck::Same, HitCheck::Touched)
    }

    /// Re-hashes every file of an object; returns what is wrong with it, if anything.
    pub fn check(&self, key: &str) -> Option<String> {
        let m = match self.manifest(key) {
            Ok(m) => m,
            Err(e) => return Some(e.to_string()),
        };
        if m.key != key {
            return Some(format!("manifest names key {}", m.key));
        }
        for f in &m.files {
            match fs::read(self.object_dir(key).join(&f.name)) {
                Err(e) => return Some(format!("{}: {e}", f.name)),
                Ok(b) => {
                    if b.len() as u64 != f.size || blake3::hash(&b).to_hex().as_str() != f.blake3 {
                        return Some(format!("{}: contents do not match the manifest", f.name));
                    }
                    // The column list is not in any hash: hold it against the table's own.
                    if f.name.ends_with(".parquet") {
                        let own = super::table::Table::from_parquet(&b);
                        if own.as_ref().ok().map(|t| t.schema()).as_ref() != Some(&f.schema) {
                            return Some(format!(
                                "{}: the manifest's column list is not the table's",
                                f.name
                            ));
                        }
                        if let (Some(d), Ok(t)) = (&f.data, &own) {
                            if &t.data_hash() != d {
                                return Some(format!(
                                    "{}: its data hash does not match the manifest",
                                    f.name
                                ));
                            }
                        }
                    }
                }
            }
        }
        let listed: std::collections::BTreeSet<&str> =
            m.files.iter().map(|f| f.name.as_str()).collect();
        if let Ok(dir) = fs::read_dir(self.object_dir(key)) {
            for e in dir.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if name != "manifest.json" && !listed.contains(name.as_str()) {
                    return Some(format!("{name}: not listed in the manifest"));
                }
            }
        }
        None
    }

    /// Moves an object out of objects/ so that the next run recomputes it.
    pub fn quarantine(&self, key: &str) -> Result<PathBuf, StoreError> {
        let src = self.object_dir(key);
        let dest = self
            .root
            .join("quarantine")
            .join(format!("{key}.{}", nonce()));
        fs::rename(&src, &dest).map_err(io_err(&src))?;
        Ok(dest)
    }

    pub fn remove(&self, key: &str) -> Result<(), StoreError> {
        let p = self.object_dir(key);
        let aside = self.root.join("tmp").join(tmp_name(&format!("{key}.gc")));
        fs::rename(&p, &aside).map_err(io_err(&p))?;
        fs::remove_dir_all(&aside).map_err(io_err(&aside))
    }

    /// Removes what dead processes left in tmp/ (a kill -9 mid-commit, a crash while
    /// writing): an entry of a process of this host that no longer runs, or one untouched
    /// for a day whose key nobody holds a live lock on (another host's process cannot be
    /// asked). Returns the names removed (or that would be, with `dry_run`).
    pub fn clean_tmp(&self, dry_run: bool) -> Result<Vec<String>, StoreError> {
        let dir = self.root.join("tmp");
        let me = host_tag();
        let mut out = Vec::new();
        for e in fs::read_dir(&dir).map_err(io_err(&dir))?.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let owner = name.rsplit('.').nth(1).and_then(|o| o.split_once('-'));
            let dead_here = match owner {
                Some((pid, tag)) if tag == me => pid
                    .parse::<u32>()
                    .is_ok_and(|pid| pid != std::process::id() && !pid_alive(pid)),
                _ => false,
            };
            let key = name.get(..64).unwrap_or("");
            let abandoned = || {
                let old = e
                    .metadata()
                    .and_then(|m| m.modified())
                    .ok()
                    .and_then(|t| SystemTime::now().duration_since(t).ok())
                    .is_some_and(|age| age > Duration::from_secs(24 * 3600));
                old && !(is_hash(key) && self.locked(key))
            };
            if dead_here || abandoned() {
                if !dry_run {
                    let p = e.path();
                    let r = if p.is_dir() {
                        fs::remove_dir_all(&p)
                    } else {
                        fs::remove_file(&p)
                    };
                    r.map_err(io_err(&p))?;
                }
                out.push(name);
            }
        }
        out.sort();
        Ok(out)
    }

    // ---- checkpoints ----

    fn checkpoint_path(&self, key: &str) -> PathBuf {
        self.root
            .join("checkpoints")
            .join(key)
            .join("checkpoint.bin")
    }

    pub fn load_checkpoint(&self, key: &str) -> Option<Vec<u8>> {
        fs::read(self.checkpoint_path(key)).ok()
    }

    /// Atomically replaces the checkpoint of `key`.
    pub fn save_checkpoint(&self, key: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let p = self.checkpoint_path(key);
        let dir = p.parent().expect("has a parent");
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        let tmp = dir.join(format!("checkpoint.{}.tmp", nonce()));
        write_synced(&tmp, bytes)?;
        fs::rename(&tmp, &p).map_err(io_err(&p))?;
        sync_dir(dir)
    }

    pub fn drop_checkpoint(&self, key: &str) {
        let _ = fs::remove_dir_all(self.root.join("checkpoints").join(key));
    }

    // ---- locks ----

    fn lock_path(&self, key: &str) -> PathBuf {
        self.root.join("locks").join(format!("{key}.lock"))
    }

    /// Takes the lock of `key` if nobody holds it (or its holder is gone).
    pub fn try_lock(&self, key: &str) -> Result<Option<KeyLock>, StoreError> {
        let p = self.lock_path(key);
        for _ in 0..2 {
            match fs::OpenOptions::new().write(true).create_new(true).open(&p) {
                Ok(mut f) => {
                    let owner =
                        format!("{{\"pid\":{},\"host\":{:?}}}\n", std::process::id(), host());
                    f.write_all(owner.as_bytes()).map_err(io_err(&p))?;
                    f.sync_all().map_err(io_err(&p))?;
                    return Ok(Some(KeyLock { path: p }));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    if lock_is_stale(&p) {
                        let _ = fs::remove_file(&p);
                        continue;
                    }
                    return Ok(None);
                }
                Err(e) => return Err(StoreError::Io { path: p, err: e }),
            }
        }
        Ok(None)
    }

    /// Whether someone holds a live lock on `key`.
    pub fn locked(&self, key: &str) -> bool {
        let p = self.lock_path(key);
        p.exists() && !lock_is_stale(&p)
    }
}

/// A held key lock; dropping it releases it. `heartbeat` must be called now and then by
/// long computations (the scheduler does it from a helper thread).
#[derive(Debug)]
pub struct KeyLock {
    path: PathBuf,
}

impl KeyLock {
    pub fn heartbeat(&self) {
        let _ = fs::OpenOptions::new()
            .write(true)
            .open(&self.path)
            .and_then(|f| f.set_modified(SystemTime::now()));
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for KeyLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// Seconds without heartbeat after which a lock counts as abandoned.
pub fn stale_after() -> Duration {
    let secs = std::env::var("MEMJAM_LOCK_STALE_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| *s > 0.0)
        .unwrap_or(60.0);
    Duration::from_secs_f64(secs)
}

fn lock_is_stale(p: &Path) -> bool {
    // A lock of a process on this host that no longer exists is stale at once.
    if let Ok(text) = fs::read_to_string(p) {
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
            let same_host = v.get("host").and_then(|h| h.as_str()) == Some(host().as_str());
            if let (true, Some(pid)) = (same_host, v.get("pid").and_then(|x| x.as_u64())) {
                if Path::new("/proc").is_dir() && !Path::new(&format!("/proc/{pid}")).exists() {
                    return true;
                }
            }
        }
    }
    match fs::metadata(p).and_then(|m| m.modified()) {
        Ok(t) => SystemTime::now()
            .duration_since(t)
            .map(|age| age > stale_after())
            .unwrap_or(false),
        Err(_) => false,
    }
}

/// A tmp/ entry's name: `LABEL.PID-HOST.NONCE`, so that a later process can tell whose it
/// was and whether its owner still runs.
fn tmp_name(label: &str) -> String {
    format!("{label}.{}-{}.{}", std::process::id(), host_tag(), nonce())
}

/// Eight hex digits of this host's name (names may contain dots and dashes).
fn host_tag() -> String {
    blake3::hash(host().as_bytes()).to_hex()[..8].to_string()
}

fn pid_alive(pid: u32) -> bool {
    // Where /proc is missing, assume alive: never remove what may be in use.
    !Path::new("/proc").is_dir() || Path::new(&format!("/proc/{pid}")).exists()
}

pub fn host() -> String {
    fs::read_to_string("/etc/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "localhost".into())
}

fn nonce() -> String {
    let t = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default()
        .as_nanos();
    let mut h = blake3::Hasher::new();
    h.update(&t.to_le_bytes());
    h.update(&std::process::id().to_le_bytes());
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    h.update(
        &COUNTER
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            .to_le_bytes(),
    );
    h.finalize().to_hex()[..12].to_string()
}

pub fn write_synced(p: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let mut f = fs::File::create(p).map_err(io_err(p))?;
    f.write_all(bytes).map_err(io_err(p))?;
    f.sync_all().map_err(io_err(p))
}

fn sync_dir(p: &Path) -> Result<(), StoreError> {
    fs::File::open(p)
        .and_then(|f| f.sync_all())
        .map_err(io_err(p))
}
