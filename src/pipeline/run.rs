//! The scheduler: runs the stages a plan needs in dependency order, independent ones side by
//! side, each key computed by at most one process at a time (per-key lock files).

use std::collections::{BTreeMap, HashMap};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use super::events::{Event, EventKind, EventLog, KeyParts};
use super::host::{file_entries, inputs_of, StoreHost};
use super::plan::{key_of, Instance, Plan};
use super::progress::Lines;
use super::short;
use super::stage::{Ctx, StageError};
use super::store::{HitCheck, InputRef, Manifest, Store};

#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    pub targets: Vec<String>,
    /// Run only these stages; everything upstream must already be stored.
    pub only: Vec<String>,
    /// Recompute these stages even when cached.
    pub force: Vec<String>,
    /// Stages run side by side (default: the number of cores).
    pub jobs: usize,
    /// Print a line per stage to stderr.
    pub verbose: bool,
    /// Re-hash every cache hit in full before serving it (default: a stat of size and time).
    pub verify: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Ran {
        seconds: f64,
        resumed: bool,
    },
    Cached,
    Failed(String),
    /// Not run because an input failed or is missing.
    Skipped(String),
}

#[derive(Clone, Debug)]
pub struct StageResult {
    pub name: String,
    pub kind: String,
    pub key: Option<String>,
    pub outcome: Outcome,
}

#[derive(Clone, Debug, Default)]
pub struct RunSummary {
    pub results: Vec<StageResult>,
}

impl RunSummary {
    pub fn count(&self, f: impl Fn(&Outcome) -> bool) -> usize {
        self.results.iter().filter(|r| f(&r.outcome)).count()
    }

    pub fn line(&self) -> String {
        let ran = self.count(|o| matches!(o, Outcome::Ran { .. }));
        let cached = self.count(|o| matches!(o, Outcome::Cached));
        let failed = self.count(|o| matches!(o, Outcome::Failed(_)));
        let not_run = self.count(|o| matches!(o, Outcome::Skipped(_)));
        let mut line = format!("ran {ran}, cached {cached}, failed {failed}");
        if not_run > 0 {
            line.push_str(&format!(", not run {not_run}"));
        }
        line
    }

    /// The stages that failed and those not run because of them (or of an interruption),
    /// one line each, for the closing summary of a run that did not complete.
    pub fn problems(&self) -> Vec<String> {
        let mut out = Vec::new();
        for r in &self.results {
            match &r.outcome {
                Outcome::Failed(e) => out.push(format!("failed   {}: {e}", r.name)),
                Outcome::Skipped(e) => out.push(format!("not run  {}: {e}", r.name)),
                _ => {}
            }
        }
        out
    }

    pub fn ok(&self) -> bool {
        self.count(|o| matches!(o, Outcome::Failed(_) | Outcome::Skipped(_))) == 0
    }
}

/// The key parts of an instance given the manifests of its inputs.
pub fn parts_of(inst: &Instance, code_hash: &str, inputs: &BTreeMap<String, Manifest>) -> KeyParts {
    KeyParts {
        kind: inst.kind.name.to_string(),
        code_hash: code_hash.to_string(),
        params: inst.params.clone(),
        inputs: inputs
            .iter()
            .map(|(n, m)| (n.clone(), m.content.clone()))
            .collect(),
    }
}

/// The file metadata of a stage's tables (see [`Ctx`]'s `provenance`).
fn provenance(
    parts: &KeyParts,
    key: &str,
    inputs: &BTreeMap<String, Manifest>,
) -> BTreeMap<String, String> {
    let input_keys: BTreeMap<&str, &str> = inputs
        .iter()
        .map(|(n, m)| (n.as_str(), m.key.as_str()))
        .collect();
    BTreeMap::from([
        ("memjam.kind".to_string(), parts.kind.clone()),
        ("memjam.key".to_string(), key.to_string()),
        ("memjam.code_hash".to_string(), parts.code_hash.clone()),
        ("memjam.params".to_string(), parts.params.to_string()),
        (
            "memjam.inputs".to_string(),
            serde_json::to_string(&input_keys).expect("keys serialise"),
        ),
    ])
}

enum Slot {
    Pending,
    Claimed,
    Done(Manifest),
    Bad,
}

/// What processing one stage ended in, for the scheduler.
enum Processed {
    Settled(Slot, StageResult),
    /// An input's bytes did not match its manifest: it was quarantined, so it and this stage
    /// go back to pending (the input is recomputed first).
    Requeue {
        input: String,
        result: StageResult,
    },
}

/// The cores this process may use: Slurm's allocation (`SLURM_CPUS_PER_TASK`) when inside a
/// job, else what the OS gives it.
pub fn cores() -> usize {
    std::env::var("SLURM_CPUS_PER_TASK")
        .ok()
        .and_then(|s| s.trim().parse::<usize>().ok())
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Whether a signal asked the run to stop (no new stage starts after it).
fn stop_requested() -> bool {
    super::stage::STOP.load(Ordering::Relaxed)
}

/// Marks every pending stage that can no longer run: one whose input failed or was skipped,
/// and, once a stop was requested, every stage not yet started. `needed` is in dependency
/// order, so one forward pass reaches the fixed point.
fn settle(
    needed: &[&Instance],
    index: &HashMap<&str, usize>,
    slots: &mut [Slot],
    results: &mut Vec<StageResult>,
    stop: bool,
) {
    for (k, inst) in needed.iter().enumerate() {
        if !matches!(slots[k], Slot::Pending) {
            continue;
        }
        let failed_input = inst
            .inputs
            .values()
            .find(|u| matches!(slots[index[u.as_str()]], Slot::Bad));
        let why = match failed_input {
            Some(u) => format!("its input {u} did not complete"),
            None if stop => "not started: the run was interrupted".to_string(),
            None => continue,
        };
        slots[k] = Slot::Bad;
        results.push(StageResult {
            name: inst.name.clone(),
            kind: inst.kind.name.to_string(),
            key: None,
            outcome: Outcome::Skipped(why),
        });
    }
}

/// The first pending stage whose inputs are all done, with their manifests.
fn ready(
    needed: &[&Instance],
    index: &HashMap<&str, usize>,
    slots: &[Slot],
) -> Option<(usize, BTreeMap<String, Manifest>)> {
    needed.iter().enumerate().find_map(|(k, inst)| {
        if !matches!(slots[k], Slot::Pending) {
            return None;
        }
        inst.inputs
            .iter()
            .map(|(n, u)| match &slots[index[u.as_str()]] {
                Slot::Done(m) => Some((n.clone(), m.clone())),
                _ => None,
            })
            .collect::<Option<BTreeMap<_, _>>>()
            .map(|inputs| (k, inputs))
    })
}

pub fn run(
    plan: &Plan,
    store: &Store,
    log: &EventLog,
    code_hash: &(dyn Fn(&str) -> String + Sync),
    opts: &RunOptions,
) -> Result<RunSummary, String> {
    let needed: Vec<&Instance> = if opts.only.is_empty() {
        plan.needed(&opts.targets)?
    } else {
        for o in &opts.only {
            if plan.get(o).is_none() {
                return Err(format!(
                    "--only {o}: not a stage of pipeline '{}'",
                    plan.name
                ));
            }
        }
        // The named stages and, to look up their inputs, everything upstream of them.
        plan.needed(&opts.only)?
    };
    for f in &opts.force {
        if plan.get(f).is_none() {
            return Err(format!(
                "--force {f}: not a stage of pipeline '{}'",
                plan.name
            ));
        }
    }
    log.set_pipeline(&plan.name, &plan.file);
    // What a killed run left half-written; never an object, so never needed.
    let _ = store.clean_tmp(false);
    let cores = cores();
    let jobs = if opts.jobs == 0 { cores } else { opts.jobs }.max(1);
    let threads = (cores / jobs).max(1);
    let index: HashMap<&str, usize> = needed
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    let state = Mutex::new((
        needed.iter().map(|_| Slot::Pending).collect::<Vec<Slot>>(),
        Vec::<StageResult>::new(),
    ));
    let wake = Condvar::new();
    let requeued: Vec<std::sync::atomic::AtomicU8> =
        needed.iter().map(|_| Default::default()).collect();
    // Start lines printed so far, for "stage k of N" in a log.
    let start_lines = super::progress::Started::default();
    // The overall line: (settled, estimated work of the stages run, of all still to run).
    let estimate: Vec<f64> = needed
        .iter()
        .map(|i| plan.estimate(i).unwrap_or(0.0))
        .collect();
    let tally = Mutex::new((0usize, 0.0f64, estimate.iter().sum::<f64>()));
    // The pace of the stages that ran: (their wall seconds, their estimated particle-steps).
    let pace = Mutex::new((0.0f64, 0.0f64));
    let started = Instant::now();
    // Bars on a terminal, plain lines otherwise.
    let bars = std::io::stderr()
        .is_terminal()
        .then(indicatif::MultiProgress::new);
    let worker = || loop {
        let mut g = state.lock().unwrap_or_else(|p| p.into_inner());
        let job = loop {
            let (slots, results) = &mut *g;
            settle(&needed, &index, slots, results, stop_requested());
            if slots.iter().all(|s| matches!(s, Slot::Done(_) | Slot::Bad)) {
                // Wake the others: they may be waiting for a slot that will never come.
                wake.notify_all();
                break None;
            }
            if let Some((k, inputs)) = ready(&needed, &index, slots) {
                slots[k] = Slot::Claimed;
                break Some((k, inputs));
            }
            // Nothing ready: some slot is Claimed and its worker will notify when it ends.
            g = wake.wait(g).unwrap_or_else(|p| p.into_inner());
        };
        drop(g);
        let Some((k, inputs)) = job else { return };
        let inst = needed[k];
        let run_it = opts.only.is_empty() || opts.only.contains(&inst.name);
        let force = opts.force.contains(&inst.name);
        let bar = bars.as_ref().map(|m| {
            let b = m.add(indicatif::ProgressBar::new(1));
            b.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix:28} {bar:30} {percent:>3}% {elapsed_precise} eta {eta}",
                )
                .expect("valid template"),
            );
            b.set_prefix(inst.name.clone());
            b
        });
        // Outside a terminal (a Slurm log, `2>log`, a pipe): a start line with the stage's
        // place in the run, and a progress line every 30 s.
        let lines = (opts.verbose && bars.is_none()).then(|| {
            let (secs, work) = *pace.lock().unwrap_or_else(|p| p.into_inner());
            let rate = (work > 0.0).then(|| secs / work);
            Lines::new(
                start_lines.clone(),
                needed.len(),
                super::progress::start_hint(estimate[k], rate),
            )
        });
        let processed = process(
            inst,
            inputs,
            store,
            log,
            code_hash,
            run_it,
            force,
            opts.verify,
            threads,
            bar.clone(),
            lines,
        );
        if let Some(b) = bar {
            b.finish_and_clear();
        }
        let say = |r: &StageResult| {
            if opts.verbose {
                match &bars {
                    Some(m) => {
                        let _ = m.println(describe(r));
                    }
                    None => eprintln!("{} {}", super::progress::now_iso(), describe(r)),
                }
            }
        };
        let overall = |r: &StageResult| {
            let mut t = tally.lock().unwrap_or_else(|p| p.into_inner());
            t.0 += 1;
            match r.outcome {
                Outcome::Ran { seconds, .. } => {
                    t.1 += estimate[k];
                    if estimate[k] > 0.0 {
                        let mut p = pace.lock().unwrap_or_else(|p| p.into_inner());
                        p.0 += seconds;
                        p.1 += estimate[k];
                    }
                }
                _ => t.2 -= estimate[k],
            }
            let line = super::progress::overall(
                t.0,
                needed.len(),
                t.1,
                t.2,
                started.elapsed().as_secs_f64(),
            );
            if opts.verbose && matches!(r.outcome, Outcome::Ran { .. }) {
                match &bars {
                    Some(m) => {
                        let _ = m.println(line);
                    }
                    None => eprintln!("{line}"),
                }
            }
        };
        let mut g = state.lock().unwrap_or_else(|p| p.into_inner());
        match processed {
            Processed::Settled(slot, result) => {
                say(&result);
                overall(&result);
                g.0[k] = slot;
                g.1.push(result);
            }
            Processed::Requeue { input, result } => {
                let up = &needed[k].inputs[&input];
                let u = index[up.as_str()];
                let (slots, results) = &mut *g;
                if requeued[k].fetch_add(1, Ordering::Relaxed) > 0 {
                    // Recomputed once and corrupt again: the disk is not keeping bytes.
                    let msg = format!("input {up} was corrupt again after recomputing it");
                    let failed = StageResult {
                        outcome: Outcome::Failed(msg),
                        ..result
                    };
                    say(&failed);
                    slots[k] = Slot::Bad;
                    results.push(failed);
                } else {
                    say(&result);
                    // Unless another worker already sent it back: its cache hit was
                    // reported, the recomputation reports again.
                    if matches!(slots[u], Slot::Done(_)) {
                        results.retain(|r| r.name != *up);
                        slots[u] = Slot::Pending;
                    }
                    slots[k] = Slot::Pending;
                }
            }
        }
        wake.notify_all();
    };
    std::thread::scope(|s| {
        for _ in 0..jobs {
            s.spawn(worker);
        }
    });
    let (_, mut results) = state.into_inner().unwrap_or_else(|p| p.into_inner());
    let order: HashMap<&str, usize> = plan
        .instances
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    results.sort_by_key(|r| order[r.name.as_str()]);
    Ok(RunSummary { results })
}

pub fn describe(r: &StageResult) -> String {
    let key = r
        .key
        .as_deref()
        .map_or("-".to_string(), |k| short(k).to_string());
    match &r.outcome {
        Outcome::Ran { seconds, resumed } => format!(
            "ran     {:<28} {:<14} {key} {seconds:.2} s{}",
            r.name,
            r.kind,
            if *resumed {
                " (resumed from checkpoint)"
            } else {
                ""
            }
        ),
        Outcome::Cached => format!("cached  {:<28} {:<14} {key}", r.name, r.kind),
        Outcome::Failed(e) => format!("FAILED  {:<28} {:<14} {key} {e}", r.name, r.kind),
        Outcome::Skipped(e) => format!("skipped {:<28} {:<14} {key} ({e})", r.name, r.kind),
    }
}

#[allow(clippy::too_many_arguments)]
fn process(
    inst: &Instance,
    inputs: BTreeMap<String, Manifest>,
    store: &Store,
    log: &EventLog,
    code_hash: &(dyn Fn(&str) -> String + Sync),
    run_it: bool,
    force: bool,
    verify: bool,
    threads: usize,
    bar: Option<indicatif::ProgressBar>,
    lines: Option<Lines>,
) -> Processed {
    let parts = parts_of(inst, &code_hash(inst.kind.name), &inputs);
    let key = key_of(&parts);
    let result = |outcome: Outcome| StageResult {
        name: inst.name.clone(),
        kind: inst.kind.name.to_string(),
        key: Some(key.clone()),
        outcome,
    };
    let fail = |msg: String| {
        let mut e = Event::new(EventKind::Failed, &inst.name, &key);
        e.error = Some(msg.clone());
        let _ = log.append(e);
        Processed::Settled(Slot::Bad, result(Outcome::Failed(msg)))
    };
    let mut planned = Event::new(EventKind::Planned, &inst.name, &key);
    planned.parts = Some(parts.clone());
    if let Err(e) = log.append(planned) {
        return fail(e.to_string());
    }
    let cache_hit = || -> Option<Processed> {
        let m = store.manifest(&key).ok()?;
        // A cheap check on every hit (the full re-hash is `verify`'s, `run --verify`'s and
        // every reader's): a file missing or of another size than its manifest says is not
        // served; one with another time than committed is re-hashed first. What fails goes
        // to quarantine and the stage is computed again.
        let bad = match store.hit_check(&key, &m) {
            HitCheck::Same if !verify => None,
            HitCheck::Same => store.check(&key),
            HitCheck::Touched(why) => store
                .check(&key)
                .map(|wrong| format!("{why}, and re-hashed: {wrong}")),
            HitCheck::Bad(why) => Some(why),
        };
        if let Some(why) = bad {
            // Never served: if it cannot be moved aside, the stage fails instead (a commit
            // over it would find it and return its manifest).
            if let Err(e) = store.quarantine(&key) {
                return Some(fail(format!(
                    "stored object {} {why}, and it could not be quarantined: {e}",
                    short(&key)
                )));
            }
            eprintln!(
                "{}: stored object {} is corrupt ({why}): quarantined, computing it again",
                inst.name,
                short(&key)
            );
            return None;
        }
        let mut e = Event::new(EventKind::CacheHit, &inst.name, &key);
        e.content = Some(m.content.clone());
        let _ = log.append(e);
        Some(Processed::Settled(Slot::Done(m), result(Outcome::Cached)))
    };
    if !force {
        if let Some(hit) = cache_hit() {
            return hit;
        }
    }
    if !run_it {
        let msg =
            "not in the store, and this run computes only the stages it was asked for".to_string();
        return Processed::Settled(Slot::Bad, result(Outcome::Skipped(msg)));
    }
    // One process per key: wait for another holder, then take its result.
    let lock = loop {
        match store.try_lock(&key) {
            Ok(Some(l)) => break l,
            Ok(None) => {
                if stop_requested() {
                    let msg =
                        "not started: the run was interrupted while another process held its lock";
                    return Processed::Settled(Slot::Bad, result(Outcome::Skipped(msg.into())));
                }
                std::thread::sleep(Duration::from_millis(100));
                if !force {
                    if let Some(hit) = cache_hit() {
                        return hit;
                    }
                }
            }
            Err(e) => return fail(e.to_string()),
        }
    };
    if !force {
        if let Some(hit) = cache_hit() {
            return hit;
        }
    }
    let checkpoint = store.load_checkpoint(&key);
    let resumed = checkpoint.is_some();
    let mut started = Event::new(EventKind::Started, &inst.name, &key);
    started.parts = Some(parts.clone());
    started.resumed = Some(resumed);
    if let Err(e) = log.append(started) {
        return fail(e.to_string());
    }
    let staged = match store.staging(&key) {
        Ok(p) => p,
        Err(e) => return fail(e.to_string()),
    };
    if let Some(l) = &lines {
        l.start(&inst.name, inst.kind.name, resumed);
    }
    let t0 = Instant::now();
    let mut host = StoreHost {
        store,
        log,
        stage: inst.name.clone(),
        key: key.clone(),
        staged: staged.clone(),
        inputs: &inputs,
        bar,
        lines,
        last_progress_event: None,
    };
    let mut ctx = Ctx::new(
        &mut host,
        inputs_of(&inputs),
        checkpoint,
        threads,
        provenance(&parts, &key, &inputs),
    );
    let beating = AtomicBool::new(true);
    let outcome = std::thread::scope(|s| {
        let beat = s.spawn(|| {
            while beating.load(Ordering::Relaxed) {
                std::thread::park_timeout(Duration::from_secs(2));
                lock.heartbeat();
            }
        });
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
        let r = match pool {
            Ok(pool) => pool.install(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    (inst.kind.run)(&inst.params, &mut ctx)
                }))
            }),
            Err(e) => Ok(Err(StageError::Failed(e.to_string()))),
        };
        beating.store(false, Ordering::Relaxed);
        beat.thread().unpark();
        r
    });
    let seconds = t0.elapsed().as_secs_f64();
    let outcome = match outcome {
        Ok(r) => r,
        Err(panic) => Err(StageError::Failed(format!(
            "the stage panicked: {}",
            panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        ))),
    };
    let done = ctx.finish();
    match outcome {
        Ok(()) => {
            let manifest = Manifest {
                format: 1,
                key: key.clone(),
                kind: inst.kind.name.to_string(),
                code_hash: parts.code_hash.clone(),
                params: inst.params.clone(),
                inputs: inputs
                    .iter()
                    .map(|(n, m)| {
                        (
                            n.clone(),
                            InputRef {
                                key: m.key.clone(),
                                content: m.content.clone(),
                            },
                        )
                    })
                    .collect(),
                files: file_entries(done.outputs),
                content: String::new(),
                mtimes: BTreeMap::new(),
            };
            let work = done.work;
            // A checkpoint the stage could not read was dropped: it started over.
            let resumed = resumed && done.had_checkpoint;
            match store.commit(&staged, manifest, force) {
                Ok(m) => {
                    store.drop_checkpoint(&key);
                    let mut e = Event::new(EventKind::Finished, &inst.name, &key);
                    e.seconds = Some(seconds);
                    e.content = Some(m.content.clone());
                    e.work = (work > 0.0).then_some(work);
                    e.resumed = Some(resumed);
                    let _ = log.append(e);
                    drop(lock);
                    Processed::Settled(Slot::Done(m), result(Outcome::Ran { seconds, resumed }))
                }
                Err(e) => {
                    let _ = std::fs::remove_dir_all(&staged);
                    fail(e.to_string())
                }
            }
        }
        Err(StageError::CorruptInput { input, why }) => {
            let _ = std::fs::remove_dir_all(&staged);
            let bad = &inputs[&input].key;
            // Quarantined only if it is still corrupt (another process may have fixed it).
            if store.object_dir(bad).exists() && store.check(bad).is_some() {
                if let Err(e) = store.quarantine(bad) {
                    return fail(format!(
                        "input {input} is corrupt ({why}) and cannot be quarantined: {e}"
                    ));
                }
            }
            let mut e = Event::new(EventKind::Failed, &inst.name, &key);
            e.error = Some(format!(
                "input {input} is corrupt ({why}): quarantined, recomputing it"
            ));
            let _ = log.append(e);
            let msg =
                format!("input {input} was corrupt ({why}): quarantined; recomputing it first");
            Processed::Requeue {
                input,
                result: result(Outcome::Skipped(msg)),
            }
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staged);
            fail(e.to_string())
        }
    }
}
