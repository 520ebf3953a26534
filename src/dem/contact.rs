//! The contact law: linear spring-dashpot along the normal, no tangential force.
//!
//! f = k·δ + γ·δ̇ for overlap δ = r_i + r_j − |d| > 0. As in the group's linear model the
//! force is not clipped at zero: the small attractive viscous force at the very end of a
//! contact keeps the analytic contact time t_c = π/ω and restitution e = exp(−η·t_c) of the
//! linear oscillator, which the tests check.

use super::pbox::{dot, norm2, PeriodicBox};

/// One pair's geometry and normal force.
#[derive(Clone, Copy, Debug)]
pub struct PairForce {
    /// Branch vector x_i − x_j (minimum image), pointing from j to i.
    pub d: [f64; 3],
    pub dist: f64,
    pub overlap: f64,
    /// Normal force magnitude, positive when repulsive; the force on i is `fnorm·d/dist`.
    pub fnorm: f64,
}

/// δ̇ = −v_rel·n with n = d/|d| (`inv` = 1/|d|): positive while the particles approach; the
/// relative velocity includes the affine flow's rate ⊙ d.
#[inline(always)]
fn approach_rate(d: [f64; 3], inv: f64, vi: [f64; 3], vj: [f64; 3], rate: [f64; 3]) -> f64 {
    let vrel = [
        vi[0] - vj[0] + rate[0] * d[0],
        vi[1] - vj[1] + rate[1] * d[1],
        vi[2] - vj[2] + rate[2] * d[2],
    ];
    -dot(vrel, d) * inv
}

/// Interaction of i with j, or `None` when they do not interact. `vi`, `vj` are velocities
/// relative to the affine flow; `rate` the box's strain rate, whose affine part of the
/// relative velocity is rate ⊙ d.
///
/// `window` is the time step when the force is used for a velocity-Verlet kick, 0 for an
/// instantaneous measurement. A kick at time t applies the force over [t − dt/2, t + dt/2];
/// the dashpot γ·δ̇ switches on and off with the contact, so a kick whose window straddles
/// the start or end of a contact applies it only for the fraction w = ½ + δ/(|δ̇|·dt) (clamped
/// to [0, 1]) of the window during which δ > 0 (δ linear in t over the window). Without it the
/// plain scheme makes an error of order η·dt in the restitution coefficient; with it the error
/// is second order in dt. Pairs up to `margin` apart (≥ ½|δ̇|·dt) may get a partial kick.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn pair(
    bx: &PeriodicBox,
    xi: [f64; 4],
    xj: [f64; 4],
    vi: [f64; 3],
    vj: [f64; 3],
    rate: [f64; 3],
    k: f64,
    gamma: f64,
    window: f64,
    margin: f64,
) -> Option<PairForce> {
    let d = bx.min_image([xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]]);
    let sum_r = xi[3] + xj[3];
    let cut = sum_r + margin;
    let r2 = norm2(d);
    if r2 >= cut * cut {
        return None;
    }
    let dist = r2.sqrt();
    let overlap = sum_r - dist;
    let inv = 1.0 / dist;
    let overlap_rate = approach_rate(d, inv, vi, vj, rate);
    let a = overlap_rate.abs() * window;
    let fnorm = if overlap >= 0.5 * a {
        if overlap <= 0.0 {
            return None;
        }
        k * overlap + gamma * overlap_rate
    } else if overlap <= -0.5 * a {
        return None;
    } else {
        k * overlap.max(0.0) + gamma * overlap_rate * (0.5 + overlap / a)
    };
    Some(PairForce {
        d,
        dist,
        overlap,
        fnorm,
    })
}

/// The force loop's form of [`pair`]: the same force, computed without branches for every
/// list entry (zero for pairs that do not interact), because whether a list entry is a
/// contact is close to a coin flip and mispredicted branches cost more than the arithmetic.
/// Returns the force on i and the overlap. Non-interacting entries add exactly +0 or −0 to
/// a sum that starts at +0, which leaves it unchanged bit for bit, so the result still does
/// not depend on which non-contacts the list holds.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn kick_force(
    bx: &PeriodicBox,
    xi: [f64; 4],
    xj: [f64; 4],
    vi: [f64; 3],
    vj: [f64; 3],
    rate: [f64; 3],
    k: f64,
    gamma: f64,
    window: f64,
) -> ([f64; 3], f64) {
    let d = bx.min_image([xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]]);
    let dist = norm2(d).sqrt();
    let inv = 1.0 / dist;
    let overlap = xi[3] + xj[3] - dist;
    let overlap_rate = approach_rate(d, inv, vi, vj, rate);
    // Deep contacts and clear non-contacts decide w by a select; only the rare pair whose
    // contact starts or ends inside this kick window takes the (predictable) branch.
    let a = overlap_rate.abs() * window;
    let mut w = if overlap > 0.0 { 1.0 } else { 0.0 };
    if overlap.abs() < 0.5 * a {
        w = 0.5 + overlap / a;
    }
    let fnorm = k * overlap.max(0.0) + gamma * overlap_rate * w;
    let s = fnorm * inv;
    ([s * d[0], s * d[1], s * d[2]], overlap)
}
