//! Questions to the store: `status`, `log`, `why`, `provenance`, `verify`, `gc`.

use clap::Args;
use std::path::{Path, PathBuf};

use memjam::pipeline::queries;
use memjam::pipeline::short;

use super::common::{code_hash, load_plan, object_prefix, read_events, StoreArg};
use super::{failed, Failure};

#[derive(Args)]
pub struct StatusArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    pipeline: PathBuf,
    /// One JSON object: the pipeline's name and every stage's state, key and cost.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct LogArgs {
    /// Only the records of this stage.
    stage: Option<String>,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct WhyArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    pipeline: PathBuf,
    /// The stage to explain.
    stage: String,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct ProvenanceArgs {
    /// A key prefix (6 characters at least), a path inside the store, or any file memjam
    /// wrote (a report's figure, an exported table): found by its content.
    object: String,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct VerifyArgs {
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct GcArgs {
    /// Pipeline files whose objects stay (default: pipelines/*.toml).
    pipelines: Vec<PathBuf>,
    /// Say what would be removed, remove nothing.
    #[arg(long)]
    dry_run: bool,
    #[command(flatten)]
    store: StoreArg,
}

pub fn status(a: StatusArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    let st = queries::status(&plan, &store, &read_events(&store), &code_hash);
    if a.json {
        let v = serde_json::json!({ "pipeline": plan.name, "stages": st });
        println!("{v}");
        return Ok(());
    }
    for s in &st {
        println!(
            "{:<8} {:<28} {:<14} {:<12} {}",
            s.state,
            s.name,
            s.kind,
            s.key.as_deref().map_or("-", short),
            s.seconds.map_or(String::new(), |t| format!("{t:.2} s"))
        );
    }
    Ok(())
}

pub fn log(a: LogArgs) -> Result<(), Failure> {
    let store = a.store.open_existing()?;
    for e in read_events(&store) {
        if a.stage.as_ref().is_some_and(|s| *s != e.stage) {
            continue;
        }
        let mut extra = String::new();
        if let Some(s) = e.seconds {
            extra.push_str(&format!(" {s:.2} s"));
        }
        if let Some((d, t)) = e.progress {
            extra.push_str(&format!(" {d}/{t}"));
        }
        if e.resumed == Some(true) {
            extra.push_str(" resumed");
        }
        if let Some(err) = &e.error {
            extra.push_str(&format!(" error: {err}"));
        }
        println!(
            "{} {} {:<10} {:<28} {}{extra}",
            memjam::pipeline::progress::iso8601(e.t, true),
            e.run,
            serde_json::to_value(e.event)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            e.stage,
            short(&e.key)
        );
    }
    Ok(())
}

pub fn why(a: WhyArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    for line in queries::why(&plan, &store, &read_events(&store), &code_hash, &a.stage)? {
        println!("{line}");
    }
    Ok(())
}

pub fn provenance(a: ProvenanceArgs) -> Result<(), Failure> {
    let store = a.store.open_existing()?;
    let prefix = object_prefix(&a.object);
    let file = Path::new(&a.object);
    let key = if !memjam::pipeline::is_hash(&prefix) && file.is_file() {
        // A file outside the store: the object that holds these very bytes.
        let bytes =
            std::fs::read(file).map_err(|e| Failure::Input(format!("{}: {e}", file.display())))?;
        let hash = blake3::hash(&bytes).to_hex().to_string();
        let holders = queries::holders_of(&store, &hash);
        let Some((key, name)) = holders.first() else {
            return Err(Failure::Input(format!(
                "{}: no object of this store holds these bytes (written by another store, or \
                 edited since)",
                file.display()
            )));
        };
        println!("{} is {name} of object {}", file.display(), short(key));
        key.clone()
    } else {
        store.resolve(&prefix)?
    };
    for line in queries::provenance(&store, &key).map_err(Failure::Run)? {
        println!("{line}");
    }
    Ok(())
}

pub fn verify(a: VerifyArgs) -> Result<(), Failure> {
    let store = a.store.open_existing()?;
    let (n, bad) = queries::verify(&store).map_err(Failure::Run)?;
    for (k, why) in &bad {
        println!("corrupt {} ({why}): moved to quarantine", short(k));
    }
    println!("verified {n} objects, {} corrupt", bad.len());
    if bad.is_empty() {
        Ok(())
    } else {
        Err(Failure::Run(format!(
            "{} corrupt objects quarantined",
            bad.len()
        )))
    }
}

pub fn gc(a: GcArgs) -> Result<(), Failure> {
    let files = if a.pipelines.is_empty() {
        let mut v: Vec<PathBuf> = std::fs::read_dir("pipelines")
            .map_err(|e| format!("pipelines/: {e}"))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        v.sort();
        v
    } else {
        a.pipelines
    };
    let plans = files
        .iter()
        .map(|f| load_plan(f))
        .collect::<Result<Vec<_>, _>>()?;
    let store = a.store.open_existing()?;
    let dead = queries::unreachable(&plans, &store, &code_hash).map_err(Failure::Run)?;
    let verb = if a.dry_run { "would remove" } else { "removed" };
    for k in &dead {
        if !a.dry_run {
            store.remove(k).map_err(failed)?;
        }
        println!("{verb} {k}");
    }
    let leftovers = store.clean_tmp(a.dry_run).map_err(failed)?;
    for t in &leftovers {
        println!("{verb} tmp/{t}");
    }
    let dry = if a.dry_run { " (dry run)" } else { "" };
    println!("{} unreachable objects{dry}", dead.len());
    println!(
        "{} leftovers of dead processes in tmp/{dry}",
        leftovers.len()
    );
    Ok(())
}
