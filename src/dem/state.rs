//! The full, serialisable engine state. Everything that determines the next step is here,
//! so a state saved after any step and loaded again continues with the same bits.

use serde::{Deserialize, Serialize};

use super::drive::Leg;
use super::pbox::PeriodicBox;
use super::rng::Rng;
use crate::material::Material;

/// Particles are kept in *storage order* (reordered along cells now and then for cache
/// locality, at step counts fixed in advance); `id` maps storage slots to particle ids.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub material: Material,
    pub id: Vec<u32>,
    /// x, y, z [m] in [0, L) and the radius [m].
    pub pos: Vec<[f64; 4]>,
    /// Velocity relative to the affine flow of the box [m/s].
    pub vel: Vec<[f64; 3]>,
    /// Acceleration at the current positions [m/s²] (velocity Verlet carries it over).
    pub acc: Vec<[f64; 3]>,
    pub mass: Vec<f64>,
    pub pbox: PeriodicBox,
    /// True strain rate of the box during the last step, per axis [1/s].
    pub strain_rate: [f64; 3],
    /// Box lengths when the current shear began: the reference of ε_d.
    pub shear_origin: [f64; 3],
    pub step: u64,
    pub time: f64,
    pub rng: Rng,
    /// The drive leg in progress, if a run stopped inside one.
    pub leg: Option<Leg>,
    /// A frictional material's rotation: angular velocity [rad/s] and angular acceleration
    /// at the current positions [rad/s²], per storage slot; its contacts' tangential springs,
    /// in any order in memory and written sorted by particle ids (so the bytes depend on
    /// neither the storage order, the list nor the threads). Empty, and not written, for a
    /// frictionless material.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub omega: Vec<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alpha: Vec<[f64; 3]>,
    #[serde(
        default,
        skip_serializing_if = "Vec::is_empty",
        serialize_with = "sorted_springs"
    )]
    pub springs: Vec<Spring>,
}

/// The tangential spring ξ [m] of one contact between the particles of ids `i` < `j`: the
/// accumulated tangential displacement of i's contact point relative to j's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Spring {
    pub i: u32,
    pub j: u32,
    pub xi: [f64; 3],
}

fn sorted_springs<S: serde::Serializer>(springs: &[Spring], s: S) -> Result<S::Ok, S::Error> {
    let mut v: Vec<&Spring> = springs.iter().collect();
    v.sort_unstable_by_key(|x| (x.i, x.j));
    s.collect_seq(v)
}

impl State {
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    pub fn solid_volume(&self) -> f64 {
        self.pos
            .iter()
            .map(|p| 4.0 / 3.0 * std::f64::consts::PI * p[3] * p[3] * p[3])
            .sum()
    }

    pub fn volume_fraction(&self) -> f64 {
        self.solid_volume() / self.pbox.volume()
    }

    /// ε_d of the box since the shear began: Q_d of the true strain, compression positive,
    /// so that loading (x extends, y compresses) gives ε_d > 0. For the box strain
    /// diag(−e, e, 0) this is √3·e.
    pub fn shear_strain(&self) -> f64 {
        let e: [f64; 3] = std::array::from_fn(|a| -(self.pbox.l[a] / self.shear_origin[a]).ln());
        let tr = (e[0] + e[1] + e[2]) / 3.0;
        let q: [f64; 3] = std::array::from_fn(|a| e[a] - tr);
        let mag = (1.5 * (q[0] * q[0] + q[1] * q[1] + q[2] * q[2])).sqrt();
        if q[1] - q[0] < 0.0 {
            -mag
        } else {
            mag
        }
    }

    /// blake3 of the positions and velocities in particle-id order (little-endian f64), then
    /// the spins and the tangential springs of a frictional state.
    pub fn hash(&self) -> String {
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_unstable_by_key(|&s| self.id[s]);
        let mut h = blake3::Hasher::new();
        for s in order {
            for x in &self.pos[s] {
                h.update(&x.to_le_bytes());
            }
            for v in &self.vel[s] {
                h.update(&v.to_le_bytes());
            }
            // A frictional state's spins and springs are state too (none without friction,
            // so a frictionless state hashes as before).
            if let Some(w) = self.omega.get(s) {
                for x in w {
                    h.update(&x.to_le_bytes());
                }
            }
        }
        let mut springs: Vec<&Spring> = self.springs.iter().collect();
        springs.sort_unstable_by_key(|x| (x.i, x.j));
        for sp in springs {
            h.update(&sp.i.to_le_bytes());
            h.update(&sp.j.to_le_bytes());
            for x in sp.xi {
                h.update(&x.to_le_bytes());
            }
        }
        h.finalize().to_hex().to_string()
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a state of finite numbers serialises")
    }

    pub fn from_json(s: &str) -> Result<State, serde_json::Error> {
        serde_json::from_str(s)
    }

    /// Applies a permutation: new slot k holds old slot `perm[k]`.
    pub(crate) fn permute(&mut self, perm: &[usize]) {
        fn apply<T: Copy>(v: &mut Vec<T>, perm: &[usize]) {
            let old = std::mem::take(v);
            v.extend(perm.iter().map(|&k| old[k]));
        }
        apply(&mut self.id, perm);
        apply(&mut self.pos, perm);
        apply(&mut self.vel, perm);
        apply(&mut self.acc, perm);
        apply(&mut self.mass, perm);
        if !self.omega.is_empty() {
            apply(&mut self.omega, perm);
            apply(&mut self.alpha, perm);
        }
    }
}
