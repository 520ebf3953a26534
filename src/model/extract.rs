//! φ_J(H) from measurable quantities (section 6): `eq:cstareqn`, `eq:fNReqn` and
//! `eq:pstareqn` inverted. Where an inversion is undefined (C* ≤ C₀, f_NR ≤ 1 − φ_c of f_NR,
//! p ≤ 0) the answer is `None`, never an invented number.

use super::constants::Constants;

/// From C* = C₀ + C₁(φ/φ_J − 1)^θ.
pub fn from_c_star(k: &Constants, phi: f64, c_star: f64) -> Option<f64> {
    let y = (c_star - k.c0) / k.c1;
    (y > 0.0 && y.is_finite()).then(|| phi / (1.0 + y.powf(1.0 / k.theta)))
}

/// From f_NR = 1 − a·exp[−v(φ/φ_J − 1)].
pub fn from_f_nr(k: &Constants, phi: f64, f: f64) -> Option<f64> {
    let r = (1.0 - f) / k.fnr_a;
    (r > 0.0 && r < 1.0).then(|| phi / (1.0 - r.ln() / k.fnr_v))
}

/// From p = C·p₀·e^x·x·(1 − γ_p x), x = ln(φ/φ_J) > 0, with the measured C. The right side
/// rises from 0 for x up to its first maximum (x < 1/(2γ_p) for γ_p > 0); the root there is
/// found by bisection to round-off.
pub fn from_pressure(k: &Constants, phi: f64, c: f64, p: f64) -> Option<f64> {
    if !(p > 0.0 && c > 0.0) {
        return None;
    }
    let f = |x: f64| c * k.p0 * x.exp() * x * (1.0 - k.gamma_p * x) - p;
    // The branch where the model increases with x.
    let mut hi = 1.0f64;
    if k.gamma_p > 0.0 {
        // d/dx[e^x x (1 − γx)] = e^x (1 + x − 2γx − γx²) = 0.
        let g = k.gamma_p;
        let disc = (1.0 - 2.0 * g).powi(2) + 4.0 * g;
        hi = hi.min(((1.0 - 2.0 * g) + disc.sqrt()) / (2.0 * g));
    }
    if f(hi) < 0.0 {
        return None;
    }
    let mut lo = 0.0f64;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid == lo || mid == hi {
            break;
        }
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(phi / (0.5 * (lo + hi)).exp())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::constitutive::Model;

    #[test]
    fn extraction_inverts_the_model_to_round_off() {
        for k in [Constants::paper(), {
            let mut k = Constants::paper();
            k.gamma_p = 0.3;
            k
        }] {
            let m = Model::new(k.clone());
            for &(phi, phi_j) in &[(0.661, 0.66), (0.67, 0.6652), (0.75, 0.667), (0.9, 0.6567)] {
                let (cs, f, c, p) = m.isotropic(phi, phi_j);
                let got = [
                    from_c_star(&k, phi, cs),
                    from_f_nr(&k, phi, f),
                    from_pressure(&k, phi, c, p),
                ];
                for (what, g) in ["C*", "f_NR", "p"].iter().zip(got) {
                    let g = g.unwrap_or_else(|| panic!("{what} at φ = {phi}"));
                    assert!(
                        (g - phi_j).abs() < 1e-12,
                        "{what}: {g} vs {phi_j} (γ_p = {})",
                        k.gamma_p
                    );
                }
            }
        }
    }

    #[test]
    fn undefined_inversions_are_marked() {
        let k = Constants::paper();
        assert_eq!(from_c_star(&k, 0.66, 5.8), None);
        assert_eq!(from_c_star(&k, 0.66, 6.0), None);
        assert_eq!(
            from_f_nr(&k, 0.66, 0.5),
            None,
            "below 1 − a the law has no solution"
        );
        assert_eq!(from_f_nr(&k, 0.66, 1.0), None);
        assert_eq!(from_pressure(&k, 0.66, 5.0, 0.0), None);
        assert_eq!(from_pressure(&k, 0.66, 0.0, 1e-3), None);
    }
}
