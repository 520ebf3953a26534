//! The fit stage's `constants` table, printed (`memjam constants`).

use serde_json::{json, Map, Value};

use crate::pipeline::table::{Table, TableError};

/// A number with five significant digits, in exponent form when very small or large.
pub fn num(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else if x == 0.0 {
        "0.0000".into()
    } else if (1e-3..1e5).contains(&x.abs()) {
        let digits = (4 - x.abs().log10().floor() as i32).clamp(0, 8) as usize;
        format!("{x:.digits$}")
    } else {
        format!("{x:.4e}")
    }
}

fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// `{ name: { value, stderr, seed_spread, seeds, paper, paper_pm, diff_sigma, equation,
/// error, flag } }`, with undefined numbers (and no error or flag) as null.
pub fn constants_json(t: &Table) -> Result<Value, TableError> {
    let name = t.get_str("name")?;
    let eq = t.get_str("equation")?;
    let err = t.get_str("error")?;
    let f = |n: &str| t.get_f64(n);
    let (v, se, sp) = (f("value")?, f("stderr")?, f("seed_spread")?);
    let (pa, pm, ds) = (f("paper")?, f("paper_pm")?, f("diff_sigma")?);
    let seeds = t.get_u64("seeds")?;
    let flag = |k: usize| match t.get_str("flag").ok().map(|f| f[k].as_str()) {
        Some(f) if !f.is_empty() => json!(f),
        _ => Value::Null,
    };
    let mut m = Map::new();
    for k in 0..t.rows() {
        m.insert(
            name[k].clone(),
            json!({
                "value": finite(v[k]), "stderr": finite(se[k]), "seed_spread": finite(sp[k]),
                "seeds": seeds[k], "paper": finite(pa[k]), "paper_pm": finite(pm[k]),
                "diff_sigma": finite(ds[k]), "equation": eq[k],
                "error": if err[k].is_empty() { Value::Null } else { json!(err[k]) },
                "flag": flag(k),
            }),
        );
    }
    Ok(Value::Object(m))
}

/// An aligned text table, failures with their reason.
pub fn constants_text(t: &Table) -> Result<String, TableError> {
    let name = t.get_str("name")?;
    let eq = t.get_str("equation")?;
    let err = t.get_str("error")?;
    let f = |n: &str| t.get_f64(n);
    let (v, se, sp) = (f("value")?, f("stderr")?, f("seed_spread")?);
    let (pa, ds) = (f("paper")?, f("diff_sigma")?);
    let scene = t.get_str("scene")?.first().cloned().unwrap_or_default();
    // Older fits have no flags.
    let flags: Vec<String> = t
        .get_str("flag")
        .map(|f| f.to_vec())
        .unwrap_or_else(|_| vec![String::new(); t.rows()]);
    let mut s = format!("scene: {scene}\n");
    s.push_str(&format!(
        "{:<22} {:>12} {:>11} {:>11} {:>10} {:>8}  {}\n",
        "name", "value", "± stderr", "seed sd", "paper", "Δ/σ", "equation"
    ));
    for k in 0..t.rows() {
        if err[k].is_empty() {
            s.push_str(&format!(
                "{:<22} {:>12} {:>11} {:>11} {:>10} {:>8}  {}\n",
                name[k],
                num(v[k]),
                num(se[k]),
                num(sp[k]),
                num(pa[k]),
                if ds[k].is_finite() {
                    format!("{:.1}", ds[k])
                } else {
                    "—".into()
                },
                eq[k]
            ));
            if !flags[k].is_empty() {
                s.push_str(&format!("{:<22} ! {}\n", "", flags[k]));
            }
        } else {
            s.push_str(&format!(
                "{:<22} {:>12}  {}: {}\n",
                name[k], "not fitted", eq[k], err[k]
            ));
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_five_significant_digits() {
        assert_eq!(num(0.65672), "0.65672");
        assert_eq!(num(1.37), "1.3700");
        assert_eq!(num(15.0), "15.000");
        assert_eq!(num(2.5e-6), "2.5000e-6");
        assert_eq!(num(f64::NAN), "—");
        assert_eq!(num(0.0), "0.0000");
    }
}
