//! Code hashes: a stage kind's closure is derived from its code; an edit inside it changes
//! the kind's hash, an edit elsewhere does not, and neither does a change of layout
//! (`rustfmt` at any width) or of comments. The hashes baked in at build time are those of
//! the source tree.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use memjam::pipeline::codehash::{closures, crates_named, hash_all, runtime_lock, tokens};
use memjam::stages;

const TOML: &str = "[package]\nname = \"x\"\n\n[dependencies]\nfast = \"1\"\n\n\
                    [dev-dependencies]\ncheck = \"2\"\n";
const LOCK: &str = "[[package]]\nname = \"x\"\nversion = \"0.1.0\"\ndependencies = [\n \"check\",\n \
                    \"fast\",\n]\n\n[[package]]\nname = \"fast\"\nversion = \"1.0.0\"\n\
                    dependencies = [\"deep\"]\n\n[[package]]\nname = \"deep\"\nversion = \"3.1.0\"\n\n\
                    [[package]]\nname = \"check\"\nversion = \"2.0.0\"\n";

/// A small crate with two stage kinds: alpha (src/a.rs, which uses src/shared/util.rs and
/// the crate `fast`) and beta (src/b.rs); src/unrelated.rs is used by neither.
const FILES: &[(&str, &str)] = &[
    ("Cargo.toml", TOML),
    ("Cargo.lock", LOCK),
    (
        "src/lib.rs",
        "pub mod a;\npub mod b;\npub mod kind;\npub mod shared;\npub mod unrelated;\n",
    ),
    (
        "src/kind.rs",
        "pub struct StageKind { pub name: &'static str, pub run: fn() }\n",
    ),
    (
        "src/a.rs",
        "use crate::kind::StageKind;\nuse crate::shared::util;\n\
         pub static KIND: StageKind = StageKind { name: \"alpha\", run: go };\n\
         fn go() { util::twice(fast::go()); }\n",
    ),
    (
        "src/b.rs",
        "use crate::kind::StageKind;\n\
         pub static KIND: StageKind = StageKind { name: \"beta\", run: go };\nfn go() {}\n",
    ),
    ("src/shared/mod.rs", "pub mod util;\npub mod spare;\n"),
    (
        "src/shared/util.rs",
        "pub fn twice(x: u32) -> u32 { x + x }\n",
    ),
    ("src/shared/spare.rs", "pub fn spare() {}\n"),
    ("src/unrelated.rs", "pub fn other() -> u32 { 1 + 2 }\n"),
];

struct Tree(PathBuf);

impl Tree {
    fn new(name: &str) -> Tree {
        let root = std::env::temp_dir().join(format!("memjam-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&root);
        for (f, text) in FILES {
            let p = root.join(f);
            fs::create_dir_all(p.parent().unwrap()).unwrap();
            fs::write(p, text).unwrap();
        }
        Tree(root)
    }

    fn edit(&self, file: &str, f: impl FnOnce(String) -> String) {
        let p = self.0.join(file);
        let text = fs::read_to_string(&p).unwrap_or_default();
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, f(text)).unwrap();
    }

    fn hashes(&self) -> BTreeMap<String, String> {
        hash_all(&self.0).unwrap()
    }
}

impl Drop for Tree {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

fn changed(base: &BTreeMap<String, String>, now: &BTreeMap<String, String>) -> Vec<String> {
    assert_eq!(
        base.keys().collect::<Vec<_>>(),
        now.keys().collect::<Vec<_>>()
    );
    now.iter()
        .filter(|(k, v)| base[*k] != **v)
        .map(|(k, _)| k.clone())
        .collect()
}

#[test]
fn an_edit_changes_exactly_the_kinds_whose_code_reaches_it() {
    let t = Tree::new("codehash-edit");
    let c = closures(&t.0).unwrap();
    assert_eq!(
        c["alpha"],
        ["src/a.rs", "src/kind.rs", "src/shared/util.rs"]
    );
    assert_eq!(c["beta"], ["src/b.rs", "src/kind.rs"]);
    let base = t.hashes();
    let step = |file: &str, f: &dyn Fn(String) -> String| {
        let t = Tree::new("codehash-step");
        t.edit(file, f);
        changed(&base, &t.hashes())
    };
    let op = |s: String| s.replace(" + ", " * ");
    assert_eq!(step("src/shared/util.rs", &op), ["alpha"]);
    assert_eq!(
        step("src/a.rs", &|s| s.replace("twice(", "twice(1 + ")),
        ["alpha"]
    );
    assert_eq!(
        step("src/b.rs", &|s| s.replace("{}", "{ let _ = 1; }")),
        ["beta"]
    );
    assert_eq!(
        step("src/kind.rs", &|s| s.replace("fn()", "fn() -> u8")),
        ["alpha", "beta"]
    );
    assert!(step("src/unrelated.rs", &op).is_empty());
    // A module declared next to a used one is not used: editing it re-keys nothing.
    assert!(step("src/shared/spare.rs", &|s| s.replace("{}", "{ 1; }")).is_empty());
    // A dependency added in code joins the closure at once: it cannot be missed.
    let t = Tree::new("codehash-new-use");
    t.edit("src/b.rs", |s| {
        s.replace("fn go() {}", "fn go() { crate::unrelated::other(); }")
    });
    assert!(closures(&t.0).unwrap()["beta"].contains(&"src/unrelated.rs".to_string()));
    let before = t.hashes();
    t.edit("src/unrelated.rs", op);
    assert_eq!(changed(&before, &t.hashes()), ["beta"]);
    // So does an impl of a type the closure uses, wherever it lives.
    let t = Tree::new("codehash-impl");
    t.edit("src/unrelated.rs", |s| {
        s + "impl crate::kind::StageKind { pub fn x(&self) -> u8 { 3 } }\n"
    });
    assert!(closures(&t.0).unwrap()["beta"].contains(&"src/unrelated.rs".to_string()));
}

#[test]
fn layout_comments_and_unit_tests_change_no_hash() {
    let t = Tree::new("codehash-layout");
    let base = t.hashes();
    t.edit("src/a.rs", |s| {
        format!(
            "//! A module comment.\n{}\n/// A doc comment.\n#[cfg(test)]\nmod tests {{ #[test] fn t() {{ assert!(true) }} }}\n",
            s.replace("; ", ";\n\n    /* a block /* nested */ comment */ ")
                .replace("{ util", "{\n        // a line comment\n        util")
        )
    });
    t.edit("src/shared/util.rs", |s| s.replace("x + x", "x+x"));
    assert!(changed(&base, &t.hashes()).is_empty());
}

#[test]
fn the_crates_a_closure_names_are_its_lock_entries() {
    let t = Tree::new("codehash-lock");
    let base = t.hashes();
    let bump = |from: &str, to: &str| {
        let t = Tree::new("codehash-bump");
        t.edit("Cargo.lock", |s| s.replace(from, to));
        changed(&base, &t.hashes())
    };
    // Only alpha's sources name `fast`; it depends on what `fast` pulls in (deep) too.
    assert_eq!(bump("3.1.0", "3.1.1"), ["alpha"]);
    assert_eq!(bump("1.0.0", "1.0.1"), ["alpha"]);
    // A test-only crate is in no closure.
    assert!(bump("2.0.0", "2.0.1").is_empty());
    // A crate added to [dependencies] changes only the kinds whose sources name it.
    let t = Tree::new("codehash-dep");
    t.edit("src/unrelated.rs", |s| {
        s + "pub fn hook() { signal_extra::hook() }\n"
    });
    let before = t.hashes();
    t.edit("Cargo.toml", |s| {
        s.replace("fast = \"1\"\n", "fast = \"1\"\nsignal-extra = \"0.3\"\n")
    });
    t.edit("Cargo.lock", |s| {
        s + "\n[[package]]\nname = \"signal-extra\"\nversion = \"0.3.1\"\n"
    });
    assert!(
        changed(&before, &t.hashes()).is_empty(),
        "used outside every closure"
    );
    // A name that only contains the crate's is not a use of it.
    assert!(crates_named(
        "my_fast::x(); fastest::y(); a::fast::z()",
        &["fast".to_string()]
    )
    .is_empty());
    assert_eq!(
        crates_named("use signal_extra;", &["signal-extra".to_string()]),
        ["signal-extra"]
    );
}

/// The normal form keeps what changes the code's meaning apart.
#[test]
fn the_normal_form_keeps_what_the_code_means() {
    let n = |s: &str| tokens::normal_form(s).unwrap();
    let differ = [
        ("fn f() -> u8 { a + b }", "fn f() -> u8 { a - b }"),
        ("let t = (x,);", "let t = (x);"),
        ("if a && b {}", "if a & &b {}"),
        ("let s = \"a  b\";", "let s = \"a b\";"),
        ("let s = r#\"a // b\"#;", "let s = r#\"a  b\"#;"),
        ("let c = '\\'';", "let c = '\"';"),
        ("fn f<'a>(x: &'a u8) {}", "fn f<'b>(x: &'b u8) {}"),
        ("let x = 1.5e-3;", "let x = 1.5e-4;"),
        ("match x { A => { f(); g() } }", "match x { A => { f(); } }"),
    ];
    for (a, b) in differ {
        assert_ne!(n(a), n(b), "{a} | {b}");
    }
    let same = [
        ("use b::y;\nuse a::{z, x};", "use a::{x, z};\nuse b::y;"),
        (
            "match x { A => f(), B => { g() } }",
            "match x {\n A => { f() }\n B => g(),\n}",
        ),
        ("f(|x| { x + 1 }, y,)", "f(|x| x + 1, y)"),
        ("fn f() { return x; }", "fn f() { return x }"),
        ("let v: Vec<A,> = w;", "let v: Vec<A> = w;"),
        ("let a = 1; // note\n/* b */", "let a = 1;"),
    ];
    for (a, b) in same {
        assert_eq!(n(a), n(b), "{a} | {b}");
    }
    assert!(tokens::normal_form("fn f() { (").is_err());
}

/// The real tree: every Rust file any stage's code reaches, laid out by rustfmt at widths
/// 40 and 160, keeps its normal form; and an arithmetic operator changed in a dependency
/// re-keys exactly the kinds whose closure holds it.
#[test]
fn rustfmt_at_any_width_and_an_operator_edit_on_the_real_tree() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let all = closures(root).unwrap();
    let mut files: Vec<&String> = all
        .values()
        .flatten()
        .filter(|f| f.ends_with(".rs"))
        .collect();
    files.sort();
    files.dedup();
    let rustfmt = Command::new("rustfmt").arg("--version").output().is_ok();
    if !rustfmt {
        assert!(
            std::env::var_os("MEMJAM_REQUIRE_RUSTFMT").is_none(),
            "rustfmt is required here"
        );
        eprintln!("rustfmt not found: the layout half of this test is skipped");
    }
    for f in files.iter().filter(|_| rustfmt) {
        let text = fs::read_to_string(root.join(f)).unwrap();
        let normal = tokens::normal_form(&text).unwrap();
        for width in [40, 160] {
            let mut child = Command::new("rustfmt")
                .args([
                    "--edition",
                    "2021",
                    "--config",
                    &format!("max_width={width}"),
                ])
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .spawn()
                .unwrap();
            std::io::Write::write_all(&mut child.stdin.take().unwrap(), text.as_bytes()).unwrap();
            let out = child.wait_with_output().unwrap();
            assert!(out.status.success(), "rustfmt on {f}");
            let laid_out = String::from_utf8(out.stdout).unwrap();
            assert_eq!(
                tokens::normal_form(&laid_out).unwrap(),
                normal,
                "{f} at max_width = {width}"
            );
        }
    }
    // The operator edit, on a copy of the tree.
    let copy = std::env::temp_dir().join(format!("memjam-codehash-real-{}", std::process::id()));
    let _ = fs::remove_dir_all(&copy);
    copy_tree(&root.join("src"), &copy.join("src"));
    for f in ["Cargo.toml", "Cargo.lock"] {
        fs::copy(root.join(f), copy.join(f)).unwrap();
    }
    let base = hash_all(&copy).unwrap();
    assert_eq!(base, hash_all(root).unwrap());
    let target = "src/measure/energy.rs";
    let text = fs::read_to_string(copy.join(target)).unwrap();
    let at = text
        .lines()
        .position(|l| !l.trim_start().starts_with("//") && l.contains(" + "))
        .expect("an addition in the energy code");
    let edited: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(k, l)| {
            if k == at {
                l.replacen(" + ", " - ", 1)
            } else {
                l.to_string()
            }
        })
        .collect();
    fs::write(copy.join(target), edited.join("\n")).unwrap();
    let moved = changed(&base, &hash_all(&copy).unwrap());
    let holding: Vec<String> = all
        .iter()
        .filter(|(_, fs)| fs.contains(&target.to_string()))
        .map(|(k, _)| k.clone())
        .collect();
    assert_eq!(moved, holding);
    for k in ["prepare", "overcompress", "relax", "shear"] {
        assert!(moved.contains(&k.to_string()), "{k}: {moved:?}");
    }
    for k in ["fit", "report", "analyse.iso", "toy.sum"] {
        assert!(!moved.contains(&k.to_string()), "{k}: {moved:?}");
    }
    let _ = fs::remove_dir_all(&copy);
}

fn copy_tree(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let dest = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_tree(&p, &dest);
        } else {
            fs::copy(&p, &dest).unwrap();
        }
    }
}

/// What the derivation finds on the real tree: the engine in the DEM stages, and none of
/// the runner, the store, the event log, the progress display, the cost model (and a rate
/// law's price, what-if and words), the scene compiler, the benches or the command line in
/// any closure.
#[test]
fn baked_hashes_match_the_source_tree_and_the_closures_hold_only_stage_code() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let now = hash_all(root).unwrap();
    let all = closures(root).unwrap();
    let lock = runtime_lock(root).unwrap();
    assert!(
        lock.contains("\nnalgebra ") && lock.contains("\nparquet "),
        "{lock}"
    );
    assert!(
        !lock.contains("\ninsta "),
        "a test-only crate is not part of the results' code"
    );
    for (kind, files) in &all {
        for f in files {
            let outside = f.starts_with("src/cli/")
                || f.starts_with("src/bench/")
                || f.starts_with("src/stages/scene/")
                || [
                    "src/pipeline/run.rs",
                    "src/pipeline/store.rs",
                    "src/pipeline/events.rs",
                    "src/pipeline/host.rs",
                    "src/pipeline/progress.rs",
                    "src/pipeline/plan.rs",
                    "src/pipeline/queries.rs",
                    "src/stages/cost.rs",
                    "src/stages/mod.rs",
                    "src/dem/law/cost.rs",
                    "src/dem/law/floor.rs",
                    "src/dem/law/words.rs",
                ]
                .contains(&f.as_str());
            assert!(!outside, "{kind} depends on {f}: {files:?}");
        }
        assert!(
            files.contains(&"src/pipeline/table.rs".to_string()),
            "{kind}"
        );
    }
    assert!(all["prepare"].contains(&"src/dem/kernels/avx.rs".to_string()));
    assert!(all["shear"].contains(&"src/dem/law/mod.rs".to_string()));
    assert!(all["report"].contains(&"src/report/fonts/DejaVuSans.ttf".to_string()));
    assert!(!all["prepare"].contains(&"src/stages/study/shear.rs".to_string()));
    for kind in stages::registry() {
        assert_eq!(
            stages::code_hash(kind.name),
            now[kind.name],
            "{} (baked at build time)",
            kind.name
        );
    }
    assert_eq!(
        now.len(),
        stages::registry().len(),
        "a kind without a registry entry"
    );
}
