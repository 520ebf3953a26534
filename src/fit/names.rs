//! The names of the fitted constants, as the constants table and `memjam constants` give
//! them and as every reader of that table (the paper's reference values, the constitutive
//! model, predict, meso, the report) looks them up, and the thresholds they depend on. A
//! name is written here once; everything else uses these.

use super::label;

/// C₀: "C_0 = 6 for the frictionless case" (eq:cstareqn; the isostatic C* of §3.3); the
/// default of a scene's `c0`, which analyse.shear's C* criterion, the fit's `eq:cstareqn`
/// and the report's guide lines all take from the scene.
pub const C0: f64 = 6.0;
/// f_NR above which the strong-force network percolates (§3.3: "For f_NR > 0.82 ± 0.01, we
/// observe that the growing force …"); the default of a scene's `fnr_threshold`
/// (analyse.shear's f_NR criterion and the report's guide line).
pub const FNR_THRESHOLD: f64 = 0.82;

/// The serde defaults of every parameter struct that takes the thresholds (the scene,
/// analyse.shear, the fit): `#[serde(default = "crate::fit::names::c0")]`.
pub fn c0() -> f64 {
    C0
}
pub fn fnr_threshold() -> f64 {
    FNR_THRESHOLD
}

/// The thresholds refused with the reason when they cannot be one.
pub fn check_thresholds(c0: f64, fnr_threshold: f64) -> Result<(), String> {
    if !(c0.is_finite() && c0 > 0.0) {
        return Err(format!("c0 = {c0} must be positive"));
    }
    if !(fnr_threshold > 0.0 && fnr_threshold < 1.0) {
        return Err(format!(
            "fnr_threshold = {fnr_threshold} must lie in (0, 1)"
        ));
    }
    Ok(())
}

pub const PHI_C: &str = "phi_c";
pub const PHI_C_TAU: &str = "phi_c_tau";
pub const PHI_C_STREXP: &str = "phi_c_strexp";
/// The φ_c that steps 3–5 of the fit used (saturation's, else the free strexp fit's).
pub const PHI_C_USED: &str = "phi_c_used";
pub const MU_I: &str = "mu_i";
pub const BETA_I: &str = "beta_i";
pub const ALPHA_MAX: &str = "alpha_max";
pub const BETA: &str = "beta";
pub const RATIO_INF_FIRST: &str = "ratio_inf_first";
pub const EPS0: &str = "eps0";
pub const ALPHA: &str = "alpha";
pub const EPS0_R: &str = "eps0_r";
pub const PHI_CR: &str = "phi_cr";
pub const G3: &str = "g3";

/// φ_J after the first cycle to `phi_max`.
pub fn phi_j_first(phi_max: f64) -> String {
    format!("phi_j_first@{}", label(phi_max))
}

/// φ_J^∞ of `eq:strexp` for `phi_max`.
pub fn phi_j_inf(phi_max: f64) -> String {
    format!("phi_j_inf@{}", label(phi_max))
}

/// (φ_J^∞ − φ_c)/(φ_J^1 − φ_c) for `phi_max`.
pub fn ratio_inf_first(phi_max: f64) -> String {
    format!("{RATIO_INF_FIRST}@{}", label(phi_max))
}

/// The suffix of a jamming criterion's master-curve constants (`eps0{suffix}`) when it is
/// not the scene's main criterion (whose constants have none).
pub fn criterion_suffix(tag: &str) -> &'static str {
    match tag {
        "fnr" => "_fnr",
        "percolation" => "_perc",
        _ => "_cstar",
    }
}

/// Where Table 1 was fitted: on the isotropic branches, or on the relaxed saturation states
/// of the shears.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branches {
    Isotropic,
    Shear,
}

impl Branches {
    fn suffix(self) -> &'static str {
        match self {
            Branches::Isotropic => "",
            Branches::Shear => "_shear",
        }
    }
}

/// Table 1's constants: `eq:cstareqn` (C₁, θ), `eq:fNReqn` (φ_c^f, φ_v), `eq:pstareqn`
/// (p₀, γ_p), for each set of branches.
pub fn table_one(b: Branches) -> [[String; 2]; 3] {
    let n = |base: &str| format!("{base}{}", b.suffix());
    [
        [n("c1"), n("theta")],
        [n("phi_c_fnr"), n("phi_v")],
        [n("p0"), n("gamma_p")],
    ]
}

/// Table 2's growth quantities, in the order analyse.shear reports them.
pub const GROWTH: [&str; 4] = ["ratio_max", "beta_s", "fd_max", "beta_f"];

/// `eq:QaQceqn`'s (Q_a, Q_c, Ψ) of a growth quantity.
pub fn table_two(growth: &str) -> [String; 3] {
    [
        format!("{growth}_qa"),
        format!("{growth}_qc"),
        format!("{growth}_psi"),
    ]
}
