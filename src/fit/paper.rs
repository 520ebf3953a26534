//! The paper's values (../shared/paper/constants.md), as the reference column of the
//! constants table. Nothing here enters a fit.

/// (value, ± where the paper gives one) of a constant by its `memjam constants` name.
pub fn reference(name: &str) -> Option<(f64, Option<f64>)> {
    let v = match name {
        "phi_c" | "phi_c_tau" | "phi_c_strexp" => (0.6567, Some(0.0005)),
        "mu_i" => (1.0, None),
        "beta_i" => (0.3, None),
        "alpha_max" => (0.02, Some(0.0004)),
        "beta" => (0.3, None),
        "ratio_inf_first" => (1.0 / (1.0 - (-1.0f64).exp()), None),
        "alpha" => (1.37, Some(0.01)),
        "eps0" => (0.102, Some(0.001)),
        "eps0_r" => (0.17, Some(0.002)),
        "phi_cr" => (0.662, None),
        "p0" | "p0_shear" => (0.042, None),
        "gamma_p" | "gamma_p_shear" => (0.0, Some(0.1)),
        "c1" | "c1_shear" => (8.5, Some(0.3)),
        "theta" | "theta_shear" => (0.58, None),
        "phi_c_fnr" => (0.13, None),
        "phi_c_fnr_shear" => (0.16, None),
        "phi_v" | "phi_v_shear" => (15.0, None),
        "g3" => (1.22, None),
        "phi_j_first@0.68" => (0.66, None),
        "phi_j_first@0.82" => (0.6652, None),
        "phi_j_inf@0.73" => (0.667, None),
        "ratio_max_qa" => (0.12, None),
        "ratio_max_qc" => (0.091, None),
        "ratio_max_psi" => (7.9, None),
        "beta_s_qa" => (30.0, None),
        "beta_s_qc" => (40.0, None),
        "beta_s_psi" => (16.0, None),
        "fd_max_qa" => (0.0, None),
        "fd_max_qc" => (0.17, None),
        "fd_max_psi" => (5.3, None),
        "beta_f_qa" => (0.0, None),
        "beta_f_qc" => (40.0, None),
        "beta_f_psi" => (5.3, None),
        _ => return None,
    };
    Some(v)
}
