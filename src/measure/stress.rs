//! The static (contact) stress σ = (1/V) Σ_c l^c ⊗ f^c, compression positive; the kinetic
//! part is left out as in the paper (four orders of magnitude smaller).

use super::tensor::{deviatoric, scale, trace, Tensor};
use crate::dem::{Contact, State};

#[derive(Clone, Debug, PartialEq)]
pub struct Stress {
    /// σ [Pa].
    pub sigma: Tensor,
    /// P = tr σ / 3 [Pa].
    pub pressure: f64,
    /// p = P·2⟨r⟩/k (k: `Material::stiffness`, Hertz's at its largest expected overlap).
    pub p: f64,
    /// τ = Q_d(σ)·2⟨r⟩/k.
    pub tau: f64,
    /// τ/p, undefined (None) when p = 0.
    pub ratio: Option<f64>,
}

pub fn stress(s: &State, contacts: &[Contact]) -> Stress {
    let mut sigma = [[0.0; 3]; 3];
    for c in contacts {
        for a in 0..3 {
            for b in 0..3 {
                sigma[a][b] += c.branch[a] * c.force[b];
            }
        }
    }
    scale(&mut sigma, 1.0 / s.pbox.volume());
    let pressure = trace(&sigma) / 3.0;
    let unit = 2.0 * s.material.r_mean / s.material.stiffness();
    let p = pressure * unit;
    let tau = deviatoric(&sigma) * unit;
    Stress {
        sigma,
        pressure,
        p,
        tau,
        ratio: (p != 0.0).then(|| tau / p),
    }
}
