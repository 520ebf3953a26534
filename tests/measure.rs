//! Observables on hand-built configurations with known answers, and cross-checks on a real
//! packing from the engine.

use std::f64::consts::PI;

use memjam::dem::drive::Sampler;
use memjam::dem::init::{random_gas, GasSpec};
use memjam::dem::law::Profile;
use memjam::dem::pbox::PeriodicBox;
use memjam::dem::{state_from_particles, Contact, Engine, EngineConfig, State};
use memjam::material::Material;
use memjam::measure::coordination::coordination;
use memjam::measure::{
    measure, measure_contacts, JamClass, MeasureParams, Measurement, Observables, RattlerRule,
};

fn mono(r: f64) -> Material {
    Material {
        w: 1.0,
        r_mean: r,
        ..Material::default()
    }
}

/// Particles at rest on a lattice: returns the engine (for its contacts).
fn engine_for(m: Material, l: [f64; 3], pos: Vec<[f64; 4]>) -> Engine {
    let n = pos.len();
    let st = state_from_particles(m, PeriodicBox { l }, pos, vec![[0.0; 3]; n], 0);
    Engine::new(st, EngineConfig::default()).unwrap()
}

/// Simple cubic lattice of n³ spheres of radius r, spacings a (per axis).
fn simple_cubic(n: usize, r: f64, a: [f64; 3]) -> Engine {
    let mut pos = Vec::new();
    for x in 0..n {
        for y in 0..n {
            for z in 0..n {
                pos.push([
                    (x as f64 + 0.5) * a[0],
                    (y as f64 + 0.5) * a[1],
                    (z as f64 + 0.5) * a[2],
                    r,
                ]);
            }
        }
    }
    engine_for(
        mono(r),
        [n as f64 * a[0], n as f64 * a[1], n as f64 * a[2]],
        pos,
    )
}

fn all(e: &mut Engine, params: &MeasureParams) -> Measurement {
    measure(e, Observables::ALL, params).unwrap()
}

/// The strong-force network of an engine state at threshold κ.
fn percolation(e: &mut Engine, kappa: f64) -> memjam::measure::Percolation {
    let p = MeasureParams {
        kappa,
        ..MeasureParams::default()
    };
    measure(e, Observables::PERCOLATION, &p)
        .unwrap()
        .percolation
        .unwrap()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1e-300)
}

#[test]
fn simple_cubic_lattice_has_the_analytic_stress_fabric_and_coordination() {
    let (r, delta) = (1e-3, 2e-6);
    let a = 2.0 * r - delta;
    let mut e = simple_cubic(5, r, [a; 3]);
    let m = all(&mut e, &MeasureParams::default());
    let k = e.state().material.k;
    // σ_aa = k·δ/a² on every axis, no shear components.
    let s = m.stress.unwrap();
    for x in 0..3 {
        for y in 0..3 {
            let want = if x == y { k * delta / (a * a) } else { 0.0 };
            assert!(
                (s.sigma[x][y] - want).abs() < 1e-9 * k * delta / (a * a),
                "σ {:?}",
                s.sigma
            );
        }
    }
    assert!(close(s.p, k * delta / (a * a) * 2.0 * r / k, 1e-12));
    assert!(s.tau.abs() < 1e-12 * s.p);
    // Fabric: F_aa = 2 V_p / a³, F_v = φ·C with C = 6 (g₃ = 1 for a monodisperse lattice).
    let vp = 4.0 / 3.0 * PI * r * r * r;
    let f = m.fabric.unwrap();
    for x in 0..3 {
        assert!(
            close(f.f[x][x], 2.0 * vp / (a * a * a), 1e-12),
            "F {:?}",
            f.f
        );
    }
    assert!(close(f.fv, m.phi * 6.0, 1e-12));
    assert!(f.fd.abs() < 1e-12 * f.fv);
    let c = m.coordination.unwrap();
    assert_eq!((c.contacts, c.n4, c.m4), (3 * 125, 125, 750));
    assert_eq!(c.c_star, Some(6.0));
    assert_eq!((c.f_nr, c.c), (1.0, 6.0));
    let en = m.energy.unwrap();
    assert!(close(en.elastic, 375.0 * 0.5 * k * delta * delta, 1e-9));
    assert!(close(en.max_overlap, delta / r, 1e-6) && close(en.mean_overlap, delta / r, 1e-6));
    assert_eq!(en.kinetic, 0.0);
}

#[test]
fn fcc_lattice_has_twelve_contacts() {
    let (r, delta) = (1e-3, 1e-6);
    let cell = (2.0 * r - delta) * 2f64.sqrt();
    let n = 3;
    let mut pos = Vec::new();
    for x in 0..n {
        for y in 0..n {
            for z in 0..n {
                for b in [
                    [0.0, 0.0, 0.0],
                    [0.5, 0.5, 0.0],
                    [0.5, 0.0, 0.5],
                    [0.0, 0.5, 0.5],
                ] {
                    pos.push([
                        (x as f64 + b[0] + 0.25) * cell,
                        (y as f64 + b[1] + 0.25) * cell,
                        (z as f64 + b[2] + 0.25) * cell,
                        r,
                    ]);
                }
            }
        }
    }
    let l = n as f64 * cell;
    let mut e = engine_for(mono(r), [l; 3], pos);
    let m = all(&mut e, &MeasureParams::default());
    let c = m.coordination.unwrap();
    assert_eq!(c.c_star, Some(12.0));
    assert_eq!(c.f_nr, 1.0);
    assert!(m.stress.unwrap().tau.abs() < 1e-12);
    // F_v = φ·C for a monodisperse crystal.
    assert!(close(m.fabric.unwrap().fv, m.phi * 12.0, 1e-12));
}

#[test]
fn shear_sign_convention_follows_the_paper() {
    let (r, d) = (1e-3, 2e-6);
    // More overlap along y (compressed along y): τ > 0 and F_d ≥ 0 side.
    let mut ey = simple_cubic(4, r, [2.0 * r - d, 2.0 * r - 3.0 * d, 2.0 * r - d]);
    let my = all(&mut ey, &MeasureParams::default());
    assert!(my.stress.as_ref().unwrap().tau > 0.0);
    // Compressed along x: τ < 0.
    let mut ex = simple_cubic(4, r, [2.0 * r - 3.0 * d, 2.0 * r - d, 2.0 * r - d]);
    let mx = all(&mut ex, &MeasureParams::default());
    assert!(mx.stress.as_ref().unwrap().tau < 0.0);
    let (sy, sx) = (my.stress.unwrap(), mx.stress.unwrap());
    assert!(
        close(sy.tau, -sx.tau, 1e-9),
        "mirror images: {} vs {}",
        sy.tau,
        sx.tau
    );
    assert!(close(sy.ratio.unwrap(), sy.tau / sy.p, 1e-15));
}

/// A line of touching particles along x, `count` of them at spacing a starting at x0.
fn chain(count: usize, a: f64, r: f64, y: f64, z: f64) -> Vec<[f64; 4]> {
    (0..count)
        .map(|k| [(k as f64 + 0.5) * a, y, z, r])
        .collect()
}

#[test]
fn a_chain_through_the_boundary_percolates_along_x_only() {
    let (r, a) = (1e-3, 2e-3 - 2e-6);
    let l = [12.0 * a, 15e-3, 15e-3];
    let mut e = engine_for(mono(r), l, chain(12, a, r, 7e-3, 7e-3));
    let p = MeasureParams {
        kappa: 0.5,
        ..MeasureParams::default()
    };
    let m = measure(&mut e, Observables::PERCOLATION, &p).unwrap();
    let perc = m.percolation.unwrap();
    assert_eq!(perc.wraps, [true, false, false]);
    assert_eq!(perc.cluster_size, 12);
    assert_eq!(perc.extent[0], 1.0);
    assert_eq!((perc.extent[1], perc.extent[2]), (0.0, 0.0));
    assert_eq!(perc.class, JamClass::Fragile);
    assert!(
        m.stress.is_none() && m.coordination.is_none(),
        "only what was asked for"
    );
}

#[test]
fn a_cluster_spanning_most_of_the_box_does_not_percolate() {
    let (r, a) = (1e-3, 2e-3 - 2e-6);
    // 11 particles in a box 12 spacings long: a gap of one spacing.
    let l = [12.0 * a, 15e-3, 15e-3];
    let mut e = engine_for(mono(r), l, chain(11, a, r, 7e-3, 7e-3));
    let perc = percolation(&mut e, 0.5);
    assert_eq!(perc.wraps, [false; 3]);
    assert!(
        close(perc.extent[0], 10.0 / 12.0, 1e-12),
        "{:?}",
        perc.extent
    );
    assert_eq!(perc.class, JamClass::Unjammed);
}

#[test]
fn a_lattice_percolates_in_all_three_directions() {
    let (r, d) = (1e-3, 2e-6);
    let mut e = simple_cubic(4, r, [2.0 * r - d; 3]);
    let perc = percolation(&mut e, 0.5);
    assert_eq!(perc.wraps, [true; 3]);
    assert_eq!(perc.class, JamClass::ShearJammed);
    assert_eq!(perc.cluster_size, 64);
    // With the paper's κ = 2.2 no contact of a uniform lattice is strong.
    let perc = measure(&mut e, Observables::PERCOLATION, &MeasureParams::default())
        .unwrap()
        .percolation
        .unwrap();
    assert_eq!((perc.strong_contacts, perc.cluster_size), (0, 0));
}

fn contact(i: usize, j: usize) -> Contact {
    Contact {
        i,
        j,
        branch: [1e-3, 0.0, 0.0],
        overlap: 1e-6,
        fnorm: 1.0,
        force: [1.0, 0.0, 0.0],
        sliding: false,
    }
}

#[test]
fn rattlers_are_counted_as_the_paper_defines_them() {
    // A hub (0) with 5 spokes (1–5), a 4-clique with a tail: 6–9 each touch the other three
    // and 9 also touches 10; 11 touches nothing.
    let mut cs: Vec<Contact> = (1..=5).map(|s| contact(0, s)).collect();
    for a in 6..10 {
        for b in a + 1..10 {
            cs.push(contact(a, b));
        }
    }
    cs.push(contact(9, 10));
    let c = coordination(&[1.0; 12], &cs, RattlerRule::Single, 0.0);
    // Contact counts: 0→5, 1..5→1, 6,7,8→3, 9→4, 10→1, 11→0. Non-rattlers: 0 and 9.
    assert_eq!((c.n4, c.m4, c.contacts), (2, 9, 12));
    assert_eq!(c.c_star, Some(4.5));
    assert!(close(c.f_nr, 2.0 / 12.0, 1e-15));
    assert!(close(c.c, c.c_star.unwrap() * c.f_nr, 1e-15));
    assert!(close(c.z, 2.0, 1e-15));
    // Iteratively, 9 loses its partners 6–8 (three contacts each) and 0 keeps its 5 spokes?
    // No: the spokes are rattlers, so 0 has no non-rattler contacts left either.
    let it = coordination(&[1.0; 12], &cs, RattlerRule::Iterative, 0.0);
    assert_eq!((it.n4, it.m4), (0, 0));
    assert_eq!(it.c_star, None);
    // A 5-clique survives iterative removal intact.
    let mut k5 = Vec::new();
    for a in 0..5 {
        for b in a + 1..5 {
            k5.push(contact(a, b));
        }
    }
    let it = coordination(&[1.0; 6], &k5, RattlerRule::Iterative, 0.0);
    assert_eq!((it.n4, it.m4, it.c_star), (5, 20, Some(4.0)));
}

/// A jammed packing from the engine, at rest (velocities zeroed so forces are pure springs).
fn jammed_packing() -> State {
    let m = Material::default();
    let gas = random_gas(
        &m,
        &GasSpec {
            n: 1500,
            phi: 0.3,
            seed: 8,
            v0: 0.01,
        },
    )
    .unwrap();
    let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
    let rate = 2e-3 / m.contact_time();
    e.isotropic_to(0.6, rate, Profile::Cosine, &mut Sampler::none())
        .unwrap();
    e.isotropic_to(0.68, 0.2 * rate, Profile::Cosine, &mut Sampler::none())
        .unwrap();
    e.relax(1e-12, 40_000, 1000, &mut Sampler::none()).unwrap();
    let mut s = e.into_state();
    s.vel.iter_mut().for_each(|v| *v = [0.0; 3]);
    s
}

/// Elastic energy by brute force over all pairs.
fn elastic_energy(s: &State) -> f64 {
    let mut e = 0.0;
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            let (p, q) = (s.pos[i], s.pos[j]);
            let mut d2 = 0.0;
            for a in 0..3 {
                let mut d = p[a] - q[a];
                d -= s.pbox.l[a] * (d / s.pbox.l[a]).round();
                d2 += d * d;
            }
            let ov = p[3] + q[3] - d2.sqrt();
            if ov > 0.0 {
                e += 0.5 * s.material.k * ov * ov;
            }
        }
    }
    e
}

#[test]
fn stress_of_a_real_packing_matches_the_energy_derivative_and_fabric_matches_g3() {
    let s = jammed_packing();
    let mut e = Engine::new(s.clone(), EngineConfig::default()).unwrap();
    let m = all(&mut e, &MeasureParams::default());
    let stress = m.stress.unwrap();
    assert!(
        stress.p > 1e-4,
        "the packing must be jammed: p = {}",
        stress.p
    );
    // σ_aa = −(1/V) ∂E/∂ε_aa under an affine stretch of axis a (central difference).
    for a in 0..3 {
        let eps = 1e-7;
        let stretched = |f: f64| {
            let mut t = s.clone();
            t.pbox.l[a] *= f;
            t.pos.iter_mut().for_each(|p| p[a] *= f);
            elastic_energy(&t)
        };
        let de = (stretched(1.0 + eps) - stretched(1.0 - eps)) / (2.0 * eps);
        let sigma_aa = -de / s.pbox.volume();
        assert!(
            close(stress.sigma[a][a], sigma_aa, 1e-5),
            "axis {a}: contacts {} vs energy {}",
            stress.sigma[a][a],
            sigma_aa
        );
    }
    // F_v ≈ g₃·φ·C: the paper reports g₃ ≅ 1.22 for w = 3; report ours.
    let c = m.coordination.unwrap();
    // The paper's C is M₄/N (non-rattler contacts); F_v counts every contact.
    let fv = m.fabric.unwrap().fv;
    let g3 = fv / (m.phi * c.c);
    eprintln!(
        "g3 = F_v/(φ·C) = {g3:.4} with C = M4/N = {:.3} (C* = {:.3?}, f_NR = {:.3}); \
         F_v/(φ·z) = {:.4} with z = 2·contacts/N = {:.3}",
        c.c,
        c.c_star,
        c.f_nr,
        fv / (m.phi * c.z),
        c.z
    );
    assert!((1.1..1.4).contains(&g3), "g3 = {g3}");
    assert!(
        c.c_star.unwrap() >= 6.0,
        "a jammed frictionless packing is at least isostatic"
    );
}

#[test]
fn measuring_nothing_costs_nothing_and_parsing_names_works() {
    let s = simple_cubic(3, 1e-3, [2e-3 - 1e-6; 3]).into_state();
    let m = measure_contacts(&s, &[], Observables::NONE, &MeasureParams::default());
    assert!(m.stress.is_none() && m.percolation.is_none() && m.energy.is_none());
    let o = Observables::parse("stress, percolation").unwrap();
    assert!(o.contains(Observables::STRESS) && o.contains(Observables::PERCOLATION));
    assert!(!o.contains(Observables::FABRIC));
    assert_eq!(Observables::parse("all").unwrap(), Observables::ALL);
    assert!(Observables::parse("stres").unwrap_err().contains("stres"));
}
