//! What a reader sees for a constant's code name and an equation's label: the paper's
//! symbols (¹φ_J(0.68) for `phi_j_first@0.68`) and the equation's number in
//! memory-of-jamming.tex with what it is (`eq:strexp` → "eq. (4), φ_J(M)"). The code names
//! stay the keys everywhere else (`memjam constants`, the tables).

/// The paper's equations in the order of memory-of-jamming.tex (every one is a numbered
/// `equation`; the first, unlabelled, is (1)): label, number, what it gives.
const EQUATIONS: [(&str, u32, &str); 14] = [
    ("fabriceq", 2, "fabric"),
    ("pstar", 3, "p near jamming"),
    ("strexp", 4, "φ_J(M)"),
    ("asymptoticrelation", 5, "^∞φ_J(φ_max)"),
    ("asymptoticrelation_2", 6, "^∞φ_J against ¹φ_J"),
    ("scalejamming", 7, "ε_SJ master curve"),
    ("scalejamming2", 8, "ε_SJ master curve"),
    ("cstareqn", 9, "C*"),
    ("fNReqn", 10, "f_NR"),
    ("pstareqn", 11, "p(φ, C)"),
    ("stressratioeqn", 12, "τ/p"),
    ("fabriceqn", 13, "F_d"),
    ("QaQceqn", 14, "Q(φ)"),
    ("scalejamming_cr", 15, "ε_SJ after a reversal"),
];

/// "eq. (n), what" for an `eq:` label; anything else (a section, a table) as it is.
pub fn equation(label: &str) -> String {
    label
        .split(", ")
        .map(|part| {
            let Some(l) = part.strip_prefix("eq:") else {
                return part.to_string();
            };
            match EQUATIONS.iter().find(|(name, ..)| *name == l) {
                Some((_, n, what)) => format!("eq. ({n}), {what}"),
                None => part.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// A text with every `eq:label` it names written as "eq. (n)" (labels it does not know stay).
pub fn equations_in(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find("eq:") {
        out.push_str(&rest[..at]);
        let tail = &rest[at + 3..];
        let len = tail
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(tail.len());
        let label = &tail[..len];
        match EQUATIONS.iter().find(|(name, ..)| *name == label) {
            Some((_, n, _)) => out.push_str(&format!("eq. ({n})")),
            None => out.push_str(&rest[at..at + 3 + len]),
        }
        rest = &tail[len..];
    }
    out.push_str(rest);
    out
}

/// The symbol of a constant's code name; a name it does not know comes back as it is.
pub fn symbol(name: &str) -> String {
    let (base, at) = match name.split_once('@') {
        Some((b, a)) => (b, Some(a)),
        None => (name, None),
    };
    // The base's own name first (phi_c_fnr is eq. (10)'s amplitude, not φ_c by f_NR), then
    // with one branch suffix after another taken off (phi_c_fnr_shear).
    let (mut base, mut branch) = (base, String::new());
    while known(base).is_none() {
        let Some((b, w)) = [
            ("_shear", " (shear)"),
            ("_fnr", " (f_NR)"),
            ("_perc", " (percolation)"),
            ("_cstar", " (C*)"),
        ]
        .iter()
        .find_map(|(s, w)| base.strip_suffix(s).map(|b| (b, *w))) else {
            break;
        };
        base = b;
        branch.insert_str(0, w);
    }
    let Some(s) = known(base) else {
        return name.to_string();
    };
    match at {
        Some(a) => format!("{s}({a}){branch}"),
        None => format!("{s}{branch}"),
    }
}

/// The paper's symbol of a constant's base name (no branch suffix, no `@φ_max`).
fn known(base: &str) -> Option<String> {
    let table2 = |q: &str| {
        let (what, which) = q.rsplit_once('_')?;
        let which = match which {
            "qa" => "Q_a",
            "qc" => "Q_c",
            "psi" => "Ψ",
            _ => return None,
        };
        let what = match what {
            "ratio_max" => "(τ/p)^max",
            "beta_s" => "β_s",
            "fd_max" => "F_d^max",
            "beta_f" => "β_F",
            _ => return None,
        };
        Some(format!("{which} of {what}"))
    };
    Some(match base {
        "phi_j_first" => "¹φ_J".to_string(),
        "phi_j_inf" => "^∞φ_J".to_string(),
        "ratio_inf_first" => "(^∞φ_J − φ_c)/(¹φ_J − φ_c)".to_string(),
        "phi_c" => "φ_c".to_string(),
        "phi_c_tau" => "φ_c (τ → 0)".to_string(),
        "phi_c_strexp" => "φ_c (eq. (4), free)".to_string(),
        "phi_c_used" => "φ_c (used)".to_string(),
        "phi_c_fnr" => "eq. (10)'s amplitude φ_c".to_string(),
        "phi_cr" => "φ_cr".to_string(),
        "phi_v" => "φ_v".to_string(),
        "mu_i" => "μ_i".to_string(),
        "beta_i" => "β_i".to_string(),
        "alpha_max" => "α_max".to_string(),
        "alpha" => "α".to_string(),
        "beta" => "β".to_string(),
        "eps0" => "ε⁰".to_string(),
        "eps0_r" => "ε⁰,R".to_string(),
        "p0" => "p₀".to_string(),
        "gamma_p" => "γ_p".to_string(),
        "c1" => "C₁".to_string(),
        "theta" => "θ".to_string(),
        "g3" => "g₃".to_string(),
        other => return table2(other),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_names_read_as_the_papers_symbols() {
        assert_eq!(symbol("phi_j_first@0.68"), "¹φ_J(0.68)");
        assert_eq!(symbol("phi_j_inf@0.73"), "^∞φ_J(0.73)");
        assert_eq!(symbol("eps0_fnr"), "ε⁰ (f_NR)");
        assert_eq!(symbol("c1_shear"), "C₁ (shear)");
        assert_eq!(symbol("beta_s_qa"), "Q_a of β_s");
        assert_eq!(symbol("ratio_max_psi"), "Ψ of (τ/p)^max");
        assert_eq!(symbol("mu_i"), "μ_i");
        assert_eq!(
            symbol("phi_c_fnr_shear"),
            "eq. (10)'s amplitude φ_c (shear)"
        );
        assert_eq!(symbol("no_such_thing_shear"), "no_such_thing_shear");
        assert_eq!(symbol("something_new"), "something_new");
    }

    #[test]
    fn labels_read_as_numbered_equations() {
        assert_eq!(equation("eq:strexp"), "eq. (4), φ_J(M)");
        assert_eq!(equation("eq:QaQceqn"), "eq. (14), Q(φ)");
        assert_eq!(equation("§3.2.2 τ → 0"), "§3.2.2 τ → 0");
        assert_eq!(equation("eq:nope"), "eq:nope");
    }

    #[test]
    fn equations_in_text_are_numbered() {
        assert_eq!(
            equations_in("lines: eq:strexp with μ; eq:scalejamming_cr, eq:nope and eq:QaQceqn."),
            "lines: eq. (4) with μ; eq. (15), eq:nope and eq. (14)."
        );
        assert_eq!(equations_in("no equation"), "no equation");
    }
}
