//! `memjam compare`: scenes side by side, read from their stored analyses (the friction
//! scan's figures). The statistics, figure and page are report::compare's.

use clap::Args;
use serde_json::Value;
use std::collections::HashMap;
use std::path::PathBuf;

use memjam::pipeline::plan::Plan;
use memjam::pipeline::queries;
use memjam::pipeline::store::{Manifest, Store};
use memjam::pipeline::table::Table;
use memjam::report::compare::{self, Branch, Scene, Shear};
use memjam::stages::id::{StageId, Tag};

use super::common::{code_hash, load_plan, write_output, StoreArg};
use super::{failed, Failure};

#[derive(Args)]
pub struct CompareArgs {
    /// Two or more scene files run into the same store (`memjam run` each first), e.g.
    /// pipelines/friction/mu0.toml pipelines/friction/mu0.1.toml pipelines/friction/mu0.5.toml.
    #[arg(value_hint = clap::ValueHint::FilePath, num_args = 2.., required = true)]
    pipelines: Vec<PathBuf>,
    /// Where index.html, compare.svg/.png and compare.parquet/.csv go.
    #[arg(short, long, default_value = "compare", value_name = "DIR")]
    out: PathBuf,
    #[command(flatten)]
    store: StoreArg,
}

fn material(plan: &Plan) -> Value {
    plan.instances
        .iter()
        .find_map(|i| i.params.get("material").cloned())
        .unwrap_or(Value::Null)
}

/// What tells a scene apart: its friction (and its normal law when not Hooke).
fn label(plan: &Plan) -> String {
    let material = material(plan);
    let mu = material
        .pointer("/friction/mu")
        .and_then(Value::as_f64)
        .unwrap_or(0.0);
    let mut l = format!("μ = {mu}");
    if material.pointer("/normal/hertz").is_some() {
        l += ", Hertz";
    }
    l
}

struct Stored<'a> {
    plan: &'a Plan,
    store: &'a Store,
    manifests: HashMap<String, Manifest>,
}

impl Stored<'_> {
    fn table(&self, stage: &str, table: &str) -> Result<Table, Failure> {
        let m = self.manifests.get(stage).ok_or_else(|| {
            Failure::Run(format!(
                "{}: stage '{stage}' is not in the store with its current key: run the scene \
                 first (memjam run {} --store …)",
                self.plan.file.display(),
                self.plan.file.display()
            ))
        })?;
        let bytes = self
            .store
            .read_verified(m, &format!("{table}.parquet"))
            .map_err(failed)?;
        Table::from_parquet(&bytes).map_err(failed)
    }
}

fn scene(plan: &Plan, store: &Store) -> Result<Scene, Failure> {
    let (_, manifests) = queries::current_keys(plan, store, &code_hash);
    let st = Stored {
        plan,
        store,
        manifests,
    };
    let of = |kind: &'static str| plan.instances.iter().filter(move |i| i.kind.name == kind);
    let mut phi_maxes: Vec<f64> = of("analyse.iso")
        .filter_map(|i| i.params.get("phi_max").and_then(Value::as_f64))
        .collect();
    phi_maxes.sort_by(f64::total_cmp);
    phi_maxes.dedup();
    if phi_maxes.len() > 1 {
        return Err(Failure::Input(format!(
            "{}: compare takes scenes with one φ_max; this one has {phi_maxes:?}",
            plan.file.display()
        )));
    }
    let mut branches = Vec::new();
    for i in of("analyse.iso") {
        let t = st.table(&i.name, "phi_j")?;
        let (seed, cycle, phi_j) = (
            t.get_u64("seed").map_err(failed)?,
            t.get_u64("cycle").map_err(failed)?,
            t.get_f64("phi_j").map_err(failed)?,
        );
        for r in 0..t.rows() {
            branches.push(Branch {
                seed: seed[r],
                cycle: cycle[r],
                phi_j: phi_j[r],
            });
        }
    }
    let mut shears = Vec::new();
    let mut c0 = f64::NAN;
    for i in of("analyse.shear") {
        c0 = i
            .params
            .get("c0")
            .and_then(Value::as_f64)
            .unwrap_or(f64::NAN);
        let t = st.table(&i.name, "summary")?;
        // The state's nominal φ and seed, from its name (the summary's φ is the state's own,
        // a hair off the nominal one).
        let Ok(StageId::AnalyseShear(Tag {
            seed,
            phi_max,
            phi: Some(phi),
        })) = i.name.parse::<StageId>()
        else {
            return Err(Failure::Run(format!(
                "{}: '{}' is not a scene's shear analysis",
                plan.file.display(),
                i.name
            )));
        };
        if phi_maxes.first().is_some_and(|&m| m != phi_max) {
            return Err(Failure::Input(format!(
                "{}: compare takes scenes with one φ_max; its shears come from {phi_max}, its \
                 cycles go to {}",
                plan.file.display(),
                phi_maxes[0]
            )));
        }
        let series = st.table(&StageId::shear(seed, phi_max, phi).to_string(), "series")?;
        let first = |c: &str| -> Result<f64, Failure> {
            Ok(series
                .get_f64(c)
                .map_err(failed)?
                .first()
                .copied()
                .unwrap_or(f64::NAN))
        };
        shears.push(Shear {
            seed,
            phi,
            jammed_initially: t.get_bool("jammed_initially").map_err(failed)?[0],
            eps_sj: t.get_f64("eps_sj_cstar").map_err(failed)?[0],
            c_star_0: first("c_star")?,
            p_0: first("p")?,
        });
    }
    if branches.is_empty() && shears.is_empty() {
        return Err(Failure::Input(format!(
            "{}: no analyse.iso or analyse.shear stage to compare",
            plan.file.display()
        )));
    }
    let m: memjam::material::Material = serde_json::from_value(material(plan)).unwrap_or_default();
    Ok(Scene {
        label: label(plan),
        pipeline: plan.file.display().to_string(),
        c0,
        exponent: m.normal.force_exponent(),
        branches,
        shears,
    })
}

pub fn compare(a: CompareArgs) -> Result<(), Failure> {
    let store = a.store.open_existing()?;
    let mut scenes = Vec::new();
    for p in &a.pipelines {
        scenes.push(scene(&load_plan(p)?, &store)?);
    }
    // Two scenes of the same material would share a legend entry: name them by file.
    let labels: Vec<String> = scenes.iter().map(|s| s.label.clone()).collect();
    for s in &mut scenes {
        if labels.iter().filter(|l| **l == s.label).count() > 1 {
            s.label = format!("{} ({})", s.label, s.pipeline);
        }
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Failure::Run(format!("{}: {e}", a.out.display())))?;
    let fig = compare::figure(&scenes);
    let t = compare::table(&scenes);
    let w = |name: &str, bytes: &[u8]| write_output(&a.out.join(name), bytes);
    w("compare.parquet", &t.to_parquet().map_err(failed)?)?;
    w("compare.csv", super::tables::to_csv(&t).as_bytes())?;
    w("compare.svg", fig.svg().map_err(failed)?.as_bytes())?;
    w("compare.png", &fig.png().map_err(failed)?)?;
    w("index.html", compare::page(&scenes, &fig).as_bytes())?;
    let (iso, sh) = compare::rows(&scenes);
    println!("{}", compare::ISO_HEAD.join("\t"));
    for r in iso {
        println!("{}", r.join("\t"));
    }
    println!("{}", compare::SHEAR_HEAD.join("\t"));
    for r in sh {
        println!("{}", r.join("\t"));
    }
    println!("{}", compare::C0_HEAD.join("\t"));
    for r in compare::c0_rows(&scenes) {
        println!("{}", r.join("\t"));
    }
    println!("wrote {}", a.out.join("index.html").display());
    Ok(())
}
