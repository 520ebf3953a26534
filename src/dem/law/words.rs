//! A rate law in the report's words, with its parameters.

use super::Profile;

/// A state-controlled law in words; None for a profile in time (its name says it) and the
/// rate-free protocol.
pub fn describe(p: &Profile) -> Option<String> {
    match *p {
        Profile::Agitation {
            ratio, floor_tc, ..
        } => Some(format!(
            "agitation law: faster while E_kin/E_el < {ratio}, slower above, ε̇·t_c between \
             {floor_tc} and the peak"
        )),
        Profile::Inertial {
            i,
            floor_tc,
            growth,
            ..
        } => {
            let ramp = growth.map_or(String::new(), |g| {
                format!(
                    ", each leg from the floor (at most ×{g} it at the first evaluation), \
                     growing at most ×{g} per evaluation"
                )
            });
            Some(format!(
                "inertial law: I = {i}, ε̇·t_c between {floor_tc} and the peak{ramp}"
            ))
        }
        Profile::Constant | Profile::Cosine | Profile::Quasistatic { .. } => None,
    }
}
