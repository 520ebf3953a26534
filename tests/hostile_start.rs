//! Start files and Slurm numbers as a hostile user hands them over (issue 30): every one is
//! refused when the plan is made (exit 2, the reason named, no panic, no hang, no store
//! created), never hours later in a stage.

use std::fs;
use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

mod common;

use common::scratch;

fn memjam(args: &[&str], cwd: &Path) -> Output {
    let mut all = args.to_vec();
    all.extend(["--store", "store"]);
    common::memjam_in(cwd, &all)
}

/// A one-stage prepare pipeline starting from `file` in `format`.
fn pipeline(dir: &Path, n: usize, file: &str, format: &str) {
    fs::write(
        dir.join("p.toml"),
        format!(
            "[pipeline]\nname = \"p\"\ntargets = [\"prepare\"]\n\n[stage.prepare]\nkind = \
             \"prepare\"\nparams = {{ n = {n}, seed = 3, rate_tc = 1e-3, phi_t = 0.55, relax = \
             {{ max_steps = 2000 }}, start = {{ file = \"{file}\", format = \"{format}\" }} }}\n"
        ),
    )
    .unwrap();
}

fn refused(dir: &Path, want: &str) {
    let t = Instant::now();
    let o = memjam(&["plan", "p.toml"], dir);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(want), "'{want}' not in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        t.elapsed() < Duration::from_secs(20),
        "plan took {:?}",
        t.elapsed()
    );
}

/// An extended XYZ file of the paper's material (radii in [0.5, 1.5] mm), two particles.
fn xyz(props: &str, rows: &[&str], l: f64) -> String {
    format!(
        "{}\nLattice=\"{l} 0 0 0 {l} 0 0 0 {l}\" Properties={props}\n{}\n",
        rows.len(),
        rows.join("\n")
    )
}

#[test]
fn hostile_xyz_properties_are_refused_naming_the_line_and_the_property() {
    let d = scratch("hostile", "xyz");
    let rows = ["0.001 0.001 0.001 0.001 1", "0.004 0.004 0.004 0.001 2"];
    for (props, want) in [
        ("pos:R:3:radius:R:1:id:I:0", "property id has 0 columns"),
        (
            "pos:R:3:radius:R:1:id:I:18446744073709551615",
            "property id has 18446744073709551615 columns",
        ),
        (
            "pos:R:3:radius:R:1:id:I:2",
            "property id has 2 columns, expected 1",
        ),
    ] {
        fs::write(d.join("s.xyz"), xyz(props, &rows, 0.01)).unwrap();
        pipeline(&d, 2, "s.xyz", "xyz");
        refused(&d, "line 2");
        refused(&d, want);
    }
}

#[test]
fn a_fifo_a_device_or_a_huge_file_is_refused_without_reading_it() {
    let d = scratch("hostile", "fifo");
    let fifo = d.join("pipe.data");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    pipeline(&d, 2, "pipe.data", "lammps-data");
    refused(&d, "not a regular file");
    pipeline(&d, 2, "/dev/zero", "lammps-data");
    refused(&d, "not a regular file");
    // A 2 GB sparse file for a two-particle stage.
    let f = fs::File::create(d.join("sparse.data")).unwrap();
    f.set_len(2 << 30).unwrap();
    pipeline(&d, 2, "sparse.data", "lammps-data");
    refused(&d, "more than 2 particles can take");
    for verb in [&["status", "p.toml"][..], &["run", "p.toml"][..]] {
        let o = memjam(verb, &d);
        assert_eq!(o.status.code(), Some(2), "{verb:?}");
    }
}

#[test]
fn packings_that_cannot_start_a_stage_are_refused_when_planned() {
    let d = scratch("hostile", "box");
    let props = "pos:R:3:radius:R:1:velo:R:3";
    let two = |a: &str, b: &str, l: f64| xyz(props, &[a, b], l);
    let cases = [
        (
            two(
                "0 0 0 0.001 0 0 0",
                "0.5 0.5 0.5 0.001 0 0 0",
                f64::INFINITY,
            ),
            "finite",
        ),
        (
            xyz(
                "pos:R:3:radius:R:1:velo:R:3",
                &["-1e308 0 0 0.001 0 0 0", "0.001 0.001 0.001 0.001 0 0 0"],
                1e307,
            ),
            "φ =",
        ),
        (
            two(
                "0.001 0.001 0.001 0.001 0 0 0",
                "0.003 0.003 0.003 0.001 0 0 0",
                0.004,
            ),
            "interaction range",
        ),
        (
            two(
                "0.004 0.004 0.004 0.001 0 0 0",
                "0.004 0.004 0.004 0.001 0 0 0",
                0.02,
            ),
            "cannot start the stage",
        ),
        (
            two(
                "0.004 0.004 0.004 0.001 1e291 0 0",
                "0.012 0.012 0.012 0.001 0 0 0",
                0.02,
            ),
            "blow up",
        ),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        fs::write(d.join("s.xyz"), text).unwrap();
        pipeline(&d, 2, "s.xyz", "xyz");
        let o = memjam(&["plan", "p.toml"], &d);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {k}: {err}");
        assert!(err.contains(want), "case {k}: '{want}' not in: {err}");
        assert!(!err.contains("inf hours"), "case {k}: {err}");
    }
}

#[test]
fn errors_quote_a_hostile_file_short_and_escaped() {
    let d = scratch("hostile", "quote");
    let long = format!(
        "root:x:0:0:root:/root:/bin/bash\u{0}\u{7}{}",
        "y".repeat(200)
    );
    let rows = [
        format!("{long} 0 0 0.001"),
        "0.004 0.004 0.004 0.001".to_string(),
    ];
    let rows: Vec<&str> = rows.iter().map(String::as_str).collect();
    fs::write(d.join("s.xyz"), xyz("pos:R:3:radius:R:1", &rows, 0.01)).unwrap();
    pipeline(&d, 2, "s.xyz", "xyz");
    let o = memjam(&["plan", "p.toml"], &d);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!err.contains('\u{0}') && !err.contains('\u{7}'), "{err:?}");
    assert!(!err.contains(&"y".repeat(30)), "{err}");
    assert!(err.contains("line 3"), "{err}");
}

#[test]
fn slurm_numbers_beyond_what_slurm_accepts_are_refused_before_the_store_exists() {
    let d = scratch("hostile", "slurm");
    fs::copy(common::smoke(), d.join("smoke.toml")).unwrap();
    for (flag, v) in [
        ("--min-minutes", "1e300"),
        ("--cpus-per-task", "18446744073709551615"),
        ("--max-parallel", "18446744073709551615"),
        ("--cpus-per-task", "0"),
    ] {
        let o = memjam(
            &[
                "plan",
                "smoke.toml",
                "--emit",
                "slurm",
                "--out",
                "jobs",
                flag,
                v,
            ],
            &d,
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {v}: {err}");
        assert!(err.contains(flag), "{err}");
        assert!(!d.join("store").exists(), "{flag}: the store was created");
        assert!(
            !d.join("jobs").exists(),
            "{flag}: the scripts folder was created"
        );
    }
}
