//! The engine against formulas: binary collisions, energy and momentum conservation.

use memjam::bench::collision::worst_errors;
use memjam::dem::drive::Sampler;
use memjam::dem::init::{random_gas, GasSpec};
use memjam::dem::law::Profile;
use memjam::dem::{Engine, EngineConfig};
use memjam::material::Material;

fn collision_material() -> Material {
    Material {
        gamma_b: 0.0,
        ..Material::default()
    }
}

/// Worst relative errors of contact time and restitution over several phases of the
/// contact start within a step.
fn worst_collision_error(m: &Material, r1: f64, r2: f64, v: f64) -> (f64, f64) {
    let w = worst_errors(m, r1, r2, v).unwrap();
    assert!(
        w.overlap_over_bound < 1.0,
        "a damped overlap beyond the undamped amplitude: {}",
        w.overlap_over_bound
    );
    (w.contact_time, w.restitution)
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
