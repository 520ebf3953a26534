//! The frictional contact against its analytic limits (a sticking and a sliding oblique
//! collision of two solid spheres), and its determinism: threads, a checkpoint in mid-run.

use memjam::dem::drive::{Flow, Sampler};
use memjam::dem::init::{random_gas, GasSpec};
use memjam::dem::law::Profile;
use memjam::dem::pbox::PeriodicBox;
use memjam::dem::{state_from_particles, Engine, EngineConfig, State};
use memjam::material::{Friction, Material};

fn material(mu: f64, kt_over_kn: f64) -> Material {
    Material {
        gamma: 0.0,
        gamma_b: 0.0,
        friction: Some(Friction {
            mu,
            kt_over_kn,
            damping_t_over_n: 0.0,
        }),
        ..Material::default()
    }
}

/// Two equal spheres meet with relative normal speed `vn` (along x) and relative tangential
/// speed `vt` (along y). Returns (normal, tangential) relative velocity of the contact points
/// after the contact, over their values before.
fn oblique(m: &Material, vn: f64, vt: f64) -> (f64, f64) {
    let (l, r) = (20e-3, m.r_mean);
    // Touching at the start, so the line of centres stays along x while they slide.
    let gap = 1e-6 * r;
    let x1 = 0.5 * l - r - 0.5 * gap;
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(l),
        vec![
            [x1, 0.5 * l, 0.5 * l, r],
            [x1 + 2.0 * r + gap, 0.5 * l, 0.5 * l, r],
        ],
        vec![[0.5 * vn, 0.5 * vt, 0.0], [-0.5 * vn, -0.5 * vt, 0.0]],
        0,
    );
    let mut e = Engine::new(st, EngineConfig::default()).unwrap();
    let contact_v = |s: &State| {
        // n from 1 to 0 is −x: the contact point of 0 moves with v0 + ω0 × (r x̂).
        let (v0, v1) = (s.vel[0], s.vel[1]);
        let (w0, w1) = (s.omega[0], s.omega[1]);
        let tang = (v0[1] + r * w0[2]) - (v1[1] - r * w1[2]);
        (v0[0] - v1[0], tang)
    };
    let before = contact_v(e.state());
    let steps = (4.0 * m.contact_time() / e.dt()) as u64 + (gap / vn / e.dt()) as u64;
    e.relax(1e-300, steps, steps, &mut Sampler::none()).unwrap();
    let after = contact_v(e.state());
    (after.0 / before.0, after.1 / before.1)
}

#[test]
fn a_sticking_oblique_collision_turns_the_tangential_velocity_by_the_spring_period() {
    // Sticking throughout (μ large), undamped: the contact point's tangential motion is an
    // oscillation of ω_t² = 7k_t/m against the normal ω_n² = 2k/m, so after the contact
    // (t_c = π/ω_n) u/u₀ = cos(π·ω_t/ω_n) (Luding 2008 for solid spheres).
    for kt in [0.2, 2.0 / 7.0, 0.5] {
        let m = material(10.0, kt);
        let (en, et) = oblique(&m, 0.1, 0.05);
        let expected = (std::f64::consts::PI * (3.5 * kt).sqrt()).cos();
        assert!((en + 1.0).abs() < 2e-3, "normal restitution {en}");
        assert!(
            (et - expected).abs() < 1e-2,
            "k_t/k = {kt}: u/u₀ = {et}, analytic {expected}"
        );
    }
}

#[test]
fn a_sliding_oblique_collision_takes_mu_times_the_normal_impulse() {
    // Sliding throughout: the tangential impulse is μ times the normal one, J_n = m·v_n
    // (equal masses m, elastic), and the contact point's speed drops by 7·J_t/m = 7μ·v_n
    // (u₀ three times that: still sliding when the contact ends).
    let (mu, vn) = (0.1, 0.1);
    let vt = 21.0 * mu * vn;
    let m = material(mu, 2.0 / 7.0);
    let (en, et) = oblique(&m, vn, vt);
    assert!((en + 1.0).abs() < 2e-3, "normal restitution {en}");
    let drop = (1.0 - et) * vt;
    assert!(
        (drop / (7.0 * mu * vn) - 1.0).abs() < 2e-2,
        "tangential drop {drop}, Coulomb 7μv_n = {}",
        7.0 * mu * vn
    );
    // μ = 0: nothing but the slight turn of the line of centres changes it.
    let (_, et0) = oblique(&material(0.0, 2.0 / 7.0), vn, vt);
    assert!((et0 - 1.0).abs() < 1e-3, "μ = 0: u/u₀ = {et0}");
}

fn dense(mu: f64) -> State {
    let m = Material {
        friction: Some(Friction {
            mu,
            kt_over_kn: 2.0 / 7.0,
            damping_t_over_n: 0.5,
        }),
        ..Material::default()
    };
    random_gas(
        &m,
        &GasSpec {
            n: 1200,
            phi: 0.5,
            seed: 5,
            v0: 0.0,
        },
    )
    .unwrap()
}

/// Compresses to φ = 0.66 and shears a little: `stop_at` steps into the shear, the state is
/// written to JSON and read back into a new engine.
fn run(threads: usize, stop_at: Option<u64>, reorder_every: u64) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let cfg = EngineConfig {
            reorder_every,
            ..EngineConfig::default()
        };
        let mut e = Engine::new(dense(0.5), cfg.clone()).unwrap();
        let rate = 1e-3 / e.state().material.contact_time();
        e.isotropic_to(0.66, rate, Profile::Constant, &mut Sampler::none())
            .unwrap();
        e.begin_shear();
        if let Some(k) = stop_at {
            let mut n = 0;
            let mut hook = |_: &mut Engine| {
                n += 1;
                Ok(if n == k { Flow::Stop } else { Flow::Continue })
            };
            let r = e
                .shear_to(
                    0.01,
                    rate,
                    Profile::Constant,
                    &mut Sampler::every(1, &mut hook),
                )
                .unwrap();
            assert!(!r.completed);
            let json = e.state().to_json();
            e = Engine::new(State::from_json(&json).unwrap(), cfg).unwrap();
        }
        e.shear_to(0.01, rate, Profile::Constant, &mut Sampler::none())
            .unwrap();
        assert!(
            !e.state().springs.is_empty(),
            "a dense packing has contacts"
        );
        e.state().to_json()
    })
}

#[test]
fn a_frictional_run_is_the_same_on_one_and_two_threads_and_after_a_checkpoint() {
    let one = run(1, None, 500);
    assert_eq!(one, run(2, None, 500), "1 against 2 threads");
    assert_eq!(
        one,
        run(2, Some(100), 500),
        "resumed mid-shear from its JSON"
    );
    let s = State::from_json(&one).unwrap();
    assert!(s.omega.iter().any(|w| w.iter().any(|x| *x != 0.0)));
    // The springs are sorted by ids whatever the storage order.
    assert!(s
        .springs
        .windows(2)
        .all(|w| (w[0].i, w[0].j) < (w[1].i, w[1].j)));
}

#[test]
fn a_frictionless_state_writes_no_rotation_and_refuses_bad_friction() {
    let m = Material::default();
    let json = serde_json::to_string(&m).unwrap();
    assert!(!json.contains("friction"), "{json}");
    for (mu, kt, why) in [
        (-0.1, 0.3, "friction.mu"),
        (0.5, 0.0, "friction.kt_over_kn"),
        (0.5, 1.5, "friction.kt_over_kn"),
    ] {
        let e = material(mu, kt).validate().unwrap_err().to_string();
        assert!(e.contains(why), "{e}");
    }
}

/// A jammed frictional packing, every damping off, stirred: the energy it stores in its
/// normal and tangential springs and carries in translation and rotation stays what it was
/// while its contacts stick (μ large), and falls when they slide (μ small): the energy
/// balance of the frictional contact without dissipation, and with Coulomb's alone. Returns
/// the total energy every 100 steps, less its start, over the kinetic energy of the stir.
fn stirred_energy(mu: f64) -> Vec<f64> {
    let mut e = Engine::new(dense(mu), EngineConfig::default()).unwrap();
    let rate = 1e-3 / e.state().material.contact_time();
    e.isotropic_to(0.70, rate, Profile::Constant, &mut Sampler::none())
        .unwrap();
    e.relax(1e-300, 20_000, 1000, &mut Sampler::none()).unwrap();
    let mut s = e.into_state();
    s.material.gamma = 0.0;
    s.material.gamma_b = 0.0;
    s.material.friction.as_mut().unwrap().damping_t_over_n = 0.0;
    if mu == 0.0 {
        s.material.friction = None;
        s.omega.clear();
        s.alpha.clear();
        s.springs.clear();
    }
    let v0 = 1e-3 * s.material.r_mean / s.material.contact_time();
    for (k, v) in s.vel.iter_mut().enumerate() {
        let a = k as f64;
        *v = [
            (a * 0.7).sin() * v0,
            (a * 1.3).cos() * v0,
            (a * 2.9).sin() * v0,
        ];
    }
    let mut e = Engine::new(s, EngineConfig::default()).unwrap();
    let stir = e.kinetic_energy();
    let total = |e: &mut Engine| {
        e.kinetic_energy()
            + e.rotational_energy()
            + e.elastic_energy().unwrap()
            + e.tangential_energy()
    };
    e.relax(1e-300, 1, 1, &mut Sampler::none()).unwrap();
    let e0 = total(&mut e);
    (0..20)
        .map(|_| {
            e.relax(1e-300, 100, 100, &mut Sampler::none()).unwrap();
            (total(&mut e) - e0) / stir
        })
        .collect()
}

#[test]
fn a_stirred_frictional_packing_keeps_its_energy_unless_contacts_slide() {
    let max = |v: &[f64]| v.iter().map(|d| d.abs()).fold(0.0, f64::max);
    // The control: without friction the integrator keeps the energy to 10⁻⁵ of the stir's.
    let control = max(&stirred_energy(0.0));
    assert!(
        control < 1e-4,
        "frictionless: drifts by {control:.2e} of the stir's"
    );
    // Sticking, it is kept to a few 10⁻² of the stir's (measured 3.2·10⁻² here, 1.8·10⁻² at
    // φ = 0.665): a thousand times the control's, and not from the torque's arm r − δ/2 (it
    // does not shrink with the overlaps). Issue 32 keeps this open; the bound holds it.
    let stick = stirred_energy(1e6);
    let drift = max(&stick);
    eprintln!("control {control:.2e}, sticking {stick:?}");
    assert!(
        drift < 5e-2,
        "sticking: the energy drifts by {drift:.2e} of the stir's"
    );
    let slide = stirred_energy(1e-3);
    eprintln!("sliding {slide:?}");
    let lost = -slide[slide.len() - 1];
    assert!(
        lost > 5.0 * drift,
        "sliding loses {lost:.2e} of the stir's energy"
    );
    for w in slide.windows(2) {
        assert!(w[1] <= w[0] + drift, "sliding gains energy: {w:?}");
    }
}

#[test]
fn sliding_contacts_are_counted_by_their_coulomb_cap() {
    use memjam::measure::{measure, MeasureParams, Observables};
    let sheared = State::from_json(&run(1, None, 500)).unwrap();
    // The same contacts, their springs and velocities, judged against other caps.
    let fraction = |mu: Option<f64>| {
        let mut s = sheared.clone();
        s.material.friction = mu.map(|mu| Friction {
            mu,
            ..s.material.friction.unwrap()
        });
        if mu.is_none() {
            (s.omega, s.alpha, s.springs) = (Vec::new(), Vec::new(), Vec::new());
        }
        let mut e = Engine::new(s, EngineConfig::default()).unwrap();
        measure(&mut e, Observables::COORDINATION, &MeasureParams::default())
            .unwrap()
            .sliding
    };
    let at = |mu: f64| fraction(Some(mu)).unwrap();
    let (loose, own, stuck) = (at(1e-4), at(0.5), at(1e6));
    assert!(loose > 0.9, "μ = 1e-4: {loose}");
    assert!(own > 0.0 && own < loose, "μ = 0.5 under shear: {own}");
    assert_eq!(stuck, 0.0);
    assert_eq!(
        fraction(None),
        None,
        "a frictionless state has no sliding column"
    );
}
