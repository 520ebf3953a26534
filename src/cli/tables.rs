//! Tables by stage name, for the tools users already have: `table` (one stored table as
//! Parquet, CSV or JSON) and `catalog` (a folder DuckDB, polars and pandas read in one line).

use clap::Args;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use std::collections::BTreeMap;

use memjam::pipeline::plan::Plan;
use memjam::pipeline::queries;
use memjam::pipeline::store::Manifest;
use memjam::pipeline::table::{Table, Values};

use super::common::{code_hash, load_plan, stored_manifest, StoreArg};
use super::{failed, Failure};

#[derive(Args)]
pub struct TableArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// A stage of the pipeline (as `memjam status` names it).
    stage: String,
    /// Which of the stage's tables (default: its only one; otherwise the error lists them).
    table: Option<String>,
    /// parquet (the stored bytes, checked), csv (a header row; missing values empty) or json
    /// (an array of row objects; missing values null).
    #[arg(long, default_value = "csv", value_parser = ["parquet", "csv", "json"])]
    format: String,
    /// Output file (default: standard output).
    #[arg(short, long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct CatalogArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// The folder to write: KIND/TABLE/stage=NAME/K=V/…/TABLE.parquet links into the store
    /// (a hive-partitioned dataset per stage kind and table; K=V are the parameters, the
    /// stage's own or inherited from upstream, that tell the kind's stages apart: seed,
    /// phi_max, phi, …) and catalog.csv (one row per stored table: stage, kind, key,
    /// table, rows, path, then those parameters).
    #[arg(short, long, default_value = "catalog", value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    store: StoreArg,
}

fn tables_of(m: &Manifest) -> Vec<String> {
    m.files
        .iter()
        .filter_map(|f| f.name.strip_suffix(".parquet").map(str::to_string))
        .collect()
}

pub fn table(a: TableArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    let m = stored_manifest(&plan, &store, &a.stage)?;
    let names = tables_of(&m);
    let name = match (&a.table, names.as_slice()) {
        (Some(t), _) if names.contains(t) => t.clone(),
        (None, [only]) => only.clone(),
        (t, _) => {
            return Err(Failure::Input(format!(
                "stage '{}' ({}) has the tables {}{}",
                a.stage,
                m.kind,
                names.join(", "),
                match t {
                    Some(t) => format!("; '{t}' is not one of them"),
                    None => ": name one".into(),
                }
            )))
        }
    };
    let bytes = store
        .read_verified(&m, &format!("{name}.parquet"))
        .map_err(failed)?;
    let out = match a.format.as_str() {
        "parquet" => bytes,
        fmt => {
            let t = Table::from_parquet(&bytes).map_err(failed)?;
            if fmt == "json" {
                to_json(&t)
            } else {
                to_csv(&t)
            }
            .into_bytes()
        }
    };
    match a.out {
        Some(f) => super::common::write_output(&f, &out),
        None => {
            use std::io::Write;
            std::io::stdout().write_all(&out).map_err(failed)
        }
    }
}

/// Row `r` of column `v` as a CSV field (NaN: empty) or a JSON value (NaN: null).
fn cell(v: &Values, r: usize, json: bool) -> String {
    let num = |x: f64| {
        if x.is_finite() {
            format!("{x:e}")
        } else if json || x.is_nan() {
            if json { "null" } else { "" }.to_string()
        } else {
            // ±∞ have no JSON form; CSV readers know these words.
            if x > 0.0 { "inf" } else { "-inf" }.to_string()
        }
    };
    match v {
        Values::F64(v) => num(v[r]),
        Values::I64(v) => v[r].to_string(),
        Values::U64(v) => v[r].to_string(),
        Values::Bool(v) => v[r].to_string(),
        Values::Str(v) if json => serde_json::Value::from(v[r].as_str()).to_string(),
        Values::Str(v) => csv_field(&v[r]),
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub(super) fn to_csv(t: &Table) -> String {
    let mut out = String::new();
    let head: Vec<String> = t.columns.iter().map(|c| csv_field(&c.name)).collect();
    out.push_str(&head.join(","));
    out.push('\n');
    for r in 0..t.rows() {
        let row: Vec<String> = t
            .columns
            .iter()
            .map(|c| cell(&c.values, r, false))
            .collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

fn to_json(t: &Table) -> String {
    let mut out = String::from("[");
    for r in 0..t.rows() {
        out.push_str(if r == 0 { "\n  {" } else { ",\n  {" });
        for (k, c) in t.columns.iter().enumerate() {
            let sep = if k == 0 { "" } else { ", " };
            let name = serde_json::Value::from(c.name.as_str());
            let _ = write!(out, "{sep}{name}: {}", cell(&c.values, r, true));
        }
        out.push('}');
    }
    out.push_str("\n]\n");
    out
}

/// The scalar parameters of an instance and of everything upstream of it, upstream first;
/// the nearest stage's value wins, and a key whose upstream branches disagree (a fit over
/// many seeds) is left out.
fn lineage(plan: &Plan, name: &str) -> Vec<(String, String)> {
    let Some(inst) = plan.get(name) else {
        return Vec::new();
    };
    let mut out: Vec<(String, String)> = Vec::new();
    let mut conflicting = std::collections::BTreeSet::new();
    for up in inst.inputs.values() {
        for (k, v) in lineage(plan, up) {
            match out.iter().find(|(q, _)| *q == k) {
                Some((_, w)) if *w != v => {
                    conflicting.insert(k);
                }
                Some(_) => {}
                None => out.push((k, v)),
            }
        }
    }
    out.retain(|(k, _)| !conflicting.contains(k));
    if let Some(own) = inst.params.as_object() {
        for (k, v) in own {
            let v = match v {
                serde_json::Value::String(s) => s.clone(),
                serde_json::Value::Number(_) | serde_json::Value::Bool(_) => v.to_string(),
                _ => continue,
            };
            match out.iter_mut().find(|(q, _)| q == k) {
                Some(slot) => slot.1 = v,
                None => out.push((k.clone(), v)),
            }
        }
    }
    out
}

/// Per stage kind, the lineage parameters that tell its instances apart (present in all of
/// them, not all equal), in lineage order: the catalog's partition keys.
fn partition_keys(plan: &Plan) -> BTreeMap<&str, Vec<String>> {
    let mut by_kind: BTreeMap<&str, Vec<Vec<(String, String)>>> = BTreeMap::new();
    for inst in &plan.instances {
        by_kind
            .entry(inst.kind.name)
            .or_default()
            .push(lineage(plan, &inst.name));
    }
    by_kind
        .into_iter()
        .map(|(kind, all)| {
            let keys = all[0]
                .iter()
                .map(|(k, _)| k.clone())
                .filter(|k| {
                    let values: Vec<Option<&String>> = all
                        .iter()
                        .map(|l| l.iter().find(|(q, _)| q == k).map(|(_, v)| v))
                        .collect();
                    values.iter().all(Option::is_some) && values.iter().any(|v| *v != values[0])
                })
                .collect();
            (kind, keys)
        })
        .collect()
}

/// A value as a folder name: no separators, no `=`.
fn folder_value(v: &str) -> String {
    v.chars()
        .map(|c| {
            if matches!(c, '/' | '\\' | '=') {
                '_'
            } else {
                c
            }
        })
        .collect()
}

pub fn catalog(a: CatalogArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    let (keys, stored) = queries::current_keys(&plan, &store, &code_hash);
    // A corrupt object is not catalogued as if it were merely missing: the catalog would
    // look complete with a hole in it.
    let corrupt: Vec<String> = plan
        .instances
        .iter()
        .filter_map(|i| {
            let why = store.corrupt(keys.get(&i.name)?)?;
            Some(format!("{} ({why})", i.name))
        })
        .collect();
    if !corrupt.is_empty() {
        return Err(Failure::Run(format!(
            "stored objects are corrupt: {}; run `memjam verify` to quarantine them, then the \
             pipeline to recompute them",
            corrupt.join(", ")
        )));
    }
    let io = |p: &Path, e: std::io::Error| Failure::Run(format!("{}: {e}", p.display()));
    std::fs::create_dir_all(&a.out).map_err(|e| io(&a.out, e))?;
    let partitions = partition_keys(&plan);
    let mut columns: Vec<&String> = Vec::new();
    for k in partitions.values().flatten() {
        if !columns.contains(&k) {
            columns.push(k);
        }
    }
    let mut rows = String::from("stage,kind,key,table,rows,path");
    for c in &columns {
        let _ = write!(rows, ",{}", csv_field(c));
    }
    rows.push('\n');
    // Each table is read once, checked against its manifest: a link never points at bytes
    // that are not the key's.
    let mut count = 0;
    let mut written = std::collections::BTreeSet::new();
    for inst in &plan.instances {
        let Some(m) = stored.get(&inst.name) else {
            continue;
        };
        let values = lineage(&plan, &inst.name);
        let value = |k: &str| values.iter().find(|(q, _)| q == k).map(|(_, v)| v.as_str());
        for name in tables_of(m) {
            let file = store.object_dir(&m.key).join(format!("{name}.parquet"));
            let file = std::fs::canonicalize(&file).map_err(|e| io(&file, e))?;
            let mut dir = a
                .out
                .join(&m.kind)
                .join(&name)
                .join(format!("stage={}", folder_value(&inst.name)));
            for k in &partitions[inst.kind.name] {
                dir = dir.join(format!("{k}={}", folder_value(value(k).unwrap_or(""))));
            }
            std::fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
            let link = dir.join(format!("{name}.parquet"));
            let _ = std::fs::remove_file(&link);
            std::os::unix::fs::symlink(&file, &link).map_err(|e| io(&link, e))?;
            written.insert(link.clone());
            let bytes = store
                .read_verified(m, &format!("{name}.parquet"))
                .map_err(failed)?;
            let n = Table::from_parquet(&bytes).map_err(failed)?.rows();
            let _ = write!(
                rows,
                "{},{},{},{},{n},{}",
                csv_field(&inst.name),
                m.kind,
                m.key,
                name,
                csv_field(&file.display().to_string())
            );
            for c in &columns {
                let _ = write!(rows, ",{}", csv_field(value(c).unwrap_or("")));
            }
            rows.push('\n');
            count += 1;
        }
    }
    let cat = a.out.join("catalog.csv");
    super::common::write_output(&cat, rows.as_bytes())?;
    let stale = remove_stale_links(&a.out, &written).map_err(|e| io(&a.out, e))?;
    eprintln!(
        "{count} tables of {} stored stages of '{}' in {} (catalog.csv lists them){}",
        stored.len(),
        plan.name,
        a.out.display(),
        if stale > 0 {
            format!("; removed {stale} links of an earlier catalog in that folder")
        } else {
            String::new()
        }
    );
    Ok(())
}

/// Removes the table links under `out` that this catalog did not write: an earlier catalog's
/// (another pipeline's, or stages this scene no longer has) would make a hive dataset mix
/// partition layouts, which DuckDB refuses. Only links to `.parquet` files in a store's
/// objects/ go, and the folders that held only such links. A user's own files and folders
/// are never touched.
fn remove_stale_links(
    out: &Path,
    written: &std::collections::BTreeSet<PathBuf>,
) -> std::io::Result<usize> {
    /// Removes the stale links under `dir`; returns how many, and whether `dir` is left
    /// empty. A folder goes only when it held such links and nothing else.
    fn walk(
        dir: &Path,
        written: &std::collections::BTreeSet<PathBuf>,
    ) -> std::io::Result<(usize, bool)> {
        let (mut removed, mut empty) = (0, true);
        for e in std::fs::read_dir(dir)? {
            let path = e?.path();
            let meta = std::fs::symlink_metadata(&path)?;
            if meta.is_dir() {
                let (r, left_empty) = walk(&path, written)?;
                removed += r;
                if r > 0 && left_empty {
                    std::fs::remove_dir(&path)?;
                } else {
                    empty = false;
                }
                continue;
            }
            let ours = meta.is_symlink()
                && path.extension().is_some_and(|x| x == "parquet")
                && std::fs::read_link(&path)?
                    .components()
                    .any(|c| c.as_os_str() == "objects");
            if ours && !written.contains(&path) {
                std::fs::remove_file(&path)?;
                removed += 1;
            } else {
                empty = false;
            }
        }
        Ok((removed, empty))
    }
    let mut removed = 0;
    for e in std::fs::read_dir(out)? {
        let path = e?.path();
        if std::fs::symlink_metadata(&path)?.is_dir() {
            let (r, left_empty) = walk(&path, written)?;
            removed += r;
            if r > 0 && left_empty {
                std::fs::remove_dir(&path)?;
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_values_are_empty_in_csv_and_null_in_json() {
        let t = Table::new()
            .f64("x", "1", vec![1.5, f64::NAN])
            .str("s", vec!["a,b".into(), "q\"".into()]);
        assert_eq!(to_csv(&t), "x,s\n1.5e0,\"a,b\"\n,\"q\"\"\"\n");
        let v: serde_json::Value = serde_json::from_str(&to_json(&t)).unwrap();
        assert_eq!(v[1]["x"], serde_json::Value::Null);
        assert_eq!(v[1]["s"], "q\"");
        assert_eq!(v[0]["x"], 1.5);
    }
}
