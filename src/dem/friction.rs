//! The frictional contact, and the scalar contact pass for a material the frictionless
//! vector passes do not cover: a frictional one (`Material::friction`), a Hertz one
//! (`Material::normal`), or both. The normal law of `contact` (Hooke's or Hertz's) plus,
//! with friction, a tangential spring with history, capped by Coulomb, and the torques it
//! exerts.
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
//! [`frictional`] is that law, written once over [`Lanes`] like `contact::normal`: the
//! scalar pass here (Hertz contacts, the tails, machines without AVX, measurements) and the
//! AVX pass of frictional Hooke contacts (`kernels`, four pairs a register) evaluate it and
//! give the same bits. Springs are looked up by particle ids, so they survive list
//! rebuilds, storage reordering, checkpoints and restarts.

use super::contact::{hertz, normal, Edges, HertzLaw, Law, Normal};
use super::kernels::lanes::{dot3, Lanes};
use super::neighbor::NEGATED;
use super::state::{Spring, State};
use crate::material::Friction;

/// The tangential law of a pass, the same for every pair.
#[derive(Clone, Copy)]
pub struct Tangential {
    pub friction: Friction,
    /// k_t [kg/s²] and γ_t over the normal dashpot's prefactor.
    pub kt: f64,
    pub gamma_t: f64,
    pub dt: f64,
    /// Whether the springs advance (a step) or are only read (the first force call, a
    /// measurement).
    pub update: bool,
}

impl Tangential {
    /// The tangential law of `s`'s material (its springs advanced when `update`).
    pub fn of(s: &State, dt: f64, friction: Friction, update: bool) -> Tangential {
        let m = &s.material;
        Tangential {
            friction,
            kt: friction.kt_over_kn * m.stiffness(),
            gamma_t: friction.damping_t_over_n,
            dt,
            update,
        }
    }

    pub fn splat<T: Lanes>(&self) -> TangentialLanes<T> {
        TangentialLanes {
            mu: T::splat(self.friction.mu),
            kt: T::splat(self.kt),
            gamma_t: T::splat(self.gamma_t),
            dt: T::splat(self.dt),
            update: self.update,
        }
    }
}

/// [`Tangential`] in every lane.
#[derive(Clone, Copy)]
pub struct TangentialLanes<T> {
    pub mu: T,
    pub kt: T,
    pub gamma_t: T,
    pub dt: T,
    pub update: bool,
}

/// What a pair's two particles bring to [`frictional`], per lane: radii, half-step and
/// predicted velocities (translational relative to nothing: the law subtracts the affine
/// flow) and spins.
#[derive(Clone, Copy)]
pub struct Sides<T> {
    pub r: [T; 2],
    pub v_half: [[T; 3]; 2],
    pub v_est: [[T; 3]; 2],
    pub w_half: [[T; 3]; 2],
    pub w_est: [[T; 3]; 2],
}

/// A contact counts as sliding where its tangential force reaches this fraction of the
/// Coulomb cap μ|f_n|: a measurement evaluates the stored spring with the current (not the
/// step's predicted) velocities, so a contact the step left on the cap reads a hair below
/// it as often as above.
pub const AT_CAP: f64 = 0.999;

/// A frictional contact's result, per lane: the force on i (normal and tangential), the
/// torques on i and j, the spring it leaves (oriented i → j; +0 where the pair does not
/// touch), whether it touches, and whether its tangential force reaches [`AT_CAP`] of the
/// Coulomb cap (meaningful where it touches).
#[derive(Clone, Copy)]
pub struct Frictional<T: Lanes> {
    pub force: [T; 3],
    pub torque: [[T; 3]; 2],
    pub spring: [T; 3],
    pub touching: T::Mask,
    pub slides: T::Mask,
}

#[inline(always)]
fn cross<T: Lanes>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// a − b + rate ⊙ d: a relative velocity relative to the affine flow.
#[inline(always)]
fn relative<T: Lanes>(a: [T; 3], b: [T; 3], rate: [T; 3], d: [T; 3]) -> [T; 3] {
    let mut v = a;
    for k in 0..3 {
        v[k] = a[k] - b[k] + rate[k] * d[k];
    }
    v
}

/// The contact point's relative tangential velocity.
#[inline(always)]
fn tangential_velocity<T: Lanes>(
    n: [T; 3],
    vrel: [T; 3],
    r: [T; 2],
    wi: [T; 3],
    wj: [T; 3],
) -> [T; 3] {
    let vn = dot3(vrel, n);
    let mut w = wi;
    for a in 0..3 {
        w[a] = r[0] * wi[a] + r[1] * wj[a];
    }
    let nw = cross(n, w);
    let mut vt = vrel;
    for a in 0..3 {
        vt[a] = vrel[a] - vn * n[a] + nw[a];
    }
    vt
}

/// The frictional law of a pair with branch vector `d` and normal contact `c` (its
/// dashpot's prefactor `damp`), starting from the spring `old` (oriented i → j). Selects
/// stand where the scalar law branches (a lane that does not touch computes and discards);
/// a group in which no pair touches skips the tangential arithmetic. No closures: the AVX
/// pass inlines this into its `target_feature` function, and a closure would be a function
/// without them in an unoptimised build.
#[inline(always)]
pub fn frictional<T: Lanes>(
    d: [T; 3],
    c: &Normal<T>,
    damp: T,
    rate: [T; 3],
    sides: &Sides<T>,
    old: [T; 3],
    t: &TangentialLanes<T>,
) -> Frictional<T> {
    let zero = T::splat(0.0);
    let mut n = d;
    let mut fnormal = d;
    for k in 0..3 {
        n[k] = d[k] * c.inv;
        fnormal[k] = c.fnorm * n[k];
    }
    let touching = c.overlap.gt(zero);
    if !T::any(touching) {
        return Frictional {
            force: fnormal,
            torque: [[zero; 3]; 2],
            spring: [zero; 3],
            touching,
            slides: touching,
        };
    }
    let gamma_t = t.gamma_t * damp;
    let r = sides.r;
    let mut s = old;
    if t.update {
        // Into the tangent plane, its length kept (the contact has turned).
        let along = dot3(s, n);
        let len = dot3(s, s).sqrt();
        let mut p = s;
        for k in 0..3 {
            p[k] = s[k] - along * n[k];
        }
        let plen = dot3(p, p).sqrt();
        let ratio = len / plen;
        let (turned, kept) = (along.ne(zero), plen.gt(zero));
        let vrel = relative(sides.v_half[0], sides.v_half[1], rate, d);
        let vh = tangential_velocity(n, vrel, r, sides.w_half[0], sides.w_half[1]);
        for k in 0..3 {
            let sk = T::select(turned, T::keep(kept, p[k] * ratio), s[k]);
            s[k] = sk + vh[k] * t.dt;
        }
    }
    let vrel = relative(sides.v_est[0], sides.v_est[1], rate, d);
    let ve = tangential_velocity(n, vrel, r, sides.w_est[0], sides.w_est[1]);
    let mut ft = s;
    for k in 0..3 {
        ft[k] = t.kt.flip() * s[k] - gamma_t * ve[k];
    }
    let cap = t.mu * c.fnorm.abs();
    let mag = dot3(ft, ft).sqrt();
    // Sliding: the force cut to the cap, the spring reset to the one that gives it (a
    // contact without a spring slides freely).
    // Most contacts of a packing stick: a group in which none slides skips the divisions.
    let slides = mag.gt(cap);
    let at_cap = mag.ge(cap * T::splat(AT_CAP));
    if T::any(slides) {
        let sprung = dot3(s, s).ne(zero);
        for k in 0..3 {
            let u = ft[k] / mag;
            let reset = (cap * u + gamma_t * ve[k]).flip() / t.kt;
            s[k] = T::select(slides, T::select(sprung, reset, s[k]), s[k]);
            ft[k] = T::select(slides, T::keep(sprung, u * cap), ft[k]);
        }
    }
    let tor = cross(n, ft);
    let half = T::splat(0.5);
    let arm = [r[0] - half * c.overlap, r[1] - half * c.overlap];
    let mut out = Frictional {
        force: fnormal,
        torque: [[zero; 3]; 2],
        spring: s,
        touching,
        slides: at_cap,
    };
    for k in 0..3 {
        out.force[k] = T::select(touching, fnormal[k] + ft[k], fnormal[k]);
        out.spring[k] = T::keep(touching, s[k]);
        for side in 0..2 {
            out.torque[side][k] = T::keep(touching, arm[side].flip() * tor[k]);
        }
    }
    out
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
    /// At the Coulomb cap (a touching frictional pair only).
    pub sliding: bool,
    pub bad: bool,
}

/// The state's springs (any order) laid out one per pair of `pairs` (storage slots i < j),
/// oriented i → j, zero where a pair has none, and whether it has one: looked up by ids
/// once per list build, so a step reads its pair's spring directly.
pub fn align(pairs: &[[u32; 2]], id: &[u32], springs: &[Spring]) -> (Vec<[f64; 3]>, Vec<bool>) {
    let mut sorted: Vec<&Spring> = springs.iter().collect();
    sorted.sort_unstable_by_key(|s| (s.i, s.j));
    pairs
        .iter()
        .map(|&[i, j]| {
            let (a, b) = (id[i as usize], id[j as usize]);
            match sorted.binary_search_by_key(&(a.min(b), a.max(b)), |s| (s.i, s.j)) {
                Ok(k) if a < b => (sorted[k].xi, true),
                Ok(k) => (sorted[k].xi.map(|x| -x), true),
                Err(_) => ([0.0; 3], false),
            }
        })
        .unzip()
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

/// One pair's contact (storage slots `i`, `j`; `old` its spring at the start of the step,
/// oriented i → j; `t`: the tangential law, with friction).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pair(
    i: usize,
    j: usize,
    old: [f64; 3],
    pos: &[[f64; 4]],
    v: &Velocities,
    edges: &Edges<f64>,
    np: &NormalPass,
    t: Option<&TangentialLanes<f64>>,
) -> PairOut {
    let law = &np.law;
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
    let (force, torque, spring, sliding) = match t {
        Some(t) => {
            let sides = Sides {
                r: [xi[3], xj[3]],
                v_half: [v.half[i], v.half[j]],
                v_est: [vi3, vj3],
                w_half: [v.omega_half[i], v.omega_half[j]],
                w_est: [v.omega_est[i], v.omega_est[j]],
            };
            let f = frictional(d, &c, damp, law.rate, &sides, old, t);
            let sliding = f.touching && f.slides;
            (f.force, f.torque, f.touching.then_some(f.spring), sliding)
        }
        None => (d.map(|x| c.fnorm * (x * c.inv)), [[0.0; 3]; 2], None, false),
    };
    let bad = c.overlap > xi[3].min(xj[3]) || !force.iter().all(|x| x.is_finite());
    PairOut {
        force,
        fnorm: c.fnorm,
        overlap: c.overlap,
        torque,
        spring,
        sliding,
        bad,
    }
}

/// The pairs' contacts as a measurement reads them: every field of [`PairOut`] (`old`: the
/// springs one per pair, empty without friction).
#[allow(clippy::too_many_arguments)]
pub fn pair_pass(
    pairs: &[[u32; 2]],
    old: &[[f64; 3]],
    pos: &[[f64; 4]],
    v: &Velocities,
    edges: &Edges<f64>,
    np: &NormalPass,
    t: Option<&Tangential>,
    out: &mut [PairOut],
) {
    let t = t.map(Tangential::splat::<f64>);
    for (k, (o, &[i, j])) in out.iter_mut().zip(pairs).enumerate() {
        let s = old.get(k).copied().unwrap_or([0.0; 3]);
        *o = pair(i as usize, j as usize, s, pos, v, edges, np, t.as_ref());
    }
}

/// What a step keeps of each pair, one slot per pair of the pass: the force on i, and with
/// friction the torques on i and on j, the spring (in: at the start of the step; out: the
/// one it leaves, zero where the pair does not touch, when the pass advances them) and
/// whether the pair touches (has a spring). Compact arrays: the gathers read them at
/// random, the state's springs in order.
pub struct StepOut<'a> {
    pub force: &'a mut [[f64; 3]],
    pub torque_i: &'a mut [[f64; 3]],
    pub torque_j: &'a mut [[f64; 3]],
    pub xi: &'a mut [[f64; 3]],
    pub touching: &'a mut [bool],
}

/// A step's scalar pair pass: [`pair`] for every pair, into `out`. False if a pair failed
/// (an overlap beyond the smaller radius, or a non-finite force).
pub fn step_pass(
    pairs: &[[u32; 2]],
    pos: &[[f64; 4]],
    v: &Velocities,
    edges: &Edges<f64>,
    np: &NormalPass,
    t: Option<&Tangential>,
    out: StepOut,
) -> bool {
    let mut ok = true;
    let t = t.map(Tangential::splat::<f64>);
    // Only a step moves the springs on; the first force call reads them and leaves them.
    let advance = t.is_some_and(|t| t.update);
    for (k, &[i, j]) in pairs.iter().enumerate() {
        let old = if t.is_some() { out.xi[k] } else { [0.0; 3] };
        let o = pair(i as usize, j as usize, old, pos, v, edges, np, t.as_ref());
        ok &= !o.bad;
        out.force[k] = o.force;
        if t.is_some() {
            out.torque_i[k] = o.torque[0];
            out.torque_j[k] = o.torque[1];
        }
        if advance {
            out.xi[k] = o.spring.unwrap_or([0.0; 3]);
            out.touching[k] = o.spring.is_some();
        }
    }
    ok
}

/// The springs a step leaves (`xi`, `touching`: [`StepOut`]'s), in pair order, each
/// oriented from the smaller id, into `into` (its allocation kept: a step writes them all).
/// The state writes them sorted by ids: its bytes depend on neither the storage order nor
/// the list.
pub fn springs_into(
    into: &mut Vec<Spring>,
    pairs: &[[u32; 2]],
    xi: &[[f64; 3]],
    touching: &[bool],
    id: &[u32],
) {
    // Every pair written, the cursor moved on by those that touch: no branch on a flag
    // that is true for four pairs in five.
    let n = pairs.len().min(xi.len()).min(touching.len());
    into.resize(
        n,
        Spring {
            i: 0,
            j: 0,
            xi: [0.0; 3],
        },
    );
    let mut w = 0;
    for k in 0..n {
        let [i, j] = pairs[k];
        let (a, b) = (id[i as usize], id[j as usize]);
        let s = xi[k];
        into[w] = if a < b {
            Spring { i: a, j: b, xi: s }
        } else {
            Spring {
                i: b,
                j: a,
                xi: s.map(|x| -x),
            }
        };
        w += usize::from(touching[k]);
    }
    into.truncate(w);
}

/// The torque on particle `i`: its list entries' torques ([`StepOut`]'s) in list order.
pub fn torque_of(i: usize, off: &[u32], entry_pair: &[u32], torque: [&[[f64; 3]]; 2]) -> [f64; 3] {
    let mut tq = [0.0; 3];
    for &e in &entry_pair[off[i] as usize..off[i + 1] as usize] {
        let side = usize::from(e & NEGATED != 0);
        let t = torque[side][(e & !NEGATED) as usize];
        for k in 0..3 {
            tq[k] += t[k];
        }
    }
    tq
}
