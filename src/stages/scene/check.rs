//! The scene's validation pass: what cannot produce a result is refused when planned, not
//! hours later in a stage. Each refusal names the scene key it is about.

use std::collections::BTreeSet;

use super::{Scene, ShearSet};

/// (scene key, reason).
pub type Refusal = (String, String);

fn refuse(key: &str, msg: String) -> Refusal {
    (key.into(), msg)
}

/// Every check, in the order a user would fix them.
pub fn scene(sc: &Scene) -> Result<(), Refusal> {
    finite(sc)?;
    lists(sc)?;
    start(sc)?;
    branches(sc)?;
    size(sc)?;
    contacts(sc)?;
    for (k, set) in sc.shear.iter().enumerate() {
        shear_set(sc, k, set)?;
    }
    Ok(())
}

/// What the scene's analysis assumes of the contacts: C₀ = 6 is the frictionless isostatic
/// contact number ("C_0 = 6 for the frictionless case"); with friction it lies between 4
/// (μ → ∞) and 6 and depends on μ, so a frictional scene names its own.
fn contacts(sc: &Scene) -> Result<(), Refusal> {
    let m = super::builders::material(sc)?;
    if let (Some(f), None) = (m.friction, sc.c0) {
        return Err(refuse(
            "c0",
            format!(
                "the material has friction (μ = {}), so the C* criterion's C₀ is not the \
                 frictionless 6: give c0 (between 4 and 6; e.g. the non-rattlers' contact \
                 number at this μ's isotropic φ_J)",
                f.mu
            ),
        ));
    }
    Ok(())
}

/// Every number of the scene is finite (a NaN would reach no stage as a number).
fn finite(sc: &Scene) -> Result<(), Refusal> {
    let some = |k: &'static str, v: Option<f64>| v.map(|v| (k, v));
    let values = [
        Some(("phi0", sc.phi0)),
        Some(("phi_t", sc.phi_t)),
        Some(("rate_tc", sc.rate_tc)),
        some("prepare_rate_tc", sc.prepare_rate_tc),
        some("dphi", sc.dphi),
        some("dphi_fine", sc.dphi_fine),
        some("shear_rate_tc", sc.shear_rate_tc),
        Some(("shear_amplitude", sc.shear_amplitude)),
        some("shear_deps", sc.shear_deps),
        some("c0", sc.c0),
        Some(("fnr_threshold", sc.fnr_threshold)),
    ];
    let sets = sc.shear.iter().filter_map(|s| some("shear", s.amplitude));
    match values
        .into_iter()
        .flatten()
        .chain(sets)
        .find(|(_, v)| !v.is_finite())
    {
        Some((k, v)) => Err(refuse(k, format!("{v} is not a finite number"))),
        None => Ok(()),
    }
}

fn lists(sc: &Scene) -> Result<(), Refusal> {
    if sc.seeds.is_empty() {
        return Err(refuse("seeds", "at least one seed".into()));
    }
    if sc.phi_max.is_empty() {
        return Err(refuse("phi_max", "at least one φ_max".into()));
    }
    let mut seen = BTreeSet::new();
    if let Some(s) = sc.seeds.iter().find(|s| !seen.insert(**s)) {
        return Err(refuse("seeds", format!("seed {s} is listed twice")));
    }
    if let Some(v) = &sc.shear_seeds {
        if let Some(s) = v.iter().find(|s| !sc.seeds.contains(s)) {
            return Err(refuse("shear_seeds", format!("seed {s} is not in seeds")));
        }
    }
    Ok(())
}

fn start(sc: &Scene) -> Result<(), Refusal> {
    let Some(st) = &sc.start else {
        return Ok(());
    };
    if sc.seeds.len() > 1 && !st.file.contains("{seed}") {
        return Err(refuse(
            "start.file",
            format!(
                "{} seeds would all start from the one file '{}' and repeat one \
                 experiment: name a file per seed with {{seed}} (e.g. \"s{{seed}}.data\"), \
                 or list one seed",
                sc.seeds.len(),
                st.file
            ),
        ));
    }
    if st.blake3.is_some() && sc.seeds.len() > 1 {
        return Err(refuse(
            "start.blake3",
            format!(
                "one blake3 pins one file, but {} seeds start from their own files: pin \
                 a file in a scene of one seed",
                sc.seeds.len()
            ),
        ));
    }
    Ok(())
}

/// Every φ_max above the prepared φ_t, every shear state strictly on its unloading branch.
fn branches(sc: &Scene) -> Result<(), Refusal> {
    if let Some(pm) = sc.phi_max.iter().find(|&&pm| pm <= sc.phi_t || pm.is_nan()) {
        return Err(refuse(
            "phi_max",
            format!(
                "φ_max = {pm} is not above the prepared φ_t = {}: there is nothing to over-compress",
                sc.phi_t
            ),
        ));
    }
    for set in &sc.shear {
        let off = |phi: f64| phi <= sc.phi_t || phi >= set.phi_max || phi.is_nan();
        if let Some(phi) = set.phi.iter().find(|&&phi| off(phi)) {
            return Err(refuse(
                "shear",
                format!(
                    "shear state φ = {phi}: the unloading branch it is taken from runs from \
                     φ_max = {} down to φ_t = {}, so φ must lie strictly between them",
                    set.phi_max, sc.phi_t
                ),
            ));
        }
    }
    Ok(())
}

/// Not more stages than a plan holds.
fn size(sc: &Scene) -> Result<(), Refusal> {
    let per_seed =
        sc.phi_max.len() * 2 + sc.shear.iter().map(|s| 3 * s.phi.len()).sum::<usize>() + 1;
    let stages_needed = sc.seeds.len().saturating_mul(per_seed) + 8;
    if stages_needed > crate::pipeline::plan::MAX_STAGES {
        return Err(refuse(
            "seeds",
            format!(
                "{} seeds expand to ≈ {stages_needed} stages; at most {} are planned at once \
                 (split the seeds over several pipelines sharing one store)",
                sc.seeds.len(),
                crate::pipeline::plan::MAX_STAGES
            ),
        ));
    }
    Ok(())
}

/// A shear set's seeds are the scene's, its φ_max one of the scene's, and no seed shears one
/// state twice (here or in an earlier set).
fn shear_set(sc: &Scene, k: usize, set: &ShearSet) -> Result<(), Refusal> {
    if let Some(s) = set.seeds.iter().flatten().find(|s| !sc.seeds.contains(s)) {
        return Err(refuse(
            "shear",
            format!("shear set {}: seed {s} is not in seeds", k + 1),
        ));
    }
    for &seed in &sc.seeds {
        let shears_it = sc.shears_seed(seed);
        for &phi in set.phi.iter().filter(|_| set.applies_to(seed, shears_it)) {
            let twice = sc.shear[..k].iter().any(|o| {
                o.phi_max == set.phi_max && o.applies_to(seed, shears_it) && o.phi.contains(&phi)
            });
            if twice || set.phi.iter().filter(|&&x| x == phi).count() > 1 {
                return Err(refuse(
                    "shear",
                    format!(
                        "seed {seed} shears φ = {phi} from φ_max = {} twice (each state \
                         is one shear stage: list it in one set)",
                        set.phi_max
                    ),
                ));
            }
        }
    }
    if !sc.phi_max.contains(&set.phi_max) {
        return Err(refuse(
            "shear",
            format!(
                "shear states from φ_max = {} but phi_max lists {:?}",
                set.phi_max, sc.phi_max
            ),
        ));
    }
    Ok(())
}
