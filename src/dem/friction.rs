//! The scalar contact pass, for a material the frictionless vector passes do not cover: a
//! frictional one (`Material::friction`), a Hertz one (`Material::normal`), or both. The
//! normal law of `contact` (Hooke's or Hertz's) plus, with friction, a tangential spring with
//! history, capped by Coulomb, and the torques it exerts.
//!
//! Per touching pair (overlap δ > 0, n = (x_i − x_j)/|x_i − x_j|), as LAMMPS's `pair granular
//! … tangential linear_history` (Luding 2008, eq. 17):
//! - the contact point's relative velocity v_t = (v_rel − (v_rel·n)n) + n × (r_i ω_i + r_j ω_j),
//!   v_rel relative to the affine flow;
//! - the spring ξ is turned into the tangent plane (its length kept), then grows by v_t·dt
//!   with the half-step velocities (the step's own displacement);
//! - f_t = −k_t ξ − γ_t v_t with the predicted velocities (those of the normal dashpot), γ_t
//!   = `damping_t_over_n` times the normal dashpot's prefactor (γ for Hooke, η·m_eff·a for
//!   Hertz, as LAMMPS scales it); where |f_t| > μ|f_n|, f_t is cut to μ|f_n| and ξ reset to
//!   the spring that gives it;
//! - the force on i is f_n n + f_t, on j its negative; the torques are
//!   −(r_i − δ/2) n × f_t on i and −(r_j − δ/2) n × f_t on j.
//!
//! Scalar only: the frictionless Hooke engine keeps its vector passes and its bits. Springs
//! are looked up by particle ids, so they survive list rebuilds, storage reordering,
//! checkpoints and restarts.

use super::contact::{hertz, normal, Edges, HertzLaw, Law};
use super::kernels::lanes::dot3;
use super::neighbor::NEGATED;
use super::state::{Spring, State};
use crate::material::Friction;

/// What the frictional pair pass needs besides the pairs.
pub struct Tangential<'a> {
    pub friction: Friction,
    /// k_t [kg/s²] and γ_t over the normal dashpot's prefactor.
    pub kt: f64,
    pub gamma_t: f64,
    pub dt: f64,
    /// Whether the springs advance (a step) or are only read (the first force call, a
    /// measurement).
    pub update: bool,
    /// The springs at the start of the step, one per pair of the pass (oriented i → j; zero
    /// where the pair had none): [`align`] makes them from the state's.
    pub old: &'a [[f64; 3]],
}

impl<'a> Tangential<'a> {
    /// The tangential law of `s`'s material and the springs it starts from (advanced when
    /// `update`).
    pub fn of(
        s: &State,
        dt: f64,
        friction: Friction,
        update: bool,
        old: &'a [[f64; 3]],
    ) -> Tangential<'a> {
        let m = &s.material;
        Tangential {
            friction,
            kt: friction.kt_over_kn * m.stiffness(),
            gamma_t: friction.damping_t_over_n,
            dt,
            update,
            old,
        }
    }
}

/// One pair's result: the force on i, the torques on i and j, and the spring it leaves
/// (oriented i → j), if the pair touches.
#[derive(Clone, Copy, Debug, Default)]
pub struct PairOut {
    pub force: [f64; 3],
    /// The normal force magnitude and the overlap (a measurement reports them).
    pub fnorm: f64,
    pub overlap: f64,
    pub torque: [[f64; 3]; 2],
    pub spring: Option<[f64; 3]>,
    pub bad: bool,
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The state's springs (any order) laid out one per pair of `pairs` (storage slots i < j),
/// oriented i → j, zero where a pair has none: looked up by ids once per list build, so a
/// step reads its pair's spring directly.
pub fn align(pairs: &[[u32; 2]], id: &[u32], springs: &[Spring]) -> Vec<[f64; 3]> {
    let mut sorted: Vec<&Spring> = springs.iter().collect();
    sorted.sort_unstable_by_key(|s| (s.i, s.j));
    pairs
        .iter()
        .map(|&[i, j]| {
            let (a, b) = (id[i as usize], id[j as usize]);
            match sorted.binary_search_by_key(&(a.min(b), a.max(b)), |s| (s.i, s.j)) {
                Ok(k) if a < b => sorted[k].xi,
                Ok(k) => sorted[k].xi.map(|x| -x),
                Err(_) => [0.0; 3],
            }
        })
        .collect()
}

/// The contact point's relative tangential velocity.
fn tangential_velocity(
    n: [f64; 3],
    vrel: [f64; 3],
    ri: f64,
    rj: f64,
    wi: [f64; 3],
    wj: [f64; 3],
) -> [f64; 3] {
    let vn = dot3(vrel, n);
    let w: [f64; 3] = std::array::from_fn(|a| ri * wi[a] + rj * wj[a]);
    let nw = cross(n, w);
    std::array::from_fn(|a| vrel[a] - vn * n[a] + nw[a])
}

/// Particle velocities: translational at half step and predicted, angular likewise (empty
/// without friction).
pub struct Velocities<'a> {
    pub half: &'a [[f64; 3]],
    pub est: &'a [[f64; 4]],
    pub omega_half: &'a [[f64; 3]],
    pub omega_est: &'a [[f64; 3]],
}

/// The normal law of the pass: Hooke's (`law`, also the strain rate) or Hertz's.
#[derive(Clone, Copy)]
pub struct NormalPass<'a> {
    pub law: Law<f64>,
    pub hertz: Option<HertzLaw>,
    /// The particles' masses (Hertz's m_eff).
    pub mass: &'a [f64],
}

/// The pairs' forces, torques and springs (`t`: the tangential law, with friction).
pub fn pair_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    v: &Velocities,
    edges: &Edges<f64>,
    np: &NormalPass,
    t: Option<&Tangential>,
    out: &mut [PairOut],
) {
    let law = &np.law;
    for (k, (o, &[i, j])) in out.iter_mut().zip(pairs).enumerate() {
        let (i, j) = (i as usize, j as usize);
        let (xi, xj) = (pos[i], pos[j]);
        let d = edges.separation(xi, xj);
        let (vi, vj) = (v.est[i], v.est[j]);
        let (vi3, vj3) = ([vi[0], vi[1], vi[2]], [vj[0], vj[1], vj[2]]);
        let (c, damp) = match &np.hertz {
            None => (
                normal(d, dot3(d, d), xi[3] + xj[3], vi3, vj3, law),
                law.gamma,
            ),
            Some(h) => hertz(
                d,
                dot3(d, d),
                [xi[3], xj[3]],
                [np.mass[i], np.mass[j]],
                vi3,
                vj3,
                law.rate,
                h,
            ),
        };
        let n: [f64; 3] = d.map(|x| x * c.inv);
        let mut force = n.map(|x| c.fnorm * x);
        let mut torque = [[0.0; 3]; 2];
        let mut spring = None;
        if let (Some(t), true) = (t, c.overlap > 0.0) {
            let gamma_t = t.gamma_t * damp;
            let rel = |a: [f64; 3], b: [f64; 3]| -> [f64; 3] {
                std::array::from_fn(|k| a[k] - b[k] + law.rate[k] * d[k])
            };
            let (ri, rj) = (xi[3], xj[3]);
            let mut s = t.old[k];
            if t.update {
                // Into the tangent plane, its length kept (the contact has turned).
                let along = dot3(s, n);
                if along != 0.0 {
                    let len = dot3(s, s).sqrt();
                    let p: [f64; 3] = std::array::from_fn(|k| s[k] - along * n[k]);
                    let plen = dot3(p, p).sqrt();
                    s = if plen > 0.0 {
                        p.map(|x| x * (len / plen))
                    } else {
                        [0.0; 3]
                    };
                }
                let vh = tangential_velocity(
                    n,
                    rel(v.half[i], v.half[j]),
                    ri,
                    rj,
                    v.omega_half[i],
                    v.omega_half[j],
                );
                for k in 0..3 {
                    s[k] += vh[k] * t.dt;
                }
            }
            let ve = tangential_velocity(n, rel(vi3, vj3), ri, rj, v.omega_est[i], v.omega_est[j]);
            let mut ft: [f64; 3] = std::array::from_fn(|k| -t.kt * s[k] - gamma_t * ve[k]);
            let cap = t.friction.mu * c.fnorm.abs();
            let mag = dot3(ft, ft).sqrt();
            if mag > cap {
                if dot3(s, s) != 0.0 {
                    let u = ft.map(|x| x / mag);
                    s = std::array::from_fn(|k| -(cap * u[k] + gamma_t * ve[k]) / t.kt);
                    ft = u.map(|x| x * cap);
                } else {
                    ft = [0.0; 3];
                }
            }
            let tor = cross(n, ft);
            let arm = [ri - 0.5 * c.overlap, rj - 0.5 * c.overlap];
            for side in 0..2 {
                torque[side] = tor.map(|x| -arm[side] * x);
            }
            for k in 0..3 {
                force[k] += ft[k];
            }
            spring = Some(s);
        }
        let bad = c.overlap > xi[3].min(xj[3]) || !force.iter().all(|x| x.is_finite());
        *o = PairOut {
            force,
            fnorm: c.fnorm,
            overlap: c.overlap,
            torque,
            spring,
            bad,
        };
    }
}

/// The springs the pass leaves, in pair order, each oriented from the smaller id (the state
/// writes them sorted by ids: its bytes depend on neither the storage order nor the list).
pub fn springs(pairs: &[[u32; 2]], out: &[PairOut], id: &[u32]) -> Vec<Spring> {
    pairs
        .iter()
        .zip(out)
        .filter_map(|(&[i, j], o)| {
            let s = o.spring?;
            let (a, b) = (id[i as usize], id[j as usize]);
            Some(if a < b {
                Spring { i: a, j: b, xi: s }
            } else {
                Spring {
                    i: b,
                    j: a,
                    xi: s.map(|x| -x),
                }
            })
        })
        .collect()
}

/// The torque on particle `i`: its list entries' torques in list order.
pub fn torque_of(i: usize, off: &[u32], entry_pair: &[u32], out: &[PairOut]) -> [f64; 3] {
    let mut tq = [0.0; 3];
    for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
        let side = usize::from(e & NEGATED != 0);
        let t = out[(e & !NEGATED) as usize].torque[side];
        for k in 0..3 {
            tq[k] += t[k];
        }
    }
    tq
}
