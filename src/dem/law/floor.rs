//! What the rate laws save (`memjam plan`'s what-if): a stage's parameters with each state-controlled law replaced by
//! a uniform rate at its floor (the rate the law falls back to where the state needs it),
//! so `memjam plan` can price the same scene without the laws next to the scene as written.

use serde_json::{json, Value};

use super::Profile;

/// `params` with a state-controlled `profile` turned into `constant` at its floor (the
/// smaller of the law's floor and the stage's `rate_tc`); other parameters as they are.
pub fn at_floor(params: &Value) -> Value {
    let mut p = params.clone();
    let law = params
        .get("profile")
        .and_then(|v| serde_json::from_value::<Profile>(v.clone()).ok());
    let floor = match law {
        Some(Profile::Inertial { floor_tc, .. } | Profile::Agitation { floor_tc, .. }) => floor_tc,
        _ => return p,
    };
    let rate = params.get("rate_tc").and_then(Value::as_f64);
    p["profile"] = json!("constant");
    p["rate_tc"] = json!(rate.map_or(floor, |r| r.min(floor)));
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_law_becomes_its_floor_and_the_rest_stays() {
        let law = json!({ "rate_tc": 1e-3, "profile": { "agitation": { "ratio": 1e-2, "floor_tc": 1e-5 } }, "n": 3 });
        let u = at_floor(&law);
        assert_eq!(u["profile"], "constant");
        assert_eq!(u["rate_tc"], 1e-5);
        assert_eq!(u["n"], 3);
        let plain = json!({ "rate_tc": 1e-4, "profile": "cosine" });
        assert_eq!(at_floor(&plain), plain);
        assert_eq!(at_floor(&json!({ "a": 1 })), json!({ "a": 1 }));
    }
}
