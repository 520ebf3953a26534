//! Every way a run can fail ends the process with a summary; the store never serves bytes
//! other than those a key was made from; nothing a user types reaches a shell or leaves its
//! place. One test per failure the hostile-user review found (issue 20), each with a bound
//! on the time to exit.

use std::fs;
use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::{events, objects, scratch};
use memjam::pipeline::events::EventKind;
use memjam::pipeline::store::Store;

/// The binary under test (`MEMJAM_TEST_BIN` runs these tests against another build, e.g.
/// an older one, to show what it got wrong).
fn bin() -> String {
    std::env::var("MEMJAM_TEST_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_memjam").to_string())
}

/// What a finished process said.
struct Ended {
    status: ExitStatus,
    stdout: String,
    stderr: String,
    took: Duration,
}

impl Ended {
    fn code(&self) -> Option<i32> {
        self.status.code()
    }
}

/// Waits for `child` at most `limit`; a process still running then is killed and the test
/// fails: a run that hangs is the bug these tests exist for.
fn wait_bounded(mut child: Child, limit: Duration, what: &str) -> Ended {
    let t0 = Instant::now();
    // Drained while the child runs: a full pipe would block it.
    let drain = |r: Option<Box<dyn Read + Send>>| {
        std::thread::spawn(move || {
            let mut text = String::new();
            if let Some(mut r) = r {
                let _ = r.read_to_string(&mut text);
            }
            text
        })
    };
    let out = drain(
        child
            .stdout
            .take()
            .map(|o| Box::new(o) as Box<dyn Read + Send>),
    );
    let err = drain(
        child
            .stderr
            .take()
            .map(|e| Box::new(e) as Box<dyn Read + Send>),
    );
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return Ended {
                status,
                stdout: out.join().unwrap(),
                stderr: err.join().unwrap(),
                took: t0.elapsed(),
            };
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {limit:?} (a hang)");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn spawn(args: &[&str], store: &Path) -> Child {
    Command::new(bin())
        .args(args)
        .arg("--store")
        .arg(store)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("memjam starts")
}

fn memjam(args: &[&str], store: &Path, limit_s: u64) -> Ended {
    wait_bounded(
        spawn(args, store),
        Duration::from_secs(limit_s),
        &args.join(" "),
    )
}

fn ok(e: &Ended) -> &str {
    assert!(
        e.status.success(),
        "memjam failed ({:?}):\nstdout: {}\nstderr: {}",
        e.status,
        e.stdout,
        e.stderr
    );
    &e.stdout
}

fn signal(child: &Child, sig: &str) {
    let s = Command::new("kill")
        .args([&format!("-{sig}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(s.success());
}

/// Waits until `count` checkpoint events are in the store's log.
fn await_checkpoints(store: &Path, count: usize) {
    let t0 = Instant::now();
    while events(store)
        .iter()
        .filter(|e| e.event == EventKind::Checkpoint)
        .count()
        < count
    {
        assert!(t0.elapsed() < Duration::from_secs(30), "no checkpoints");
        std::thread::sleep(Duration::from_millis(20));
    }
}

const FAILING: &str = r#"
[pipeline]
name = "f"

[stage.bad]
kind = "toy.fail"
params = { message = "deliberate" }

[stage.after]
kind = "toy.square"
inputs = { numbers = "bad" }

[stage.later]
kind = "toy.sum"
inputs = { values = "after" }
params = { table = "squares", column = "square" }

[stage.fine]
kind = "toy.numbers"
params = { count = 3, seed = 1 }
"#;

fn toy(count: u64) -> String {
    format!(
        r#"
[pipeline]
name = "toy"

[stage.numbers]
kind = "toy.numbers"
params = {{ count = {count}, seed = 7 }}

[stage.squares]
kind = "toy.square"
inputs = {{ numbers = "numbers" }}
"#
    )
}

/// A stage that checkpoints every 10 of its steps, and a dependent.
fn slow(steps: u64, honour_stop: bool) -> String {
    let stop = if honour_stop {
        ""
    } else {
        ", honour_stop = false"
    };
    format!(
        r#"
[pipeline]
name = "slow"

[stage.chain]
kind = "toy.slow"
params = {{ steps = {steps}, step_ms = 10, checkpoint_every = 10{stop} }}

[stage.total]
kind = "toy.sum"
inputs = {{ values = "chain" }}
params = {{ table = "chain", column = "value" }}
"#
    )
}

/// Item 1: A failed stage with dependents ends the run at every --jobs, naming the failed stage
/// and each dependent not run.
#[test]
fn a_failed_stage_with_dependents_ends_the_run_at_every_jobs_count() {
    let s = scratch("rel", "fail");
    let p = s.join("f.toml");
    fs::write(&p, FAILING).unwrap();
    for jobs in ["1", "2", "4"] {
        let store = s.join(format!("store{jobs}"));
        let e = memjam(&["run", p.to_str().unwrap(), "--jobs", jobs], &store, 20);
        assert_eq!(e.code(), Some(1), "--jobs {jobs}: {}", e.stderr);
        assert!(e.took < Duration::from_secs(10), "{:?}", e.took);
        assert!(
            e.stdout.contains("ran 1, cached 0, failed 1, not run 2"),
            "{}",
            e.stdout
        );
        assert!(
            e.stderr.contains("failed   bad: toy.fail: deliberate"),
            "{}",
            e.stderr
        );
        assert!(
            e.stderr.contains("not run  after: its input bad"),
            "{}",
            e.stderr
        );
        assert!(
            e.stderr.contains("not run  later: its input after"),
            "{}",
            e.stderr
        );
    }
}

/// Item 1: SIGTERM mid-stage: a checkpoint, exit 1 within seconds, the stage and its dependent
/// named; the next run resumes to the bytes of an uninterrupted run.
#[test]
fn sigterm_mid_stage_checkpoints_ends_the_run_and_resumes_to_the_same_bytes() {
    let s = scratch("rel", "term");
    let p = s.join("slow.toml");
    fs::write(&p, slow(400, true)).unwrap();
    let store = s.join("store");
    let child = spawn(&["run", p.to_str().unwrap()], &store);
    await_checkpoints(&store, 2);
    signal(&child, "TERM");
    let e = wait_bounded(child, Duration::from_secs(10), "run after SIGTERM");
    assert_eq!(e.code(), Some(1), "{}", e.stderr);
    assert!(
        e.stderr.contains("failed   chain: interrupted"),
        "{}",
        e.stderr
    );
    assert!(e.stderr.contains("not run  total"), "{}", e.stderr);
    assert!(
        e.stderr.contains("resume from their checkpoints"),
        "{}",
        e.stderr
    );
    let st = Store::open(&store).unwrap();
    assert!(
        st.keys().unwrap().is_empty(),
        "no object from an interrupted stage"
    );
    assert_eq!(fs::read_dir(store.join("checkpoints")).unwrap().count(), 1);
    let resumed = memjam(
        &["run", p.to_str().unwrap(), "--target", "chain"],
        &store,
        60,
    );
    assert!(ok(&resumed).contains("ran 1"));
    assert!(
        resumed.stderr.contains("resumed from checkpoint"),
        "{}",
        resumed.stderr
    );
    let clean = s.join("clean");
    ok(&memjam(
        &["run", p.to_str().unwrap(), "--target", "chain"],
        &clean,
        60,
    ));
    assert_eq!(objects(&store), objects(&clean));
}

/// Item 1: SIGINT works like SIGTERM; a second signal ends a stage that does not stop at once.
#[test]
fn a_second_signal_ends_the_process_at_once() {
    let s = scratch("rel", "twice");
    let p = s.join("slow.toml");
    fs::write(&p, slow(100_000, false)).unwrap();
    let store = s.join("store");
    let child = spawn(&["run", p.to_str().unwrap()], &store);
    await_checkpoints(&store, 1);
    signal(&child, "INT");
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        fs::metadata(format!("/proc/{}", child.id())).is_ok(),
        "the stage ignores the first signal, so the process is still there"
    );
    signal(&child, "INT");
    let e = wait_bounded(child, Duration::from_secs(5), "run after two SIGINTs");
    assert_eq!(e.code(), Some(1));
}

/// Item 1: A full disk: the write error names the cause and the run ends.
#[test]
fn a_full_disk_fails_the_stage_and_ends_the_run() {
    let s = scratch("rel", "full");
    let p = s.join("toy.toml");
    fs::write(&p, toy(20_000)).unwrap();
    let store = s.join("store");
    fs::create_dir_all(&store).unwrap();
    // A 96 kB tmpfs as the store, in a mount namespace of its own (gone with the process).
    let script = format!(
        "mount -t tmpfs -o size=96k tmpfs '{st}' && exec '{bin}' run '{p}' --store '{st}'",
        st = store.display(),
        p = p.display(),
        bin = bin()
    );
    let probe = Command::new("unshare")
        .args(["-m", "sh", "-c", "mount -t tmpfs tmpfs /mnt"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        assert!(
            std::env::var_os("MEMJAM_REQUIRE_MOUNT").is_none(),
            "cannot mount a tmpfs in a mount namespace here"
        );
        eprintln!("skipped: this machine cannot mount a tmpfs in a mount namespace");
        return;
    }
    let child = Command::new("unshare")
        .args(["-m", "sh", "-c", &script])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let e = wait_bounded(child, Duration::from_secs(20), "run on a full disk");
    assert_eq!(e.code(), Some(1), "{}\n{}", e.stdout, e.stderr);
    assert!(e.stderr.contains("No space left on device"), "{}", e.stderr);
    assert!(e.stderr.contains("not run  squares"), "{}", e.stderr);
}

/// A torn checkpoint is only a lost cache of progress (issue 30): the run drops it, says so
/// once, starts the stage over and ends with the bytes of an uninterrupted run.
#[test]
fn a_torn_checkpoint_is_dropped_and_the_stage_starts_over() {
    let s = scratch("rel", "torn");
    let p = s.join("slow.toml");
    fs::write(&p, slow(400, true)).unwrap();
    let store = s.join("store");
    let child = spawn(&["run", p.to_str().unwrap()], &store);
    await_checkpoints(&store, 1);
    signal(&child, "TERM");
    wait_bounded(child, Duration::from_secs(10), "run after SIGTERM");
    let dir = fs::read_dir(store.join("checkpoints"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    let f = dir.path().join("checkpoint.bin");
    let bytes = fs::read(&f).unwrap();
    fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    let e = memjam(&["run", p.to_str().unwrap()], &store, 20);
    assert_eq!(e.code(), Some(0), "{}", e.stderr);
    assert_eq!(
        e.stderr.matches("checkpoint is unreadable").count(),
        1,
        "{}",
        e.stderr
    );
    assert!(!dir.path().exists(), "the torn checkpoint is gone");
    let clean = s.join("clean");
    let again = memjam(&["run", p.to_str().unwrap()], &clean, 20);
    assert_eq!(again.code(), Some(0), "{}", again.stderr);
    let (a, b) = (Store::open(&store).unwrap(), Store::open(&clean).unwrap());
    assert_eq!(a.keys().unwrap(), b.keys().unwrap());
    for k in a.keys().unwrap() {
        assert_eq!(
            a.manifest(&k).unwrap().content,
            b.manifest(&k).unwrap().content
        );
    }
}

/// Item 1: `run --only` on an empty store and `run-key` before its inputs exist end with the
/// reason.
#[test]
fn missing_inputs_end_the_run_with_the_reason() {
    let s = scratch("rel", "only");
    let p = s.join("toy.toml");
    fs::write(&p, toy(10)).unwrap();
    let store = s.join("store");
    let e = memjam(
        &["run", p.to_str().unwrap(), "--only", "squares"],
        &store,
        20,
    );
    assert_eq!(e.code(), Some(1));
    assert!(
        e.stderr.contains("not run  numbers: not in the store"),
        "{}",
        e.stderr
    );
    assert!(e.stderr.contains("not run  squares"), "{}", e.stderr);

    let jobs = s.join("jobs");
    let emitted = memjam(
        &[
            "plan",
            p.to_str().unwrap(),
            "--emit",
            "slurm",
            "--out",
            jobs.to_str().unwrap(),
        ],
        &store,
        20,
    );
    ok(&emitted);
    let keys = fs::read_to_string(jobs.join("L1-toy_square.keys")).unwrap();
    let id = keys.lines().next().unwrap();
    let e = memjam(&["run-key", id], &store, 20);
    assert_eq!(e.code(), Some(1));
    assert!(e.stderr.contains("cannot run yet"), "{}", e.stderr);
}

/// The key of the one object of `kind`.
fn key_of_kind(store: &Path, kind: &str) -> String {
    let st = Store::open(store).unwrap();
    st.keys()
        .unwrap()
        .into_iter()
        .find(|k| st.manifest(k).unwrap().kind == kind)
        .unwrap_or_else(|| panic!("no {kind} object"))
}

/// Changes one byte of a file in place (same size).
fn flip_one_byte(path: &Path) {
    let mut b = fs::read(path).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0x01;
    fs::write(path, b).unwrap();
}

/// Changes one byte of a file in place and puts its time back: only a re-hash finds it.
fn flip_keeping_time(path: &Path) {
    let t = fs::metadata(path).unwrap().modified().unwrap();
    flip_one_byte(path);
    let f = fs::File::options().write(true).open(path).unwrap();
    f.set_modified(t).unwrap();
}

/// Item 2: A stage refuses an input whose bytes are not its manifest's (a flip the cache
/// hit's stat cannot see): with --only it stores nothing and says why; otherwise the input
/// is quarantined, recomputed, and the stage's output is the reference's.
#[test]
fn a_corrupt_input_is_never_computed_on() {
    let s = scratch("rel", "poison");
    let p = s.join("toy.toml");
    fs::write(&p, toy(50)).unwrap();
    let store = s.join("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    let reference = objects(&store);
    let numbers = key_of_kind(&store, "toy.numbers");
    let file = store.join("objects").join(&numbers).join("numbers.parquet");

    flip_keeping_time(&file);
    let e = memjam(
        &[
            "run",
            p.to_str().unwrap(),
            "--force",
            "squares",
            "--only",
            "squares",
        ],
        &store,
        30,
    );
    assert_eq!(e.code(), Some(1), "{}", e.stderr);
    assert!(e.stderr.contains("corrupt"), "{}", e.stderr);
    let st = Store::open(&store).unwrap();
    assert!(!st.has(&numbers), "the corrupt input went to quarantine");
    let squares: Vec<_> = objects(&store)
        .into_iter()
        .filter(|o| o.1 == "toy.square")
        .collect();
    let want: Vec<_> = reference
        .iter()
        .filter(|o| o.1 == "toy.square")
        .cloned()
        .collect();
    assert_eq!(squares, want, "the output under the key is the reference's");

    // Without --only: the input is recomputed, then the stage runs on good bytes.
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    flip_keeping_time(&file);
    let e = memjam(
        &["run", p.to_str().unwrap(), "--force", "squares"],
        &store,
        30,
    );
    ok(&e);
    assert!(
        e.stderr.contains("quarantined; recomputing it first"),
        "{}",
        e.stderr
    );
    assert_eq!(objects(&store), reference);
    ok(&memjam(&["verify"], &store, 30));
}

/// Item 9: a cache hit is checked by size and time against its manifest. A file edited in
/// place (same size, new time) is re-hashed, quarantined and recomputed; one only touched is
/// re-hashed and served; `run --verify` re-hashes every hit, so a flip whose time was put back
/// is found too.
#[test]
fn a_cache_hit_edited_in_place_is_rehashed_before_it_is_served() {
    let s = scratch("rel", "mtime");
    let p = s.join("toy.toml");
    fs::write(&p, toy(40)).unwrap();
    let store = s.join("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    let reference = objects(&store);
    let numbers = key_of_kind(&store, "toy.numbers");
    let file = store.join("objects").join(&numbers).join("numbers.parquet");
    let committed = fs::metadata(&file).unwrap().modified().unwrap();

    flip_one_byte(&file);
    let e = memjam(&["run", p.to_str().unwrap()], &store, 30);
    ok(&e);
    assert!(
        e.stderr.contains("modified since it was committed") && e.stderr.contains("quarantined"),
        "{}",
        e.stderr
    );
    assert_eq!(objects(&store), reference, "recomputed to the same bytes");

    // Touched, bytes unchanged: re-hashed and served.
    let file = store.join("objects").join(&numbers).join("numbers.parquet");
    let f = fs::File::options().write(true).open(&file).unwrap();
    f.set_modified(committed + std::time::Duration::from_secs(7))
        .unwrap();
    drop(f);
    let e = memjam(&["run", p.to_str().unwrap()], &store, 30);
    assert!(ok(&e).contains("ran 0"), "{}", e.stdout);
    assert!(!e.stderr.contains("quarantined"), "{}", e.stderr);

    // A flip with its time put back passes the stat; --verify re-hashes it.
    let committed = fs::metadata(&file).unwrap().modified().unwrap();
    flip_keeping_time(&file);
    let f = fs::File::options().write(true).open(&file).unwrap();
    f.set_modified(committed).unwrap();
    drop(f);
    let e = memjam(&["run", p.to_str().unwrap(), "--verify"], &store, 30);
    ok(&e);
    assert!(e.stderr.contains("quarantined"), "{}", e.stderr);
    assert_eq!(objects(&store), reference);
    ok(&memjam(&["verify"], &store, 30));
}

/// Item 3: An object folder without its manifest is found by verify and replaced by a run.
#[test]
fn a_deleted_manifest_is_found_and_the_object_recomputed() {
    let s = scratch("rel", "manifest");
    let p = s.join("toy.toml");
    fs::write(&p, toy(30)).unwrap();
    let store = s.join("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    let reference = objects(&store);
    let numbers = key_of_kind(&store, "toy.numbers");
    fs::remove_file(store.join("objects").join(&numbers).join("manifest.json")).unwrap();
    let e = memjam(&["verify"], &store, 30);
    assert_eq!(e.code(), Some(1));
    assert!(e.stdout.contains("no manifest.json"), "{}", e.stdout);
    assert!(e.stdout.contains("1 corrupt"), "{}", e.stdout);
    // And when a run meets such a folder before verify does.
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    fs::remove_file(store.join("objects").join(&numbers).join("manifest.json")).unwrap();
    let e = memjam(&["run", p.to_str().unwrap()], &store, 30);
    assert!(ok(&e).contains("ran 1, cached 1"), "{}", e.stdout);
    assert_eq!(objects(&store), reference);
}

/// Item 4: Hostile manifests: every reader refuses them with a message, none panics.
#[test]
fn hostile_manifests_are_refused_not_panicked_on() {
    let s = scratch("rel", "hostile");
    let p = s.join("toy.toml");
    fs::write(&p, toy(5)).unwrap();
    let store = s.join("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    let numbers = key_of_kind(&store, "toy.numbers");
    let path = store.join("objects").join(&numbers).join("manifest.json");
    let good = fs::read_to_string(&path).unwrap();
    let m: serde_json::Value = serde_json::from_str(&good).unwrap();
    let blake = m["files"][0]["blake3"].as_str().unwrap().to_string();
    let edits = [
        good.replace(&blake, "00"),
        good.replace(&blake, "é"),
        good.replace("numbers.parquet", "../../../../etc/passwd"),
        good.replace(&numbers, "x"),
        "{}".to_string(),
        "\u{0}\u{1}".to_string(),
    ];
    for bad in &edits {
        fs::write(&path, bad).unwrap();
        for args in [
            vec!["provenance", &numbers[..12]],
            vec!["export", &numbers[..12]],
            vec!["status", p.to_str().unwrap()],
            vec!["log"],
        ] {
            let e = memjam(&args, &store, 20);
            assert_ne!(
                e.code(),
                Some(101),
                "{args:?} panicked on {bad:?}: {}",
                e.stderr
            );
            assert!(!e.stderr.contains("panicked"), "{args:?}: {}", e.stderr);
        }
        let e = memjam(&["verify"], &store, 20);
        assert_eq!(e.code(), Some(1), "verify must find {bad:?}: {}", e.stdout);
        ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
        fs::write(&path, &good).unwrap();
        // The object was quarantined and recomputed: it is whole again.
        ok(&memjam(&["verify"], &store, 20));
    }
}

/// Item 5: --state names one of the object's states and nothing else.
#[test]
fn export_reads_only_the_objects_own_states() {
    let s = scratch("rel", "export");
    let store = s.join("store");
    ok(&memjam(
        &[
            "run",
            common::smoke().to_str().unwrap(),
            "--only",
            "prepare@s1",
        ],
        &store,
        120,
    ));
    let key = key_of_kind(&store, "prepare");
    let outside = s.join("outside");
    fs::create_dir_all(&outside).unwrap();
    fs::copy(
        store.join("objects").join(&key).join("state.json"),
        outside.join("state.json"),
    )
    .unwrap();
    for state in [
        "../../../outside/state",
        "/etc/passwd",
        "../state",
        "state.json",
        "",
    ] {
        let e = memjam(&["export", &key[..12], "--state", state], &store, 20);
        assert_eq!(e.code(), Some(2), "--state {state:?}: {}", e.stderr);
        assert!(
            e.stderr.contains("has no state of that name"),
            "{}",
            e.stderr
        );
    }
    let e = memjam(&["export", &key[..12], "--format", "xyz"], &store, 20);
    assert!(ok(&e).lines().count() > 300);
}

/// Item 6: Nothing a user types reaches the generated scripts as a line of its own.
#[test]
fn slurm_values_are_validated_and_paths_quoted() {
    let s = scratch("rel", "slurm");
    let p = s.join("toy.toml");
    fs::write(&p, toy(5)).unwrap();
    let store = s.join("store");
    let out = s.join("jobs with space");
    let flag = |f: &str, v: &str| {
        memjam(
            &[
                "plan",
                p.to_str().unwrap(),
                "--emit",
                "slurm",
                "--out",
                out.to_str().unwrap(),
                f,
                v,
            ],
            &store,
            20,
        )
    };
    for bad in ["debug\ntouch /tmp/memjam-pwned", "a b", "x;y", "$(id)"] {
        for f in ["--partition", "--account"] {
            let e = flag(f, bad);
            assert_eq!(e.code(), Some(2), "{f} {bad:?}");
            assert!(e.stderr.contains("Slurm names use"), "{}", e.stderr);
        }
    }
    ok(&flag("--partition", "debug"));
    let submit = fs::read_to_string(out.join("submit.sh")).unwrap();
    assert!(submit.contains("--output=\"$PWD/logs/"), "{submit}");
    let n = bash_n(&out.join("submit.sh"));
    assert!(n, "submit.sh parses");
    for e in fs::read_dir(&out).unwrap().flatten() {
        let text = fs::read_to_string(e.path()).unwrap_or_default();
        if e.path().extension().is_some_and(|x| x == "sbatch") {
            assert!(bash_n(&e.path()));
            assert!(
                text.lines().all(|l| !l.starts_with("#SBATCH --output")),
                "{text}"
            );
        }
    }
    let pct = s.join("jobs%A");
    let e = memjam(
        &[
            "plan",
            p.to_str().unwrap(),
            "--emit",
            "slurm",
            "--out",
            pct.to_str().unwrap(),
        ],
        &store,
        20,
    );
    assert_eq!(e.code(), Some(2));
}

fn bash_n(p: &Path) -> bool {
    Command::new("bash")
        .arg("-n")
        .arg(p)
        .status()
        .unwrap()
        .success()
}

/// Item 7: Resource limits at plan time, with the estimate; planning linear in the file's size.
#[test]
fn impossible_sizes_are_refused_at_plan_time_and_planning_is_linear() {
    let s = scratch("rel", "limits");
    let store = s.join("store");
    let scene = |extra: &str| {
        format!(
            "[pipeline]\nname = \"big\"\n[scene]\nrate_tc = 1e-4\nphi_max = [0.8]\ncycles = 1\n{extra}\n"
        )
    };
    for (extra, says) in [
        ("n = 1000000000000\nseeds = [1]", "GB of memory"),
        ("n = 100000000\nseeds = [1]", "GB of memory"),
        (
            &format!(
                "n = 100\nseeds = [{}]",
                (1..=40_000)
                    .map(|k| k.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            "stages; at most",
        ),
    ] {
        let p = s.join("big.toml");
        fs::write(&p, scene(extra)).unwrap();
        let e = memjam(&["plan", p.to_str().unwrap()], &store, 30);
        assert_eq!(e.code(), Some(2), "{}", e.stderr);
        assert!(e.stderr.contains(says), "{}", e.stderr);
    }
    // Explicit stages: 4× the stages may take at most ~8× the time (quadratic would be 16×).
    let explicit = |n: usize| {
        let mut t = String::from("[pipeline]\nname = \"many\"\n");
        for k in 0..n {
            t.push_str(&format!(
                "[stage.n{k}]\nkind = \"toy.numbers\"\nparams = {{ count = 2, seed = {k} }}\n"
            ));
        }
        let p = s.join(format!("many{n}.toml"));
        fs::write(&p, t).unwrap();
        let t0 = Instant::now();
        let e = memjam(&["plan", p.to_str().unwrap()], &store, 120);
        ok(&e);
        t0.elapsed().as_secs_f64()
    };
    let (small, large) = (explicit(5_000), explicit(20_000));
    assert!(
        large < 8.0 * small.max(0.05),
        "5k stages {small:.2} s, 20k stages {large:.2} s"
    );
    // A long line is quoted cut short.
    let p = s.join("long.toml");
    fs::write(
        &p,
        format!(
            "[pipeline]\nname = \"x\"\nbad = \"{}\" x\n",
            "a".repeat(400_000)
        ),
    )
    .unwrap();
    let e = memjam(&["plan", p.to_str().unwrap()], &store, 20);
    assert_eq!(e.code(), Some(2));
    assert!(e.stderr.len() < 2_000, "{} bytes of error", e.stderr.len());
}

/// Item 8: What cannot produce a result is refused by plan, with the reason.
#[test]
fn inputs_that_cannot_work_are_refused_at_plan_time() {
    let s = scratch("rel", "nowork");
    let store = s.join("store");
    for (extra, says) in [
        ("phi_max = [0.64]", "not above the prepared φ_t"),
        ("phi_max = [0.6]", "not above the prepared φ_t"),
        (
            "phi_max = [0.8]\nshear = [{ phi_max = 0.8, phi = [0.1] }]",
            "shear state φ = 0.1",
        ),
        (
            "phi_max = [0.8]\nshear = [{ phi_max = 0.8, phi = [0.85] }]",
            "shear state φ = 0.85",
        ),
    ] {
        let p = s.join("x.toml");
        fs::write(
            &p,
            format!("[pipeline]\nname = \"x\"\n[scene]\nn = 100\nseeds = [1]\nrate_tc = 1e-4\ncycles = 1\n{extra}\n"),
        )
        .unwrap();
        let e = memjam(&["plan", p.to_str().unwrap()], &store, 20);
        assert_eq!(e.code(), Some(2), "{extra}: {}", e.stderr);
        assert!(e.stderr.contains(says), "{}", e.stderr);
    }
}

/// Item 9: Two pipelines in one store: a stage name of one says nothing about the other's.
#[test]
fn two_pipelines_share_a_store_without_mixing_their_stage_names() {
    let s = scratch("rel", "two");
    let store = s.join("store");
    let a = s.join("a.toml");
    let b = s.join("b.toml");
    fs::write(&a, toy(10)).unwrap();
    fs::write(&b, toy(11).replace("name = \"toy\"", "name = \"other\"")).unwrap();
    ok(&memjam(&["run", a.to_str().unwrap()], &store, 30));
    let st = memjam(&["status", b.to_str().unwrap()], &store, 20);
    assert!(
        ok(&st).lines().all(|l| l.starts_with("missing")),
        "b has run nothing: {}",
        st.stdout
    );
    let why = memjam(&["why", b.to_str().unwrap(), "numbers"], &store, 20);
    assert!(ok(&why).contains("never run"), "{}", why.stdout);
    ok(&memjam(&["run", b.to_str().unwrap()], &store, 30));
    for p in [&a, &b] {
        let st = memjam(&["status", p.to_str().unwrap()], &store, 20);
        assert!(
            ok(&st).lines().all(|l| l.starts_with("cached")),
            "{}",
            st.stdout
        );
    }
    // An edit of a makes its stage stale in a, and only there.
    fs::write(&a, toy(12)).unwrap();
    let st = memjam(&["status", a.to_str().unwrap()], &store, 20);
    assert!(ok(&st).contains("stale    numbers"), "{}", st.stdout);
    let st = memjam(&["status", b.to_str().unwrap()], &store, 20);
    assert!(
        ok(&st).lines().all(|l| l.starts_with("cached")),
        "{}",
        st.stdout
    );
}

/// Item 10: What a killed process left in tmp/ is removed by the next run (and by gc).
#[test]
fn leftovers_of_a_killed_run_are_removed() {
    let s = scratch("rel", "tmp");
    let p = s.join("toy.toml");
    fs::write(&p, toy(10)).unwrap();
    let store = s.join("store");
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    // A dead process of this host (pid 2^22 + 1 is above Linux's pid_max), and one alive.
    let st = Store::open(&store).unwrap();
    let tag = &blake3::hash(memjam::pipeline::store::host().as_bytes()).to_hex()[..8];
    let dead = format!("{}.4194305-{tag}.abcdef012345", "a".repeat(64));
    let alive = format!(
        "{}.{}-{tag}.abcdef012345",
        "b".repeat(64),
        std::process::id()
    );
    for d in [&dead, &alive] {
        fs::create_dir_all(st.root.join("tmp").join(d)).unwrap();
        fs::write(st.root.join("tmp").join(d).join("x.parquet"), b"half").unwrap();
    }
    let e = memjam(&["gc", p.to_str().unwrap(), "--dry-run"], &store, 20);
    assert!(
        ok(&e).contains(&format!("would remove tmp/{dead}")),
        "{}",
        e.stdout
    );
    assert!(st.root.join("tmp").join(&dead).exists());
    ok(&memjam(&["run", p.to_str().unwrap()], &store, 30));
    assert!(
        !st.root.join("tmp").join(&dead).exists(),
        "the run removed it"
    );
    assert!(
        st.root.join("tmp").join(&alive).exists(),
        "a live process's is kept"
    );
}
