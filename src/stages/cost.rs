//! The plan's cost model: the particle-steps each DEM stage kind is expected to take, from
//! its parameters and those set upstream. It prices stages, it never runs them, so it is in
//! no stage's code closure (`Catalog::cost` hands it to the plan; no kind names it): a
//! better estimate re-keys nothing.
//!
//! Where a stage stops on the state (a relaxation, a rate law), the estimate is a measured
//! rule, and `plan` prices a stage from a stored run of the same parameters when the store
//! has one (`pipeline::queries::measured_work`).

use serde_json::Value;

use crate::dem::law::cost::{
    iso_floor_share, law_path_steps, leg_steps, shear_floor_share, LAW_FLOOR_BELOW_PHI,
};
use crate::dem::law::Profile;
use crate::material::Material;
use crate::model::constants::Constants;
use crate::model::constitutive::Model;
use crate::pipeline::plan::{CostFn, CostInput};
use crate::stages::study::overcompress::Overcompress;
use crate::stages::study::prepare::{Prepare, PHI_T};
use crate::stages::study::relax::Relax;
use crate::stages::study::shear::Shear;
use crate::stages::study::RelaxSpec;

/// What a relaxation is priced at: a share of its step limit, or the time it was measured to
/// need (in t_c), in steps of the material's dt and at most its limit (a relaxation stops on
/// the kinetic energy, whatever the step).
#[derive(Clone, Copy)]
enum RelaxPrice {
    Share(f64),
    Time(f64),
}

/// A preparation's relaxation, and the saturation relaxations after the halves of a uniform
/// shear. Measured on smoke.toml and quick.toml (2026-12-18): every preparation's relaxation
/// ran to its limit; the saturation relaxations took 0.34 of theirs on smoke (the
/// `relax_steps` column of the `saturation` table) and about 0.7 on quick (from the wall
/// time).
const PREPARE_RELAX: RelaxPrice = RelaxPrice::Share(1.0);
const SATURATION_UNIFORM: RelaxPrice = RelaxPrice::Share(0.5);

/// A relax stage (a state saved on a slow unloading branch): measured on converged.toml
/// (2026-12-25, dt = t_c/10, ke_tol = 10⁻¹⁰, 58 stages): 0.23 of their 60000-step limit,
/// 1380 t_c. At smoke's and quick's t_c/50 that is beyond their limits (800 and 1200 t_c),
/// which their relax stages ran to (2026-12-18).
const RELAX_STAGE: RelaxPrice = RelaxPrice::Time(1380.0);

/// The saturation relaxation after a half of a shear under a law: measured on the same run
/// (58 shears, 94 halves, ke_tol = 10⁻⁹): 0.107 of their 300000-step limit, 3210 t_c (0.13
/// on 2026-12-21).
const SATURATION_LAW: RelaxPrice = RelaxPrice::Time(3210.0);

/// The same for a frictional packing, which comes to rest sooner: measured on
/// friction/mu0.5.toml (2026-12-25, 27 shears of one half, dt = t_c/10, ke_tol = 10⁻⁹):
/// 0.019 of their 300000-step limit, 570 t_c.
const SATURATION_LAW_FRICTIONAL: RelaxPrice = RelaxPrice::Time(570.0);

fn relaxation_steps(r: &RelaxSpec, price: RelaxPrice, m: &Material) -> f64 {
    let limit = r.max_steps as f64;
    match price {
        RelaxPrice::Share(share) => share * limit,
        RelaxPrice::Time(t) => (t / m.dt_over_tc).min(limit),
    }
}

/// What a DEM stage's cost depends on that is set upstream: the particle count, the
/// material (dt), and the prepared φ (where over-compression cycles return to).
struct Inherited {
    n: f64,
    material: Material,
    phi_t: f64,
}

fn inherited(c: &CostInput) -> Option<Inherited> {
    let n = c.inherited("n")?.as_f64()?;
    let material = match c.inherited("material") {
        Some(m) => serde_json::from_value(m.clone()).ok()?,
        None => Material::default(),
    };
    let phi_t = c
        .inherited("phi_t")
        .and_then(Value::as_f64)
        .unwrap_or(PHI_T);
    Some(Inherited { n, material, phi_t })
}

/// The cost model of a stage kind (the DEM stages have one).
pub fn model(kind: &str) -> Option<CostFn> {
    match kind {
        "prepare" => Some(prepare),
        "overcompress" => Some(overcompress),
        "relax" => Some(relax),
        "shear" => Some(shear),
        _ => None,
    }
}

pub fn prepare(c: &CostInput) -> Option<f64> {
    let p: Prepare = serde_json::from_value(c.params.clone()).ok()?;
    let from = p.start.as_ref().and_then(|s| s.phi).unwrap_or(p.phi0);
    let steps = leg_steps(
        &p.material,
        (p.phi_t / from).ln().abs() / 3.0,
        p.rate_tc,
        p.profile,
        iso_floor_share(from, p.phi_t, p.profile),
    ) + relaxation_steps(&p.relax, PREPARE_RELAX, &p.material);
    Some(p.n as f64 * steps)
}

pub fn overcompress(c: &CostInput) -> Option<f64> {
    let p: Overcompress = serde_json::from_value(c.params.clone()).ok()?;
    let up = inherited(c)?;
    // Cycles return to the prepared φ unless the stage sets its own.
    let phi_t = p.phi_t.unwrap_or(up.phi_t);
    let de = (p.phi_max / phi_t).ln() / 3.0;
    let share = iso_floor_share(phi_t, p.phi_max, p.profile);
    Some(up.n * 2.0 * p.cycles as f64 * leg_steps(&up.material, de, p.rate_tc, p.profile, share))
}

pub fn relax(c: &CostInput) -> Option<f64> {
    let p: Relax = serde_json::from_value(c.params.clone()).ok()?;
    let up = inherited(c)?;
    Some(up.n * relaxation_steps(&p.relax, RELAX_STAGE, &up.material))
}

pub fn shear(c: &CostInput) -> Option<f64> {
    let p: Shear = serde_json::from_value(c.params.clone()).ok()?;
    let up = inherited(c)?;
    let de = p.amplitude / 3f64.sqrt();
    // The first loading goes 0 → amplitude, every later half cycle twice as far; each half
    // ends with a relaxation of its saturation state (a copy).
    let halves = p.halves();
    let legs = 1.0 + 2.0 * (halves - 1) as f64;
    let jammed = c
        .inherited("phi")
        .and_then(Value::as_f64)
        .is_some_and(|phi| phi > LAW_FLOOR_BELOW_PHI);
    // A frictional or Hertz packing's φ_J is not the paper's: its law is priced at the
    // floor throughout, the most it can take.
    let floor_share = if paper_contacts(&up.material) {
        shear_floor_share(jammed)
    } else {
        1.0
    };
    let saturation = if p.profile.follows_state() {
        if up.material.friction.is_some() {
            SATURATION_LAW_FRICTIONAL
        } else {
            SATURATION_LAW
        }
    } else {
        SATURATION_UNIFORM
    };
    let drive = match pressure_path(c, &p, &up.material) {
        Some(path) => law_path_steps(&up.material, p.profile, p.rate_tc, &path)?,
        None => legs * leg_steps(&up.material, de, p.rate_tc, p.profile, floor_share),
    };
    let relax = relaxation_steps(&p.saturation, saturation, &up.material);
    Some(up.n * (drive + halves as f64 * relax))
}

/// The paper's contacts: frictionless Hooke, which its constitutive model describes.
fn paper_contacts(m: &Material) -> bool {
    m.friction.is_none() && m.normal.hertz().is_none()
}

/// The least pressure a shear-jammed state carries while the law shears it: the model's p
/// is that of a relaxed state, which near φ_c is several times below a sheared one's.
/// Measured on converged.toml's first loadings under the law (2026-12-25, 4 seeds): the mean
/// pressure over their strain above the floor was 0.97·10⁻³ at φ = 0.6575, just above φ_c,
/// rising to 1.8·10⁻³ at 0.6605, where the model gives at most 3·10⁻⁴; above φ_J the
/// model's own pressure prices the states' drive to 6 % (those from φ_max = 0.9).
const P_SHEARED_MIN: f64 = 1e-3;

/// The strain step of the expected pressure path.
const PATH_DEPS: f64 = 1e-3;

/// A shear under the inertial law goes as fast as its pressure allows, so its price follows
/// the pressure along its strain: the constitutive model's (section 5, with the paper's
/// constants: a plan prices before anything is measured) for a state at the stage's φ,
/// from the φ_J of the branch it was saved on (eq:strexp after `save_cycle` loadings to
/// φ_max). At the floor until the model's φ_J(ε) falls below φ (ε_SJ by eq:scalejamming,
/// and again after a reversal by eq:scalejamming_cr), then at the rate the pressure asks
/// for. Pieces of (e, p); None where the model does not describe the stage: another law, a
/// frictional or Hertz material (their φ_J is not the paper's), or a state not saved on an
/// over-compression branch.
fn pressure_path(c: &CostInput, p: &Shear, m: &Material) -> Option<Vec<(f64, f64)>> {
    if !matches!(p.profile, Profile::Inertial { .. }) || !paper_contacts(m) {
        return None;
    }
    let phi = c.inherited("phi")?.as_f64()?;
    let phi_max = c.inherited("phi_max")?.as_f64()?;
    let save_cycle = c
        .inherited("save_cycle")
        .and_then(Value::as_u64)
        .unwrap_or(1);
    let model = Model::new(Constants::paper());
    let phi_j0 = (1..=save_cycle).fold(model.k.phi_c, |j, cycle| {
        model.phi_j_loading(j, phi_max, cycle)
    });
    let points = model.shear_cycles(phi, phi_j0, p.amplitude, p.cycles, PATH_DEPS);
    let points: Vec<_> = points
        .into_iter()
        .take_while(|q| !p.loading_only || q.cycle == 0)
        .collect();
    let path = points
        .windows(2)
        .map(|w| {
            let de = (w[1].eps_d - w[0].eps_d).abs() / 3f64.sqrt();
            let p = 0.5 * (w[0].p + w[1].p);
            (de, if p > 0.0 { p.max(P_SHEARED_MIN) } else { 0.0 })
        })
        .collect();
    Some(path)
}

#[cfg(test)]
mod tests {
    use crate::pipeline::plan::{CostInput, Plan};
    use std::path::Path;

    /// The priced shears of a scene under the inertial shear law (first loadings to 0.4 from
    /// the first unloading of 0.82, saturation relaxations of one step), by φ.
    fn shear_prices(material: &str) -> Vec<(f64, f64)> {
        let text = format!(
            "[pipeline]\nname = \"t\"\ntargets = [\"shear\"]\n[scene]\nn = 1000\nseeds = [1]\n\
             material = {material}\nrate_tc = 1e-3\nphi_max = [0.82]\ncycles = 1\n\
             shear = [{{ phi_max = 0.82, phi = [0.65, 0.6575, 0.662, 0.7] }}]\n\
             shear_amplitude = 0.4\nshear_loading_only = true\nshear_rate_tc = 1e-3\n\
             shear_profile = {{ inertial = {{ i = 1e-3, floor_tc = 1e-5 }} }}\n\
             shear_relax = {{ ke_tol = 1e-9, max_steps = 1, check_every = 1 }}\n"
        );
        let p = Plan::parse(Path::new("t.toml"), &text, &crate::stages::Stages).unwrap();
        p.instances
            .iter()
            .filter(|i| i.kind.name == "shear")
            .map(|i| {
                let phi: f64 = i.name.rsplit('@').next().unwrap().parse().unwrap();
                let input = CostInput {
                    params: &i.params,
                    upstream: p.upstream_params(i),
                };
                (phi, (i.cost.unwrap())(&input).unwrap())
            })
            .collect()
    }

    #[test]
    fn a_shear_under_the_inertial_law_is_priced_along_the_models_pressure() {
        // At the floor throughout: 0.4/√3 of strain at ε̇·t_c = 10⁻⁵, dt = t_c/10, and the
        // saturation relaxation's one step.
        let floor = 1000.0 * (0.4 / 3f64.sqrt() / 1e-5 / 0.1 + 1.0);
        let prices = shear_prices("{ dt_over_tc = 0.1 }");
        let at = |phi: f64| prices.iter().find(|q| q.0 == phi).unwrap().1;
        // Below φ_c the state never jams: the floor throughout.
        assert!(
            (at(0.65) / floor - 1.0).abs() < 1e-9,
            "{}",
            at(0.65) / floor
        );
        // Closer to φ_J it jams sooner, then goes as fast as its pressure allows; a state
        // jammed at rest is fastest, though its pressure keeps it below the ceiling.
        assert!(at(0.6575) < floor && at(0.662) < at(0.6575) && at(0.7) < at(0.662));
        let ceiling = 1000.0 * (0.4 / 3f64.sqrt() / 1e-3 / 0.1);
        assert!(at(0.7) > 3.0 * ceiling, "{} against {ceiling}", at(0.7));
        // A frictional packing's φ_J is not the model's: the floor throughout.
        let frictional = shear_prices("{ dt_over_tc = 0.1, friction = { mu = 0.1 } }\nc0 = 5.1");
        for (phi, price) in frictional {
            assert!((price / floor - 1.0).abs() < 1e-9, "{phi}: {price}");
        }
    }
}
