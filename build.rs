//! Bakes each stage kind's code hash (blake3 of its declared source closure) into the binary.

#[path = "src/pipeline/codehash.rs"]
mod codehash;

use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let decl = root.join("src/stages/closures.txt");
    println!("cargo:rerun-if-changed={}", decl.display());
    // The runtime part of Cargo.lock is read through Cargo.toml's [dependencies].
    println!(
        "cargo:rerun-if-changed={}",
        root.join("Cargo.toml").display()
    );
    let text = std::fs::read_to_string(&decl).expect("src/stages/closures.txt");
    let closures = codehash::parse_closures(&text).unwrap_or_else(|e| panic!("{e}"));
    let mut out = String::from("pub const CODE_HASHES: &[(&str, &str)] = &[\n");
    for (kind, entries) in &closures {
        for f in codehash::closure_files(root, entries).unwrap_or_else(|e| panic!("{e}")) {
            println!("cargo:rerun-if-changed={}", f.display());
        }
        for e in entries {
            println!("cargo:rerun-if-changed={}", root.join(e).display());
        }
        let h = codehash::hash_closure(root, entries).unwrap_or_else(|e| panic!("{e}"));
        out.push_str(&format!("    ({kind:?}, {h:?}),\n"));
    }
    out.push_str("];\n");
    let dest = Path::new(&std::env::var("OUT_DIR").unwrap()).join("code_hashes.rs");
    std::fs::write(dest, out).unwrap();
}
