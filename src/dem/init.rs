//! The initial random gas: N particles without overlap at volume fraction φ₀ in a cube, with
//! random velocities, deterministic from a seed.
//!
//! Positions come from random sequential insertion, largest particle first (the small ones
//! then fill the gaps, which lets insertion reach φ₀ = 0.3 and beyond quickly). Velocity
//! components are uniform in [−√3·v₀, √3·v₀] (standard deviation v₀) with the mean momentum
//! removed. Only integer RNG output and arithmetic enter the radii and positions.

use serde::{Deserialize, Serialize};

use super::pbox::{norm2, PeriodicBox};
use super::rng::Rng;
use super::{state_from_particles, EngineError, State};
use crate::material::Material;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GasSpec {
    pub n: usize,
    pub phi: f64,
    pub seed: u64,
    /// Standard deviation of each velocity component [m/s].
    pub v0: f64,
}

const MAX_TRIES: u32 = 20_000;

pub fn random_gas(material: &Material, spec: &GasSpec) -> Result<State, EngineError> {
    material.validate()?;
    if spec.n == 0 {
        return Err(EngineError::Input(
            "N = 0: a packing needs at least one particle".into(),
        ));
    }
    if !(spec.phi.is_finite() && spec.phi > 0.0 && spec.phi < 1.0) {
        return Err(EngineError::Input(format!(
            "initial volume fraction φ₀ = {} must lie in (0, 1)",
            spec.phi
        )));
    }
    if !(spec.v0.is_finite() && spec.v0 >= 0.0) {
        return Err(EngineError::Input(format!(
            "velocity scale v0 = {} must be finite and non-negative",
            spec.v0
        )));
    }
    let mut rng = Rng::from_seed(spec.seed);
    let radii = material.sample_radii(spec.n, || rng.uniform());
    let solid: f64 = radii
        .iter()
        .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
        .sum();
    let edge = (solid / spec.phi).cbrt();
    let bx = PeriodicBox::cube(edge);

    let mut order: Vec<usize> = (0..spec.n).collect();
    order.sort_by(|&a, &b| radii[b].total_cmp(&radii[a]).then(a.cmp(&b)));
    let r_max = radii.iter().cloned().fold(0.0, f64::max);
    let mut grid = InsertGrid::new(edge, 2.0 * r_max, spec.n);
    let mut pos = vec![[0.0; 4]; spec.n];
    for (placed, &i) in order.iter().enumerate() {
        let r = radii[i];
        let mut tries = 0;
        loop {
            let x = [
                rng.range(0.0, edge),
                rng.range(0.0, edge),
                rng.range(0.0, edge),
                r,
            ];
            if !grid.overlaps(&x, &pos, &bx) {
                pos[i] = x;
                grid.insert(i, &x);
                break;
            }
            tries += 1;
            if tries == MAX_TRIES {
                return Err(EngineError::Input(format!(
                    "random insertion failed after {MAX_TRIES} tries for particle {placed} of \
                     {}: φ₀ = {} is too dense to place without overlap",
                    spec.n, spec.phi
                )));
            }
        }
    }
    let s3 = 3f64.sqrt() * spec.v0;
    let mut vel: Vec<[f64; 3]> = (0..spec.n)
        .map(|_| [rng.range(-s3, s3), rng.range(-s3, s3), rng.range(-s3, s3)])
        .collect();
    let masses: Vec<f64> = radii.iter().map(|&r| material.mass(r)).collect();
    let total: f64 = masses.iter().sum();
    let mut p = [0.0; 3];
    for (v, m) in vel.iter().zip(&masses) {
        for a in 0..3 {
            p[a] += m * v[a];
        }
    }
    for v in &mut vel {
        for a in 0..3 {
            v[a] -= p[a] / total;
        }
    }
    let mut s = state_from_particles(material.clone(), bx, pos, vel, spec.seed);
    s.rng = rng;
    Ok(s)
}

/// A coarse hash grid of inserted particles.
struct InsertGrid {
    n: usize,
    cell: f64,
    heads: Vec<Vec<u32>>,
}

impl InsertGrid {
    fn new(edge: f64, min_cell: f64, _n: usize) -> InsertGrid {
        let n = ((edge / min_cell).floor() as usize).max(1);
        InsertGrid {
            n,
            cell: edge / n as f64,
            heads: vec![Vec::new(); n * n * n],
        }
    }

    fn coord(&self, x: f64) -> usize {
        ((x / self.cell) as usize).min(self.n - 1)
    }

    fn insert(&mut self, i: usize, x: &[f64; 4]) {
        let c = (self.coord(x[2]) * self.n + self.coord(x[1])) * self.n + self.coord(x[0]);
        self.heads[c].push(i as u32);
    }

    fn overlaps(&self, x: &[f64; 4], pos: &[[f64; 4]], bx: &PeriodicBox) -> bool {
        let n = self.n;
        let test = |j: u32| {
            let q = pos[j as usize];
            let d = bx.min_image([x[0] - q[0], x[1] - q[1], x[2] - q[2]]);
            norm2(d) < (x[3] + q[3]) * (x[3] + q[3])
        };
        if n < 3 {
            return self.heads.iter().flatten().any(|&j| test(j));
        }
        let (cx, cy, cz) = (self.coord(x[0]), self.coord(x[1]), self.coord(x[2]));
        for dz in [n - 1, 0, 1] {
            for dy in [n - 1, 0, 1] {
                for dx in [n - 1, 0, 1] {
                    let c = (((cz + dz) % n) * n + (cy + dy) % n) * n + (cx + dx) % n;
                    if self.heads[c].iter().any(|&j| test(j)) {
                        return true;
                    }
                }
            }
        }
        false
    }
}
