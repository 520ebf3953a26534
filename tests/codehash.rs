//! Code hashes: an edit inside a stage's declared closure changes its key, an edit elsewhere
//! does not; the hashes baked in at build time are those of the source tree.

use std::fs;
use std::path::Path;

use memjam::pipeline::codehash::{hash_all, parse_closures, runtime_lock};
use memjam::stages;

const DECL: &str = "common = Cargo.lock\nalpha = src/a.rs src/shared\nbeta = src/b.rs\n";

const TOML: &str = "[package]\nname = \"x\"\n\n[dependencies]\nfast = \"1\"\n\n\
                    [dev-dependencies]\ncheck = \"2\"\n";
const LOCK: &str = "[[package]]\nname = \"x\"\nversion = \"0.1.0\"\ndependencies = [\n \"check\",\n \
                    \"fast\",\n]\n\n[[package]]\nname = \"fast\"\nversion = \"1.0.0\"\n\
                    dependencies = [\"deep\"]\n\n[[package]]\nname = \"deep\"\nversion = \"3.1.0\"\n\n\
                    [[package]]\nname = \"check\"\nversion = \"2.0.0\"\n";

fn tree(root: &Path) {
    fs::create_dir_all(root.join("src/shared")).unwrap();
    for (f, text) in [
        ("Cargo.toml", TOML),
        ("Cargo.lock", LOCK),
        ("src/a.rs", "fn a() { fast::go() }"),
        ("src/b.rs", "fn b() {}"),
        ("src/shared/util.rs", "fn util() {}"),
        ("src/unrelated.rs", "fn other() {}"),
    ] {
        fs::write(root.join(f), text).unwrap();
    }
}

#[test]
fn an_edit_changes_exactly_the_closures_that_contain_it() {
    let root = std::env::temp_dir().join(format!("memjam-codehash-{}", std::process::id()));
    let _ = fs::remove_dir_all(&root);
    tree(&root);
    let base = hash_all(&root, DECL).unwrap();
    let after = |file: &str| {
        tree(&root);
        let p = root.join(file);
        let mut text = fs::read_to_string(&p).unwrap();
        text.push_str("\n// an edit\n");
        fs::write(&p, text).unwrap();
        hash_all(&root, DECL).unwrap()
    };
    let changed = |h: &std::collections::BTreeMap<String, String>| -> Vec<String> {
        h.iter()
            .filter(|(k, v)| base[*k] != **v)
            .map(|(k, _)| k.clone())
            .collect()
    };
    assert_eq!(changed(&after("src/a.rs")), ["alpha"]);
    assert_eq!(changed(&after("src/shared/util.rs")), ["alpha"]);
    assert_eq!(changed(&after("src/b.rs")), ["beta"]);
    // Cargo.lock counts through the crates the program links, not the test-only ones.
    let bump = |from: &str, to: &str| {
        tree(&root);
        fs::write(root.join("Cargo.lock"), LOCK.replace(from, to)).unwrap();
        hash_all(&root, DECL).unwrap()
    };
    // Only the closure whose sources name the crate (alpha: `fast::go()`) depends on it
    // and on what it pulls in (deep).
    assert_eq!(changed(&bump("3.1.0", "3.1.1")), ["alpha"]);
    assert_eq!(changed(&bump("1.0.0", "1.0.1")), ["alpha"]);
    assert!(changed(&bump("2.0.0", "2.0.1")).is_empty());
    assert!(changed(&after("src/unrelated.rs")).is_empty());
    // A new file inside a closure folder counts too.
    tree(&root);
    fs::write(root.join("src/shared/new.rs"), "fn new() {}").unwrap();
    assert_eq!(changed(&hash_all(&root, DECL).unwrap()), ["alpha"]);
    let _ = fs::remove_dir_all(&root);
}

/// A crate added to `[dependencies]` changes the keys of exactly the stage kinds whose
/// sources name it: none while nothing uses it, then the one that does.
#[test]
fn a_new_dependency_changes_only_the_closures_that_use_it() {
    let root = std::env::temp_dir().join(format!("memjam-codehash-dep-{}", std::process::id()));
    let _ = fs::remove_dir_all(&root);
    tree(&root);
    // The sources are as they will be; only the manifest and the lock change below.
    fs::write(
        root.join("src/unrelated.rs"),
        "fn other() { signal_extra::hook() }",
    )
    .unwrap();
    let base = hash_all(&root, DECL).unwrap();
    let changed = |h: &std::collections::BTreeMap<String, String>| -> Vec<String> {
        h.iter()
            .filter(|(k, v)| base[*k] != **v)
            .map(|(k, _)| k.clone())
            .collect()
    };
    let add_dependency = || {
        fs::write(
            root.join("Cargo.toml"),
            TOML.replace("fast = \"1\"\n", "fast = \"1\"\nsignal-extra = \"0.3\"\n"),
        )
        .unwrap();
        fs::write(
            root.join("Cargo.lock"),
            format!("{LOCK}\n[[package]]\nname = \"signal-extra\"\nversion = \"0.3.1\"\ndependencies = [\"deep\"]\n"),
        )
        .unwrap();
    };
    add_dependency();
    assert!(
        changed(&hash_all(&root, DECL).unwrap()).is_empty(),
        "used outside every closure"
    );
    // Now beta's source names it: adding the crate changes beta's hash and nothing else.
    tree(&root);
    fs::write(
        root.join("src/b.rs"),
        "use signal_extra::hook;\nfn b() { hook() }",
    )
    .unwrap();
    let before = hash_all(&root, DECL).unwrap();
    add_dependency();
    let after = hash_all(&root, DECL).unwrap();
    let moved: Vec<&String> = after.keys().filter(|k| before[*k] != after[*k]).collect();
    assert_eq!(moved, ["beta"]);
    // A name that only contains the crate's is not a use of it.
    assert!(memjam::pipeline::codehash::crates_named(
        "my_fast::x(); fastest::y(); a::fast::z()",
        &["fast".to_string()]
    )
    .is_empty());
    assert_eq!(
        memjam::pipeline::codehash::crates_named(
            "use signal_extra;",
            &["signal-extra".to_string()]
        ),
        ["signal-extra"]
    );
    let _ = fs::remove_dir_all(&root);
}

#[test]
fn baked_hashes_match_the_source_tree_and_cover_every_kind() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let decl = fs::read_to_string(root.join("src/stages/closures.txt")).unwrap();
    let now = hash_all(root, &decl).unwrap();
    let lock = runtime_lock(root).unwrap();
    assert!(
        lock.contains("\nnalgebra ") && lock.contains("\nparquet "),
        "{lock}"
    );
    assert!(
        !lock.contains("\ninsta "),
        "a test-only crate is not part of the results' code"
    );
    let declared = parse_closures(&decl).unwrap();
    // The command line's crates are in no stage's closure: adding or bumping them keeps
    // every stored result's key.
    let direct = memjam::pipeline::codehash::direct_dependencies(root).unwrap();
    for (kind, entries) in &declared {
        let files = memjam::pipeline::codehash::closure_files(root, entries).unwrap();
        let sources: String = files
            .iter()
            .filter(|f| f.extension().is_some_and(|x| x == "rs"))
            .map(|f| fs::read_to_string(f).unwrap())
            .collect();
        let used = memjam::pipeline::codehash::crates_named(&sources, &direct);
        for cli_only in ["clap", "signal-hook", "libc"] {
            assert!(
                !used.contains(&cli_only.to_string()),
                "{kind} names {cli_only}: {used:?}"
            );
        }
        assert!(used.contains(&"parquet".to_string()), "{kind}: {used:?}");
        if kind == "prepare" {
            assert!(used.contains(&"rayon".to_string()), "{used:?}");
        }
    }
    for kind in stages::registry() {
        assert!(
            declared.contains_key(kind.name),
            "{} has no closure",
            kind.name
        );
        assert_eq!(
            stages::code_hash(kind.name),
            now[kind.name],
            "{}",
            kind.name
        );
    }
}
