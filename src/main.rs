//! The `memjam` command line: parse, call the library, print.

use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use memjam::bench::dem::{run as run_dem_bench, DemBench};
use memjam::dem::EngineConfig;
use memjam::material::{Derived, Material};
use memjam::pipeline::events::{self, EventLog};
use memjam::pipeline::plan::Plan;
use memjam::pipeline::queries;
use memjam::pipeline::run::{RunOptions, RunSummary};
use memjam::pipeline::store::Store;
use memjam::pipeline::table::Table;
use memjam::report::constants::{constants_json, constants_text};
use memjam::{pipeline, stages};

#[derive(Parser)]
#[command(
    name = "memjam",
    version,
    about = "Memory of jamming: the paper's study, reproducible"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Args)]
struct StoreArg {
    /// The store folder (default: $MEMJAM_STORE, else .memjam in the working directory).
    #[arg(long, global = true)]
    store: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the stages a pipeline's targets need (cached ones are not run again).
    Run {
        pipeline: PathBuf,
        /// Run only what these stages need (default: the pipeline's targets).
        #[arg(long = "target")]
        targets: Vec<String>,
        /// Run only these stages; their inputs must be stored already.
        #[arg(long)]
        only: Vec<String>,
        /// Recompute these stages even if they are cached.
        #[arg(long)]
        force: Vec<String>,
        /// Stages run side by side (default: the number of cores; each gets cores/jobs
        /// threads).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Run every target of a pipeline (the embedded quick scene by default).
    ReproduceAll {
        /// A pipeline file (default: the embedded pipelines/quick.toml).
        pipeline: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The plan: every stage, its key (when known), cached or not, estimated cost.
    Plan {
        pipeline: PathBuf,
        /// Engine throughput per core used for the time estimate [particle-steps/s]
        /// (measured: README, Performance).
        #[arg(long, default_value_t = 1.7e7)]
        throughput: f64,
        /// Write the missing stages as Slurm job arrays (`slurm`) into --out.
        #[arg(long)]
        emit: Option<String>,
        /// Where the sbatch scripts and submit.sh go (with --emit).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Only what these stages or groups need (default: the pipeline's targets).
        #[arg(long = "target")]
        targets: Vec<String>,
        #[arg(long)]
        partition: Option<String>,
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
        #[arg(long, default_value_t = 10.0)]
        min_minutes: f64,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The Slurm worker: compute one planned stage (from `plan --emit slurm`), or take the
    /// cache hit if another worker was first.
    RunKey {
        /// A planned id (or a unique prefix of one).
        key: String,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Per stage: cached, missing, stale, running or failed, and how long it took.
    Status {
        pipeline: PathBuf,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The event history, of one stage or of all.
    Log {
        stage: Option<String>,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The constants of a pipeline's fit stage: ours ± standard error, seed spread, the
    /// paper's value and the difference in units of our error.
    Constants {
        pipeline: PathBuf,
        /// One JSON object keyed by constant name.
        #[arg(long)]
        json: bool,
        /// The fit stage to read (default: the pipeline's only one).
        #[arg(long)]
        stage: Option<String>,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The constitutive model against the DEM: the RMS difference per quantity of the
    /// pipeline's `predict` stage (our constants) or `predict@paper` (the paper's).
    Predict {
        pipeline: PathBuf,
        /// ours (our fit, the paper's where ours are missing) or paper.
        #[arg(long, default_value = "ours")]
        constants: String,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The paper's figures and tables from a pipeline's runs: runs what its report stage
    /// needs (cached stages are not run again), then writes DIR/index.html, DIR/README.md and
    /// the figures (SVG and PNG) beside them.
    Report {
        /// A pipeline file (default: the embedded pipelines/quick.toml).
        pipeline: Option<PathBuf>,
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// The report stage (default: the pipeline's only one).
        #[arg(long)]
        stage: Option<String>,
        /// Include `memjam bench accuracy`'s results (its --out folder).
        #[arg(long)]
        accuracy: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        #[command(flatten)]
        store: StoreArg,
    },
    /// A stored particle state for ParaView (vtu; network: the strong-force network as
    /// polylines) or OVITO (xyz).
    Export {
        /// An object (key prefix or a path inside the store).
        object: String,
        #[arg(long, default_value = "vtu")]
        format: String,
        /// Which state of the object (its NAME.json).
        #[arg(long, default_value = "state")]
        state: String,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Which part of a stage's key changed since its last run.
    Why {
        pipeline: PathBuf,
        stage: String,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The chain of stages, parameters and code hashes behind an object (a key prefix, or a
    /// path to a file inside the store).
    Provenance {
        object: String,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Re-hash every object; corrupt ones go to quarantine and are recomputed next run.
    Verify {
        #[command(flatten)]
        store: StoreArg,
    },
    /// Remove objects that no pipeline file reaches.
    Gc {
        /// Pipeline files whose objects stay (default: pipelines/*.toml).
        pipelines: Vec<PathBuf>,
        #[arg(long)]
        dry_run: bool,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Measured benchmarks.
    Bench {
        #[command(subcommand)]
        which: BenchCmd,
    },
    /// The material's derived quantities (radii, masses, t_c, dt, restitution).
    Material {
        #[command(flatten)]
        mat: MaterialArgs,
        /// One JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Engine throughput on a jammed packing at fixed volume.
    Dem {
        #[arg(long, default_value_t = 9261)]
        n: usize,
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Verlet skin in units of ⟨r⟩.
        #[arg(long, default_value_t = EngineConfig::default().skin)]
        skin: f64,
        /// Peak strain rate of the untimed preparation, ε̇·t_c.
        #[arg(long, default_value_t = 1e-3)]
        prep_rate: f64,
        /// Keep the prepared packing in DIR and reuse it (the timed steps start from the
        /// same bits as a fresh preparation would give).
        #[arg(long, value_name = "DIR")]
        cache: Option<PathBuf>,
        #[command(flatten)]
        mat: MaterialArgs,
        #[arg(long)]
        json: bool,
    },
    /// Run time against error: one over-compression cycle with one knob at a time varied
    /// (dt, rate, N and seeds, profile, skin), run through the pipeline into the store.
    Accuracy {
        /// Stop starting new runs once this much wall time is spent [minutes].
        #[arg(long, default_value_t = 20.0)]
        budget: f64,
        /// Seeds at each N.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
        /// Where accuracy.parquet and the plot go.
        #[arg(long, default_value = "bench-accuracy")]
        out: PathBuf,
        /// Tolerances for the summary: φ_J, p(φ_max) relative, C*(φ_max), ε_SJ(φ = 0.66).
        #[arg(long, default_value_t = 1e-3)]
        tol_phi_j: f64,
        #[arg(long, default_value_t = 0.02)]
        tol_p: f64,
        #[arg(long, default_value_t = 0.05)]
        tol_c_star: f64,
        #[arg(long, default_value_t = 0.02)]
        tol_eps_sj: f64,
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The engine under stress: dt up to past the stability limit (energy error and order),
    /// extreme compression and rates, tiny systems, a long isochoric shear.
    Stability {
        /// Steps of the long isochoric shear (the issue asks for 10⁷; a minute per 10⁶ here).
        #[arg(long, default_value_t = 1_000_000)]
        shear_steps: u64,
        /// Steps of the energy bookkeeping at dt = t_c/50 (twice as many at t_c/100, the
        /// same physical time); powers are sampled every step, ≈ 2 engine steps each.
        #[arg(long, default_value_t = 100_000)]
        energy_steps: u64,
        #[arg(long)]
        json: bool,
    },
    /// Cost of each observable relative to one engine step, on a jammed packing.
    Observables {
        #[arg(long, default_value_t = 9261)]
        n: usize,
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        /// Engine steps timed for the reference step cost.
        #[arg(long, default_value_t = 500)]
        steps: u64,
        /// Repetitions of each measurement (the median is reported).
        #[arg(long, default_value_t = 11)]
        reps: usize,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct MaterialArgs {
    /// Contact stiffness k [kg/s²].
    #[arg(long, default_value_t = Material::default().k)]
    k: f64,
    /// Contact viscosity γ [kg/s].
    #[arg(long, default_value_t = Material::default().gamma)]
    gamma: f64,
    /// Background damping γ_b [kg/s].
    #[arg(long, default_value_t = Material::default().gamma_b)]
    gamma_b: f64,
    /// Density ρ [kg/m³].
    #[arg(long, default_value_t = Material::default().rho)]
    rho: f64,
    /// Mean radius ⟨r⟩ [m].
    #[arg(long, default_value_t = Material::default().r_mean)]
    r_mean: f64,
    /// Polydispersity w = r_max/r_min.
    #[arg(long, default_value_t = Material::default().w)]
    w: f64,
    /// Time step dt/t_c.
    #[arg(long, default_value_t = Material::default().dt_over_tc)]
    dt_over_tc: f64,
}

impl MaterialArgs {
    fn material(&self) -> Result<Material, String> {
        let m = Material {
            k: self.k,
            gamma: self.gamma,
            gamma_b: self.gamma_b,
            rho: self.rho,
            r_mean: self.r_mean,
            w: self.w,
            dt_over_tc: self.dt_over_tc,
        };
        m.validate().map_err(|e| e.to_string())?;
        Ok(m)
    }
}

/// The embedded default scene.
const QUICK: &str = include_str!("../pipelines/quick.toml");

/// Exit 2 for bad input (usage, pipeline files), 1 for a run that failed.
enum Failure {
    Input(String),
    Run(String),
}

impl From<String> for Failure {
    fn from(s: String) -> Failure {
        Failure::Input(s)
    }
}

fn main() -> ExitCode {
    default_sigpipe();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let r = match cli.cmd {
        Cmd::Bench { .. } | Cmd::Material { .. } => run(cli).map_err(Failure::Input),
        other => pipeline_cmd(other),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("memjam: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Run(msg)) => {
            eprintln!("memjam: {msg}");
            ExitCode::from(1)
        }
    }
}

fn open_store(flag: &StoreArg) -> Result<Store, Failure> {
    let root = Store::default_root(flag.store.as_deref());
    Store::open(&root).map_err(|e| Failure::Run(e.to_string()))
}

fn load_plan(file: &Path) -> Result<Plan, Failure> {
    Plan::load(file, &stages::Stages).map_err(|e| Failure::Input(e.to_string()))
}

/// A pipeline file, or the embedded quick scene.
fn plan_or_quick(file: Option<&Path>) -> Result<Plan, Failure> {
    match file {
        Some(p) => load_plan(p),
        None => Plan::parse(
            Path::new("pipelines/quick.toml (embedded)"),
            QUICK,
            &stages::Stages,
        )
        .map_err(|e| Failure::Input(e.to_string())),
    }
}

/// The stored `constants` table of the pipeline's fit stage.
fn constants_table(plan: &Plan, store: &Store, stage: Option<&str>) -> Result<Table, Failure> {
    let fits: Vec<&str> = plan
        .instances
        .iter()
        .filter(|i| i.kind.name == "fit" && stage.is_none_or(|s| s == i.name))
        .map(|i| i.name.as_str())
        .collect();
    let name = match fits.as_slice() {
        [one] => *one,
        [] => {
            return Err(Failure::Input(match stage {
                Some(s) => format!("pipeline '{}' has no fit stage named '{s}'", plan.name),
                None => format!("pipeline '{}' has no fit stage", plan.name),
            }))
        }
        many => {
            return Err(Failure::Input(format!(
                "pipeline '{}' has several fit stages ({}): choose one with --stage",
                plan.name,
                many.join(", ")
            )))
        }
    };
    stored_table(plan, store, name, "constants")
}

/// A key prefix, or the object folder named in a path inside the store.
fn object_prefix(object: &str) -> String {
    Path::new(object)
        .components()
        .rev()
        .find_map(|c| {
            let s = c.as_os_str().to_str()?;
            (s.len() == 64 && s.chars().all(|ch| ch.is_ascii_hexdigit())).then(|| s.to_string())
        })
        .unwrap_or_else(|| object.to_string())
}

/// A table of a pipeline stage's stored output under its current key.
fn stored_table(plan: &Plan, store: &Store, stage: &str, table: &str) -> Result<Table, Failure> {
    if plan.get(stage).is_none() {
        return Err(Failure::Input(format!(
            "pipeline '{}' has no stage '{stage}'",
            plan.name
        )));
    }
    let (_, stored) = queries::current_keys(plan, store, &|k: &str| stages::code_hash(k));
    let m = stored.get(stage).ok_or_else(|| {
        Failure::Run(format!(
            "stage '{stage}' is not in the store with its current key: run the pipeline first \
             (memjam run PIPELINE --target {stage})"
        ))
    })?;
    let bytes = store
        .read_file(&m.key, &format!("{table}.parquet"))
        .map_err(|e| Failure::Run(e.to_string()))?;
    Table::from_parquet(&bytes).map_err(|e| Failure::Run(e.to_string()))
}

fn read_events(store: &Store) -> Vec<memjam::pipeline::events::Event> {
    events::read_all(store, &mut |w| eprintln!("memjam: warning: {w}"))
}

/// Runs a plan into the store and prints the closing summary line.
fn run_plan(plan: &Plan, store: &StoreArg, opts: &RunOptions) -> Result<RunSummary, Failure> {
    let store = open_store(store)?;
    let log = EventLog::create(&store).map_err(|e| Failure::Run(e.to_string()))?;
    install_sigterm_handler();
    let code_hash = |k: &str| stages::code_hash(k);
    let summary = pipeline::run::run(plan, &store, &log, &code_hash, opts)?;
    println!("{}", summary.line());
    if summary.ok() {
        Ok(summary)
    } else {
        Err(Failure::Run(format!(
            "pipeline '{}' did not complete",
            plan.name
        )))
    }
}

fn pipeline_cmd(cmd: Cmd) -> Result<(), Failure> {
    let code_hash = |k: &str| stages::code_hash(k);
    match cmd {
        Cmd::Run {
            pipeline,
            targets,
            only,
            force,
            jobs,
            store,
        } => {
            let opts = RunOptions {
                targets,
                only,
                force,
                jobs,
                verbose: true,
            };
            run_plan(&load_plan(&pipeline)?, &store, &opts).map(|_| ())
        }
        Cmd::ReproduceAll {
            pipeline,
            jobs,
            store,
        } => {
            let plan = plan_or_quick(pipeline.as_deref())?;
            let opts = RunOptions {
                jobs,
                verbose: true,
                ..RunOptions::default()
            };
            run_plan(&plan, &store, &opts)?;
            // The study's result: its constants, when the pipeline fits them.
            if plan.instances.iter().any(|i| i.kind.name == "fit") {
                let t = constants_table(&plan, &open_store(&store)?, None)?;
                println!();
                print!(
                    "{}",
                    constants_text(&t).map_err(|e| Failure::Run(e.to_string()))?
                );
            }
            Ok(())
        }
        Cmd::Plan {
            pipeline,
            throughput,
            emit,
            out,
            targets,
            partition,
            account,
            max_parallel,
            cpus_per_task,
            safety,
            min_minutes,
            store,
        } => {
            if !(throughput.is_finite() && throughput > 0.0) {
                return Err(Failure::Input(format!(
                    "--throughput {throughput}: must be a finite number of particle-steps/s above 0"
                )));
            }
            let plan = load_plan(&pipeline)?;
            let store = open_store(&store)?;
            if let Some(what) = emit {
                if what != "slurm" {
                    return Err(Failure::Input(format!(
                        "--emit {what}: the one emitter is 'slurm'"
                    )));
                }
                let out =
                    out.ok_or_else(|| Failure::Input("--emit slurm needs --out DIR".into()))?;
                if !(safety.is_finite()
                    && safety >= 1.0
                    && min_minutes.is_finite()
                    && min_minutes > 0.0)
                {
                    return Err(Failure::Input(
                        "--safety must be finite and ≥ 1, --min-minutes finite and > 0".into(),
                    ));
                }
                let text = std::fs::read_to_string(&pipeline)
                    .map_err(|e| Failure::Input(format!("{}: {e}", pipeline.display())))?;
                let binary = std::env::current_exe()
                    .map_err(|e| Failure::Run(format!("cannot locate this binary: {e}")))?;
                let opts = memjam::pipeline::slurm::SlurmOptions {
                    out,
                    partition,
                    account,
                    max_parallel,
                    cpus: cpus_per_task,
                    throughput,
                    safety,
                    floor_minutes: min_minutes,
                    binary,
                };
                let e = memjam::pipeline::slurm::emit(
                    &plan, &text, &targets, &store, &code_hash, &opts,
                )
                .map_err(Failure::Input)?;
                println!(
                    "plan {} : {} missing stages in {} job arrays; submit with {}",
                    &e.plan[..12],
                    e.missing,
                    e.scripts.len(),
                    e.submit.display()
                );
                for s in &e.scripts {
                    println!("  {}", s.display());
                }
                return Ok(());
            }
            let st = queries::status(&plan, &store, &read_events(&store), &code_hash);
            println!(
                "pipeline {} ({}): {} stages",
                plan.name,
                pipeline.display(),
                st.len()
            );
            let mut total = 0.0;
            for (s, inst) in st.iter().zip(&plan.instances) {
                let inputs: Vec<String> = inst
                    .inputs
                    .iter()
                    .map(|(n, u)| format!("{n}←{u}"))
                    .collect();
                let cost = s
                    .cost
                    .map_or(String::new(), |c| format!("{c:.3e} particle-steps"));
                total += s.cost.unwrap_or(0.0);
                println!(
                    "  {:<8} {:<28} {:<14} {:<12} {:<30} {cost}",
                    s.state,
                    s.name,
                    s.kind,
                    s.key.as_deref().map_or("-", |k| &k[..12]),
                    inputs.join(" ")
                );
            }
            if total > 0.0 {
                let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
                let hours = total / (throughput * cores as f64) / 3600.0;
                println!(
                    "estimated work: {total:.3e} particle-steps = {hours:.2} hours on this \
                     machine ({cores} cores at {throughput:.2e} particle-steps/s each)"
                );
            }
            Ok(())
        }
        Cmd::Status {
            pipeline,
            json,
            store,
        } => {
            let plan = load_plan(&pipeline)?;
            let store = open_store(&store)?;
            let st = queries::status(&plan, &store, &read_events(&store), &code_hash);
            if json {
                let v = serde_json::json!({ "pipeline": plan.name, "stages": st });
                println!("{v}");
            } else {
                for s in &st {
                    println!(
                        "{:<8} {:<28} {:<14} {:<12} {}",
                        s.state,
                        s.name,
                        s.kind,
                        s.key.as_deref().map_or("-", |k| &k[..12]),
                        s.seconds.map_or(String::new(), |t| format!("{t:.2} s"))
                    );
                }
            }
            Ok(())
        }
        Cmd::Log { stage, store } => {
            let store = open_store(&store)?;
            for e in read_events(&store) {
                if stage.as_ref().is_some_and(|s| *s != e.stage) {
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
                    "{:.3} {} {:<10} {:<28} {}{extra}",
                    e.t,
                    e.run,
                    serde_json::to_value(e.event)
                        .unwrap()
                        .as_str()
                        .unwrap_or(""),
                    e.stage,
                    &e.key[..12.min(e.key.len())]
                );
            }
            Ok(())
        }
        Cmd::Constants {
            pipeline,
            json,
            stage,
            store,
        } => {
            let plan = load_plan(&pipeline)?;
            let store = open_store(&store)?;
            let t = constants_table(&plan, &store, stage.as_deref())?;
            if json {
                println!(
                    "{}",
                    constants_json(&t).map_err(|e| Failure::Run(e.to_string()))?
                );
            } else {
                print!(
                    "{}",
                    constants_text(&t).map_err(|e| Failure::Run(e.to_string()))?
                );
            }
            Ok(())
        }
        Cmd::Predict {
            pipeline,
            constants,
            store,
        } => {
            let stage = match constants.as_str() {
                "ours" => "predict",
                "paper" => "predict@paper",
                other => {
                    return Err(Failure::Input(format!(
                        "--constants {other}: choose ours or paper"
                    )))
                }
            };
            let plan = load_plan(&pipeline)?;
            let store = open_store(&store)?;
            let t = stored_table(&plan, &store, stage, "rms")?;
            let (proto, qty) = (
                t.get_str("protocol")
                    .map_err(|e| Failure::Run(e.to_string()))?,
                t.get_str("quantity")
                    .map_err(|e| Failure::Run(e.to_string()))?,
            );
            let rms = t.get_f64("rms").map_err(|e| Failure::Run(e.to_string()))?;
            let n = t
                .get_u64("points")
                .map_err(|e| Failure::Run(e.to_string()))?;
            println!("{stage}: model − DEM, RMS per quantity");
            for k in 0..t.rows() {
                println!(
                    "{:<10} {:<11} {:>12} over {} samples",
                    proto[k],
                    qty[k],
                    memjam::report::constants::num(rms[k]),
                    n[k]
                );
            }
            Ok(())
        }
        Cmd::RunKey { key, store } => {
            let st = open_store(&store)?;
            let log = EventLog::create(&st).map_err(|e| Failure::Run(e.to_string()))?;
            install_sigterm_handler();
            let summary =
                memjam::pipeline::slurm::run_key(&st, &key, &stages::Stages, &code_hash, &log)
                    .map_err(Failure::Run)?;
            println!("{}", summary.line());
            if summary.ok() {
                Ok(())
            } else {
                Err(Failure::Run(format!(
                    "planned stage {key} did not complete"
                )))
            }
        }
        Cmd::Report {
            pipeline,
            out,
            stage,
            accuracy,
            jobs,
            store,
        } => {
            let plan = plan_or_quick(pipeline.as_deref())?;
            let reports: Vec<&str> = plan
                .instances
                .iter()
                .filter(|i| i.kind.name == "report" && stage.as_deref().is_none_or(|s| s == i.name))
                .map(|i| i.name.as_str())
                .collect();
            let name = match reports.as_slice() {
                [one] => one.to_string(),
                [] => {
                    return Err(Failure::Input(format!(
                        "pipeline '{}' has no report stage{}",
                        plan.name,
                        stage.map(|s| format!(" named '{s}'")).unwrap_or_default()
                    )))
                }
                many => {
                    return Err(Failure::Input(format!(
                        "pipeline '{}' has several report stages ({}): choose one with --stage",
                        plan.name,
                        many.join(", ")
                    )))
                }
            };
            let opts = RunOptions {
                targets: vec![name.clone()],
                jobs,
                verbose: true,
                ..RunOptions::default()
            };
            let summary = run_plan(&plan, &store, &opts)?;
            let st = open_store(&store)?;
            let w = memjam::report::assemble::write(
                &plan,
                &st,
                &read_events(&st),
                &code_hash,
                &summary,
                &name,
                &out,
                accuracy.as_deref(),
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
        Cmd::Export {
            object,
            format,
            state,
            out,
            store,
        } => {
            let format: memjam::report::export::Format = format.parse().map_err(Failure::Input)?;
            let store = open_store(&store)?;
            let key = store.resolve(&object_prefix(&object))?;
            let bytes = store
                .read_file(&key, &format!("{state}.json"))
                .map_err(|e| Failure::Input(format!("object {}: {e}", &key[..12])))?;
            let text = String::from_utf8_lossy(&bytes);
            let s = memjam::dem::State::from_json(&text).map_err(|e| {
                Failure::Input(format!("{state}.json is not a particle state: {e}"))
            })?;
            let mut e = memjam::dem::Engine::new(s, EngineConfig::default())
                .map_err(|e| Failure::Run(e.to_string()))?;
            let contacts = e.contacts().map_err(|e| Failure::Run(e.to_string()))?;
            let doc = memjam::report::export::export(e.state(), &contacts, format, 2.2);
            match out {
                Some(f) => std::fs::write(&f, doc)
                    .map_err(|e| Failure::Run(format!("{}: {e}", f.display())))?,
                None => print!("{doc}"),
            }
            Ok(())
        }
        Cmd::Why {
            pipeline,
            stage,
            store,
        } => {
            let plan = load_plan(&pipeline)?;
            let store = open_store(&store)?;
            for line in queries::why(&plan, &store, &read_events(&store), &code_hash, &stage)? {
                println!("{line}");
            }
            Ok(())
        }
        Cmd::Provenance { object, store } => {
            let store = open_store(&store)?;
            // A path inside the store names its object folder.
            let key = store.resolve(&object_prefix(&object))?;
            for line in queries::provenance(&store, &key)? {
                println!("{line}");
            }
            Ok(())
        }
        Cmd::Verify { store } => {
            let store = open_store(&store)?;
            let (n, bad) = queries::verify(&store)?;
            for (k, why) in &bad {
                println!("corrupt {} ({why}): moved to quarantine", &k[..12]);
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
        Cmd::Gc {
            pipelines,
            dry_run,
            store,
        } => {
            let files = if pipelines.is_empty() {
                let mut v: Vec<PathBuf> = std::fs::read_dir("pipelines")
                    .map_err(|e| format!("pipelines/: {e}"))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| p.extension().is_some_and(|x| x == "toml"))
                    .collect();
                v.sort();
                v
            } else {
                pipelines
            };
            let plans = files
                .iter()
                .map(|f| load_plan(f))
                .collect::<Result<Vec<_>, _>>()?;
            let store = open_store(&store)?;
            let dead = queries::unreachable(&plans, &store, &code_hash)?;
            for k in &dead {
                if dry_run {
                    println!("would remove {k}");
                } else {
                    store.remove(k).map_err(|e| Failure::Run(e.to_string()))?;
                    println!("removed {k}");
                }
            }
            println!(
                "{} unreachable objects{}",
                dead.len(),
                if dry_run { " (dry run)" } else { "" }
            );
            Ok(())
        }
        Cmd::Bench { .. } | Cmd::Material { .. } => unreachable!(),
    }
}

extern "C" {
    /// libc's signal(2); handlers are passed as addresses (0 is SIG_DFL).
    fn signal(sig: i32, handler: usize) -> usize;
}

/// SIGTERM (Slurm's warning, a user's kill) asks running stages to checkpoint and stop.
fn install_sigterm_handler() {
    extern "C" fn on_term(_: i32) {
        memjam::pipeline::stage::STOP.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        signal(15, on_term as extern "C" fn(i32) as usize);
    }
}

/// Output piped into `head` should end quietly, as other command-line tools do.
fn default_sigpipe() {
    // SAFETY: restoring the default disposition of SIGPIPE (13).
    unsafe {
        signal(13, 0);
    }
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| e.to_string())
}

fn check_bench_phi(phi: f64) -> Result<(), String> {
    if phi > 0.3 && phi < 1.0 {
        Ok(())
    } else {
        Err(format!(
            "--phi {phi}: the benchmark packing needs 0.3 < φ < 1"
        ))
    }
}

fn bench_accuracy(
    budget: f64,
    seeds: u64,
    out: &Path,
    tol: [f64; 4],
    json: bool,
    store: &StoreArg,
) -> Result<(), String> {
    use memjam::bench::accuracy;
    // Written so that NaN fails too.
    let positive = |x: f64| x > 0.0;
    if !positive(budget) || seeds == 0 || !tol.into_iter().all(positive) {
        return Err("--budget, --seeds and the tolerances must be positive".into());
    }
    let st = Store::open(Store::default_root(store.store.as_deref())).map_err(|e| e.to_string())?;
    let opts = accuracy::Options {
        budget_minutes: budget,
        seeds,
        throughput: 1.7e7,
    };
    let rows = accuracy::sweep(&st, &opts, &mut |o| {
        let s = &o.setting;
        match &o.skipped {
            Some(why) => eprintln!("skip {:<9} {:>8} ({why})", s.knob, s.value()),
            None => eprintln!(
                "{:<9} {:>8} n={:<5} seed={} φ_J={:.5} p={:.4e} C*={:.3} ε_SJ={:.3} {:.1} s",
                s.knob,
                s.value(),
                s.n,
                s.seed,
                o.phi_j,
                o.p_max,
                o.c_star_max,
                o.eps_sj,
                o.seconds
            ),
        }
    })?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let t = accuracy::table(&rows);
    let w = |name: &str, bytes: &[u8]| {
        std::fs::write(out.join(name), bytes)
            .map_err(|e| format!("{}: {e}", out.join(name).display()))
    };
    w(
        "accuracy.parquet",
        &t.to_parquet().map_err(|e| e.to_string())?,
    )?;
    let fig = accuracy::figure(&rows);
    w(
        "accuracy.svg",
        fig.svg().map_err(|e| e.to_string())?.as_bytes(),
    )?;
    w("accuracy.png", &fig.png().map_err(|e| e.to_string())?)?;
    let cheapest = accuracy::cheapest(&rows, tol);
    let spread = accuracy::seed_spread(&rows);
    if json {
        let v = serde_json::json!({ "runs": rows, "cheapest": cheapest, "seed_spread": spread });
        println!("{}", serde_json::to_string(&v).map_err(|e| e.to_string())?);
        return Ok(());
    }
    println!(
        "{:<9} {:>8} {:>5} {:>4} {:>9} {:>10} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "knob",
        "value",
        "n",
        "seed",
        "φ_J",
        "p(φmax)",
        "C*",
        "ε_SJ",
        "seconds",
        "p-steps",
        "|Δφ_J|",
        "|Δp|/p",
        "|ΔC*|",
        "|Δε_SJ|"
    );
    for o in &rows {
        let s = &o.setting;
        if let Some(why) = &o.skipped {
            println!(
                "{:<9} {:>8} {:>5} {:>4} skipped: {why}",
                s.knob,
                s.value(),
                s.n,
                s.seed
            );
            continue;
        }
        println!(
            "{:<9} {:>8} {:>5} {:>4} {:>9.5} {:>10.4e} {:>7.3} {:>6.3} {:>9.1} {:>9.2e} {:>9.1e} {:>9.1e} {:>9.1e} {:>9.1e} {}",
            s.knob, s.value(), s.n, s.seed, o.phi_j, o.p_max, o.c_star_max, o.eps_sj, o.seconds, o.particle_steps, o.err_phi_j, o.err_p, o.err_c_star, o.err_eps_sj, o.note
        );
    }
    println!();
    for s in &spread {
        println!(
            "seed spread at N = {}: φ_J {:.2e} ({} seeds), ε_SJ {:.2e} ({} seeds that jammed; mean {:.3})",
            s.n, s.sd[0], s.seeds[0], s.sd[3], s.seeds[3], s.mean[3]
        );
    }
    for l in &cheapest {
        println!("{l}");
    }
    println!(
        "wrote {}/accuracy.parquet, accuracy.svg, accuracy.png",
        out.display()
    );
    Ok(())
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.cmd {
        Cmd::Bench {
            which:
                BenchCmd::Accuracy {
                    budget,
                    seeds,
                    out,
                    tol_phi_j,
                    tol_p,
                    tol_c_star,
                    tol_eps_sj,
                    json,
                    store,
                },
        } => bench_accuracy(
            budget,
            seeds,
            &out,
            [tol_phi_j, tol_p, tol_c_star, tol_eps_sj],
            json,
            &store,
        ),
        Cmd::Bench {
            which:
                BenchCmd::Stability {
                    shear_steps,
                    energy_steps,
                    json,
                },
        } => {
            if shear_steps == 0 || energy_steps == 0 {
                return Err(format!(
                    "--shear-steps {shear_steps} --energy-steps {energy_steps}: both need at least one step"
                ));
            }
            let cases = memjam::bench::stability::run(shear_steps, energy_steps, &mut |c| {
                if !json {
                    println!(
                        "{:<12} {:<55} {:>9} steps {:>7.1} s  {}",
                        c.group, c.name, c.steps, c.seconds, c.outcome
                    );
                }
            });
            if json {
                println!(
                    "{}",
                    serde_json::to_string(&cases).map_err(|e| e.to_string())?
                );
            }
            Ok(())
        }
        Cmd::Bench {
            which:
                BenchCmd::Observables {
                    n,
                    phi,
                    steps,
                    reps,
                    threads,
                    seed,
                    json,
                },
        } => {
            check_bench_phi(phi)?;
            let b = DemBench {
                n,
                phi,
                steps,
                seed,
                material: Material::default(),
                config: EngineConfig::default(),
                prep_rate_tc: 1e-3,
                cache: None,
            };
            let r = thread_pool(threads)?
                .install(|| memjam::bench::observables::run(&b, reps))
                .map_err(|e| e.to_string())?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!(
                    "N = {}, φ = {:.4}, {} threads: one engine step {:.3e} s",
                    r.n, r.phi, r.threads, r.step_seconds
                );
                for c in std::iter::once(&r.contacts).chain(&r.observables) {
                    println!(
                        "{:<14} {:.3e} s  = {:>7.3} steps",
                        c.name, c.seconds, c.steps
                    );
                }
            }
            Ok(())
        }
        Cmd::Material { mat, json } => {
            let d = Derived::of(&mat.material()?);
            if json {
                println!("{}", serde_json::to_string(&d).map_err(|e| e.to_string())?);
            } else {
                println!("r_min                      {:.6e} m", d.r_min);
                println!("r_max                      {:.6e} m", d.r_max);
                println!("m_min                      {:.6e} kg", d.m_min);
                println!("m_max                      {:.6e} kg", d.m_max);
                println!("t_c (smallest pair)        {:.6e} s", d.t_c);
                println!("dt (= {:.4} t_c)         {:.6e} s", d.dt_over_tc, d.dt);
                println!("stability limit 2/ω        {:.6e} s", d.stability_limit_dt);
                println!(
                    "restitution (smallest)     {:.6}",
                    d.restitution_smallest_pair
                );
            }
            Ok(())
        }
        Cmd::Bench {
            which:
                BenchCmd::Dem {
                    n,
                    phi,
                    steps,
                    threads,
                    seed,
                    skin,
                    prep_rate,
                    cache,
                    mat,
                    json,
                },
        } => {
            let b = DemBench {
                n,
                phi,
                steps,
                seed,
                material: mat.material()?,
                config: EngineConfig {
                    skin,
                    ..EngineConfig::default()
                },
                prep_rate_tc: prep_rate,
                cache,
            };
            if !(phi > 0.3 && phi < 1.0) {
                return Err(format!(
                    "--phi {phi}: the benchmark packing needs 0.3 < φ < 1"
                ));
            }
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()
                .map_err(|e| e.to_string())?;
            let r = pool
                .install(|| run_dem_bench(&b))
                .map_err(|e| e.to_string())?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!("n                     {}", r.n);
                println!("phi                   {:.6}", r.phi);
                println!("steps                 {}", r.steps);
                println!("threads               {}", r.threads);
                println!("seconds               {:.4}", r.seconds);
                println!("particle_steps_per_s  {:.4e}", r.particle_steps_per_s);
                println!(
                    "split                 forces {:.3} s (pair pass {:.3} s) · neighbour {:.3} s ({} builds) · integration {:.3} s",
                    r.forces_s, r.pair_pass_s, r.neighbor_s, r.neighbor_builds, r.integration_s
                );
                println!("contacts/particle     {:.3}", r.contacts_per_particle);
                println!("list/particle         {:.3}", r.list_per_particle);
                println!("prepare (untimed)     {:.2} s", r.prepare_seconds);
                println!("state_hash            {}", r.state_hash);
            }
            Ok(())
        }
        _ => unreachable!("pipeline commands are handled by pipeline_cmd"),
    }
}
