//! Kinetic and elastic energy, overlaps.

use crate::dem::{Contact, State};

#[derive(Clone, Debug, PartialEq)]
pub struct Energy {
    /// Σ ½ m v² with v relative to the affine flow [J].
    pub kinetic: f64,
    /// Σ_c ½ k δ² [J] (Hertz: Σ_c (2/5)·K·a·δ²).
    pub elastic: f64,
    /// Mean and largest overlap over the contacts, in units of ⟨r⟩ (0 without contacts).
    pub mean_overlap: f64,
    pub max_overlap: f64,
}

pub fn energy(s: &State, contacts: &[Contact]) -> Energy {
    let kinetic = s
        .vel
        .iter()
        .zip(&s.mass)
        .map(|(v, m)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
        .sum();
    let elastic = contacts
        .iter()
        .map(|c| {
            crate::dem::contact::elastic_energy(
                &s.material,
                s.pos[c.i][3],
                s.pos[c.j][3],
                c.overlap,
            )
        })
        .sum();
    let r = s.material.r_mean;
    let n = contacts.len().max(1) as f64;
    Energy {
        kinetic,
        elastic,
        mean_overlap: contacts.iter().map(|c| c.overlap).sum::<f64>() / n / r,
        max_overlap: contacts.iter().map(|c| c.overlap).fold(0.0, f64::max) / r,
    }
}
