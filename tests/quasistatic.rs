//! The rate-free protocol (issue 29): every increment of a quasi-static leg ends at rest in
//! mechanical equilibrium to its force tolerance, the leg lands on its target, and the bits
//! are the same on 1 and 2 threads and after a resume from a state saved mid-leg.

mod common;

use memjam::dem::drive::{Flow, Sampler};
use memjam::dem::law::Profile;
use memjam::dem::{Engine, EngineConfig, EngineError, State};
use memjam::measure::stress::stress;

fn jammed(n: usize, seed: u64) -> State {
    common::jammed_state(n, seed)
}

const FTOL: f64 = 1e-3;

fn aqs(step: f64) -> Profile {
    Profile::Quasistatic {
        step,
        ftol: FTOL,
        p_floor: 1e-6,
        max_iter: 20_000,
        dt_max_over_tc: 0.1,
    }
}

/// (max_i |F_i| / ⟨f_n⟩, kinetic energy, P) at the end of every increment.
type Rows = Vec<(f64, f64, f64)>;

fn watch(rows: &mut Rows) -> impl FnMut(&mut Engine) -> Result<Flow, EngineError> + '_ {
    move |e: &mut Engine| {
        let c = e.contacts()?;
        let s = e.state();
        let f_mean = c.iter().map(|c| c.fnorm).sum::<f64>() / c.len() as f64;
        let f_max = s
            .acc
            .iter()
            .zip(&s.mass)
            .map(|(a, m)| m * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt())
            .fold(0.0, f64::max);
        rows.push((f_max / f_mean, e.kinetic_energy(), stress(s, &c).pressure));
        Ok(Flow::Continue)
    }
}

#[test]
fn each_increment_ends_at_rest_in_equilibrium_and_the_leg_on_its_target() {
    let mut e = Engine::new(jammed(300, 2), EngineConfig::default()).unwrap();
    let phi0 = e.state().volume_fraction();
    let mut rows = Rows::new();
    let r = {
        let mut hook = watch(&mut rows);
        e.isotropic_to(0.71, 1.0, aqs(1e-3), &mut Sampler::every(1, &mut hook))
            .unwrap()
    };
    assert!(r.completed);
    assert!(r.steps > 0, "FIRE iterations are the leg's steps");
    assert!((e.state().volume_fraction() - 0.71).abs() < 1e-12);
    // ln(0.71/0.70)/3 per axis in steps of 1e-3: five increments.
    let expect = ((0.71f64 / phi0).ln() / 3.0 / 1e-3).ceil() as usize;
    assert_eq!(rows.len(), expect);
    for (i, &(res, ke, _)) in rows.iter().enumerate() {
        assert!(res <= FTOL, "increment {i}: max|F|/⟨f_n⟩ = {res:e}");
        assert_eq!(ke, 0.0, "increment {i} ends at rest");
    }
    // Compressed from equilibrium to equilibrium: the pressure rises every increment.
    assert!(rows.windows(2).all(|w| w[1].2 > w[0].2), "{rows:?}");
    assert!(e.state().leg.is_none());
}

#[test]
fn each_shear_increment_ends_at_rest_in_equilibrium() {
    let mut e = Engine::new(jammed(300, 3), EngineConfig::default()).unwrap();
    e.begin_shear();
    let mut rows = Rows::new();
    {
        let mut hook = watch(&mut rows);
        e.shear_to(0.004, 1.0, aqs(1e-3), &mut Sampler::every(1, &mut hook))
            .unwrap();
    }
    // The step is of e in ±e(−1, 1, 0): ε_d = √3·e.
    assert_eq!(rows.len(), (0.004 / 3f64.sqrt() / 1e-3).ceil() as usize);
    assert!(rows.iter().all(|&(res, ke, _)| res <= FTOL && ke == 0.0));
    assert!((e.state().shear_strain() - 0.004).abs() < 1e-12);
}

/// Compression then shear, quasi-statically: the state's hash (stopped after `stop_after`
/// increments of the compression, saved, restored and finished, if given).
fn run(threads: usize, stop_after: Option<usize>) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // N = 1500: above the size run on one thread.
        let mut e = Engine::new(jammed(1500, 5), EngineConfig::default()).unwrap();
        if let Some(k) = stop_after {
            let mut seen = 0;
            let mut stop = |_: &mut Engine| {
                seen += 1;
                Ok(if seen == k {
                    Flow::Stop
                } else {
                    Flow::Continue
                })
            };
            let r = e
                .isotropic_to(0.715, 1.0, aqs(1e-3), &mut Sampler::every(1, &mut stop))
                .unwrap();
            assert!(!r.completed, "stopped inside the leg");
            let saved = State::from_json(&e.state().to_json()).unwrap();
            e = Engine::new(saved, EngineConfig::default()).unwrap();
        }
        e.isotropic_to(0.715, 1.0, aqs(1e-3), &mut Sampler::none())
            .unwrap();
        e.begin_shear();
        e.shear_to(0.003, 1.0, aqs(1e-3), &mut Sampler::none())
            .unwrap();
        e.state().hash()
    })
}

#[test]
fn quasistatic_legs_give_the_same_bits_on_one_and_two_threads_and_after_a_resume() {
    let one = run(1, None);
    assert_eq!(one, run(2, None), "1 vs 2 threads");
    assert_eq!(one, run(2, Some(3)), "resumed after three increments");
}

#[test]
fn a_bad_quasistatic_profile_is_refused_by_name() {
    let mut e = Engine::new(jammed(300, 2), EngineConfig::default()).unwrap();
    for (bad, name) in [
        (aqs(0.0), "step"),
        (aqs(0.05), "step"),
        (
            Profile::Quasistatic {
                step: 1e-3,
                ftol: -1.0,
                p_floor: 1e-6,
                max_iter: 10,
                dt_max_over_tc: 0.1,
            },
            "ftol",
        ),
    ] {
        let err = e
            .isotropic_to(0.71, 1.0, bad, &mut Sampler::none())
            .unwrap_err()
            .to_string();
        assert!(err.contains(name), "{err}");
    }
}
