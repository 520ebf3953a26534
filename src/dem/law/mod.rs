//! The rate laws of a leg, in one place: what a leg's strain rate follows (a profile in
//! time, a law of the state, or no rate at all), the parameters each law takes and why they
//! are refused, and the rate a state-controlled law asks for ([`Profile::wanted`]). The
//! engine's leg machinery (`drive`) applies it. Beside it, in this folder and in no stage's
//! code closure (no engine file names them): what a law costs in the plan
//! ([`cost`]), the same scene with every law at its floor ([`floor`]), and its words for the
//! report ([`words`]).

pub mod cost;
pub mod floor;
pub mod words;

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::material::Material;

/// How a leg's strain rate is chosen: a fixed profile in time at the leg's rate, or a law
/// that follows the packing's state, with the leg's rate as its ceiling.
///
/// In a pipeline file: `profile = "cosine"`, or
/// `profile = { inertial = { i = 1e-3, floor_tc = 1e-5 } }`, or
/// `profile = { agitation = { ratio = 1e-3, floor_tc = 1e-5 } }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Profile {
    /// Constant true strain rate.
    Constant,
    /// e(t) follows (1 − cos πt/T)/2: zero rate at both ends, the peak rate mid-leg.
    Cosine,
    /// Quasi-static by the inertial number (GDR MiDi 2004; da Cruz et al. 2005): the rate
    /// that keeps I = ε̇·d·√(ρ/P) at `i` for the momentary contact pressure P, with d the
    /// mean diameter 2⟨r⟩ and ε̇ the leg's rate (per axis for isotropic legs, ė of
    /// ±ė(−1, 1, 0) for shear), within [floor, the leg's rate]. Where P = 0 (below jamming,
    /// where I is undefined) the floor rules.
    Inertial {
        i: f64,
        /// The slowest rate, ε̇·t_c.
        floor_tc: f64,
        /// Steps between two evaluations of the law (the rate is held in between).
        #[serde(default = "law_every")]
        every: u64,
        /// The most the rate may grow per evaluation (a factor > 1): the leg then starts
        /// from its floor (its first evaluation gives at most growth × floor) and speeds up
        /// only as fast as this allows, while it still drops at once to what the pressure
        /// asks for. A shear reversal is a new leg, so it starts from the floor again
        /// although the packing is still jammed when it turns. None: the law's rate from the
        /// first evaluation on (the leg starts where I puts it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        growth: Option<f64>,
    },
    /// Slow while agitated: the rate is multiplied by √(ratio / R), within [½, 2] per
    /// evaluation, where R = E_kin/E_el is the kinetic energy (relative to the affine flow)
    /// over the elastic energy of the contacts, then kept within [floor, the leg's rate]. A
    /// packing that relaxes faster than it is deformed (R ≪ ratio) speeds up; an agitated
    /// one, or one without contacts (R = ∞), slows down. Each leg starts at the floor.
    Agitation {
        ratio: f64,
        floor_tc: f64,
        #[serde(default = "law_every")]
        every: u64,
    },
    /// Athermal quasi-static (AQS): no rate at all. The strain goes in increments of `step`
    /// (true strain per axis for isotropic legs, e of ±e(−1, 1, 0) for shear), each an
    /// affine remap of the box and the positions from rest, then a FIRE minimisation
    /// (Bitzek et al. 2006) until the largest net force on a particle is below `ftol`
    /// times the mean contact force or, where the contacts carry less, times the force of
    /// a pressure `p_floor` (in units of k/2⟨r⟩), or `max_iter` iterations (see
    /// [`super::fire`]). The leg's rate is not used. Each FIRE iteration is one engine step:
    /// the work counts them.
    Quasistatic {
        step: f64,
        ftol: f64,
        #[serde(default = "fire_p_floor")]
        p_floor: f64,
        #[serde(default = "fire_max_iter")]
        max_iter: u64,
        /// FIRE's largest time step over t_c (it starts from the material's dt).
        #[serde(default = "fire_dt_max")]
        dt_max_over_tc: f64,
    },
}

fn fire_max_iter() -> u64 {
    super::fire::MAX_ITER
}

fn fire_p_floor() -> f64 {
    super::fire::P_FLOOR
}

fn fire_dt_max() -> f64 {
    super::fire::DT_MAX_OVER_TC
}

fn law_every() -> u64 {
    50
}

impl Profile {
    pub(super) fn g(self, u: f64) -> f64 {
        match self {
            Profile::Cosine => 0.5 * (1.0 - (PI * u).cos()),
            _ => u,
        }
    }

    /// Leg duration for a strain |Δe| at peak rate `rate` (for a state-controlled law: at
    /// its floor, the longest it can take).
    pub(super) fn duration(self, de: f64, rate: f64, t_c: f64) -> f64 {
        match self {
            Profile::Constant | Profile::Quasistatic { .. } => de / rate,
            Profile::Cosine => PI * de / (2.0 * rate),
            Profile::Inertial { floor_tc, .. } | Profile::Agitation { floor_tc, .. } => {
                de / (floor_tc / t_c).min(rate)
            }
        }
    }

    /// Whether the rate follows the state (the leg then advances by strain, not by time).
    pub fn follows_state(self) -> bool {
        matches!(self, Profile::Inertial { .. } | Profile::Agitation { .. })
    }

    /// The law's parameters, refused with the reason when they cannot work.
    pub fn check(self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v} must be finite and positive"))
            }
        };
        match self {
            Profile::Constant | Profile::Cosine => Ok(()),
            Profile::Inertial {
                i,
                floor_tc,
                every,
                growth,
            } => {
                positive("profile.inertial.i", i)?;
                positive("profile.inertial.floor_tc", floor_tc)?;
                if every == 0 {
                    return Err("profile.inertial.every must be at least 1".into());
                }
                match growth {
                    Some(g) if !(g.is_finite() && g > 1.0) => Err(format!(
                        "profile.inertial.growth = {g} must be a finite factor above 1 (the \
                         most the rate may grow per evaluation)"
                    )),
                    _ => Ok(()),
                }
            }
            Profile::Agitation {
                ratio,
                floor_tc,
                every,
            } => {
                positive("profile.agitation.ratio", ratio)?;
                positive("profile.agitation.floor_tc", floor_tc)?;
                if every == 0 {
                    return Err("profile.agitation.every must be at least 1".into());
                }
                Ok(())
            }
            Profile::Quasistatic {
                step,
                ftol,
                p_floor,
                max_iter,
                dt_max_over_tc,
            } => {
                positive("profile.quasistatic.step", step)?;
                positive("profile.quasistatic.ftol", ftol)?;
                positive("profile.quasistatic.p_floor", p_floor)?;
                positive("profile.quasistatic.dt_max_over_tc", dt_max_over_tc)?;
                if step > 0.01 {
                    return Err(format!(
                        "profile.quasistatic.step = {step} is a strain increment: above 0.01 \
                         the affine remap alone would crush the contacts"
                    ));
                }
                if max_iter == 0 {
                    return Err("profile.quasistatic.max_iter must be at least 1".into());
                }
                Ok(())
            }
        }
    }

    /// The number of increments of a quasi-static leg over strain `de`.
    pub(super) fn increments(self, de: f64) -> Option<u64> {
        match self {
            Profile::Quasistatic { step, .. } => Some((de.abs() / step).ceil().max(1.0) as u64),
            _ => None,
        }
    }
}

/// What a state-controlled law reads of the state at an evaluation.
pub struct Reading {
    /// The contact pressure P = Σ_c f_c·|l_c| / 3V [Pa].
    pub pressure: f64,
    /// The contacts' elastic energy [J].
    pub elastic: f64,
    /// The kinetic energy relative to the affine flow [J].
    pub kinetic: f64,
}

impl Profile {
    /// The rate [1/s] a state-controlled law asks for at an evaluation, given the rate it
    /// held until now (`prev`: the floor at a leg's start); the leg then keeps it within
    /// [floor, the leg's rate]. A profile in time asks for nothing: `prev` comes back.
    pub fn wanted(self, prev: f64, r: &Reading, m: &Material) -> f64 {
        match self {
            Profile::Inertial { i, growth, .. } => {
                let by_i = if r.pressure > 0.0 {
                    i * (r.pressure / m.rho).sqrt() / (2.0 * m.r_mean)
                } else {
                    0.0
                };
                growth.map_or(by_i, |g| by_i.min(prev * g))
            }
            Profile::Agitation { ratio, .. } => {
                let ke_over_el = r.kinetic / r.elastic;
                let factor = if ke_over_el.is_finite() && ke_over_el > 0.0 {
                    (ratio / ke_over_el).sqrt().clamp(0.5, 2.0)
                } else if ke_over_el == 0.0 {
                    2.0
                } else {
                    0.5
                };
                prev * factor
            }
            Profile::Constant | Profile::Cosine | Profile::Quasistatic { .. } => prev,
        }
    }
}

impl std::str::FromStr for Profile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "constant" => Ok(Profile::Constant),
            "cosine" => Ok(Profile::Cosine),
            _ => Err(format!(
                "unknown rate profile '{s}' (expected constant or cosine; the state-controlled \
                 laws take parameters: {{ inertial = {{ i, floor_tc }} }} or \
                 {{ agitation = {{ ratio, floor_tc }} }}; the rate-free one: \
                 {{ quasistatic = {{ step, ftol }} }})"
            )),
        }
    }
}
