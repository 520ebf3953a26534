//! Running a pipeline: `run`, `reproduce-all`, `plan` (and its Slurm emitter), `run-key`.

use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;

use memjam::pipeline;
use memjam::pipeline::events::EventLog;
use memjam::pipeline::plan::Plan;
use memjam::pipeline::queries;
use memjam::pipeline::run::{RunOptions, RunSummary};
use memjam::pipeline::short;
use memjam::report::constants::constants_text;
use memjam::stages;

use super::common::{
    code_hash, load_plan, only_stage_of_kind, plan_or_quick, read_events, stored_table, StoreArg,
};
use super::{failed, signals, Failure};

#[derive(Args)]
pub struct RunArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// Run only what these stages or target groups need (default: the pipeline's targets).
    #[arg(long = "target", value_name = "STAGE|GROUP")]
    targets: Vec<String>,
    /// Run only these stages; their inputs must be stored already.
    #[arg(long, value_name = "STAGE")]
    only: Vec<String>,
    /// Recompute these stages even if they are cached.
    #[arg(long, value_name = "STAGE")]
    force: Vec<String>,
    /// Re-hash every cached result in full before using it (default: its files' sizes and
    /// times against its manifest; a mismatch is re-hashed, a corrupt result recomputed).
    #[arg(long)]
    verify: bool,
    /// Stages run side by side (0: the number of cores; each gets cores/jobs threads).
    #[arg(short, long, default_value_t = 0)]
    jobs: usize,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct ReproduceArgs {
    /// A pipeline file (default: the embedded pipelines/quick.toml).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: Option<PathBuf>,
    /// Stages run side by side (0: the number of cores).
    #[arg(short, long, default_value_t = 0)]
    jobs: usize,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct PlanArgs {
    /// The pipeline file (TOML: explicit stages or a [scene]).
    #[arg(value_hint = clap::ValueHint::FilePath)]
    pipeline: PathBuf,
    /// Engine throughput per core used for the time estimate [particle-steps/s]. Default:
    /// measured on this host once (a few seconds: N = 1000, one thread) and cached per CPU
    /// model, instruction set and engine code in $MEMJAM_CACHE_DIR, $XDG_CACHE_HOME/memjam
    /// or ~/.cache/memjam.
    #[arg(long)]
    throughput: Option<f64>,
    /// Measure this host's throughput again and replace the cached figure (one measured while
    /// the machine was busy is as slow as the machine was).
    #[arg(long, conflicts_with = "throughput")]
    recalibrate: bool,
    /// text (one line per stage, long input lists summarised), json, dot (Graphviz) or
    /// mermaid.
    #[arg(long, default_value = "text", value_parser = ["text", "json", "dot", "mermaid"])]
    format: String,
    /// Write the missing stages as Slurm job arrays into --out.
    #[arg(long, value_parser = ["slurm"])]
    emit: Option<String>,
    /// Where the sbatch scripts and submit.sh go (with --emit).
    #[arg(short, long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Only what these stages or groups need (default: the pipeline's targets).
    #[arg(long = "target", value_name = "STAGE|GROUP")]
    targets: Vec<String>,
    /// Slurm partition (letters, digits and _.-, commas between several).
    #[arg(long)]
    partition: Option<String>,
    /// Slurm account (letters, digits and _.-).
    #[arg(long)]
    account: Option<String>,
    /// Array tasks of one script running at once.
    #[arg(long, default_value_t = 8)]
    max_parallel: usize,
    /// CPUs of each DEM task (analysis tasks get one).
    #[arg(long, default_value_t = 2)]
    cpus_per_task: usize,
    /// Time limit = safety × the cost model's estimate (at least --min-minutes).
    #[arg(long, default_value_t = 3.0)]
    safety: f64,
    /// The shortest time limit of a task [minutes].
    #[arg(long, default_value_t = 10.0)]
    min_minutes: f64,
    #[command(flatten)]
    store: StoreArg,
}

#[derive(Args)]
pub struct RunKeyArgs {
    /// A planned id (or a unique prefix of one).
    key: String,
    #[command(flatten)]
    store: StoreArg,
}

/// Runs a plan into the store and prints the closing summary: the counts, then every stage
/// that failed or was not run, and why.
pub(super) fn run_plan(
    plan: &Plan,
    store: &StoreArg,
    opts: &RunOptions,
) -> Result<RunSummary, Failure> {
    let store = store.open()?;
    let log = EventLog::create(&store).map_err(failed)?;
    signals::install_stop_handlers();
    let summary = pipeline::run::run(plan, &store, &log, &code_hash, opts)?;
    println!("{}", summary.line());
    if summary.ok() {
        return Ok(summary);
    }
    for line in summary.problems() {
        eprintln!("  {line}");
    }
    let resumable = if signals::stopped() {
        "; interrupted stages resume from their checkpoints on the next run"
    } else {
        ""
    };
    Err(Failure::Run(format!(
        "pipeline '{}' did not complete{resumable}",
        plan.name
    )))
}

pub fn run(a: RunArgs) -> Result<(), Failure> {
    let opts = RunOptions {
        targets: a.targets,
        only: a.only,
        force: a.force,
        jobs: a.jobs,
        verbose: true,
        verify: a.verify,
    };
    run_plan(&load_plan(&a.pipeline)?, &a.store, &opts).map(|_| ())
}

pub fn reproduce_all(a: ReproduceArgs) -> Result<(), Failure> {
    let plan = plan_or_quick(a.pipeline.as_deref())?;
    let opts = RunOptions {
        jobs: a.jobs,
        verbose: true,
        ..RunOptions::default()
    };
    let summary = run_plan(&plan, &a.store, &opts)?;
    // The study's result: its constants, when the pipeline's targets fit them.
    if summary.results.iter().any(|r| r.kind == "fit") {
        let fit = only_stage_of_kind(&plan, "fit", None)?;
        let t = stored_table(&plan, &a.store.open()?, fit, "constants")?;
        println!();
        print!("{}", constants_text(&t).map_err(failed)?);
    }
    Ok(())
}

pub fn run_key(a: RunKeyArgs) -> Result<(), Failure> {
    let st = a.store.open()?;
    let log = EventLog::create(&st).map_err(failed)?;
    signals::install_stop_handlers();
    let summary = pipeline::slurm::run_key(&st, &a.key, &stages::Stages, &code_hash, &log)
        .map_err(Failure::Run)?;
    println!("{}", summary.line());
    if summary.ok() {
        Ok(())
    } else {
        for line in summary.problems() {
            eprintln!("  {line}");
        }
        Err(Failure::Run(format!(
            "planned stage {} did not complete",
            a.key
        )))
    }
}

/// The per-core throughput of the estimate and where it came from: `--throughput`, or this
/// host's calibration (`bench::calibrate`).
fn throughput(a: &PlanArgs) -> Result<(f64, String), Failure> {
    if let Some(t) = a.throughput {
        if !(t.is_finite() && t > 0.0) {
            return Err(Failure::Input(format!(
                "--throughput {t}: must be a finite number of particle-steps/s above 0"
            )));
        }
        return Ok((t, "--throughput".into()));
    }
    use memjam::bench::calibrate;
    let (c, source) = calibrate::throughput(calibrate::cache_dir().as_deref(), a.recalibrate)
        .map_err(|e| Failure::Run(format!("measuring this host's throughput: {e}")))?;
    let whence = match source {
        calibrate::Source::Cached(f) => format!("cached in {}", f.display()),
        calibrate::Source::Measured(Some(f)) => format!("measured now, cached in {}", f.display()),
        calibrate::Source::Measured(None) => "measured now, not cached".into(),
    };
    Ok((
        c.per_core,
        format!("calibrated on this CPU ({}, {}); {whence}", c.cpu, c.isa),
    ))
}

/// How many times slower than the frictionless throughput each priced stage runs, by its
/// material's contact law (none for a plan of frictionless Hooke stages), and a line saying
/// so. The ratio is this host's calibrations' (`bench::calibrate`), also under
/// `--throughput`: what a law costs is the code's, wherever it runs.
fn slowdowns(plan: &Plan, a: &PlanArgs) -> Result<(BTreeMap<String, f64>, Vec<String>), Failure> {
    use memjam::bench::calibrate;
    use memjam::material::Material;
    let mut laws: BTreeMap<&'static str, (Material, Vec<String>)> = BTreeMap::new();
    for inst in plan.instances.iter().filter(|i| i.cost.is_some()) {
        let up = plan.upstream_params(inst);
        let m = inst
            .params
            .get("material")
            .or_else(|| up.iter().find_map(|u| u.get("material")))
            .and_then(|v| serde_json::from_value::<Material>(v.clone()).ok())
            .unwrap_or_default();
        let law = calibrate::law_of(&m);
        if law != "hooke" {
            laws.entry(law)
                .or_insert_with(|| (m, Vec::new()))
                .1
                .push(inst.name.clone());
        }
    }
    let (mut out, mut notes) = (BTreeMap::new(), Vec::new());
    if laws.is_empty() {
        return Ok((out, notes));
    }
    let dir = calibrate::cache_dir();
    let measuring = |e: String| Failure::Run(format!("measuring this host's throughput: {e}"));
    let (hooke, _) = calibrate::throughput(dir.as_deref(), a.recalibrate).map_err(measuring)?;
    for (law, (m, stages)) in laws {
        let (c, _) =
            calibrate::throughput_of(dir.as_deref(), a.recalibrate, &m).map_err(measuring)?;
        let factor = (hooke.per_core / c.per_core).max(1e-3);
        notes.push(format!(
            "{} stages with {law} contacts priced at 1/{factor:.2} of that ({:.2e} particle-steps/s per core, calibrated with the scene's material)",
            stages.len(),
            c.per_core
        ));
        for s in stages {
            out.insert(s, factor);
        }
    }
    Ok((out, notes))
}

pub fn plan(a: PlanArgs) -> Result<(), Failure> {
    let plan = load_plan(&a.pipeline)?;
    let (slow, law_notes) = slowdowns(&plan, &a)?;
    if a.emit.is_some() {
        let (throughput, _) = throughput(&a)?;
        // Every value a script will hold is checked before anything is created.
        slurm_options(&a, throughput, slow.clone())?;
        let store = a.store.open()?;
        return emit_slurm(&a, &plan, &store, throughput, slow);
    }
    let store = a.store.view();
    let events = read_events(&store);
    let st = queries::status(&plan, &store, &events, &code_hash);
    let total = st.iter().filter_map(|s| s.cost).fold(0.0, |a, b| a + b);
    // Only a pipeline with priced work needs this host's throughput (a calibration is ~2 s).
    let (throughput, whence) = if total > 0.0 || a.throughput.is_some() {
        throughput(&a)?
    } else {
        (f64::NAN, "no priced stages".to_string())
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    // What is left to run, and its wall time: the runner's schedule of it on `cores` jobs.
    let (to_run, by_sibling) = queries::work_to_run(&plan, &st, &events);
    let remaining: f64 = to_run.iter().sum();
    // The schedule in frictionless particle-steps: each stage's at its law's speed.
    let at_speed: Vec<f64> = plan
        .instances
        .iter()
        .zip(&to_run)
        .map(|(i, w)| w * slow.get(&i.name).copied().unwrap_or(1.0))
        .collect();
    let wall = queries::scheduled_wall(&plan, &at_speed, cores);
    let per_hour = |work: f64| {
        if work > 0.0 {
            work / throughput / 3600.0
        } else {
            0.0
        }
    };
    let hours = per_hour(wall);
    // The same scene without its rate laws (each leg uniform at its law's floor).
    let uniform = queries::total_cost_with(&plan, &memjam::dem::law::floor::at_floor);
    let has_laws = uniform > total * (1.0 + 1e-9);
    let speed = if remaining > 0.0 {
        at_speed.iter().sum::<f64>() / remaining
    } else {
        1.0
    };
    let uniform_hours = per_hour(speed * uniform / cores as f64);
    match a.format.as_str() {
        "json" => {
            let stages: Vec<serde_json::Value> = st
                .iter()
                .zip(&plan.instances)
                .zip(&to_run)
                .map(|((s, inst), run)| {
                    serde_json::json!({
                        "name": s.name, "kind": s.kind, "state": s.state, "key": s.key,
                        "particle_steps": s.cost, "particle_steps_to_run": run,
                        "inputs": inst.inputs, "params": inst.params,
                    })
                })
                .collect();
            let v = serde_json::json!({
                "pipeline": plan.name, "file": a.pipeline, "stages": stages,
                "particle_steps": total, "particle_steps_to_run": remaining,
                "priced_by_sibling": by_sibling,
                "hours": hours, "cores": cores,
                "particle_steps_without_laws": if has_laws { Some(uniform) } else { None },
                "throughput_per_core": throughput.is_finite().then_some(throughput),
                "throughput_source": whence,
                "slower_laws": law_notes,
            });
            println!("{}", serde_json::to_string_pretty(&v).map_err(failed)?);
        }
        "dot" => print!("{}", dot(&plan, &st)),
        "mermaid" => print!("{}", mermaid(&plan, &st)),
        _ => {
            println!(
                "pipeline {} ({}): {} stages",
                plan.name,
                a.pipeline.display(),
                st.len()
            );
            for (s, inst) in st.iter().zip(&plan.instances) {
                let cost = s
                    .cost
                    .map_or(String::new(), |c| format!("{c:.3e} particle-steps"));
                println!(
                    "  {:<8} {:<28} {:<14} {:<12} {:<30} {cost}",
                    s.state,
                    s.name,
                    s.kind,
                    s.key.as_deref().map_or("-", short),
                    inputs_summary(&inst.inputs)
                );
            }
            if total > 0.0 {
                let mut cached = if st.iter().any(|s| s.state == "cached") {
                    format!(" (of {total:.3e} in all; the rest is stored)")
                } else {
                    String::new()
                };
                if by_sibling > 0 {
                    cached.push_str(&format!(
                        "; {by_sibling} stages priced by what a stored run of the same \
                         protocol on another seed took"
                    ));
                }
                println!(
                    "estimated work: {remaining:.3e} particle-steps to run{cached} = {} here \
                     (its stages scheduled as `run` takes them, one per core; {cores} cores at \
                     {throughput:.2e} particle-steps/s each, {whence})",
                    duration(hours)
                );
                for n in &law_notes {
                    println!("  {n}");
                }
            }
            if has_laws {
                println!(
                    "without its rate laws (each such leg uniform at its law's floor): \
                     {uniform:.3e} particle-steps = {}",
                    duration(uniform_hours)
                );
            }
        }
    }
    Ok(())
}

/// An estimated time in the unit that keeps it readable ("40 s", "12.5 minutes",
/// "3.40 hours"): a small scene is not "0.00 hours".
fn duration(hours: f64) -> String {
    let s = hours * 3600.0;
    if s < 90.0 {
        format!("{s:.0} s")
    } else if s < 5400.0 {
        format!("{:.1} minutes", s / 60.0)
    } else {
        format!("{hours:.2} hours")
    }
}

/// A stage's inputs in one short phrase: each `name←upstream` when there are few, else the
/// count per family (`iso/… ×9`).
fn inputs_summary(inputs: &std::collections::BTreeMap<String, String>) -> String {
    if inputs.len() <= 3 {
        return inputs
            .iter()
            .map(|(n, u)| format!("{n}←{u}"))
            .collect::<Vec<_>>()
            .join(" ");
    }
    let mut families: std::collections::BTreeMap<&str, usize> = Default::default();
    for n in inputs.keys() {
        *families
            .entry(n.split_once('/').map_or(n.as_str(), |f| f.0))
            .or_default() += 1;
    }
    let parts: Vec<String> = families
        .iter()
        .map(|(f, k)| {
            if *k > 1 {
                format!("{f}/… ×{k}")
            } else {
                f.to_string()
            }
        })
        .collect();
    format!("{} inputs: {}", inputs.len(), parts.join(", "))
}

fn colour(state: &str) -> &'static str {
    match state {
        "cached" => "#b7e1b0",
        "running" => "#9ecae1",
        "failed" | "corrupt" => "#f4a6a6",
        "stale" => "#fdd49e",
        _ => "#eeeeee",
    }
}

/// The DAG for Graphviz (`dot -Tsvg`), stages coloured by state.
fn dot(plan: &Plan, st: &[queries::StageStatus]) -> String {
    let esc = |s: &str| s.replace('\\', "\\\\").replace('"', "\\\"");
    let mut out = format!(
        "digraph \"{}\" {{\n  rankdir=LR;\n  node [shape=box, style=filled, fontname=\"sans-serif\"];\n",
        esc(&plan.name)
    );
    for (s, inst) in st.iter().zip(&plan.instances) {
        out.push_str(&format!(
            "  \"{}\" [label=\"{}\\n{} · {}\", fillcolor=\"{}\"];\n",
            esc(&s.name),
            esc(&s.name),
            esc(&s.kind),
            s.state,
            colour(s.state)
        ));
        for up in inst.inputs.values() {
            out.push_str(&format!("  \"{}\" -> \"{}\";\n", esc(up), esc(&s.name)));
        }
    }
    out.push_str("}\n");
    out
}

/// The DAG as a Mermaid flowchart (renders in GitHub Markdown).
fn mermaid(plan: &Plan, st: &[queries::StageStatus]) -> String {
    let id: std::collections::HashMap<&str, usize> = plan
        .instances
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    let mut out = String::from("flowchart LR\n");
    for (k, s) in st.iter().enumerate() {
        let label = format!("{}<br/>{} · {}", s.name, s.kind, s.state).replace('"', "'");
        out.push_str(&format!("  n{k}[\"{label}\"]:::{}\n", s.state));
    }
    for (k, inst) in plan.instances.iter().enumerate() {
        for up in inst.inputs.values() {
            out.push_str(&format!("  n{} --> n{k}\n", id[up.as_str()]));
        }
    }
    for state in ["cached", "running", "failed", "corrupt", "stale", "missing"] {
        out.push_str(&format!("  classDef {state} fill:{}\n", colour(state)));
    }
    out
}

/// Slurm's options from the flags, refused (exit 2) beyond what Slurm accepts
/// (`slurm::check`).
fn slurm_options(
    a: &PlanArgs,
    throughput: f64,
    slowdown: BTreeMap<String, f64>,
) -> Result<pipeline::slurm::SlurmOptions, Failure> {
    let out = a
        .out
        .clone()
        .ok_or_else(|| Failure::Input("--emit slurm needs --out DIR".into()))?;
    let binary = std::env::current_exe()
        .map_err(|e| Failure::Run(format!("cannot locate this binary: {e}")))?;
    let opts = pipeline::slurm::SlurmOptions {
        out,
        partition: a.partition.clone(),
        account: a.account.clone(),
        max_parallel: a.max_parallel,
        cpus: a.cpus_per_task,
        throughput,
        slowdown,
        safety: a.safety,
        floor_minutes: a.min_minutes,
        binary,
    };
    pipeline::slurm::check(&opts).map_err(Failure::Input)?;
    Ok(opts)
}

fn emit_slurm(
    a: &PlanArgs,
    plan: &Plan,
    store: &memjam::pipeline::store::Store,
    throughput: f64,
    slowdown: BTreeMap<String, f64>,
) -> Result<(), Failure> {
    let opts = slurm_options(a, throughput, slowdown)?;
    let text = std::fs::read_to_string(&a.pipeline)
        .map_err(|e| Failure::Input(format!("{}: {e}", a.pipeline.display())))?;
    let e = pipeline::slurm::emit(plan, &text, &a.targets, store, &code_hash, &opts)
        .map_err(Failure::Input)?;
    println!(
        "plan {} : {} missing stages in {} job arrays; submit with {}",
        short(&e.plan),
        e.missing,
        e.scripts.len(),
        e.submit.display()
    );
    for s in &e.scripts {
        println!("  {}", s.display());
    }
    Ok(())
}
