//! Which source files a stage kind's results depend on, derived from the code: the files its
//! `params` and `run` name, and everything those reach through `use` items, qualified paths
//! (`crate::…`, `super::…`, a child module's or an imported module's name), `include_bytes!`
//! / `include_str!`, and the files that `impl` a type defined in a reached file (Rust lets an
//! inherent or trait impl live anywhere in the crate). A `mod x;` declaration alone is not a
//! use of `x`, and a kind's `cost` (the plan's price of it) is not code it runs.
//!
//! Only std: build.rs compiles this file on its own.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io;
use std::path::Path;

use super::tokens::{normalise, parse, Tree};

/// A parsed source tree: module path → file (relative to the crate root, `/`-separated).
pub struct Sources {
    files: BTreeMap<Vec<String>, String>,
    trees: BTreeMap<String, Vec<Tree>>,
    /// What names mean in each file (from its `use` items and `mod` declarations).
    scopes: BTreeMap<String, Scope>,
}

/// One `use` leaf: the path and the name it binds (None for a glob).
struct UseLeaf {
    path: Vec<String>,
    alias: Option<String>,
}

impl Sources {
    /// Every `.rs` file under `root/src`, parsed.
    pub fn read(root: &Path) -> io::Result<Sources> {
        let mut rels = Vec::new();
        walk(&root.join("src"), root, &mut rels)?;
        let mut files = BTreeMap::new();
        let mut trees = BTreeMap::new();
        for rel in rels.into_iter().filter(|r| r.ends_with(".rs")) {
            let text = fs::read_to_string(root.join(&rel))?;
            let t = parse(&text)
                .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, format!("{rel}: {e}")))?;
            trees.insert(rel.clone(), normalise(t));
            files.insert(module_path(&rel), rel);
        }
        let mut s = Sources {
            files,
            trees,
            scopes: BTreeMap::new(),
        };
        // A scope resolves its `use` items against every file's module path: all are known.
        s.scopes = s
            .trees
            .iter()
            .map(|(rel, trees)| (rel.clone(), s.scope(rel, trees)))
            .collect();
        Ok(s)
    }

    /// Stage kind → the files (and data files) its results depend on, sorted.
    pub fn closures(&self) -> BTreeMap<String, Vec<String>> {
        self.reasons()
            .into_iter()
            .map(|(k, why)| (k, why.into_keys().collect()))
            .collect()
    }

    /// Stage kind → each file of its closure → the file whose code names it (itself for a
    /// root): the chain that explains why a file is in a closure.
    pub fn reasons(&self) -> BTreeMap<String, BTreeMap<String, String>> {
        let edges = self.edges();
        let mut out = BTreeMap::new();
        for (rel, trees) in &self.trees {
            for (kind, roots) in self.kinds(rel, trees) {
                let mut why: BTreeMap<String, String> = BTreeMap::new();
                let mut queue: std::collections::VecDeque<(String, String)> =
                    roots.into_iter().map(|r| (r.clone(), r)).collect();
                while let Some((f, from)) = queue.pop_front() {
                    if why.contains_key(&f) {
                        continue;
                    }
                    why.insert(f.clone(), from);
                    for next in edges.get(&f).into_iter().flatten() {
                        queue.push_back((next.clone(), f.clone()));
                    }
                }
                out.insert(kind, why);
            }
        }
        out
    }

    /// File → the files it depends on directly.
    fn edges(&self) -> BTreeMap<String, BTreeSet<String>> {
        let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        let mut defined: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        let mut impls: Vec<(String, Vec<String>)> = Vec::new();
        for (rel, trees) in &self.trees {
            let e = edges.entry(rel.clone()).or_default();
            let scope = &self.scopes[rel];
            visit(trees, &mut |list| {
                for k in 0..list.len() {
                    if let Some(p) = path_at(list, k) {
                        e.extend(self.resolve(scope, &p).map(|(f, _)| f));
                    }
                    if let Some(data) = include_at(list, k) {
                        let dir = rel.rsplit_once('/').map_or("", |(d, _)| d);
                        e.insert(lexical(&format!("{dir}/{data}")));
                    }
                }
            });
            e.extend(scope.items.values().cloned());
            e.extend(
                scope
                    .modules
                    .values()
                    .filter_map(|m| self.files.get(m))
                    .cloned(),
            );
            e.remove(rel);
            for (k, t) in trees.iter().enumerate() {
                if let Some(w) = t.word() {
                    if ["struct", "enum", "trait", "union", "type"].contains(&w) {
                        if let Some(name) = trees.get(k + 1).and_then(Tree::word) {
                            defined.entry(name.into()).or_default().insert(rel.clone());
                        }
                    }
                    if w == "impl" {
                        if let Some(path) = impl_self_type(&trees[k + 1..]) {
                            impls.push((rel.clone(), path));
                        }
                    }
                }
            }
        }
        // An impl of a type defined elsewhere is part of that type's code: the file that
        // defines it depends on the file that impls it. The type is found as the impl's file
        // names it (its own, imported, by path, through a glob), by name only as a last resort.
        for (file, path) in impls {
            let name = path.last().expect("a type name");
            let here = |f: &String| defined.get(name).is_some_and(|d| d.contains(f));
            if path.len() == 1 && here(&file) {
                continue;
            }
            let scope = &self.scopes[&file];
            let owners: BTreeSet<String> = match self.resolve(scope, &path) {
                Some((f, _)) => [f].into(),
                None => {
                    let globs: BTreeSet<String> = scope
                        .items
                        .iter()
                        .filter(|(k, f)| k.starts_with('*') && here(f))
                        .map(|(_, f)| f.clone())
                        .collect();
                    if globs.is_empty() {
                        defined.get(name).cloned().unwrap_or_default()
                    } else {
                        globs
                    }
                }
            };
            for def in owners.into_iter().filter(|d| *d != file) {
                edges.entry(def).or_default().insert(file.clone());
            }
        }
        edges
    }

    /// What names mean in a file: its module path, child modules, and what its `use` items
    /// bind (modules by path; other items by the file that defines them).
    fn scope(&self, rel: &str, trees: &[Tree]) -> Scope {
        let mut s = Scope {
            module: module_path(rel),
            children: BTreeSet::new(),
            modules: BTreeMap::new(),
            items: BTreeMap::new(),
        };
        for k in 0..trees.len() {
            if trees[k].is_word("mod") && trees.get(k + 2).is_some_and(|t| t.is_punct(";")) {
                s.children.extend(trees[k + 1].word().map(str::to_string));
            }
        }
        let mut leaves = Vec::new();
        visit(trees, &mut |list| {
            for k in 0..list.len() {
                if list[k].is_word("use") {
                    let end = list[k..]
                        .iter()
                        .position(|t| t.is_punct(";"))
                        .map_or(list.len(), |p| k + p);
                    use_leaves(&list[k + 1..end], &mut Vec::new(), &mut leaves);
                }
            }
        });
        for leaf in leaves {
            if let Some((file, module)) = self.resolve(&s, &leaf.path) {
                match (leaf.alias, module) {
                    (Some(a), Some(m)) => {
                        s.modules.insert(a, m);
                    }
                    (Some(a), None) => {
                        s.items.insert(a, file);
                    }
                    (None, _) => {
                        s.items.insert(format!("*{}", leaf.path.join("::")), file);
                    }
                }
            }
        }
        s
    }

    /// The file a path leads to in this crate, and the module path if the whole path is a
    /// module; None for std's and other crates' paths and for local names.
    fn resolve(&self, s: &Scope, path: &[String]) -> Option<(String, Option<Vec<String>>)> {
        let head = path.first()?;
        let (mut base, rest): (Vec<String>, &[String]) = match head.as_str() {
            "crate" => (Vec::new(), &path[1..]),
            "self" => (s.module.clone(), &path[1..]),
            "super" => {
                let ups = path.iter().take_while(|p| *p == "super").count();
                let keep = s.module.len().checked_sub(ups)?;
                (s.module[..keep].to_vec(), &path[ups..])
            }
            h if s.children.contains(h) => (s.module.clone(), path),
            h if s.modules.contains_key(h) => (s.modules[h].clone(), &path[1..]),
            h if s.items.contains_key(h) => return Some((s.items[h].clone(), None)),
            _ => return None,
        };
        let mut whole = true;
        for seg in rest {
            let mut next = base.clone();
            next.push(seg.clone());
            if self.files.contains_key(&next) {
                base = next;
            } else {
                whole = false;
                break;
            }
        }
        let file = self.files.get(&base)?.clone();
        Some((file, whole.then_some(base)))
    }

    /// The stage kinds a file defines (`StageKind { name: "…", params: …, run: …, … }`) and
    /// the files their `params` and `run` name.
    fn kinds(&self, rel: &str, trees: &[Tree]) -> Vec<(String, BTreeSet<String>)> {
        let scope = &self.scopes[rel];
        let mut out = Vec::new();
        visit(trees, &mut |list| {
            for k in 0..list.len() {
                let Some(Tree::Group('{', body)) = list.get(k + 1) else {
                    continue;
                };
                if !list[k].is_word("StageKind") {
                    continue;
                }
                let fields = fields(body);
                let Some(Tree::Lit(name)) = fields.get("name").and_then(|v| v.first()) else {
                    continue;
                };
                let mut roots = BTreeSet::new();
                for f in ["params", "run"] {
                    for (j, t) in fields.get(f).into_iter().flatten().enumerate() {
                        let v = &fields[f];
                        let Some(p) = path_at(v, j).or_else(|| t.word().map(|w| vec![w.into()]))
                        else {
                            continue;
                        };
                        if j > 0 && v[j - 1].is_punct(":") {
                            continue; // inside a path already read
                        }
                        match self.resolve(scope, &p) {
                            Some((file, _)) => roots.insert(file),
                            None => roots.insert(rel.to_string()), // defined here
                        };
                    }
                }
                out.push((name.trim_matches('"').to_string(), roots));
            }
        });
        out
    }
}

struct Scope {
    module: Vec<String>,
    children: BTreeSet<String>,
    modules: BTreeMap<String, Vec<String>>,
    items: BTreeMap<String, String>,
}

fn walk(dir: &Path, root: &Path, out: &mut Vec<String>) -> io::Result<()> {
    for entry in fs::read_dir(dir)? {
        let p = entry?.path();
        if p.is_dir() {
            walk(&p, root, out)?;
        } else {
            let rel = p.strip_prefix(root).unwrap_or(&p);
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
    Ok(())
}

/// `src/a/b.rs` and `src/a/b/mod.rs` → [a, b]; `src/lib.rs` → [].
fn module_path(rel: &str) -> Vec<String> {
    let stem = rel.trim_start_matches("src/").trim_end_matches(".rs");
    let mut p: Vec<String> = stem.split('/').map(str::to_string).collect();
    if matches!(p.last().map(String::as_str), Some("mod" | "lib" | "main")) {
        p.pop();
    }
    p
}

/// Calls `f` on a token list and on every group's list inside it.
fn visit(trees: &[Tree], f: &mut dyn FnMut(&[Tree])) {
    f(trees);
    for t in trees {
        if let Tree::Group(_, body) = t {
            visit(body, f);
        }
    }
}

/// The path `a::b::c` starting at `k` (not in the middle of one), if there is one.
fn path_at(list: &[Tree], k: usize) -> Option<Vec<String>> {
    let sep = |j: usize| {
        list.get(j).is_some_and(|t| t.is_punct(":"))
            && list.get(j + 1).is_some_and(|t| t.is_punct(":"))
    };
    if k >= 2 && sep(k - 2) {
        return None;
    }
    let mut p = vec![list.get(k)?.word()?.to_string()];
    let mut j = k + 1;
    while sep(j) {
        match list.get(j + 2).and_then(Tree::word) {
            Some(w) => p.push(w.to_string()),
            None => break,
        }
        j += 3;
    }
    (p.len() > 1).then_some(p)
}

/// `include_bytes!("x")` / `include_str!("x")` at `k`: the relative path.
fn include_at(list: &[Tree], k: usize) -> Option<String> {
    let w = list.get(k)?.word()?;
    if !(w == "include_bytes" || w == "include_str") || !list.get(k + 1)?.is_punct("!") {
        return None;
    }
    match list.get(k + 2)? {
        Tree::Group('(', a) => match a.first()? {
            Tree::Lit(l) => Some(l.trim_matches('"').to_string()),
            _ => None,
        },
        _ => None,
    }
}

/// The leaves of a `use` tree (`a::{b, c::d as e, f::*}`), prefixed.
fn use_leaves(t: &[Tree], prefix: &mut Vec<String>, out: &mut Vec<UseLeaf>) {
    let mut path = prefix.clone();
    let mut k = 0;
    while k < t.len() {
        match &t[k] {
            Tree::Word(w) if w == "as" => {
                let alias = t.get(k + 1).and_then(Tree::word).map(str::to_string);
                out.push(UseLeaf { path, alias });
                return;
            }
            Tree::Word(w) => path.push(w.clone()),
            Tree::Punct(p) if p == "*" => {
                out.push(UseLeaf { path, alias: None });
                return;
            }
            Tree::Group('{', body) => {
                for part in body.split(|x| x.is_punct(",")) {
                    use_leaves(part, &mut path.clone(), out);
                }
                return;
            }
            _ => {}
        }
        k += 1;
    }
    if let Some(last) = path.last().cloned() {
        // `use a::b::{self}` binds `b`.
        let alias = if last == "self" {
            path.pop();
            path.last().cloned()
        } else {
            Some(last)
        };
        out.push(UseLeaf { path, alias });
    }
}

/// `name: value, …` of a struct literal's body.
fn fields(body: &[Tree]) -> BTreeMap<String, Vec<Tree>> {
    let mut out = BTreeMap::new();
    for part in body.split(|t| t.is_punct(",")) {
        if let [Tree::Word(name), colon, value @ ..] = part {
            if colon.is_punct(":") {
                out.insert(name.clone(), value.to_vec());
            }
        }
    }
    out
}

/// The self type's path of an `impl` whose tokens follow: `impl<T> Tr<T> for a::Ty<T> {`
/// → `a::Ty`; `impl Ty {` → `Ty`.
fn impl_self_type(t: &[Tree]) -> Option<Vec<String>> {
    let mut k = 0;
    if t.first()?.is_punct("<") {
        let mut depth = 0;
        while k < t.len() {
            if t[k].is_punct("<") {
                depth += 1;
            } else if t[k].is_punct(">") && !(k > 0 && t[k - 1].is_punct("-")) {
                depth -= 1;
                if depth == 0 {
                    k += 1;
                    break;
                }
            }
            k += 1;
        }
    }
    let end = t[k..]
        .iter()
        .position(|x| matches!(x, Tree::Group('{', _)) || x.is_word("where"))
        .map_or(t.len(), |p| k + p);
    let head = &t[k..end];
    let ty = match head.iter().position(|x| x.is_word("for")) {
        Some(f) => &head[f + 1..],
        None => head,
    };
    let stop = ty.iter().position(|x| x.is_punct("<")).unwrap_or(ty.len());
    let path: Vec<String> = ty[..stop]
        .iter()
        .filter_map(Tree::word)
        .filter(|w| !w.starts_with('\'') && *w != "dyn" && *w != "mut")
        .map(str::to_string)
        .collect();
    (!path.is_empty()).then_some(path)
}

/// A `/`-separated relative path with its `.` and `..` components resolved (an
/// `include_bytes!("../x")` names the file its closure lists).
fn lexical(path: &str) -> String {
    let mut parts: Vec<&str> = Vec::new();
    for c in path.split('/') {
        match c {
            "." | "" => {}
            ".." if parts.last().is_some_and(|p| *p != "..") => {
                parts.pop();
            }
            _ => parts.push(c),
        }
    }
    parts.join("/")
}
