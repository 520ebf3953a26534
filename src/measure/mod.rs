//! Observables of one engine state: stress, fabric, coordination and rattlers, the
//! strong-force network and its percolation, energies and overlaps (the paper's §2.2 and
//! §3.2.1). Pure functions of a state and its contact list; a caller asks only for what it
//! needs, and percolation, the most expensive, costs nothing unless asked for.

pub mod coordination;
pub mod energy;
pub mod fabric;
pub mod percolation;
pub mod stress;
pub mod tensor;

use serde::{Deserialize, Serialize};

use crate::dem::{Contact, Engine, EngineError, State};
pub use coordination::{Coordination, RattlerRule};
pub use energy::Energy;
pub use fabric::Fabric;
pub use percolation::{JamClass, Percolation};
pub use stress::Stress;

/// A set of observables (a small bitset).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Observables(u8);

impl Observables {
    pub const STRESS: Observables = Observables(1);
    pub const FABRIC: Observables = Observables(2);
    pub const COORDINATION: Observables = Observables(4);
    pub const PERCOLATION: Observables = Observables(8);
    pub const ENERGY: Observables = Observables(16);
    pub const NONE: Observables = Observables(0);
    pub const ALL: Observables = Observables(31);

    pub fn contains(self, o: Observables) -> bool {
        self.0 & o.0 == o.0
    }

    pub fn names() -> [(&'static str, Observables); 5] {
        [
            ("stress", Self::STRESS),
            ("fabric", Self::FABRIC),
            ("coordination", Self::COORDINATION),
            ("percolation", Self::PERCOLATION),
            ("energy", Self::ENERGY),
        ]
    }

    /// Parses a comma-separated list such as "stress,coordination" (or "all").
    pub fn parse(s: &str) -> Result<Observables, String> {
        let mut o = Observables::NONE;
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            if part == "all" {
                o = o | Observables::ALL;
                continue;
            }
            match Self::names().iter().find(|(n, _)| *n == part) {
                Some((_, x)) => o = o | *x,
                None => {
                    return Err(format!(
                        "unknown observable '{part}' (expected stress, fabric, coordination, \
                         percolation, energy or all)"
                    ))
                }
            }
        }
        Ok(o)
    }
}

impl std::ops::BitOr for Observables {
    type Output = Observables;
    fn bitor(self, o: Observables) -> Observables {
        Observables(self.0 | o.0)
    }
}

/// Settings of the measurements.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeasureParams {
    /// Strong contacts have f ≥ κ·⟨f⟩ (the paper's κ = 2.2).
    pub kappa: f64,
    pub rattlers: RattlerRule,
}

impl Default for MeasureParams {
    fn default() -> Self {
        MeasureParams {
            kappa: 2.2,
            rattlers: RattlerRule::Single,
        }
    }
}

impl MeasureParams {
    /// The settings a stage measures a material's states with: the paper's rattlers for
    /// frictionless spheres, the force-carrying backbone by force and torque balance for
    /// frictional ones (a frictional sphere may carry load on two contacts, so the paper's
    /// "fewer than 4 contacts" would call part of the backbone rattlers).
    pub fn of(material: &crate::material::Material) -> MeasureParams {
        MeasureParams {
            rattlers: if material.friction.is_some() {
                RattlerRule::Balance
            } else {
                RattlerRule::Single
            },
            ..MeasureParams::default()
        }
    }
}

/// The requested observables of one state; what was not asked for is None.
#[derive(Clone, Debug, PartialEq)]
pub struct Measurement {
    pub step: u64,
    pub phi: f64,
    pub stress: Option<Stress>,
    pub fabric: Option<Fabric>,
    pub coordination: Option<Coordination>,
    pub percolation: Option<Percolation>,
    pub energy: Option<Energy>,
    /// A frictional state's fraction of contacts at the Coulomb cap (`Contact::sliding`;
    /// NaN without contacts); None without friction or without contacts asked for.
    pub sliding: Option<f64>,
}

/// Measures a state from its contact list.
pub fn measure_contacts(
    s: &State,
    contacts: &[Contact],
    what: Observables,
    params: &MeasureParams,
) -> Measurement {
    Measurement {
        step: s.step,
        phi: s.volume_fraction(),
        stress: what
            .contains(Observables::STRESS)
            .then(|| stress::stress(s, contacts)),
        fabric: what
            .contains(Observables::FABRIC)
            .then(|| fabric::fabric(s, contacts)),
        coordination: what.contains(Observables::COORDINATION).then(|| {
            let radii: Vec<f64> = s.pos.iter().map(|p| p[3]).collect();
            let mu = s.material.friction.as_ref().map_or(0.0, |f| f.mu);
            coordination::coordination(&radii, contacts, params.rattlers, mu)
        }),
        percolation: what
            .contains(Observables::PERCOLATION)
            .then(|| percolation::percolation(s, contacts, params.kappa)),
        energy: what
            .contains(Observables::ENERGY)
            .then(|| energy::energy(s, contacts)),
        sliding: (s.material.friction.is_some() && what != Observables::NONE).then(|| {
            let n = contacts.iter().filter(|c| c.sliding).count();
            n as f64 / contacts.len() as f64
        }),
    }
}

/// Measures the engine's current state.
pub fn measure(
    e: &mut Engine,
    what: Observables,
    params: &MeasureParams,
) -> Result<Measurement, EngineError> {
    let contacts = if what == Observables::NONE {
        Vec::new()
    } else {
        e.contacts()?
    };
    Ok(measure_contacts(e.state(), &contacts, what, params))
}
