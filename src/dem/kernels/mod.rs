//! The engine's three per-step passes, each with a scalar ([`scalar`]) and an AVX
//! ([`avx`]) path: the drift (kick, drift, remap, wrap and the list's displacement check;
//! one particle's x, y, z in one register), the pair pass (four pairs at a time) and the
//! gather (one particle's force in one register).
//!
//! The arithmetic of each is written once, generic over [`lanes::Lanes`]: the contact law in
//! `contact`, the drift and the gather's acceleration here, the minimum image and the wrap
//! in [`lanes`]. The per-ISA files only load, store and reduce. Every lane performs exactly
//! the IEEE operations of the scalar path in the same order (no fused multiply-add, selects
//! where scalar code would branch), so the paths give the same bits; tests check it on
//! random input. Machines without AVX use the scalar path.

#[cfg(target_arch = "x86_64")]
mod avx;
pub mod lanes;
mod scalar;

use super::contact::{Edges, Law};
use super::friction::{step_pass, NormalPass, StepOut, Tangential, Velocities};
use super::pbox::PeriodicBox;
use lanes::{wrap, Lanes};
pub(crate) use scalar::{finish_particle, pair_kick, scalar_drift, scalar_gather, scalar_pass};

/// Parameters of the pair pass shared by every pair.
#[derive(Clone, Copy)]
pub struct PairParams {
    pub bx: PeriodicBox,
    pub law: Law<f64>,
}

/// The instruction sets the kernels can use. Each gives the same bits; the choice is cost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Isa {
    Scalar,
    /// 256-bit AVX.
    Avx,
    /// The same 256-bit code compiled with AVX2 (integer lanes, 256-bit permutes, broadcasts
    /// from registers): the tier of AMD Zen 2/3 and Intel Haswell–Skylake client cores. FMA
    /// stays off: Rust never fuses a multiply and an add on its own, and no kernel asks for
    /// one, so every lane rounds as the scalar path does.
    Avx2,
    /// The same 256-bit code with AVX-512VL's 32 vector registers: the pair pass no longer
    /// spills to the stack.
    Avx512,
}

impl Isa {
    /// Whether this CPU runs `self`.
    pub fn detected(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            match self {
                Isa::Scalar => true,
                Isa::Avx => has!("avx"),
                Isa::Avx2 => has!("avx") && has!("avx2"),
                Isa::Avx512 => has!("avx") && has!("avx2") && has!("avx512f") && has!("avx512vl"),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Isa::Scalar
        }
    }

    /// The engine's default on this machine: AVX-512VL where there is one, else AVX. The
    /// AVX2 tier is timed by `bench dem --isa avx2` but not the default: on an AMD EPYC
    /// (Zen, AVX2 only) it measured the same speed as AVX (README, Performance).
    pub fn best() -> Isa {
        [Isa::Avx512, Isa::Avx]
            .into_iter()
            .find(|i| i.detected())
            .unwrap_or(Isa::Scalar)
    }

    /// Every instruction set this machine runs, scalar first (for tests).
    pub fn available() -> Vec<Isa> {
        [Isa::Scalar, Isa::Avx, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|i| i.detected())
            .collect()
    }

    /// `self` when this CPU runs it, else the default (so no caller can ask for an
    /// instruction the CPU lacks).
    pub fn supported(self) -> Isa {
        if self.detected() {
            self
        } else {
            Isa::best().min(self)
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Isa::Scalar => "scalar",
            Isa::Avx => "avx",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }
}

impl std::str::FromStr for Isa {
    type Err = String;
    fn from_str(s: &str) -> Result<Isa, String> {
        [Isa::Scalar, Isa::Avx, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| format!("unknown instruction set '{s}': scalar, avx, avx2 or avx512"))
    }
}

/// Forces of `pairs` into `out` (x, y, z per pair); false if some overlap exceeds the
/// smaller radius or a force is not finite.
pub fn pair_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    vel: &[[f64; 4]],
    out: &mut [[f64; 3]],
    p: &PairParams,
    isa: Isa,
) -> bool {
    // SAFETY: `supported` only returns what was detected at run time; the vector passes
    // check every index against the slices before the loop.
    #[cfg(target_arch = "x86_64")]
    match isa.supported() {
        Isa::Avx512 => return unsafe { avx::pair_pass_512(pairs, pos, vel, out, p) },
        Isa::Avx2 => return unsafe { avx::pair_pass_avx2(pairs, pos, vel, out, p) },
        Isa::Avx => return unsafe { avx::pair_pass(pairs, pos, vel, out, p) },
        Isa::Scalar => {}
    }
    let _ = isa;
    scalar_pass(pairs, pos, vel, out, p)
}

/// What the frictional Hooke pair pass reads besides the pairs.
pub struct FrictionIn<'a> {
    pub pos: &'a [[f64; 4]],
    pub v: &'a Velocities<'a>,
    pub bx: PeriodicBox,
    pub law: Law<f64>,
    pub t: Tangential,
}

/// A step's pair pass of a frictional Hooke material into `out` (`friction::step_pass`'s
/// result, four pairs at a time where the CPU has AVX); false as [`pair_pass`].
pub fn friction_pass(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut, isa: Isa) -> bool {
    // SAFETY: as `pair_pass`: `supported` only returns what was detected at run time; the
    // vector pass checks every index and length before the loop.
    #[cfg(target_arch = "x86_64")]
    match isa.supported() {
        Isa::Avx512 => return unsafe { avx::friction_pass_512(pairs, f, out) },
        Isa::Avx2 => return unsafe { avx::friction_pass_avx2(pairs, f, out) },
        Isa::Avx => return unsafe { avx::friction_pass(pairs, f, out) },
        Isa::Scalar => {}
    }
    let _ = isa;
    scalar_friction_pass(pairs, f, out)
}

/// [`friction_pass`] one pair at a time (`friction::step_pass` with Hooke's normal law):
/// machines without AVX and the vector pass's tail.
fn scalar_friction_pass(pairs: &[[u32; 2]], f: &FrictionIn, out: StepOut) -> bool {
    let np = NormalPass {
        law: f.law,
        hertz: None,
        mass: &[],
    };
    step_pass(pairs, f.pos, f.v, &Edges::of(&f.bx), &np, Some(&f.t), out)
}

/// One drift: the opening half kick v ← v + h·a, x ← (x + dt_c·v)·scale (the box goes to
/// `bx`), wrap into `bx`, and the velocity v̂ = v + h_est·a the forces read.
#[derive(Clone, Copy)]
pub struct Drift {
    /// The move's time per axis: dt (memjam's: move, then remap), or dt/scale, which makes
    /// it x·scale + dt·v to round-off (LAMMPS's: `fix deform … remap x` remaps at the end
    /// of the step before, and a sheared run sees the order: README, *LAMMPS*).
    pub dt: [f64; 3],
    pub h: f64,
    /// h: the velocity predicted at the step's end (memjam's); 0: the half-step one
    /// (LAMMPS's velocity Verlet).
    pub h_est: f64,
    pub scale: [f64; 3],
    /// The largest displacement in one step that is not a blow-up.
    pub max_move: f64,
    pub bx: PeriodicBox,
}

/// What a drift found in its particles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriftReport {
    /// No particle moved more than `max_move` (nor by a non-finite amount).
    pub ok: bool,
    /// max |v̂|².
    pub v2max: f64,
    /// Max squared minimum-image displacement from the reference (0 without one).
    pub d2max: f64,
    /// The largest |dx| of any coordinate in this drift.
    pub dxmax: f64,
}

impl DriftReport {
    /// The report of no particles.
    pub const NONE: DriftReport = DriftReport {
        ok: true,
        v2max: 0.0,
        d2max: 0.0,
        dxmax: 0.0,
    };

    pub fn merge(self, o: DriftReport) -> DriftReport {
        DriftReport {
            ok: self.ok && o.ok,
            v2max: self.v2max.max(o.v2max),
            d2max: self.d2max.max(o.d2max),
            dxmax: self.dxmax.max(o.dxmax),
        }
    }
}

/// A chunk of particles: `reference`, when given, holds their fractional positions at the
/// last list build.
pub fn drift_pass(
    pos: &mut [[f64; 4]],
    vel: &mut [[f64; 3]],
    acc: &[[f64; 3]],
    vest: &mut [[f64; 4]],
    reference: Option<&[[f64; 3]]>,
    d: &Drift,
    isa: Isa,
) -> DriftReport {
    #[cfg(target_arch = "x86_64")]
    match isa.supported() {
        // SAFETY: `supported` only returns what was detected at run time; every slice
        // access is bounds-checked.
        Isa::Avx2 => return unsafe { avx::drift_pass_avx2(pos, vel, acc, vest, reference, d) },
        // The AVX-512 tier keeps the AVX drift and gather it was measured with.
        Isa::Avx | Isa::Avx512 => {
            return unsafe { avx::drift_pass(pos, vel, acc, vest, reference, d) }
        }
        Isa::Scalar => {}
    }
    let _ = isa;
    scalar_drift(pos, vel, acc, vest, reference, d)
}

/// What the gather needs besides the forces: the background damping γ_b and, when `kick`,
/// the closing half kick v ← v + h·a.
#[derive(Clone, Copy)]
pub struct Closing {
    pub gamma_b: f64,
    pub h: f64,
    pub kick: bool,
}

/// What the gather reads: each particle's list entries `entry_pair[off[i] .. off[i + 1]]`
/// into the pair forces (negated where flagged), its predicted velocity and inverse mass.
#[derive(Clone, Copy)]
pub struct Gather<'a> {
    pub off: &'a [u32],
    pub entry_pair: &'a [u32],
    pub pair_force: &'a [[f64; 3]],
    pub vest: &'a [[f64; 4]],
    pub inv_mass: &'a [f64],
    pub closing: Closing,
}

/// The particles `first .. first + acc.len()`: each sums the pair forces of its list entries
/// in list order, subtracts the background damping γ_b·v̂, stores a = f/m and applies the
/// closing kick. False if some acceleration is not finite.
pub fn gather_pass(
    g: &Gather,
    first: usize,
    acc: &mut [[f64; 3]],
    vel: &mut [[f64; 3]],
    isa: Isa,
) -> bool {
    #[cfg(target_arch = "x86_64")]
    match isa.supported() {
        // SAFETY: `supported` only returns what was detected at run time; every slice
        // access is bounds-checked.
        Isa::Avx2 => return unsafe { avx::gather_pass_avx2(g, first, acc, vel) },
        Isa::Avx | Isa::Avx512 => return unsafe { avx::gather_pass(g, first, acc, vel) },
        Isa::Scalar => {}
    }
    let _ = isa;
    scalar_gather(g, first, acc, vel)
}

/// The particles `first .. first + out.len()`: each one's torque, the sum of its list
/// entries' (`torque[0]` where it is the pair's i, `torque[1]` where it is j) in list order,
/// [`torque_of`](super::friction::torque_of)'s sum component by component: the same bits.
pub fn torque_pass(
    off: &[u32],
    entry_pair: &[u32],
    torque: [&[[f64; 3]]; 2],
    first: usize,
    out: &mut [[f64; 3]],
    isa: Isa,
) {
    #[cfg(target_arch = "x86_64")]
    if isa.supported() != Isa::Scalar {
        // SAFETY: `supported` only returns what was detected at run time (any tier has
        // AVX); every slice access is bounds-checked.
        return unsafe { avx::torque_pass(off, entry_pair, torque, first, out) };
    }
    let _ = isa;
    for (k, t) in out.iter_mut().enumerate() {
        *t = super::friction::torque_of(first + k, off, entry_pair, torque);
    }
}

impl Closing {
    /// Stores the acceleration and applies the closing kick; false if `a` is not finite.
    #[inline(always)]
    pub(crate) fn close(&self, a: [f64; 3], a_out: &mut [f64; 3], v_out: &mut [f64; 3]) -> bool {
        *a_out = a;
        if self.kick {
            for d in 0..3 {
                v_out[d] += self.h * a[d];
            }
        }
        a.iter().all(|x| x.is_finite())
    }
}

/// The drift's arithmetic for one coordinate lane: the opening half kick, the move, the
/// remap into the deformed box and the wrap; returns (v, dx, x, v̂).
#[derive(Clone, Copy)]
pub(crate) struct DriftLanes<T> {
    pub dt: T,
    pub h: T,
    pub h_est: T,
    pub scale: T,
    pub edge: T,
}

impl<T: Lanes> DriftLanes<T> {
    #[inline(always)]
    pub fn step(&self, x: T, v: T, a: T) -> (T, T, T, T) {
        let v = v + self.h * a;
        let dx = self.dt * v;
        let x = wrap((x + dx) * self.scale, self.edge);
        let ve = v + self.h_est * a;
        (v, dx, x, ve)
    }
}

/// The gather's acceleration from the summed pair force `f`: (f − γ_b·v̂)/m.
#[inline(always)]
pub(crate) fn acceleration<T: Lanes>(f: T, vest: T, gamma_b: T, inv_mass: T) -> T {
    (f - gamma_b * vest) * inv_mass
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::neighbor::NEGATED;
    use crate::dem::rng::Rng;

    #[test]
    fn vector_and_scalar_passes_give_the_same_bits() {
        let mut rng = Rng::from_seed(17);
        let l = 12e-3;
        let n = 400;
        // Radii large enough that many random pairs overlap, cross the boundary, or have a
        // contact edge inside the kick window.
        let pos: Vec<[f64; 4]> = (0..n)
            .map(|_| {
                [
                    rng.range(0.0, l),
                    rng.range(0.0, l),
                    rng.range(0.0, l),
                    rng.range(0.5e-3, 1.5e-3),
                ]
            })
            .collect();
        let vel: Vec<[f64; 4]> = (0..n)
            .map(|_| {
                [
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    0.0,
                ]
            })
            .collect();
        let mut pairs = Vec::new();
        for _ in 0..4001 {
            let i = rng.below(n as u64) as u32;
            let j = (i + 1 + rng.below(n as u64 - 1) as u32) % n as u32;
            pairs.push([i.min(j), i.max(j)]);
        }
        let p = PairParams {
            bx: PeriodicBox {
                l: [l, 1.1 * l, 0.9 * l],
            },
            law: Law {
                rate: [3e3, -2e3, 1e3],
                k: 1e8,
                gamma: 1.0,
                window: 4.6e-5,
            },
        };
        pairs.sort_unstable();
        let mut a = vec![[0.0; 3]; pairs.len()];
        let mut b = vec![[0.0; 3]; pairs.len()];
        let ok_a = scalar_pass(&pairs, &pos, &vel, &mut a, &p);
        let bits = |v: &[f64; 3]| v.map(f64::to_bits);
        let straddling = pairs.iter().zip(&a).filter(|(_, f)| f[0] != 0.0).count();
        assert!(straddling > 100, "the test must exercise interacting pairs");
        for isa in Isa::available() {
            let ok_b = pair_pass(&pairs, &pos, &vel, &mut b, &p, isa);
            assert_eq!(ok_a, ok_b);
            for (t, (x, y)) in a.iter().zip(&b).enumerate() {
                assert_eq!(bits(x), bits(y), "{isa:?} pair {t}: {:?}", pairs[t]);
            }
        }
        // An index past the particles is refused, never read.
        let mut wrong = pairs.clone();
        wrong[5][1] = n as u32;
        for isa in Isa::available() {
            let r = std::panic::catch_unwind(|| {
                let mut out = vec![[0.0; 3]; wrong.len()];
                pair_pass(&wrong, &pos, &vel, &mut out, &p, isa)
            });
            assert!(r.is_err(), "{isa:?}");
        }
    }

    #[test]
    fn vector_and_scalar_friction_passes_give_the_same_bits() {
        let mut rng = Rng::from_seed(29);
        let l = 5e-3;
        let n = 400;
        let pos: Vec<[f64; 4]> = (0..n)
            .map(|_| {
                let r = rng.range(0.5e-3, 1.5e-3);
                [rng.range(0.0, l), rng.range(0.0, l), rng.range(0.0, l), r]
            })
            .collect();
        let rows3 = |rng: &mut Rng, n: usize, s: f64| -> Vec<[f64; 3]> {
            (0..n)
                .map(|_| std::array::from_fn(|_| s * rng.range(-1.0, 1.0)))
                .collect()
        };
        let half = rows3(&mut rng, n, 1.0);
        let est: Vec<[f64; 4]> = rows3(&mut rng, n, 1.0)
            .iter()
            .map(|v| [v[0], v[1], v[2], 0.0])
            .collect();
        let (omega_half, omega_est) = (rows3(&mut rng, n, 1e3), rows3(&mut rng, n, 1e3));
        let mut pairs = Vec::new();
        for _ in 0..4003 {
            let i = rng.below(n as u64) as u32;
            let j = (i + 1 + rng.below(n as u64 - 1) as u32) % n as u32;
            pairs.push([i.min(j), i.max(j)]);
        }
        pairs.sort_unstable();
        // Springs from none to past the Coulomb cap; every third pair without one.
        let mut xi0 = rows3(&mut rng, pairs.len(), 1e-3);
        for (k, x) in xi0.iter_mut().enumerate() {
            if k % 3 == 0 {
                *x = [0.0; 3];
            }
        }
        let v = Velocities {
            half: &half,
            est: &est,
            omega_half: &omega_half,
            omega_est: &omega_est,
        };
        let law = Law {
            rate: [3e3, -2e3, 1e3],
            k: 1e8,
            gamma: 1.0,
            window: 4.6e-5,
        };
        let bx = PeriodicBox {
            l: [l, 1.1 * l, 0.9 * l],
        };
        for update in [true, false] {
            let t = Tangential {
                friction: crate::material::Friction {
                    mu: 0.3,
                    kt_over_kn: 2.0 / 7.0,
                    damping_t_over_n: 0.5,
                },
                kt: 1e8 * 2.0 / 7.0,
                gamma_t: 0.5,
                dt: 1e-6,
                update,
            };
            let f = FrictionIn {
                pos: &pos,
                v: &v,
                bx,
                law,
                t,
            };
            let run = |isa: Isa| {
                let m = pairs.len();
                let mut force = vec![[0.0; 3]; m];
                let (mut ti, mut tj) = (vec![[0.0; 3]; m], vec![[0.0; 3]; m]);
                let mut xi = xi0.clone();
                let mut touching = vec![false; m];
                // Two calls, the second starting mid-way, as the engine's chunks.
                let mut ok = true;
                for (a, b) in [(0, 1001), (1001, m)] {
                    let out = StepOut {
                        force: &mut force[a..b],
                        torque_i: &mut ti[a..b],
                        torque_j: &mut tj[a..b],
                        xi: &mut xi[a..b],
                        touching: &mut touching[a..b],
                    };
                    ok &= friction_pass(&pairs[a..b], &f, out, isa);
                }
                (ok, [force, ti, tj, xi], touching)
            };
            let (ok_a, a, touch_a) = run(Isa::Scalar);
            let touching = touch_a.iter().filter(|&&t| t).count();
            // A sliding spring is reset to the cap (shorter); a sticking one keeps its length
            // but for the step's own 10⁻⁶ m.
            let norm = |x: [f64; 3]| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            let slid = (0..pairs.len())
                .filter(|&k| touch_a[k] && norm(a[3][k]) < 0.99 * norm(xi0[k]))
                .count();
            if update {
                assert!(touching > 300 && touching < pairs.len() - 300, "{touching}");
                assert!(slid > 100 && slid < touching - 100, "{slid} of {touching}");
            }
            let bits = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            for isa in Isa::available() {
                let (ok_b, b, touch_b) = run(isa);
                assert_eq!(ok_a, ok_b, "{isa:?}");
                assert_eq!(touch_a, touch_b, "{isa:?} update {update}");
                for (what, (x, y)) in a.iter().zip(&b).enumerate() {
                    assert_eq!(bits(x), bits(y), "{isa:?} update {update} output {what}");
                }
            }
        }
    }

    #[test]
    fn vector_and_scalar_gathers_and_torques_give_the_same_bits() {
        let mut rng = Rng::from_seed(23);
        let n = 300;
        let npair = 2000;
        // Forces over many magnitudes (rounding in the sums matters), some exactly zero.
        let pair_force: Vec<[f64; 3]> = (0..npair)
            .map(|t| {
                if t % 7 == 0 {
                    return [0.0; 3];
                }
                let s = 10f64.powf(rng.range(-8.0, 2.0));
                [
                    s * rng.range(-1.0, 1.0),
                    s * rng.range(-1.0, 1.0),
                    s * rng.range(-1.0, 1.0),
                ]
            })
            .collect();
        let mut off = vec![0u32];
        let mut entry_pair = Vec::new();
        for _ in 0..n {
            for _ in 0..rng.below(20) {
                let e = rng.below(npair as u64) as u32;
                entry_pair.push(if rng.below(2) == 1 { e | NEGATED } else { e });
            }
            off.push(entry_pair.len() as u32);
        }
        let vest: Vec<[f64; 4]> = (0..n)
            .map(|_| std::array::from_fn(|d| if d < 3 { rng.range(-1.0, 1.0) } else { 0.0 }))
            .collect();
        let inv_mass: Vec<f64> = (0..n).map(|_| rng.range(1e5, 3e6)).collect();
        let vel0: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1.0, 1.0)))
            .collect();
        for kick in [false, true] {
            let c = Closing {
                gamma_b: 0.1,
                h: 1e-9,
                kick,
            };
            let run = |simd: Isa| {
                let (mut acc, mut vel) = (vec![[0.0; 3]; n], vel0.clone());
                // Two chunks, the second starting mid-way, as the engine calls it.
                let (a0, a1) = acc.split_at_mut(100);
                let (v0, v1) = vel.split_at_mut(100);
                let g = Gather {
                    off: &off,
                    entry_pair: &entry_pair,
                    pair_force: &pair_force,
                    vest: &vest,
                    inv_mass: &inv_mass,
                    closing: c,
                };
                let ok0 = gather_pass(&g, 0, a0, v0, simd);
                let ok1 = gather_pass(&g, 100, a1, v1, simd);
                (ok0 && ok1, acc, vel)
            };
            let (ok_a, acc_a, vel_a) = run(Isa::Scalar);
            assert!(ok_a);
            assert_eq!(vel_a == vel0, !kick);
            let bits = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            for isa in Isa::available() {
                let (ok_b, acc_b, vel_b) = run(isa);
                assert!(ok_b);
                assert_eq!(bits(&acc_a), bits(&acc_b), "{isa:?} kick {kick}");
                assert_eq!(bits(&vel_a), bits(&vel_b), "{isa:?} kick {kick}");
            }
        }
        // The torques: the same entries into two arrays (i's and j's side), in two chunks.
        let torque_j: Vec<[f64; 3]> = pair_force
            .iter()
            .rev()
            .map(|t| t.map(|x| -0.5 * x))
            .collect();
        let torque = [&pair_force[..], &torque_j[..]];
        let torques = |isa: Isa| {
            let mut out = vec![[f64::NAN; 3]; n];
            let (t0, t1) = out.split_at_mut(100);
            torque_pass(&off, &entry_pair, torque, 0, t0, isa);
            torque_pass(&off, &entry_pair, torque, 100, t1, isa);
            out.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>()
        };
        let by_particle: Vec<[u64; 3]> = (0..n)
            .map(|i| {
                crate::dem::friction::torque_of(i, &off, &entry_pair, torque).map(f64::to_bits)
            })
            .collect();
        for isa in Isa::available() {
            assert_eq!(torques(isa), by_particle, "{isa:?} torques");
        }
        // A non-finite force is reported by both.
        let mut bad = pair_force.clone();
        bad[entry_pair[0] as usize & !(NEGATED as usize)][1] = f64::NAN;
        let c = Closing {
            gamma_b: 0.1,
            h: 1e-9,
            kick: false,
        };
        for simd in Isa::available() {
            let (mut acc, mut vel) = (vec![[0.0; 3]; n], vel0.clone());
            let g = Gather {
                off: &off,
                entry_pair: &entry_pair,
                pair_force: &bad,
                vest: &vest,
                inv_mass: &inv_mass,
                closing: c,
            };
            let ok = gather_pass(&g, 0, &mut acc, &mut vel, simd);
            assert!(!ok, "{simd:?}");
        }
    }

    #[test]
    fn vector_and_scalar_drifts_give_the_same_bits() {
        let mut rng = Rng::from_seed(29);
        let n = 500;
        let bx = PeriodicBox {
            l: [1e-2, 1.2e-2, 0.8e-2],
        };
        let dt = 4e-9;
        // Positions anywhere in the box and on its edges (the wrap's special cases: exactly
        // 0, tiny negative, just below L), velocities large enough to cross the boundary.
        let pos0: Vec<[f64; 4]> = (0..n)
            .map(|t| {
                let mut x: [f64; 4] = std::array::from_fn(|a| {
                    if a < 3 {
                        rng.range(0.0, bx.l[a])
                    } else {
                        rng.range(0.5e-3, 1.5e-3)
                    }
                });
                match t % 5 {
                    0 => x[0] = 0.0,
                    1 => x[1] = bx.l[1] * (1.0 - 1e-16),
                    2 => x[2] = 1e-300,
                    _ => {}
                }
                x
            })
            .collect();
        let vel0: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1e5, 1e5)))
            .collect();
        let acc: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(-1e9, 1e9)))
            .collect();
        let reference: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.range(0.0, 1.0)))
            .collect();
        for (scale, with_ref) in [([1.0; 3], false), ([1.0001, 0.9999, 1.0], true)] {
            let d = Drift {
                dt: [dt; 3],
                h: 0.5 * dt,
                h_est: 0.5 * dt,
                scale,
                max_move: 1e-3,
                bx,
            };
            let run = |simd: Isa, vel0: &[[f64; 3]]| {
                let (mut pos, mut vel) = (pos0.clone(), vel0.to_vec());
                let mut vest = vec![[0.0; 4]; n];
                let r = with_ref.then_some(&reference[..]);
                let out = drift_pass(&mut pos, &mut vel, &acc, &mut vest, r, &d, simd);
                (out, pos, vel, vest)
            };
            let bits4 = |v: &[[f64; 4]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            let bits3 = |v: &[[f64; 3]]| v.iter().map(|x| x.map(f64::to_bits)).collect::<Vec<_>>();
            let (oa, pa, va, ea) = run(Isa::Scalar, &vel0);
            assert!(oa.ok);
            assert_eq!(with_ref, oa.d2max > 0.0);
            let moves = vel0
                .iter()
                .zip(&acc)
                .flat_map(|(v, a)| (0..3).map(move |c| (dt * (v[c] + 0.5 * dt * a[c])).abs()));
            assert_eq!(oa.dxmax, moves.fold(0.0, f64::max));
            for isa in Isa::available() {
                let (ob, pb, vb, eb) = run(isa, &vel0);
                assert!(ob.ok);
                assert_eq!(oa.v2max.to_bits(), ob.v2max.to_bits(), "{isa:?}");
                assert_eq!(oa.d2max.to_bits(), ob.d2max.to_bits(), "{isa:?}");
                assert_eq!(oa.dxmax.to_bits(), ob.dxmax.to_bits(), "{isa:?}");
                assert_eq!(bits4(&pa), bits4(&pb), "{isa:?}");
                assert_eq!(bits3(&va), bits3(&vb), "{isa:?}");
                assert_eq!(bits4(&ea), bits4(&eb), "{isa:?}");
            }
            for (x, x0) in pa.iter().zip(&pos0) {
                assert!((0..3).all(|a| (0.0..bx.l[a]).contains(&x[a])), "{x:?}");
                assert_eq!(x[3], x0[3], "the radius is not a coordinate");
            }
            // A particle that moves too far, or a NaN, is reported by both.
            for bad in [1e12, f64::NAN] {
                let mut v = vel0.clone();
                v[n - 3][2] = bad;
                for isa in Isa::available() {
                    assert!(!run(isa, &v).0.ok, "{isa:?} {bad}");
                }
            }
        }
    }
}
