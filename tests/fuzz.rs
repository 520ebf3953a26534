//! Mutation fuzzing of what users type: pipeline files and command-line values. Each case
//! must be accepted or rejected with a message — never a panic, never a silent NaN.
//!
//! A deterministic mutator (our platform-independent RNG, fixed seeds) rather than a fuzzing
//! crate: thousands of cases run in seconds inside `cargo test`, and a failure names the
//! seed and the mutated text, so it replays exactly.

use std::path::Path;
use std::process::Command;

use memjam::dem::rng::Rng;
use memjam::pipeline::plan::Plan;
use memjam::stages::Stages;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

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
];

/// One random edit of a pipeline text.
fn mutate(text: &str, rng: &mut Rng) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let pick = |rng: &mut Rng, n: usize| rng.below(n.max(1) as u64) as usize;
    match rng.below(7) {
        // Replace a value after `=` with something nasty.
        0..=2 => {
            let candidates: Vec<usize> = (0..lines.len())
                .filter(|&i| lines[i].contains('=') && !lines[i].trim_start().starts_with('#'))
                .collect();
            if let Some(&i) = candidates.get(pick(rng, candidates.len())) {
                let (k, _) = lines[i].split_once('=').unwrap();
                lines[i] = format!("{k}= {}", NASTY[pick(rng, NASTY.len())]);
            }
        }
        3 => {
            let i = pick(rng, lines.len());
            lines.remove(i.min(lines.len().saturating_sub(1)));
        }
        4 => {
            let i = pick(rng, lines.len());
            let l = lines.get(i).cloned().unwrap_or_default();
            lines.insert(i, l);
        }
        5 => {
            // Truncate at a random character.
            let all = lines.join("\n");
            let cut = pick(rng, all.chars().count());
            return all.chars().take(cut).collect();
        }
        _ => {
            // Scramble a number inside a line.
            let i = pick(rng, lines.len());
            if let Some(l) = lines.get_mut(i) {
                *l = l.replace("0.", &format!("{}.", pick(rng, 3)));
            }
        }
    }
    lines.join("\n")
}

#[test]
fn mutated_pipeline_files_parse_or_fail_clearly() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines");
    let mut cases = 0;
    for name in ["toy.toml", "smoke.toml", "quick.toml", "paper.toml"] {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        for seed in 0..600u64 {
            let mut rng = Rng::from_seed(seed);
            let mut t = text.clone();
            for _ in 0..=rng.below(3) {
                t = mutate(&t, &mut rng);
            }
            let r = std::panic::catch_unwind(|| {
                Plan::parse(Path::new(name), &t, &Stages).map(|p| p.instances.len())
            });
            match r {
                Err(_) => panic!("{name}, seed {seed}: parsing panicked on\n{t}"),
                Ok(Err(e)) => {
                    let msg = e.to_string();
                    assert!(
                        msg.len() > name.len() + 5,
                        "{name}, seed {seed}: an empty error '{msg}' for\n{t}"
                    );
                    assert!(
                        msg.contains(name),
                        "{name}, seed {seed}: the error does not name the file: {msg}"
                    );
                }
                Ok(Ok(n)) => assert!(n > 0, "{name}, seed {seed}: accepted with no stages"),
            }
            cases += 1;
        }
    }
    assert_eq!(cases, 2400);
}

#[test]
fn mutated_command_lines_exit_cleanly() {
    let dir = std::env::temp_dir().join(format!("memjam-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let smoke =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/smoke.toml"))
            .unwrap();
    let values = [
        "-1", "0", "nan", "inf", "1e400", "abc", "", "0.5", "3", "1e-30", "--", "-0",
    ];
    for seed in 0..60u64 {
        let mut rng = Rng::from_seed(1000 + seed);
        let v = |rng: &mut Rng| values[rng.below(values.len() as u64) as usize].to_string();
        let file = dir.join(format!("p{seed}.toml"));
        std::fs::write(&file, mutate(&smoke, &mut rng)).unwrap();
        let f = file.display().to_string();
        let store = dir.join("store").display().to_string();
        // Cheap commands only: each either answers or rejects its input.
        let args: Vec<String> = match rng.below(5) {
            0 => vec![
                "material".into(),
                "--w".into(),
                v(&mut rng),
                "--dt-over-tc".into(),
                v(&mut rng),
            ],
            1 => vec![
                "material".into(),
                "--k".into(),
                v(&mut rng),
                "--rho".into(),
                v(&mut rng),
                "--json".into(),
            ],
            2 => vec![
                "plan".into(),
                f,
                "--store".into(),
                store,
                "--throughput".into(),
                v(&mut rng),
            ],
            3 => vec!["status".into(), f, "--store".into(), store],
            _ => vec![
                "constants".into(),
                f,
                "--store".into(),
                store,
                "--stage".into(),
                v(&mut rng),
            ],
        };
        let o = Command::new(BIN).args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        assert!(
            matches!(code, Some(0..=2)),
            "seed {seed}: {args:?} exited {code:?}: {err}"
        );
        assert!(
            !err.contains("panicked"),
            "seed {seed}: {args:?} panicked: {err}"
        );
        if code != Some(0) {
            assert!(
                err.trim().len() > 10,
                "seed {seed}: {args:?} failed without a message"
            );
        }
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            !out.contains("NaN") && !out.contains("inf s"),
            "seed {seed}: {args:?} printed {out}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
