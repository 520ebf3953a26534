//! The fit's input: every analyse.iso and analyse.shear output of the scene, as rows.

use std::collections::BTreeSet;

use crate::pipeline::stage::{Ctx, StageError};
use crate::pipeline::table::Table;
#[derive(Clone)]
pub(super) struct Iso {
    pub seed: u64,
    pub phi_max: f64,
    pub cycle: u64,
    pub phi_j: f64,
    pub se: f64,
}

#[derive(Clone)]
pub(super) struct Point {
    pub seed: u64,
    pub phi: f64,
    pub phi_j: f64,
    pub p: f64,
    pub c: f64,
    pub c_star: f64,
    pub f_nr: f64,
}

#[derive(Clone)]
pub(super) struct ShearExp {
    pub seed: u64,
    pub phi_max: f64,
    pub phi: f64,
    pub eps_sj: [f64; 3],
    pub rejammed: u64,
    pub resisted: u64,
    pub eps_sj_r: f64,
    pub growth: [(f64, f64); 4],
    /// The initial values (τ/p)⁰ and F_d⁰ of the growth fits: a fit whose maximum lies below
    /// its start describes a decay, not a growth.
    pub start: [f64; 2],
}

#[derive(Clone)]
pub(super) struct Sat {
    pub seed: u64,
    pub phi_max: f64,
    pub phi: f64,
    pub p: f64,
    pub tau: f64,
    pub c: f64,
    pub c_star: f64,
    pub f_nr: f64,
    pub relaxed: bool,
}

#[derive(Clone, Default)]
pub(super) struct Data {
    pub iso: Vec<Iso>,
    pub points: Vec<Point>,
    pub shear: Vec<ShearExp>,
    pub sat: Vec<Sat>,
}

impl ShearExp {
    /// Whether growth quantity `g` (in `names::GROWTH` order) comes from a rising fit: a
    /// growth rate needs its maximum above its start; the maxima themselves always count.
    pub fn rises(&self, g: usize) -> bool {
        match g {
            1 => self.start[0] < self.growth[0].0,
            3 => self.start[1] < self.growth[2].0,
            _ => true,
        }
    }
}

impl Data {
    pub(super) fn of_seed(&self, s: u64) -> Data {
        Data {
            iso: self.iso.iter().filter(|r| r.seed == s).cloned().collect(),
            points: self
                .points
                .iter()
                .filter(|r| r.seed == s)
                .cloned()
                .collect(),
            shear: self.shear.iter().filter(|r| r.seed == s).cloned().collect(),
            sat: self.sat.iter().filter(|r| r.seed == s).cloned().collect(),
        }
    }

    pub(super) fn seeds(&self) -> BTreeSet<u64> {
        self.iso
            .iter()
            .map(|r| r.seed)
            .chain(self.shear.iter().map(|r| r.seed))
            .collect()
    }

    pub(super) fn phi_maxes(&self) -> Vec<f64> {
        let mut v: Vec<f64> = self.iso.iter().map(|r| r.phi_max).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    }
}

fn labelled(t: &Table, input: &str) -> Result<(Vec<u64>, Vec<f64>), StageError> {
    let (seed, pm) = (t.get_u64("seed")?.to_vec(), t.get_f64("phi_max")?.to_vec());
    if pm.iter().any(|v| v.is_nan()) {
        return Err(StageError::Input(format!(
            "input '{input}' has no φ_max label (set labels.phi_max of its analyse stage)"
        )));
    }
    Ok((seed, pm))
}

pub(super) fn read(ctx: &Ctx) -> Result<Data, StageError> {
    let mut d = Data::default();
    for input in ctx.inputs_with_prefix("iso/") {
        let t = ctx.input_table(&input, "phi_j")?;
        let (seed, pm) = labelled(&t, &input)?;
        let (cy, ok) = (t.get_u64("cycle")?, t.get_bool("converged")?);
        let (pj, se) = (t.get_f64("phi_j")?, t.get_f64("phi_j_se")?);
        for k in 0..t.rows() {
            if ok[k] {
                d.iso.push(Iso {
                    seed: seed[k],
                    phi_max: pm[k],
                    cycle: cy[k],
                    phi_j: pj[k],
                    se: se[k],
                });
            }
        }
        let b = ctx.input_table(&input, "branches")?;
        let seed = b.get_u64("seed")?;
        let (phi, pj, p) = (b.get_f64("phi")?, b.get_f64("phi_j")?, b.get_f64("p")?);
        let (c, cs, f) = (b.get_f64("c")?, b.get_f64("c_star")?, b.get_f64("f_nr")?);
        for k in 0..b.rows() {
            d.points.push(Point {
                seed: seed[k],
                phi: phi[k],
                phi_j: pj[k],
                p: p[k],
                c: c[k],
                c_star: cs[k],
                f_nr: f[k],
            });
        }
    }
    for input in ctx.inputs_with_prefix("shear/") {
        let s = ctx.input_table(&input, "summary")?;
        let (seed, pm) = labelled(&s, &input)?;
        let g = |n: &str| -> Result<f64, StageError> { Ok(s.get_f64(n)?[0]) };
        d.shear.push(ShearExp {
            seed: seed[0],
            phi_max: pm[0],
            phi: g("phi")?,
            eps_sj: [g("eps_sj_cstar")?, g("eps_sj_fnr")?, g("eps_sj_perc")?],
            rejammed: s.get_u64("rejammed")?[0],
            resisted: s.get_u64("resisted")?[0],
            eps_sj_r: g("eps_sj_r")?,
            growth: [
                (g("ratio_max")?, g("ratio_max_se")?),
                (g("beta_s")?, g("beta_s_se")?),
                (g("fd_max")?, g("fd_max_se")?),
                (g("beta_f")?, g("beta_f_se")?),
            ],
            start: [g("ratio_0")?, g("fd_0")?],
        });
        let h = ctx.input_table(&input, "halves")?;
        let col = |n: &str| -> Result<Vec<f64>, StageError> { Ok(h.get_f64(n)?.to_vec()) };
        let (phi, p, tau) = (col("phi")?, col("sat_p")?, col("sat_tau")?);
        let (c, cs, f) = (col("sat_c")?, col("sat_c_star")?, col("sat_f_nr")?);
        let relaxed = h.get_bool("sat_relaxed")?;
        for k in 0..h.rows() {
            d.sat.push(Sat {
                seed: seed[0],
                phi_max: pm[0],
                phi: phi[k],
                p: p[k],
                tau: tau[k],
                c: c[k],
                c_star: cs[k],
                f_nr: f[k],
                relaxed: relaxed[k],
            });
        }
    }
    Ok(d)
}
