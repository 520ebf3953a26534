//! `memjam report`: the report stage's figures copied out of the store, with the page
//! around them (constants, protocol, run costs, keys).

use serde_json::Value;
use std::collections::HashMap;
use std::fs;
use std::path::Path;

use super::page::{html, markdown, CostRow, Page, RateLaw, NOT_CONVERGED};
use crate::dem::law::words;
use crate::pipeline::events::{Event, EventKind};
use crate::pipeline::plan::Plan;
use crate::pipeline::queries;
use crate::pipeline::run::{Outcome, RunSummary};
use crate::pipeline::store::Store;
use crate::pipeline::table::Table;

pub struct Written {
    pub index: std::path::PathBuf,
    pub figures: usize,
    pub constants: usize,
}

fn param(plan: &Plan, kind: &str, name: &str) -> Option<Value> {
    plan.instances
        .iter()
        .find(|i| i.kind.name == kind)
        .and_then(|i| i.params.get(name).cloned())
}

fn show(v: Option<Value>) -> String {
    match v {
        Some(Value::Number(n)) => n.to_string(),
        Some(Value::String(s)) => s,
        Some(v) => v.to_string(),
        None => "—".into(),
    }
}

/// A leg's rate profile in words (a state-controlled law with its parameters).
fn profile(v: Option<Value>) -> String {
    let law = v.clone().and_then(|v| serde_json::from_value(v).ok());
    law.as_ref()
        .and_then(words::describe)
        .unwrap_or_else(|| show(v))
}

/// The protocol's settings next to the paper's (§2 and constants.md).
fn settings(plan: &Plan) -> Vec<(String, String, String)> {
    let seeds = plan
        .instances
        .iter()
        .filter(|i| i.kind.name == "prepare")
        .count();
    let mut pm: Vec<f64> = plan
        .instances
        .iter()
        .filter(|i| i.kind.name == "overcompress")
        .filter_map(|i| i.params.get("phi_max")?.as_f64())
        .collect();
    pm.sort_by(f64::total_cmp);
    pm.dedup();
    let shears = plan
        .instances
        .iter()
        .filter(|i| i.kind.name == "shear")
        .count();
    vec![
        (
            "N (particles)".into(),
            show(param(plan, "prepare", "n")),
            "9261".into(),
        ),
        (
            "packings (seeds)".into(),
            seeds.to_string(),
            "1 (not stated)".into(),
        ),
        (
            "peak ε̇·t_c, isotropic".into(),
            show(param(plan, "overcompress", "rate_tc")),
            "< 3·10⁻⁶".into(),
        ),
        (
            "rate profile".into(),
            profile(param(plan, "overcompress", "profile")),
            "cosine (walls)".into(),
        ),
        (
            "cycles M".into(),
            show(param(plan, "overcompress", "cycles")),
            "up to 100".into(),
        ),
        (
            "φ_max".into(),
            pm.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            "0.66 … 0.90".into(),
        ),
        (
            "shear states".into(),
            shears.to_string(),
            "many, φ_t … φ_J".into(),
        ),
        (
            "peak ε̇·t_c, shear".into(),
            show(param(plan, "shear", "rate_tc")),
            "< 3·10⁻⁶".into(),
        ),
        (
            "shear amplitude ε_d".into(),
            show(param(plan, "shear", "amplitude")),
            "not stated".into(),
        ),
        (
            "shear cycles".into(),
            // A loading-only shear (`shear_loading_only`) stops before its first reversal.
            if param(plan, "shear", "loading_only") == Some(Value::Bool(true)) {
                "first loading only".into()
            } else {
                show(param(plan, "shear", "cycles"))
            },
            "4".into(),
        ),
    ]
}

/// What `memjam bench accuracy --out DIR` left in `dir` (accuracy.parquet, rate_law.parquet:
/// at least one), read, with their plots copied into `out`.
fn bench_outputs(dir: &Path, out: &Path) -> Result<(Option<Table>, Option<RateLaw>), String> {
    let read = |name: &str, plots: [&str; 2]| -> Result<Option<Table>, String> {
        let path = dir.join(name);
        if !path.exists() {
            return Ok(None);
        }
        let bytes = fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        for f in plots {
            fs::copy(dir.join(f), out.join(f))
                .map_err(|e| format!("{}: {e}", dir.join(f).display()))?;
        }
        Table::from_parquet(&bytes)
            .map(Some)
            .map_err(|e| format!("{}: {e}", path.display()))
    };
    let knobs = read("accuracy.parquet", ["accuracy.png", "accuracy.svg"])?;
    let laws = read(
        "rate_law.parquet",
        ["accuracy-rate-law.png", "accuracy-rate-law.svg"],
    )?;
    if knobs.is_none() && laws.is_none() {
        return Err(format!(
            "{}: neither accuracy.parquet nor rate_law.parquet (run memjam bench accuracy --out {0}, or with --knob rate-law)",
            dir.display()
        ));
    }
    let rate_law = match laws {
        Some(t) => {
            use super::rate_law as law;
            let summary = law::summarise(&law::runs_from_table(&t)?);
            let (head, rows) = law::summary_rows(&summary);
            Some(RateLaw {
                note: law::protocol(),
                head,
                rows,
            })
        }
        None => None,
    };
    Ok((knobs, rate_law))
}

#[allow(clippy::too_many_arguments)]
/// Writes `out/index.html`, `out/README.md` and the figures of report stage `stage`.
pub fn write(
    plan: &Plan,
    store: &Store,
    events: &[Event],
    code_hash: &dyn Fn(&str) -> String,
    summary: &RunSummary,
    stage: &str,
    out: &Path,
    accuracy: Option<&Path>,
) -> Result<Written, String> {
    let (keys, stored) = queries::current_keys(plan, store, code_hash);
    let manifest = stored
        .get(stage)
        .ok_or_else(|| format!("the report stage '{stage}' is not stored (did its run fail?)"))?;
    let io = |e: std::io::Error| format!("{}: {e}", out.display());
    fs::create_dir_all(out).map_err(io)?;
    let read = |key: &str, name: &str| store.read_file(key, name).map_err(|e| e.to_string());
    let figures: Value = serde_json::from_slice(&read(&manifest.key, "figures.json")?)
        .map_err(|e| format!("figures.json of {}: {e}", &manifest.key[..12]))?;
    let mut copied = 0;
    // Each figure's SVG, PNG and data (Parquet, for re-plotting).
    for f in manifest.files.iter().filter(|f| {
        f.name.ends_with(".svg") || f.name.ends_with(".png") || f.name.ends_with(".parquet")
    }) {
        fs::write(out.join(&f.name), read(&manifest.key, &f.name)?).map_err(io)?;
        copied += f.name.ends_with(".svg") as usize;
    }
    // The constants of the fit the report drew from.
    let inst = plan
        .get(stage)
        .ok_or_else(|| format!("no stage '{stage}'"))?;
    let fit = inst
        .inputs
        .values()
        .find(|u| plan.get(u).is_some_and(|i| i.kind.name == "fit"));
    let fit_key = fit.and_then(|f| keys.get(f).cloned());
    let constants: Option<Table> = match fit.and_then(|f| stored.get(f)) {
        Some(m) => Some(
            Table::from_parquet(&read(&m.key, "constants.parquet")?).map_err(|e| e.to_string())?,
        ),
        None => None,
    };
    // Cost of each stage: from the run that computed its object.
    let mut finished: HashMap<&str, &Event> = HashMap::new();
    for e in events.iter().filter(|e| e.event == EventKind::Finished) {
        finished.insert(&e.key, e);
    }
    // A relaxation that stopped at its step limit says so in its summary (`converged` of
    // relax, `relaxed` of prepare): the page says it next to the stage.
    let calm = |name: &str| -> Option<bool> {
        let m = stored.get(name)?;
        m.files.iter().find(|f| f.name == "summary.json")?;
        let v: Value = serde_json::from_slice(&read(&m.key, "summary.json").ok()?).ok()?;
        v.get("converged")
            .or_else(|| v.get("relaxed"))
            .and_then(Value::as_bool)
    };
    let costs = summary
        .results
        .iter()
        .map(|r| {
            let ev = r.key.as_deref().and_then(|k| finished.get(k));
            let outcome = match &r.outcome {
                Outcome::Ran { resumed: true, .. } => "ran (resumed)".into(),
                Outcome::Ran { .. } => "ran".into(),
                Outcome::Cached => "cache hit".into(),
                Outcome::Failed(e) => format!("failed: {e}"),
                Outcome::Skipped(e) => format!("skipped: {e}"),
            };
            CostRow {
                stage: r.name.clone(),
                kind: r.kind.clone(),
                key: r.key.clone(),
                code_hash: stored.get(&r.name).map(|m| m.code_hash.clone()),
                outcome: match calm(&r.name) {
                    Some(false) => format!("{outcome}{NOT_CONVERGED}"),
                    _ => outcome,
                },
                seconds: ev.and_then(|e| e.seconds),
                work: ev.and_then(|e| e.work),
            }
        })
        .collect();
    // The accuracy benches' tables and plots, when given: the one-knob sweep's, the rate
    // laws', or both (the two benches write to the same default directory).
    let (accuracy, rate_law) = match accuracy {
        Some(dir) => bench_outputs(dir, out)?,
        None => (None, None),
    };
    let scene = figures
        .get("scene")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_string();
    let page = Page {
        pipeline: plan.name.clone(),
        scene,
        figures: &figures,
        report_key: manifest.key.clone(),
        fit_key,
        constants: constants.as_ref(),
        costs,
        settings: settings(plan),
        accuracy: accuracy.as_ref(),
        rate_law,
    };
    let index = out.join("index.html");
    fs::write(&index, html(&page).map_err(|e| e.to_string())?).map_err(io)?;
    fs::write(
        out.join("README.md"),
        markdown(&page).map_err(|e| e.to_string())?,
    )
    .map_err(io)?;
    Ok(Written {
        index,
        figures: copied,
        constants: constants.map_or(0, |t| t.rows()),
    })
}
