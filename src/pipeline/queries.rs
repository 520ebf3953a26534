//! What the store and the event log say about a pipeline: status, history, why a stage would
//! rerun, provenance, integrity, garbage.

use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet, HashMap};

use super::events::{Event, EventKind, KeyParts};
use super::plan::{key_of, Plan};
use super::run::parts_of;
use super::short;
use super::store::{Manifest, Store};

#[derive(Clone, Debug, Serialize)]
pub struct StageStatus {
    pub name: String,
    pub kind: String,
    /// The key the stage has now, when its inputs are known.
    pub key: Option<String>,
    /// cached, missing, stale, running or failed.
    pub state: &'static str,
    /// Wall time of its last finished run.
    pub seconds: Option<f64>,
    /// Estimated work in particle-steps, when the kind can tell.
    pub cost: Option<f64>,
}

/// The current key of every instance whose inputs are all stored, and their manifests.
pub fn current_keys(
    plan: &Plan,
    store: &Store,
    code_hash: &dyn Fn(&str) -> String,
) -> (HashMap<String, String>, HashMap<String, Manifest>) {
    let mut keys = HashMap::new();
    let mut stored: HashMap<String, Manifest> = HashMap::new();
    for inst in &plan.instances {
        let mut inputs = BTreeMap::new();
        let mut known = true;
        for (n, up) in &inst.inputs {
            match stored.get(up) {
                Some(m) => {
                    inputs.insert(n.clone(), m.clone());
                }
                None => known = false,
            }
        }
        if !known {
            continue;
        }
        let key = key_of(&parts_of(inst, &code_hash(inst.kind.name), &inputs));
        if let Ok(m) = store.manifest(&key) {
            stored.insert(inst.name.clone(), m);
        }
        keys.insert(inst.name.clone(), key);
    }
    (keys, stored)
}

/// Which records a run of `plan` wrote: its name, and its file where the record names one
/// (two files of one `[pipeline] name` do not share a history).
struct Ours<'a> {
    name: &'a str,
    file: String,
}

impl Ours<'_> {
    fn of(plan: &Plan) -> Ours<'_> {
        Ours {
            name: &plan.name,
            file: super::events::pipeline_identity(&plan.file),
        }
    }

    fn wrote(&self, e: &Event) -> bool {
        e.pipeline.as_deref() == Some(self.name)
            && e.pipeline_file.as_deref().is_none_or(|f| f == self.file)
    }
}

pub fn status(
    plan: &Plan,
    store: &Store,
    events: &[Event],
    code_hash: &dyn Fn(&str) -> String,
) -> Vec<StageStatus> {
    let (keys, stored) = current_keys(plan, store, code_hash);
    let ours = Ours::of(plan);
    let mut last_by_key: HashMap<&str, &Event> = HashMap::new();
    let mut finished_names: BTreeSet<&str> = BTreeSet::new();
    let mut seconds: HashMap<&str, f64> = HashMap::new();
    for e in events {
        if matches!(
            e.event,
            EventKind::Started | EventKind::Finished | EventKind::Failed
        ) {
            last_by_key.insert(&e.key, e);
        }
        // A stage name means something only in its own pipeline.
        if e.event == EventKind::Finished {
            if ours.wrote(e) {
                finished_names.insert(&e.stage);
            }
            if let Some(s) = e.seconds {
                seconds.insert(&e.key, s);
            }
        }
    }
    let upstream = |inst| upstream_params(plan, inst);
    plan.instances
        .iter()
        .map(|inst| {
            let key = keys.get(&inst.name).cloned();
            let state = match &key {
                Some(k) if stored.contains_key(&inst.name) => "cached",
                Some(k) if store.locked(k) => "running",
                Some(k) if store.corrupt(k).is_some() => "corrupt",
                Some(k)
                    if last_by_key
                        .get(k.as_str())
                        .is_some_and(|e| e.event == EventKind::Failed) =>
                {
                    "failed"
                }
                _ if finished_names.contains(inst.name.as_str()) => "stale",
                _ => "missing",
            };
            StageStatus {
                name: inst.name.clone(),
                kind: inst.kind.name.to_string(),
                seconds: key.as_deref().and_then(|k| seconds.get(k).copied()),
                key,
                state,
                cost: inst.cost.and_then(|cost| {
                    cost(&super::plan::CostInput {
                        params: &inst.params,
                        upstream: upstream(inst),
                    })
                }),
            }
        })
        .collect()
}

/// Each stage's upstream parameters, nearest first (see [`Plan::upstream_params`]).
pub fn upstream_params<'a>(plan: &'a Plan, inst: &super::plan::Instance) -> Vec<&'a Value> {
    plan.upstream_params(inst)
}

/// The plan's estimated work with each stage's own parameters passed through `transform`
/// first (a what-if: the same scene with other settings, priced by the same cost model).
pub fn total_cost_with(plan: &Plan, transform: &dyn Fn(&Value) -> Value) -> f64 {
    plan.instances
        .iter()
        .filter_map(|inst| {
            let params = transform(&inst.params);
            (inst.cost?)(&super::plan::CostInput {
                params: &params,
                upstream: upstream_params(plan, inst),
            })
        })
        .sum()
}

/// Each stage's work still to do, in particle-steps: 0 when cached; otherwise its kind's
/// estimate, scaled by what a stored *sibling* took against its own estimate. A sibling is a
/// stage of the plan with the same kind and parameters whose upstream parameters differ only
/// in `seed` (the same protocol on another realization), run in this store with its work
/// recorded. Returns the costs and how many of them a sibling priced.
pub fn work_to_run(plan: &Plan, status: &[StageStatus], events: &[Event]) -> (Vec<f64>, usize) {
    let work: HashMap<&str, f64> = events
        .iter()
        .filter(|e| e.event == EventKind::Finished)
        .filter_map(|e| Some((e.key.as_str(), e.work?)))
        .collect();
    let sibling = |inst: &super::plan::Instance| {
        let without_seed = |v: &Value| {
            let mut v = v.clone();
            if let Some(m) = v.as_object_mut() {
                m.remove("seed");
            }
            v
        };
        let up: Vec<Value> = upstream_params(plan, inst)
            .into_iter()
            .map(without_seed)
            .collect();
        serde_json::to_string(&(inst.kind.name, &inst.params, up)).unwrap_or_default()
    };
    // Measured over estimated, per sibling group.
    let mut ratios: HashMap<String, (f64, f64)> = HashMap::new();
    for (inst, s) in plan.instances.iter().zip(status) {
        if let (Some(model), Some(w)) = (s.cost, s.key.as_deref().and_then(|k| work.get(k))) {
            if s.state == "cached" && model > 0.0 {
                let r = ratios.entry(sibling(inst)).or_default();
                r.0 += w;
                r.1 += model;
            }
        }
    }
    let mut by_sibling = 0;
    let costs = plan
        .instances
        .iter()
        .zip(status)
        .map(|(inst, s)| match (s.state, s.cost) {
            ("cached", _) | (_, None) => 0.0,
            (_, Some(model)) => match ratios.get(&sibling(inst)) {
                Some(&(w, m)) => {
                    by_sibling += 1;
                    model * w / m
                }
                _ => model,
            },
        })
        .collect();
    (costs, by_sibling)
}

/// The estimated wall time, in particle-steps of one core: the run's own schedule replayed
/// (`jobs` workers, each taking the first stage in plan order whose inputs are done, as
/// `pipeline::run` does; a stage on one worker's share of the cores). `costs[i]` is the work of
/// `plan.instances[i]` still to do (0 when cached or not priced). It is never below the work
/// over the workers nor below the longest chain of stages.
pub fn scheduled_wall(plan: &Plan, costs: &[f64], jobs: usize) -> f64 {
    let index: HashMap<&str, usize> = plan
        .instances
        .iter()
        .enumerate()
        .map(|(k, i)| (i.name.as_str(), k))
        .collect();
    let inputs: Vec<Vec<usize>> = plan
        .instances
        .iter()
        .map(|i| {
            i.inputs
                .values()
                .filter_map(|u| index.get(u.as_str()).copied())
                .collect()
        })
        .collect();
    schedule(&inputs, costs, jobs)
}

/// When the last of the stages ends, each stage `k` taking `costs[k]` after its `inputs[k]`,
/// on `jobs` workers that take the first ready stage in order.
fn schedule(inputs: &[Vec<usize>], costs: &[f64], jobs: usize) -> f64 {
    let n = inputs.len();
    // Each stage's inputs still running or waiting, and who waits on it: a finished stage
    // readies its dependents, so the replay stays O(n log n) up to the plan's 100 000 stages.
    let mut waiting: Vec<usize> = vec![0; n];
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, ins) in inputs.iter().enumerate() {
        let distinct: BTreeSet<usize> = ins.iter().copied().collect();
        waiting[k] = distinct.len();
        for u in distinct {
            dependents[u].push(k);
        }
    }
    let mut ready: BTreeSet<usize> = (0..n).filter(|&k| waiting[k] == 0).collect();
    let mut running: Vec<(f64, usize)> = Vec::new();
    let mut now = 0.0f64;
    loop {
        while running.len() < jobs.max(1) {
            let Some(k) = ready.pop_first() else {
                break;
            };
            running.push((now + costs[k], k));
        }
        // The next stage to end (the earliest in plan order on a tie, as the runner would).
        let Some(next) = (0..running.len()).min_by(|&a, &b| {
            running[a]
                .0
                .total_cmp(&running[b].0)
                .then(running[a].1.cmp(&running[b].1))
        }) else {
            break;
        };
        let (end, k) = running.swap_remove(next);
        now = end;
        for &d in &dependents[k] {
            waiting[d] -= 1;
            if waiting[d] == 0 {
                ready.insert(d);
            }
        }
    }
    now
}

/// The objects (key, file name) holding a file whose blake3 is `hash`, in key order.
pub fn holders_of(store: &Store, hash: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for k in store.keys().unwrap_or_default() {
        if let Ok(m) = store.manifest(&k) {
            out.extend(
                m.files
                    .iter()
                    .filter(|f| f.blake3 == hash)
                    .map(|f| (k.clone(), f.name.clone())),
            );
        }
    }
    out
}

/// Why a stage would run again: what differs between its current key parts and those of its
/// last finished run.
pub fn why(
    plan: &Plan,
    store: &Store,
    events: &[Event],
    code_hash: &dyn Fn(&str) -> String,
    stage: &str,
) -> Result<Vec<String>, String> {
    let inst = plan
        .get(stage)
        .ok_or_else(|| format!("'{stage}' is not a stage of pipeline '{}'", plan.name))?;
    let (keys, stored) = current_keys(plan, store, code_hash);
    let ours = Ours::of(plan);
    let last = events.iter().rev().find(|e| {
        e.stage == stage && e.event == EventKind::Started && e.parts.is_some() && ours.wrote(e)
    });
    let Some(last) = last else {
        return Ok(vec![format!("'{stage}' has never run in this store")]);
    };
    let old = last.parts.as_ref().expect("filtered");
    let Some(key) = keys.get(stage) else {
        let missing: Vec<&String> = inst
            .inputs
            .values()
            .filter(|u| !stored.contains_key(*u))
            .collect();
        return Ok(vec![format!(
            "its inputs are not all stored yet (missing: {}); they decide its key",
            missing
                .iter()
                .map(|s| s.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )]);
    };
    let mut inputs = BTreeMap::new();
    for (n, up) in &inst.inputs {
        inputs.insert(n.clone(), stored[up].clone());
    }
    let now = parts_of(inst, &code_hash(inst.kind.name), &inputs);
    let mut out = diff_parts(old, &now);
    if out.is_empty() {
        // The last event of this key says whether its run failed, and with what.
        let failed = events
            .iter()
            .rev()
            .find(|e| e.stage == stage && &e.key == key && ours.wrote(e))
            .filter(|e| e.event == EventKind::Failed)
            .map(|e| e.error.clone().unwrap_or_default());
        let state = match (store.has(key), store.corrupt(key), failed) {
            (_, Some(_), _) => "stored with an invalid manifest: `memjam verify` quarantines it \
                 and the next run recomputes it"
                .to_string(),
            (true, None, _) => "stored (a cache hit)".to_string(),
            (false, None, Some(error)) => {
                format!("not stored: its last run failed ({error})")
            }
            (false, None, None) => "not stored (it was removed or never finished)".to_string(),
        };
        out.push(format!(
            "nothing changed since its last run: key {} is {state}",
            short(key)
        ));
    }
    Ok(out)
}

pub fn diff_parts(old: &KeyParts, now: &KeyParts) -> Vec<String> {
    let mut out = Vec::new();
    if old.kind != now.kind {
        out.push(format!("stage kind changed: {} → {}", old.kind, now.kind));
    }
    if old.code_hash != now.code_hash {
        out.push(format!(
            "code changed: {} → {}",
            short(&old.code_hash),
            short(&now.code_hash)
        ));
    }
    let (po, pn) = (flatten(&old.params), flatten(&now.params));
    for (k, v) in &pn {
        match po.get(k) {
            None => out.push(format!("parameter {k} added: {v}")),
            Some(o) if o != v => out.push(format!("parameter {k} changed: {o} → {v}")),
            _ => {}
        }
    }
    for k in po.keys().filter(|k| !pn.contains_key(*k)) {
        out.push(format!("parameter {k} removed"));
    }
    for (n, c) in &now.inputs {
        match old.inputs.get(n) {
            None => out.push(format!("input {n} added")),
            Some(o) if o != c => out.push(format!(
                "input {n} changed: content {} → {}",
                short(o),
                short(c)
            )),
            _ => {}
        }
    }
    out
}

fn flatten(v: &Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    fn go(prefix: &str, v: &Value, out: &mut BTreeMap<String, String>) {
        match v {
            Value::Object(m) => {
                for (k, x) in m {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    go(&p, x, out);
                }
            }
            other => {
                out.insert(prefix.to_string(), other.to_string());
            }
        }
    }
    go("", v, &mut out);
    out
}

/// The chain of stages behind an object, as indented lines.
pub fn provenance(store: &Store, key: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    fn go(
        store: &Store,
        key: &str,
        depth: usize,
        via: &str,
        out: &mut Vec<String>,
    ) -> Result<(), String> {
        let m = store.manifest(key).map_err(|e| e.to_string())?;
        let pad = "  ".repeat(depth);
        out.push(format!(
            "{pad}{via}{} {} (code {}) params {}",
            m.kind,
            short(&m.key),
            short(&m.code_hash),
            serde_json::to_string(&m.params).unwrap_or_default()
        ));
        for f in &m.files {
            out.push(format!(
                "{pad}    file {} {} bytes blake3 {}",
                f.name,
                f.size,
                short(&f.blake3)
            ));
        }
        for (name, input) in &m.inputs {
            go(store, &input.key, depth + 1, &format!("{name} ← "), out)?;
        }
        Ok(())
    }
    go(store, key, 0, "", &mut out)?;
    Ok(out)
}

/// Re-hashes every object; moves the corrupt ones to quarantine. Returns (checked, bad).
pub fn verify(store: &Store) -> Result<(usize, Vec<(String, String)>), String> {
    // Everything in objects/, so that a folder whose manifest is gone is found too.
    let keys = store.entries().map_err(|e| e.to_string())?;
    let mut bad = Vec::new();
    for k in &keys {
        let problem = if !super::is_hash(k) {
            Some("not an object: its name is not a key".to_string())
        } else if !store.object_dir(k).join("manifest.json").is_file() {
            Some("no manifest.json: an incomplete object".to_string())
        } else {
            store.check(k)
        };
        if let Some(why) = problem {
            store.quarantine(k).map_err(|e| e.to_string())?;
            bad.push((k.clone(), why));
        }
    }
    Ok((keys.len(), bad))
}

/// Objects no plan reaches: its current keys, and everything upstream of them, are live.
///
/// A stage whose key cannot be computed yet (an input is missing: quarantined, deleted, or
/// failed) still reaches the objects it would be served once its inputs are recomputed: a
/// recomputed input has the same bytes (the stages are deterministic), so the stage's key
/// is that of a stored object of the same kind, code hash, parameters and input names.
/// Those objects stay live too, with everything upstream of them: `gc` after a quarantine
/// never deletes the study downstream of the missing object.
pub fn unreachable(
    plans: &[Plan],
    store: &Store,
    code_hash: &dyn Fn(&str) -> String,
) -> Result<Vec<String>, String> {
    let mut live = BTreeSet::new();
    let mut stack: Vec<String> = Vec::new();
    let all = store.keys().map_err(|e| e.to_string())?;
    let mut manifests: Option<Vec<Manifest>> = None;
    for p in plans {
        let (keys, stored) = current_keys(p, store, code_hash);
        stack.extend(stored.values().map(|m| m.key.clone()));
        let pending: Vec<&crate::pipeline::plan::Instance> = p
            .instances
            .iter()
            .filter(|i| !keys.contains_key(&i.name))
            .collect();
        if pending.is_empty() {
            continue;
        }
        let ms = manifests
            .get_or_insert_with(|| all.iter().filter_map(|k| store.manifest(k).ok()).collect());
        for inst in pending {
            let hash = code_hash(inst.kind.name);
            stack.extend(
                ms.iter()
                    .filter(|m| {
                        m.kind == inst.kind.name
                            && m.code_hash == hash
                            && m.params == inst.params
                            && m.inputs.keys().eq(inst.inputs.keys())
                    })
                    .map(|m| m.key.clone()),
            );
        }
    }
    while let Some(k) = stack.pop() {
        if live.insert(k.clone()) {
            if let Ok(m) = store.manifest(&k) {
                stack.extend(m.inputs.values().map(|i| i.key.clone()));
            }
        }
    }
    Ok(all.into_iter().filter(|k| !live.contains(k)).collect())
}

#[cfg(test)]
mod tests {
    use super::schedule;

    #[test]
    fn a_schedule_is_the_runners() {
        // Three independent stages of 1 on two workers: 2, not the work over the cores (1.5).
        assert_eq!(
            schedule(&[vec![], vec![], vec![]], &[1.0, 1.0, 1.0], 2),
            2.0
        );
        // A chain is serial however many workers there are.
        assert_eq!(
            schedule(&[vec![], vec![0], vec![1]], &[1.0, 2.0, 3.0], 4),
            6.0
        );
        // The first ready stage in order goes first: the long stage 0 holds one worker while
        // the other runs 1 then 2 (2 waits for 1).
        let inputs = [vec![], vec![], vec![1], vec![0, 2]];
        assert_eq!(schedule(&inputs, &[5.0, 1.0, 1.0, 1.0], 2), 6.0);
        // On one worker: the sum.
        assert_eq!(schedule(&inputs, &[5.0, 1.0, 1.0, 1.0], 1), 8.0);
        assert_eq!(schedule(&[], &[], 2), 0.0);
        // An input named twice (extract's `start` and `iso_fit` may be one stage) is one wait.
        assert_eq!(schedule(&[vec![], vec![0, 0]], &[1.0, 1.0], 2), 2.0);
        // The plan's largest size replays at once: 100 000 stages fanning out of one.
        let n = 100_000;
        let fan: Vec<Vec<usize>> = (0..n)
            .map(|k| if k == 0 { vec![] } else { vec![0] })
            .collect();
        // 99 999 stages of 1 on two workers after the first: 50 000 more.
        assert_eq!(schedule(&fan, &vec![1.0; n], 2), 50_001.0);
    }
}
