//! Slurm: a pipeline's missing stages as job arrays over a shared store, Slurm doing the
//! scheduling.
//!
//! `emit` writes the plan into the store (`plans/P.toml`, the pipeline text, and one
//! `plans/ID.json` per missing stage: stage, kind, code hash, parameters, inputs by planned
//! id and by key where known) and, into a folder, one `sbatch` script per (topological
//! level, stage kind) with `--array=1-N%K` over that group's planned ids, and `submit.sh`
//! chaining the levels with `--dependency=afterok`. A stage's key depends on its inputs'
//! content, unknown until they ran, so array tasks name stages by *planned id* =
//! blake3(plan, stage name); `run_key` (the worker) turns it into the real key once the
//! inputs are stored, and then runs through the ordinary scheduler: the per-key lock
//! (create-exclusive file, owner, heartbeat, stale takeover — safe on network filesystems
//! where flock is not), cache hit if another worker was first, checkpoint and resume, and
//! its own event file (one per process: no two nodes append to one file).

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use super::events::EventLog;
use super::plan::{Catalog, Plan};
use super::queries;
use super::run::{run, RunOptions, RunSummary};
use super::short;
use super::store::{write_synced, Store};

/// One missing stage, as a worker needs it (no pipeline file).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Planned {
    pub id: String,
    /// The plan it belongs to (`plans/PLAN.toml` holds the pipeline text).
    pub plan: String,
    pub stage: String,
    pub kind: String,
    pub code_hash: String,
    pub params: Value,
    /// Input name → the upstream's planned id (missing at emit time) or stored key.
    pub inputs: BTreeMap<String, Upstream>,
    pub level: usize,
    /// Estimated particle-steps (DEM stages).
    pub cost: Option<f64>,
    /// The pipeline file the plan was made from, absolute: the worker parses the stored text
    /// as if it were there, so that files the pipeline names relative to its folder (a
    /// prepare's `start`) resolve to the same path and hash as at emit time.
    #[serde(default)]
    pub pipeline_file: Option<PathBuf>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Upstream {
    Planned(String),
    Stored(String),
}

#[derive(Clone, Debug)]
pub struct SlurmOptions {
    pub out: PathBuf,
    pub partition: Option<String>,
    pub account: Option<String>,
    /// Array tasks of one script running at once (`%K`).
    pub max_parallel: usize,
    /// CPUs per DEM task (analysis stages get one).
    pub cpus: usize,
    /// Engine throughput per core [particle-steps/s] for the time limit.
    pub throughput: f64,
    /// Stage → how many times slower than `throughput` it runs (its contact law; absent: 1).
    pub slowdown: BTreeMap<String, f64>,
    /// Time limit = safety × estimate, at least `floor_minutes`.
    pub safety: f64,
    pub floor_minutes: f64,
    /// The memjam binary the tasks run (absolute).
    pub binary: PathBuf,
}

pub struct Emitted {
    pub plan: String,
    pub scripts: Vec<PathBuf>,
    pub missing: usize,
    pub submit: PathBuf,
}

/// The longest time limit written (a year; Slurm's own ceiling is a partition's MaxTime).
pub const MAX_MINUTES: f64 = 525_600.0;
/// The most CPUs a task may ask for, and the largest array throttle (above Slurm's
/// default MaxArraySize of 1001 it can only mean a typo).
pub const MAX_CPUS: usize = 1024;
pub const MAX_PARALLEL: usize = 10_000;

fn plans_dir(store: &Store) -> PathBuf {
    store.root.join("plans")
}

/// blake3 over the pipeline text, the file it was read from (relative names in it, such as
/// a start file, resolve against that folder: two copies elsewhere are two plans) and the
/// code hash of every kind it uses.
pub fn plan_hash(plan: &Plan, text: &str, code_hash: &dyn Fn(&str) -> String) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-slurm-plan-v2\0");
    h.update(text.as_bytes());
    h.update(b"\0");
    let origin = std::path::absolute(&plan.file).unwrap_or_else(|_| plan.file.clone());
    h.update(origin.to_string_lossy().as_bytes());
    let mut kinds: Vec<&str> = plan.instances.iter().map(|i| i.kind.name).collect();
    kinds.sort_unstable();
    kinds.dedup();
    for k in kinds {
        h.update(b"\0");
        h.update(k.as_bytes());
        h.update(b"=");
        h.update(code_hash(k).as_bytes());
    }
    h.finalize().to_hex().to_string()
}

pub fn planned_id(plan: &str, stage: &str) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-planned-v1\0");
    h.update(plan.as_bytes());
    h.update(b"\0");
    h.update(stage.as_bytes());
    h.finalize().to_hex().to_string()
}

/// `HH:MM:SS` for Slurm's --time.
fn hms(minutes: f64) -> String {
    let m = minutes.ceil() as u64;
    format!("{:02}:{:02}:00", m / 60, m % 60)
}

/// A partition or account name as Slurm spells them (a comma separates several).
fn slurm_name(v: &str) -> bool {
    !v.is_empty()
        && v.len() <= 200
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || "_.,-".contains(c))
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// Refuses options whose values Slurm would not accept or a script must not hold, before
/// anything is written.
pub fn check(opts: &SlurmOptions) -> Result<(), String> {
    if !(1..=MAX_PARALLEL).contains(&opts.max_parallel) {
        return Err(format!(
            "--max-parallel {}: must lie in 1..={MAX_PARALLEL} (an array throttle above \
             Slurm's largest array size means nothing)",
            opts.max_parallel
        ));
    }
    if !(1..=MAX_CPUS).contains(&opts.cpus) {
        return Err(format!(
            "--cpus-per-task {}: must lie in 1..={MAX_CPUS}",
            opts.cpus
        ));
    }
    if !(opts.safety.is_finite() && opts.safety >= 1.0) {
        return Err(format!("--safety {}: must be finite and ≥ 1", opts.safety));
    }
    if !(opts.floor_minutes > 0.0 && opts.floor_minutes <= MAX_MINUTES) {
        return Err(format!(
            "--min-minutes {:e}: must lie in (0, {MAX_MINUTES}] (time limits end at a year here)",
            opts.floor_minutes
        ));
    }
    // Values that end up in the scripts: a fixed character set, never a line or a command.
    for (flag, v) in [
        ("--partition", &opts.partition),
        ("--account", &opts.account),
    ] {
        if let Some(v) = v {
            if !slurm_name(v) {
                return Err(format!(
                    "{flag} {v:?}: Slurm names use letters, digits and _ . , - only"
                ));
            }
        }
    }
    let shown = opts.out.display().to_string();
    if shown.chars().any(|c| c.is_control() || c == '%') {
        return Err(format!(
            "--out {shown:?}: the folder's path may not hold control characters or % (Slurm reads % in --output as a pattern)"
        ));
    }
    Ok(())
}

/// Writes the plan into the store and the scripts into `opts.out`.
pub fn emit(
    plan: &Plan,
    text: &str,
    targets: &[String],
    store: &Store,
    code_hash: &dyn Fn(&str) -> String,
    opts: &SlurmOptions,
) -> Result<Emitted, String> {
    check(opts)?;
    let needed: Vec<String> = plan
        .needed(targets)?
        .iter()
        .map(|i| i.name.clone())
        .collect();
    let (keys, stored) = queries::current_keys(plan, store, code_hash);
    let status = queries::status(plan, store, &[], code_hash);
    let cost: BTreeMap<&str, Option<f64>> =
        status.iter().map(|s| (s.name.as_str(), s.cost)).collect();
    let p = plan_hash(plan, text, code_hash);
    let dir = plans_dir(store);
    fn io(path: &Path) -> impl Fn(super::store::StoreError) -> String + '_ {
        move |e| format!("{}: {e}", path.display())
    }
    let origin = std::path::absolute(&plan.file).unwrap_or_else(|_| plan.file.clone());
    // Levels over the missing stages only (stored ones are done).
    let mut level: BTreeMap<String, usize> = BTreeMap::new();
    let mut planned: Vec<Planned> = Vec::new();
    for inst in plan.instances.iter().filter(|i| needed.contains(&i.name)) {
        if stored.contains_key(&inst.name) {
            continue;
        }
        let mut inputs = BTreeMap::new();
        let mut lv = 0;
        for (name, up) in &inst.inputs {
            let u = match level.get(up) {
                Some(l) => {
                    lv = lv.max(l + 1);
                    Upstream::Planned(planned_id(&p, up))
                }
                None => Upstream::Stored(keys.get(up).cloned().unwrap_or_default()),
            };
            inputs.insert(name.clone(), u);
        }
        level.insert(inst.name.clone(), lv);
        planned.push(Planned {
            id: planned_id(&p, &inst.name),
            plan: p.clone(),
            stage: inst.name.clone(),
            kind: inst.kind.name.to_string(),
            code_hash: code_hash(inst.kind.name),
            params: inst.params.clone(),
            inputs,
            level: lv,
            cost: cost.get(inst.name.as_str()).copied().flatten(),
            pipeline_file: Some(origin.clone()),
        });
    }
    // One array per (level, kind): the kind decides the resources. Every time limit is
    // checked before anything is written.
    let mut groups: BTreeMap<(usize, String), Vec<&Planned>> = BTreeMap::new();
    for e in &planned {
        groups.entry((e.level, e.kind.clone())).or_default().push(e);
    }
    let mut limits: BTreeMap<(usize, String), (usize, f64)> = BTreeMap::new();
    for ((lv, kind), tasks) in &groups {
        let dem = tasks.iter().any(|t| t.cost.is_some());
        let cpus = if dem { opts.cpus } else { 1 };
        let at_speed = |t: &Planned| {
            let f = opts.slowdown.get(&t.stage).copied().unwrap_or(1.0);
            t.cost.map(|c| c * f)
        };
        let worst = tasks.iter().filter_map(|t| at_speed(t)).fold(0.0, f64::max);
        let minutes =
            (opts.safety * worst / (opts.throughput * cpus as f64) / 60.0).max(opts.floor_minutes);
        if !(minutes <= MAX_MINUTES) {
            return Err(format!(
                "level {lv}, {kind}: a task's time limit would be {minutes:.3e} minutes, beyond \
                 a year ({MAX_MINUTES}): the scene is too large for one task (fewer particles \
                 or cycles per stage), or --throughput is too small"
            ));
        }
        limits.insert((*lv, kind.clone()), (cpus, minutes));
    }
    fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let text_path = dir.join(format!("{p}.toml"));
    write_synced(&text_path, text.as_bytes()).map_err(io(&text_path))?;
    for e in &planned {
        let path = dir.join(format!("{}.json", e.id));
        let mut j = serde_json::to_string_pretty(e).expect("serialises");
        j.push('\n');
        write_synced(&path, j.as_bytes()).map_err(io(&path))?;
    }
    let out = &opts.out;
    fs::create_dir_all(out.join("logs")).map_err(|e| format!("{}: {e}", out.display()))?;
    let wio = |path: &Path, e: std::io::Error| format!("{}: {e}", path.display());
    let mut scripts = Vec::new();
    let mut submit = String::from(
        "#!/usr/bin/env bash\n# Submits the plan's job arrays; each waits (afterok) for the arrays holding its inputs.\n# Generated by `memjam plan --emit slurm`.\nset -euo pipefail\ncd \"$(dirname \"$0\")\"\n",
    );
    // Shell variable holding each stage's array job id.
    let var_of = |lv: usize, kind: &str| format!("j_L{lv}_{}", kind.replace(['.', '-'], "_"));
    let stage_var: BTreeMap<&str, String> = planned
        .iter()
        .map(|e| (e.stage.as_str(), var_of(e.level, &e.kind)))
        .collect();
    let root =
        std::path::absolute(&store.root).map_err(|e| format!("{}: {e}", store.root.display()))?;
    for ((lv, kind), tasks) in &groups {
        let (cpus, minutes) = limits[&(*lv, kind.clone())];
        let name = format!("L{lv}-{}", kind.replace('.', "_"));
        let keys_path = out.join(format!("{name}.keys"));
        let list: String = tasks.iter().map(|t| format!("{}\n", t.id)).collect();
        fs::write(&keys_path, list).map_err(|e| wio(&keys_path, e))?;
        let mut s = String::new();
        let _ = writeln!(s, "#!/usr/bin/env bash");
        let _ = writeln!(
            s,
            "# {} × {kind} at level {lv}: {}",
            tasks.len(),
            tasks
                .iter()
                .map(|t| t.stage.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(s, "#SBATCH --job-name=memjam-{name}");
        let _ = writeln!(s, "#SBATCH --array=1-{}%{}", tasks.len(), opts.max_parallel);
        let _ = writeln!(s, "#SBATCH --cpus-per-task={cpus}");
        let _ = writeln!(
            s,
            "#SBATCH --mem={}M",
            if tasks.iter().any(|t| t.cost.is_some()) {
                2048
            } else {
                1024
            }
        );
        let _ = writeln!(s, "#SBATCH --time={}", hms(minutes));
        let _ = writeln!(s, "#SBATCH --requeue");
        let _ = writeln!(s, "#SBATCH --open-mode=append");
        if let Some(pa) = &opts.partition {
            let _ = writeln!(s, "#SBATCH --partition={pa}");
        }
        if let Some(a) = &opts.account {
            let _ = writeln!(s, "#SBATCH --account={a}");
        }
        let _ = writeln!(s, "set -euo pipefail");
        let _ = writeln!(
            s,
            "id=$(sed -n \"${{SLURM_ARRAY_TASK_ID}}p\" {})",
            quote(&keys_path)
        );
        // exec: SIGTERM (time limit, scancel, preemption) reaches memjam itself, which
        // checkpoints and exits non-zero; a requeued or resubmitted task resumes from it.
        let _ = writeln!(
            s,
            "exec {} run-key --store {} \"$id\"",
            quote(&opts.binary),
            quote(&root)
        );
        let path = out.join(format!("{name}.sbatch"));
        fs::write(&path, s).map_err(|e| wio(&path, e))?;
        let mut deps: Vec<String> = tasks
            .iter()
            .flat_map(|t| t.inputs.values())
            .filter_map(|u| match u {
                Upstream::Planned(id) => planned
                    .iter()
                    .find(|e| &e.id == id)
                    .map(|e| format!("${{{}%%;*}}", stage_var[e.stage.as_str()])),
                Upstream::Stored(_) => None,
            })
            .collect();
        deps.sort();
        deps.dedup();
        let dep = if deps.is_empty() {
            String::new()
        } else {
            format!("--dependency=afterok:{} ", deps.join(":"))
        };
        let var = var_of(*lv, kind);
        // The log path is given here, where the shell quotes it (a space, a quote in the
        // folder's name), not in an #SBATCH line that sbatch splits itself.
        let _ = writeln!(submit, "{var}=$(sbatch --parsable --output=\"$PWD/logs/{name}-%A_%a.out\" {dep}{name}.sbatch)\necho \"submitted {name} ({} tasks): job ${var}\"", tasks.len());
        scripts.push(path);
    }
    let submit_path = out.join("submit.sh");
    fs::write(&submit_path, submit).map_err(|e| wio(&submit_path, e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        for p in scripts.iter().chain([&submit_path]) {
            let _ = fs::set_permissions(p, fs::Permissions::from_mode(0o755));
        }
    }
    Ok(Emitted {
        plan: p,
        scripts,
        missing: planned.len(),
        submit: submit_path,
    })
}

/// The planned stage `id` (a full id or a unique prefix).
pub fn load_planned(store: &Store, id: &str) -> Result<Planned, String> {
    let dir = plans_dir(store);
    let names: Vec<String> = fs::read_dir(&dir)
        .map_err(|e| {
            format!(
                "{}: {e} (was a plan emitted into this store?)",
                dir.display()
            )
        })?
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".json") && n.starts_with(id))
        .collect();
    let name = match names.as_slice() {
        [one] => one,
        [] => return Err(format!("no planned stage '{id}' in {}", dir.display())),
        _ => {
            return Err(format!(
                "'{id}' names {} planned stages; give more of it",
                names.len()
            ))
        }
    };
    let bytes = fs::read(dir.join(name)).map_err(|e| format!("{name}: {e}"))?;
    serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", dir.join(name).display()))
}

/// The worker: computes the planned stage `id` (or takes the cache hit), through the
/// ordinary scheduler, its inputs already stored.
pub fn run_key(
    store: &Store,
    id: &str,
    catalog: &dyn Catalog,
    code_hash: &(dyn Fn(&str) -> String + Sync),
    log: &EventLog,
) -> Result<RunSummary, String> {
    let e = load_planned(store, id)?;
    let here = code_hash(&e.kind);
    if here != e.code_hash {
        return Err(format!(
            "this memjam binary's code for '{}' ({}) is not the one the plan was made with ({}): re-emit the plan with this binary",
            e.kind,
            short(&here),
            short(&e.code_hash)
        ));
    }
    let text_path = plans_dir(store).join(format!("{}.toml", e.plan));
    let text =
        fs::read_to_string(&text_path).map_err(|err| format!("{}: {err}", text_path.display()))?;
    let as_file = e.pipeline_file.as_deref().unwrap_or(&text_path);
    let plan = Plan::parse(as_file, &text, catalog).map_err(|err| err.to_string())?;
    let inst = plan
        .get(&e.stage)
        .ok_or_else(|| format!("plan {} has no stage '{}'", short(&e.plan), e.stage))?;
    if inst.params != e.params {
        // A start file is resolved again (path and blake3): name it when that is what moved.
        let start = |v: &Value| v.get("start").cloned();
        let why = match (start(&inst.params), start(&e.params)) {
            (Some(now), Some(then)) if now != then => format!(
                ": its start file changed since the plan was emitted (then {}, now {}); \
                 re-emit the plan",
                then, now
            ),
            _ => " (re-emit the plan)".to_string(),
        };
        return Err(format!(
            "stage '{}': the plan's parameters differ from its pipeline text{why}",
            e.stage
        ));
    }
    let opts = RunOptions {
        only: vec![e.stage.clone()],
        jobs: 1,
        verbose: true,
        ..RunOptions::default()
    };
    let summary = run(&plan, store, log, code_hash, &opts).map_err(|err| err.to_string())?;
    let missing: Vec<String> = summary
        .results
        .iter()
        .filter_map(|r| match &r.outcome {
            super::run::Outcome::Skipped(why) if r.name != e.stage => {
                Some(format!("{} ({why})", r.name))
            }
            _ => None,
        })
        .collect();
    if !missing.is_empty() {
        return Err(format!(
            "stage '{}' cannot run yet: its inputs are not stored: {}",
            e.stage,
            missing.join(", ")
        ));
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_round_up_to_minutes() {
        assert_eq!(hms(10.0), "00:10:00");
        assert_eq!(hms(61.2), "01:02:00");
        assert_eq!(hms(6000.0), "100:00:00");
    }

    #[test]
    fn planned_ids_differ_by_plan_and_stage() {
        let a = planned_id("p", "fit");
        assert_ne!(a, planned_id("p", "fit2"));
        assert_ne!(a, planned_id("q", "fit"));
        assert_eq!(a, planned_id("p", "fit"));
    }

    #[test]
    fn slurm_names_refuse_what_a_shell_or_sbatch_would_read() {
        assert!(slurm_name("gpu,cpu_long-2.a"));
        for bad in [
            "",
            "a\nsbatch evil",
            "a b",
            "a;b",
            "$(x)",
            "a'b",
            "a\"b",
            "a#b",
        ] {
            assert!(!slurm_name(bad), "{bad:?}");
        }
    }

    #[test]
    fn paths_are_quoted_for_the_shell() {
        assert_eq!(quote(Path::new("/a b/it's")), "'/a b/it'\\''s'");
    }
}
