//! Section 5's macroscopic model: every quantity a function of φ and the history-dependent
//! jamming density φ_J(H), which evolves with the protocol.
//!
//! φ_J(H):
//! - isotropic loading of cycle M to φ: φ_J = max(φ_J, eq:strexp(M) with φ_J^∞ from
//!   eq:asymptoticrelation at φ_max = φ); unloading leaves it unchanged;
//! - pure shear from φ_J⁰: inserting eq:scalejamming into eq:scalejamming2 gives
//!   φ_J(ε) = φ_c + (φ_J⁰ − φ_c)·exp[−(ε/ε⁰)^α], ε the strain sheared since the start;
//! - a reversal of a state with φ ≤ φ_cr sets φ_J = φ_cr, and from there
//!   φ_J(ε′) = φ_c + (φ_cr − φ_c)·exp[−(ε′/ε⁰,R)^α] (`eq:scalejamming_cr`), ε′ since the
//!   reversal; above φ_cr the state resists reversal and φ_J keeps decaying with the total
//!   strain sheared.
//!
//! Quantities (zero for φ ≤ φ_J(H)): C* (`eq:cstareqn`), f_NR (`eq:fNReqn`), p
//! (`eq:pstareqn`, with C = C*·f_NR), and under shear τ/p and F_d from `eq:stressratioeqn`
//! and `eq:fabriceqn` with their parameters from `eq:QaQceqn` at φ/φ_J(H), each half cycle
//! starting from the previous half's last value and heading for ±its saturation (the sign
//! of the half cycle). Where the state is unjammed τ/p is undefined (NaN) and F_d = 0.

use super::constants::Constants;
use crate::fit::relations::{approach, asymptotic, c_star, f_nr, pressure, strexp};

/// The model's state and quantities at one point of a protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Isotropic: cycle (1…); shear: half cycle (0…).
    pub cycle: u64,
    /// +1 loading, −1 unloading (isotropic) or the shear direction.
    pub branch: i64,
    pub phi: f64,
    /// Shear strain ε_d (0 in isotropic protocols).
    pub eps_d: f64,
    pub phi_j: f64,
    pub c_star: f64,
    pub f_nr: f64,
    pub c: f64,
    pub p: f64,
    pub ratio: f64,
    pub fd: f64,
}

pub struct Model {
    pub k: Constants,
}

impl Model {
    pub fn new(k: Constants) -> Model {
        Model { k }
    }

    /// C*, f_NR, C and p at φ for jamming density φ_J (all zero when φ ≤ φ_J).
    pub fn isotropic(&self, phi: f64, phi_j: f64) -> (f64, f64, f64, f64) {
        let k = &self.k;
        if phi <= phi_j {
            return (0.0, 0.0, 0.0, 0.0);
        }
        let cs = c_star(k.c0, k.c1, k.theta, phi, phi_j);
        let f = f_nr(k.fnr_a, k.fnr_v, phi, phi_j).max(0.0);
        let c = cs * f;
        (cs, f, c, pressure(k.p0, k.gamma_p, phi, c, phi_j))
    }

    /// The model's point at φ with jamming density φ_J on an isotropic branch.
    pub fn isotropic_point(&self, phi: f64, phi_j: f64, cycle: u64, branch: i64) -> Point {
        let (c_star, f_nr, c, p) = self.isotropic(phi, phi_j);
        Point {
            cycle,
            branch,
            phi,
            eps_d: 0.0,
            phi_j,
            c_star,
            f_nr,
            c,
            p,
            ratio: f64::NAN,
            fd: 0.0,
        }
    }

    /// φ_J after loading cycle M has reached φ (from φ_J before it).
    pub fn phi_j_loading(&self, phi_j: f64, phi: f64, m: u64) -> f64 {
        let k = &self.k;
        if phi <= k.phi_c {
            return phi_j;
        }
        let inf = asymptotic(k.phi_c, k.alpha_max, k.beta, phi);
        phi_j.max(strexp(inf, k.phi_c, k.mu, k.beta_i, m as f64))
    }

    /// φ_J(ε) of the first shear from φ_J⁰ (`eq:scalejamming2` with ε_SJ from
    /// `eq:scalejamming`).
    pub fn phi_j_shear(&self, phi_j0: f64, eps: f64) -> f64 {
        let k = &self.k;
        k.phi_c + (phi_j0 - k.phi_c) * (-(eps / k.eps0).powf(k.alpha)).exp()
    }

    /// φ_J at strain ε′ after a reversal of a state below φ_cr (`eq:scalejamming_cr`).
    pub fn phi_j_after_reversal(&self, eps: f64) -> f64 {
        let k = &self.k;
        k.phi_c + (k.phi_cr - k.phi_c) * (-(eps / k.eps0_r).powf(k.alpha)).exp()
    }

    /// M cycles φ_t → φ_max → φ_t in steps of `dphi`, from jamming density `phi_j0`.
    pub fn isotropic_cycles(
        &self,
        phi_t: f64,
        phi_max: f64,
        cycles: u64,
        dphi: f64,
        phi_j0: f64,
    ) -> Vec<Point> {
        let n = ((phi_max - phi_t) / dphi).ceil().max(1.0) as usize;
        let mut out = Vec::new();
        let mut phi_j = phi_j0;
        for m in 1..=cycles {
            for (branch, range) in [
                (1i64, (0..=n).collect::<Vec<_>>()),
                (-1, (0..=n).rev().collect()),
            ] {
                for i in range {
                    let phi = phi_t + (phi_max - phi_t) * i as f64 / n as f64;
                    if branch == 1 {
                        phi_j = self.phi_j_loading(phi_j, phi, m);
                    }
                    out.push(self.isotropic_point(phi, phi_j, m, branch));
                }
            }
        }
        out
    }

    /// Isochoric shear at φ from φ_J⁰: the first loading to +amplitude, then half cycles
    /// between ±amplitude, `cycles` full cycles, sampled every `deps`.
    pub fn shear_cycles(
        &self,
        phi: f64,
        phi_j0: f64,
        amplitude: f64,
        cycles: u64,
        deps: f64,
    ) -> Vec<Point> {
        let mut path = vec![(0u64, 0.0)];
        for h in 0..2 * cycles {
            let dir = if h % 2 == 0 { 1.0 } else { -1.0 };
            let (from, len) = if h == 0 {
                (0.0, amplitude)
            } else {
                (-dir * amplitude, 2.0 * amplitude)
            };
            let steps = (len / deps).ceil().max(1.0) as usize;
            for s in 1..=steps {
                path.push((h, from + dir * len * s as f64 / steps as f64));
            }
        }
        let mut sh = Shear::new(phi, phi_j0);
        path.iter().map(|&(h, e)| sh.at(self, h, e)).collect()
    }
}

/// The model along a shear path given sample by sample (a DEM series' ε_d): reversals are
/// where the direction of ε_d changes.
pub struct Shear {
    phi: f64,
    phi_j0: f64,
    /// Strain sheared since the start, and since the last reversal below φ_cr.
    total: f64,
    since: f64,
    reversed: bool,
    last_eps: Option<f64>,
    dir: f64,
    half: Option<u64>,
    /// τ/p and F_d: now, and at the start of the current half cycle.
    ratio: f64,
    fd: f64,
    start: (f64, f64, f64),
}

impl Shear {
    pub fn new(phi: f64, phi_j0: f64) -> Shear {
        Shear {
            phi,
            phi_j0,
            total: 0.0,
            since: 0.0,
            reversed: false,
            last_eps: None,
            dir: 1.0,
            half: None,
            ratio: 0.0,
            fd: 0.0,
            start: (0.0, 0.0, 0.0),
        }
    }

    /// The model at strain ε_d, the sample of half cycle `half` (a new half cycle begins
    /// where `half` changes).
    pub fn at(&mut self, m: &Model, half: u64, eps: f64) -> Point {
        let k = &m.k;
        let de = self.last_eps.map_or(0.0, |l| (eps - l).abs());
        if let Some(l) = self.last_eps {
            if self.half != Some(half) {
                // A reversal: the new half cycle starts at the previous sample.
                self.dir = if eps >= l { 1.0 } else { -1.0 };
                if self.phi <= k.phi_cr {
                    self.reversed = true;
                    self.since = 0.0;
                }
                let r = if self.ratio.is_nan() { 0.0 } else { self.ratio };
                self.start = (l, r, self.fd);
            }
        }
        self.half = Some(half);
        self.last_eps = Some(eps);
        self.total += de;
        self.since += de;
        let phi = self.phi;
        let phi_j = if self.reversed {
            m.phi_j_after_reversal(self.since)
        } else {
            m.phi_j_shear(self.phi_j0, self.total)
        };
        let (cs, f, c, p) = m.isotropic(phi, phi_j);
        let along = (eps - self.start.0).abs();
        if phi > phi_j {
            let rmax = self.dir * k.ratio_max.at(phi, phi_j);
            let fmax = self.dir * k.fd_max.at(phi, phi_j);
            self.ratio = approach(rmax, self.start.1, k.beta_s.at(phi, phi_j), along);
            self.fd = approach(fmax, self.start.2, k.beta_f.at(phi, phi_j), along);
        } else {
            self.ratio = f64::NAN;
            self.fd = 0.0;
        }
        Point {
            cycle: half,
            branch: self.dir as i64,
            phi,
            eps_d: eps,
            phi_j,
            c_star: cs,
            f_nr: f,
            c,
            p,
            ratio: self.ratio,
            fd: self.fd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Model {
        Model::new(Constants::paper())
    }

    #[test]
    fn equations_match_hand_computed_values() {
        let m = model();
        // C* = 6 + 8.5·(0.67/0.66 − 1)^0.58 = 6 + 8.5·0.0151515^0.58.
        let (cs, f, c, p) = m.isotropic(0.67, 0.66);
        let x: f64 = 0.67 / 0.66 - 1.0;
        assert!((cs - (6.0 + 8.5 * x.powf(0.58))).abs() < 1e-12);
        assert!((f - (1.0 - 0.13 * (-15.0 * x).exp())).abs() < 1e-12);
        assert!((c - cs * f).abs() < 1e-12);
        let ev = (0.67f64 / 0.66).ln();
        assert!(
            (p - 0.67 * c / 0.66 * 0.042 * ev).abs() < 1e-15,
            "γ_p = 0 in the paper"
        );
        // Below φ_J everything vanishes.
        assert_eq!(m.isotropic(0.65, 0.66), (0.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn shear_jamming_density_has_the_papers_limits() {
        let m = model();
        let (phi, phi_j0) = (0.6584, 0.6652);
        let k = &m.k;
        // ε_SJ from eq:scalejamming.
        let x = (phi - k.phi_c) / (phi_j0 - k.phi_c);
        let eps_sj = k.eps0 * (-x.ln()).powf(1.0 / k.alpha);
        assert!((m.phi_j_shear(phi_j0, 0.0) - phi_j0).abs() < 1e-15);
        assert!((m.phi_j_shear(phi_j0, eps_sj) - phi).abs() < 1e-12);
        assert!((m.phi_j_shear(phi_j0, 50.0) - k.phi_c).abs() < 1e-12);
        // The same through eq:scalejamming2 written with ε_SJ.
        let e = 0.05;
        let direct =
            crate::fit::relations::phi_j_under_shear(phi, k.phi_c, eps_sj, e, k.eps0, k.alpha);
        assert!((m.phi_j_shear(phi_j0, e) - direct).abs() < 1e-12);
        assert!((m.phi_j_after_reversal(0.0) - k.phi_cr).abs() < 1e-15);
    }

    #[test]
    fn cycles_raise_phi_j_and_unloading_keeps_it() {
        let m = model();
        let pts = m.isotropic_cycles(0.64, 0.73, 3, 1e-3, m.k.phi_c);
        let end_of = |c: u64| pts.iter().rfind(|p| p.cycle == c).unwrap().phi_j;
        assert!(end_of(1) < end_of(2) && end_of(2) < end_of(3));
        // Cycle 1 ends at eq:strexp(M = 1) with φ_J^∞ of φ_max.
        let k = &m.k;
        let want = strexp(
            asymptotic(k.phi_c, k.alpha_max, k.beta, 0.73),
            k.phi_c,
            k.mu,
            k.beta_i,
            1.0,
        );
        assert!((end_of(1) - want).abs() < 1e-12);
        for w in pts.windows(2) {
            if w[1].branch == -1 && w[0].cycle == w[1].cycle {
                assert_eq!(w[0].phi_j, w[1].phi_j, "unloading leaves φ_J unchanged");
            }
        }
        // Loading pressure is above unloading pressure at the same φ (hysteresis).
        let at = |b: i64, phi: f64| {
            pts.iter()
                .find(|p| p.cycle == 1 && p.branch == b && (p.phi - phi).abs() < 1e-9)
                .unwrap()
                .p
        };
        assert!(at(1, 0.68) > at(-1, 0.68));
    }

    #[test]
    fn a_state_below_phi_j_shear_jams_and_reversal_unjams_it() {
        let m = model();
        let pts = m.shear_cycles(0.6584, 0.6652, 0.3, 3, 1e-3);
        assert_eq!(pts[0].p, 0.0, "unjammed before shear");
        let jam = pts.iter().find(|p| p.p > 0.0).unwrap();
        assert_eq!(jam.cycle, 0, "jams on the first loading");
        // One sample (10⁻³) after the first reversal φ_J ≈ φ_cr > φ: unjammed again.
        let after = pts.iter().find(|p| p.cycle == 1).unwrap();
        assert!(
            (after.phi_j - m.k.phi_cr).abs() < 1e-5 && after.p == 0.0,
            "{after:?}"
        );
        // τ/p saturates with the half cycle's sign.
        let end0 = pts.iter().rfind(|p| p.cycle == 0).unwrap();
        let end1 = pts.iter().rfind(|p| p.cycle == 1).unwrap();
        assert!(
            end0.ratio > 0.0 && end1.ratio < 0.0,
            "{} {}",
            end0.ratio,
            end1.ratio
        );
    }
}
