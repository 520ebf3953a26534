//! The stage store through the real `memjam` binary: caching, invalidation, early cutoff,
//! crash safety, resume, integrity, concurrency, and errors on malformed pipeline files.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{events, kill_after_checkpoints, objects};
use memjam::pipeline::events::{Event, EventKind};
use memjam::pipeline::store::Store;
use memjam::pipeline::table::Table;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Scratch {
        let p = std::env::temp_dir().join(format!("memjam-test-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&p);
        fs::create_dir_all(&p).unwrap();
        Scratch(p)
    }

    fn path(&self, rel: &str) -> PathBuf {
        self.0.join(rel)
    }

    fn write(&self, rel: &str, text: &str) -> PathBuf {
        let p = self.path(rel);
        fs::write(&p, text).unwrap();
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

fn memjam(args: &[&str], store: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .arg("--store")
        .arg(store)
        .output()
        .expect("memjam runs")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "memjam failed ({:?}):\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn toy(count: u64, note: &str, extra: &str) -> String {
    format!(
        r#"
[pipeline]
name = "toy"
targets = ["total"]

[stage.numbers]
kind = "toy.numbers"
params = {{ count = {count}, seed = 7, note = "{note}" }}

[stage.squares]
kind = "toy.square"
inputs = {{ numbers = "numbers" }}

[stage.total]
kind = "toy.sum"
inputs = {{ values = "squares" }}
{extra}
"#
    )
}

fn runs_of(ev: &[Event], kind: EventKind) -> Vec<String> {
    let mut v: Vec<String> = ev
        .iter()
        .filter(|e| e.event == kind)
        .map(|e| e.stage.clone())
        .collect();
    v.sort();
    v
}

#[test]
fn second_run_is_all_cache_hits_and_fast() {
    let s = Scratch::new("second");
    let p = s.write("toy.toml", &toy(500, "", ""));
    let store = s.path("store");
    let first = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(first.contains("ran 3, cached 0, failed 0"), "{first}");
    let n_before = events(&store).len();
    let t0 = Instant::now();
    let second = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let took = t0.elapsed();
    assert!(second.contains("ran 0, cached 3, failed 0"), "{second}");
    assert!(took < Duration::from_secs(1), "second run took {took:?}");
    let new: Vec<Event> = events(&store).into_iter().skip(n_before).collect();
    assert!(new
        .iter()
        .all(|e| matches!(e.event, EventKind::Planned | EventKind::CacheHit)));
    assert_eq!(
        new.iter()
            .filter(|e| e.event == EventKind::CacheHit)
            .count(),
        3
    );
    // status --json: every stage cached, with its key and time.
    let st: serde_json::Value = serde_json::from_str(&ok(&memjam(
        &["status", p.to_str().unwrap(), "--json"],
        &store,
    )))
    .unwrap();
    for s in st["stages"].as_array().unwrap() {
        assert_eq!(s["state"], "cached", "{s}");
        assert_eq!(s["key"].as_str().unwrap().len(), 64);
        assert!(s["seconds"].as_f64().is_some());
    }
}

/// Two pipeline files that share a `[pipeline] name` keep apart histories: the second has
/// never run, in `status` and in `why` alike, while the first still reads its own.
#[test]
fn two_files_of_one_pipeline_name_do_not_share_records() {
    let s = Scratch::new("twins");
    let store = s.path("store");
    fs::create_dir_all(s.path("a")).unwrap();
    fs::create_dir_all(s.path("b")).unwrap();
    let a = s.write("a/toy.toml", &toy(500, "", ""));
    let b = s.write("b/toy.toml", &toy(600, "", ""));
    ok(&memjam(&["run", a.to_str().unwrap()], &store));
    let st = ok(&memjam(&["status", b.to_str().unwrap()], &store));
    assert!(!st.contains("stale") && st.contains("missing"), "{st}");
    let why = ok(&memjam(&["why", b.to_str().unwrap(), "numbers"], &store));
    assert!(why.contains("never run"), "{why}");
    // The first file's own history is intact: an edit of it is stale, with the reason.
    let a = s.write("a/toy.toml", &toy(700, "", ""));
    let st = ok(&memjam(&["status", a.to_str().unwrap()], &store));
    assert!(st.contains("stale"), "{st}");
    let why = ok(&memjam(&["why", a.to_str().unwrap(), "numbers"], &store));
    assert!(why.contains("parameter count changed: 500 → 700"), "{why}");
}

#[test]
fn a_parameter_change_reruns_the_stage_and_its_dependents_and_early_cutoff_stops_the_wave() {
    let s = Scratch::new("invalidate");
    let store = s.path("store");
    let p = s.write("toy.toml", &toy(500, "", ""));
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    // A real change: everything downstream reruns.
    let p = s.write("toy.toml", &toy(600, "", ""));
    let st = ok(&memjam(&["status", p.to_str().unwrap()], &store));
    assert!(st.contains("stale") && st.contains("numbers"), "{st}");
    let why = ok(&memjam(&["why", p.to_str().unwrap(), "numbers"], &store));
    assert!(why.contains("parameter count changed: 500 → 600"), "{why}");
    let n = events(&store).len();
    let out = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(out.contains("ran 3, cached 0"), "{out}");
    let ev: Vec<Event> = events(&store).into_iter().skip(n).collect();
    assert_eq!(
        runs_of(&ev, EventKind::Finished),
        ["numbers", "squares", "total"]
    );
    // A change that leaves the output bytes alone: numbers reruns, the wave stops there.
    let p = s.write("toy.toml", &toy(600, "same output", ""));
    let why = ok(&memjam(&["why", p.to_str().unwrap(), "squares"], &store));
    assert!(why.contains("inputs are not all stored"), "{why}");
    let n = events(&store).len();
    let out = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(out.contains("ran 1, cached 2"), "{out}");
    let ev: Vec<Event> = events(&store).into_iter().skip(n).collect();
    assert_eq!(runs_of(&ev, EventKind::Finished), ["numbers"]);
    assert_eq!(runs_of(&ev, EventKind::CacheHit), ["squares", "total"]);
}

fn slow_pipeline(steps: u64, step_ms: u64) -> String {
    format!(
        r#"
[pipeline]
name = "slow"

[stage.chain]
kind = "toy.slow"
params = {{ steps = {steps}, step_ms = {step_ms}, checkpoint_every = 10 }}
"#
    )
}

#[test]
fn a_killed_stage_leaves_no_object_and_resumes_to_the_same_bytes() {
    let s = Scratch::new("kill");
    let p = s.write("slow.toml", &slow_pipeline(150, 10));
    let store = s.path("store");
    let mut child = Command::new(BIN)
        .args(["run", p.to_str().unwrap(), "--store"])
        .arg(&store)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // A few checkpoints, then SIGKILL.
    kill_after_checkpoints(&mut child, &store, |_| true, 3, Duration::from_secs(300));
    let st = Store::open(&store).unwrap();
    assert!(
        st.keys().unwrap().is_empty(),
        "a killed stage must leave no object"
    );
    // Resume: the started event says so, and the result equals a clean run's.
    let out = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(out.contains("ran 1"), "{out}");
    let started: Vec<Event> = events(&store)
        .into_iter()
        .filter(|e| e.event == EventKind::Started)
        .collect();
    assert_eq!(started.len(), 2);
    assert_eq!(started[0].resumed, Some(false));
    assert_eq!(
        started[1].resumed,
        Some(true),
        "the second run resumed from the checkpoint"
    );
    let clean = s.path("clean");
    ok(&memjam(&["run", p.to_str().unwrap()], &clean));
    assert_eq!(objects(&store), objects(&clean));
}

#[test]
fn a_flipped_byte_is_found_and_recomputed() {
    let s = Scratch::new("verify");
    let p = s.write("toy.toml", &toy(300, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let before = objects(&store);
    let st = Store::open(&store).unwrap();
    let key = st
        .keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == "toy.square")
        .unwrap();
    let f = st.object_dir(&key).join("squares.parquet");
    let mut bytes = fs::read(&f).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    fs::write(&f, bytes).unwrap();
    let o = memjam(&["verify"], &store);
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains(&key[..12]) && text.contains("1 corrupt"),
        "{text}"
    );
    assert!(!st.has(&key), "quarantined");
    let out = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(out.contains("ran 1, cached 2"), "{out}");
    assert_eq!(objects(&store), before);
    assert!(ok(&memjam(&["verify"], &store)).contains("0 corrupt"));
}

#[test]
fn two_processes_on_one_store_compute_each_key_once() {
    let s = Scratch::new("concurrent");
    let extra = r#"
[stage.a]
kind = "toy.slow"
params = { steps = 30, step_ms = 10 }

[stage.b]
kind = "toy.slow"
params = { steps = 30, step_ms = 10, seed = 1 }
"#;
    let text = toy(400, "", extra).replace("targets = [\"total\"]", "");
    let p = s.write("toy.toml", &text);
    let store = s.path("store");
    let spawn = || {
        Command::new(BIN)
            .args(["run", p.to_str().unwrap(), "--store"])
            .arg(&store)
            .output()
    };
    let (o1, o2) = std::thread::scope(|sc| {
        let h1 = sc.spawn(spawn);
        let h2 = sc.spawn(spawn);
        (h1.join().unwrap().unwrap(), h2.join().unwrap().unwrap())
    });
    ok(&o1);
    ok(&o2);
    let ev = events(&store);
    let finished = runs_of(&ev, EventKind::Finished);
    assert_eq!(
        finished,
        ["a", "b", "numbers", "squares", "total"],
        "each key computed once"
    );
    // Both processes end with the same objects.
    let st = ok(&memjam(&["status", p.to_str().unwrap()], &store));
    assert_eq!(st.matches("cached").count(), 5, "{st}");
}

#[test]
fn parquet_outputs_read_back_and_open_in_pyarrow() {
    let s = Scratch::new("parquet");
    let p = s.write("toy.toml", &toy(50, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let st = Store::open(&store).unwrap();
    let key = st
        .keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == "toy.numbers")
        .unwrap();
    let path = st.object_dir(&key).join("numbers.parquet");
    let t = Table::from_parquet(&fs::read(&path).unwrap()).unwrap();
    assert_eq!(t.rows(), 50);
    assert_eq!(t.column("x").unwrap().unit, "m");
    let m = st.manifest(&key).unwrap();
    assert_eq!(m.files[0].schema[1].name, "x");
    // An independent reader: pyarrow (CI installs it; see .ci/run).
    let py = Command::new("python3")
        .arg("-c")
        .arg(
            "import sys, pyarrow.parquet as pq\n\
             t = pq.read_table(sys.argv[1])\n\
             f = t.schema.field('x')\n\
             s = pq.read_schema(sys.argv[1])\n\
             assert t.schema.metadata[b'memjam.key'] == s.metadata[b'memjam.key']\n\
             print(','.join(t.column_names), t.num_rows, f.metadata[b'unit'].decode(), \
             round(sum(t.column('x').to_pylist()), 9), t.schema.metadata[b'memjam.key'].decode())",
        )
        .arg(&path)
        .output()
        .expect("python3 runs");
    assert!(
        py.status.success(),
        "pyarrow must be installed (pip install pyarrow): {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let line = String::from_utf8_lossy(&py.stdout);
    let sum: f64 = t.get_f64("x").unwrap().iter().sum();
    assert_eq!(
        line.trim(),
        format!("i,x 50 m {} {key}", (sum * 1e9).round() / 1e9)
    );
}

#[test]
fn malformed_pipelines_get_clear_errors_and_exit_code_two() {
    let s = Scratch::new("malformed");
    let store = s.path("store");
    let good = toy(10, "", "");
    let cases: Vec<(&str, String, &str)> = vec![
        ("syntax error", "[pipeline\nname = \"x\"".into(), ":1"),
        (
            "no pipeline table",
            "[stage.a]\nkind = \"toy.numbers\"".into(),
            "pipeline",
        ),
        (
            "unknown top-level key",
            format!("{good}\n[extra]\nx = 1\n"),
            "extra",
        ),
        (
            "unknown stage kind",
            good.replace("toy.square", "toy.cube"),
            "toy.cube",
        ),
        (
            "wrong parameter type",
            good.replace("count = 10", "count = \"ten\""),
            "stage.numbers.params",
        ),
        (
            "unknown parameter",
            good.replace("seed = 7", "seed = 7, sede = 8"),
            "sede",
        ),
        (
            "impossible value",
            good.replace("count = 10", "count = 0"),
            "count = 0",
        ),
        (
            "negative where unsigned",
            good.replace("count = 10", "count = -5"),
            "stage.numbers.params",
        ),
        (
            "unknown input stage",
            good.replace("numbers = \"numbers\"", "numbers = \"numbrs\""),
            "numbrs",
        ),
        (
            "input the kind does not have",
            good.replace(
                "inputs = { values = \"squares\" }",
                "inputs = { values = \"squares\", extra = \"numbers\" }",
            ),
            "no input 'extra'",
        ),
        (
            "missing input",
            good.replace("inputs = { numbers = \"numbers\" }", ""),
            "needs input 'numbers'",
        ),
        (
            "unknown target",
            good.replace("targets = [\"total\"]", "targets = [\"totl\"]"),
            "totl",
        ),
        (
            "duplicate stage",
            format!("{good}\n[stage.total]\nkind = \"toy.sum\"\n"),
            "total",
        ),
        (
            "missing kind",
            format!("{good}\n[stage.extra]\nparams = {{}}\n"),
            "kind",
        ),
        (
            "cycle",
            r#"
[pipeline]
name = "c"
[stage.a]
kind = "toy.square"
inputs = { numbers = "b" }
[stage.b]
kind = "toy.square"
inputs = { numbers = "a" }
"#
            .into(),
            "cycle",
        ),
        (
            "self input",
            r#"
[pipeline]
name = "c"
[stage.a]
kind = "toy.square"
inputs = { numbers = "a" }
"#
            .into(),
            "own input",
        ),
        (
            "no stages",
            "[pipeline]\nname = \"empty\"\n".into(),
            "no stages",
        ),
        (
            "empty name",
            good.replace("name = \"toy\"", "name = \"\""),
            "pipeline.name",
        ),
        (
            "unknown stage field",
            good.replace("kind = \"toy.sum\"", "kind = \"toy.sum\"\nparam = {}"),
            "param",
        ),
        (
            "bad stage name",
            good.replace("[stage.total]", "[stage.\"to tal\"]")
                .replace("\"total\"]", "\"to tal\"]"),
            "letters, digits",
        ),
    ];
    assert!(cases.len() >= 15);
    for (what, text, needle) in &cases {
        let p = s.write("bad.toml", text);
        for cmd in ["run", "status", "plan"] {
            let o = memjam(&[cmd, p.to_str().unwrap()], &store);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{what} ({cmd}): {err}");
            assert!(!err.contains("panicked"), "{what}: {err}");
            assert!(
                err.contains("bad.toml"),
                "{what}: the error names the file: {err}"
            );
            assert!(
                err.contains(needle),
                "{what}: expected '{needle}' in: {err}"
            );
        }
    }
    // A missing file, and a usage error.
    let o = memjam(&["run", s.path("nope.toml").to_str().unwrap()], &store);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("nope.toml"));
    let o = memjam(&["run"], &store);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_failing_stage_is_reported_and_its_dependents_skipped() {
    let s = Scratch::new("fail");
    let p = s.write(
        "f.toml",
        r#"
[pipeline]
name = "f"

[stage.bad]
kind = "toy.fail"
params = { message = "deliberate" }

[stage.fine]
kind = "toy.numbers"
params = { count = 3, seed = 1 }
"#,
    );
    let store = s.path("store");
    let o = memjam(&["run", p.to_str().unwrap()], &store);
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("ran 1, cached 0, failed 1"), "{out}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("deliberate"));
    let st = ok(&memjam(&["status", p.to_str().unwrap()], &store));
    assert!(
        st.lines()
            .any(|l| l.starts_with("failed") && l.contains("bad")),
        "{st}"
    );
    let log = ok(&memjam(&["log", "bad"], &store));
    assert!(
        log.contains("failed") && log.contains("deliberate"),
        "{log}"
    );
    let why = ok(&memjam(&["why", p.to_str().unwrap(), "bad"], &store));
    assert!(
        why.contains("its last run failed") && why.contains("deliberate"),
        "{why}"
    );
}

#[test]
fn a_torn_event_record_is_skipped_with_a_warning() {
    let s = Scratch::new("torn");
    let p = s.write("toy.toml", &toy(20, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let dir = store.join("events");
    let f = fs::read_dir(&dir).unwrap().next().unwrap().unwrap().path();
    let mut text = fs::read_to_string(&f).unwrap();
    text.push_str("{\"t\": 1.0, \"run\": \"x\", \"se");
    fs::write(&f, text).unwrap();
    let o = memjam(&["status", p.to_str().unwrap()], &store);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("torn"));
    assert!(String::from_utf8_lossy(&o.stdout).contains("cached"));
}

#[test]
fn provenance_and_gc() {
    let s = Scratch::new("prov");
    let p = s.write("toy.toml", &toy(20, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let st = Store::open(&store).unwrap();
    let total = st
        .keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == "toy.sum")
        .unwrap();
    let file = st.object_dir(&total).join("total.json");
    let prov = ok(&memjam(&["provenance", file.to_str().unwrap()], &store));
    for needle in [
        "toy.sum",
        "values ← toy.square",
        "numbers ← toy.numbers",
        "\"count\":20",
    ] {
        assert!(prov.contains(needle), "{needle} in {prov}");
    }
    // A copy outside the store (a report's figure, a file sent on) is found by its bytes.
    let copy = s.path("sent-on.json");
    fs::copy(&file, &copy).unwrap();
    let by_content = ok(&memjam(&["provenance", copy.to_str().unwrap()], &store));
    assert!(
        by_content.contains(&format!("is total.json of object {}", &total[..12]))
            && by_content.contains("numbers ← toy.numbers"),
        "{by_content}"
    );
    fs::write(&copy, "{}").unwrap();
    let o = memjam(&["provenance", copy.to_str().unwrap()], &store);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no object of this store holds these bytes"),
        "{err}"
    );
    // After a change the old objects are unreachable from the pipeline file.
    let p = s.write("toy.toml", &toy(21, "", ""));
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let dry = ok(&memjam(&["gc", p.to_str().unwrap(), "--dry-run"], &store));
    assert!(dry.contains("3 unreachable objects (dry run)"), "{dry}");
    assert_eq!(st.keys().unwrap().len(), 6);
    // With no pipeline named, gc keeps what the recorded pipeline file (outside pipelines/)
    // reaches, and removes nothing without --yes (run where no pipelines/ folder is: the
    // repository's pipelines/toy.toml would reach the old objects too).
    let bare_gc = |extra: &[&str]| {
        Command::new(BIN)
            .arg("gc")
            .args(extra)
            .arg("--store")
            .arg(&store)
            .current_dir(s.path(""))
            .output()
            .unwrap()
    };
    let bare = ok(&bare_gc(&[]));
    assert!(
        bare.contains(&fs::canonicalize(&p).unwrap().display().to_string())
            && bare.contains("3 unreachable objects (dry run)")
            && bare.contains("pass --yes"),
        "{bare}"
    );
    assert_eq!(st.keys().unwrap().len(), 6);
    ok(&bare_gc(&["--yes"]));
    assert_eq!(st.keys().unwrap().len(), 3);
    ok(&memjam(&["gc", p.to_str().unwrap()], &store));
    assert_eq!(st.keys().unwrap().len(), 3);
    assert!(ok(&memjam(&["run", p.to_str().unwrap()], &store)).contains("cached 3"));
}

/// gc after a quarantine keeps what the pipeline reaches once the missing object is
/// recomputed (issue 30): a flipped byte in the first stage's output, `verify`, `gc`, and the
/// next run recomputes that one stage and serves the rest from the store.
#[test]
fn gc_after_a_quarantine_keeps_the_study_downstream() {
    let s = Scratch::new("gcq");
    let p = s.write("toy.toml", &toy(20, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let st = Store::open(&store).unwrap();
    let first = st
        .keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == "toy.numbers")
        .unwrap();
    let m = st.manifest(&first).unwrap();
    let f = st.object_dir(&first).join(&m.files[0].name);
    let mut bytes = fs::read(&f).unwrap();
    bytes[0] ^= 1;
    fs::write(&f, bytes).unwrap();
    assert!(!memjam(&["verify"], &store).status.success());
    let dry = ok(&memjam(&["gc", p.to_str().unwrap(), "--dry-run"], &store));
    assert!(dry.contains("0 unreachable objects (dry run)"), "{dry}");
    ok(&memjam(&["gc", p.to_str().unwrap()], &store));
    assert_eq!(st.keys().unwrap().len(), 2);
    let again = ok(&memjam(&["run", p.to_str().unwrap()], &store));
    assert!(again.contains("ran 1, cached 2"), "{again}");
}

/// Outside a terminal a run says what it is doing: a start line per stage with its place in
/// the run, timestamps, and `log` in ISO 8601; `plan` speaks json, dot and mermaid.
#[test]
fn a_run_into_a_log_file_can_be_followed_and_plans_export() {
    let s = Scratch::new("log");
    let p = s.write("toy.toml", &toy(40, "", ""));
    let store = s.path("store");
    let o = memjam(&["run", p.to_str().unwrap()], &store);
    ok(&o);
    let err = String::from_utf8_lossy(&o.stderr);
    let starts: Vec<&str> = err.lines().filter(|l| l.contains(" start   ")).collect();
    assert_eq!(starts.len(), 3, "{err}");
    assert!(starts.iter().any(|l| l.contains("stage 1 of 3")), "{err}");
    for l in err.lines() {
        assert!(
            l.starts_with("20") && l.as_bytes()[10] == b'T' && l[..20].ends_with('Z'),
            "{l}"
        );
    }
    let log = ok(&memjam(&["log"], &store));
    let first = log.lines().next().unwrap();
    assert!(
        first.len() > 24 && first.as_bytes()[10] == b'T' && &first[23..24] == "Z",
        "{first}"
    );

    let json = ok(&memjam(
        &["plan", p.to_str().unwrap(), "--format", "json"],
        &store,
    ));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["stages"].as_array().unwrap().len(), 3);
    assert!(v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["state"] == "cached"));
    let dot = ok(&memjam(
        &["plan", p.to_str().unwrap(), "--format", "dot"],
        &store,
    ));
    assert!(
        dot.starts_with("digraph") && dot.matches(" -> ").count() == 2,
        "{dot}"
    );
    let mm = ok(&memjam(
        &["plan", p.to_str().unwrap(), "--format", "mermaid"],
        &store,
    ));
    assert!(
        mm.starts_with("flowchart LR") && mm.matches(" --> ").count() == 2,
        "{mm}"
    );
    let o = memjam(&["plan", p.to_str().unwrap(), "--format", "yaml"], &store);
    assert_eq!(o.status.code(), Some(2));

    // A long stage reports its fraction and an estimate of the time left.
    let slow = s.write("slow.toml", &slow_pipeline(120, 10));
    let o = Command::new(BIN)
        .args(["run", slow.to_str().unwrap(), "--store"])
        .arg(&store)
        .env("MEMJAM_PROGRESS_SECS", "0.3")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let running: Vec<&str> = err
        .lines()
        .filter(|l| l.contains(" running chain"))
        .collect();
    assert!(running.len() >= 2, "{err}");
    assert!(
        running
            .iter()
            .all(|l| l.contains(" % after ") && l.contains("eta")),
        "{err}"
    );
}

/// Shell completions and the manual page come from the clap definition.
#[test]
fn completions_and_the_man_page_are_generated() {
    let s = Scratch::new("complete");
    let out = Command::new(BIN)
        .args(["completions", "bash"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let f = s.write("memjam.bash", &String::from_utf8_lossy(&out.stdout));
    assert!(Command::new("bash")
        .arg("-n")
        .arg(&f)
        .status()
        .unwrap()
        .success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("reproduce-all"));
    let man = Command::new(BIN).arg("man").output().unwrap();
    let text = String::from_utf8_lossy(&man.stdout);
    assert!(
        man.status.success() && text.contains(".TH memjam 1"),
        "{text}"
    );
    let bad = Command::new(BIN)
        .args(["completions", "tcsh"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// `plan` prices a scene with rate laws twice: as written, and with each law's legs uniform
/// at its floor (what the laws save); a scene without laws gets one figure.
#[test]
fn plan_shows_the_cost_with_and_without_the_rate_laws() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let s = Scratch::new("plan-laws");
    let store = s.path("store");
    let json = |f: &str| -> serde_json::Value {
        let p = root.join(f);
        serde_json::from_str(&ok(&memjam(
            &["plan", p.to_str().unwrap(), "--format", "json"],
            &store,
        )))
        .unwrap()
    };
    let with = json("quick.toml");
    let (total, without) = (
        with["particle_steps"].as_f64().unwrap(),
        with["particle_steps_without_laws"].as_f64().unwrap(),
    );
    assert!(without > 1.2 * total, "{total} vs {without}");
    assert!(json("smoke.toml")["particle_steps_without_laws"].is_null());
    let text = ok(&memjam(
        &["plan", root.join("quick.toml").to_str().unwrap()],
        &store,
    ));
    assert!(text.contains("without its rate laws"), "{text}");
}

/// A frictional stage is priced at its own contact law's throughput (measured once, with the
/// scene's material): the same work, more hours by the two calibrations' ratio; the Slurm limits follow.
#[test]
fn plan_prices_frictional_stages_at_their_own_throughput() {
    let s = Scratch::new("plan-friction");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let smoke = fs::read_to_string(root.join("smoke.toml")).unwrap();
    let frictional = smoke.replace(
        "[scene]\n",
        "[scene]\nmaterial = { friction = { mu = 0.5 } }\nc0 = 5.0\n",
    );
    assert_ne!(smoke, frictional);
    let (a, b) = (s.path("smoke.toml"), s.path("frictional.toml"));
    fs::write(&a, &smoke).unwrap();
    fs::write(&b, &frictional).unwrap();
    let plan = |f: &Path| -> serde_json::Value {
        let o = Command::new(BIN)
            .args(["plan", f.to_str().unwrap(), "--format", "json"])
            .arg("--store")
            .arg(s.path("store"))
            .env("MEMJAM_CACHE_DIR", s.path("cache"))
            .output()
            .unwrap();
        serde_json::from_str(&ok(&o)).unwrap()
    };
    let (hooke, fric) = (plan(&a), plan(&b));
    assert_eq!(hooke["slower_laws"].as_array().unwrap().len(), 0);
    let notes = fric["slower_laws"].as_array().unwrap();
    assert!(
        notes.len() == 1 && notes[0].as_str().unwrap().contains("hooke+friction"),
        "{notes:?}"
    );
    let ratio = fric["hours"].as_f64().unwrap() / hooke["hours"].as_f64().unwrap();
    let work = fric["particle_steps"].as_f64().unwrap() / hooke["particle_steps"].as_f64().unwrap();
    assert!((work - 1.0).abs() < 1e-9, "the same particle-steps: {work}");
    // The hours scale by the two calibrations' ratio, whatever this host measured (1.3× on
    // CI's, several times before the frictional pass was vectorised): every stage is frictional.
    let cache = fs::read_to_string(s.path("cache").join("throughput.json")).unwrap();
    let cal: serde_json::Value = serde_json::from_str(&cache).unwrap();
    let per_core = |frictional: bool| -> f64 {
        let hits: Vec<f64> = cal
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, _)| k.ends_with("| hooke+friction") == frictional)
            .map(|(_, c)| c["per_core"].as_f64().unwrap())
            .collect();
        assert_eq!(hits.len(), 1, "{cache}");
        hits[0]
    };
    let factor = per_core(false) / per_core(true);
    assert!(
        (ratio / factor - 1.0).abs() < 1e-6,
        "hours × {ratio}, calibrations' ratio {factor}"
    );
    assert!(
        factor > 1.0,
        "a frictional pair pass costs more than a frictionless one: {factor}"
    );
}

#[test]
fn a_rate_law_setting_that_does_not_exist_is_refused_before_anything_runs() {
    let s = Scratch::new("rate-law-setting");
    let store = s.path("store");
    let o = memjam(
        &[
            "bench",
            "accuracy",
            "--knob",
            "rate-law",
            "--setting",
            "agitation R=7",
        ],
        &store,
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("'agitation R=7'") && err.contains("'uniform 1e-5'"),
        "the message names the label and the settings: {err}"
    );
    // Refused before the store is even opened.
    assert!(!store.exists());
    let o = memjam(&["bench", "accuracy", "--setting", "uniform 1e-5"], &store);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--knob rate-law"));
}

/// An object whose manifest does not validate is called corrupt by `status`, `why`, `table`
/// and `catalog` (issue 30), each pointing to `verify`, not "stale", "a cache hit" or "run the
/// pipeline first".
#[test]
fn an_invalid_manifest_is_named_corrupt_everywhere() {
    let s = Scratch::new("corrupt");
    let p = s.write("toy.toml", &toy(20, "", ""));
    let store = s.path("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store));
    let st = Store::open(&store).unwrap();
    let key = st
        .keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == "toy.square")
        .unwrap();
    let mf = st.object_dir(&key).join("manifest.json");
    let text = fs::read_to_string(&mf).unwrap();
    fs::write(&mf, text.replacen("toy.square", "toy.squarx", 1)).unwrap();
    let status = ok(&memjam(&["status", p.to_str().unwrap()], &store));
    let line = status.lines().find(|l| l.contains("squares")).unwrap();
    assert!(line.contains("corrupt"), "{status}");
    let why = ok(&memjam(&["why", p.to_str().unwrap(), "squares"], &store));
    assert!(
        why.contains("invalid manifest") && why.contains("verify"),
        "{why}"
    );
    let cat = s.path("cat");
    for args in [
        vec!["table", p.to_str().unwrap(), "squares"],
        vec![
            "catalog",
            p.to_str().unwrap(),
            "--out",
            cat.to_str().unwrap(),
        ],
    ] {
        let o = memjam(&args, &store);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("corrupt") && err.contains("verify"),
            "{args:?}: {err}"
        );
    }
}
