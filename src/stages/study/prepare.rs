//! prepare: a random gas at φ₀ (or a packing from a file), isotropic compression to φ_t,
//! relaxation.

use crate::formats::import::{self, Start};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::*;

pub static KIND: StageKind = StageKind {
    name: "prepare",
    inputs: &[],
    params: normalise::<Prepare>,
    run: prepare,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prepare {
    pub n: usize,
    pub seed: u64,
    #[serde(default)]
    pub material: Material,
    #[serde(default)]
    pub engine: EngineConfig,
    #[serde(default = "phi0")]
    pub phi0: f64,
    #[serde(default = "phi_t")]
    pub phi_t: f64,
    /// Velocity scale of the initial gas [m/s].
    #[serde(default = "v0")]
    pub v0: f64,
    /// Peak ε̇·t_c of the compression.
    pub rate_tc: f64,
    #[serde(default = "cosine")]
    pub profile: Profile,
    #[serde(default)]
    pub relax: RelaxSpec,
    /// Sample every this many steps.
    #[serde(default = "every")]
    pub every: u64,
    /// Start from this file's packing (its velocities too) instead of a random gas at φ₀
    /// (`phi0` and `v0` then play no part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Start>,
}

fn phi0() -> f64 {
    0.3
}
/// The prepared packing's φ when a pipeline names none: below jamming (φ_c ≈ 0.656 for this
/// material), where every over-compression cycle starts and ends.
pub const PHI_T: f64 = 0.64;

fn phi_t() -> f64 {
    PHI_T
}
fn v0() -> f64 {
    0.01
}
fn every() -> u64 {
    2000
}

impl Params for Prepare {
    fn check(&self) -> Result<(), String> {
        if self.n == 0 {
            return Err("n = 0: a packing needs particles".into());
        }
        super::check_particles(self.n)?;
        self.material.validate().map_err(|e| e.to_string())?;
        check_phi("phi0", self.phi0)?;
        check_phi("phi_t", self.phi_t)?;
        if let Some(st) = &self.start {
            st.format
                .parse::<import::Format>()
                .map_err(|e| format!("start.format: {e}"))?;
        } else if self.phi_t < self.phi0 {
            return Err(format!(
                "phi_t = {} is below phi0 = {}",
                self.phi_t, self.phi0
            ));
        }
        check_rate("rate_tc", self.rate_tc)?;
        self.profile.check()?;
        self.relax.check()?;
        if self.every == 0 {
            return Err("every must be at least 1".into());
        }
        Ok(())
    }
}

pub(super) fn prepare(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Prepare = parse(v)?;
    let (mut run, mut e) = Runner::start(ctx, &p.engine, |_| {
        if let Some(st) = &p.start {
            let (state, _) =
                import::load(st, p.n, &p.material, p.seed).map_err(StageError::Input)?;
            return Ok((state, json!({})));
        }
        let gas = random_gas(
            &p.material,
            &GasSpec {
                n: p.n,
                phi: p.phi0,
                seed: p.seed,
                v0: p.v0,
            },
        )
        .map_err(engine_err)?;
        Ok((gas, json!({})))
    })?;
    run.phases = 2;
    let rate = p.rate_tc / p.material.contact_time();
    let every = p.every;
    let each = |e: &mut Engine, rows: &mut Vec<Sample>, _: &mut _| {
        if e.state().step % every == 0 {
            rows.push(sample(e, false, 0, 1)?);
        }
        Ok(())
    };
    if run.phase == 0 {
        leg(&mut run, &mut e, each, |e, s| {
            e.isotropic_to(p.phi_t, rate, p.profile, s)
        })?;
        run.next_phase(&e)?;
    }
    let mut converged = true;
    if run.phase == 1 {
        let r = leg(&mut run, &mut e, each, |e, s| {
            e.relax(
                p.relax.threshold(&p.material),
                p.relax.max_steps,
                p.relax.check_every,
                s,
            )
        })?;
        converged = r.converged == Some(true);
        run.next_phase(&e)?;
    }
    let last = sample(&mut e, false, 0, 0).map_err(engine_err)?;
    run.samples.push(last);
    let steps = e.state().step;
    let rows = std::mem::take(&mut run.samples);
    let ctx = run.ctx;
    ctx.add_work(steps as f64 * p.n as f64);
    ctx.write_table("series", &series_table(&rows))?;
    write_state(ctx, "state", e.state())?;
    ctx.write_json(
        "summary",
        &json!({ "relaxed": converged, "steps": steps, "phi": e.state().volume_fraction() }),
    )
}
