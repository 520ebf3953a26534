//! Code hashes: blake3 over the source files a stage depends on (its declared closure).
//!
//! Used by build.rs (through `#[path]`) to bake the hashes into the binary, and by tests to
//! show that an edit inside a closure changes the hash and an edit elsewhere does not. Only
//! std is used here, since build.rs compiles this file on its own.

use std::collections::BTreeMap;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// Every file under `root/entry` for each entry (a file or a folder, walked recursively),
/// sorted by relative path.
pub fn closure_files(root: &Path, entries: &[String]) -> io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in entries {
        let p = root.join(e);
        let meta = fs::metadata(&p).map_err(|err| {
            io::Error::new(
                err.kind(),
                format!("code closure entry {}: {err}", p.display()),
            )
        })?;
        if meta.is_dir() {
            walk(&p, &mut out)?;
        } else {
            out.push(p);
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> io::Result<()> {
    for entry in fs::read_dir(dir)? {
        let p = entry?.path();
        if p.is_dir() {
            walk(&p, out)?;
        } else {
            out.push(p);
        }
    }
    Ok(())
}

/// The hash of a closure: blake3 over (relative path, length, content) of each file, where
/// Cargo.lock stands for the locked versions of the crates the closure's own sources name
/// (see [`crates_named`]) and everything those crates depend on.
pub fn hash_closure(root: &Path, entries: &[String]) -> io::Result<String> {
    let files = closure_files(root, entries)?;
    let mut sources = String::new();
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|x| x == "rs"))
    {
        sources.push_str(&fs::read_to_string(f)?);
        sources.push('\n');
    }
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-code-v2\0");
    for f in files {
        let rel = f.strip_prefix(root).unwrap_or(&f);
        let bytes = if rel == Path::new("Cargo.lock") {
            let direct = direct_dependencies(root)?;
            let used: Vec<String> = crates_named(&sources, &direct);
            locked_closure(root, &used)?.into_bytes()
        } else {
            fs::read(&f)?
        };
        h.update(rel.to_string_lossy().replace('\\', "/").as_bytes());
        h.update(b"\0");
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(&bytes);
    }
    Ok(h.finalize().to_hex().to_string())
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

/// Parses the closure declarations: lines `kind = path path …`, `#` comments. A line
/// `common = …` lists entries every closure includes.
pub fn parse_closures(text: &str) -> Result<BTreeMap<String, Vec<String>>, String> {
    let mut common = Vec::new();
    let mut out = BTreeMap::new();
    for (no, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (name, rest) = line
            .split_once('=')
            .ok_or_else(|| format!("closures line {}: expected `kind = paths…`", no + 1))?;
        let name = name.trim().to_string();
        let paths: Vec<String> = rest.split_whitespace().map(str::to_string).collect();
        if name == "common" {
            common.extend(paths);
        } else if out.insert(name.clone(), paths).is_some() {
            return Err(format!("closures line {}: `{name}` declared twice", no + 1));
        }
    }
    for v in out.values_mut() {
        v.extend(common.iter().cloned());
    }
    Ok(out)
}

/// Hashes of every declared closure.
#[allow(dead_code)] // build.rs compiles this file without using it
pub fn hash_all(root: &Path, text: &str) -> Result<BTreeMap<String, String>, String> {
    parse_closures(text)?
        .into_iter()
        .map(|(k, v)| {
            hash_closure(root, &v)
                .map(|h| (k, h))
                .map_err(|e| e.to_string())
        })
        .collect()
}
