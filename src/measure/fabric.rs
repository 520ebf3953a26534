//! The fabric tensor F = (1/V) Σ_P V^P Σ_{c∈P} n^c ⊗ n^c, with V^P the particle's volume and
//! n^c the unit branch vector; each contact counts for both of its particles.

use super::tensor::{deviatoric, scale, trace, Tensor};
use crate::dem::{Contact, State};

#[derive(Clone, Debug, PartialEq)]
pub struct Fabric {
    pub f: Tensor,
    /// F_v = tr F (≈ g₃·φ·C).
    pub fv: f64,
    /// F_d = Q_d(F).
    pub fd: f64,
}

pub fn fabric(s: &State, contacts: &[Contact]) -> Fabric {
    let vol = |i: usize| 4.0 / 3.0 * std::f64::consts::PI * s.pos[i][3].powi(3);
    let mut f = [[0.0; 3]; 3];
    for c in contacts {
        let l2 = c.branch.iter().map(|x| x * x).sum::<f64>();
        let w = (vol(c.i) + vol(c.j)) / l2;
        for a in 0..3 {
            for b in 0..3 {
                f[a][b] += w * c.branch[a] * c.branch[b];
            }
        }
    }
    scale(&mut f, 1.0 / s.pbox.volume());
    Fabric {
        fv: trace(&f),
        fd: deviatoric(&f),
        f,
    }
}
