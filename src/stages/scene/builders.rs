//! One builder per stage kind: each fills that kind's own `Params` struct from the scene
//! (the kind's defaults where the scene says nothing) and names the stage by its
//! [`StageId`].

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};
use std::collections::BTreeMap;

use super::check::Refusal;
use super::{Focus, Scene, ShearSet};
use crate::material::Material;
use crate::model::constants::Source;
use crate::pipeline::plan::GenStage;
use crate::pipeline::stage::Params;
use crate::stages::analyse::iso::AnalyseIso;
use crate::stages::analyse::shear::AnalyseShear;
use crate::stages::analyse::Labels;
use crate::stages::extract::Extract;
use crate::stages::fit::FitParams;
use crate::stages::id::StageId;
use crate::stages::meso::Meso;
use crate::stages::predict::Predict;
use crate::stages::report::Report;
use crate::stages::study::overcompress::Overcompress;
use crate::stages::study::prepare::Prepare;
use crate::stages::study::relax::Relax;
use crate::stages::study::shear::Shear;

/// What the builders have made so far: the stages in dependency order, the target groups,
/// and the fit's inputs.
#[derive(Default)]
pub struct Stages {
    pub stages: Vec<GenStage>,
    pub groups: BTreeMap<String, Vec<String>>,
    fit_inputs: BTreeMap<String, String>,
}

impl Stages {
    /// `P: Params`: only a kind's own parameter type goes in (a `Result` would serialise).
    fn push<P: Params>(&mut self, id: StageId, kind: &str, params: &P, inputs: &[(&str, StageId)]) {
        let inputs = inputs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        self.push_with(id, kind, params, inputs);
    }

    /// A stage whose inputs are named by the caller (the fit's and the report's families).
    fn push_with<P: Params>(
        &mut self,
        id: StageId,
        kind: &str,
        params: &P,
        inputs: BTreeMap<String, String>,
    ) {
        self.stages.push(GenStage {
            name: id.to_string(),
            kind: kind.into(),
            params: serde_json::to_value(params).expect("parameters serialise"),
            inputs,
        });
    }

    fn group(&mut self, group: &str, id: StageId) {
        self.groups
            .entry(group.into())
            .or_default()
            .push(id.to_string());
    }
}

/// A kind's parameters with its own defaults: the fields the scene must give (`required`),
/// and every other field at the kind's default. `kind` names it in a refusal (the scene's
/// numbers are checked finite first, so none is expected).
fn with_defaults<P: DeserializeOwned>(kind: &str, required: impl Serialize) -> Result<P, Refusal> {
    serde_json::to_value(required)
        .and_then(serde_json::from_value)
        .map_err(|e| (String::new(), format!("the {kind} stages' parameters: {e}")))
}

/// A user's table of a kind's parameters (`[scene.fit]`, `material`, …) as that kind's type;
/// a wrong field is refused with the table's key.
fn from_table<P: DeserializeOwned>(key: &str, t: Option<&toml::Table>) -> Result<P, Refusal> {
    let v = match t {
        Some(t) => serde_json::to_value(t).map_err(|e| (key.to_string(), e.to_string()))?,
        None => Value::Object(Map::new()),
    };
    serde_json::from_value(v).map_err(|e| (key.to_string(), e.to_string()))
}

/// The scene's material (`material = { … }`, the paper's where not given).
pub fn material(sc: &Scene) -> Result<Material, Refusal> {
    from_table("material", sc.material.as_ref())
}

/// One seed's stages: its preparation, then per φ_max the cycles, their analysis and the
/// shears of the states saved on the way.
pub fn seed(sc: &Scene, seed: u64, out: &mut Stages) -> Result<(), Refusal> {
    let material = material(sc)?;
    let prep = StageId::Prepare { seed };
    out.push(prep, "prepare", &prepare(sc, seed)?, &[]);
    for &pm in &sc.phi_max {
        let states: Vec<(f64, &ShearSet)> = sc
            .shear
            .iter()
            .filter(|s| s.phi_max == pm && s.applies_to(seed, sc.shears_seed(seed)))
            .flat_map(|s| s.phi.iter().map(move |&phi| (phi, s)))
            .collect();
        let comp = StageId::overcompress(seed, pm);
        let save: Vec<f64> = states.iter().map(|s| s.0).collect();
        out.push(
            comp,
            "overcompress",
            &overcompress(sc, pm, save)?,
            &[("prepared", prep)],
        );
        out.group("isotropic", comp);
        let ana = StageId::analyse_iso(seed, pm);
        let mut params: AnalyseIso = with_defaults("analyse.iso", LabelsOnly::of(seed, pm))?;
        params.exponent = material.normal.force_exponent();
        out.push(ana, "analyse.iso", &params, &[("series", comp)]);
        out.fit_inputs.insert(format!("iso/{ana}"), ana.to_string());
        out.group("analysis", ana);
        for (phi, set) in states {
            shear_state(sc, seed, pm, phi, set, out)?;
        }
    }
    Ok(())
}

#[derive(Serialize)]
struct LabelsOnly {
    labels: Labels,
}

impl LabelsOnly {
    fn of(seed: u64, phi_max: f64) -> LabelsOnly {
        LabelsOnly {
            labels: Labels {
                seed: Some(seed),
                phi_max: Some(phi_max),
            },
        }
    }
}

fn prepare(sc: &Scene, seed: u64) -> Result<Prepare, Refusal> {
    #[derive(Serialize)]
    struct Required {
        n: usize,
        seed: u64,
        rate_tc: f64,
    }
    let mut p: Prepare = with_defaults(
        "prepare",
        Required {
            n: sc.n,
            seed,
            rate_tc: sc.prepare_rate_tc.unwrap_or(sc.rate_tc),
        },
    )?;
    p.material = material(sc)?;
    p.engine = sc.engine.clone();
    p.phi0 = sc.phi0;
    p.phi_t = sc.phi_t;
    p.profile = sc.prepare_profile.unwrap_or(sc.profile);
    p.relax = sc.relax.clone();
    p.start = sc.start.as_ref().map(|st| crate::formats::import::Start {
        file: st.file.replace("{seed}", &seed.to_string()),
        format: st.format.clone(),
        blake3: st.blake3.clone(),
        // Measured when the plan resolves the file.
        phi: None,
    });
    Ok(p)
}

fn overcompress(sc: &Scene, phi_max: f64, save_phi: Vec<f64>) -> Result<Overcompress, Refusal> {
    #[derive(Serialize)]
    struct Required {
        phi_max: f64,
        cycles: u64,
        rate_tc: f64,
    }
    let mut o: Overcompress = with_defaults(
        "overcompress",
        Required {
            phi_max,
            cycles: sc.cycles,
            rate_tc: sc.rate_tc,
        },
    )?;
    o.profile = sc.profile;
    o.engine = sc.engine.clone();
    o.save_phi = save_phi;
    if let Some(d) = sc.dphi {
        o.dphi = d;
    }
    if let Some(d) = sc.dphi_fine {
        o.dphi_fine = d;
    }
    Ok(o)
}

/// One saved state: relaxed, sheared, its shear jamming analysed.
fn shear_state(
    sc: &Scene,
    seed: u64,
    pm: f64,
    phi: f64,
    set: &ShearSet,
    out: &mut Stages,
) -> Result<(), Refusal> {
    let comp = StageId::overcompress(seed, pm);
    let rel = StageId::relax(seed, pm, phi);
    let relax = Relax {
        phi: Some(phi),
        relax: sc.relax.clone(),
        engine: sc.engine.clone(),
    };
    out.push(rel, "relax", &relax, &[("source", comp)]);
    let sh = StageId::shear(seed, pm, phi);
    out.push(sh, "shear", &shear(sc, set)?, &[("relaxed", rel)]);
    let ana = StageId::analyse_shear(seed, pm, phi);
    let mut a: AnalyseShear = with_defaults("analyse.shear", LabelsOnly::of(seed, pm))?;
    a.c0 = sc.c0();
    a.fnr_threshold = sc.fnr_threshold;
    out.push(ana, "analyse.shear", &a, &[("series", sh)]);
    out.fit_inputs
        .insert(format!("shear/{ana}"), ana.to_string());
    out.group("analysis", ana);
    out.group("shear", sh);
    Ok(())
}

fn shear(sc: &Scene, set: &ShearSet) -> Result<Shear, Refusal> {
    #[derive(Serialize)]
    struct Required {
        rate_tc: f64,
        amplitude: f64,
    }
    let mut s: Shear = with_defaults(
        "shear",
        Required {
            rate_tc: sc.shear_rate_tc.unwrap_or(sc.rate_tc),
            amplitude: set.amplitude.unwrap_or(sc.shear_amplitude),
        },
    )?;
    s.cycles = set.cycles.unwrap_or(sc.shear_cycles);
    s.profile = sc.shear_profile.unwrap_or(sc.profile);
    s.engine = sc.engine.clone();
    s.percolation = sc.percolation;
    s.saturation = sc.shear_relax.clone().unwrap_or_else(|| sc.relax.clone());
    if let Some(d) = sc.shear_deps {
        s.deps = d;
    }
    s.loading_only = set.loading_only.unwrap_or(sc.shear_loading_only);
    Ok(s)
}

/// The global fit of every analysis; C₀ and the f_NR threshold are the scene's (one value
/// for analyse.shear and the fit).
pub fn fit(sc: &Scene, out: &mut Stages) -> Result<(), Refusal> {
    for key in ["c0", "fnr_threshold"] {
        if sc.fit.as_ref().is_some_and(|t| t.contains_key(key)) {
            return Err((
                format!("fit.{key}"),
                format!("set {key} once, in [scene] (analyse.shear and the fit both use it)"),
            ));
        }
    }
    for key in ["exponent", "paper_contacts"] {
        if sc.fit.as_ref().is_some_and(|t| t.contains_key(key)) {
            return Err((
                format!("fit.{key}"),
                format!("{key} is the scene's material's (its contact law), not the fit's to set"),
            ));
        }
    }
    let mut f: FitParams = from_table("fit", sc.fit.as_ref())?;
    f.scene = super::describe(sc);
    f.c0 = sc.c0();
    let m = material(sc)?;
    f.exponent = m.normal.force_exponent();
    f.paper_contacts = m.friction.is_none() && m.normal.is_hooke();
    f.fnr_threshold = sc.fnr_threshold;
    let inputs = std::mem::take(&mut out.fit_inputs);
    out.push_with(StageId::Fit, "fit", &f, inputs);
    out.groups
        .insert("constants".into(), vec![StageId::Fit.to_string()]);
    Ok(())
}

/// The landscape model (no DEM input).
pub fn meso(sc: &Scene, out: &mut Stages) -> Result<(), Refusal> {
    let m: Meso = from_table("meso", sc.meso.as_ref())?;
    out.push(StageId::Meso, "meso", &m, &[]);
    out.groups
        .insert("models".into(), vec![StageId::Meso.to_string()]);
    Ok(())
}

/// The models against the DEM (Fig. 11): ours and the paper's constants on the focus state
/// and on its seed's isotropic cycles, and φ_J(H) extracted from the same.
pub fn models(sc: &Scene, f: &Focus, out: &mut Stages) -> Result<(), Refusal> {
    let mut p: Predict = from_table("predict", sc.predict.as_ref())?;
    let iso = StageId::overcompress(f.seed, f.iso_phi_max);
    let iso_fit = StageId::analyse_iso(f.seed, f.iso_phi_max);
    let shear = StageId::shear(f.seed, f.phi_max, f.phi);
    let start = StageId::analyse_iso(f.seed, f.phi_max);
    let inputs = [
        ("constants", StageId::Fit),
        ("iso", iso),
        ("shear", shear),
        ("start", start),
    ];
    out.push(StageId::Predict, "predict", &p, &inputs);
    p.source = Source::Paper;
    out.push(StageId::PredictPaper, "predict", &p, &inputs);
    let e: Extract = with_defaults("extract", Map::new())?;
    let mut ex_inputs = inputs.to_vec();
    ex_inputs.push(("iso_fit", iso_fit));
    out.push(StageId::Extract, "extract", &e, &ex_inputs);
    for id in [StageId::Predict, StageId::PredictPaper, StageId::Extract] {
        out.group("models", id);
    }
    Ok(())
}

/// The figures: every experiment and model above, by family.
pub fn report(sc: &Scene, f: Option<&Focus>, out: &mut Stages) {
    let inputs: BTreeMap<String, String> = out
        .stages
        .iter()
        .filter_map(|st| {
            let id: StageId = st.name.parse().ok()?;
            Some((id.report_input()?, st.name.clone()))
        })
        .collect();
    let r = Report {
        scene: super::describe(sc),
        focus: f.map(|f| crate::report::figures::Focus {
            seed: f.seed,
            phi_max: f.phi_max,
            phi: f.phi,
        }),
    };
    out.push_with(StageId::Report, "report", &r, inputs);
    out.groups
        .insert("report".into(), vec![StageId::Report.to_string()]);
}
