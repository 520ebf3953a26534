//! The state-controlled rate laws of a leg (issue 18): the inertial-number law holds I at its
//! target between its floor and ceiling, both laws end exactly on the leg's target, give the
//! same bits on 1 and 2 threads, and resume from a saved state to the same bits.

mod common;

use memjam::dem::drive::{Flow, Sampler};
use memjam::dem::law::Profile;
use memjam::dem::{Engine, EngineConfig, EngineError, State};
use memjam::material::Material;
use memjam::measure::stress::stress;

fn tc() -> f64 {
    Material::default().contact_time()
}

/// A jammed packing at φ = 0.70 (N = 1500: above the size run on one thread).
fn jammed(seed: u64) -> State {
    common::jammed_state(1500, seed)
}

const I: f64 = 1e-3;

fn inertial(floor_tc: f64) -> Profile {
    Profile::Inertial {
        i: I,
        floor_tc,
        every: 50,
        growth: None,
    }
}

/// (P [Pa], the leg's rate [1/s]) right after each evaluation of the law.
fn record(e: &mut Engine, target: f64, ceiling: f64, law: Profile) -> Vec<(f64, f64)> {
    let mut rows = Vec::new();
    let mut hook = |e: &mut Engine| -> Result<Flow, EngineError> {
        let leg = e.state().leg.as_ref().map(|l| (l.done, l.rate_now));
        if let Some((done, rate)) = leg {
            if done % 50 == 1 {
                let c = e.contacts()?;
                rows.push((stress(e.state(), &c).pressure, rate));
            }
        }
        Ok(Flow::Continue)
    };
    let r = e
        .isotropic_to(target, ceiling, law, &mut Sampler::every(1, &mut hook))
        .unwrap();
    assert!(r.completed);
    rows
}

#[test]
fn the_inertial_law_holds_i_at_its_target_between_floor_and_ceiling() {
    let m = Material::default();
    let d = 2.0 * m.r_mean;
    // Held where 5e-5 < 0.57·I·√p < 3e-4, i.e. 7.7e-3 < p < 0.28: all of 0.70 → 0.76.
    let (floor, ceiling) = (5e-5 / tc(), 3e-4 / tc());
    let mut e = Engine::new(jammed(3), EngineConfig::default()).unwrap();
    let rows = record(&mut e, 0.76, ceiling, inertial(5e-5));
    assert!(rows.len() > 20, "{} evaluations", rows.len());
    let (mut held, mut capped) = (0, 0);
    for &(p, rate) in &rows {
        assert!(
            rate >= floor * (1.0 - 1e-12) && rate <= ceiling * (1.0 + 1e-12),
            "{rate}"
        );
        // P one step after the evaluation: I = ε̇·d·√(ρ/P) within 1 %.
        let i = rate * d * (m.rho / p).sqrt();
        let wanted = I * (p / m.rho).sqrt() / d;
        if wanted < ceiling && wanted > floor {
            assert!((i / I - 1.0).abs() < 0.01, "I = {i:.4e} at P = {p:.3e} Pa");
            held += 1;
        } else if wanted >= ceiling {
            assert_eq!(rate, ceiling);
            capped += 1;
        }
    }
    assert!(
        held > 10,
        "{held} evaluations held I, {capped} at the ceiling"
    );
    assert!(
        (e.state().volume_fraction() - 0.76).abs() < 1e-12,
        "ends on the target"
    );

    // Unloading into the unjammed range: the pressure vanishes and the floor rules.
    let rows = record(&mut e, 0.60, ceiling, inertial(5e-5));
    let last = rows.last().unwrap();
    let p = last.0 * 2.0 * m.r_mean / m.k;
    assert!(p < 1e-6, "unjammed at φ = 0.60: p = {p:e}");
    assert_eq!(last.1, floor);
    assert!((e.state().volume_fraction() - 0.60).abs() < 1e-12);
}

/// The shear law's growth cap: a leg starts from its floor (within ×2 of it at the first
/// evaluation) however jammed the packing is, the
/// rate grows at most ×2 per evaluation, and it still reaches the rate that holds I (issue 29:
/// fast only while jammed, back to the floor on a reversal).
#[test]
fn a_growth_capped_inertial_law_starts_each_leg_at_its_floor() {
    let (floor, ceiling) = (1e-5 / tc(), 3e-4 / tc());
    let law = Profile::Inertial {
        i: I,
        floor_tc: 1e-5,
        every: 50,
        growth: Some(2.0),
    };
    let mut e = Engine::new(jammed(3), EngineConfig::default()).unwrap();
    let free = record(
        &mut Engine::new(jammed(3), EngineConfig::default()).unwrap(),
        0.76,
        ceiling,
        inertial(1e-5),
    );
    let rows = record(&mut e, 0.76, ceiling, law);
    assert!(rows[0].1 <= 2.0 * floor * (1.0 + 1e-12), "{:e}", rows[0].1);
    assert!(
        free[0].1 > 2.0 * floor,
        "the free law starts fast: {:e}",
        free[0].1
    );
    for w in rows.windows(2) {
        assert!(
            w[1].1 <= 2.0 * w[0].1 * (1.0 + 1e-12),
            "{:e} → {:e}",
            w[0].1,
            w[1].1
        );
    }
    let top = rows.iter().map(|r| r.1).fold(0.0, f64::max);
    assert!(top > 4.0 * floor, "it speeds up while jammed: {top:e}");
    assert!((e.state().volume_fraction() - 0.76).abs() < 1e-12);
    // A reversal is a new leg: back at the floor although the packing is still jammed.
    let back = record(&mut e, 0.75, ceiling, law);
    assert!(back[0].1 <= 2.0 * floor * (1.0 + 1e-12), "{:e}", back[0].1);
    let bad = Profile::Inertial {
        i: I,
        floor_tc: 1e-5,
        every: 50,
        growth: Some(1.0),
    };
    assert!(bad.check().unwrap_err().contains("growth"));
}

#[test]
fn the_agitation_law_speeds_up_when_calm_and_ends_on_target() {
    let (floor, ceiling) = (1e-5 / tc(), 1e-3 / tc());
    let law = Profile::Agitation {
        ratio: 1e-3,
        floor_tc: 1e-5,
        every: 50,
    };
    let mut e = Engine::new(jammed(4), EngineConfig::default()).unwrap();
    let rows = record(&mut e, 0.74, ceiling, law);
    assert_eq!(rows[0].1, floor, "a leg starts at the floor");
    assert!(rows
        .iter()
        .all(|r| r.1 >= floor * (1.0 - 1e-12) && r.1 <= ceiling * (1.0 + 1e-12)));
    let top = rows.iter().map(|r| r.1).fold(0.0, f64::max);
    assert!(
        top > 10.0 * floor,
        "a relaxed jammed packing is driven faster: {top:e}"
    );
    // Each evaluation changes the rate by at most ×2.
    for w in rows.windows(2) {
        assert!(w[1].1 <= 2.0 * w[0].1 * (1.0 + 1e-12) && w[1].1 >= 0.5 * w[0].1 * (1.0 - 1e-12));
    }
    assert!((e.state().volume_fraction() - 0.74).abs() < 1e-12);
    e.begin_shear();
    let r = e
        .shear_to(0.02, ceiling, law, &mut Sampler::none())
        .unwrap();
    assert!(r.completed);
    assert!(
        (e.state().shear_strain() - 0.02).abs() < 1e-12,
        "{}",
        e.state().shear_strain()
    );
}

/// Compression and shear under each law: the state's hash.
fn protocol(threads: usize, law: Profile, stop_at: Option<u64>) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut e = Engine::new(jammed(5), EngineConfig::default()).unwrap();
        let ceiling = 1e-3 / tc();
        if let Some(at) = stop_at {
            let mut stop = |e: &mut Engine| {
                Ok(if e.state().step == at {
                    Flow::Stop
                } else {
                    Flow::Continue
                })
            };
            let r = e
                .isotropic_to(0.72, ceiling, law, &mut Sampler::every(1, &mut stop))
                .unwrap();
            assert!(!r.completed, "stopped inside the leg");
            let saved = State::from_json(&e.state().to_json()).unwrap();
            e = Engine::new(saved, EngineConfig::default()).unwrap();
        }
        e.isotropic_to(0.72, ceiling, law, &mut Sampler::none())
            .unwrap();
        e.begin_shear();
        e.shear_to(0.01, ceiling, law, &mut Sampler::none())
            .unwrap();
        e.state().hash()
    })
}

#[test]
fn both_laws_give_the_same_bits_on_one_and_two_threads_and_after_a_resume() {
    for law in [
        inertial(1e-5),
        Profile::Agitation {
            ratio: 1e-3,
            floor_tc: 1e-5,
            every: 37,
        },
    ] {
        let one = protocol(1, law, None);
        assert_eq!(one, protocol(2, law, None), "{law:?}: 1 vs 2 threads");
        let start = jammed(5).step;
        assert_eq!(one, protocol(2, law, Some(start + 234)), "{law:?}: resumed");
    }
    let other = Profile::Inertial {
        i: 2.0 * I,
        floor_tc: 1e-5,
        every: 50,
        growth: None,
    };
    assert_ne!(protocol(2, inertial(1e-5), None), protocol(2, other, None));
}

#[test]
fn bad_law_parameters_are_refused_with_the_reason() {
    for (law, says) in [
        (inertial(0.0), "floor_tc"),
        (
            Profile::Inertial {
                i: f64::NAN,
                floor_tc: 1e-5,
                every: 50,
                growth: None,
            },
            "inertial.i",
        ),
        (
            Profile::Agitation {
                ratio: 1e-3,
                floor_tc: 1e-5,
                every: 0,
            },
            "every",
        ),
    ] {
        let e = law.check().unwrap_err();
        assert!(e.contains(says), "{e}");
    }
}
