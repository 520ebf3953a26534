//! The pipeline on a real Slurm (single node on localhost, started by
//! tests/slurm/start-cluster.sh): the emitted job arrays reproduce a local run byte for byte,
//! a cancelled task resumes from its checkpoint when resubmitted, and two workers on one key
//! compute it once.
//!
//! Needs Debian's slurm-wlm and munge and root. `.ci/run` installs them and sets
//! MEMJAM_REQUIRE_SLURM, which turns a missing or broken Slurm into a failure; elsewhere the
//! test says loudly that it did not run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{events, object_diff, objects, scratch, smoke};
use memjam::pipeline::events::EventKind;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

/// Starts the cluster; its SLURM_CONF, or why it could not.
fn cluster() -> Result<PathBuf, String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/slurm/start-cluster.sh");
    let o = Command::new("bash")
        .arg(&script)
        .arg(std::env::temp_dir().join("memjam-slurm"))
        .output()
        .map_err(|e| format!("bash {}: {e}", script.display()))?;
    if !o.status.success() {
        return Err(format!(
            "{} failed:\n{}{}",
            script.display(),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
}

fn slurm(conf: &Path, prog: &str, args: &[&str]) -> String {
    let o = Command::new(prog)
        .args(args)
        .env("SLURM_CONF", conf)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{prog} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `memjam plan --emit slurm` into `out`, then submit.sh; the submitted job ids.
fn submit(conf: &Path, store: &Path, out: &Path, env: &[(&str, &str)]) -> Vec<String> {
    let o = Command::new(BIN)
        .args([
            "plan",
            "--emit",
            "slurm",
            "--max-parallel",
            "2",
            "--cpus-per-task",
            "1",
        ])
        .arg(smoke())
        .arg("--out")
        .arg(out)
        .arg("--store")
        .arg(store)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "emit: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let mut cmd = Command::new("bash");
    cmd.arg(out.join("submit.sh")).env("SLURM_CONF", conf);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = cmd.output().unwrap();
    assert!(
        o.status.success(),
        "submit.sh: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| l.rsplit("job ").next().map(|j| j.trim().to_string()))
        .collect()
}

/// Waits until none of `jobs` is queued or running.
fn wait(conf: &Path, jobs: &[String], limit: Duration) {
    let t0 = Instant::now();
    loop {
        let q = slurm(
            conf,
            "squeue",
            &["-h", "-o", "%A %T %r", "-j", &jobs.join(",")],
        );
        if q.trim().is_empty() {
            return;
        }
        // A dependency that can never be met would wait forever: fail instead.
        assert!(!q.contains("DependencyNeverSatisfied"), "{q}");
        assert!(
            t0.elapsed() < limit,
            "jobs still queued after {limit:?}:\n{q}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn states(conf: &Path, jobs: &[String]) -> Vec<String> {
    jobs.iter()
        .flat_map(|j| {
            slurm(conf, "scontrol", &["show", "job", j])
                .split_whitespace()
                .filter_map(|w| w.strip_prefix("JobState=").map(String::from))
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn the_smoke_pipeline_on_slurm() {
    let conf = match cluster() {
        Ok(c) => c,
        Err(why) => {
            assert!(
                std::env::var_os("MEMJAM_REQUIRE_SLURM").is_none(),
                "MEMJAM_REQUIRE_SLURM is set but Slurm did not start: {why}"
            );
            eprintln!("warning: the Slurm test did not run: {why}");
            return;
        }
    };
    let local = common::smoke_reference();

    // 1. The emitted arrays, level after level: the same keys and bytes as a local run.
    let store = scratch("slurm", "store");
    let out = scratch("slurm", "jobs");
    let jobs = submit(&conf, &store, &out, &[]);
    assert!(jobs.len() >= 8, "{jobs:?}");
    wait(&conf, &jobs, Duration::from_secs(900));
    let st = states(&conf, &jobs);
    assert!(
        !st.is_empty() && st.iter().all(|s| s == "COMPLETED"),
        "{st:?}"
    );
    let diff = object_diff(&objects(&local), &objects(&store));
    assert!(diff.is_empty(), "Slurm and local runs differ: {diff:?}");
    // Every task wrote its own event file (no two processes append to one).
    let files = std::fs::read_dir(store.join("events")).unwrap().count();
    assert!(files >= 20, "{files} event files");
    let status = Command::new(BIN)
        .arg("status")
        .arg(smoke())
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert_eq!(
        text.lines().filter(|l| l.starts_with("cached")).count(),
        20,
        "{text}"
    );

    // 2. scancel a shear task midway, resubmit: it resumes from its checkpoint and ends with
    // the same bytes.
    let store = scratch("slurm", "cancel");
    let out = scratch("slurm", "cancel-jobs");
    let jobs = submit(&conf, &store, &out, &[("MEMJAM_CHECKPOINT_SECS", "0.2")]);
    let t0 = Instant::now();
    loop {
        let n = events(&store)
            .iter()
            .filter(|e| e.event == EventKind::Checkpoint && e.stage.starts_with("shear@"))
            .count();
        if n >= 3 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "no shear checkpoints"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    slurm(
        &conf,
        "scancel",
        &jobs.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    wait(&conf, &jobs, Duration::from_secs(120));
    let interrupted = events(&store)
        .iter()
        .filter(|e| {
            e.event == EventKind::Failed
                && e.error
                    .as_deref()
                    .is_some_and(|m| m.contains("interrupted"))
        })
        .count();
    assert!(
        interrupted >= 1,
        "no stage recorded the SIGTERM as an interruption"
    );
    let before = events(&store).len();
    let jobs = submit(&conf, &store, &out, &[]);
    wait(&conf, &jobs, Duration::from_secs(900));
    let after: Vec<_> = events(&store).into_iter().skip(before).collect();
    assert!(
        after.iter().any(|e| e.event == EventKind::Started
            && e.resumed == Some(true)
            && e.stage.starts_with("shear@")),
        "no shear stage resumed from its checkpoint"
    );
    let diff = object_diff(&objects(&local), &objects(&store));
    assert!(diff.is_empty(), "the resumed Slurm run differs: {diff:?}");

    // 3. Two workers on one planned key at once: one computes, the other takes the hit.
    let store = scratch("slurm", "race");
    let out = scratch("slurm", "race-jobs");
    let o = Command::new(BIN)
        .args(["plan", "--emit", "slurm"])
        .arg(smoke())
        .arg("--out")
        .arg(&*out)
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    assert!(o.status.success());
    let id = std::fs::read_to_string(out.join("L0-prepare.keys"))
        .unwrap()
        .trim()
        .to_string();
    let spawn = || {
        Command::new(BIN)
            .args(["run-key", &id, "--store"])
            .arg(&*store)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let (a, b) = (spawn(), spawn());
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    assert!(a.status.success() && b.status.success());
    let said = [
        String::from_utf8_lossy(&a.stdout).into_owned(),
        String::from_utf8_lossy(&b.stdout).into_owned(),
    ];
    assert_eq!(
        said.iter()
            .filter(|s| s.contains("ran 1, cached 0"))
            .count(),
        1,
        "{said:?}"
    );
    assert_eq!(
        said.iter()
            .filter(|s| s.contains("ran 0, cached 1"))
            .count(),
        1,
        "{said:?}"
    );
    let ev = events(&store);
    assert_eq!(
        ev.iter().filter(|e| e.event == EventKind::Finished).count(),
        1
    );
    // A planned id that does not exist is a clear error.
    let o = Command::new(BIN)
        .args(["run-key", "ffff0000", "--store"])
        .arg(&*store)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no planned stage 'ffff0000'"));
}
