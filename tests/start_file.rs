//! `prepare` from another tool's packing (`start = { file, format }`), through the binary as
//! a user would: a state exported as a LAMMPS data file and as extended XYZ starts the same
//! study to the same bytes, the file's content is in the key, and a file that cannot start
//! the stage is refused when the plan is made, with the reason.

use std::fs;
use std::path::Path;
use std::process::Output;

mod common;

use common::{events, ok, scratch};
use memjam::pipeline::events::EventKind;

fn memjam(args: &[&str], cwd: &Path) -> Output {
    let mut all = args.to_vec();
    all.extend(["--store", "store"]);
    common::memjam_in(cwd, &all)
}

/// The prepared state's particles (CSV) of a pipeline's prepare stage.
fn particles(dir: &Path, pipeline: &str) -> String {
    ok(memjam(
        &[
            "table",
            pipeline,
            "prepare",
            "state_particles",
            "--format",
            "csv",
        ],
        dir,
    ))
}

/// A pipeline of one prepare stage; `extra` goes into its params.
fn pipeline(dir: &Path, name: &str, extra: &str) {
    fs::write(
        dir.join(name),
        format!(
            "[pipeline]\nname = \"p\"\ntargets = [\"prepare\"]\n\n[stage.prepare]\nkind = \
             \"prepare\"\nparams = {{ n = 200, seed = 3, rate_tc = 1e-3, relax = {{ max_steps = \
             2000 }}, {extra} }}\n"
        ),
    )
    .unwrap();
}

/// The key of the last run of `stage` in the store.
fn last_key(dir: &Path, stage: &str) -> String {
    events(&dir.join("store"))
        .iter()
        .rev()
        .find(|e| e.stage == stage && matches!(e.event, EventKind::Finished | EventKind::CacheHit))
        .map(|e| e.key.clone())
        .expect("the stage ran")
}

fn runs(dir: &Path) -> usize {
    events(&dir.join("store"))
        .iter()
        .filter(|e| e.event == EventKind::Finished)
        .count()
}

/// A packing of our own at φ = 0.5 (`gas.toml`), to be exported as a user would hand it
/// over; its object key.
fn gas(dir: &Path) -> String {
    pipeline(dir, "gas.toml", "phi_t = 0.5");
    ok(memjam(&["run", "gas.toml"], dir));
    last_key(dir, "prepare")
}

#[test]
fn a_packing_from_a_lammps_or_xyz_file_starts_the_study() {
    let d = scratch("start", "formats");
    let gas = gas(&d);
    for (fmt, file) in [("lammps-data", "gas.data"), ("xyz", "gas.xyz")] {
        // By stage name, as a user would; the same bytes as by key.
        let by_name = ok(memjam(
            &[
                "export",
                "prepare",
                "--pipeline",
                "gas.toml",
                "--format",
                fmt,
            ],
            &d,
        ));
        assert_eq!(by_name, ok(memjam(&["export", &gas, "--format", fmt], &d)));
        ok(memjam(
            &["export", &gas, "--format", fmt, "--out", file],
            &d,
        ));
        pipeline(
            &d,
            &format!("from-{fmt}.toml"),
            &format!("phi_t = 0.55, start = {{ file = \"{file}\", format = \"{fmt}\" }}"),
        );
        ok(memjam(&["run", &format!("from-{fmt}.toml")], &d));
    }
    // Both files hold the same particles to the last bit: one state, whichever was read.
    let a = particles(&d, "from-lammps-data.toml");
    let b = particles(&d, "from-xyz.toml");
    assert_eq!(a.lines().count(), 201);
    assert_eq!(a, b, "the LAMMPS and XYZ files start different states");

    // The plan records the file's content hash and its φ; the compression went on from it.
    let key = last_key(&d, "prepare");
    let m: serde_json::Value = serde_json::from_slice(
        &fs::read(d.join("store/objects").join(&key).join("manifest.json")).unwrap(),
    )
    .unwrap();
    let start = &m["params"]["start"];
    let bytes = fs::read(d.join("gas.xyz")).unwrap();
    assert_eq!(start["blake3"], blake3::hash(&bytes).to_hex().to_string());
    assert!(Path::new(start["file"].as_str().unwrap()).is_absolute());
    let phi0 = start["phi"].as_f64().unwrap();
    assert!((phi0 - 0.5).abs() < 1e-9, "the file's φ {phi0}");
    let summary: serde_json::Value = serde_json::from_slice(
        &fs::read(d.join("store/objects").join(&key).join("summary.json")).unwrap(),
    )
    .unwrap();
    assert!((summary["phi"].as_f64().unwrap() - 0.55).abs() < 1e-9);

    // An unchanged file is a cache hit; an edited one (a comment added) reruns the stage,
    // to the same state (so whatever follows it stays cached).
    let before = runs(&d);
    ok(memjam(&["run", "from-lammps-data.toml"], &d));
    assert_eq!(runs(&d), before, "an unchanged start file reran the stage");
    let old = last_key(&d, "prepare");
    let mut text = fs::read_to_string(d.join("gas.data")).unwrap();
    text = text.replacen('\n', " (edited)\n", 1);
    fs::write(d.join("gas.data"), text).unwrap();
    ok(memjam(&["run", "from-lammps-data.toml"], &d));
    assert_eq!(
        runs(&d),
        before + 1,
        "an edited start file did not rerun the stage"
    );
    assert_ne!(last_key(&d, "prepare"), old);
    let c = particles(&d, "from-lammps-data.toml");
    assert_eq!(a, c);
}

#[test]
fn a_start_file_that_cannot_start_the_stage_is_refused_when_planned() {
    let d = scratch("start", "refused");
    let gas = gas(&d);
    ok(memjam(
        &[
            "export",
            &gas,
            "--format",
            "lammps-data",
            "--out",
            "gas.data",
        ],
        &d,
    ));
    let start = "start = { file = \"gas.data\", format = \"lammps-data\" }";
    let cases = [
        (
            format!("phi_t = 0.55, {start}"),
            "n = 199",
            "has 200 particles, the stage's n is 199",
        ),
        (
            "phi_t = 0.55, start = { file = \"nosuch.data\", format = \"lammps-data\" }"
                .to_string(),
            "",
            "nosuch.data",
        ),
        (
            "phi_t = 0.55, start = { file = \"gas.data\", format = \"pdb\" }".to_string(),
            "",
            "unknown start file format 'pdb'",
        ),
        (
            format!("phi_t = 0.55, material = {{ w = 1.5 }}, {start}"),
            "",
            "outside the material's",
        ),
        (
            format!("phi_t = 0.55, material = {{ rho = 2500.0 }}, {start}"),
            "",
            "the material's rho is 2500",
        ),
        (
            format!(
                "phi_t = 0.55, start = {{ file = \"gas.data\", format = \"lammps-data\", \
                 blake3 = \"{}\" }}",
                "0".repeat(64)
            ),
            "",
            "the file changed",
        ),
        (
            "phi_t = 0.55, start = { file = \"gas.data\", format = \"xyz\" }".to_string(),
            "",
            "line 1: the particle count",
        ),
    ];
    for (k, (params, n, want)) in cases.iter().enumerate() {
        let name = format!("bad{k}.toml");
        pipeline(&d, &name, params);
        if !n.is_empty() {
            // `n` is the template's: replace it.
            let t = fs::read_to_string(d.join(&name)).unwrap();
            fs::write(d.join(&name), t.replace("n = 200", n)).unwrap();
        }
        let o = memjam(&["plan", &name], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k}: {err}");
        assert!(err.contains(want), "case {k}: '{want}' not in: {err}");
    }
}

/// A start file named relative to its pipeline resolves under Slurm as at plan time (issue
/// 30): `plan --emit slurm`, then `run-key` from another folder, as a task would.
#[test]
fn a_relative_start_file_runs_in_a_slurm_task() {
    let d = scratch("start", "slurm");
    let gas = gas(&d);
    ok(memjam(
        &[
            "export",
            &gas,
            "--format",
            "lammps-data",
            "--out",
            "gas.data",
        ],
        &d,
    ));
    pipeline(
        &d,
        "valid.toml",
        "phi_t = 0.55, start = { file = \"gas.data\", format = \"lammps-data\" }",
    );
    ok(memjam(
        &["plan", "valid.toml", "--emit", "slurm", "--out", "jobs"],
        &d,
    ));
    let plans = d.join("store").join("plans");
    let id = fs::read_dir(&plans)
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().into_string().ok())
        .find_map(|n| n.strip_suffix(".json").map(str::to_string))
        .expect("a planned stage");
    let elsewhere = d.join("task-cwd");
    fs::create_dir_all(&elsewhere).unwrap();
    let store = d.join("store");
    let o = common::memjam_in(
        &elsewhere,
        &["run-key", &id, "--store", store.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The file edited after the plan: the worker names it.
    let t = fs::read_to_string(d.join("gas.data")).unwrap();
    let body = t.split_once('\n').unwrap().1;
    fs::write(d.join("gas.data"), format!("an edited title line\n{body}")).unwrap();
    fs::remove_dir_all(store.join("objects")).unwrap();
    let o = common::memjam_in(
        &elsewhere,
        &["run-key", &id, "--store", store.to_str().unwrap()],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("start file changed since the plan was emitted"),
        "{err}"
    );
}

/// A scene's `start` takes the README's `blake3` pin (issue 33), and an unknown key of the
/// scene is named as `scene`, not `scene.`.
#[test]
fn a_scene_start_can_pin_its_file_by_blake3() {
    let d = scratch("start", "pin");
    let gas = gas(&d);
    ok(memjam(
        &[
            "export",
            &gas,
            "--format",
            "lammps-data",
            "--out",
            "gas.data",
        ],
        &d,
    ));
    let hash = blake3::hash(&fs::read(d.join("gas.data")).unwrap())
        .to_hex()
        .to_string();
    let scene = |pin: &str, extra: &str| {
        format!(
            "[pipeline]\nname = \"pin\"\ntargets = [\"isotropic\"]\n\n[scene]\nn = 200\n\
             seeds = [1]\nrate_tc = 1e-3\nphi_t = 0.55\nphi_max = [0.7]\ncycles = 1\n\
             start = {{ file = \"gas.data\", format = \"lammps-data\", blake3 = \"{pin}\" }}\n{extra}"
        )
    };
    fs::write(d.join("pin.toml"), scene(&hash, "")).unwrap();
    ok(memjam(&["plan", "pin.toml"], &d));
    fs::write(d.join("pin.toml"), scene(&"0".repeat(64), "")).unwrap();
    let o = memjam(&["plan", "pin.toml"], &d);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("the file changed"));
    fs::write(d.join("pin.toml"), scene(&hash, "colour = 3\n")).unwrap();
    let o = memjam(&["plan", "pin.toml"], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("colour") && !err.contains("scene.:"), "{err}");
}
