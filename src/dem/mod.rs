//! The particle engine: soft frictionless polydisperse spheres in a deformable periodic box.
//!
//! It knows nothing of stages or files. A step is three data-parallel passes over chunks of
//! particles (kick–drift–remap; each pair's force once; each particle's sum of its pairs'
//! forces and the closing kick), with a neighbour-list rebuild after the first when the skin
//! may be used up; `sched` gives each thread the same chunks in every pass. Every
//! per-particle result depends only on the state, never on the thread count or on when the
//! list was last built.

pub mod contact;
pub mod drive;
pub mod fire;
pub mod friction;
pub mod init;
pub mod kernels;
pub mod law;
pub mod neighbor;
pub mod pbox;
pub mod rng;
pub mod sched;
pub mod state;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

use crate::material::{Material, MaterialError};
use contact::{pair, Edges, Law};
use kernels::{
    drift_pass, finish_particle, gather_pass, pair_kick, pair_pass, torque_pass, Closing, Drift,
    DriftReport, Gather, Isa, PairParams,
};
use neighbor::{CellGrid, NeighborList, CHUNK};
use pbox::PeriodicBox;
use sched::{map_chunks, SplitMut};
use state::Spring;
pub use state::State;

/// What stops a run. Every variant names what went wrong and where.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Material(#[from] MaterialError),
    #[error("invalid input: {0}")]
    Input(String),
    #[error(
        "box edge {axis} is {length:.4e} m, shorter than twice the largest interaction range \
         ({needed:.4e} m): too few particles for a periodic box of this material"
    )]
    BoxTooSmall {
        axis: usize,
        length: f64,
        needed: f64,
    },
    #[error(
        "step {step}: particles {i} and {j} (ids) overlap by {overlap:.4e} m, more than the \
         smaller radius {radius:.4e} m: the time step or the strain rate is too large"
    )]
    Overlap {
        step: u64,
        i: u32,
        j: u32,
        overlap: f64,
        radius: f64,
    },
    #[error("step {step}: particle {id} {what}: the run has blown up")]
    Blowup { step: u64, id: u32, what: String },
}

/// Numerical settings that do not change the physics (only cost).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Verlet skin in units of ⟨r⟩.
    pub skin: f64,
    /// Reorder particle storage along cells every this many steps (0: never).
    pub reorder_every: u64,
    /// Integrate the dashpot's switch-on/off exactly over each kick window (see
    /// `contact::pair`); off gives the plain scheme of most DEM codes.
    pub dashpot_window: bool,
    /// Compute each pair's force once and gather per particle (same bits as the full list,
    /// half the pair work); off computes every pair from both sides.
    pub half_list: bool,
    /// Use the vector (AVX / AVX-512VL) drift, pair pass and gather where the processor has
    /// them (same bits as the scalar ones).
    pub simd: bool,
    /// Read velocities as LAMMPS's velocity Verlet under `fix deform … remap x` does, to
    /// compare with it: every dashpot and the background drag read the half-step velocities
    /// (translational and angular), and a contact's relative velocity is the peculiar one,
    /// without the affine flow's rate ⊙ d. Off (memjam's scheme) they read the velocities
    /// predicted at the step's end, relative to the affine flow: the material's relative
    /// motion, which LAMMPS's remap x leaves out of its dashpots and springs. Written only
    /// when on: the stage keys of memjam's scheme stay those they always were.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub lammps_kinematics: bool,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            skin: 0.1,
            reorder_every: 8192,
            dashpot_window: true,
            half_list: true,
            simd: true,
            lammps_kinematics: false,
        }
    }
}

/// Wall time spent in each phase of the step.
#[derive(Clone, Debug, Default)]
pub struct Timers {
    /// Both force passes; `pairs` is the pair pass's share of it.
    pub forces: Duration,
    pub pairs: Duration,
    pub neighbor: Duration,
    pub integration: Duration,
}

/// One contact as the measurements see it (each pair once, i < j in storage order).
#[derive(Clone, Copy, Debug)]
pub struct Contact {
    /// Storage indices.
    pub i: usize,
    pub j: usize,
    /// Branch vector x_i − x_j (minimum image) [m].
    pub branch: [f64; 3],
    pub overlap: f64,
    /// Normal force magnitude [N], positive when repulsive.
    pub fnorm: f64,
    /// Force on i from j [N] (the force on j is its negative).
    pub force: [f64; 3],
    /// A frictional contact sliding: its tangential force at `friction::AT_CAP` of the
    /// Coulomb cap μ|f_n| or more.
    pub sliding: bool,
}

pub struct Engine {
    s: State,
    cfg: EngineConfig,
    dt: f64,
    inv_mass: Vec<f64>,
    /// Predicted full-step velocities (padded to 4 for the vector pair pass).
    vest: Vec<[f64; 4]>,
    isa: Isa,
    /// Bound on ½|δ̇|·dt over all pairs this step: how far apart a pair may be and still
    /// get a partial dashpot kick.
    margin: f64,
    /// Bound on the largest peculiar displacement since the list build (exact at the
    /// steps the drift pass measures it).
    d_bound: f64,
    pair_force: Vec<[f64; 3]>,
    /// A frictional material's predicted angular velocities, the pairs' torques on i and
    /// on j, and 1/I.
    omega_est: Vec<[f64; 3]>,
    pair_torque: [Vec<[f64; 3]>; 2],
    inv_inertia: Vec<f64>,
    /// The springs one per pair of the list (oriented i → j, zero where it has none),
    /// whether the pair has one, and the list build they were laid out for (a rebuild or a
    /// reorder lays them out again from the state's).
    pair_xi: Vec<[f64; 3]>,
    pair_touching: Vec<bool>,
    /// Each pair chunk's springs, written by the chunk's thread (then joined into the
    /// state's in chunk order).
    chunk_springs: Vec<Vec<Spring>>,
    pair_xi_build: Option<u64>,
    /// Steps taken by [`Engine::step_lazy`] leave the state's springs behind the pairs'
    /// (`pair_xi`), which carry them from step to step: writing them all into the state
    /// every step was a large share of a frictional step (README, *Friction*). They are
    /// written when anything may read them ([`Engine::sync_springs`]).
    lazy_springs: bool,
    springs_stale: bool,
    nl: NeighborList,
    pub timers: Timers,
}

impl Engine {
    /// Wraps a state. A state at step 0 gets its initial accelerations computed; a later
    /// state (a checkpoint) carries its own.
    pub fn new(state: State, cfg: EngineConfig) -> Result<Engine, EngineError> {
        state.material.validate()?;
        validate_state(&state)?;
        if !(cfg.skin.is_finite() && cfg.skin > 0.0) {
            return Err(EngineError::Input(format!(
                "engine skin = {} must be finite and positive",
                cfg.skin
            )));
        }
        let dt = state.material.dt();
        let skin = cfg.skin * state.material.r_mean;
        let inv_mass = state.mass.iter().map(|m| 1.0 / m).collect();
        let cfg_simd = cfg.simd;
        let n = state.len();
        let mut e = Engine {
            s: state,
            cfg,
            dt,
            inv_mass,
            vest: vec![[0.0; 4]; n],
            isa: if cfg_simd { Isa::best() } else { Isa::Scalar },
            margin: 0.0,
            d_bound: f64::INFINITY,
            pair_force: Vec::new(),
            omega_est: Vec::new(),
            pair_torque: [Vec::new(), Vec::new()],
            inv_inertia: Vec::new(),
            pair_xi: Vec::new(),
            pair_touching: Vec::new(),
            chunk_springs: Vec::new(),
            pair_xi_build: None,
            lazy_springs: false,
            springs_stale: false,
            nl: NeighborList::new(skin),
            timers: Timers::default(),
        };
        if scalar_pass(&e.s.material) && !e.cfg.half_list {
            return Err(EngineError::Input(
                "a frictional or Hertz material needs the half list (engine half_list = true)"
                    .into(),
            ));
        }
        if e.s.material.friction.is_some() {
            e.start_rotation()?;
        }
        if e.s.step == 0 {
            for (ve, v) in e.vest.iter_mut().zip(&e.s.vel) {
                *ve = [v[0], v[1], v[2], 0.0];
            }
            let v2 = e.s.vel.iter().map(|v| pbox::norm2(*v)).fold(0.0, f64::max);
            e.set_margin(v2);
            e.ensure_list()?;
            e.forces(false)?;
        }
        Ok(e)
    }

    pub fn state(&self) -> &State {
        &self.s
    }

    /// The instruction set of the passes (every tier gives the same bits; a bench times them).
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// Runs the passes on `isa`, or on the best this CPU runs if that is less.
    pub fn set_isa(&mut self, isa: Isa) {
        self.isa = isa.supported();
    }

    pub fn into_state(mut self) -> State {
        self.sync_springs();
        self.s
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    pub fn config(&self) -> &EngineConfig {
        &self.cfg
    }

    pub fn neighbor_builds(&self) -> u64 {
        self.nl.builds
    }

    /// Mean number of list entries per particle (each pair counted twice).
    pub fn neighbor_list_mean(&self) -> f64 {
        self.nl.nbr.len() as f64 / self.s.len() as f64
    }

    /// `steps` steps at fixed box lengths `l`, the state's springs written once at the end
    /// (what a bench times: the stages' legs step the same way).
    pub fn steps_at(&mut self, l: [f64; 3], steps: u64) -> Result<(), EngineError> {
        let mut r = Ok(());
        for _ in 0..steps {
            r = self.step_lazy(l);
            if r.is_err() {
                break;
            }
        }
        self.sync_springs();
        r
    }

    /// [`Engine::step_to`] that leaves the state's springs behind the pairs' (a frictional
    /// material's): the caller calls [`Engine::sync_springs`] before anything outside the
    /// engine reads the state.
    pub(crate) fn step_lazy(&mut self, next_l: [f64; 3]) -> Result<(), EngineError> {
        self.lazy_springs = true;
        let r = self.step_to(next_l);
        self.lazy_springs = false;
        r
    }

    /// Writes the pairs' springs into the state, each oriented from the smaller id, chunk by
    /// chunk on any threads and joined in chunk order: the pairs' order.
    pub(crate) fn sync_springs(&mut self) {
        if !self.springs_stale {
            return;
        }
        let (nl, id, serial) = (&self.nl, &self.s.id, self.serial());
        let chunks = self.s.pos.len().div_ceil(CHUNK);
        self.chunk_springs.resize_with(chunks, Vec::new);
        let springs_s = SplitMut::new(&mut self.chunk_springs, 1);
        let (xi, touching) = (&self.pair_xi, &self.pair_touching);
        map_chunks(chunks, serial, |c| {
            let std::ops::Range { start: a, end: b } = nl.chunk_pairs(c);
            // SAFETY: `c` comes from map_chunks, once each.
            let into = unsafe { &mut springs_s.range(c, c + 1)[0] };
            friction::springs_into(into, &nl.pairs[a..b], &xi[a..b], &touching[a..b], id);
        });
        self.s.springs.clear();
        for part in &self.chunk_springs[..chunks] {
            self.s.springs.extend_from_slice(part);
        }
        self.springs_stale = false;
    }

    /// One velocity-Verlet step during which the box goes from its current lengths to
    /// `next_l` (affine remap of positions).
    pub fn step_to(&mut self, next_l: [f64; 3]) -> Result<(), EngineError> {
        let t0 = Instant::now();
        if self.cfg.reorder_every > 0 && self.s.step % self.cfg.reorder_every == 0 {
            self.reorder();
        }
        let dt = self.dt;
        let h = 0.5 * dt;
        let old = self.s.pbox;
        let new = PeriodicBox { l: next_l };
        let scale: [f64; 3] = std::array::from_fn(|a| new.l[a] / old.l[a]);
        self.s.strain_rate = std::array::from_fn(|a| scale[a].ln() / dt);
        // A particle that moves more than the smallest radius in one step has blown up
        // (at dt = t_c/50 a collision at 1 m/s moves it 5 nm).
        let max_move = self.s.material.r_min();
        // The exact displacement check reads the build's positions: every
        // `EXACT_CHECK_EVERY`-th step; in between a bound from the largest move, which can
        // bring a rebuild forward by at most seven steps' moves of the fastest particle (a
        // list lasts ~150 steps at φ = 0.66). The drift 0.123 → 0.086 s per 3000 steps
        // (N = 9261, 2 threads).
        const EXACT_CHECK_EVERY: u64 = 8;
        let reference = self
            .nl
            .reference()
            .filter(|_| self.s.step % EXACT_CHECK_EVERY == 0);
        let (dt_move, h_est) = if self.cfg.lammps_kinematics {
            (scale.map(|s| dt / s), 0.0)
        } else {
            ([dt; 3], h)
        };
        let drift = Drift {
            dt: dt_move,
            h,
            h_est,
            scale,
            max_move,
            bx: new,
        };
        let (isa, serial) = (self.isa, self.serial());
        let pos_s = SplitMut::new(&mut self.s.pos, CHUNK);
        let vel_s = SplitMut::new(&mut self.s.vel, CHUNK);
        let acc_s = SplitMut::new(&mut self.s.acc, CHUNK);
        let vest_s = SplitMut::new(&mut self.vest, CHUNK);
        let out = map_chunks(pos_s.chunks(), serial, |c| {
            // SAFETY: `c` comes from map_chunks, once each.
            let (p, v, a, ve) = unsafe {
                (
                    pos_s.chunk(c),
                    vel_s.chunk(c),
                    acc_s.chunk(c),
                    vest_s.chunk(c),
                )
            };
            let r = reference.map(|r| &r[c * CHUNK..(c * CHUNK + p.len())]);
            drift_pass(p, v, a, ve, r, &drift, isa)
        });
        // In chunk order: the maxima (and the report of a NaN) do not depend on who ran what.
        let DriftReport {
            ok,
            v2max,
            d2max,
            dxmax,
        } = out.into_iter().fold(DriftReport::NONE, DriftReport::merge);
        self.d_bound = if reference.is_some() {
            d2max.sqrt()
        } else {
            // |(p + dx)∘scale| ≤ (|p| + √3·max|dx_c|)·max scale, p the peculiar
            // displacement since the build; the factor covers rounding.
            let grow = scale.iter().fold(1.0f64, |m, &s| m.max(s));
            (self.d_bound + 3f64.sqrt() * dxmax) * grow * (1.0 + 1e-12)
        };
        if self.s.material.friction.is_some() {
            self.open_rotation(h, h_est);
        }
        self.s.pbox = new;
        self.s.step += 1;
        self.s.time += dt;
        if !ok {
            return Err(self.first_runaway(max_move));
        }
        self.set_margin(v2max);
        let t1 = Instant::now();
        self.timers.integration += t1 - t0;
        if self
            .nl
            .needs_rebuild_given(self.d_bound * self.d_bound, &self.s.pbox, self.margin)
        {
            self.build_list()?;
        }
        let t2 = Instant::now();
        self.timers.neighbor += t2 - t1;
        self.forces(true)?;
        self.timers.forces += t2.elapsed();
        Ok(())
    }

    /// Whether a step's passes run on the calling thread alone: those of a system of fewer
    /// than `SERIAL_BELOW` particles are too short to share (N = 1000: 2.24·10⁷
    /// particle-steps/s on 2 threads against 2.73·10⁷ on one). Bits do not depend on it.
    fn serial(&self) -> bool {
        const SERIAL_BELOW: usize = 1024;
        self.s.len() < SERIAL_BELOW
    }

    fn set_margin(&mut self, v2max: f64) {
        self.margin = if self.cfg.dashpot_window {
            let rate = self
                .s
                .strain_rate
                .iter()
                .fold(0.0f64, |m, r| m.max(r.abs()));
            self.dt * (v2max.sqrt() + rate * self.s.material.r_max()) * (1.0 + 1e-9)
        } else {
            0.0
        };
    }

    /// Rebuilds the neighbour list if the skin (less the dashpot margin) may be used up.
    fn ensure_list(&mut self) -> Result<(), EngineError> {
        if self
            .nl
            .needs_rebuild(&self.s.pos, &self.s.pbox, self.margin)
        {
            self.build_list()?;
        }
        Ok(())
    }

    /// A new list: nothing has moved since, the displacement bound starts again from 0.
    fn build_list(&mut self) -> Result<(), EngineError> {
        // The springs are laid out again from the state's: from the old list's first.
        self.sync_springs();
        self.nl.build(&self.s.pos, &self.s.pbox)?;
        self.d_bound = 0.0;
        Ok(())
    }

    /// Forces at the current positions with the predicted velocities `vest`; then, when
    /// `kick`, the closing half kick v ← v + dt/2·a.
    fn forces(&mut self, kick: bool) -> Result<(), EngineError> {
        if scalar_pass(&self.s.material) {
            return self.forces_scalar(kick);
        }
        let m = &self.s.material;
        let gamma_b = m.gamma_b;
        let h = 0.5 * self.dt;
        let law = self.step_law();
        let (pos, vest, inv_mass, nl, bx) = (
            &self.s.pos,
            &self.vest,
            &self.inv_mass,
            &self.nl,
            &self.s.pbox,
        );
        let half = self.cfg.half_list;
        let (isa, serial) = (self.isa, self.serial());
        let mut ok = true;
        let t0 = Instant::now();
        if half {
            // Pass 1: each pair once.
            self.pair_force.resize(nl.pairs.len(), [0.0; 3]);
            let params = PairParams { bx: *bx, law };
            // Chunk c holds the pairs (i, j) with i in particle chunk c: the same thread
            // computes them as gathers chunk c and drifts it.
            let chunks = pos.len().div_ceil(CHUNK);
            let pf_s = SplitMut::new(&mut self.pair_force, 1);
            ok = map_chunks(chunks, serial, |c| {
                let std::ops::Range { start: a, end: b } = nl.chunk_pairs(c);
                // SAFETY: `c` comes from map_chunks, once each, and the pair ranges of
                // different chunks do not overlap.
                let pf = unsafe { pf_s.range(a, b) };
                pair_pass(&nl.pairs[a..b], pos, vest, pf, &params, isa)
            })
            .iter()
            .all(|&x| x);
        }
        self.timers.pairs += t0.elapsed();
        let pair_force = &self.pair_force;
        let closing = Closing { gamma_b, h, kick };
        // Pass 2 (or the only pass): each particle sums its entries in list order, so both
        // ways give the same bits (the (j, i) side of a pair is exactly the negated force).
        let g = Gather {
            off: &nl.off,
            entry_pair: &nl.entry_pair,
            pair_force,
            vest,
            inv_mass,
            closing,
        };
        if half {
            let ok2 = half_gather(&g, &mut self.s.acc, &mut self.s.vel, serial, isa);
            if !(ok && ok2) {
                return Err(self.first_force_error());
            }
            return Ok(());
        }
        let acc_s = SplitMut::new(&mut self.s.acc, CHUNK);
        let vel_s = SplitMut::new(&mut self.s.vel, CHUNK);
        let ok2 = map_chunks(acc_s.chunks(), serial, |c| {
            // SAFETY: `c` comes from map_chunks, once each.
            let (acc, vel) = unsafe { (acc_s.chunk(c), vel_s.chunk(c)) };
            // The full list: each particle computes every pair of its own.
            let edges = Edges::of(bx);
            let mut ok = true;
            for kk in 0..acc.len() {
                let i = c * CHUNK + kk;
                let mut f = [0.0; 3];
                for &j in nl.neighbors(i) {
                    let j = j as usize;
                    let (fc, good) = pair_kick(pos[i], pos[j], vest[i], vest[j], &edges, &law);
                    ok &= good;
                    for d in 0..3 {
                        f[d] += fc[d];
                    }
                }
                ok &= finish_particle(
                    f,
                    vest[i],
                    inv_mass[i],
                    &closing,
                    &mut acc[kk],
                    &mut vel[kk],
                );
            }
            ok
        })
        .iter()
        .all(|&x| x);
        if !(ok && ok2) {
            return Err(self.first_force_error());
        }
        Ok(())
    }

    /// A frictional state's rotation arrays (zero where the state has none) and 1/I.
    fn start_rotation(&mut self) -> Result<(), EngineError> {
        let n = self.s.len();
        for (name, v) in [("omega", &mut self.s.omega), ("alpha", &mut self.s.alpha)] {
            if v.is_empty() {
                *v = vec![[0.0; 3]; n];
            } else if v.len() != n {
                return Err(EngineError::Input(format!(
                    "state array {name} has {} entries, positions have {n}",
                    v.len()
                )));
            }
        }
        let m = &self.s.material;
        self.inv_inertia = self.s.pos.iter().map(|p| 1.0 / m.inertia(p[3])).collect();
        self.omega_est = self.s.omega.clone();
        Ok(())
    }

    /// The rotation's opening half kick ω ← ω + h·α and the ω̂ = ω + h_est·α the forces read.
    fn open_rotation(&mut self, h: f64, h_est: f64) {
        for ((w, a), we) in self
            .s
            .omega
            .iter_mut()
            .zip(&self.s.alpha)
            .zip(&mut self.omega_est)
        {
            for k in 0..3 {
                w[k] += h * a[k];
                we[k] = w[k] + h_est * a[k];
            }
        }
    }

    /// The contact law of a step: the dashpot over the kick window when the engine asks
    /// for it, the box's strain rate.
    fn step_law(&self) -> Law<f64> {
        let m = &self.s.material;
        Law {
            k: m.k,
            gamma: m.gamma,
            window: if self.cfg.dashpot_window {
                self.dt
            } else {
                0.0
            },
            rate: self.contact_rate(),
        }
    }

    /// The affine flow's rate whose rate ⊙ d a contact's relative velocity carries: none
    /// with LAMMPS's kinematics.
    fn contact_rate(&self) -> [f64; 3] {
        if self.cfg.lammps_kinematics {
            [0.0; 3]
        } else {
            self.s.strain_rate
        }
    }

    /// [`Engine::forces`] for a frictional or Hertz material: the scalar pair pass of
    /// `friction` (each pair once, chunked as the frictionless one), the same translational
    /// gather, then, with friction, each particle's torque in list order and the rotation's
    /// closing kick. A step (`kick`) advances the springs; the first force call only reads
    /// them.
    fn forces_scalar(&mut self, kick: bool) -> Result<(), EngineError> {
        let fr = self.s.material.friction;
        let h = 0.5 * self.dt;
        let law = self.step_law();
        let n_pairs = self.nl.pairs.len();
        if fr.is_some()
            && (self.pair_xi_build != Some(self.nl.builds) || self.pair_xi.len() != n_pairs)
        {
            (self.pair_xi, self.pair_touching) =
                friction::align(&self.nl.pairs, &self.s.id, &self.s.springs);
            self.pair_xi_build = Some(self.nl.builds);
        }
        let m = &self.s.material;
        let t = fr.map(|fr| friction::Tangential::of(&self.s, self.dt, fr, kick));
        let np = normal_pass(m, law, &self.s.mass);
        let v = friction::Velocities {
            half: &self.s.vel,
            est: &self.vest,
            omega_half: &self.s.omega,
            omega_est: &self.omega_est,
        };
        let (pos, nl, serial, isa) = (&self.s.pos, &self.nl, self.serial(), self.isa);
        let bx = &self.s.pbox;
        let edges = Edges::of(bx);
        let t0 = Instant::now();
        self.pair_force.resize(n_pairs, [0.0; 3]);
        if fr.is_some() {
            for t in &mut self.pair_torque {
                t.resize(n_pairs, [0.0; 3]);
            }
        }
        let chunks = pos.len().div_ceil(CHUNK);
        let force_s = SplitMut::new(&mut self.pair_force, 1);
        let [ti, tj] = &mut self.pair_torque;
        let (ti_s, tj_s) = (SplitMut::new(ti, 1), SplitMut::new(tj, 1));
        let xi_s = SplitMut::new(&mut self.pair_xi, 1);
        let touching_s = SplitMut::new(&mut self.pair_touching, 1);
        let ok = map_chunks(chunks, serial, |c| {
            let std::ops::Range { start: a, end: b } = nl.chunk_pairs(c);
            // SAFETY: `c` comes from map_chunks, once each; the chunks' pair ranges are
            // disjoint (the friction arrays are empty, and stay untouched, without friction).
            let out = unsafe {
                let f = fr.is_some();
                friction::StepOut {
                    force: force_s.range(a, b),
                    torque_i: if f { ti_s.range(a, b) } else { &mut [] },
                    torque_j: if f { tj_s.range(a, b) } else { &mut [] },
                    xi: if f { xi_s.range(a, b) } else { &mut [] },
                    touching: if f { touching_s.range(a, b) } else { &mut [] },
                }
            };
            let ok = match (&t, np.hertz) {
                (Some(t), None) => {
                    let f = kernels::FrictionIn {
                        pos,
                        v: &v,
                        bx: *bx,
                        law: np.law,
                        t: *t,
                    };
                    kernels::friction_pass(&nl.pairs[a..b], &f, out, isa)
                }
                _ => friction::step_pass(&nl.pairs[a..b], pos, &v, &edges, &np, t.as_ref(), out),
            };
            ok
        })
        .iter()
        .all(|&x| x);
        if kick && fr.is_some() {
            // The pairs' springs moved on; a lazy step leaves the state's to `sync_springs`.
            self.springs_stale = true;
        }
        self.timers.pairs += t0.elapsed();
        let closing = Closing {
            gamma_b: self.s.material.gamma_b,
            h,
            kick,
        };
        let (vest, inv_mass, isa) = (&self.vest, &self.inv_mass, self.isa);
        let pair_force = &self.pair_force;
        let g = Gather {
            off: &nl.off,
            entry_pair: &nl.entry_pair,
            pair_force,
            vest,
            inv_mass,
            closing,
        };
        let ok2 = half_gather(&g, &mut self.s.acc, &mut self.s.vel, serial, isa);
        if fr.is_none() {
            if !(ok && ok2) {
                return Err(self.first_force_error());
            }
            return Ok(());
        }
        // Each particle's torque in its list order, chunk by chunk as the gather.
        let pair_torque = [&self.pair_torque[0][..], &self.pair_torque[1][..]];
        let inv_inertia = &self.inv_inertia;
        let alpha_s = SplitMut::new(&mut self.s.alpha, CHUNK);
        let omega_s = SplitMut::new(&mut self.s.omega, CHUNK);
        let ok3 = map_chunks(alpha_s.chunks(), serial, |c| {
            // SAFETY: `c` comes from map_chunks, once each.
            let (alpha, omega) = unsafe { (alpha_s.chunk(c), omega_s.chunk(c)) };
            // The torques first, into α's place, then α = τ/I and the kick.
            torque_pass(&nl.off, &nl.entry_pair, pair_torque, c * CHUNK, alpha, isa);
            let mut ok = true;
            for (kk, (a_out, w)) in alpha.iter_mut().zip(omega.iter_mut()).enumerate() {
                let i = c * CHUNK + kk;
                let a: [f64; 3] = a_out.map(|x| x * inv_inertia[i]);
                ok &= a.iter().all(|x| x.is_finite());
                *a_out = a;
                if kick {
                    for k in 0..3 {
                        w[k] += h * a[k];
                    }
                }
            }
            ok
        })
        .iter()
        .all(|&x| x);
        if !self.lazy_springs {
            self.sync_springs();
        }
        if !(ok && ok2 && ok3) {
            return Err(self.first_force_error());
        }
        Ok(())
    }

    /// The offending particle with the smallest storage index (a deterministic report).
    fn first_runaway(&self, max_move: f64) -> EngineError {
        for (i, v) in self.s.vel.iter().enumerate() {
            let dx = v
                .map(|c| (c * self.dt).abs())
                .into_iter()
                .fold(0.0, f64::max);
            if dx.is_nan() || dx > max_move {
                return EngineError::Blowup {
                    step: self.s.step,
                    id: self.s.id[i],
                    what: format!(
                        "moved {dx:.3e} m in one step (velocity {v:?} m/s), more than the \
                         smallest radius {max_move:.3e} m"
                    ),
                };
            }
        }
        EngineError::Input("a runaway particle was reported but not found".into())
    }

    fn first_force_error(&self) -> EngineError {
        let pos = &self.s.pos;
        for i in 0..self.s.len() {
            for &j in self.nl.neighbors(i) {
                let j = j as usize;
                let d = self.s.pbox.min_image([
                    pos[i][0] - pos[j][0],
                    pos[i][1] - pos[j][1],
                    pos[i][2] - pos[j][2],
                ]);
                let overlap = pos[i][3] + pos[j][3] - pbox::norm2(d).sqrt();
                let radius = pos[i][3].min(pos[j][3]);
                if overlap > radius || !overlap.is_finite() {
                    return EngineError::Overlap {
                        step: self.s.step,
                        i: self.s.id[i].min(self.s.id[j]),
                        j: self.s.id[i].max(self.s.id[j]),
                        overlap,
                        radius,
                    };
                }
            }
            if !self.s.acc[i].iter().all(|x| x.is_finite()) {
                return EngineError::Blowup {
                    step: self.s.step,
                    id: self.s.id[i],
                    what: format!("has a non-finite acceleration {:?}", self.s.acc[i]),
                };
            }
        }
        EngineError::Input("force error reported but not found".into())
    }

    /// Sorts storage along cells for locality. Runs at fixed step counts only, so the
    /// storage order (and with it every summation order) is a function of the step.
    fn reorder(&mut self) {
        self.sync_springs();
        // The sort key must not depend on the skin (a cost knob): cells of 2·r_max.
        let range = 2.0 * self.s.material.r_max();
        let n: [usize; 3] =
            std::array::from_fn(|a| ((self.s.pbox.l[a] / range).floor() as usize).max(1));
        if self.s.len() < 2 || n.iter().any(|&c| c < 3) {
            return;
        }
        let grid = CellGrid::new(&self.s.pos, &self.s.pbox, n);
        let mut perm: Vec<usize> = (0..self.s.len()).collect();
        perm.sort_by_key(|&i| grid.cell_of()[i]);
        if perm.iter().enumerate().all(|(k, &i)| k == i) {
            return;
        }
        self.s.permute(&perm);
        self.inv_mass = self.s.mass.iter().map(|m| 1.0 / m).collect();
        if !self.inv_inertia.is_empty() {
            let m = &self.s.material;
            self.inv_inertia = self.s.pos.iter().map(|p| 1.0 / m.inertia(p[3])).collect();
        }
        self.nl.invalidate();
    }

    /// The bound on the largest displacement since the list build that the rebuild
    /// criterion uses, and that displacement measured exactly (tests check the bound holds).
    #[doc(hidden)]
    pub fn displacement_bound_and_exact(&self) -> Option<(f64, f64)> {
        self.nl.is_valid().then(|| {
            let exact = self.nl.max_displacement2(&self.s.pos, &self.s.pbox).sqrt();
            (self.d_bound, exact)
        })
    }

    /// Every contact of the current state, each pair once, forces from the full-step
    /// velocities.
    pub fn contacts(&mut self) -> Result<Vec<Contact>, EngineError> {
        self.sync_springs();
        self.ensure_list()?;
        Ok(self.contacts_with_list())
    }

    /// The contacts the force loop sees through the current list, without rebuilding it:
    /// tests compare it with brute force to check the rebuild criterion.
    #[doc(hidden)]
    pub fn contacts_with_list(&self) -> Vec<Contact> {
        if scalar_pass(&self.s.material) {
            return self.scalar_contacts();
        }
        let m = &self.s.material;
        let (pos, vel, bx) = (&self.s.pos, &self.s.vel, &self.s.pbox);
        let law = Law {
            k: m.k,
            gamma: m.gamma,
            window: 0.0,
            rate: self.contact_rate(),
        };
        let parts: Vec<Vec<Contact>> = self
            .nl
            .pairs
            .par_chunks(4 * CHUNK)
            .map(|pairs| {
                let mut out = Vec::with_capacity(pairs.len());
                for &[i, j] in pairs {
                    let (i, j) = (i as usize, j as usize);
                    let (p, q) = (pos[i], pos[j]);
                    if let Some(pf) = pair(bx, p, q, vel[i], vel[j], &law) {
                        let s = pf.fnorm / pf.dist;
                        out.push(Contact {
                            i,
                            j,
                            branch: pf.d,
                            overlap: pf.overlap,
                            fnorm: pf.fnorm,
                            force: [s * pf.d[0], s * pf.d[1], s * pf.d[2]],
                            sliding: false,
                        });
                    }
                }
                out
            })
            .collect();
        parts.concat()
    }

    /// A frictional or Hertz state's contacts: the force with its tangential part from the
    /// stored springs (read, not advanced) and the current velocities and spins.
    fn scalar_contacts(&self) -> Vec<Contact> {
        let m = &self.s.material;
        let law = Law {
            k: m.k,
            gamma: m.gamma,
            window: 0.0,
            rate: self.contact_rate(),
        };
        let old = match m.friction {
            Some(_) => friction::align(&self.nl.pairs, &self.s.id, &self.s.springs).0,
            None => Vec::new(),
        };
        let t = m
            .friction
            .map(|fr| friction::Tangential::of(&self.s, self.dt, fr, false));
        let np = normal_pass(m, law, &self.s.mass);
        let est: Vec<[f64; 4]> = self.s.vel.iter().map(|v| [v[0], v[1], v[2], 0.0]).collect();
        let v = friction::Velocities {
            half: &self.s.vel,
            est: &est,
            omega_half: &self.s.omega,
            omega_est: &self.s.omega,
        };
        let pairs = &self.nl.pairs;
        let mut out = vec![friction::PairOut::default(); pairs.len()];
        friction::pair_pass(
            pairs,
            &old,
            &self.s.pos,
            &v,
            &Edges::of(&self.s.pbox),
            &np,
            t.as_ref(),
            &mut out,
        );
        pairs
            .iter()
            .zip(&out)
            .filter(|(_, o)| o.overlap > 0.0)
            .map(|(&[i, j], o)| {
                let (i, j) = (i as usize, j as usize);
                Contact {
                    i,
                    j,
                    branch: Edges::of(&self.s.pbox).separation(self.s.pos[i], self.s.pos[j]),
                    overlap: o.overlap,
                    fnorm: o.fnorm,
                    force: o.force,
                    sliding: o.sliding,
                }
            })
            .collect()
    }

    /// Σ ½ m v² of the velocities relative to the affine flow [J], summed in fixed chunks.
    pub fn kinetic_energy(&self) -> f64 {
        self.s
            .vel
            .par_chunks(CHUNK)
            .zip(self.s.mass.par_chunks(CHUNK))
            .map(|(v, m)| {
                v.iter()
                    .zip(m)
                    .map(|(v, m)| 0.5 * m * pbox::norm2(*v))
                    .sum::<f64>()
            })
            .collect::<Vec<f64>>()
            .iter()
            .sum()
    }

    /// Σ_c ½ k δ² [J] (Hertz: Σ_c (2/5)·K·a·δ²).
    pub fn elastic_energy(&mut self) -> Result<f64, EngineError> {
        let contacts = self.contacts()?;
        let (m, pos) = (&self.s.material, &self.s.pos);
        Ok(contacts
            .iter()
            .map(|c| contact::elastic_energy(m, pos[c.i][3], pos[c.j][3], c.overlap))
            .sum())
    }

    /// Σ ½ I ω² of the spins [J] (0 without friction).
    pub fn rotational_energy(&self) -> f64 {
        let m = &self.s.material;
        self.s
            .omega
            .iter()
            .zip(&self.s.pos)
            .map(|(w, p)| 0.5 * m.inertia(p[3]) * pbox::norm2(*w))
            .sum()
    }

    /// Σ ½ k_t |ξ|² of the tangential springs [J] (0 without friction): with the normal
    /// springs' [`Engine::elastic_energy`], the energy a frictional packing stores.
    pub fn tangential_energy(&self) -> f64 {
        let Some(kt) = self.s.material.tangential_stiffness() else {
            return 0.0;
        };
        self.s
            .springs
            .iter()
            .map(|sp| 0.5 * kt * pbox::norm2(sp.xi))
            .sum()
    }

    /// Total momentum Σ m v [kg·m/s].
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (v, m) in self.s.vel.iter().zip(&self.s.mass) {
            for a in 0..3 {
                p[a] += m * v[a];
            }
        }
        p
    }

    /// Starts a new shear experiment: ε_d is measured from the current box from now on.
    pub fn begin_shear(&mut self) {
        self.s.shear_origin = self.s.pbox.l;
    }
}

/// Checks a state's arrays before the engine touches them.
/// Whether a material runs the scalar pair pass (`friction`): a frictional or a Hertz one.
fn scalar_pass(m: &crate::material::Material) -> bool {
    m.friction.is_some() || !m.normal.is_hooke()
}

/// The scalar pass's normal law for a material.
fn normal_pass<'a>(
    m: &crate::material::Material,
    law: Law<f64>,
    mass: &'a [f64],
) -> friction::NormalPass<'a> {
    friction::NormalPass {
        law,
        hertz: m.normal.hertz().map(|h| contact::HertzLaw {
            stiffness: h.stiffness(),
            damping: h.damping,
        }),
        mass,
    }
}

pub fn validate_state(s: &State) -> Result<(), EngineError> {
    let n = s.len();
    if n == 0 {
        return Err(EngineError::Input(
            "the state has no particles (N = 0)".into(),
        ));
    }
    if n > u32::MAX as usize {
        return Err(EngineError::Input(format!(
            "N = {n} exceeds the engine's limit"
        )));
    }
    for (name, len) in [
        ("id", s.id.len()),
        ("vel", s.vel.len()),
        ("acc", s.acc.len()),
        ("mass", s.mass.len()),
    ] {
        if len != n {
            return Err(EngineError::Input(format!(
                "state array {name} has {len} entries, positions have {n}"
            )));
        }
    }
    if !s.pbox.l.iter().all(|l| l.is_finite() && *l > 0.0) {
        return Err(EngineError::Input(format!(
            "box lengths {:?} must be finite and positive",
            s.pbox.l
        )));
    }
    for i in 0..n {
        let p = s.pos[i];
        if !(p[3].is_finite() && p[3] > 0.0) {
            return Err(EngineError::Input(format!(
                "particle {} has radius {}: radii must be finite and positive",
                s.id[i], p[3]
            )));
        }
        if !(s.mass[i].is_finite() && s.mass[i] > 0.0) {
            return Err(EngineError::Input(format!(
                "particle {} has mass {}: masses must be finite and positive",
                s.id[i], s.mass[i]
            )));
        }
        let finite = p[..3]
            .iter()
            .chain(&s.vel[i])
            .chain(&s.acc[i])
            .all(|x| x.is_finite());
        if !finite {
            return Err(EngineError::Input(format!(
                "particle {} has a non-finite position, velocity or acceleration",
                s.id[i]
            )));
        }
        if (0..3).any(|a| !(0.0..s.pbox.l[a]).contains(&p[a])) {
            return Err(EngineError::Input(format!(
                "particle {} at {:?} lies outside the box [0, L) = {:?}",
                s.id[i],
                &p[..3],
                s.pbox.l
            )));
        }
    }
    Ok(())
}

/// Pass 2 of the half list: each particle sums its entries' pair forces in list order (so
/// the full list gives the same bits: the (j, i) side of a pair is exactly the negated
/// force), chunk by chunk, and takes the closing kick. False if an acceleration is not finite.
fn half_gather(
    g: &Gather,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
    serial: bool,
    isa: Isa,
) -> bool {
    let acc_s = SplitMut::new(acc, CHUNK);
    let vel_s = SplitMut::new(vel, CHUNK);
    map_chunks(acc_s.chunks(), serial, |c| {
        // SAFETY: `c` comes from map_chunks, once each.
        let (acc, vel) = unsafe { (acc_s.chunk(c), vel_s.chunk(c)) };
        gather_pass(g, c * CHUNK, acc, vel, isa)
    })
    .iter()
    .all(|&x| x)
}

/// Builds a state from explicit particles (hand-made configurations, tests).
pub fn state_from_particles(
    material: Material,
    pbox: PeriodicBox,
    pos: Vec<[f64; 4]>,
    vel: Vec<[f64; 3]>,
    seed: u64,
) -> State {
    let n = pos.len();
    let mass = pos.iter().map(|p| material.mass(p[3])).collect();
    State {
        material,
        id: (0..n as u32).collect(),
        pos,
        vel,
        acc: vec![[0.0; 3]; n],
        mass,
        pbox,
        strain_rate: [0.0; 3],
        shear_origin: pbox.l,
        step: 0,
        time: 0.0,
        rng: rng::Rng::from_seed(seed),
        leg: None,
        omega: Vec::new(),
        alpha: Vec::new(),
        springs: Vec::new(),
    }
}
