//! Drives: isotropic strain to a target volume fraction, isochoric pure shear to a target
//! ε_d, relaxation at fixed box. Each runs as a *leg* whose progress lives in the state, so
//! a run stopped inside a leg (a checkpoint) continues it exactly.
//!
//! Box lengths during a leg follow L_a(t) = O_a·exp(dir_a·e(t)) from the leg's origin O,
//! with e(t) = e₀ + (e₁ − e₀)·g(t/T) and g the rate profile. Lengths are computed from the
//! origin at every step (never accumulated), so a leg ends exactly on its target and an
//! isochoric leg keeps L_x·L_y = O_x·O_y to round-off however long it runs.

use serde::{Deserialize, Serialize};

use super::law::{Profile, Reading};
use super::{Engine, EngineError};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LegKind {
    Isotropic {
        phi: f64,
    },
    Shear {
        eps_d: f64,
    },
    Relax {
        ke_per_particle: f64,
        max_steps: u64,
        check_every: u64,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Leg {
    pub kind: LegKind,
    pub profile: Profile,
    /// Peak true strain rate of the leg [1/s] (per axis for isotropic; ε̇ of ±ε̇(−1, 1, 0)
    /// for shear).
    pub rate: f64,
    pub origin: [f64; 3],
    pub dir: [f64; 3],
    pub e0: f64,
    pub e1: f64,
    /// Steps of the leg (for a state-controlled law: the most it can take, at its floor).
    pub steps: u64,
    pub done: u64,
    /// A state-controlled leg's strain so far and its current rate [1/s] (the law's memory,
    /// so that a resumed leg continues exactly). Zero, and not written, for a profile in
    /// time: states saved inside such legs keep their bytes.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub e_now: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub rate_now: f64,
    /// A quasi-static leg's increments whose minimisation stopped at `max_iter`.
    #[serde(default, skip_serializing_if = "is_zero_u64")]
    pub unconverged: u64,
}

fn is_zero_u64(x: &u64) -> bool {
    *x == 0
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Leg {
    fn lengths_at_strain(&self, e: f64) -> [f64; 3] {
        std::array::from_fn(|a| {
            if self.dir[a] == 0.0 {
                self.origin[a]
            } else {
                self.origin[a] * (self.dir[a] * e).exp()
            }
        })
    }

    fn lengths_at(&self, k: u64) -> [f64; 3] {
        let e = if k >= self.steps {
            self.e1
        } else {
            self.e0 + (self.e1 - self.e0) * self.profile.g(k as f64 / self.steps as f64)
        };
        self.lengths_at_strain(e)
    }

    /// The fraction of the leg done (by strain for a state-controlled law).
    pub fn fraction(&self) -> f64 {
        if self.profile.follows_state() && self.e1 != self.e0 {
            ((self.e_now - self.e0) / (self.e1 - self.e0)).clamp(0.0, 1.0)
        } else {
            self.done as f64 / self.steps.max(1) as f64
        }
    }
}

/// What the sampling hook tells the drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// Stop after this step; the leg stays in the state and a later call resumes it.
    Stop,
}

/// A sampling hook: sees the engine after a step, says whether to go on.
pub type Hook<'a> = dyn FnMut(&mut Engine) -> Result<Flow, EngineError> + 'a;

/// Sampling: `hook` is called after every `every`-th step of the leg and after its last.
pub struct Sampler<'a> {
    pub every: u64,
    pub hook: Option<&'a mut Hook<'a>>,
}

impl<'a> Sampler<'a> {
    /// A sampler that never looks.
    pub fn none() -> Sampler<'static> {
        Sampler {
            every: u64::MAX,
            hook: None,
        }
    }

    pub fn every(every: u64, hook: &'a mut Hook<'a>) -> Sampler<'a> {
        Sampler {
            every: every.max(1),
            hook: Some(hook),
        }
    }

    fn call(&mut self, e: &mut Engine) -> Result<Flow, EngineError> {
        match self.hook.as_mut() {
            Some(h) => h(e),
            None => Ok(Flow::Continue),
        }
    }
}

/// How a leg ended.
#[derive(Clone, Debug, PartialEq)]
pub struct LegReport {
    pub steps: u64,
    /// The leg reached its end (target strain, or relaxation converged or gave up).
    pub completed: bool,
    /// Relaxation only: whether the kinetic-energy criterion was met.
    pub converged: Option<bool>,
    pub ke_per_particle: f64,
}

fn check_rate(rate: f64) -> Result<(), EngineError> {
    if rate.is_finite() && rate > 0.0 {
        Ok(())
    } else {
        Err(EngineError::Input(format!(
            "strain rate {rate} must be finite and positive"
        )))
    }
}

impl Engine {
    /// Isotropic strain to volume fraction `phi` at peak per-axis true strain rate `rate`.
    pub fn isotropic_to(
        &mut self,
        phi: f64,
        rate: f64,
        profile: Profile,
        sampler: &mut Sampler,
    ) -> Result<LegReport, EngineError> {
        if !(phi.is_finite() && phi > 0.0 && phi < 1.0) {
            return Err(EngineError::Input(format!(
                "target volume fraction φ = {phi} must lie in (0, 1)"
            )));
        }
        check_rate(rate)?;
        profile.check().map_err(EngineError::Input)?;
        let kind = LegKind::Isotropic { phi };
        if !self.resumes(&kind, profile, rate) {
            let e1 = (self.s.volume_fraction() / phi).ln() / 3.0;
            self.s.leg = Some(self.new_leg(kind, profile, rate, self.s.pbox.l, [1.0; 3], 0.0, e1));
        }
        self.run_leg(sampler)
    }

    /// Isochoric pure shear with strain rate ±rate·(−1, 1, 0) (compression positive) to
    /// deviatoric strain `eps_d` measured since [`Engine::begin_shear`]; the sign of the
    /// change decides loading (x extends, y compresses) or reversal.
    pub fn shear_to(
        &mut self,
        eps_d: f64,
        rate: f64,
        profile: Profile,
        sampler: &mut Sampler,
    ) -> Result<LegReport, EngineError> {
        if !eps_d.is_finite() || eps_d.abs() > 5.0 {
            return Err(EngineError::Input(format!(
                "target shear strain ε_d = {eps_d} must be finite and within ±5"
            )));
        }
        check_rate(rate)?;
        profile.check().map_err(EngineError::Input)?;
        let kind = LegKind::Shear { eps_d };
        if !self.resumes(&kind, profile, rate) {
            let o = self.s.shear_origin;
            let origin = [o[0], o[1], self.s.pbox.l[2]];
            let e0 = (self.s.pbox.l[0] / o[0]).ln();
            let e1 = eps_d / 3f64.sqrt();
            self.s.leg = Some(self.new_leg(kind, profile, rate, origin, [1.0, -1.0, 0.0], e0, e1));
        }
        self.run_leg(sampler)
    }

    /// Fixed box until the kinetic energy per particle is below `ke_per_particle` [J]
    /// (checked every `check_every` steps), or `max_steps` have passed: then the report
    /// says it did not converge.
    pub fn relax(
        &mut self,
        ke_per_particle: f64,
        max_steps: u64,
        check_every: u64,
        sampler: &mut Sampler,
    ) -> Result<LegReport, EngineError> {
        if !(ke_per_particle.is_finite() && ke_per_particle > 0.0) || check_every == 0 {
            return Err(EngineError::Input(format!(
                "relaxation threshold {ke_per_particle} J must be positive and check_every \
                 ({check_every}) at least 1"
            )));
        }
        let kind = LegKind::Relax {
            ke_per_particle,
            max_steps,
            check_every,
        };
        if !self.resumes(&kind, Profile::Constant, 0.0) {
            let l = self.s.pbox.l;
            let mut leg = self.new_leg(kind, Profile::Constant, 0.0, l, [0.0; 3], 0.0, 0.0);
            leg.steps = max_steps;
            self.s.leg = Some(leg);
        }
        self.run_leg(sampler)
    }

    /// A quasi-static leg: each increment an affine jump and a minimisation, the hook called
    /// after every one (the state is then at rest, and a checkpoint taken there resumes
    /// exactly: FIRE starts afresh in each increment).
    fn run_quasistatic(
        &mut self,
        mut leg: Leg,
        fire: &super::fire::Fire,
        sampler: &mut Sampler,
    ) -> Result<LegReport, EngineError> {
        let n = self.s.len() as f64;
        let start = self.s.step;
        while leg.done < leg.steps {
            let next = leg.lengths_at(leg.done + 1);
            self.affine_jump(next)?;
            let m = self.minimise(fire)?;
            leg.done += 1;
            if !m.converged {
                leg.unconverged += 1;
            }
            let finished = leg.done == leg.steps;
            self.s.leg = (!finished).then(|| leg.clone());
            let flow = sampler.call(self)?;
            if finished || flow == Flow::Stop {
                return Ok(LegReport {
                    steps: self.s.step - start,
                    completed: finished,
                    converged: None,
                    ke_per_particle: self.kinetic_energy() / n,
                });
            }
        }
        self.s.leg = None;
        Ok(LegReport {
            steps: 0,
            completed: true,
            converged: None,
            ke_per_particle: self.kinetic_energy() / n,
        })
    }

    fn resumes(&self, kind: &LegKind, profile: Profile, rate: f64) -> bool {
        matches!(&self.s.leg, Some(l) if &l.kind == kind && l.profile == profile && l.rate == rate)
    }

    #[allow(clippy::too_many_arguments)]
    fn new_leg(
        &self,
        kind: LegKind,
        profile: Profile,
        rate: f64,
        origin: [f64; 3],
        dir: [f64; 3],
        e0: f64,
        e1: f64,
    ) -> Leg {
        let t_c = self.s.material.contact_time();
        let steps = if let Some(k) = profile.increments(e1 - e0) {
            k
        } else if rate > 0.0 {
            (profile.duration((e1 - e0).abs(), rate, t_c) / self.dt)
                .ceil()
                .max(1.0) as u64
        } else {
            0
        };
        Leg {
            kind,
            profile,
            rate,
            origin,
            dir,
            e0,
            e1,
            steps,
            done: 0,
            e_now: if profile.follows_state() { e0 } else { 0.0 },
            rate_now: 0.0,
            unconverged: 0,
        }
    }

    /// The box lengths after the next step of `leg`: from the profile, or, for a law that
    /// follows the state, one step at the law's rate (re-evaluated every `every` steps), the
    /// last step landing exactly on the leg's end.
    fn next_lengths(&mut self, leg: &mut Leg) -> Result<[f64; 3], EngineError> {
        let (floor_tc, every) = match leg.profile {
            Profile::Constant | Profile::Cosine | Profile::Quasistatic { .. } => {
                return Ok(leg.lengths_at(leg.done + 1))
            }
            Profile::Inertial {
                floor_tc, every, ..
            }
            | Profile::Agitation {
                floor_tc, every, ..
            } => (floor_tc, every),
        };
        let t_c = self.s.material.contact_time();
        let (floor, ceiling) = ((floor_tc / t_c).min(leg.rate), leg.rate);
        if leg.done % every == 0 || leg.rate_now == 0.0 {
            let (pressure, elastic) = self.pressure_and_elastic()?;
            let reading = Reading {
                pressure,
                elastic,
                kinetic: self.kinetic_energy(),
            };
            let prev = if leg.rate_now > 0.0 {
                leg.rate_now
            } else {
                floor
            };
            let wanted = leg.profile.wanted(prev, &reading, &self.s.material);
            leg.rate_now = wanted.clamp(floor, ceiling);
        }
        let step = leg.rate_now * self.dt;
        let left = leg.e1 - leg.e_now;
        leg.e_now = if left.abs() <= step {
            leg.e1
        } else {
            leg.e_now + step.copysign(left)
        };
        Ok(leg.lengths_at_strain(leg.e_now))
    }

    /// The contact pressure P = Σ_c f_c·|l_c| / 3V [Pa] and elastic energy Σ_c ½kδ² [J] of
    /// the current state (summed in the contacts' fixed order).
    fn pressure_and_elastic(&mut self) -> Result<(f64, f64), EngineError> {
        let contacts = self.contacts()?;
        let (m, pos) = (&self.s.material, &self.s.pos);
        let (mut w, mut el) = (0.0, 0.0);
        for c in &contacts {
            w += c.fnorm * super::pbox::norm2(c.branch).sqrt();
            el += super::contact::elastic_energy(m, pos[c.i][3], pos[c.j][3], c.overlap);
        }
        Ok((w / (3.0 * self.s.pbox.volume()), el))
    }

    fn run_leg(&mut self, sampler: &mut Sampler) -> Result<LegReport, EngineError> {
        let n = self.s.len() as f64;
        let mut leg = self.s.leg.clone().expect("a leg was just set");
        if let Profile::Quasistatic {
            ftol,
            p_floor,
            max_iter,
            dt_max_over_tc,
            ..
        } = leg.profile
        {
            let m = &self.s.material;
            let fire = super::fire::Fire {
                ftol,
                f_floor: super::fire::floor_force(m, p_floor),
                max_iter,
                dt_max: dt_max_over_tc * self.s.material.contact_time(),
            };
            return self.run_quasistatic(leg, &fire, sampler);
        }
        let relax = match leg.kind {
            LegKind::Relax {
                ke_per_particle,
                check_every,
                ..
            } => Some((ke_per_particle, check_every)),
            _ => None,
        };
        if let Some((threshold, _)) = relax {
            if leg.done == 0 && self.kinetic_energy() / n < threshold {
                self.s.leg = None;
                return Ok(LegReport {
                    steps: 0,
                    completed: true,
                    converged: Some(true),
                    ke_per_particle: self.kinetic_energy() / n,
                });
            }
        }
        let start = leg.done;
        let by_strain = leg.profile.follows_state();
        while leg.done < leg.steps || (by_strain && leg.e_now != leg.e1) {
            // Every way out of the loop writes the springs the lazy steps left behind.
            if let Err(e) = self
                .next_lengths(&mut leg)
                .and_then(|next| self.step_lazy(next))
            {
                self.sync_springs();
                return Err(e);
            }
            leg.done += 1;
            self.s.leg = Some(leg.clone());
            let mut finished = if by_strain {
                leg.e_now == leg.e1
            } else {
                leg.done == leg.steps
            };
            let mut converged = None;
            if let Some((threshold, check_every)) = relax {
                if leg.done % check_every == 0 || finished {
                    let ok = self.kinetic_energy() / n < threshold;
                    if ok || finished {
                        finished = true;
                        converged = Some(ok);
                    }
                }
            }
            if finished {
                self.s.leg = None;
            }
            if finished || leg.done % sampler.every == 0 {
                // The hook reads the state (a sample, a checkpoint): its springs too.
                self.sync_springs();
                let flow = sampler.call(self)?;
                if finished {
                    return Ok(LegReport {
                        steps: leg.done - start,
                        completed: true,
                        converged,
                        ke_per_particle: self.kinetic_energy() / n,
                    });
                }
                if flow == Flow::Stop {
                    return Ok(LegReport {
                        steps: leg.done - start,
                        completed: false,
                        converged: None,
                        ke_per_particle: self.kinetic_energy() / n,
                    });
                }
            }
        }
        // A relaxation with max_steps = 0, or a leg resumed after its end.
        self.s.leg = None;
        Ok(LegReport {
            steps: leg.done - start,
            completed: true,
            converged: relax.map(|(t, _)| self.kinetic_energy() / n < t),
            ke_per_particle: self.kinetic_energy() / n,
        })
    }
}
