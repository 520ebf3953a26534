//! Scenes: a pipeline file's `[scene]` table, expanded into the study's stage instances.
//!
//! ```toml
//! [scene]
//! n = 500                      # particles
//! seeds = [1, 2]
//! material = { w = 3.0 }       # overrides of the paper's material
//! rate_tc = 1e-4               # peak ε̇·t_c of the isotropic legs
//! phi_max = [0.68, 0.82]
//! cycles = 10                  # M
//! shear = [{ phi_max = 0.82, phi = [0.6584, 0.66] }]
//! shear_rate_tc = 1e-4
//! shear_amplitude = 0.3
//! ```
//! Stages: `prepare@s{seed}`, `comp@s{seed}@{φmax}`, `relax@s{seed}@{φmax}@{φ}`,
//! `shear@s{seed}@{φmax}@{φ}`, `analyse@s{seed}@{φmax}` (φ_J per unloading branch),
//! `analyse@s{seed}@{φmax}@{φ}` (shear jamming of one shear experiment) and `fit` (every
//! constant, from all of them), `predict` (the model against one isotropic and one shear
//! experiment; `predict@paper` the same with the paper's constants), `extract` (φ_J(H) from C*, f_NR and p of the same two) and `meso` (the
//! landscape model), `report` (the figures of all of them); target groups `isotropic` (every
//! overcompress), `shear` (every shear), `analysis`, `constants` (the fit), `models` (meso,
//! predict, extract), `report` and `all`. Optional tables:
//! `shear_relax` (the saturation states' relaxation, default `relax`) and `fit` (parameters
//! of the fit stage). `shear_loading_only = true` stops each shear after its first loading
//! (ε_SJ without reversals). A `shear` set may name its own `seeds`, `cycles`, `amplitude`
//! and `loading_only` (many states sheared once for the master curve, a few through the
//! cycles for the reversal law); a state listed twice for one seed is refused.
//! `start = { file = "s{seed}.data", format = "lammps-data" }` (or `"xyz"`) prepares each
//! seed from a packing of another tool's (`{seed}` stands for the seed; the file is relative
//! to the pipeline's folder) instead of a random gas.

mod builders;
mod check;

use serde::{Deserialize, Serialize};

use crate::dem::law::Profile;
use crate::dem::EngineConfig;
use crate::fit::label;
use crate::pipeline::plan::Expanded;

use super::study::RelaxSpec;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Scene {
    n: usize,
    seeds: Vec<u64>,
    #[serde(default)]
    material: Option<toml::Table>,
    #[serde(default)]
    engine: EngineConfig,
    #[serde(default = "phi0")]
    phi0: f64,
    #[serde(default = "phi_t")]
    phi_t: f64,
    /// Start every seed's preparation from a file instead of a random gas.
    #[serde(default)]
    start: Option<SceneStart>,
    rate_tc: f64,
    /// Peak ε̇·t_c of the preparation (default: rate_tc).
    #[serde(default)]
    prepare_rate_tc: Option<f64>,
    #[serde(default = "cosine")]
    profile: Profile,
    /// The preparation's rate profile (default: `profile`): a rate-law sweep keeps one
    /// prepared packing per seed by preparing every setting the same way.
    #[serde(default)]
    prepare_profile: Option<Profile>,
    /// The shear legs' profile (default: `profile`).
    #[serde(default)]
    shear_profile: Option<Profile>,
    #[serde(default)]
    relax: RelaxSpec,
    phi_max: Vec<f64>,
    cycles: u64,
    #[serde(default)]
    dphi: Option<f64>,
    #[serde(default)]
    dphi_fine: Option<f64>,
    #[serde(default)]
    shear: Vec<ShearSet>,
    /// Seeds whose packings are sheared (default: all).
    #[serde(default)]
    shear_seeds: Option<Vec<u64>>,
    #[serde(default)]
    shear_rate_tc: Option<f64>,
    #[serde(default = "amplitude")]
    shear_amplitude: f64,
    #[serde(default = "four")]
    shear_cycles: u64,
    #[serde(default)]
    shear_deps: Option<f64>,
    /// Shear only the first loading (enough for ε_SJ; no reversals).
    #[serde(default)]
    shear_loading_only: bool,
    /// Record percolation in the shear series.
    #[serde(default)]
    percolation: bool,
    /// C₀ of the C* jamming criterion and of eq:cstareqn (analyse.shear and the fit): the
    /// frictionless isostatic 6 unless given; a frictional scene must give it.
    #[serde(default)]
    c0: Option<f64>,
    /// f_NR threshold of the f_NR jamming criterion (analyse.shear; the report draws it).
    #[serde(default = "crate::fit::names::fnr_threshold")]
    fnr_threshold: f64,
    /// Relaxation of the shear saturation states (default: `relax`).
    #[serde(default)]
    shear_relax: Option<RelaxSpec>,
    /// Parameters of the global fit stage (see `stages::fit::FitParams`).
    #[serde(default)]
    fit: Option<toml::Table>,
    /// Parameters of the predict stage (see `stages::predict::Predict`).
    #[serde(default)]
    predict: Option<toml::Table>,
    /// Parameters of the meso-scale landscape model (see `stages::meso::Meso`).
    #[serde(default)]
    meso: Option<toml::Table>,
}

/// `start = { file = "packings/s{seed}.data", format = "lammps-data" }`: `{seed}` in the
/// name stands for the seed, so each seed starts from its own packing.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneStart {
    file: String,
    format: String,
    /// Pins the file's content (one seed, or the same file for all: `{seed}` files differ).
    #[serde(default)]
    blake3: Option<String>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShearSet {
    phi_max: f64,
    phi: Vec<f64>,
    /// This set's seeds (default: `shear_seeds`, or all): a scene can shear many states once
    /// and a few of them through the full cycles.
    #[serde(default)]
    seeds: Option<Vec<u64>>,
    /// This set's cycles, amplitude and loading-only (default: the scene's `shear_…`).
    #[serde(default)]
    cycles: Option<u64>,
    #[serde(default)]
    amplitude: Option<f64>,
    #[serde(default)]
    loading_only: Option<bool>,
}

impl ShearSet {
    fn applies_to(&self, seed: u64, scene_shears_it: bool) -> bool {
        match &self.seeds {
            Some(v) => v.contains(&seed),
            None => scene_shears_it,
        }
    }
}

fn phi0() -> f64 {
    0.3
}
fn phi_t() -> f64 {
    super::study::prepare::PHI_T
}
fn cosine() -> Profile {
    Profile::Cosine
}
fn amplitude() -> f64 {
    0.3
}
fn four() -> u64 {
    4
}

/// The scene in one line, for the constants table.
fn describe(sc: &Scene) -> String {
    let list = |v: &[f64]| v.iter().map(|x| label(*x)).collect::<Vec<_>>().join(", ");
    let seeds: Vec<String> = sc.seeds.iter().map(|s| s.to_string()).collect();
    // A rate law's rate_tc is its ceiling; the time step matters to every figure.
    let law = |p: &Profile| match p {
        Profile::Constant | Profile::Cosine => String::new(),
        Profile::Inertial { .. } => " (ceiling of the inertial law)".into(),
        Profile::Agitation { .. } => " (ceiling of the agitation law)".into(),
        Profile::Quasistatic { step, ftol, .. } => format!(
            " (not used: quasi-static, strain steps of {step:e} relaxed by FIRE to \
             |F| ≤ {ftol:e}·⟨f_n⟩)"
        ),
    };
    let dt = sc
        .material
        .as_ref()
        .and_then(|m| m.get("dt_over_tc"))
        .and_then(toml::Value::as_float)
        .unwrap_or(crate::material::Material::default().dt_over_tc);
    let dt = match 1.0 / dt {
        div if (div - div.round()).abs() < 1e-9 => format!("t_c/{}", div.round()),
        _ => format!("{dt}·t_c"),
    };
    let mut d = format!(
        "N = {}, seeds {}, φ_max {}, M = {}, ε̇·t_c = {:e}{}, dt = {dt}",
        sc.n,
        seeds.join(", "),
        list(&sc.phi_max),
        sc.cycles,
        sc.rate_tc,
        law(&sc.profile),
    );
    if !sc.shear.is_empty() {
        let extent = if sc.shear_loading_only {
            ", first loading only".to_string()
        } else {
            format!(" × {} cycles", sc.shear_cycles)
        };
        d.push_str(&format!(
            "; shear ε̇·t_c = {:e}{}, ±{}{extent}",
            sc.shear_rate_tc.unwrap_or(sc.rate_tc),
            law(&sc.shear_profile.unwrap_or(sc.profile)),
            sc.shear_amplitude,
        ));
    }
    // Contacts other than the paper's frictionless linear ones are said (the paper's
    // relations, which the fit takes, are those of linear contacts).
    if let Ok(m) = builders::material(sc) {
        if let Some(h) = m.normal.hertz() {
            d.push_str(&format!(
                "; Hertz contacts (E = {:e} Pa, ν = {}, η = {:e})",
                h.youngs, h.poisson, h.damping
            ));
        }
        if let Some(f) = m.friction {
            d.push_str(&format!("; friction μ = {}, C₀ = {}", f.mu, sc.c0()));
        }
    }
    d
}

/// The shear state the models and the focus figures follow (Figs. 3b, 4, 11c, 13): the
/// scene's state nearest the paper's φ = 0.6584 (Fig. 11's), of the first sheared seed.
pub const FOCUS_PHI: f64 = 0.6584;
/// … and the isotropic cycles the models run against: to φ_max = 0.73 (Fig. 11a's) where the
/// scene has them, else the focus state's own φ_max.
pub const FOCUS_ISO_PHI_MAX: f64 = 0.73;

/// The state the models and the focus figures follow.
pub struct Focus {
    pub seed: u64,
    pub phi_max: f64,
    pub phi: f64,
    pub iso_phi_max: f64,
}

impl Scene {
    /// C₀ (the frictionless isostatic 6 unless the scene gives one).
    fn c0(&self) -> f64 {
        self.c0.unwrap_or_else(crate::fit::names::c0)
    }

    /// Whether the scene-wide shear seeds include `seed` (a set may name its own).
    fn shears_seed(&self, seed: u64) -> bool {
        self.shear_seeds.as_ref().is_none_or(|v| v.contains(&seed))
    }

    fn focus(&self) -> Option<Focus> {
        let seed = *self
            .shear_seeds
            .as_ref()
            .and_then(|v| v.first())
            .or(self.seeds.first())?;
        let (phi_max, phi) = self
            .shear
            .iter()
            .flat_map(|set| set.phi.iter().map(move |&p| (set.phi_max, p)))
            .min_by(|a, b| (a.1 - FOCUS_PHI).abs().total_cmp(&(b.1 - FOCUS_PHI).abs()))?;
        let iso_phi_max = if self.phi_max.contains(&FOCUS_ISO_PHI_MAX) {
            FOCUS_ISO_PHI_MAX
        } else {
            phi_max
        };
        Some(Focus {
            seed,
            phi_max,
            phi,
            iso_phi_max,
        })
    }
}

/// The scene compiled: checked, then each stage built by its kind's builder.
pub fn expand(table: &toml::Table) -> Result<Expanded, (String, String)> {
    let sc: Scene = toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| (String::new(), e.message().to_string()))?;
    check::scene(&sc)?;
    let mut out = builders::Stages::default();
    for &seed in &sc.seeds {
        builders::seed(&sc, seed, &mut out)?;
    }
    builders::fit(&sc, &mut out)?;
    builders::meso(&sc, &mut out)?;
    let focus = sc.focus();
    if let Some(f) = &focus {
        builders::models(&sc, f, &mut out)?;
    }
    builders::report(&sc, focus.as_ref(), &mut out);
    let mut groups = out.groups;
    let all: Vec<String> = groups.values().flatten().cloned().collect();
    groups.insert("all".into(), all);
    Ok(Expanded {
        stages: out.stages,
        groups,
    })
}

#[cfg(test)]
mod tests {
    use crate::pipeline::plan::Plan;
    use std::path::Path;

    fn shear_cost(extra: &str) -> (f64, serde_json::Value) {
        let text = format!(
            "[pipeline]\nname = \"t\"\ntargets = [\"shear\"]\n[scene]\nn = 300\nseeds = [1]\n\
             rate_tc = 1e-3\nphi_max = [0.8]\ncycles = 1\nshear = [{{ phi_max = 0.8, phi = [0.66] }}]\n\
             shear_amplitude = 0.4\nshear_cycles = 1\n{extra}"
        );
        let p = Plan::parse(Path::new("t.toml"), &text, &crate::stages::Stages).unwrap();
        let sh = p.instances.iter().find(|i| i.kind.name == "shear").unwrap();
        let input = crate::pipeline::plan::CostInput {
            params: &sh.params,
            upstream: vec![&p.get("prepare@s1").unwrap().params],
        };
        ((sh.cost.unwrap())(&input).unwrap(), sh.params.clone())
    }

    #[test]
    fn cycles_are_priced_from_the_scenes_own_phi_t() {
        // The overcompress stage writes phi_t = null (back to the prepared φ): its price
        // reads the scene's φ_t from the prepare stage, not the default 0.64.
        let text = "[pipeline]\nname = \"t\"\ntargets = [\"all\"]\n[scene]\nn = 300\n\
                    seeds = [1]\nrate_tc = 1e-3\nprofile = \"constant\"\nphi_t = 0.55\n\
                    phi_max = [0.8]\ncycles = 2\n";
        let p = Plan::parse(Path::new("t.toml"), text, &crate::stages::Stages).unwrap();
        let oc = p
            .instances
            .iter()
            .find(|i| i.kind.name == "overcompress")
            .unwrap();
        assert!(oc.params["phi_t"].is_null());
        let input = crate::pipeline::plan::CostInput {
            params: &oc.params,
            upstream: vec![&p.get("prepare@s1").unwrap().params],
        };
        let got = (oc.cost.unwrap())(&input).unwrap();
        let dt = crate::material::Material::default().dt_over_tc;
        // Two legs a cycle, each ln(φ_max/φ_t)/3 per axis at ε̇·t_c = 10⁻³.
        let want = 300.0 * 2.0 * 2.0 * ((0.8f64 / 0.55).ln() / 3.0) / 1e-3 / dt;
        assert!((got / want - 1.0).abs() < 1e-9, "{got} against {want}");
    }

    #[test]
    fn a_loading_only_shear_costs_a_third_of_one_cycle() {
        // The saturation relaxation of each half held to one step: what is left is the drive.
        let one = "shear_relax = { ke_tol = 1e-9, max_steps = 1, check_every = 1 }\n";
        let (full, pf) = shear_cost(one);
        let (first, p1) = shear_cost(&format!("{one}shear_loading_only = true\n"));
        assert_eq!(pf["loading_only"], false);
        assert_eq!(p1["loading_only"], true);
        // One cycle is two half cycles, 0 → +a and +a → −a: 1 + 2 leg lengths.
        assert!((full / first - 3.0).abs() < 1e-4, "{full} / {first}");
    }

    fn plan(scene: &str) -> Result<Plan, String> {
        let text = format!(
            "[pipeline]\nname = \"t\"\ntargets = [\"shear\"]\n[scene]\nn = 300\nseeds = [1, 2]\n\
             rate_tc = 1e-3\nphi_max = [0.8]\ncycles = 1\nshear_amplitude = 0.4\n\
             shear_loading_only = true\n{scene}"
        );
        Plan::parse(Path::new("t.toml"), &text, &crate::stages::Stages).map_err(|e| e.to_string())
    }

    #[test]
    fn a_shear_set_may_name_its_own_seeds_and_cycles() {
        let p = plan(
            "shear = [{ phi_max = 0.8, phi = [0.66, 0.661] },\n\
             { phi_max = 0.8, phi = [0.662], seeds = [2], cycles = 4, amplitude = 0.3, \
             loading_only = false }]\n",
        )
        .unwrap();
        let shear = |name: &str| p.get(name).map(|i| i.params.clone());
        let a = shear("shear@s1@0.8@0.66").unwrap();
        assert_eq!(
            (a["loading_only"].clone(), a["amplitude"].clone()),
            (true.into(), 0.4.into())
        );
        let b = shear("shear@s2@0.8@0.662").unwrap();
        assert_eq!(b["loading_only"], false);
        assert_eq!(
            (b["cycles"].clone(), b["amplitude"].clone()),
            (4.into(), 0.3.into())
        );
        assert!(
            shear("shear@s1@0.8@0.662").is_none(),
            "seed 1 is not in the set"
        );
        // The set's state is saved on seed 2's unloading only.
        let saved = |s: &str| p.get(s).unwrap().params["save_phi"].clone();
        assert_eq!(saved("comp@s1@0.8"), serde_json::json!([0.66, 0.661]));
        assert_eq!(
            saved("comp@s2@0.8"),
            serde_json::json!([0.66, 0.661, 0.662])
        );
        // One state in two sets of one seed, or a seed the scene lacks, is refused by name.
        let e = plan(
            "shear = [{ phi_max = 0.8, phi = [0.66] }, { phi_max = 0.8, phi = [0.66], seeds = [1] }]\n",
        )
        .err()
        .unwrap();
        assert!(
            e.contains("seed 1 shears φ = 0.66") && e.contains("twice"),
            "{e}"
        );
        let e = plan("shear = [{ phi_max = 0.8, phi = [0.66], seeds = [7] }]\n")
            .err()
            .unwrap();
        assert!(e.contains("seed 7 is not in seeds"), "{e}");
    }

    #[test]
    fn the_analysis_follows_the_contacts_of_the_material() {
        let shear = "shear = [{ phi_max = 0.8, phi = [0.66] }]\n";
        let hooke = plan(shear).unwrap();
        let iso = |p: &Plan| p.get("analyse@s1@0.8").unwrap().params.clone();
        // The paper's contacts write no exponent: their keys stay.
        assert!(iso(&hooke).get("exponent").is_none(), "{}", iso(&hooke));
        let hertz = plan(&format!(
            "{shear}material = {{ normal = {{ hertz = {{ youngs = 1e9, poisson = 0.3, \
             max_overlap = 0.05 }} }} }}\n"
        ))
        .unwrap();
        assert_eq!(iso(&hertz)["exponent"], 1.5);
        let friction = "material = { friction = { mu = 0.5 } }\n";
        let e = plan(&format!("{shear}{friction}")).err().unwrap();
        assert!(e.contains("c0") && e.contains("μ = 0.5"), "{e}");
        let p = plan(&format!("{shear}{friction}c0 = 4.5\n")).unwrap();
        let c0 = p.get("analyse@s1@0.8@0.66").unwrap().params["c0"].clone();
        assert_eq!(c0, 4.5);
        // The fit: p ∝ x^α with the material's α; the paper's values only for the paper's
        // contacts; neither settable by hand.
        let fit = |p: &Plan| p.get("fit").unwrap().params.clone();
        for key in ["exponent", "paper_contacts"] {
            assert!(fit(&hooke).get(key).is_none(), "{}", fit(&hooke));
        }
        assert_eq!(fit(&hertz)["exponent"], 1.5);
        assert_eq!(fit(&hertz)["paper_contacts"], false);
        assert_eq!(fit(&p)["paper_contacts"], false);
        assert!(fit(&p).get("exponent").is_none());
        let e = plan(&format!("{shear}[scene.fit]\npaper_contacts = true\n"))
            .err()
            .unwrap();
        assert!(e.contains("fit.paper_contacts"), "{e}");
    }

    #[test]
    fn each_seed_starts_from_its_own_file() {
        use crate::dem::init::{random_gas, GasSpec};
        use crate::formats::export::{export, Format};
        let dir = std::env::temp_dir().join(format!("memjam-scene-start-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("packings")).unwrap();
        let m = crate::material::Material::default();
        for seed in [1, 2] {
            let spec = GasSpec {
                n: 300,
                phi: 0.4,
                seed,
                v0: 0.0,
            };
            let s = random_gas(&m, &spec).unwrap();
            let text = export(&s, &[], Format::Xyz, 2.2);
            std::fs::write(dir.join(format!("packings/s{seed}.xyz")), text).unwrap();
        }
        let scene = |file: &str, seeds: &str| {
            let text = format!(
                "[pipeline]\nname = \"t\"\ntargets = [\"isotropic\"]\n[scene]\nn = 300\n\
                 seeds = {seeds}\nrate_tc = 1e-3\nphi_max = [0.8]\ncycles = 1\n\
                 start = {{ file = \"{file}\", format = \"xyz\" }}\n"
            );
            Plan::parse(&dir.join("t.toml"), &text, &crate::stages::Stages)
                .map_err(|e| e.to_string())
        };
        let p = scene("packings/s{seed}.xyz", "[1, 2]").unwrap();
        let start = |name: &str| p.get(name).unwrap().params["start"].clone();
        let (a, b) = (start("prepare@s1"), start("prepare@s2"));
        assert!(
            a["file"].as_str().unwrap().ends_with("packings/s1.xyz"),
            "{a}"
        );
        assert!(
            b["file"].as_str().unwrap().ends_with("packings/s2.xyz"),
            "{b}"
        );
        assert_ne!(a["blake3"], b["blake3"]);
        assert!((a["phi"].as_f64().unwrap() - 0.4).abs() < 1e-12);
        let e = scene("packings/s1.xyz", "[1, 2]").err().unwrap();
        assert!(
            e.contains("scene.start.file") && e.contains("{seed}"),
            "{e}"
        );
        assert!(scene("packings/s1.xyz", "[1]").is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
