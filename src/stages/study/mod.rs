//! The paper's DEM protocol (§2.1) as stages: prepare, overcompress, relax, shear.
//!
//! Each stage is a thin adapter: it turns parameters and upstream states into engine drives
//! and writes Parquet time series and exact particle states. Long stages checkpoint their
//! whole progress (engine state, phase, samples so far) every `MEMJAM_CHECKPOINT_SECS`
//! seconds (default 60) and on SIGTERM; a resumed run continues bit for bit, so its outputs
//! equal an uninterrupted run's.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::time::{Duration, Instant};

use crate::dem::drive::{Flow, Sampler};
use crate::dem::init::{random_gas, GasSpec};
use crate::dem::law::Profile;
use crate::dem::{Engine, EngineConfig, EngineError, State};
use crate::material::Material;
use crate::measure::{measure, MeasureParams, Measurement, Observables};
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;

// Each kind's own file holds its `KIND` (the registry lists them): this module, which they
// all use, names none of them, so an edit to one stage's code re-keys that stage only.
pub mod overcompress;
pub mod prepare;
pub mod relax;
pub mod shear;

// ---------------------------------------------------------------- shared pieces

/// Relaxation criterion: kinetic energy per particle below `ke_tol`·k·⟨r⟩², checked every
/// `check_every` steps, at most `max_steps` steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RelaxSpec {
    pub ke_tol: f64,
    pub max_steps: u64,
    pub check_every: u64,
}

impl Default for RelaxSpec {
    fn default() -> Self {
        RelaxSpec {
            ke_tol: 1e-11,
            max_steps: 200_000,
            check_every: 500,
        }
    }
}

impl RelaxSpec {
    pub(super) fn check(&self) -> Result<(), String> {
        if !(self.ke_tol.is_finite() && self.ke_tol > 0.0) {
            return Err(format!(
                "relax.ke_tol = {} must be finite and positive",
                self.ke_tol
            ));
        }
        if self.check_every == 0 {
            return Err("relax.check_every must be at least 1".into());
        }
        Ok(())
    }

    pub(super) fn threshold(&self, m: &Material) -> f64 {
        self.ke_tol * m.stiffness() * m.r_mean * m.r_mean
    }
}

pub(super) fn check_rate(name: &str, r: f64) -> Result<(), String> {
    if r.is_finite() && r > 0.0 && r < 0.1 {
        Ok(())
    } else {
        Err(format!("{name} = {r} (ε̇·t_c) must lie in (0, 0.1)"))
    }
}

pub(super) fn check_phi(name: &str, phi: f64) -> Result<(), String> {
    if phi.is_finite() && phi > 0.0 && phi < 1.0 {
        Ok(())
    } else {
        Err(format!("{name} = {phi} must lie in (0, 1)"))
    }
}

/// Memory a packing of `n` particles needs while a stage runs, generously: measured
/// ≈ 1.5 kB per particle at N = 9261 (state, neighbour lists, pair forces), doubled for the
/// samples and the state written out.
pub(super) fn packing_bytes(n: usize) -> f64 {
    3000.0 * n as f64
}

/// This machine's memory, from /proc/meminfo (None where it cannot be read).
fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb = text
        .lines()
        .find_map(|l| l.strip_prefix("MemTotal:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse::<f64>()
        .ok()?;
    Some(kb * 1024.0)
}

/// Refuses a particle count this machine cannot hold, at plan time, with the estimate.
pub(super) fn check_particles(n: usize) -> Result<(), String> {
    let need = packing_bytes(n);
    if let Some(have) = machine_memory() {
        if need > have {
            return Err(format!(
                "n = {n}: a packing this large needs ≈ {:.1} GB of memory, this machine has {:.1} GB",
                need / 1e9,
                have / 1e9
            ));
        }
    }
    Ok(())
}

pub(super) fn engine_err(e: EngineError) -> StageError {
    StageError::Failed(e.to_string())
}

pub(super) fn checkpoint_interval() -> Duration {
    let secs = std::env::var("MEMJAM_CHECKPOINT_SECS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| *s >= 0.0)
        .unwrap_or(60.0);
    Duration::from_secs_f64(secs)
}

/// Undefined values (NaN: τ/p at p = 0, C* without non-rattlers) as JSON null in
/// checkpoints, and back.
mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_nan() {
            s.serialize_none()
        } else {
            s.serialize_f64(*x)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// One row of a time series.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub step: u64,
    pub time: f64,
    pub phi: f64,
    pub cycle: u64,
    /// Loading (+1) or unloading (−1); 0 outside cycles.
    pub branch: i64,
    pub eps_d: f64,
    pub p: f64,
    pub tau: f64,
    #[serde(with = "nullable")]
    pub ratio: f64,
    #[serde(with = "nullable")]
    pub c_star: f64,
    pub f_nr: f64,
    pub c: f64,
    pub fv: f64,
    pub fd: f64,
    pub ke: f64,
    pub xi: Option<[f64; 3]>,
    pub class: Option<String>,
    /// A frictional state's fraction of sliding contacts (None without friction).
    #[serde(default)]
    pub sliding: Option<f64>,
}

pub(super) fn observe(
    e: &mut Engine,
    percolation: bool,
    params: &MeasureParams,
) -> Result<Measurement, EngineError> {
    let mut what = Observables::STRESS | Observables::FABRIC | Observables::COORDINATION;
    if percolation {
        what = what | Observables::PERCOLATION;
    }
    measure(e, what, params)
}

pub(super) fn sample(
    e: &mut Engine,
    percolation: bool,
    cycle: u64,
    branch: i64,
) -> Result<Sample, EngineError> {
    let m = observe(e, percolation, &MeasureParams::of(&e.state().material))?;
    let s = m.stress.expect("asked");
    let f = m.fabric.expect("asked");
    let c = m.coordination.expect("asked");
    let st = e.state();
    Ok(Sample {
        step: st.step,
        time: st.time,
        phi: m.phi,
        cycle,
        branch,
        eps_d: st.shear_strain(),
        p: s.p,
        tau: s.tau,
        ratio: s.ratio.unwrap_or(f64::NAN),
        c_star: c.c_star.unwrap_or(f64::NAN),
        f_nr: c.f_nr,
        c: c.c,
        fv: f.fv,
        fd: f.fd,
        ke: e.kinetic_energy() / st.len() as f64,
        xi: m.percolation.as_ref().map(|p| p.extent),
        class: m.percolation.map(|p| p.class.as_str().to_string()),
        sliding: m.sliding,
    })
}

pub(super) fn series_table(rows: &[Sample]) -> Table {
    let col = |f: fn(&Sample) -> f64| rows.iter().map(f).collect::<Vec<f64>>();
    let mut t = Table::new()
        .u64("step", "1", rows.iter().map(|r| r.step).collect())
        .f64("time", "s", col(|r| r.time))
        .f64("phi", "1", col(|r| r.phi))
        .u64("cycle", "1", rows.iter().map(|r| r.cycle).collect())
        .i64("branch", "1", rows.iter().map(|r| r.branch).collect())
        .f64("eps_d", "1", col(|r| r.eps_d))
        .f64("p", "1", col(|r| r.p))
        .f64("tau", "1", col(|r| r.tau))
        .f64("tau_over_p", "1", col(|r| r.ratio))
        .f64("c_star", "1", col(|r| r.c_star))
        .f64("f_nr", "1", col(|r| r.f_nr))
        .f64("c", "1", col(|r| r.c))
        .f64("fv", "1", col(|r| r.fv))
        .f64("fd", "1", col(|r| r.fd))
        .f64("ke_per_particle", "J", col(|r| r.ke))
        .describe(&[
            ("step", "time step of the sample (counted from the prepared gas)"),
            ("time", "simulated time of the sample"),
            ("phi", "volume fraction"),
            ("cycle", "cycle the sample belongs to (1-based: over-compression or shear cycle; 0 in prepare and relax)"),
            ("branch", "+1 loading (compression, shear towards +amplitude), -1 unloading (towards -amplitude), 0 at rest"),
            ("eps_d", "deviatoric strain since the shear began, sqrt(3)·e for the strain-rate tensor e·(-1, 1, 0)"),
            ("p", "dimensionless pressure p = P·2<r>/k (the paper's p)"),
            ("tau", "dimensionless deviatoric stress Q_d(sigma)·2<r>/k, signed as the paper's Q_d"),
            ("tau_over_p", "stress ratio tau/p (NULL where p = 0)"),
            ("c_star", "corrected coordination number C* = M4/N4 (NULL without non-rattlers)"),
            ("f_nr", "fraction of non-rattlers N4/N (particles with at least 4 contacts)"),
            ("c", "coordination number of the non-rattlers' contacts per particle, C = M4/N"),
            ("fv", "isotropic fabric tr(F)"),
            ("fd", "deviatoric fabric, signed as the paper's Q_d"),
            ("ke_per_particle", "kinetic energy per particle"),
        ]);
    // A frictional series (and only one: the paper's tables keep their columns).
    if rows.iter().all(|r| r.sliding.is_some()) && !rows.is_empty() {
        t = t
            .f64(
                "sliding",
                "1",
                rows.iter().map(|r| r.sliding.expect("checked")).collect(),
            )
            .describe(&[(
                "sliding",
                &format!(
                    "fraction of contacts sliding: tangential force at {} of the Coulomb cap mu·|f_n| or more (NULL without contacts; frictional materials only)",
                    crate::dem::friction::AT_CAP
                ),
            ), (
                "c_star",
                "corrected coordination number C* = M4/N4 over the force-carrying backbone: the particles left after removing, until none is, those whose contacts with the rest cannot balance force and torque inside their Coulomb cones (measure::coordination::balanced; NULL without a backbone)",
            ), (
                "f_nr",
                "fraction of the particles in the force-carrying backbone N4/N (see c_star)",
            ), (
                "c",
                "the backbone's contacts among itself per particle, C = M4/N (see c_star)",
            )]);
    }
    if rows.iter().all(|r| r.xi.is_some()) && !rows.is_empty() {
        for (a, name) in ["xi_x", "xi_y", "xi_z"].iter().enumerate() {
            t = t.f64(
                name,
                "1",
                rows.iter().map(|r| r.xi.expect("checked")[a]).collect(),
            );
        }
        t = t
            .str(
                "class",
                rows.iter()
                    .map(|r| r.class.clone().unwrap_or_default())
                    .collect(),
            )
            .describe(&[
                (
                    "xi_x",
                    "extent of the largest strong-force cluster along x over L_x",
                ),
                (
                    "xi_y",
                    "extent of the largest strong-force cluster along y over L_y",
                ),
                (
                    "xi_z",
                    "extent of the largest strong-force cluster along z over L_z",
                ),
                (
                    "class",
                    "how the strong-force network wraps the box (NULL: not measured)",
                ),
            ]);
    }
    t
}

/// Writes a state exactly (`NAME.json`, the engine's full state) and readably
/// (`NAME_particles.parquet`, in particle-id order).
pub(super) fn write_state(ctx: &mut Ctx, name: &str, s: &State) -> Result<(), StageError> {
    let v: Value = serde_json::from_str(&s.to_json()).expect("state JSON");
    ctx.write_json(name, &v)?;
    let mut order: Vec<usize> = (0..s.len()).collect();
    order.sort_unstable_by_key(|&k| s.id[k]);
    let pick = |f: &dyn Fn(usize) -> f64| order.iter().map(|&k| f(k)).collect::<Vec<f64>>();
    let t = Table::new()
        .u64("id", "1", order.iter().map(|&k| s.id[k] as u64).collect())
        .f64("x", "m", pick(&|k| s.pos[k][0]))
        .f64("y", "m", pick(&|k| s.pos[k][1]))
        .f64("z", "m", pick(&|k| s.pos[k][2]))
        .f64("radius", "m", pick(&|k| s.pos[k][3]))
        .f64("vx", "m/s", pick(&|k| s.vel[k][0]))
        .f64("vy", "m/s", pick(&|k| s.vel[k][1]))
        .f64("vz", "m/s", pick(&|k| s.vel[k][2]))
        .describe(&[
            ("id", "particle id (stable through every stage)"),
            ("x", "position, wrapped into the box [0, L_x)"),
            ("radius", "particle radius"),
            ("vx", "velocity relative to the box's affine flow"),
        ])
        .meta("state.box", box_json(s))
        .meta("state.step", s.step.to_string())
        .meta("state.time", format!("{:e}", s.time));
    ctx.write_table(&format!("{name}_particles"), &t)
}

/// The periodic box as a reader of the particle table needs it: edge lengths (m), the
/// box's strain rate and the volume fraction.
fn box_json(s: &State) -> String {
    serde_json::json!({
        "lx": s.pbox.l[0], "ly": s.pbox.l[1], "lz": s.pbox.l[2],
        "origin": [0.0, 0.0, 0.0],
        "strain_rate": s.strain_rate,
        "phi": s.volume_fraction(),
    })
    .to_string()
}

pub(super) fn read_state(ctx: &Ctx, input: &str, name: &str) -> Result<State, StageError> {
    let v = ctx.input_json(input, name)?;
    serde_json::from_value(v).map_err(|e| StageError::Input(format!("state '{name}': {e}")))
}

/// Progress a stage can resume from.
#[derive(Serialize, Deserialize)]
pub(super) struct Progress<X> {
    phase: u64,
    state: State,
    samples: Vec<Sample>,
    extra: X,
}

/// Drives one stage's legs with sampling and checkpoints.
pub(super) struct Runner<'c, 'a, X: Serialize + serde::de::DeserializeOwned> {
    pub(super) ctx: &'c mut Ctx<'a>,
    /// Phases of the stage, for progress reports.
    pub(super) phases: u64,
    last_progress: Instant,
    last: Instant,
    interval: Duration,
    pub(super) phase: u64,
    pub(super) samples: Vec<Sample>,
    pub(super) extra: X,
}

impl<'c, 'a, X: Serialize + serde::de::DeserializeOwned> Runner<'c, 'a, X> {
    /// Resumes from the checkpoint if there is one, else starts with `fresh()`.
    pub(super) fn start(
        ctx: &'c mut Ctx<'a>,
        cfg: &EngineConfig,
        fresh: impl FnOnce(&Ctx) -> Result<(State, X), StageError>,
    ) -> Result<(Runner<'c, 'a, X>, Engine), StageError> {
        let resumed = ctx
            .checkpoint()
            .map(|b| serde_json::from_slice::<Progress<X>>(b).map_err(|e| e.to_string()));
        let (phase, state, samples, extra) = match resumed {
            Some(Ok(p)) => (p.phase, p.state, p.samples, p.extra),
            other => {
                if let Some(Err(why)) = other {
                    ctx.discard_checkpoint(&why);
                }
                let (s, x) = fresh(ctx)?;
                (0, s, Vec::new(), x)
            }
        };
        let engine = Engine::new(state, cfg.clone()).map_err(engine_err)?;
        Ok((
            Runner {
                ctx,
                phases: 1,
                last_progress: Instant::now(),
                last: Instant::now(),
                interval: checkpoint_interval(),
                phase,
                samples,
                extra,
            },
            engine,
        ))
    }

    pub(super) fn save(&mut self, e: &Engine) -> Result<(), StageError> {
        let bytes = serde_json::to_vec(&Progress {
            phase: self.phase,
            state: e.state().clone(),
            samples: self.samples.clone(),
            extra: &self.extra,
        })
        .expect("progress serialises");
        self.ctx.save_checkpoint(&bytes, (self.phase, 0))?;
        self.last = Instant::now();
        Ok(())
    }

    /// After a leg step: checkpoint when due, stop when asked.
    pub(super) fn tick(&mut self, e: &Engine) -> Result<Flow, StageError> {
        if self.last_progress.elapsed() >= Duration::from_millis(200) {
            let within = e
                .state()
                .leg
                .as_ref()
                .map_or(0, |l| (1000.0 * l.fraction()) as u64);
            self.ctx
                .progress(self.phase * 1000 + within, self.phases.max(1) * 1000);
            self.last_progress = Instant::now();
        }
        // After a leg's last step the state no longer holds the leg while the phase is not
        // yet advanced: a checkpoint there would start the finished leg anew on resume. The
        // phase's end (`next_phase`) saves instead, and a stop waits for the next leg.
        let at_leg_end = e.state().leg.is_none();
        let stop = self.ctx.should_stop() && !at_leg_end;
        if !at_leg_end && (stop || self.last.elapsed() >= self.interval) {
            self.save(e)?;
        }
        Ok(if stop { Flow::Stop } else { Flow::Continue })
    }

    /// A hook that only reports progress (the current phase, at its end): for work between
    /// legs that is not checkpointed, such as a shear's saturation relaxation of a copy, so
    /// the progress line keeps its beat through it.
    pub(super) fn heartbeat(
        &mut self,
    ) -> impl FnMut(&mut Engine) -> Result<Flow, EngineError> + use<'_, 'c, 'a, X> {
        let (at, of) = (self.phase * 1000 + 999, self.phases.max(1) * 1000);
        move |_: &mut Engine| {
            if self.last_progress.elapsed() >= Duration::from_millis(200) {
                self.ctx.progress(at, of);
                self.last_progress = Instant::now();
            }
            Ok(Flow::Continue)
        }
    }

    /// Ends a phase: the next one starts from a checkpoint.
    pub(super) fn next_phase(&mut self, e: &Engine) -> Result<(), StageError> {
        self.phase += 1;
        if self.last.elapsed() >= self.interval {
            self.save(e)?;
        }
        Ok(())
    }
}

/// Runs one leg: `drive` gets a sampler whose hook calls `each` after every step. `each`
/// records into the samples and the stage's extra progress, both of which checkpoints hold.
pub(super) fn leg<X: Serialize + serde::de::DeserializeOwned>(
    run: &mut Runner<'_, '_, X>,
    e: &mut Engine,
    mut each: impl FnMut(&mut Engine, &mut Vec<Sample>, &mut X) -> Result<(), EngineError>,
    drive: impl FnOnce(&mut Engine, &mut Sampler) -> Result<crate::dem::drive::LegReport, EngineError>,
) -> Result<crate::dem::drive::LegReport, StageError> {
    let mut failure: Option<StageError> = None;
    let mut hook = |e: &mut Engine| -> Result<Flow, EngineError> {
        each(e, &mut run.samples, &mut run.extra)?;
        match run.tick(e) {
            Ok(f) => Ok(f),
            Err(err) => {
                failure = Some(err);
                Ok(Flow::Stop)
            }
        }
    };
    let report = drive(e, &mut Sampler::every(1, &mut hook)).map_err(engine_err)?;
    if let Some(f) = failure {
        return Err(f);
    }
    if !report.completed {
        return Err(StageError::Interrupted);
    }
    Ok(report)
}

pub(super) fn cosine() -> Profile {
    Profile::Cosine
}
