//! What a run produced: `constants`, `predict`, `report`, `export`.

use clap::Args;
use std::path::PathBuf;

use memjam::dem::EngineConfig;
use memjam::formats::export::Format;
use memjam::pipeline::run::RunOptions;
use memjam::pipeline::short;
use memjam::pipeline::store::plain_file_name;
use memjam::report::constants::{constants_json, constants_text, num};

use super::common::{
    code_hash, load_plan, object_prefix, only_stage_of_kind, plan_or_quick, read_events,
    stored_manifest, stored_table, StoreArg,
};
use super::{failed, Failure};

#[derive(Args)]
pub struct ConstantsArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// One JSON object keyed by constant name.
    #[arg(long)]
    json: bool,
    /// The fit stage to read (default: the pipeline's only one).
    #[arg(long)]
    stage: Option<String>,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct PredictArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// Whose constants the model ran with: ours (our fit, the paper's where ours are
    /// missing) or the paper's.
    #[arg(long, default_value = "ours", value_parser = ["ours", "paper"])]
    constants: String,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct ReportArgs {
    /// A pipeline file (default: the embedded pipelines/quick.toml).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: Option<PathBuf>,
    /// Where index.html, README.md and the figures go.
    #[arg(short, long, default_value = "report", value_name = "DIR")]
    out: PathBuf,
    /// The report stage (default: the pipeline's only one).
    #[arg(long)]
    stage: Option<String>,
    /// Include `memjam bench accuracy`'s results (its --out folder: the one-knob sweep's,
    /// the rate laws' (`--knob rate-law`), or both).
    #[arg(long, value_name = "DIR")]
    accuracy: Option<PathBuf>,
    /// Stages run side by side (0: the number of cores).
    #[arg(short, long, default_value_t = 0)]
    jobs: usize,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct ExportArgs {
    /// An object (key prefix or a path inside the store), or with --pipeline a stage name.
    object: String,
    /// Read OBJECT as a stage of this pipeline file (as `memjam table` names them), e.g.
    /// `memjam export prepare@s1 --pipeline pipelines/quick.toml`.
    #[arg(value_hint = clap::ValueHint::FilePath, long, value_name = "FILE")]
    pipeline: Option<PathBuf>,
    /// vtu (ParaView), xyz (extended XYZ, OVITO), network (the strong-force network as VTK
    /// polylines), lammps-data (a `read_data` file, atom_style sphere, units si), lammps-dump
    /// (one frame of a text dump: OVITO, LAMMPS `rerun`; with the spins of a frictional
    /// state), lammps-dump-local (the contacts as a local dump, OVITO's bonds: ids, branch,
    /// force, sliding and the tangential spring each keeps).
    #[arg(long, default_value = "vtu", value_parser = ["vtu", "xyz", "network", "lammps-data", "lammps-dump", "lammps-dump-local"])]
    format: String,
    /// Which state of the object: the name of one of its JSON states (NAME.json).
    #[arg(long, default_value = "state")]
    state: String,
    /// Output file (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    store: StoreArg,
}

pub fn constants(a: ConstantsArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    let fit = only_stage_of_kind(&plan, "fit", a.stage.as_deref())?;
    let t = stored_table(&plan, &store, fit, "constants")?;
    if a.json {
        println!("{}", constants_json(&t).map_err(failed)?);
    } else {
        print!("{}", constants_text(&t).map_err(failed)?);
    }
    Ok(())
}

pub fn predict(a: PredictArgs) -> Result<(), Failure> {
    let stage = if a.constants == "paper" {
        "predict@paper"
    } else {
        "predict"
    };
    let plan = load_plan(&a.pipeline)?;
    let store = a.store.open_existing()?;
    let t = stored_table(&plan, &store, stage, "rms")?;
    let proto = t.get_str("protocol").map_err(failed)?;
    let qty = t.get_str("quantity").map_err(failed)?;
    let rms = t.get_f64("rms").map_err(failed)?;
    let n = t.get_u64("points").map_err(failed)?;
    println!("{stage}: model − DEM, RMS per quantity");
    for k in 0..t.rows() {
        println!(
            "{:<10} {:<11} {:>12} over {} samples",
            proto[k],
            qty[k],
            num(rms[k]),
            n[k]
        );
    }
    Ok(())
}

pub fn report(a: ReportArgs) -> Result<(), Failure> {
    let plan = plan_or_quick(a.pipeline.as_deref())?;
    let name = only_stage_of_kind(&plan, "report", a.stage.as_deref())?.to_string();
    let opts = RunOptions {
        targets: vec![name.clone()],
        jobs: a.jobs,
        verbose: true,
        ..RunOptions::default()
    };
    let summary = super::run::run_plan(&plan, &a.store, &opts)?;
    let st = a.store.open_existing()?;
    let w = memjam::report::assemble::write(
        &plan,
        &st,
        &read_events(&st),
        &code_hash,
        &summary,
        &name,
        &a.out,
        a.accuracy.as_deref(),
    )
    .map_err(Failure::Run)?;
    println!(
        "wrote {} ({} figures, {} constants)",
        w.index.display(),
        w.figures,
        w.constants
    );
    Ok(())
}

pub fn export(a: ExportArgs) -> Result<(), Failure> {
    let format: Format = a.format.parse().map_err(Failure::Input)?;
    let store = a.store.open_existing()?;
    let m = match &a.pipeline {
        Some(p) => stored_manifest(&load_plan(p)?, &store, &a.object)?,
        None => {
            let key = store.resolve(&object_prefix(&a.object))?;
            store.manifest(&key).map_err(failed)?
        }
    };
    let key = m.key.clone();
    // --state names one of this object's files, nothing else: no path, no other object.
    let file = format!("{}.json", a.state);
    let states: Vec<&str> = m
        .files
        .iter()
        .filter_map(|f| f.name.strip_suffix(".json"))
        .collect();
    if !plain_file_name(&file) || !states.contains(&a.state.as_str()) {
        return Err(Failure::Input(format!(
            "--state {:?}: object {} ({}) has no state of that name (its JSON documents: {})",
            a.state,
            short(&key),
            m.kind,
            if states.is_empty() {
                "none".to_string()
            } else {
                states.join(", ")
            }
        )));
    }
    // A state whose relaxation stopped at its step limit is exported all the same, but not
    // silently: its summary's `converged` (relax) or `relaxed` (prepare) says so.
    if m.files.iter().any(|f| f.name == "summary.json") {
        let summary: Option<serde_json::Value> = store
            .read_verified(&m, "summary.json")
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok());
        let calm = summary.as_ref().and_then(|v| {
            v.get("converged")
                .or_else(|| v.get("relaxed"))
                .and_then(serde_json::Value::as_bool)
        });
        if calm == Some(false) {
            eprintln!(
                "warning: object {} ({}) stopped its relaxation at the step limit before the kinetic-energy criterion held (summary.json); the exported state is not at rest",
                short(&key),
                m.kind
            );
        }
    }
    let bytes = store.read_verified(&m, &file).map_err(failed)?;
    let text = String::from_utf8_lossy(&bytes);
    let s = memjam::dem::State::from_json(&text).map_err(|e| {
        Failure::Input(format!(
            "{file} of {} is not a particle state: {e}",
            short(&key)
        ))
    })?;
    let mut e = memjam::dem::Engine::new(s, EngineConfig::default()).map_err(failed)?;
    let contacts = e.contacts().map_err(failed)?;
    let doc = memjam::formats::export::export(e.state(), &contacts, format, 2.2);
    match a.out {
        Some(f) => super::common::write_output(&f, doc.as_bytes())?,
        None => print!("{doc}"),
    }
    Ok(())
}
