//! Code hashes: blake3 over the source files a stage kind depends on (its closure, derived
//! from the code by [`graph`]), each Rust file in its normal form ([`tokens`]).
//!
//! Used by build.rs (through `#[path]`) to bake the hashes into the binary, and by tests to
//! show that an edit inside a closure changes the hash and an edit elsewhere, or a change of
//! layout or comments, does not. Only std (and blake3) is used here, since build.rs compiles
//! this module on its own.

pub mod graph;
pub mod tokens;

use std::collections::BTreeMap;
use std::fs;
use std::io;
use std::path::Path;

/// Stage kind → the files its results depend on (relative to `root`, sorted), derived from
/// the code (see [`graph`]).
pub fn closures(root: &Path) -> io::Result<BTreeMap<String, Vec<String>>> {
    Ok(graph::Sources::read(root)?.closures())
}

/// The hash of a closure: blake3 over (relative path, length, content) of each file — a Rust
/// file by its normal form (see [`tokens`]: layout, comments and unit tests do not count),
/// any other by its bytes — and of Cargo.lock's locked versions of the crates the closure's
/// own sources name (see [`crates_named`]) and everything those crates depend on.
pub fn hash_files(root: &Path, files: &[String]) -> io::Result<String> {
    let mut sources = String::new();
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-code-v3\0");
    let mut entry = |rel: &str, bytes: &[u8]| {
        h.update(rel.as_bytes());
        h.update(b"\0");
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    };
    for rel in files {
        let path = root.join(rel);
        if rel.ends_with(".rs") {
            let text = fs::read_to_string(&path)?;
            let normal = tokens::normal_form(&text)
                .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("{rel}: {e}")))?;
            entry(rel, normal.as_bytes());
            sources.push_str(&text);
            sources.push('\n');
        } else {
            let bytes = fs::read(&path)
                .map_err(|e| io::Error::new(e.kind(), format!("{rel} (named by the code): {e}")))?;
            entry(rel, &bytes);
        }
    }
    let direct = direct_dependencies(root)?;
    let used: Vec<String> = crates_named(&sources, &direct);
    entry("Cargo.lock", locked_closure(root, &used)?.as_bytes());
    Ok(h.finalize().to_hex().to_string())
}

/// Every stage kind's code hash.
#[allow(dead_code)] // build.rs hashes the closures itself
pub fn hash_all(root: &Path) -> io::Result<BTreeMap<String, String>> {
    closures(root)?
        .into_iter()
        .map(|(k, files)| Ok((k, hash_files(root, &files)?)))
        .collect()
}

/// The crates of Cargo.toml's `[dependencies]` (not dev- or build-dependencies).
pub fn direct_dependencies(root: &Path) -> io::Result<Vec<String>> {
    let toml = fs::read_to_string(root.join("Cargo.toml"))?;
    let mut direct = Vec::new();
    let mut section = String::new();
    for line in toml.lines().map(str::trim) {
        if line.starts_with('[') {
            section = line.to_string();
        } else if section == "[dependencies]" && !line.starts_with('#') {
            if let Some((name, _)) = line.split_once('=') {
                direct.push(name.trim().to_string());
            }
        }
    }
    Ok(direct)
}

/// The dependencies (of `direct`) that `sources` names: a path `name::…`, `use name`, or
/// `extern crate name`, with `-` read as `_` and `name` not preceded by an identifier
/// character or `::`. A crate is linked into a stage's results only through code that
/// names it, so this is what a closure depends on; a crate named nowhere in the closure
/// (the command line's, the progress bars') changes none of its keys.
pub fn crates_named(sources: &str, direct: &[String]) -> Vec<String> {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let mut out: Vec<String> = direct
        .iter()
        .filter(|dep| {
            let id = dep.replace('-', "_");
            sources.match_indices(id.as_str()).any(|(at, _)| {
                let before = &sources[..at];
                let after = &sources[at + id.len()..];
                let left_ok = !before.ends_with(ident) && !before.ends_with("::");
                let named = after.starts_with("::")
                    || (before.trim_end().ends_with("use") && after.starts_with([';', ' ', ',']))
                    || before.trim_end().ends_with("extern crate");
                left_ok && named
            })
        })
        .cloned()
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The part of Cargo.lock a result can depend on: "name version" of every package reachable
/// from all of Cargo.toml's `[dependencies]`, sorted. Adding a test crate leaves it as it is.
#[allow(dead_code)] // build.rs compiles this file without using it
pub fn runtime_lock(root: &Path) -> io::Result<String> {
    locked_closure(root, &direct_dependencies(root)?)
}

/// "name version" of every package of Cargo.lock reachable from `direct`, sorted.
pub fn locked_closure(root: &Path, direct: &[String]) -> io::Result<String> {
    let lock = fs::read_to_string(root.join("Cargo.lock"))?;
    // Packages: (name, version, dependencies as written: "name" or "name version").
    let mut pkgs: Vec<(String, String, Vec<String>)> = Vec::new();
    let mut in_deps = false;
    for line in lock.lines().map(str::trim) {
        if line == "[[package]]" {
            pkgs.push(Default::default());
            in_deps = false;
        } else if let Some(pk) = pkgs.last_mut() {
            let unquote = |v: &str| v.trim().trim_matches('"').to_string();
            if let Some(v) = line.strip_prefix("name = ") {
                pk.0 = unquote(v);
            } else if let Some(v) = line.strip_prefix("version = ") {
                pk.1 = unquote(v);
            } else if let Some(rest) = line.strip_prefix("dependencies = [") {
                in_deps = !rest.ends_with(']');
                let inline = rest.trim_end_matches(']');
                pk.2.extend(inline.split(',').map(unquote).filter(|d| !d.is_empty()));
            } else if in_deps && line == "]" {
                in_deps = false;
            } else if in_deps {
                pk.2.push(unquote(line.trim_end_matches(',')));
            }
        }
    }
    let find = |dep: &str| -> Option<usize> {
        let mut it = dep.split_whitespace();
        let (name, version) = (it.next()?, it.next());
        pkgs.iter()
            .position(|p| p.0 == name && version.is_none_or(|v| p.1 == v))
    };
    let mut seen = vec![false; pkgs.len()];
    let mut stack: Vec<usize> = direct.iter().filter_map(|d| find(d)).collect();
    while let Some(k) = stack.pop() {
        if std::mem::replace(&mut seen[k], true) {
            continue;
        }
        stack.extend(pkgs[k].2.iter().filter_map(|d| find(d)));
    }
    let mut lines: Vec<String> = (0..pkgs.len())
        .filter(|&k| seen[k])
        .map(|k| format!("{} {}\n", pkgs[k].0, pkgs[k].1))
        .collect();
    lines.sort();
    Ok(lines.concat())
}
