//! overcompress: M cycles φ_t → φ_max → φ_t, dense sampling where p → 0 on unloading,
//! saved states on one unloading branch (the shear experiments' starting points).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::*;

pub static KIND: StageKind = StageKind {
    name: "overcompress",
    inputs: &["prepared"],
    params: normalise::<Overcompress>,
    run: overcompress,
};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Overcompress {
    pub phi_max: f64,
    /// Number of loading–unloading cycles M.
    pub cycles: u64,
    /// Unloading ends here (default: the prepared state's φ).
    #[serde(default)]
    pub phi_t: Option<f64>,
    pub rate_tc: f64,
    #[serde(default = "cosine")]
    pub profile: Profile,
    #[serde(default)]
    pub engine: EngineConfig,
    /// Sample spacing in φ, and the finer spacing used on unloading once p < p_fine (the
    /// part the φ_J fit needs).
    #[serde(default = "dphi")]
    pub dphi: f64,
    #[serde(default = "dphi_fine")]
    pub dphi_fine: f64,
    #[serde(default = "p_fine")]
    pub p_fine: f64,
    /// Volume fractions on the unloading branch of `save_cycle` at which to save states.
    #[serde(default)]
    pub save_phi: Vec<f64>,
    #[serde(default = "one_u64")]
    pub save_cycle: u64,
}

fn dphi() -> f64 {
    2e-3
}
fn dphi_fine() -> f64 {
    2e-4
}
fn p_fine() -> f64 {
    5e-3
}
fn one_u64() -> u64 {
    1
}

impl Params for Overcompress {
    fn check(&self) -> Result<(), String> {
        check_phi("phi_max", self.phi_max)?;
        if let Some(t) = self.phi_t {
            check_phi("phi_t", t)?;
            if t >= self.phi_max {
                return Err(format!(
                    "phi_t = {t} must be below phi_max = {}",
                    self.phi_max
                ));
            }
        }
        if self.cycles == 0 || self.cycles > 10_000 {
            return Err(format!("cycles = {} must lie in 1..=10000", self.cycles));
        }
        check_rate("rate_tc", self.rate_tc)?;
        self.profile.check()?;
        for (n, v) in [
            ("dphi", self.dphi),
            ("dphi_fine", self.dphi_fine),
            ("p_fine", self.p_fine),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{n} = {v} must be finite and positive"));
            }
        }
        for &s in &self.save_phi {
            check_phi("save_phi", s)?;
            if s >= self.phi_max {
                return Err(format!(
                    "save_phi {s} must be below phi_max = {}",
                    self.phi_max
                ));
            }
        }
        if self.save_cycle == 0 || self.save_cycle > self.cycles {
            return Err(format!(
                "save_cycle = {} must lie in 1..=cycles",
                self.save_cycle
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Default, Serialize, Deserialize)]
struct Saved {
    /// (requested φ, step, state) in the order saved.
    states: Vec<(f64, u64, State)>,
}

/// An affine remap of a state to volume fraction exactly `phi` (the state was captured on
/// the step that crossed it, so the strain is below one step's).
fn at_exact_phi(mut s: State, phi: f64) -> State {
    let c = (s.volume_fraction() / phi).cbrt();
    for a in 0..3 {
        s.pbox.l[a] *= c;
    }
    for p in &mut s.pos {
        for a in 0..3 {
            p[a] = (p[a] * c).min(s.pbox.l[a] * (1.0 - f64::EPSILON));
        }
    }
    s.shear_origin = s.pbox.l;
    s.leg = None;
    s
}

pub(super) fn overcompress(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let p: Overcompress = parse(v)?;
    let (mut run, mut e) = Runner::start(ctx, &p.engine, |ctx| {
        Ok((read_state(ctx, "prepared", "state")?, Saved::default()))
    })?;
    run.phases = 2 * p.cycles;
    let n = e.state().len() as f64;
    let phi_t = match p.phi_t {
        Some(t) => t,
        None => {
            // The prepared state's φ, fixed at the first start (the checkpoint keeps it).
            let first = run.samples.first().map(|s| s.phi);
            first.unwrap_or_else(|| e.state().volume_fraction())
        }
    };
    if run.samples.is_empty() {
        let s0 = sample(&mut e, false, 1, 1).map_err(engine_err)?;
        run.samples.push(s0);
    }
    let rate = p.rate_tc / e.state().material.contact_time();
    let mut targets: Vec<f64> = p.save_phi.clone();
    targets.sort_by(|a, b| b.total_cmp(a));
    while run.phase < 2 * p.cycles {
        let cycle = run.phase / 2 + 1;
        let loading = run.phase % 2 == 0;
        let branch = if loading { 1 } else { -1 };
        let goal = if loading { p.phi_max } else { phi_t };
        let saving = !loading && cycle == p.save_cycle;
        let already: Vec<f64> = run.extra.states.iter().map(|s| s.0).collect();
        let mut pending: Vec<f64> = if saving {
            targets
                .iter()
                .copied()
                .filter(|t| !already.contains(t))
                .collect()
        } else {
            Vec::new()
        };
        let (dphi, dphi_fine, p_fine) = (p.dphi, p.dphi_fine, p.p_fine);
        // Captured states go straight into the checkpointed progress, so a run resumed after
        // a capture neither loses nor re-takes it.
        let each = |e: &mut Engine, rows: &mut Vec<Sample>, saved: &mut Saved| {
            let phi = e.state().volume_fraction();
            let last = rows.last().expect("seeded");
            let fine = !loading && last.branch == -1 && last.p < p_fine;
            let spacing = if fine { dphi_fine } else { dphi };
            let end = e.state().leg.is_none();
            if (phi - last.phi).abs() >= spacing || end {
                rows.push(sample(e, false, cycle, branch)?);
            }
            while let Some(&t) = pending.first() {
                if phi <= t {
                    saved
                        .states
                        .push((t, e.state().step, at_exact_phi(e.state().clone(), t)));
                    pending.remove(0);
                } else {
                    break;
                }
            }
            Ok(())
        };
        leg(&mut run, &mut e, each, |e, s| {
            e.isotropic_to(goal, rate, p.profile, s)
        })?;
        run.next_phase(&e)?;
    }
    // This stage's own steps: the prepared state's step count is where it started.
    let start_step = run.samples.first().map_or(0, |s| s.step);
    let steps = e.state().step - start_step;
    let rows = std::mem::take(&mut run.samples);
    let saved = std::mem::take(&mut run.extra.states);
    let ctx = run.ctx;
    ctx.add_work(steps as f64 * n);
    write_outputs(ctx, &rows, &saved, e.state())
}

/// The series, the states captured on the way down (with their index) and the final state.
fn write_outputs(
    ctx: &mut Ctx,
    rows: &[Sample],
    saved: &[(f64, u64, State)],
    last: &State,
) -> Result<(), StageError> {
    ctx.write_table("series", &series_table(rows))?;
    let mut index = Vec::new();
    for (k, (phi, step, s)) in saved.iter().enumerate() {
        write_state(ctx, &format!("state_{k}"), s)?;
        index.push((k as u64, *phi, *step, s.volume_fraction()));
    }
    ctx.write_table(
        "states",
        &Table::new()
            .u64("index", "1", index.iter().map(|r| r.0).collect())
            .f64("phi_requested", "1", index.iter().map(|r| r.1).collect())
            .u64("step", "1", index.iter().map(|r| r.2).collect())
            .f64("phi", "1", index.iter().map(|r| r.3).collect()),
    )?;
    write_state(ctx, "state", last)
}
