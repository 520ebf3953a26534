//! The engine against formulas: binary collisions, energy and momentum conservation.

use memjam::dem::drive::{Profile, Sampler};
use memjam::dem::init::{random_gas, GasSpec};
use memjam::dem::pbox::PeriodicBox;
use memjam::dem::{state_from_particles, Engine, EngineConfig};
use memjam::material::Material;

/// Head-on collision of radii r1, r2 approaching at relative speed `v`; returns the measured
/// contact duration (overlap zero crossings, linearly interpolated) and restitution.
fn collide(m: &Material, r1: f64, r2: f64, v: f64, shift: f64) -> (f64, f64) {
    let l = 20e-3;
    let gap = 0.002 * m.r_min() + shift;
    let x1 = 0.5 * l - 0.5 * (r1 + r2 + gap);
    let x2 = x1 + r1 + r2 + gap;
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(l),
        vec![[x1, 0.5 * l, 0.5 * l, r1], [x2, 0.5 * l, 0.5 * l, r2]],
        vec![[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]],
        0,
    );
    let mut e = Engine::new(st, EngineConfig::default()).unwrap();
    let dt = e.dt();
    let overlap = |e: &Engine| {
        let p = &e.state().pos;
        p[0][3] + p[1][3] - (p[1][0] - p[0][0])
    };
    let rel_v = |e: &Engine| e.state().vel[0][0] - e.state().vel[1][0];
    let v_before = rel_v(&e);
    let (mut t_on, mut t_off) = (None, None);
    let mut prev = overlap(&e);
    let l0 = e.state().pbox.l;
    for _ in 0..100_000 {
        e.step_to(l0).unwrap();
        let now = overlap(&e);
        let t = e.state().time;
        if prev <= 0.0 && now > 0.0 && t_on.is_none() {
            t_on = Some(t - dt * now / (now - prev));
        }
        if prev > 0.0 && now <= 0.0 && t_on.is_some() {
            t_off = Some(t - dt * now / (now - prev));
            break;
        }
        prev = now;
    }
    // The last kick window may reach past the end of the contact: let it close.
    for _ in 0..3 {
        e.step_to(l0).unwrap();
    }
    let v_after = rel_v(&e);
    (t_off.unwrap() - t_on.unwrap(), -v_after / v_before)
}

fn collision_material() -> Material {
    Material {
        gamma_b: 0.0,
        ..Material::default()
    }
}

/// Worst relative errors of contact time and restitution over several phases of the
/// contact start within a step.
fn worst_collision_error(m: &Material, r1: f64, r2: f64, v: f64) -> (f64, f64) {
    let (m1, m2) = (m.mass(r1), m.mass(r2));
    let m_red = m1 * m2 / (m1 + m2);
    let (tc0, e0) = (m.contact_time_for(m_red), m.restitution_for(m_red));
    let (mut wt, mut we) = (0.0f64, 0.0f64);
    for phase in [0.0, 0.25, 0.5, 0.75] {
        let (tc, e) = collide(m, r1, r2, v, phase * v * m.dt());
        wt = wt.max((tc / tc0 - 1.0).abs());
        we = we.max((e / e0 - 1.0).abs());
    }
    (wt, we)
}

#[test]
fn collision_of_smallest_pair_matches_spring_dashpot() {
    let m = collision_material();
    let (et, ee) = worst_collision_error(&m, m.r_min(), m.r_min(), 0.5);
    assert!(
        et < 1e-3 && ee < 1e-3,
        "t_c error {et:e}, restitution error {ee:e}"
    );
    // The smallest pair's contact time is the material's t_c.
    let m_red = m.mass(m.r_min()) / 2.0;
    assert!((m.contact_time_for(m_red) / m.contact_time() - 1.0).abs() < 1e-15);
}

#[test]
fn collision_of_mixed_pair_matches_spring_dashpot() {
    let m = collision_material();
    let (et, ee) = worst_collision_error(&m, m.r_min(), m.r_max(), 0.3);
    assert!(
        et < 1e-3 && ee < 1e-3,
        "t_c error {et:e}, restitution error {ee:e}"
    );
}

#[test]
fn collision_errors_are_second_order_in_dt() {
    let at = |dt_over_tc: f64| {
        let m = Material {
            dt_over_tc,
            ..collision_material()
        };
        worst_collision_error(&m, m.r_min(), m.r_min(), 0.5)
    };
    let (t50, e50) = at(1.0 / 50.0);
    let (t100, e100) = at(1.0 / 100.0);
    // Halving dt divides a second-order error by about 4.
    assert!(t50 / t100 > 3.0, "t_c errors {t50:e} → {t100:e}");
    assert!(e50 / e100 > 3.0, "restitution errors {e50:e} → {e100:e}");
}

#[test]
fn undamped_dense_gas_conserves_energy_and_momentum() {
    let m = Material {
        gamma: 0.0,
        gamma_b: 0.0,
        ..Material::default()
    };
    let gas = random_gas(
        &m,
        &GasSpec {
            n: 400,
            phi: 0.4,
            seed: 3,
            v0: 2.0,
        },
    )
    .unwrap();
    let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
    let energy = |e: &mut Engine| e.kinetic_energy() + e.elastic_energy().unwrap();
    let e0 = energy(&mut e);
    let p_scale: f64 = e
        .state()
        .vel
        .iter()
        .zip(&e.state().mass)
        .map(|(v, m)| m * v.iter().map(|c| c.abs()).sum::<f64>())
        .sum();
    let l = e.state().pbox.l;
    let mut worst: f64 = 0.0;
    let mut collisions_seen = 0;
    for k in 0..100_000u64 {
        e.step_to(l).unwrap();
        if k % 1000 == 999 {
            let now = energy(&mut e);
            worst = worst.max((now / e0 - 1.0).abs());
            collisions_seen += e.contacts().unwrap().len();
        }
    }
    assert!(
        collisions_seen > 100,
        "the gas must actually collide ({collisions_seen})"
    );
    assert!(worst < 1e-4, "relative energy drift {worst:e}");
    let p = e.momentum();
    for a in 0..3 {
        assert!(
            p[a].abs() < 1e-12 * p_scale,
            "momentum {p:?} vs scale {p_scale:e}"
        );
    }
}

#[test]
fn damped_gas_conserves_momentum_without_background_damping() {
    let m = Material {
        gamma_b: 0.0,
        ..Material::default()
    };
    let gas = random_gas(
        &m,
        &GasSpec {
            n: 300,
            phi: 0.3,
            seed: 5,
            v0: 1.0,
        },
    )
    .unwrap();
    let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
    let rate = 1e-3 / m.contact_time();
    e.isotropic_to(0.5, rate, Profile::Cosine, &mut Sampler::none())
        .unwrap();
    let p = e.momentum();
    let scale: f64 = e.state().mass.iter().sum::<f64>() * 1.0;
    for a in 0..3 {
        assert!(p[a].abs() < 1e-12 * scale, "momentum {p:?}");
    }
}
