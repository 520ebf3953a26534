//! The rate-free protocol's two moves: an affine jump of the box and the positions from rest,
//! and FIRE (Bitzek, Koskinen, Gähler, Moseler & Gumbsch, PRL 97, 170201, 2006) to the
//! nearest mechanical equilibrium.
//!
//! FIRE runs on the engine's own velocity-Verlet step (contact forces with their dashpots and
//! the background damping: both only take energy out, and both vanish as v → 0), with the
//! original paper's constants. Its time step grows from the material's dt to `dt_max` while
//! the power F·v stays positive and halves when it turns negative (then the velocities are
//! zeroed). Every sum runs over the particles in storage order on one thread, so a
//! minimisation gives the same bits on any number of threads.

use super::{pbox, Engine, EngineError};

/// Bitzek et al.'s constants: N_min, f_inc, f_dec, α_start, f_α.
const N_MIN: u64 = 5;
const F_INC: f64 = 1.1;
const F_DEC: f64 = 0.5;
const ALPHA_START: f64 = 0.1;
const F_ALPHA: f64 = 0.99;

/// Defaults of a quasi-static profile: the most iterations of one increment, and FIRE's
/// largest time step over t_c (LAMMPS's `min_modify dtmax` default is ten MD steps: t_c/5 at
/// our default dt; half of that keeps a step well inside the stability limit of the stiffest
/// mode of a contact network, ~0.26 t_c at six contacts).
pub const MAX_ITER: u64 = 20_000;
pub const DT_MAX_OVER_TC: f64 = 0.1;
/// Below this pressure (in units of k/2⟨r⟩) the tolerance is absolute: the relative one
/// would chase the vanishing forces of a state losing its last contacts, where a floppy
/// packing minimises slowest; it lies far below the pressures the φ_J fit reads.
pub const P_FLOOR: f64 = 1e-6;

/// The contact force of a packing at pressure `p` (units of k/2⟨r⟩): P·(2⟨r⟩)², so that
/// p = 10⁻⁶ is f = 10⁻⁶·k·2⟨r⟩ [N].
pub fn floor_force(m: &crate::material::Material, p: f64) -> f64 {
    p * m.stiffness() * 2.0 * m.r_mean
}

/// One minimisation's settings.
#[derive(Clone, Copy, Debug)]
pub struct Fire {
    /// Converged when max_i |F_i| ≤ ftol · max(⟨f_n⟩, f_floor), ⟨f_n⟩ the mean contact
    /// force of the state checked.
    pub ftol: f64,
    /// [N].
    pub f_floor: f64,
    pub max_iter: u64,
    /// [s].
    pub dt_max: f64,
}

/// How a minimisation ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimised {
    pub iterations: u64,
    pub converged: bool,
    /// max_i |F_i| / max(⟨f_n⟩, f_floor) at the end (0 without contacts).
    pub residual: f64,
}

impl Engine {
    /// The box to `next_l` in no time: positions remapped affinely, every particle at rest,
    /// forces recomputed at the new positions.
    pub fn affine_jump(&mut self, next_l: [f64; 3]) -> Result<(), EngineError> {
        if self.s.material.friction.is_some() {
            return Err(EngineError::Input(
                "the quasi-static protocol (FIRE) is frictionless only: a frictional \
                 material's springs need a rate (give the leg a profile in time or a law)"
                    .into(),
            ));
        }
        let new = pbox::PeriodicBox { l: next_l };
        let scale: [f64; 3] = std::array::from_fn(|a| new.l[a] / self.s.pbox.l[a]);
        for p in &mut self.s.pos {
            for a in 0..3 {
                p[a] *= scale[a];
            }
            new.wrap(p);
        }
        self.s.pbox = new;
        self.s.strain_rate = [0.0; 3];
        self.rest();
        // The peculiar displacement since the build scales with the box (the drift pass's
        // bound with no move); the list's own check adds the box strain since the build.
        let grow = scale.iter().fold(1.0f64, |m, &s| m.max(s));
        self.d_bound *= grow * (1.0 + 1e-12);
        self.set_margin(0.0);
        if self
            .nl
            .needs_rebuild_given(self.d_bound * self.d_bound, &self.s.pbox, self.margin)
        {
            self.build_list()?;
        }
        self.forces(false)
    }

    /// Every velocity and predicted velocity zero.
    fn rest(&mut self) {
        self.s.vel.iter_mut().for_each(|v| *v = [0.0; 3]);
        self.vest.iter_mut().for_each(|v| *v = [0.0; 4]);
    }

    /// max_i |m_i a_i| (storage order).
    fn largest_force(&self) -> f64 {
        self.s
            .acc
            .iter()
            .zip(&self.s.mass)
            .map(|(a, m)| m * pbox::norm2(*a).sqrt())
            .fold(0.0, f64::max)
    }

    /// FIRE at fixed box from rest to max|F| ≤ ftol·max(⟨f_n⟩, f_floor), both of the static
    /// forces (positions alone, no dashpot) of the state it ends in, at rest. A state without
    /// contacts is in equilibrium already.
    pub fn minimise(&mut self, fire: &Fire) -> Result<Minimised, EngineError> {
        let dt0 = self.dt;
        let l = self.s.pbox.l;
        let mut iterations = 0;
        loop {
            // The static check: this state's forces are those of its positions (the jump and
            // every restart leave it at rest with them).
            let contacts = self.contacts()?;
            if contacts.is_empty() {
                return Ok(Minimised {
                    iterations,
                    converged: true,
                    residual: 0.0,
                });
            }
            let f_mean = contacts.iter().map(|c| c.fnorm).sum::<f64>() / contacts.len() as f64;
            let f_scale = f_mean.max(fire.f_floor);
            let goal = fire.ftol * f_scale;
            let fmax = self.largest_force();
            if fmax <= goal || iterations >= fire.max_iter {
                return Ok(Minimised {
                    iterations,
                    converged: fmax <= goal,
                    residual: fmax / f_scale,
                });
            }
            let run = self.fire_run(fire, goal, &mut iterations, l);
            self.dt = dt0;
            run?;
            // At rest, with the forces of the positions alone (no dashpot of the last
            // velocities), as a state that starts the next move from equilibrium must be.
            self.rest();
            self.set_margin(0.0);
            self.forces(false)?;
        }
    }

    /// FIRE's moves from rest until the (dynamic) largest force is below `goal` or the
    /// iterations run out; leaves `self.dt` changed.
    fn fire_run(
        &mut self,
        fire: &Fire,
        goal: f64,
        iterations: &mut u64,
        l: [f64; 3],
    ) -> Result<(), EngineError> {
        let (mut dt, mut alpha, mut positive) = (self.dt, ALPHA_START, 0u64);
        let mut fmax = self.largest_force();
        while fmax > goal && *iterations < fire.max_iter {
            self.dt = dt;
            self.step_to(l)?;
            *iterations += 1;
            fmax = self.largest_force();
            let (mut power, mut v2, mut f2) = (0.0, 0.0, 0.0);
            for ((v, a), m) in self.s.vel.iter().zip(&self.s.acc).zip(&self.s.mass) {
                let f = a.map(|x| m * x);
                power += pbox::dot(f, *v);
                v2 += pbox::norm2(*v);
                f2 += pbox::norm2(f);
            }
            if power > 0.0 {
                let mix = if f2 > 0.0 {
                    alpha * (v2 / f2).sqrt()
                } else {
                    0.0
                };
                for ((v, a), m) in self.s.vel.iter_mut().zip(&self.s.acc).zip(&self.s.mass) {
                    for d in 0..3 {
                        v[d] = (1.0 - alpha) * v[d] + mix * m * a[d];
                    }
                }
                positive += 1;
                if positive > N_MIN {
                    dt = (dt * F_INC).min(fire.dt_max);
                    alpha *= F_ALPHA;
                }
            } else {
                self.s.vel.iter_mut().for_each(|v| *v = [0.0; 3]);
                positive = 0;
                alpha = ALPHA_START;
                dt *= F_DEC;
            }
        }
        Ok(())
    }
}
