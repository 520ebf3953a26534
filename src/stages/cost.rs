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
    iso_floor_share, leg_steps, shear_floor_share, LAW_FLOOR_BELOW_PHI, SATURATION_SHARE_LAW,
};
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
    ) + relaxation_steps(&p.relax, RELAX_SHARE);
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
    let floor_share = shear_floor_share(jammed);
    let saturation = if p.profile.follows_state() {
        SATURATION_SHARE_LAW
    } else {
        SATURATION_SHARE
    };
    let drive = legs * leg_steps(&up.material, de, p.rate_tc, p.profile, floor_share);
    Some(up.n * (drive + halves as f64 * relaxation_steps(&p.saturation, saturation)))
}
