//! Questions to the store: `status`, `log`, `why`, `provenance`, `verify`, `gc`.

use clap::Args;
use std::path::{Path, PathBuf};

use memjam::pipeline::queries;
use memjam::pipeline::short;

use super::common::{code_hash, load_plan, object_prefix, plan_or_quick, read_events, StoreArg};
use super::{failed, Failure};
use memjam::pipeline::plan::Plan;

#[derive(Args)]
pub struct StatusArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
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
    #[arg(value_hint = clap::ValueHint::FilePath)]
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
    /// Pipeline files whose objects stay (default: pipelines/*.toml, the embedded default
    /// scene and every pipeline file a run on this store read that is still on disk; then
    /// nothing is removed without --yes).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipelines: Vec<PathBuf>,
    /// Say what would be removed, remove nothing.
    #[arg(short = 'n', long)]
    dry_run: bool,
    /// Remove what no default pipeline reaches (needed when no pipeline is named).
    #[arg(short, long)]
    yes: bool,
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
    let store = a.store.open_existing()?;
    let named = !a.pipelines.is_empty();
    let plans = if named {
        a.pipelines
            .iter()
            .map(|f| load_plan(f))
            .collect::<Result<Vec<_>, _>>()?
    } else {
        default_pipelines(&store)?
    };
    let dry_run = a.dry_run || !(named || a.yes);
    let dead = queries::unreachable(&plans, &store, &code_hash).map_err(Failure::Run)?;
    let verb = if dry_run { "would remove" } else { "removed" };
    for k in &dead {
        if !dry_run {
            store.remove(k).map_err(failed)?;
        }
        println!("{verb} {k}");
    }
    let leftovers = store.clean_tmp(dry_run).map_err(failed)?;
    for t in &leftovers {
        println!("{verb} tmp/{t}");
    }
    let dry = if dry_run { " (dry run)" } else { "" };
    println!("{} unreachable objects{dry}", dead.len());
    println!(
        "{} leftovers of dead processes in tmp/{dry}",
        leftovers.len()
    );
    if dry_run && !a.dry_run && !(dead.is_empty() && leftovers.is_empty()) {
        println!(
            "nothing removed: with no pipeline named, pass --yes to remove what the {} default \
             pipelines above do not reach",
            plans.len()
        );
    }
    Ok(())
}

/// gc's pipelines when none is named: pipelines/*.toml, the embedded default scene, and every
/// pipeline file a run on this store recorded that is still on disk (a study whose file lives
/// outside pipelines/ keeps its objects). Each is named on stdout.
fn default_pipelines(store: &memjam::pipeline::store::Store) -> Result<Vec<Plan>, Failure> {
    let mut files: std::collections::BTreeSet<PathBuf> = match std::fs::read_dir("pipelines") {
        Ok(dir) => dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .filter_map(|p| std::fs::canonicalize(p).ok())
            .collect(),
        Err(_) => Default::default(),
    };
    let mut gone = std::collections::BTreeSet::new();
    for e in read_events(store) {
        let Some(f) = e.pipeline_file else { continue };
        if f.ends_with("(embedded)") {
            continue;
        }
        let p = PathBuf::from(&f);
        if p.is_file() {
            files.insert(p);
        } else {
            gone.insert(f);
        }
    }
    let mut plans = vec![plan_or_quick(None)?];
    println!("keeps what these pipelines reach: the embedded default scene");
    for f in &files {
        println!("  {}", f.display());
        plans.push(load_plan(f)?);
    }
    for f in &gone {
        eprintln!("memjam: warning: {f}, recorded by an earlier run, is gone: its objects count as unreachable");
    }
    Ok(plans)
}
