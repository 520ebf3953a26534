//! What several commands share: the store and material flags, loading a pipeline, reading
//! a stored table by stage name.

use clap::Args;
use std::path::{Path, PathBuf};

use memjam::material::{Friction, Hertz, Material, NormalLaw};
use memjam::pipeline::events::{self, Event};
use memjam::pipeline::plan::Plan;
use memjam::pipeline::queries;
use memjam::pipeline::store::{Manifest, Store};
use memjam::pipeline::table::Table;
use memjam::stages;

use super::{failed, Failure};

#[derive(Args)]
pub struct StoreArg {
    /// The store folder (default: $MEMJAM_STORE, else .memjam in the working directory).
    #[arg(short, long, global = true, value_name = "DIR")]
    pub store: Option<PathBuf>,
}

impl StoreArg {
    /// The store, created if it is not there (the commands that compute: run, bench).
    pub fn open(&self) -> Result<Store, Failure> {
        Store::open(Store::default_root(self.store.as_deref())).map_err(failed)
    }

    /// The store of a command that only reads it: one that is not there is refused (exit
    /// 2) and never created, so a mistyped `--store` cannot report an empty study.
    pub fn open_existing(&self) -> Result<Store, Failure> {
        let root = Store::default_root(self.store.as_deref());
        if !root.join("objects").is_dir() {
            return Err(Failure::Input(format!(
                "no store at {} (is --store or MEMJAM_STORE mistyped? `memjam run` creates one)",
                root.display()
            )));
        }
        Store::open(root).map_err(failed)
    }

    /// The store as `plan` reads it: the existing one, or, before the first run, an empty
    /// view that creates nothing.
    pub fn view(&self) -> Store {
        let root = Store::default_root(self.store.as_deref());
        if root.join("objects").is_dir() {
            Store::open(&root).unwrap_or_else(|_| Store::view(&root))
        } else {
            Store::view(root)
        }
    }
}

#[derive(Args)]
pub struct MaterialArgs {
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
    /// Coulomb friction μ (a tangential spring with history; none when not given).
    #[arg(long)]
    mu: Option<f64>,
    /// With --mu: the tangential stiffness k_t/k.
    #[arg(long, requires = "mu", default_value_t = 2.0 / 7.0)]
    kt_over_kn: f64,
    /// With --mu: the tangential damping γ_t/γ.
    #[arg(long, requires = "mu", default_value_t = 0.0)]
    damping_t_over_n: f64,
    /// Hertz contacts with Young's modulus E [Pa] (LAMMPS's hertz/material; Hooke when not
    /// given). k and γ are then the Hooke law's and must stay at their defaults.
    #[arg(long)]
    youngs: Option<f64>,
    /// With --youngs: Poisson's ratio ν.
    #[arg(long, requires = "youngs", default_value_t = 0.3)]
    poisson: f64,
    /// With --youngs: the viscoelastic damping η [1/(m·s)] (LAMMPS's damping viscoelastic).
    #[arg(long, requires = "youngs", default_value_t = 0.0)]
    hertz_damping: f64,
    /// With --youngs: the largest expected overlap δ_max/r_min, at which t_c and dt are taken.
    #[arg(long, requires = "youngs", default_value_t = 0.05)]
    max_overlap: f64,
}

impl MaterialArgs {
    pub fn material(&self) -> Result<Material, Failure> {
        let m = Material {
            k: self.k,
            gamma: self.gamma,
            gamma_b: self.gamma_b,
            rho: self.rho,
            r_mean: self.r_mean,
            w: self.w,
            dt_over_tc: self.dt_over_tc,
            friction: self.mu.map(|mu| Friction {
                mu,
                kt_over_kn: self.kt_over_kn,
                damping_t_over_n: self.damping_t_over_n,
            }),
            normal: match self.youngs {
                None => NormalLaw::Hooke,
                Some(youngs) => NormalLaw::Hertz(Hertz {
                    youngs,
                    poisson: self.poisson,
                    damping: self.hertz_damping,
                    max_overlap: self.max_overlap,
                }),
            },
        };
        m.validate().map_err(|e| Failure::Input(e.to_string()))?;
        Ok(m)
    }
}

/// The embedded default scene.
const QUICK: &str = include_str!("../../pipelines/quick.toml");

pub fn load_plan(file: &Path) -> Result<Plan, Failure> {
    Plan::load(file, &stages::Stages).map_err(|e| Failure::Input(e.to_string()))
}

/// A pipeline file, or the embedded quick scene.
pub fn plan_or_quick(file: Option<&Path>) -> Result<Plan, Failure> {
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

pub fn code_hash(kind: &str) -> String {
    stages::code_hash(kind)
}

/// The one stage of `kind` in the plan (or the one named `stage`).
pub fn only_stage_of_kind<'p>(
    plan: &'p Plan,
    kind: &str,
    stage: Option<&str>,
) -> Result<&'p str, Failure> {
    let found: Vec<&str> = plan
        .instances
        .iter()
        .filter(|i| i.kind.name == kind && stage.is_none_or(|s| s == i.name))
        .map(|i| i.name.as_str())
        .collect();
    match found.as_slice() {
        [one] => Ok(one),
        [] => Err(Failure::Input(match stage {
            Some(s) => format!("pipeline '{}' has no {kind} stage named '{s}'", plan.name),
            None => format!("pipeline '{}' has no {kind} stage", plan.name),
        })),
        many => Err(Failure::Input(format!(
            "pipeline '{}' has several {kind} stages ({}): choose one with --stage",
            plan.name,
            many.join(", ")
        ))),
    }
}

/// A key prefix, or the object folder named in a path inside the store.
pub fn object_prefix(object: &str) -> String {
    Path::new(object)
        .components()
        .rev()
        .find_map(|c| {
            let s = c.as_os_str().to_str()?;
            memjam::pipeline::is_hash(s).then(|| s.to_string())
        })
        .unwrap_or_else(|| object.to_string())
}

/// A table of a pipeline stage's stored output under its current key.
/// The manifest of `stage` stored under its current key.
pub fn stored_manifest(plan: &Plan, store: &Store, stage: &str) -> Result<Manifest, Failure> {
    if plan.get(stage).is_none() {
        return Err(Failure::Input(format!(
            "pipeline '{}' has no stage '{stage}'",
            plan.name
        )));
    }
    let (keys, stored) = queries::current_keys(plan, store, &code_hash);
    if let Some(why) = keys.get(stage).and_then(|k| store.corrupt(k)) {
        return Err(Failure::Run(format!(
            "stage '{stage}': its stored object is corrupt ({why}): run `memjam verify` to \
             quarantine it, then the pipeline to recompute it"
        )));
    }
    stored.get(stage).cloned().ok_or_else(|| {
        Failure::Run(format!(
            "stage '{stage}' is not in the store with its current key: run the pipeline first \
             (memjam run PIPELINE --target {stage})"
        ))
    })
}

pub fn stored_table(
    plan: &Plan,
    store: &Store,
    stage: &str,
    table: &str,
) -> Result<Table, Failure> {
    let m = stored_manifest(plan, store, stage)?;
    let bytes = store
        .read_verified(&m, &format!("{table}.parquet"))
        .map_err(failed)?;
    Table::from_parquet(&bytes).map_err(failed)
}

pub fn read_events(store: &Store) -> Vec<Event> {
    events::read_all(store, &mut |w| eprintln!("memjam: warning: {w}"))
}

/// Writes a user's output file by a fresh temporary file renamed over `path`: a symlink
/// planted at `path` is replaced, never written through, and a reader never sees half a file.
pub fn write_output(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    use std::io::Write;
    let err = |e: std::io::Error| Failure::Run(format!("{}: {e}", path.display()));
    let name = path
        .file_name()
        .ok_or_else(|| Failure::Input(format!("{}: not a file name", path.display())))?;
    let tmp = path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(err)?;
    let written = f.write_all(bytes).and_then(|_| f.sync_all());
    if let Err(e) = written.and_then(|_| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e));
    }
    Ok(())
}
