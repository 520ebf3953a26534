//! relax: a state at fixed box until the kinetic-energy criterion holds (or says it did not).

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::*;

pub static KIND: StageKind = StageKind {
    name: "relax",
    inputs: &["source"],
    params: normalise::<Relax>,
    run: relax,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Relax {
    /// Pick the saved state at this φ from an overcompress object (else its `state`).
    #[serde(default)]
    pub phi: Option<f64>,
    #[serde(default)]
    pub relax: RelaxSpec,
    #[serde(default)]
    pub engine: EngineConfig,
}

impl Params for Relax {
    fn check(&self) -> Result<(), String> {
        if let Some(phi) = self.phi {
            check_phi("phi", phi)?;
        }
        self.relax.check()
    }
}

fn pick_state(ctx: &Ctx, input: &str, phi: Option<f64>) -> Result<State, StageError> {
    let Some(phi) = phi else {
        return read_state(ctx, input, "state");
    };
    let t = ctx.input_table(input, "states")?;
    let req = t.get_f64("phi_requested")?;
    let idx = t.get_u64("index")?;
    let k = req
        .iter()
        .position(|&x| (x - phi).abs() < 1e-12)
        .ok_or_else(|| {
            StageError::Input(format!(
                "input '{input}' saved no state at φ = {phi} (it has {req:?})"
            ))
        })?;
    read_state(ctx, input, &format!("state_{}", idx[k]))
}

pub(super) fn relax(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Relax = parse(v)?;
    // The step the relaxation started from travels in the checkpoint: a resumed run must
    // report the steps of the whole relaxation, not of its last part.
    let (mut run, mut e) = Runner::start(ctx, &p.engine, |ctx| {
        let s = pick_state(ctx, "source", p.phi)?;
        let step = s.step;
        Ok((s, step))
    })?;
    run.phases = 1;
    let start_step = run.extra;
    let m = e.state().material.clone();
    let r = leg(
        &mut run,
        &mut e,
        |_, _, _| Ok(()),
        |e, s| {
            e.relax(
                p.relax.threshold(&m),
                p.relax.max_steps,
                p.relax.check_every,
                s,
            )
        },
    )?;
    let last = sample(&mut e, true, 0, 0).map_err(engine_err)?;
    let n = e.state().len() as f64;
    let steps = e.state().step - start_step;
    let ctx = run.ctx;
    ctx.add_work(steps as f64 * n);
    // Whether the criterion held travels with the state's row, not only in the summary: a
    // table read on its own must say that its state is not calm.
    ctx.write_table(
        "series",
        &series_table(&[last])
            .bool("converged", vec![r.converged == Some(true)])
            .u64("relax_steps", "1", vec![steps]),
    )?;
    write_state(ctx, "state", e.state())?;
    ctx.write_json(
        "summary",
        &json!({ "converged": r.converged == Some(true), "steps": steps, "ke_per_particle": r.ke_per_particle, "phi": e.state().volume_fraction() }),
    )
}
