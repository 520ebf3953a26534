//! What a rate law costs in the plan: the particle-steps of a leg under it, from measured
//! shares of its strain at its floor. It prices legs, it never runs them (no engine file
//! names it), so a better estimate re-keys nothing.

use super::{Profile, Reading};
use crate::material::Material;

/// A state-controlled law on an isotropic leg runs at its floor below this volume fraction
/// and at its ceiling above it: the packing is agitated relative to its small elastic
/// energy (the agitation law) or its pressure is low (the inertial law) until it is well
/// jammed. Measured on quick.toml's cycles (agitation, ceiling 10⁻³, floor 3·10⁻⁵, φ_t = 0.64,
/// 3 seeds): the strain share at the floor is 0.96, 0.57 and 0.33 for φ_max = 0.68, 0.73,
/// 0.82, which a threshold of 0.69 gives as 1, 0.57 and 0.30.
pub const LAW_FLOOR_BELOW_PHI: f64 = 0.69;

/// Steps of a leg of true strain `de` (per axis) at peak rate `rate_tc`; a state-controlled
/// law's strain is split by `floor_share` between its floor and its ceiling.
pub fn leg_steps(m: &Material, de: f64, rate_tc: f64, profile: Profile, floor_share: f64) -> f64 {
    let at = |rate: f64| de.abs() / rate / m.dt_over_tc;
    match profile {
        Profile::Cosine => std::f64::consts::FRAC_PI_2 * at(rate_tc),
        Profile::Constant => at(rate_tc),
        Profile::Inertial { floor_tc, .. } | Profile::Agitation { floor_tc, .. } => {
            let floor = floor_tc.min(rate_tc);
            floor_share * at(floor) + (1.0 - floor_share) * at(rate_tc)
        }
        Profile::Quasistatic { step, .. } => {
            (de.abs() / step).ceil().max(1.0) * FIRE_ITERATIONS_PER_INCREMENT
        }
    }
}

/// The FIRE iterations a quasi-static increment takes, averaged over a cycle from 0.64 to
/// 0.82 and back at step 10⁻⁴, ftol 10⁻³ (README "Protocols", the quasi-static rows: the
/// protocol bench's seeds 1 and 2 took 1.12·10¹⁰ and 1.06·10¹⁰ particle-steps, 6600 per
/// increment; the states losing their last contacts near φ_J take most of them).
const FIRE_ITERATIONS_PER_INCREMENT: f64 = 6600.0;

/// The floor rate at which [`LAW_FLOOR_BELOW_PHI`] was measured (quick.toml's), and how the
/// threshold moves per decade of floor: a slower floor leaves the packing calmer, so a law
/// reaches its ceiling at a lower φ. Read off the protocol bench's agitation laws at floor
/// 10⁻⁵ (ceilings 10⁻⁴ and 3·10⁻⁴, 8 seeds each: strain shares 0.230 and 0.243 of 0.64 → 0.82
/// cycles, thresholds 0.678 and 0.680) against quick's 0.69 at 3·10⁻⁵ (README "Protocols",
/// the cost model's rows; the inertial law at 10⁻⁵ was held out as the check).
const THRESHOLD_FLOOR_TC: f64 = 3e-5;
const THRESHOLD_PER_DECADE: f64 = 0.0231;

/// The φ above which a law on an isotropic leg runs at its ceiling, for its floor rate.
pub fn law_threshold(profile: Profile) -> f64 {
    match profile {
        Profile::Inertial { floor_tc, .. } | Profile::Agitation { floor_tc, .. } => {
            let decades = (floor_tc / THRESHOLD_FLOOR_TC).log10();
            (LAW_FLOOR_BELOW_PHI + THRESHOLD_PER_DECADE * decades).clamp(0.64, 0.74)
        }
        _ => LAW_FLOOR_BELOW_PHI,
    }
}

/// The share of an isotropic leg between φ_a and φ_b below the law's threshold
/// ([`law_threshold`]).
pub fn iso_floor_share(phi_a: f64, phi_b: f64, profile: Profile) -> f64 {
    let (lo, hi) = (phi_a.min(phi_b), phi_a.max(phi_b));
    if hi <= lo {
        return 0.0;
    }
    let below = law_threshold(profile).clamp(lo, hi);
    (below / lo).ln() / (hi / lo).ln()
}

/// A shear leg under a law that no pressure path prices (the agitation law, or a state not
/// saved on an over-compression branch: `stages::cost`): at its floor where the state is not
/// jammed, a share of its strain measured on converged.toml's shears under the jammed shear
/// law (2026-12-21, 58 stages: README "The converged scene"): 0.43 for the states between
/// φ_c and φ_J (first loadings and cycles alike), 0.12 for those above
/// [`LAW_FLOOR_BELOW_PHI`], jammed from the start (the law's rate there is I·√(p/ρ)/d, below
/// its ceiling).
const SHEAR_FLOOR_SHARE: f64 = 0.43;
const SHEAR_FLOOR_SHARE_JAMMED: f64 = 0.12;

/// The strain share at its floor of a shear leg under a law, `jammed` when the state is
/// above [`LAW_FLOOR_BELOW_PHI`].
pub fn shear_floor_share(jammed: bool) -> f64 {
    if jammed {
        SHEAR_FLOOR_SHARE_JAMMED
    } else {
        SHEAR_FLOOR_SHARE
    }
}

/// Steps of a shear under a pressure-controlled law along an expected path: for each piece,
/// its strain `de` (e of ±e(−1, 1, 0)) and the dimensionless pressure p = P·2⟨r⟩/k the
/// packing carries there. Each piece goes at the rate the law asks for at that pressure
/// ([`Profile::wanted`], its growth limit aside: it reaches the law's rate within a few
/// hundred steps), within [floor, ceiling]. None for a law that does not follow the
/// pressure (the agitation law reads the kinetic energy, which no model predicts).
pub fn law_path_steps(
    m: &Material,
    profile: Profile,
    rate_tc: f64,
    path: &[(f64, f64)],
) -> Option<f64> {
    let Profile::Inertial { floor_tc, .. } = profile else {
        return None;
    };
    let t_c = m.contact_time();
    let (floor, ceiling) = (floor_tc.min(rate_tc) / t_c, rate_tc / t_c);
    let dt = m.dt_over_tc * t_c;
    let steps = path
        .iter()
        .map(|&(de, p)| {
            let r = Reading {
                pressure: p * m.stiffness() / (2.0 * m.r_mean),
                elastic: 0.0,
                kinetic: 0.0,
            };
            let rate = profile.wanted(f64::INFINITY, &r, m).clamp(floor, ceiling);
            de.abs() / (rate * dt)
        })
        .sum();
    Some(steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_law_leg_is_at_its_floor_below_the_threshold_and_at_its_ceiling_above() {
        let law = |floor_tc| Profile::Agitation {
            ratio: 1e-2,
            floor_tc,
            every: 50,
        };
        let q = law(THRESHOLD_FLOOR_TC);
        let t = law_threshold(q);
        assert_eq!(t, LAW_FLOOR_BELOW_PHI);
        assert_eq!(iso_floor_share(0.64, t - 0.01, q), 1.0);
        assert_eq!(iso_floor_share(t + 0.01, 0.9, q), 0.0);
        let s = iso_floor_share(0.64, 0.82, q);
        assert!((s - (t / 0.64).ln() / (0.82f64 / 0.64).ln()).abs() < 1e-15);
        // Loading and unloading between the same φ cost the same.
        assert_eq!(iso_floor_share(0.82, 0.64, q), s);
        assert_eq!(iso_floor_share(0.7, 0.7, q), 0.0);
        // A slower floor reaches the ceiling earlier: a smaller share at the floor.
        let slow = iso_floor_share(0.64, 0.82, law(1e-5));
        assert!(slow < s && slow > 0.2, "{slow}");
    }

    #[test]
    fn a_law_leg_is_priced_between_its_floor_and_its_ceiling() {
        let m = Material::default();
        let law = Profile::Agitation {
            ratio: 1e-2,
            floor_tc: 1e-5,
            every: 50,
        };
        let at = |share| leg_steps(&m, 0.05, 1e-4, law, share);
        let uniform = |rate| leg_steps(&m, 0.05, rate, Profile::Constant, 0.0);
        assert!((at(1.0) / uniform(1e-5) - 1.0).abs() < 1e-12);
        assert!((at(0.0) / uniform(1e-4) - 1.0).abs() < 1e-12);
        assert!(at(0.3) > at(0.2));
    }

    #[test]
    fn a_pressure_path_goes_at_the_floor_unjammed_and_as_fast_as_its_pressure_allows() {
        let m = Material::default();
        let law = Profile::Inertial {
            i: 1e-3,
            floor_tc: 1e-5,
            every: 50,
            growth: Some(2.0),
        };
        let de = 0.01;
        let steps = |p: f64| law_path_steps(&m, law, 1e-3, &[(de, p)]).unwrap();
        let uniform = |rate| leg_steps(&m, de, rate, Profile::Constant, 0.0);
        // No pressure: the floor; a crushing one: the ceiling.
        assert!((steps(0.0) / uniform(1e-5) - 1.0).abs() < 1e-12);
        assert!((steps(10.0) / uniform(1e-3) - 1.0).abs() < 1e-12);
        // In between the law's rate is ∝ √p: four times the pressure, half the steps.
        let (a, b) = (steps(0.01), steps(0.04));
        assert!(a < uniform(1e-5) && b > uniform(1e-3), "{a} {b}");
        assert!((a / b - 2.0).abs() < 1e-9, "{}", a / b);
        // Pieces add up, and a law that does not read the pressure has no path price.
        let two = law_path_steps(&m, law, 1e-3, &[(de, 0.01), (de, 0.04)]).unwrap();
        assert!((two - a - b).abs() < 1e-6 * two);
        let agitation = Profile::Agitation {
            ratio: 1e-2,
            floor_tc: 1e-5,
            every: 50,
        };
        assert_eq!(law_path_steps(&m, agitation, 1e-3, &[(de, 0.01)]), None);
    }
}
