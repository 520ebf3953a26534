//! `memjam bench stability`: the engine where DEM codes break.
//!
//! - dt from t_c/200 to past the stability limit on an undamped dense gas: the energy error
//!   and its order of convergence; past the limit, where the run is stopped and how.
//! - extreme over-compression (φ_max up to 0.95), very fast rates: finished, or the error
//!   that stopped it and at which step.
//! - tiny and odd systems (N = 1, 2, 7), and boxes sheared until much longer than wide.
//! - a long isochoric shear: drift of the volume and growth of the momentum.
//!
//! Every case reports what happened; nothing here panics on a physics failure.

use serde::Serialize;
use std::time::Instant;

use crate::dem::drive::Sampler;
use crate::dem::init::{random_gas, GasSpec};
use crate::dem::law::Profile;
use crate::dem::{Engine, EngineConfig};
use crate::material::Material;

#[derive(Clone, Debug, Serialize)]
pub struct Case {
    pub group: &'static str,
    pub name: String,
    /// What was measured, or the error that stopped the run.
    pub outcome: String,
    /// Steps run (until the error, if any).
    pub steps: u64,
    pub value: f64,
    pub seconds: f64,
}

impl Case {
    /// A case whose run stopped with `err`, timed from `t0`.
    fn stopped(group: &'static str, name: String, err: String, t0: Instant) -> Case {
        Case {
            group,
            name,
            outcome: format!("stopped: {err}"),
            steps: 0,
            value: f64::NAN,
            seconds: t0.elapsed().as_secs_f64(),
        }
    }
}

fn gas(m: &Material, n: usize, phi: f64, seed: u64, v0: f64) -> Result<Engine, String> {
    let s = random_gas(m, &GasSpec { n, phi, seed, v0 }).map_err(|e| e.to_string())?;
    Engine::new(s, EngineConfig::default()).map_err(|e| e.to_string())
}

/// Relative energy error over a fixed physical time, per dt/t_c.
fn energy_vs_dt(out: &mut Vec<Case>) {
    let m0 = Material {
        gamma: 0.0,
        gamma_b: 0.0,
        ..Material::default()
    };
    let limit = m0.stability_limit() / m0.contact_time();
    let horizon = 400.0; // contact times
    let mut factors: Vec<f64> = vec![
        1.0 / 200.0,
        1.0 / 100.0,
        1.0 / 50.0,
        1.0 / 20.0,
        1.0 / 10.0,
        1.0 / 5.0,
    ];
    factors.extend([0.9 * limit, 1.1 * limit, 2.0 * limit]);
    let mut prev: Option<(f64, f64)> = None;
    let mut curve: Vec<(f64, f64)> = Vec::new();
    for f in factors {
        let m = Material {
            dt_over_tc: f,
            ..m0.clone()
        };
        let t0 = Instant::now();
        let name = format!("dt = {f:.4} t_c ({:.2} of the stability limit)", f / limit);
        let mut e = match gas(&m, 400, 0.4, 3, 2.0) {
            Ok(e) => e,
            Err(err) => {
                out.push(Case {
                    group: "dt",
                    name,
                    outcome: format!("rejected before step 1: {err}"),
                    steps: 0,
                    value: f64::NAN,
                    seconds: 0.0,
                });
                continue;
            }
        };
        let energy = |e: &mut Engine| e.kinetic_energy() + e.elastic_energy().unwrap_or(f64::NAN);
        let e0 = energy(&mut e);
        let steps = (horizon / f).ceil() as u64;
        let l = e.state().pbox.l;
        let mut worst: f64 = 0.0;
        let mut failed = None;
        for k in 0..steps {
            if let Err(err) = e.step_to(l) {
                failed = Some((k, err.to_string()));
                break;
            }
            if k % 100 == 99 {
                worst = worst.max((energy(&mut e) / e0 - 1.0).abs());
            }
        }
        let seconds = t0.elapsed().as_secs_f64();
        let case = match failed {
            Some((k, err)) => Case {
                group: "dt",
                name,
                outcome: format!("stopped at step {k}: {err}"),
                steps: k,
                value: f64::NAN,
                seconds,
            },
            None => {
                let order = prev
                    .filter(|p| p.1 > 0.0 && worst > 0.0)
                    .map(|(pf, pe)| (worst / pe).ln() / (f / pf).ln());
                prev = Some((f, worst));
                if worst > 0.0 {
                    curve.push((f.ln(), worst.ln()));
                }
                Case {
                    group: "dt",
                    name,
                    outcome: format!(
                        "max |E/E₀ − 1| = {worst:.2e} over {horizon} t_c{}",
                        order
                            .map(|o| format!("; order {o:.2} from the previous dt"))
                            .unwrap_or_default()
                    ),
                    steps,
                    value: worst,
                    seconds,
                }
            }
        };
        out.push(case);
    }
    // The order over the whole range: the slope of ln error against ln dt (least squares).
    if curve.len() >= 3 {
        let k = curve.len() as f64;
        let (mx, my) = (
            curve.iter().map(|c| c.0).sum::<f64>() / k,
            curve.iter().map(|c| c.1).sum::<f64>() / k,
        );
        let sxy: f64 = curve.iter().map(|c| (c.0 - mx) * (c.1 - my)).sum();
        let sxx: f64 = curve.iter().map(|c| (c.0 - mx).powi(2)).sum();
        out.push(Case {
            group: "dt",
            name: format!("order of convergence over {} dt", curve.len()),
            outcome: format!("energy error ∝ dt^{:.2} (velocity Verlet: 2)", sxy / sxx),
            steps: 0,
            value: sxy / sxx,
            seconds: 0.0,
        });
    }
}

/// Compression to high φ and at high rates: the run either finishes or stops with the
/// engine's named error.
fn compression(out: &mut Vec<Case>) {
    let m = Material::default();
    let tc = m.contact_time();
    for (phi, rate) in [
        (0.82, 1e-3),
        (0.9, 1e-3),
        (0.95, 1e-3),
        (0.7, 1e-1),
        (0.7, 1.0),
    ] {
        let name = format!("φ → {phi} at ε̇·t_c = {rate:e}");
        let t0 = Instant::now();
        let r = gas(&m, 500, 0.3, 1, 0.01).and_then(|mut e| {
            let s0 = e.state().step;
            let res = e.isotropic_to(phi, rate / tc, Profile::Cosine, &mut Sampler::none());
            let steps = e.state().step - s0;
            match res {
                Ok(_) => {
                    let c = e.contacts().map_err(|x| x.to_string())?;
                    let worst = c.iter().map(|c| c.overlap).fold(0.0, f64::max) / m.r_min();
                    Ok((
                        steps,
                        format!(
                            "finished at φ = {:.4}; largest overlap {worst:.3} r_min",
                            e.state().volume_fraction()
                        ),
                        worst,
                    ))
                }
                Err(err) => Ok((steps, format!("stopped at step {steps}: {err}"), f64::NAN)),
            }
        });
        let seconds = t0.elapsed().as_secs_f64();
        out.push(match r {
            Ok((steps, outcome, v)) => Case {
                group: "compression",
                name,
                outcome,
                steps,
                value: v,
                seconds,
            },
            Err(err) => Case {
                group: "compression",
                name,
                outcome: format!("rejected: {err}"),
                steps: 0,
                value: f64::NAN,
                seconds,
            },
        });
    }
}

fn small_systems(out: &mut Vec<Case>) {
    let m = Material::default();
    let tc = m.contact_time();
    for n in [0usize, 1, 2, 7] {
        let name = format!("N = {n}: gas → φ = 0.5, relax");
        let r = gas(&m, n, 0.3, 1, 0.01).and_then(|mut e| {
            e.isotropic_to(0.5, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
                .map_err(|x| x.to_string())?;
            let rep = e
                .relax(1e-20, 2000, 100, &mut Sampler::none())
                .map_err(|x| x.to_string())?;
            Ok(format!(
                "finished at φ = {:.4} after {} steps (relaxed: {:?})",
                e.state().volume_fraction(),
                e.state().step,
                rep.converged
            ))
        });
        out.push(Case {
            group: "small",
            name,
            outcome: r.unwrap_or_else(|err| format!("rejected: {err}")),
            steps: 0,
            value: f64::NAN,
            seconds: 0.0,
        });
    }
}

/// A box much longer than wide, reached the way a study would: pure shear to large ε_d
/// stretches x and shrinks y (L_x/L_y = exp(2ε_d/√3)); the run either goes on with the
/// volume kept or stops where the short edge gets shorter than twice the interaction range.
fn long_box(out: &mut Vec<Case>) {
    let m = Material::default();
    let tc = m.contact_time();
    for (n, eps) in [(1000usize, 1.0), (1000, 2.0), (4000, 2.0)] {
        let t0 = Instant::now();
        let r = gas(&m, n, 0.3, 1, 0.01).and_then(|mut e| {
            e.isotropic_to(0.7, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
                .map_err(|x| x.to_string())?;
            e.begin_shear();
            let v0 = e.state().pbox.volume();
            let s0 = e.state().step;
            let res = e.shear_to(eps, 1e-2 / tc, Profile::Cosine, &mut Sampler::none());
            let l = e.state().pbox.l;
            let steps = e.state().step - s0;
            let shape = format!("L_x/L_y = {:.2}, L_z/L_y = {:.2}", l[0] / l[1], l[2] / l[1]);
            Ok(match res {
                Ok(_) => (
                    steps,
                    format!(
                        "finished: {shape}; |V/V₀ − 1| = {:.1e}",
                        (e.state().pbox.volume() / v0 - 1.0).abs()
                    ),
                ),
                Err(err) => (
                    steps,
                    format!("stopped at step {steps} with {shape}: {err}"),
                ),
            })
        });
        let seconds = t0.elapsed().as_secs_f64();
        out.push(match r {
            Ok((steps, outcome)) => Case {
                group: "long box",
                name: format!("N = {n}, φ = 0.7, pure shear to ε_d = {eps}"),
                outcome,
                steps,
                value: f64::NAN,
                seconds,
            },
            Err(err) => Case {
                group: "long box",
                name: format!("N = {n}"),
                outcome: format!("rejected: {err}"),
                steps: 0,
                value: f64::NAN,
                seconds,
            },
        });
    }
}

/// A jammed packing sheared back and forth for `steps` steps: volume drift and momentum.
/// Without background damping (γ_b acts against the affine flow, which carries momentum), so
/// that the contact forces alone must conserve it.
fn long_shear(out: &mut Vec<Case>, steps: u64) {
    let m = Material {
        gamma_b: 0.0,
        ..Material::default()
    };
    let tc = m.contact_time();
    let t0 = Instant::now();
    let r = gas(&m, 300, 0.3, 1, 0.01).and_then(|mut e| {
        e.isotropic_to(0.7, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
            .map_err(|x| x.to_string())?;
        e.begin_shear();
        let v0 = e.state().pbox.volume();
        let s0 = e.state().step;
        let scale = |e: &Engine| {
            e.state()
                .vel
                .iter()
                .zip(&e.state().mass)
                .map(|(v, m)| m * v.iter().map(|c| c.abs()).sum::<f64>())
                .sum::<f64>()
        };
        let mut p_scale = scale(&e).max(1e-30);
        let (mut worst_v, mut worst_p): (f64, f64) = (0.0, 0.0);
        let mut target = 0.1;
        while e.state().step - s0 < steps {
            e.shear_to(target, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
                .map_err(|x| x.to_string())?;
            worst_v = worst_v.max((e.state().pbox.volume() / v0 - 1.0).abs());
            let p = e.momentum();
            p_scale = p_scale.max(scale(&e));
            worst_p = worst_p.max(p.iter().map(|c| c.abs()).fold(0.0, f64::max) / p_scale);
            target = -target;
        }
        Ok((e.state().step - s0, worst_v, worst_p))
    });
    let seconds = t0.elapsed().as_secs_f64();
    out.push(match r {
        Ok((n, v, p)) => Case {
            group: "shear",
            name: format!("isochoric shear ±0.1 at φ = 0.7, N = 300, γ_b = 0, {n} steps"),
            outcome: format!("max |V/V₀ − 1| = {v:.2e}; max |Σ m v| / max Σ m|v| = {p:.2e}"),
            steps: n,
            value: v,
            seconds,
        },
        Err(err) => Case {
            group: "shear",
            name: "isochoric shear".into(),
            outcome: format!("stopped: {err}"),
            steps: 0,
            value: f64::NAN,
            seconds,
        },
    });
}

/// Energy bookkeeping under isochoric shear of a jammed, damped packing: the change of
/// kinetic + elastic energy against the work the box does on the contacts minus what the
/// dashpots and the background damping dissipate, integrated (trapezoid) step by step.
///   P_box = Σ_c f_c·δ̇_affine (δ̇_affine = −(ε̇ ⊙ d)·n),
///   P_diss = Σ_c γ δ̇² (δ̇ = (f − kδ)/γ, the full approach rate) + Σ_i γ_b |v_i|².
fn energy_balance(out: &mut Vec<Case>, steps: u64) {
    // The same physical time at two time steps: a discretisation residual shrinks with dt.
    for (f, k) in [(1.0 / 50.0, 1), (1.0 / 100.0, 2)] {
        energy_balance_at(
            out,
            Material {
                dt_over_tc: f,
                ..Material::default()
            },
            steps * k,
        );
    }
}

/// (steps, ΔE, box work, dissipated) over `steps` steps of isochoric shear ±0.05 at
/// ε̇·t_c = `shear_rate_tc` of a 300-particle packing compressed to φ = 0.68 (see
/// `energy_balance`); at a rate of 0 the box stays put and the steps are the packing's
/// relaxation after the compression.
pub fn energy_budget(
    m: &Material,
    steps: u64,
    shear_rate_tc: f64,
) -> Result<(u64, f64, f64, f64), String> {
    let m = m.clone();
    let tc = m.contact_time();
    gas(&m, 300, 0.3, 2, 0.01).and_then(|mut e| {
        e.isotropic_to(0.68, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
            .map_err(|x| x.to_string())?;
        e.begin_shear();
        let power = |e: &mut Engine| -> Result<(f64, f64, f64), String> {
            let rate = e.state().strain_rate;
            let c = e.contacts().map_err(|x| x.to_string())?;
            let (mut pb, mut pd, mut el) = (0.0, 0.0, 0.0);
            for c in &c {
                let d = c.branch;
                let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                let affine =
                    -(rate[0] * d[0] * d[0] + rate[1] * d[1] * d[1] + rate[2] * d[2] * d[2]) / dist;
                pb += c.fnorm * affine;
                if m.gamma > 0.0 {
                    let visc = c.fnorm - m.k * c.overlap;
                    pd += visc * visc / m.gamma;
                }
                let pos = &e.state().pos;
                el += crate::dem::contact::elastic_energy(&m, pos[c.i][3], pos[c.j][3], c.overlap);
            }
            let st = e.state();
            pd += st
                .vel
                .iter()
                .map(|v| m.gamma_b * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
                .sum::<f64>();
            Ok((pb, pd, el + e.kinetic_energy()))
        };
        let dt = e.dt();
        let target = 0.05;
        let rate = shear_rate_tc / tc;
        let (mut w, mut dis) = (0.0, 0.0);
        let (mut pb0, mut pd0, e0) = power(&mut e)?;
        let mut n = 0u64;
        let mut dir = 1.0;
        let s0 = e.state().step;
        while n < steps {
            // One step at a time, so that the powers are sampled every step.
            let l = e.state().pbox.l;
            let f = (rate * dt * dir).exp();
            e.step_to([l[0] * f, l[1] / f, l[2]])
                .map_err(|x| x.to_string())?;
            let (pb, pd, _) = power(&mut e)?;
            w += 0.5 * (pb0 + pb) * dt;
            dis += 0.5 * (pd0 + pd) * dt;
            (pb0, pd0) = (pb, pd);
            n = e.state().step - s0;
            let eps = (e.state().pbox.l[0] / e.state().shear_origin[0]).ln();
            if eps.abs() > target && eps.signum() == dir {
                dir = -dir;
            }
        }
        let (_, _, e1) = power(&mut e)?;
        Ok((n, e1 - e0, w, dis))
    })
}

fn energy_balance_at(out: &mut Vec<Case>, m: Material, steps: u64) {
    let t0 = Instant::now();
    let r = energy_budget(&m, steps, 1e-3);
    let seconds = t0.elapsed().as_secs_f64();
    out.push(match r {
        Ok((n, de, w, d)) => {
            let residual = de - (w - d);
            Case {
                group: "energy",
                name: format!("bookkeeping, shear ±0.05, φ = 0.68, N = 300, dt = t_c/{:.0}", 1.0 / m.dt_over_tc),
                outcome: format!(
                    "ΔE = {de:.4e} J, box work {w:.4e} J, dissipated {d:.4e} J: residual {residual:.2e} J = {:.2e} of the work",
                    (residual / w).abs()
                ),
                steps: n,
                value: (residual / w).abs(),
                seconds,
            }
        }
        Err(err) => Case { group: "energy", name: "bookkeeping".into(), outcome: format!("stopped: {err}"), steps: 0, value: f64::NAN, seconds },
    });
}

/// The checks a time step dt = t_c/d must pass before a protocol may use it, for each d:
/// binary collisions (contact time, restitution, largest overlap against the undamped
/// amplitude), a compression to φ = 0.82 (largest overlap, pressure against the first
/// divisor's) and the energy balance of a relaxation at fixed box.
fn time_steps(out: &mut Vec<Case>, divisors: &[f64], energy_steps: u64) {
    let mut p_first: Option<f64> = None;
    for &d in divisors {
        let m = Material {
            dt_over_tc: 1.0 / d,
            ..Material::default()
        };
        let group = "time step";
        for (what, r2, v) in [
            ("smallest pair", m.r_min(), 0.5),
            ("r_min–r_max pair", m.r_max(), 0.3),
        ] {
            let t0 = Instant::now();
            let collision = Material {
                gamma_b: 0.0,
                ..m.clone()
            };
            let r = super::collision::worst_errors(&collision, collision.r_min(), r2, v);
            out.push(Case {
                group,
                name: format!("dt = t_c/{d}: collision, {what}"),
                outcome: match &r {
                    Ok(w) => format!(
                        "t_c error {:.2e}, restitution error {:.2e}, largest overlap {:.4} of the undamped amplitude",
                        w.contact_time, w.restitution, w.overlap_over_bound
                    ),
                    Err(err) => format!("stopped: {err}"),
                },
                steps: 0,
                value: r.map_or(f64::NAN, |w| w.contact_time.max(w.restitution)),
                seconds: t0.elapsed().as_secs_f64(),
            });
        }
        let t1 = Instant::now();
        let tc = m.contact_time();
        // dt changes the realization: three seeds give the spread a difference is read against.
        let compressed = |seed: u64| {
            gas(&m, 500, 0.3, seed, 0.01).and_then(|mut e| {
                let s0 = e.state().step;
                e.isotropic_to(0.82, 1e-4 / tc, Profile::Cosine, &mut Sampler::none())
                    .map_err(|x| x.to_string())?;
                let c = e.contacts().map_err(|x| x.to_string())?;
                let worst = c.iter().map(|c| c.overlap).fold(0.0, f64::max) / m.r_min();
                let v = e.state().pbox.volume();
                let p: f64 = c
                    .iter()
                    .map(|c| c.fnorm * crate::dem::pbox::norm2(c.branch).sqrt())
                    .sum::<f64>()
                    / (3.0 * v);
                Ok((e.state().step - s0, worst, p))
            })
        };
        let r: Result<Vec<(u64, f64, f64)>, String> = (1..=3).map(compressed).collect();
        out.push(match r {
            Ok(runs) => {
                let worst = runs.iter().map(|r| r.1).fold(0.0, f64::max);
                let ps: Vec<f64> = runs.iter().map(|r| r.2).collect();
                let mean = ps.iter().sum::<f64>() / 3.0;
                let sd = (ps.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
                let p0 = *p_first.get_or_insert(mean);
                Case {
                    group,
                    name: format!("dt = t_c/{d}: φ 0.3 → 0.82 at ε̇·t_c = 1e-4, N = 500, 3 seeds"),
                    outcome: format!(
                        "largest overlap {worst:.4} r_min; p = {mean:.5e} Pa (seed sd {:.1} %), {:+.2} % against dt = t_c/{}",
                        100.0 * sd / mean,
                        100.0 * (mean / p0 - 1.0),
                        divisors[0]
                    ),
                    steps: runs.iter().map(|r| r.0).sum(),
                    value: worst,
                    seconds: t1.elapsed().as_secs_f64(),
                }
            }
            Err(err) => Case::stopped(group, format!("dt = t_c/{d}: compression"), err, t1),
        });
        let t2 = Instant::now();
        // The same physical time of relaxation at every dt.
        let steps = (energy_steps as f64 * d / 50.0).round() as u64;
        let r = energy_budget(&m, steps, 0.0);
        out.push(match r {
            Ok((n, de, _, dis)) => Case {
                group,
                name: format!("dt = t_c/{d}: relaxation at φ = 0.68, N = 300"),
                outcome: format!(
                    "ΔE = {de:.4e} J, dissipated {dis:.4e} J: residual {:.2e} of the dissipated",
                    ((de + dis) / dis).abs()
                ),
                steps: n,
                value: ((de + dis) / dis).abs(),
                seconds: t2.elapsed().as_secs_f64(),
            },
            Err(err) => Case::stopped(group, format!("dt = t_c/{d}: relaxation"), err, t2),
        });
    }
}

/// Every group; `divisors` are the time steps t_c/d of the time-step group (none: skipped).
pub fn run(
    shear_steps: u64,
    energy_steps: u64,
    divisors: &[f64],
    progress: &mut dyn FnMut(&Case),
) -> Vec<Case> {
    let mut out = Vec::new();
    type Group<'a> = &'a dyn Fn(&mut Vec<Case>);
    let stages: [Group; 7] = [
        &energy_vs_dt,
        &compression,
        &small_systems,
        &long_box,
        &|o| long_shear(o, shear_steps),
        &|o| energy_balance(o, energy_steps),
        &|o| time_steps(o, divisors, energy_steps),
    ];
    for f in stages {
        let before = out.len();
        f(&mut out);
        for c in &out[before..] {
            progress(c);
        }
    }
    out
}
