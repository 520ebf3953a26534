//! Helpers shared by the tests that drive the `memjam` binary.
#![allow(dead_code)]

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

use memjam::pipeline::events::{read_all, Event, EventKind};
use memjam::pipeline::store::Store;

/// A stored object: key, kind, and its files with their bytes.
pub type Object = (String, String, Vec<(String, Vec<u8>)>);

/// Every stored object, in key order.
pub fn objects(store: &Path) -> Vec<Object> {
    let st = Store::open(store).unwrap();
    st.keys()
        .unwrap()
        .into_iter()
        .map(|k| {
            let m = st.manifest(&k).unwrap();
            let files = m
                .files
                .iter()
                .map(|f| (f.name.clone(), st.read_file(&k, &f.name).unwrap()))
                .collect();
            (k, m.kind, files)
        })
        .collect()
}

/// Every event of the store (warnings about torn records ignored).
pub fn events(store: &Path) -> Vec<Event> {
    read_all(&Store::open(store).unwrap(), &mut |_| {})
}

/// Waits until the store's log holds `count` checkpoint events of stages matching `stage`,
/// then kills the child (SIGKILL: no chance to clean up). Panics if the child ends first, or
/// after `limit` (a guard against a hang only: a loaded CI machine runs the stages at any
/// pace, and a limit on their speed failed there).
pub fn kill_after_checkpoints(
    child: &mut Child,
    store: &Path,
    stage: impl Fn(&str) -> bool,
    count: usize,
    limit: Duration,
) {
    let t0 = Instant::now();
    loop {
        let n = events(store)
            .iter()
            .filter(|e| e.event == EventKind::Checkpoint && stage(&e.stage))
            .count();
        if n >= count {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) after {n} of {count} checkpoints");
        }
        assert!(
            t0.elapsed() < limit,
            "no {count} checkpoints within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

/// A store holding the smoke scene's whole run (`--jobs 2`), made once per build of the
/// binary and shared by every test that only reads it or compares with it, within a test
/// binary and across them: a full smoke run costs minutes of the suite. Its folder is named by
/// the binary's blake3, so a rebuilt binary makes its own; a file lock makes the tests that
/// want it at once wait for one run. Nothing writes into it: `smoke_store_copy` gives a
/// private copy to a test that writes.
pub fn smoke_reference() -> PathBuf {
    let bin = env!("CARGO_BIN_EXE_memjam");
    let hash = blake3::hash(&fs::read(bin).unwrap()).to_hex();
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let dir = root.join(format!("smoke-reference-{}", &hash[..16]));
    let lock = fs::File::create(root.join("smoke-reference.lock")).unwrap();
    lock.lock().unwrap();
    if !dir.exists() {
        // Older binaries' references are of no use to this one.
        for e in fs::read_dir(&root).unwrap().flatten() {
            if e.file_name()
                .to_string_lossy()
                .starts_with("smoke-reference-")
            {
                let _ = fs::remove_dir_all(e.path());
            }
        }
        let part = root.join(format!("smoke-partial-{}", std::process::id()));
        let _ = fs::remove_dir_all(&part);
        run(bin, &smoke(), &part, &["--jobs", "2"]);
        // Renamed only once whole: a run killed midway leaves no reference behind.
        fs::rename(&part, &dir).unwrap();
    }
    dir
}

/// A private copy of the smoke reference's store in `dest` (which must not exist).
pub fn smoke_store_copy(dest: &Path) {
    fn copy(from: &Path, to: &Path) {
        fs::create_dir_all(to).unwrap();
        for e in fs::read_dir(from).unwrap().flatten() {
            let (src, dst) = (e.path(), to.join(e.file_name()));
            if e.file_type().unwrap().is_dir() {
                copy(&src, &dst);
            } else {
                fs::copy(&src, &dst).unwrap();
            }
        }
    }
    copy(&smoke_reference(), dest);
}

pub fn smoke() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml")
}

/// A scratch folder, removed when dropped.
pub struct Scratch(pub PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// An empty folder `memjam-{suite}-{name}-{pid}` in the temporary directory.
pub fn scratch(suite: &str, name: &str) -> Scratch {
    let p = std::env::temp_dir().join(format!("memjam-{suite}-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&p);
    fs::create_dir_all(&p).unwrap();
    Scratch(p)
}

/// `memjam ARGS…` in the folder `cwd` (its store: `$MEMJAM_STORE` or `cwd/.memjam` unless
/// ARGS name one).
pub fn memjam_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_memjam"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("memjam runs")
}

/// Standard output of a command that must succeed (else its output is the failure).
pub fn ok(o: Output) -> String {
    assert!(
        o.status.success(),
        "memjam failed ({:?}): {}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).expect("UTF-8 output")
}

/// `memjam run PIPELINE --store STORE EXTRA…`, which must succeed.
pub fn run(bin: &str, pipeline: &Path, store: &Path, extra: &[&str]) -> Output {
    let o = Command::new(bin)
        .arg("run")
        .arg(pipeline)
        .arg("--store")
        .arg(store)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "memjam run failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// What differs between two stores' objects: keys present in one only, and files whose
/// bytes differ (empty when the stores are equal).
pub fn object_diff(a: &[Object], b: &[Object]) -> Vec<String> {
    let mut out = Vec::new();
    for (k, kind, files) in a {
        match b.iter().find(|o| o.0 == *k) {
            None => out.push(format!("{kind} {} only in the first", &k[..12])),
            Some((_, _, other)) => {
                for (name, bytes) in files {
                    if other.iter().find(|f| f.0 == *name).map(|f| &f.1) != Some(bytes) {
                        out.push(format!("{kind} {} {name} differs", &k[..12]));
                    }
                }
            }
        }
    }
    for (k, kind, _) in b {
        if !a.iter().any(|o| o.0 == *k) {
            out.push(format!("{kind} {} only in the second", &k[..12]));
        }
    }
    out
}

/// A jammed packing at φ = 0.70: a gas of `n` at φ = 0.3 compressed by a cosine at
/// ε̇·t_c = 3·10⁻³, then relaxed for 2000 steps (the rate-law and quasi-static tests' start).
pub fn jammed_state(n: usize, seed: u64) -> memjam::dem::State {
    use memjam::dem::drive::Sampler;
    use memjam::dem::init::{random_gas, GasSpec};
    use memjam::dem::law::Profile;
    use memjam::dem::{Engine, EngineConfig};
    use memjam::material::Material;
    let m = Material::default();
    let gas = random_gas(
        &m,
        &GasSpec {
            n,
            phi: 0.3,
            seed,
            v0: 0.05,
        },
    )
    .unwrap();
    let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
    e.isotropic_to(
        0.70,
        3e-3 / m.contact_time(),
        Profile::Cosine,
        &mut Sampler::none(),
    )
    .unwrap();
    e.relax(1e-30, 2000, 500, &mut Sampler::none()).unwrap();
    e.into_state()
}
