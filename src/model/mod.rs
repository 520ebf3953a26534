//! The paper's models (sections 4–6): the macroscopic constitutive model with a
//! history-dependent jamming density, and φ_J(H) extracted from measurable quantities.
//! (The meso-scale landscape model follows.)

pub mod constants;
pub mod constitutive;
pub mod extract;
pub mod meso;
