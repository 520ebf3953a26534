//! Property tests of what users type: pipeline files and command-line values, edited by
//! proptest strategies. Each case must be accepted or rejected with a message that names
//! the file — never a panic, never a silent NaN.
//!
//! The runner's seed is fixed (the same cases on every machine and run, so a CI failure
//! replays here) and nothing is persisted; on a failure proptest shrinks the edit list to a
//! minimal one and prints it with the mutated text.

use std::path::Path;
use std::process::Command;

use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

use memjam::pipeline::plan::Plan;
use memjam::stages::Stages;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

/// Values that have broken parsers before: limits, wrong types, empty things.
const NASTY: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "0.0",
    "1",
    "2",
    "1e-300",
    "\"x\"",
    "[]",
    "{}",
    "[1, 2]",
    "true",
    "\"\"",
    "99999999999999999999",
    "0.99999",
    "1.0",
    "-0.0",
    "[0.72, 0.8, 0.8]",
    "[{ phi_max = 0.82, phi = [] }]",
];

/// Keys a user might add or misspell (scene, engine, material and relaxation keys).
const KEYS: &[&str] = &[
    "n",
    "seeds",
    "rate_tc",
    "phi_max",
    "cycles",
    "phi0",
    "phi_t",
    "dphi",
    "shear",
    "shear_rate_tc",
    "shear_amplitude",
    "shear_cycles",
    "shear_loading_only",
    "shear_seeds",
    "material",
    "engine",
    "relax",
    "profile",
    "targets",
    "percolation",
    "skin",
    "w",
    "dt_over_tc",
];

/// A TOML float for any f64, including the ones TOML spells as words.
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:e}")
    }
}

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(NASTY).prop_map(String::from),
        2 => any::<f64>().prop_map(toml_float),
        2 => (-1.0f64..2.0).prop_map(toml_float),
        1 => any::<i64>().prop_map(|x| x.to_string()),
        1 => "[ -~]{0,12}".prop_map(|s| format!("{s:?}")),
        1 => "[ -~]{0,8}",
        1 => prop::collection::vec(any::<f64>(), 0..4)
            .prop_map(|v| format!("[{}]", v.into_iter().map(toml_float).collect::<Vec<_>>().join(", "))),
        1 => prop::collection::vec(-1i64..4, 0..4).prop_map(|v| format!("{v:?}")),
    ]
}

/// One edit of a pipeline text; indices pick lines (or characters) whatever the text's length.
#[derive(Clone, Debug)]
enum Edit {
    /// The value after a line's `=` (the i-th assignment line).
    Replace(Index, String),
    /// A new `key = value` line.
    Insert(Index, String, String),
    Remove(Index),
    Duplicate(Index),
    /// The text cut at a character.
    Truncate(Index),
    /// The first `0.` of a line turned into `d.`.
    Scramble(Index, u8),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        3 => (any::<Index>(), value()).prop_map(|(i, v)| Edit::Replace(i, v)),
        2 => (
            any::<Index>(),
            prop_oneof![prop::sample::select(KEYS).prop_map(String::from), "[a-z_]{1,10}"],
            value()
        )
            .prop_map(|(i, k, v)| Edit::Insert(i, k, v)),
        1 => any::<Index>().prop_map(Edit::Remove),
        1 => any::<Index>().prop_map(Edit::Duplicate),
        1 => any::<Index>().prop_map(Edit::Truncate),
        1 => (any::<Index>(), 0u8..10).prop_map(|(i, d)| Edit::Scramble(i, d)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for e in edits {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let n = lines.len();
        match e {
            Edit::Replace(i, v) => {
                let assign: Vec<usize> = (0..n)
                    .filter(|&k| lines[k].contains('=') && !lines[k].trim_start().starts_with('#'))
                    .collect();
                if !assign.is_empty() {
                    let k = assign[i.index(assign.len())];
                    let key = lines[k]
                        .split_once('=')
                        .map(|(a, _)| a.to_string())
                        .unwrap_or_default();
                    lines[k] = format!("{key}= {v}");
                }
            }
            Edit::Insert(i, k, v) => lines.insert(i.index(n + 1), format!("{k} = {v}")),
            Edit::Remove(i) => {
                lines.remove(i.index(n));
            }
            Edit::Duplicate(i) => {
                let k = i.index(n);
                let l = lines[k].clone();
                lines.insert(k, l);
            }
            Edit::Truncate(i) => {
                let all = lines.join("\n");
                let cut = i.index(all.chars().count() + 1);
                lines = all
                    .chars()
                    .take(cut)
                    .collect::<String>()
                    .lines()
                    .map(String::from)
                    .collect();
            }
            Edit::Scramble(i, d) => {
                let k = i.index(n);
                lines[k] = lines[k].replacen("0.", &format!("{d}."), 1);
            }
        }
    }
    lines.join("\n")
}

fn runner(cases: u32, seed: u64) -> TestRunner {
    TestRunner::new(Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..Config::default()
    })
}

#[test]
fn edited_pipeline_files_parse_or_fail_clearly() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    for (k, name) in ["toy.toml", "smoke.toml", "quick.toml", "paper.toml"]
        .into_iter()
        .enumerate()
    {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        let accepted = std::cell::Cell::new(0u32);
        let rejected = std::cell::Cell::new(0u32);
        runner(600, 1 + k as u64)
            .run(&prop::collection::vec(edit(), 1..5), |edits| {
                let t = apply(&text, &edits);
                // A panic inside fails the case too: the runner catches it and shrinks.
                match Plan::parse(Path::new(name), &t, &Stages) {
                    Err(e) => {
                        let msg = e.to_string();
                        prop_assert!(
                            msg.len() > name.len() + 5,
                            "an empty error '{}' for\n{}",
                            msg,
                            t
                        );
                        prop_assert!(
                            msg.contains(name),
                            "the error does not name the file: {}\n{}",
                            msg,
                            t
                        );
                        prop_assert!(!msg.contains("panicked"), "{}", msg);
                        rejected.set(rejected.get() + 1);
                    }
                    Ok(p) => {
                        prop_assert!(!p.instances.is_empty(), "accepted with no stages:\n{}", t);
                        accepted.set(accepted.get() + 1);
                    }
                }
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        eprintln!(
            "{name}: {} accepted, {} rejected",
            accepted.get(),
            rejected.get()
        );
        // The strategies must reach both sides, or the test checks nothing.
        assert!(
            accepted.get() > 20 && rejected.get() > 200,
            "{name}: {} accepted, {} rejected of 600",
            accepted.get(),
            rejected.get()
        );
    }
}

#[derive(Clone, Debug)]
enum Line {
    Material(String, String, String, String, bool),
    Plan(Vec<Edit>, String),
    Status(Vec<Edit>),
    Constants(Vec<Edit>, String),
}

fn cli_value() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => prop::sample::select(&["-1", "0", "nan", "inf", "1e400", "abc", "", "0.5", "3", "1e-30", "--", "-0"][..]).prop_map(String::from),
        1 => any::<f64>().prop_map(|x| x.to_string()),
        1 => "[ -~]{0,6}",
    ]
}

fn line() -> impl Strategy<Value = Line> {
    let edits = || prop::collection::vec(edit(), 0..3);
    let flag = prop::sample::select(
        &[
            "--w",
            "--dt-over-tc",
            "--k",
            "--rho",
            "--gamma",
            "--r-mean",
            "--gamma-b",
        ][..],
    );
    prop_oneof![
        (flag.clone(), cli_value(), flag, cli_value(), any::<bool>())
            .prop_map(|(a, x, b, y, j)| Line::Material(a.into(), x, b.into(), y, j)),
        (edits(), cli_value()).prop_map(|(e, v)| Line::Plan(e, v)),
        edits().prop_map(Line::Status),
        (edits(), cli_value()).prop_map(|(e, v)| Line::Constants(e, v)),
    ]
}

#[test]
fn edited_command_lines_exit_cleanly() {
    let dir = std::env::temp_dir().join(format!("memjam-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let smoke =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml"))
            .unwrap();
    let store = dir.join("store").display().to_string();
    let file = dir.join("p.toml");
    let f = file.display().to_string();
    let result = runner(60, 1000).run(&line(), |l| {
        let pipeline = |e: &[Edit]| {
            std::fs::write(&file, apply(&smoke, e)).unwrap();
            f.clone()
        };
        // Cheap commands only: each either answers or rejects its input.
        let args: Vec<String> = match &l {
            Line::Material(a, x, b, y, json) => {
                let mut v = vec![
                    "material".into(),
                    a.clone(),
                    x.clone(),
                    b.clone(),
                    y.clone(),
                ];
                if *json {
                    v.push("--json".into());
                }
                v
            }
            Line::Plan(e, t) => vec![
                "plan".into(),
                pipeline(e),
                "--store".into(),
                store.clone(),
                "--throughput".into(),
                t.clone(),
            ],
            Line::Status(e) => vec![
                "status".into(),
                pipeline(e),
                "--store".into(),
                store.clone(),
            ],
            Line::Constants(e, s) => vec![
                "constants".into(),
                pipeline(e),
                "--store".into(),
                store.clone(),
                "--stage".into(),
                s.clone(),
            ],
        };
        let o = Command::new(BIN).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        prop_assert!(
            matches!(code, Some(0..=2)),
            "{:?} exited {:?}: {}",
            args,
            code,
            err
        );
        prop_assert!(!err.contains("panicked"), "{:?} panicked: {}", args, err);
        if code != Some(0) {
            prop_assert!(err.trim().len() > 10, "{:?} failed without a message", args);
        }
        let out = String::from_utf8_lossy(&o.stdout);
        prop_assert!(
            !out.contains("NaN") && !out.contains("inf s"),
            "{:?} printed {}",
            args,
            out
        );
        Ok::<(), TestCaseError>(())
    });
    let _ = std::fs::remove_dir_all(&dir);
    result.unwrap();
}

/// One byte-level edit of a stored file: replace, insert or delete at a position.
#[derive(Clone, Debug)]
enum ByteEdit {
    Set(Index, u8),
    Insert(Index, String),
    Delete(Index, usize),
}

fn byte_edit() -> impl Strategy<Value = ByteEdit> {
    prop_oneof![
        (any::<Index>(), any::<u8>()).prop_map(|(i, b)| ByteEdit::Set(i, b)),
        (
            any::<Index>(),
            prop::sample::select(vec![
                "\"", "00", "é", "..", "/", "{", "]", ",", "null", "1e999", "-1", "\n"
            ])
        )
            .prop_map(|(i, s)| ByteEdit::Insert(i, s.to_string())),
        (any::<Index>(), 1usize..40).prop_map(|(i, n)| ByteEdit::Delete(i, n)),
    ]
}

fn apply_bytes(bytes: &[u8], edits: &[ByteEdit]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for e in edits {
        if b.is_empty() {
            break;
        }
        match e {
            ByteEdit::Set(i, v) => {
                let k = i.index(b.len());
                b[k] = *v;
            }
            ByteEdit::Insert(i, s) => {
                let k = i.index(b.len());
                b.splice(k..k, s.bytes());
            }
            ByteEdit::Delete(i, n) => {
                let k = i.index(b.len());
                let end = (k + n).min(b.len());
                b.drain(k..end);
            }
        }
    }
    b
}

/// The store's readers take whatever is on disk: an edited manifest or event file is
/// refused or read, never a panic, and `verify` never calls a changed manifest clean.
#[test]
fn edited_manifests_and_event_files_never_panic_a_reader() {
    use memjam::pipeline::{events, queries, store::Store};
    let dir = std::env::temp_dir().join(format!("memjam-fuzz-store-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let toy = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/toy.toml");
    let o = Command::new(BIN)
        .arg("run")
        .arg(&toy)
        .arg("--store")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let st = Store::open(&dir).unwrap();
    let plan = Plan::load(&toy, &Stages).unwrap();
    let code_hash = |k: &str| memjam::stages::code_hash(k);
    let keys = st.keys().unwrap();
    let ev_file = std::fs::read_dir(dir.join("events"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let ev_good = std::fs::read(&ev_file).unwrap();
    let manifests: Vec<(String, Vec<u8>)> = keys
        .iter()
        .map(|k| {
            (
                k.clone(),
                std::fs::read(st.object_dir(k).join("manifest.json")).unwrap(),
            )
        })
        .collect();
    let result = runner(600, 77).run(
        &(
            any::<Index>(),
            prop::collection::vec(byte_edit(), 1..6),
            any::<bool>(),
        ),
        |(which, edits, on_events)| {
            let (key, good) = &manifests[which.index(manifests.len())];
            let path = st.object_dir(key).join("manifest.json");
            let (target, original) = if on_events {
                (ev_file.clone(), ev_good.clone())
            } else {
                (path.clone(), good.clone())
            };
            let bad = apply_bytes(&original, &edits);
            std::fs::write(&target, &bad).unwrap();
            let read = std::panic::catch_unwind(|| {
                let evs = events::read_all(&st, &mut |_| {});
                let _ = queries::status(&plan, &st, &evs, &code_hash);
                let _ = queries::why(&plan, &st, &evs, &code_hash, "total");
                for k in &keys {
                    let _ = st.manifest(k);
                    let _ = queries::provenance(&st, k);
                    let _ = st.check(k);
                }
                let _ = queries::unreachable(std::slice::from_ref(&plan), &st, &code_hash);
            });
            std::fs::write(&target, &original).unwrap();
            prop_assert!(
                read.is_ok(),
                "a reader panicked on {:?}",
                String::from_utf8_lossy(&bad)
            );
            if !on_events && bad != original {
                // Checked without moving it: `check` is what verify quarantines on.
                std::fs::write(&path, &bad).unwrap();
                let verdict = st.check(key);
                std::fs::write(&path, &original).unwrap();
                // An edit that leaves the JSON's meaning unchanged (whitespace) is harmless.
                let same = serde_json::from_slice::<serde_json::Value>(&bad).ok()
                    == serde_json::from_slice::<serde_json::Value>(&original).ok();
                prop_assert!(
                    verdict.is_some() || same,
                    "verify would call a changed manifest clean: {:?}",
                    String::from_utf8_lossy(&bad)
                );
            }
            Ok(())
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
    result.unwrap();
}
