//! Per-experiment analysis stages: they read one DEM stage's time series and write the
//! numbers the global fit combines.
//!
//! - `analyse.iso`: φ_J, p₀, γ_p of every unloading branch of an overcompress series
//!   (`eq:pstar`), and the branches' points above φ_J for Table 1.
//! - `analyse.shear`: shear-jamming and reversal strains of a shear series (three criteria),
//!   the growth of τ/p and F_d on the first loading, and the relaxed saturation states.
//!
//! Both carry the experiment's labels (seed, φ_max) as parameters, set by the scene, so the
//! global fit can group them.

use serde::{Deserialize, Serialize};

// Each kind's own file holds its `KIND` (the registry lists them).
pub mod iso;
pub mod shear;

/// Which experiment a table belongs to.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Labels {
    #[serde(default)]
    pub seed: Option<u64>,
    #[serde(default)]
    pub phi_max: Option<f64>,
}

impl Labels {
    pub(crate) fn seed_col(&self, n: usize) -> Vec<u64> {
        vec![self.seed.unwrap_or(0); n]
    }

    pub(crate) fn phi_max_col(&self, n: usize) -> Vec<f64> {
        vec![self.phi_max.unwrap_or(f64::NAN); n]
    }
}
