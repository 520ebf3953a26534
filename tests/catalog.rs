//! Tables by stage name: `memjam table` (CSV, JSON, the stored Parquet) and `memjam
//! catalog`, and the README's DuckDB and pandas snippets run as written against a catalog
//! (Python with duckdb and pandas: `.ci/run` installs them; without them the test fails,
//! saying so, unless MEMJAM_SKIP_PYDATA=1).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

use common::ok;

struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn memjam(args: &[&str], cwd: &Path) -> Output {
    common::memjam_in(cwd, args)
}

/// The README's ```python blocks of its "Tables in DuckDB" section.
fn readme_snippets() -> Vec<String> {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let section = readme
        .split("## Tables in DuckDB")
        .nth(1)
        .expect("the README has the section")
        .split("\n## ")
        .next()
        .unwrap();
    section
        .split("```python\n")
        .skip(1)
        .map(|b| b.split("```").next().unwrap().to_string())
        .collect()
}

#[test]
fn tables_by_stage_name_and_a_catalog_the_readme_queries() {
    let dir = Scratch(std::env::temp_dir().join(format!("memjam-catalog-{}", std::process::id())));
    let _ = std::fs::remove_dir_all(&dir.0);
    std::fs::create_dir_all(&dir.0).unwrap();
    let cwd = &dir.0;
    // A small scene: two seeds, one over-compression cycle each (the store is ./.memjam).
    std::fs::write(
        cwd.join("small.toml"),
        "[pipeline]\nname = \"small\"\ntargets = [\"isotropic\"]\n\n[scene]\nn = 300\n\
         seeds = [1, 2]\nrate_tc = 1e-3\nphi_max = [0.7]\ncycles = 1\n",
    )
    .unwrap();
    ok(memjam(&["run", "small.toml"], cwd));

    // One table by stage name: the error lists the stage's tables; CSV has a header and
    // empty fields for missing values; JSON nulls; Parquet the stored bytes.
    let o = memjam(&["table", "small.toml", "comp@s1@0.7"], cwd);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("series") && err.contains("name one"), "{err}");
    let o = memjam(&["table", "small.toml", "comp@s1@0.7", "nosuch"], cwd);
    assert!(String::from_utf8_lossy(&o.stderr).contains("'nosuch' is not one of them"));
    let o = memjam(&["table", "small.toml", "nostage"], cwd);
    assert_eq!(o.status.code(), Some(2));
    let csv = ok(memjam(
        &["table", "small.toml", "comp@s1@0.7", "series"],
        cwd,
    ));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert!(
        header.contains(&"phi") && header.contains(&"c_star"),
        "{header:?}"
    );
    let rows: Vec<&str> = lines.collect();
    assert!(rows.len() > 50);
    let cs = header.iter().position(|h| *h == "c_star").unwrap();
    assert!(
        rows.iter().any(|r| r.split(',').nth(cs) == Some("")),
        "an empty C* (unjammed)"
    );
    let json = ok(memjam(
        &[
            "table",
            "small.toml",
            "comp@s1@0.7",
            "series",
            "--format",
            "json",
        ],
        cwd,
    ));
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v.as_array().unwrap().len(), rows.len());
    assert!(v.as_array().unwrap().iter().any(|r| r["c_star"].is_null()));
    ok(memjam(
        &[
            "table",
            "small.toml",
            "comp@s1@0.7",
            "series",
            "--format",
            "parquet",
            "--out",
            "s.parquet",
        ],
        cwd,
    ));
    assert_eq!(&std::fs::read(cwd.join("s.parquet")).unwrap()[..4], b"PAR1");

    ok(memjam(&["catalog", "small.toml", "--out", "catalog"], cwd));
    let cat = std::fs::read_to_string(cwd.join("catalog/catalog.csv")).unwrap();
    // The parameters that tell the stages of a kind apart become partition keys: here the
    // seed (inherited from prepare); φ_max is the same for both seeds, so not a key.
    assert!(
        cat.starts_with("stage,kind,key,table,rows,path,seed"),
        "{cat}"
    );
    assert!(cat
        .lines()
        .any(|l| l.starts_with("comp@s2@0.7,overcompress,") && l.ends_with(",2")));
    assert!(cwd
        .join("catalog/overcompress/series/stage=comp@s1@0.7/seed=1/series.parquet")
        .exists());

    let python = Command::new("python3")
        .args(["-c", "import duckdb, pandas"])
        .output();
    if !python.is_ok_and(|o| o.status.success()) {
        if std::env::var("MEMJAM_SKIP_PYDATA").is_ok_and(|v| v == "1") {
            eprintln!("python3 with duckdb and pandas missing: skipped (MEMJAM_SKIP_PYDATA=1)");
            return;
        }
        panic!("python3 with duckdb and pandas is needed: pip install duckdb pandas (or MEMJAM_SKIP_PYDATA=1)");
    }
    let snippets = readme_snippets();
    assert_eq!(snippets.len(), 2, "one DuckDB and one pandas snippet");
    for code in snippets {
        let o = Command::new("python3")
            .args(["-c", &code])
            .current_dir(cwd)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{code}\nfailed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        // Both name each over-compression stage once, and each seed's count of the
        // jammed samples (NULL C* does not count).
        for stage in ["comp@s1@0.7", "comp@s2@0.7"] {
            assert_eq!(out.matches(stage).count(), 1, "{code}\n{out}");
        }
    }
}

/// `table --out` and `catalog --out` replace a symlink planted at their target instead of
/// writing through it (issue 30).
#[test]
fn outputs_replace_a_planted_symlink_instead_of_writing_through_it() {
    let d = common::scratch("catalog", "symlink");
    let p = d.join("toy.toml");
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/toy.toml"),
        &p,
    )
    .unwrap();
    let store = d.join("store");
    let run = |args: &[&str]| {
        let mut all = args.to_vec();
        all.extend(["--store", store.to_str().unwrap()]);
        common::memjam_in(&d, &all)
    };
    assert!(run(&["run", "toy.toml"]).status.success());
    let victim = d.join("victim.txt");
    std::fs::write(&victim, "keep me").unwrap();
    std::os::unix::fs::symlink(&victim, d.join("out.csv")).unwrap();
    let o = run(&[
        "table", "toy.toml", "squares", "--format", "csv", "--out", "out.csv",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    assert!(!std::fs::symlink_metadata(d.join("out.csv"))
        .unwrap()
        .is_symlink());
    std::fs::create_dir_all(d.join("cat")).unwrap();
    std::os::unix::fs::symlink(&victim, d.join("cat/catalog.csv")).unwrap();
    let o = run(&["catalog", "toy.toml", "--out", "cat"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep me");
    // An earlier catalog's link (another pipeline's layout) goes, so that a hive dataset
    // does not mix partition layouts (issue 33 item 16); the user's own files stay.
    let csv = std::fs::read_to_string(d.join("cat/catalog.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    let (kind, table) = (
        row.split(',').nth(1).unwrap(),
        row.split(',').nth(3).unwrap(),
    );
    let target = row.split(',').nth(5).unwrap();
    let stale = d.join(format!("cat/{kind}/{table}/stage=gone/extra=1"));
    std::fs::create_dir_all(&stale).unwrap();
    std::os::unix::fs::symlink(target, stale.join(format!("{table}.parquet"))).unwrap();
    std::fs::write(d.join(format!("cat/{kind}/notes.txt")), "mine").unwrap();
    std::fs::create_dir_all(d.join("cat/my-empty-folder")).unwrap();
    let o = run(&["catalog", "toy.toml", "--out", "cat"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success() && err.contains("removed 1 links"),
        "{err}"
    );
    assert!(!d.join(format!("cat/{kind}/{table}/stage=gone")).exists());
    assert_eq!(
        std::fs::read_to_string(d.join(format!("cat/{kind}/notes.txt"))).unwrap(),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(d.join("cat/catalog.csv")).unwrap(),
        csv
    );
}
