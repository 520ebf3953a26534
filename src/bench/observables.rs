//! `memjam bench observables`: the cost of each observable relative to one engine step.

use serde::Serialize;
use std::time::Instant;

use super::dem::{prepare_packing, DemBench};
use crate::dem::EngineError;
use crate::measure::{measure_contacts, MeasureParams, Observables};

#[derive(Clone, Debug, Serialize)]
pub struct ObservableCost {
    pub name: String,
    pub seconds: f64,
    /// Cost in units of one engine step.
    pub steps: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct ObservablesBenchResult {
    pub n: usize,
    pub phi: f64,
    pub threads: usize,
    pub step_seconds: f64,
    /// Building the contact list every measurement starts from.
    pub contacts: ObservableCost,
    pub observables: Vec<ObservableCost>,
}

/// Median of `reps` timings of `f`.
fn median_time(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

pub fn run(b: &DemBench, reps: usize) -> Result<ObservablesBenchResult, EngineError> {
    let mut e = prepare_packing(b)?;
    let l = e.state().pbox.l;
    let steps = b.steps.max(1);
    let t0 = Instant::now();
    for _ in 0..steps {
        e.step_to(l)?;
    }
    let step_seconds = t0.elapsed().as_secs_f64() / steps as f64;
    let reps = reps.max(1);
    let mut contacts = Vec::new();
    let t_contacts = median_time(reps, || contacts = e.contacts().expect("list is valid"));
    let params = MeasureParams::default();
    let state = e.state();
    let cost = |name: &str, seconds: f64| ObservableCost {
        name: name.to_string(),
        seconds,
        steps: seconds / step_seconds,
    };
    let observables = Observables::names()
        .iter()
        .map(|(name, o)| {
            let s = median_time(reps, || {
                std::hint::black_box(measure_contacts(state, &contacts, *o, &params));
            });
            cost(name, s)
        })
        .collect();
    Ok(ObservablesBenchResult {
        n: b.n,
        phi: state.volume_fraction(),
        threads: rayon::current_num_threads(),
        step_seconds,
        contacts: cost("contact list", t_contacts),
        observables,
    })
}
