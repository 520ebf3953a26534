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
        ("src/a.rs", "fn a() {}"),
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
    assert_eq!(changed(&bump("3.1.0", "3.1.1")), ["alpha", "beta"]);
    assert_eq!(changed(&bump("1.0.0", "1.0.1")), ["alpha", "beta"]);
    assert!(changed(&bump("2.0.0", "2.0.1")).is_empty());
    assert!(changed(&after("src/unrelated.rs")).is_empty());
    // A new file inside a closure folder counts too.
    tree(&root);
    fs::write(root.join("src/shared/new.rs"), "fn new() {}").unwrap();
    assert_eq!(changed(&hash_all(&root, DECL).unwrap()), ["alpha"]);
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
