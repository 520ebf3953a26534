//! Section 4's meso-scale picture as a stochastic model: an ensemble of walkers (sub-systems)
//! in a random, hierarchical energy landscape (after Luding, Nicolas & Pouliquen 2000 and
//! Richard et al. 2005). A walker's energy stands for its packing's inefficiency: the
//! ensemble's mean depth below the quenched random population is the model's jamming
//! density, φ_J − φ_c ∝ depth.
//!
//! - Landscape: 2^levels sites on a ring; E(x) = Σ_l a^l·η_l(⌊x/2^l⌋), η uniform in
//!   (−1, 1) per block of level l, a = 2^H (H = 1/2: the rough, Brownian-like profile of
//!   Sinai diffusion; larger scales carry larger barriers).
//! - Depth: D = (E_qr − ⟨E⟩)/σ_E, with E_qr the mean energy of the quenched random
//!   population (every site, descended to its local minimum) and σ_E the landscape's
//!   standard deviation. A quenched random ensemble has D = 0 (φ_J = φ_c).
//! - Isotropic perturbation of amplitude A (a tap, an over-compression cycle): each walker
//!   makes `steps` random ±1 moves, each accepted if its energy stays within A of where the
//!   perturbation started, then descends to a local minimum. Barriers above A are never
//!   crossed; repeated perturbations find deeper valleys ever more rarely.
//! - Shear: every walker accumulates strain since its last rearrangement, which loads it
//!   elastically by ½G·e²; when that exceeds the barrier B of its valley (the lower of the
//!   two climbs needed to reach lower ground) it yields: it is moved to a random site — shear
//!   re-shuffles configurations — descends, and its strain restarts at zero. Sheared long
//!   enough the ensemble forgets its history and reaches a stationary, re-shuffled
//!   population (deep valleys hold a yielding walker longer, so it lies a little below the
//!   quenched random one): the model's critical state, its φ_c.
//!
//! Deterministic from the seed.

use crate::dem::rng::Rng;

#[derive(Clone, Debug)]
pub struct Landscape {
    pub e: Vec<f64>,
    /// Local minimum each site descends to.
    basin: Vec<usize>,
    /// Escape barrier of each local minimum (only meaningful at minima).
    barrier: Vec<f64>,
    pub e_quenched_random: f64,
    pub sigma: f64,
}

impl Landscape {
    pub fn new(levels: u32, hurst: f64, seed: u64) -> Landscape {
        let n = 1usize << levels;
        let mut rng = Rng::from_seed(seed);
        let a = 2f64.powf(hurst);
        let mut e = vec![0.0; n];
        for l in 0..levels {
            let block = 1usize << l;
            let amp = a.powi(l as i32);
            for b in 0..n / block {
                let eta = 2.0 * rng.uniform() - 1.0;
                for x in b * block..(b + 1) * block {
                    e[x] += amp * eta;
                }
            }
        }
        let mean = e.iter().sum::<f64>() / n as f64;
        let sigma = (e.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let mut l = Landscape {
            e,
            basin: vec![0; n],
            barrier: vec![0.0; n],
            e_quenched_random: 0.0,
            sigma,
        };
        for x in 0..n {
            l.basin[x] = l.descend(x);
        }
        l.e_quenched_random = l.basin.iter().map(|&m| l.e[m]).sum::<f64>() / n as f64;
        for x in 0..n {
            if l.basin[x] == x {
                l.barrier[x] = l.escape_barrier(x);
            }
        }
        l
    }

    pub fn len(&self) -> usize {
        self.e.len()
    }

    pub fn is_empty(&self) -> bool {
        self.e.is_empty()
    }

    fn step(&self, x: usize, dir: isize) -> usize {
        (x as isize + dir).rem_euclid(self.len() as isize) as usize
    }

    /// Steepest descent to a local minimum (ties stay).
    pub fn descend(&self, mut x: usize) -> usize {
        loop {
            let (l, r) = (self.step(x, -1), self.step(x, 1));
            let best = if self.e[l] < self.e[r] { l } else { r };
            if self.e[best] < self.e[x] {
                x = best;
            } else {
                return x;
            }
        }
    }

    /// The lower of the two climbs from minimum x to a site below E(x).
    fn escape_barrier(&self, x: usize) -> f64 {
        let n = self.len();
        let climb = |dir: isize| {
            let (mut y, mut top) = (x, self.e[x]);
            for _ in 0..n {
                y = self.step(y, dir);
                if self.e[y] < self.e[x] {
                    return top - self.e[x];
                }
                top = top.max(self.e[y]);
            }
            f64::INFINITY
        };
        climb(-1).min(climb(1))
    }

    pub fn depth(&self, walkers: &[usize]) -> f64 {
        let mean = walkers.iter().map(|&w| self.e[w]).sum::<f64>() / walkers.len() as f64;
        (self.e_quenched_random - mean) / self.sigma
    }
}

/// An ensemble in a landscape, with each walker's strain since its last rearrangement.
pub struct Ensemble<'l> {
    pub land: &'l Landscape,
    pub pos: Vec<usize>,
    strain: Vec<f64>,
    rng: Rng,
}

impl<'l> Ensemble<'l> {
    /// The quenched random population: random sites, each descended to its minimum.
    pub fn quenched_random(land: &'l Landscape, walkers: usize, seed: u64) -> Ensemble<'l> {
        let mut rng = Rng::from_seed(seed);
        let n = land.len();
        let pos = (0..walkers)
            .map(|_| land.basin[((rng.uniform() * n as f64) as usize).min(n - 1)])
            .collect();
        Ensemble {
            land,
            pos,
            strain: vec![0.0; walkers],
            rng,
        }
    }

    pub fn depth(&self) -> f64 {
        self.land.depth(&self.pos)
    }

    /// One isotropic perturbation of amplitude `a` (in units of σ_E).
    pub fn perturb(&mut self, a: f64, steps: usize) {
        let land = self.land;
        let cap = a * land.sigma;
        for w in 0..self.pos.len() {
            let e0 = land.e[self.pos[w]];
            let mut x = self.pos[w];
            for _ in 0..steps {
                let y = land.step(x, if self.rng.uniform() < 0.5 { -1 } else { 1 });
                if land.e[y] <= e0 + cap {
                    x = y;
                }
            }
            let m = land.basin[x];
            if m != self.pos[w] {
                self.strain[w] = 0.0;
            }
            self.pos[w] = m;
        }
    }

    /// Shear by `de` with elastic modulus `g` (energy ½g·e² in units of σ_E).
    pub fn shear(&mut self, de: f64, g: f64) {
        let land = self.land;
        let n = land.len();
        for w in 0..self.pos.len() {
            self.strain[w] += de;
            let load = 0.5 * g * self.strain[w] * self.strain[w] * land.sigma;
            if load > land.barrier[self.pos[w]] {
                let x = ((self.rng.uniform() * n as f64) as usize).min(n - 1);
                self.pos[w] = land.basin[x];
                self.strain[w] = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_landscape_is_deterministic_and_its_minima_are_minima() {
        let a = Landscape::new(10, 0.5, 7);
        let b = Landscape::new(10, 0.5, 7);
        assert_eq!(a.e, b.e);
        assert_ne!(a.e, Landscape::new(10, 0.5, 8).e);
        for x in 0..a.len() {
            let m = a.basin[x];
            assert!(a.e[m] <= a.e[x]);
            assert!(a.e[a.step(m, 1)] >= a.e[m] && a.e[a.step(m, -1)] >= a.e[m]);
        }
        // A quenched random ensemble sits at depth ≈ 0.
        let ens = Ensemble::quenched_random(&a, 20000, 3);
        assert!(ens.depth().abs() < 0.03, "{}", ens.depth());
    }

    #[test]
    fn perturbations_compact_larger_amplitudes_deeper_shear_rejuvenates() {
        let land = Landscape::new(12, 0.5, 11);
        let run = |a: f64| {
            let mut e = Ensemble::quenched_random(&land, 2000, 5);
            for _ in 0..30 {
                e.perturb(a, 50);
            }
            e.depth()
        };
        let (small, large) = (run(0.05), run(0.3));
        assert!(small > 0.0 && large > small, "{small} {large}");
        let mut e = Ensemble::quenched_random(&land, 2000, 5);
        for _ in 0..30 {
            e.perturb(0.3, 50);
        }
        let before = e.depth();
        for _ in 0..400 {
            e.shear(0.01, 20.0);
        }
        let sheared = e.depth();
        // A quenched random ensemble sheared as long reaches the same stationary depth.
        let mut r = Ensemble::quenched_random(&land, 2000, 6);
        for _ in 0..400 {
            r.shear(0.01, 20.0);
        }
        assert!(sheared < 0.8 * before, "{before} → {sheared}");
        assert!(
            (sheared - r.depth()).abs() < 0.03,
            "{sheared} vs {}",
            r.depth()
        );
    }
}
