//! The paper's values (../shared/paper/constants.md), as the reference column of the
//! constants table. Nothing here enters a fit.

use super::names::{self, Branches};

/// Every constant the paper gives: (name, value, ± where the paper gives one).
fn table() -> Vec<(String, f64, Option<f64>)> {
    let mut v: Vec<(String, f64, Option<f64>)> = Vec::new();
    let mut put = |n: &str, x: f64, pm: Option<f64>| v.push((n.to_string(), x, pm));
    for n in [names::PHI_C, names::PHI_C_TAU, names::PHI_C_STREXP] {
        put(n, 0.6567, Some(0.0005));
    }
    put(names::MU_I, 1.0, None);
    put(names::BETA_I, 0.3, None);
    put(names::ALPHA_MAX, 0.02, Some(0.0004));
    put(names::BETA, 0.3, None);
    put(names::RATIO_INF_FIRST, 1.0 / (1.0 - (-1.0f64).exp()), None);
    put(names::ALPHA, 1.37, Some(0.01));
    put(names::EPS0, 0.102, Some(0.001));
    put(names::EPS0_R, 0.17, Some(0.002));
    put(names::PHI_CR, 0.662, None);
    put(names::G3, 1.22, None);
    put(&names::phi_j_first(0.68), 0.66, None);
    put(&names::phi_j_first(0.82), 0.6652, None);
    put(&names::phi_j_inf(0.73), 0.667, None);
    // Table 1: the same on both branches but φ_c of f_NR.
    for (b, phi_c_fnr) in [(Branches::Isotropic, 0.13), (Branches::Shear, 0.16)] {
        let [[c1, theta], [fc, fv], [p0, gamma_p]] = names::table_one(b);
        put(&c1, 8.5, Some(0.3));
        put(&theta, 0.58, None);
        put(&fc, phi_c_fnr, None);
        put(&fv, 15.0, None);
        put(&p0, 0.042, None);
        put(&gamma_p, 0.0, Some(0.1));
    }
    // Table 2, in the order of names::GROWTH.
    let two = [
        [0.12, 0.091, 7.9],
        [30.0, 40.0, 16.0],
        [0.0, 0.17, 5.3],
        [0.0, 40.0, 5.3],
    ];
    for (g, vals) in names::GROWTH.iter().zip(two) {
        for (n, x) in names::table_two(g).iter().zip(vals) {
            put(n, x, None);
        }
    }
    v
}

/// (value, ± where the paper gives one) of a constant by its `memjam constants` name.
pub fn reference(name: &str) -> Option<(f64, Option<f64>)> {
    table()
        .into_iter()
        .find(|r| r.0 == name)
        .map(|r| (r.1, r.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_reference_is_named_once() {
        let t = table();
        let mut names: Vec<&str> = t.iter().map(|r| r.0.as_str()).collect();
        names.sort_unstable();
        let n = names.len();
        names.dedup();
        assert_eq!(n, names.len());
        assert_eq!(reference("phi_j_first@0.82"), Some((0.6652, None)));
        assert_eq!(reference("c1_shear"), Some((8.5, Some(0.3))));
        assert_eq!(reference("beta_s_psi"), Some((16.0, None)));
        assert_eq!(reference("eps0_fnr"), None);
    }
}
