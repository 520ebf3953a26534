//! The contact law: linear spring-dashpot along the normal, no tangential force; and
//! Hertz's law for a material that asks for it ([`hertz`], scalar).
//!
//! f = k·δ + γ·δ̇ for overlap δ = r_i + r_j − |d| > 0. As in the group's linear model the
//! force is not clipped at zero: the small attractive viscous force at the very end of a
//! contact keeps the analytic contact time t_c = π/ω and restitution e = exp(−η·t_c) of the
//! linear oscillator, which the tests check.
//!
//! [`normal`] is the law, written once over [`Lanes`]: the scalar force loop, the AVX pair
//! pass (four pairs a register) and the measurement [`pair`] all evaluate it, so they cannot
//! drift apart and give the same bits.

use super::kernels::lanes::{dot3, min_image, Lanes};
use super::pbox::PeriodicBox;
use crate::material::Material;

/// What the law needs besides the pair: the same for every pair of a step.
#[derive(Clone, Copy)]
pub struct Law<T> {
    pub k: T,
    pub gamma: T,
    /// The kick window (the time step), 0 for an instantaneous measurement.
    pub window: T,
    /// The box's strain rate: the affine part of the relative velocity is rate ⊙ d.
    pub rate: [T; 3],
}

impl Law<f64> {
    pub fn splat<T: Lanes>(&self) -> Law<T> {
        Law {
            k: T::splat(self.k),
            gamma: T::splat(self.gamma),
            window: T::splat(self.window),
            rate: self.rate.map(T::splat),
        }
    }
}

/// The box's edges with their halves, as the minimum image wants them.
#[derive(Clone, Copy)]
pub struct Edges<T> {
    pub l: [T; 3],
    pub half: [T; 3],
    pub neg_half: [T; 3],
}

impl<T: Lanes> Edges<T> {
    pub fn of(bx: &PeriodicBox) -> Edges<T> {
        Edges {
            l: bx.l.map(T::splat),
            half: bx.l.map(|l| T::splat(0.5 * l)),
            neg_half: bx.l.map(|l| T::splat(-0.5 * l)),
        }
    }

    /// Minimum image of xi − xj (every coordinate wrapped into the box).
    #[inline(always)]
    pub fn separation(&self, xi: [T; 4], xj: [T; 4]) -> [T; 3] {
        let mut d = [T::splat(0.0); 3];
        for a in 0..3 {
            d[a] = min_image(xi[a] - xj[a], self.l[a], self.half[a], self.neg_half[a]);
        }
        d
    }
}

/// One pair's normal contact, every field per lane.
#[derive(Clone, Copy)]
pub struct Normal<T> {
    pub dist: T,
    /// 1/|d|.
    pub inv: T,
    pub overlap: T,
    /// Normal force magnitude, positive when repulsive, zero (±0) for a pair that does not
    /// interact; the force on i is `fnorm·d/dist`.
    pub fnorm: T,
}

/// The normal force of a pair with branch vector `d` = x_i − x_j (minimum image), |d|² =
/// `r2`, radii summing to `sum_r`, and velocities `vi`, `vj` relative to the affine flow.
///
/// δ̇ = −v_rel·n, positive while the particles approach. A kick at time t applies the force
/// over [t − dt/2, t + dt/2]; the dashpot γ·δ̇ switches on and off with the contact, so a kick
/// whose window straddles the start or end of a contact applies it only for the fraction
/// w = ½ + δ/(|δ̇|·dt) of the window during which δ > 0 (δ linear in t over the window).
/// Without it the plain scheme makes an error of order η·dt in the restitution coefficient;
/// with it the error is second order in dt. Pairs up to ½|δ̇|·dt apart get a partial kick.
#[inline(always)]
pub fn normal<T: Lanes>(
    d: [T; 3],
    r2: T,
    sum_r: T,
    vi: [T; 3],
    vj: [T; 3],
    law: &Law<T>,
) -> Normal<T> {
    let (zero, one, half) = (T::splat(0.0), T::splat(1.0), T::splat(0.5));
    let dist = r2.sqrt();
    let inv = one / dist;
    let overlap = sum_r - dist;
    let mut vrel = [zero; 3];
    for a in 0..3 {
        vrel[a] = vi[a] - vj[a] + law.rate[a] * d[a];
    }
    let od = dot3(vrel, d).flip() * inv;
    let a = od.abs() * law.window;
    let w0 = T::keep(overlap.gt(zero), one);
    let straddle = overlap.abs().lt(half * a);
    // Only a pair whose contact starts or ends in this kick window needs the division; it
    // is rare, so the branch is predictable (and most groups of four have none).
    let w = if T::any(straddle) {
        T::select(straddle, half + overlap / a, w0)
    } else {
        w0
    };
    let fnorm = law.k * overlap.max(zero) + law.gamma * od * w;
    Normal {
        dist,
        inv,
        overlap,
        fnorm,
    }
}

/// The force on i of the force loop: [`normal`] for every list entry (zero for pairs that
/// do not interact), without branches, because whether a list entry is a contact is close
/// to a coin flip and mispredicted branches cost more than the arithmetic. Non-interacting
/// entries add exactly ±0 to a sum that starts at +0, which leaves it unchanged bit for bit,
/// so the result does not depend on which non-contacts the list holds. Returns the force
/// and the lanes that failed (an overlap beyond the smaller radius, or a non-finite force).
#[inline(always)]
pub fn kick<T: Lanes>(
    xi: [T; 4],
    xj: [T; 4],
    vi: [T; 3],
    vj: [T; 3],
    edges: &Edges<T>,
    law: &Law<T>,
) -> ([T; 3], T::Mask) {
    let d = edges.separation(xi, xj);
    let c = normal(d, dot3(d, d), xi[3] + xj[3], vi, vj, law);
    let s = c.fnorm * c.inv;
    let f = [s * d[0], s * d[1], s * d[2]];
    let mut bad = c.overlap.not_le(xi[3].min(xj[3]));
    for x in f {
        bad = T::or(bad, x.not_finite());
    }
    (f, bad)
}

/// One pair's geometry and normal force, for measurements.
#[derive(Clone, Copy, Debug)]
pub struct PairForce {
    /// Branch vector x_i − x_j (minimum image), pointing from j to i.
    pub d: [f64; 3],
    pub dist: f64,
    pub overlap: f64,
    /// Normal force magnitude, positive when repulsive; the force on i is `fnorm·d/dist`.
    pub fnorm: f64,
}

/// The instantaneous interaction of i with j by [`normal`] (no kick window), or `None`
/// when they do not touch. `vi`, `vj` are velocities relative to the affine flow.
#[inline(always)]
pub fn pair(
    bx: &PeriodicBox,
    xi: [f64; 4],
    xj: [f64; 4],
    vi: [f64; 3],
    vj: [f64; 3],
    law: &Law<f64>,
) -> Option<PairForce> {
    let d = Edges::of(bx).separation(xi, xj);
    let r2 = dot3(d, d);
    let sum_r = xi[3] + xj[3];
    if r2 >= sum_r * sum_r {
        return None;
    }
    let law = Law {
        window: 0.0,
        ..*law
    };
    let c = normal(d, r2, sum_r, vi, vj, &law);
    (c.overlap > 0.0).then_some(PairForce {
        d,
        dist: c.dist,
        overlap: c.overlap,
        fnorm: c.fnorm,
    })
}

/// The elastic energy of a contact of overlap δ between radii `ri`, `rj`: ½kδ² (the linear
/// spring's potential) or, for Hertz, (2/5)·K·a·δ² with a = √(R_eff·δ).
pub fn elastic_energy(m: &Material, ri: f64, rj: f64, overlap: f64) -> f64 {
    match m.normal.hertz() {
        None => 0.5 * m.k * overlap * overlap,
        Some(h) => 0.4 * h.stiffness() * (ri * rj / (ri + rj) * overlap).sqrt() * overlap * overlap,
    }
}

/// Hertz's law for the scalar pass (`Material::normal`): f = K·a·δ + η·m_eff·a·δ̇ with
/// a = √(R_eff·δ), K = (4/3)E*; LAMMPS's `hertz/material … damping viscoelastic`.
#[derive(Clone, Copy, Debug)]
pub struct HertzLaw {
    pub stiffness: f64,
    pub damping: f64,
}

/// One pair's Hertz contact and its damping prefactor η·m_eff·a (the tangential dashpot's
/// scale, as LAMMPS scales it). No kick window: the dashpot vanishes with a as the contact
/// opens and closes. The force is not clipped at zero, as the Hooke law's is not.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn hertz(
    d: [f64; 3],
    r2: f64,
    radii: [f64; 2],
    masses: [f64; 2],
    vi: [f64; 3],
    vj: [f64; 3],
    rate: [f64; 3],
    law: &HertzLaw,
) -> (Normal<f64>, f64) {
    let dist = r2.sqrt();
    let inv = 1.0 / dist;
    let overlap = radii[0] + radii[1] - dist;
    if overlap <= 0.0 {
        let fnorm = 0.0;
        return (
            Normal {
                dist,
                inv,
                overlap,
                fnorm,
            },
            0.0,
        );
    }
    let r_eff = radii[0] * radii[1] / (radii[0] + radii[1]);
    let m_eff = masses[0] * masses[1] / (masses[0] + masses[1]);
    let a = (r_eff * overlap).sqrt();
    let vrel: [f64; 3] = std::array::from_fn(|k| vi[k] - vj[k] + rate[k] * d[k]);
    let od = -dot3(vrel, d) * inv;
    let damp = law.damping * m_eff * a;
    let fnorm = law.stiffness * a * overlap + damp * od;
    (
        Normal {
            dist,
            inv,
            overlap,
            fnorm,
        },
        damp,
    )
}
