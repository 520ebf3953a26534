//! What the columns of the analysis, fit and model tables hold: one text per column name, so
//! a name means the same in every table that has it (a reader of a Parquet file finds it in
//! the field's `description`). Every quantity is in the paper's units (p = P·2⟨r⟩/k, strains
//! and fractions dimensionless), hence unit "1". The DEM tables describe their own columns
//! where they are written (study/mod.rs).

use crate::pipeline::table::Table;

const SHARED: &[(&str, &str)] = &[
    ("seed", "seed of the prepared packing (one realization of the experiment)"),
    ("phi_max", "the turning point phi_max of the over-compression cycles the branch or state comes from"),
    ("phi", "volume fraction"),
    ("cycle", "over-compression cycle (isotropic tables) or shear cycle (shear tables), 1-based"),
    ("branch", "+1 loading (compression, shear towards +amplitude), -1 unloading, 0 at rest"),
    ("eps_d", "deviatoric strain since the shear began"),
    ("p", "dimensionless pressure p = P·2<r>/k"),
    ("c", "coordination number of the non-rattlers' contacts per particle, C = M4/N"),
    ("c_star", "corrected coordination number C* = M4/N4"),
    ("f_nr", "fraction of non-rattlers N4/N"),
    ("tau_over_p", "stress ratio tau/p"),
    ("fd", "deviatoric fabric, signed as the paper's Q_d"),
    ("phi_j", "jamming density phi_J of the branch (eq:pstar fitted to its unloading)"),
    ("phi_j_se", "standard error of phi_j"),
    ("points", "number of samples the fit used"),
    ("converged", "whether the fit converged inside its bounds (false: see error)"),
    ("error", "why the fit or value is missing (empty when there is one)"),
    ("eps_sj_cstar", "shear-jamming strain by C* >= C0 (NULL: did not jam)"),
    ("eps_sj_fnr", "shear-jamming strain by f_NR >= the percolation threshold (NULL: did not jam)"),
    ("eps_sj_perc", "shear-jamming strain by the strong-force network wrapping in x, y and z (NULL: did not jam or not recorded)"),
    ("eps_sj", "shear-jamming strain of the state"),
    ("eps_sj_r", "strain after a reversal until the state re-jams"),
    ("name", "name of the constant (the code's; the report gives the paper's symbol)"),
    ("value", "its value"),
    ("stderr", "its standard error"),
    ("seeds", "number of seeds behind the value"),
    ("seed_spread", "standard deviation of the per-seed values (NULL with one seed)"),
    ("quantity", "the observable"),
    ("protocol", "isotropic cycles or shear"),
    ("half", "half cycle of the shear, 0 = first loading, each later one begins at a reversal"),
    ("amplitude", "strain amplitude of the landscape model's drive"),
    ("depth", "mean depth of the landscape's occupied minima"),
    ("m", "over-compression cycle of the landscape model"),
    ("eps", "strain of the landscape model's drive"),
];

/// Describes every column of `t` that `own` names (this table's meaning) or that the shared
/// glossary knows; a column neither knows stays undescribed (the smoke test finds it).
pub fn describe(mut t: Table, own: &[(&str, &str)]) -> Table {
    for c in &mut t.columns {
        if let Some((_, d)) = SHARED.iter().find(|(n, _)| *n == c.name) {
            c.description = d.to_string();
        }
    }
    t.describe(own)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tables_own_text_wins_over_the_glossary_and_unknown_names_stay_empty() {
        let t = Table::new()
            .f64("phi", "1", vec![0.6])
            .f64("x", "1", vec![0.1])
            .f64("zz", "1", vec![1.0]);
        let t = describe(t, &[("x", "phi/phi_J - 1")]);
        assert_eq!(t.column("phi").unwrap().description, "volume fraction");
        assert_eq!(t.column("x").unwrap().description, "phi/phi_J - 1");
        assert_eq!(t.column("zz").unwrap().description, "");
    }
}
