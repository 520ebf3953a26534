//! shear: isochoric pure-shear cycles ±amplitude with relaxed saturation states (a copy of
//! the state at the end of each half cycle, relaxed at fixed box; `relaxed` says whether it
//! met the criterion within the step limit).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::*;

pub static KIND: StageKind = StageKind {
    name: "shear",
    inputs: &["relaxed"],
    params: normalise::<Shear>,
    run: shear,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shear {
    /// Peak ε̇·t_c of the shear legs.
    pub rate_tc: f64,
    /// Each half cycle goes to ±amplitude in ε_d.
    pub amplitude: f64,
    #[serde(default = "four")]
    pub cycles: u64,
    #[serde(default = "cosine")]
    pub profile: Profile,
    #[serde(default)]
    pub engine: EngineConfig,
    /// Sample every this change of ε_d.
    #[serde(default = "deps")]
    pub deps: f64,
    /// Record the strong-force network's percolation at every sample.
    #[serde(default)]
    pub percolation: bool,
    /// Relaxation of the saturation state at the end of each half cycle.
    #[serde(default)]
    pub saturation: RelaxSpec,
    /// Stop after the first loading (0 → +amplitude): all that ε_SJ needs, a third of a
    /// cycle's steps (the accuracy bench's shear runs).
    #[serde(default)]
    pub loading_only: bool,
}

impl Shear {
    pub(crate) fn halves(&self) -> u64 {
        if self.loading_only {
            1
        } else {
            2 * self.cycles
        }
    }
}

fn four() -> u64 {
    4
}
fn deps() -> f64 {
    2e-3
}

impl Params for Shear {
    fn check(&self) -> Result<(), String> {
        check_rate("rate_tc", self.rate_tc)?;
        self.profile.check()?;
        if !(self.amplitude.is_finite() && self.amplitude > 0.0 && self.amplitude <= 2.0) {
            return Err(format!("amplitude = {} must lie in (0, 2]", self.amplitude));
        }
        if self.cycles == 0 || self.cycles > 100 {
            return Err(format!("cycles = {} must lie in 1..=100", self.cycles));
        }
        if !(self.deps.is_finite() && self.deps > 0.0) {
            return Err(format!("deps = {} must be finite and positive", self.deps));
        }
        self.saturation.check()
    }
}

pub(super) fn shear(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Shear = parse(v)?;
    let (mut run, mut e) = Runner::start(ctx, &p.engine, |ctx| {
        let s = read_state(ctx, "relaxed", "state")?;
        // Each half's saturation state, whether its relaxation converged, and its steps.
        Ok((s, Vec::<(Sample, bool, u64)>::new()))
    })?;
    run.phases = p.halves();
    if run.phase == 0 && run.samples.is_empty() {
        e.begin_shear();
        let s0 = sample(&mut e, p.percolation, 1, 1).map_err(engine_err)?;
        run.samples.push(s0);
    }
    let start_step = run.samples.first().map_or(0, |s| s.step);
    let rate = p.rate_tc / e.state().material.contact_time();
    let m = e.state().material.clone();
    while run.phase < p.halves() {
        let half = run.phase;
        let cycle = half / 2 + 1;
        let branch = if half % 2 == 0 { 1 } else { -1 };
        let target = branch as f64 * p.amplitude;
        let (deps, perc) = (p.deps, p.percolation);
        let each = |e: &mut Engine, rows: &mut Vec<Sample>, _: &mut _| {
            let last = rows.last().expect("seeded");
            if (e.state().shear_strain() - last.eps_d).abs() >= deps || e.state().leg.is_none() {
                rows.push(sample(e, perc, cycle, branch)?);
            }
            Ok(())
        };
        leg(&mut run, &mut e, each, |e, s| {
            e.shear_to(target, rate, p.profile, s)
        })?;
        // The saturation state: a copy relaxed at fixed box; the shear goes on from the
        // unrelaxed state.
        let mut copy = Engine::new(e.state().clone(), p.engine.clone()).map_err(engine_err)?;
        let from = copy.state().step;
        // The progress line keeps beating through it (it is not checkpointed: a copy).
        let mut beat = run.heartbeat();
        let r = copy
            .relax(
                p.saturation.threshold(&m),
                p.saturation.max_steps,
                p.saturation.check_every,
                &mut Sampler::every(1, &mut beat),
            )
            .map_err(engine_err)?;
        drop(beat);
        let sat = sample(&mut copy, perc, cycle, branch).map_err(engine_err)?;
        let relax_steps = copy.state().step - from;
        run.extra
            .push((sat, r.converged == Some(true), relax_steps));
        run.next_phase(&e)?;
    }
    let n = e.state().len() as f64;
    let steps = e.state().step - start_step;
    let rows = std::mem::take(&mut run.samples);
    let sat = std::mem::take(&mut run.extra);
    let ctx = run.ctx;
    // The saturation relaxations are work too (on copies: not in the state's step count).
    let relax_steps: Vec<u64> = sat.iter().map(|s| s.2).collect();
    ctx.add_work((steps + relax_steps.iter().sum::<u64>()) as f64 * n);
    ctx.write_table("series", &series_table(&rows))?;
    let relaxed = sat.iter().map(|s| s.1).collect();
    let sat: Vec<Sample> = sat.into_iter().map(|s| s.0).collect();
    ctx.write_table(
        "saturation",
        &series_table(&sat)
            .bool("relaxed", relaxed)
            .u64("relax_steps", "1", relax_steps),
    )?;
    write_state(ctx, "state", e.state())
}
