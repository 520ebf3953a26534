//! The paper's models (sections 4–6): the macroscopic constitutive model with a
//! history-dependent jamming density, and φ_J(H) extracted from measurable quantities.
//! `meso`: the meso-scale landscape model of section 4.

pub mod constants;
pub mod constitutive;
pub mod extract;
pub mod meso;

/// RMS difference of two series over the samples where both are defined, and their number
/// (NaN over none): how a model or an extraction is scored against a measured series.
pub fn rms_difference(a: &[f64], b: &[f64]) -> (f64, u64) {
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (x - y) * (x - y))
        .collect();
    if d.is_empty() {
        (f64::NAN, 0)
    } else {
        (
            (d.iter().sum::<f64>() / d.len() as f64).sqrt(),
            d.len() as u64,
        )
    }
}
