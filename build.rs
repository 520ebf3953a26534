//! Bakes each stage kind's code hash (blake3 of the closure derived from its code) into the
//! binary.

#[path = "src/pipeline/codehash/mod.rs"]
mod codehash;

use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Any source file may join a closure, so any change under src/ reruns the derivation.
    for watched in ["src", "Cargo.toml", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={}", root.join(watched).display());
    }
    let closures = codehash::closures(root).unwrap_or_else(|e| panic!("code closures: {e}"));
    let mut out = String::from("pub const CODE_HASHES: &[(&str, &str)] = &[\n");
    let mut files = String::from("pub const CODE_CLOSURES: &[(&str, &[&str])] = &[\n");
    for (kind, closure) in &closures {
        let h = codehash::hash_files(root, closure).unwrap_or_else(|e| panic!("{kind}: {e}"));
        out.push_str(&format!("    ({kind:?}, {h:?}),\n"));
        files.push_str(&format!("    ({kind:?}, &{closure:?}),\n"));
    }
    out.push_str("];\n");
    files.push_str("];\n");
    out.push_str(&files);
    let dest = Path::new(&std::env::var("OUT_DIR").unwrap()).join("code_hashes.rs");
    std::fs::write(dest, out).unwrap();
}
