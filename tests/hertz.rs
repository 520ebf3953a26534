//! Hertz's contact against its analytic results: the duration, the largest overlap and the
//! energy of an undamped head-on collision (and their v^{-1/5}, v^{4/5} scaling with the
//! impact speed), the restitution of a weakly damped one against the first-order
//! dissipation of the viscoelastic dashpot, and the same bytes on 1 and 2 threads.

use memjam::dem::pbox::PeriodicBox;
use memjam::dem::{state_from_particles, Engine, EngineConfig};
use memjam::material::{Hertz, Material, NormalLaw, HERTZ_DURATION};

fn material(damping: f64) -> Material {
    Material {
        gamma_b: 0.0,
        w: 1.0,
        normal: NormalLaw::Hertz(Hertz {
            youngs: 1e9,
            poisson: 0.3,
            damping,
            max_overlap: 0.05,
        }),
        ..Material::default()
    }
}

/// What a head-on collision of two equal spheres at relative speed `v` gives.
struct Collision {
    duration: f64,
    max_overlap: f64,
    restitution: f64,
}

fn collide(m: &Material, v: f64) -> Collision {
    let (l, r) = (20e-3, m.r_mean);
    let gap = 1e-3 * r;
    let x1 = 0.5 * l - r - 0.5 * gap;
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(l),
        vec![
            [x1, 0.5 * l, 0.5 * l, r],
            [x1 + 2.0 * r + gap, 0.5 * l, 0.5 * l, r],
        ],
        vec![[0.5 * v, 0.0, 0.0], [-0.5 * v, 0.0, 0.0]],
        0,
    );
    let mut e = Engine::new(st, EngineConfig::default()).unwrap();
    let dt = e.dt();
    let overlap = |e: &Engine| {
        let p = &e.state().pos;
        2.0 * r - (p[1][0] - p[0][0])
    };
    let (mut on, mut off, mut max) = (None, None, 0.0f64);
    let mut prev = overlap(&e);
    let l3 = e.state().pbox.l;
    for k in 1..2_000_000u64 {
        e.step_to(l3).unwrap();
        let o = overlap(&e);
        max = max.max(o);
        // The crossings of δ = 0, interpolated linearly within the step.
        let t = (k as f64 - o / (o - prev)) * dt;
        if prev <= 0.0 && o > 0.0 {
            on = Some(t);
        }
        if prev > 0.0 && o <= 0.0 {
            off = Some(t);
            break;
        }
        prev = o;
    }
    let s = e.state();
    Collision {
        duration: off.unwrap() - on.unwrap(),
        max_overlap: max,
        restitution: (s.vel[0][0] - s.vel[1][0]) / -v,
    }
}

/// K = (4/3)E*·√R_eff and the reduced mass of two equal spheres of `m`.
fn k_and_mass(m: &Material) -> (f64, f64) {
    let h = m.normal.hertz().unwrap();
    let e_star = h.youngs / (2.0 * (1.0 - h.poisson * h.poisson));
    let r = m.r_mean;
    (4.0 / 3.0 * e_star * (0.5 * r).sqrt(), 0.5 * m.mass(r))
}

#[test]
fn an_undamped_hertz_collision_lasts_and_peaks_as_hertz_says() {
    // ½m v² = (2/5)·K·δ_max^{5/2}, t_c = 2.9433·δ_max/v (Landau & Lifshitz §9): so δ_max ∝
    // v^{4/5} and t_c ∝ v^{-1/5}. The material's t_c is the collision that peaks at
    // max_overlap·r_min.
    let m = material(0.0);
    m.validate().unwrap();
    let (kk, mr) = k_and_mass(&m);
    let d_design = 0.05 * m.r_min();
    let v_design = (0.8 * kk * d_design.powf(2.5) / mr).sqrt();
    for v in [v_design, 0.25 * v_design] {
        let c = collide(&m, v);
        let d_max = (1.25 * mr * v * v / kk).powf(0.4);
        let t_c = HERTZ_DURATION * d_max / v;
        assert!(
            (c.max_overlap / d_max - 1.0).abs() < 1e-3,
            "v = {v}: δ_max {} against {d_max}",
            c.max_overlap
        );
        assert!(
            (c.duration / t_c - 1.0).abs() < 2e-3,
            "v = {v}: t_c {} against {t_c}",
            c.duration
        );
        assert!(
            (c.restitution - 1.0).abs() < 1e-4,
            "v = {v}: undamped e = {}",
            c.restitution
        );
    }
    let c = collide(&m, v_design);
    assert!(
        (c.duration / m.contact_time() - 1.0).abs() < 2e-3,
        "the material's t_c {} against the collision's {}",
        m.contact_time(),
        c.duration
    );
}

#[test]
fn a_weakly_damped_hertz_collision_loses_the_viscoelastic_dashpots_energy() {
    // To first order in η the loss is the dashpot's work along the undamped path,
    // ΔE = ∫η·m·√(Rδ)·δ̇² dt = 2η·m·√R·v·δ_max^{3/2}·(2/5)B(3/5, 3/2), and 1 − e = ΔE/(m v²);
    // Material::restitution_smallest integrates the same two-body equation (RK4).
    let i = 0.504_454_894_269_828_1; // (2/5)·B(3/5, 3/2)
    let m0 = material(0.0);
    let (kk, mr) = k_and_mass(&m0);
    let d_design = 0.05 * m0.r_min();
    let v = (0.8 * kk * d_design.powf(2.5) / mr).sqrt();
    let sqrt_r = (0.5 * m0.r_mean).sqrt();
    // η for 1 − e ≈ 0.01: the first-order term, its next correction ~1 % of it.
    let eta = 0.01 * v / (2.0 * i * sqrt_r * d_design.powf(1.5));
    let m = material(eta);
    m.validate().unwrap();
    let c = collide(&m, v);
    let first_order = 2.0 * i * eta * sqrt_r * d_design.powf(1.5) / v;
    let loss = 1.0 - c.restitution;
    assert!(
        (loss / first_order - 1.0).abs() < 3e-2,
        "1 − e = {loss}, first order {first_order}"
    );
    // The step's own error in the dissipation falls as dt² (measured: 4.7 % at t_c/20,
    // 0.56 % at t_c/50, 0.025 % at t_c/100): at the default step it stays below 1 %, and a
    // finer step meets the integration.
    let rk4 = 1.0 - m.restitution_smallest();
    assert!(
        (loss / rk4 - 1.0).abs() < 1e-2,
        "1 − e = {loss}, the material's integration {rk4}"
    );
    let fine = Material {
        dt_over_tc: 1.0 / 200.0,
        ..m.clone()
    };
    let fine_loss = 1.0 - collide(&fine, v).restitution;
    assert!(
        (fine_loss / rk4 - 1.0).abs() < 1e-3 && (fine_loss - rk4).abs() < (loss - rk4).abs(),
        "at t_c/200 1 − e = {fine_loss}, at t_c/50 {loss}, the material's integration {rk4}"
    );
}

#[test]
fn a_hertz_packing_gives_the_same_bytes_on_one_and_two_threads() {
    use memjam::dem::drive::Sampler;
    use memjam::dem::init::{random_gas, GasSpec};
    use memjam::dem::law::Profile;
    let m = Material {
        w: 3.0,
        gamma_b: 0.1,
        ..material(1e6)
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let gas = random_gas(
                    &m,
                    &GasSpec {
                        n: 1500,
                        phi: 0.5,
                        seed: 5,
                        v0: 0.0,
                    },
                )
                .unwrap();
                let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
                e.isotropic_to(
                    0.68,
                    1e-3 / m.contact_time(),
                    Profile::Constant,
                    &mut Sampler::none(),
                )
                .unwrap();
                let el = e.elastic_energy().unwrap();
                (e.into_state().hash(), el)
            })
    };
    let (h1, el1) = run(1);
    let (h2, el2) = run(2);
    assert_eq!(h1, h2, "state hash on 1 and 2 threads");
    assert!(el1 > 0.0 && el1 == el2, "elastic energy {el1} / {el2}");
}
