//! The plan's cost model: the particle-steps each DEM stage kind is expected to take, from
//! its parameters and those set upstream. It prices stages, it never runs them, so it is in
//! no stage's code closure (`Catalog::cost` hands it to the plan; no kind names it): a
//! better estimate re-keys nothing.
//!
//! Where a stage stops on the state (a relaxation, a rate law), the estimate is a measured
//! rule, and `plan` prices a stage from a stored run of the same parameters when the store
//! has one (`pipeline::queries::measured_work`).

use serde_json::Value;

use crate::dem::drive::Profile;
use crate::material::Material;
use crate::pipeline::plan::{CostFn, CostInput};
use crate::stages::study::overcompress::Overcompress;
use crate::stages::study::prepare::{Prepare, PHI_T};
use crate::stages::study::relax::Relax;
use crate::stages::study::shear::Shear;
use crate::stages::study::RelaxSpec;

/// The share of its step limit a relaxation is priced at. Measured on smoke.toml and
/// quick.toml (2026-12-18): every relax stage and every preparation's relaxation ran to its
/// limit (the ke_tol of those scenes is below what the packings reach); the saturation
/// relaxations after each shear half took 0.34 of theirs on smoke (the `relax_steps` column
/// of the `saturation` table) and about 0.7 on quick (from the wall time).
const RELAX_SHARE: f64 = 1.0;
const SATURATION_SHARE: f64 = 0.5;

fn relaxation_steps(r: &RelaxSpec, share: f64) -> f64 {
    share * r.max_steps as f64
}

/// A state-controlled law on an isotropic leg runs at its floor below this volume fraction
/// and at its ceiling above it: the packing is agitated relative to its small elastic
/// energy (the agitation law) or its pressure is low (the inertial law) until it is well
/// jammed. Measured on quick.toml's cycles (agitation, ceiling 10⁻³, floor 3·10⁻⁵, φ_t = 0.64,
/// 3 seeds): the strain share at the floor is 0.96, 0.57 and 0.33 for φ_max = 0.68, 0.73,
/// 0.82, which a threshold of 0.69 gives as 1, 0.57 and 0.30.
pub const LAW_FLOOR_BELOW_PHI: f64 = 0.69;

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

/// Steps of a leg of true strain `de` (per axis) at peak rate `rate_tc`; a state-controlled
/// law's strain is split by `floor_share` between its floor and its ceiling.
fn leg_steps(m: &Material, de: f64, rate_tc: f64, profile: Profile, floor_share: f64) -> f64 {
    let at = |rate: f64| de.abs() / rate / m.dt_over_tc;
    match profile {
        Profile::Cosine => std::f64::consts::FRAC_PI_2 * at(rate_tc),
        Profile::Constant => at(rate_tc),
        Profile::Inertial { floor_tc, .. } | Profile::Agitation { floor_tc, .. } => {
            let floor = floor_tc.min(rate_tc);
            floor_share * at(floor) + (1.0 - floor_share) * at(rate_tc)
        }
        Profile::Quasistatic { step, .. } => {
            (de.abs() / step).ceil().max(1.0) * FIRE_ITERATIONS_PER_INCREMENT
        }
    }
}

/// The FIRE iterations a quasi-static increment takes, averaged over a cycle to 0.82 (README
/// "Protocols", the quasi-static row): the states losing their last contacts near φ_J take
/// thousands, the jammed ones 70–300, so the mean is set by the floppy ones.
const FIRE_ITERATIONS_PER_INCREMENT: f64 = 800.0;

/// The share of an isotropic leg between φ_a and φ_b below [`LAW_FLOOR_BELOW_PHI`].
fn iso_floor_share(phi_a: f64, phi_b: f64) -> f64 {
    let (lo, hi) = (phi_a.min(phi_b), phi_a.max(phi_b));
    if hi <= lo {
        return 0.0;
    }
    let below = LAW_FLOOR_BELOW_PHI.clamp(lo, hi);
    (below / lo).ln() / (hi / lo).ln()
}

/// A shear leg under a law: at its floor where the state is not jammed, a share of its strain
/// measured on converged.toml's shears under the jammed shear law (2026-12-21, 58 stages:
/// README "The converged scene"): 0.43 for the states between φ_c and φ_J (first loadings
/// and cycles alike), 0.12 for those above [`LAW_FLOOR_BELOW_PHI`], jammed from the start
/// (the law's rate there is I·√(p/ρ)/d, below its ceiling); their saturation relaxations
/// stopped at 0.13 of their step limit, where the uniform shears of smoke and quick took
/// 0.34 and 0.7.
const SHEAR_FLOOR_SHARE: f64 = 0.43;
const SHEAR_FLOOR_SHARE_JAMMED: f64 = 0.12;
const SATURATION_SHARE_LAW: f64 = 0.13;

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
        iso_floor_share(from, p.phi_t),
    ) + relaxation_steps(&p.relax, RELAX_SHARE);
    Some(p.n as f64 * steps)
}

pub fn overcompress(c: &CostInput) -> Option<f64> {
    let p: Overcompress = serde_json::from_value(c.params.clone()).ok()?;
    let up = inherited(c)?;
    // Cycles return to the prepared φ unless the stage sets its own.
    let phi_t = p.phi_t.unwrap_or(up.phi_t);
    let de = (p.phi_max / phi_t).ln() / 3.0;
    let share = iso_floor_share(phi_t, p.phi_max);
    Some(up.n * 2.0 * p.cycles as f64 * leg_steps(&up.material, de, p.rate_tc, p.profile, share))
}

pub fn relax(c: &CostInput) -> Option<f64> {
    let p: Relax = serde_json::from_value(c.params.clone()).ok()?;
    let up = inherited(c)?;
    Some(up.n * relaxation_steps(&p.relax, RELAX_SHARE))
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
    let floor_share = if jammed {
        SHEAR_FLOOR_SHARE_JAMMED
    } else {
        SHEAR_FLOOR_SHARE
    };
    let saturation = if p.profile.follows_state() {
        SATURATION_SHARE_LAW
    } else {
        SATURATION_SHARE
    };
    let drive = legs * leg_steps(&up.material, de, p.rate_tc, p.profile, floor_share);
    Some(up.n * (drive + halves as f64 * relaxation_steps(&p.saturation, saturation)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_law_leg_is_at_its_floor_below_the_threshold_and_at_its_ceiling_above() {
        let t = LAW_FLOOR_BELOW_PHI;
        assert_eq!(iso_floor_share(0.64, t - 0.01), 1.0);
        assert_eq!(iso_floor_share(t + 0.01, 0.9), 0.0);
        let s = iso_floor_share(0.64, 0.82);
        assert!((s - (t / 0.64).ln() / (0.82f64 / 0.64).ln()).abs() < 1e-15);
        // Loading and unloading between the same φ cost the same.
        assert_eq!(iso_floor_share(0.82, 0.64), s);
        assert_eq!(iso_floor_share(0.7, 0.7), 0.0);
    }

    #[test]
    fn a_law_leg_is_priced_between_its_floor_and_its_ceiling() {
        let m = Material::default();
        let law = Profile::Agitation {
            ratio: 1e-2,
            floor_tc: 1e-5,
            every: 50,
        };
        let at = |share| leg_steps(&m, 0.05, 1e-4, law, share);
        let uniform = |rate| leg_steps(&m, 0.05, rate, Profile::Constant, 0.0);
        assert!((at(1.0) / uniform(1e-5) - 1.0).abs() < 1e-12);
        assert!((at(0.0) / uniform(1e-4) - 1.0).abs() < 1e-12);
        assert!(at(0.3) > at(0.2));
    }
}
