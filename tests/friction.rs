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

/// The energy balance of a stirred jammed packing (φ = 0.70, 1200 particles), one row per
/// 200 steps, each term over the stir's kinetic energy:
/// - `change`: of the energy it holds (translation, rotation, normal and tangential springs);
/// - `broken`: what the springs of the contacts that opened held (LAMMPS's linear_history
///   forgets a contact's history when it opens, and so do we: that energy leaves);
/// - `arm`: the work of the torques' lever arm: the contact point moves with r·ω (the
///   spring grows by it) but the torque acts at r − δ/2 (both as LAMMPS), so the particles
///   receive (δ/2)·(n × f_t)·(ω_i + ω_j) more power than the spring gives up;
/// - `normal`, `tangential`, `background`: the dashpots' and the background damping's
///   work, −γ·δ̇², −γ_t·|v_t|², −γ_b·|v|² (trapezoidal in time).
///
/// What none of them covers is Coulomb sliding's loss (the spring cut back to the cap).
#[derive(Debug)]
struct Balance {
    change: f64,
    broken: f64,
    arm: f64,
    normal: f64,
    tangential: f64,
    background: f64,
}

impl Balance {
    /// change + broken − arm − (dissipated): zero where the terms are complete, Coulomb's
    /// loss (negative) otherwise.
    fn residual(&self) -> f64 {
        self.change + self.broken - self.arm - self.normal - self.tangential - self.background
    }
}

type V3 = nalgebra::Vector3<f64>;

fn stirred(mu: f64, damped: bool) -> Vec<Balance> {
    let mut e = Engine::new(dense(mu), EngineConfig::default()).unwrap();
    let rate = 1e-3 / e.state().material.contact_time();
    e.isotropic_to(0.70, rate, Profile::Constant, &mut Sampler::none())
        .unwrap();
    e.relax(1e-300, 20_000, 1000, &mut Sampler::none()).unwrap();
    let mut s = e.into_state();
    if !damped {
        s.material.gamma = 0.0;
        s.material.gamma_b = 0.0;
        s.material.friction.as_mut().unwrap().damping_t_over_n = 0.0;
    }
    if mu == 0.0 {
        s.material.friction = None;
        s.omega.clear();
        s.alpha.clear();
        s.springs.clear();
    }
    let m = s.material.clone();
    let kt = m.tangential_stiffness().unwrap_or(0.0);
    let gamma_t = m.friction.map_or(0.0, |f| f.damping_t_over_n) * m.gamma;
    let v0 = 1e-3 * m.r_mean / m.contact_time();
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
    let dt = e.dt();
    let total = |e: &mut Engine| {
        e.kinetic_energy()
            + e.rotational_energy()
            + e.elastic_energy().unwrap()
            + e.tangential_energy()
    };
    // [arm, normal, tangential, background] powers of the current state.
    let powers = |e: &mut Engine| -> [f64; 4] {
        let cs = e.contacts().unwrap();
        let s = e.state();
        let w = |i: usize| V3::from(s.omega.get(i).copied().unwrap_or([0.0; 3]));
        let mut p = [0.0; 4];
        for c in &cs {
            let n = V3::from(c.branch).normalize();
            let v = V3::from(s.vel[c.i]) - V3::from(s.vel[c.j]);
            let dn = v.dot(&n);
            let (ri, rj) = (s.pos[c.i][3], s.pos[c.j][3]);
            let vt = v - n * dn + n.cross(&(w(c.i) * ri + w(c.j) * rj));
            p[0] += 0.5 * c.overlap * n.cross(&V3::from(c.force)).dot(&(w(c.i) + w(c.j)));
            p[1] -= m.gamma * dn * dn;
            p[2] -= gamma_t * vt.norm_squared();
        }
        p[3] = -m.gamma_b
            * s.vel
                .iter()
                .map(|v| V3::from(*v).norm_squared())
                .sum::<f64>();
        p
    };
    let springs = |e: &Engine| -> std::collections::HashMap<(u32, u32), [f64; 3]> {
        e.state()
            .springs
            .iter()
            .map(|sp| ((sp.i, sp.j), sp.xi))
            .collect()
    };
    e.relax(1e-300, 1, 1, &mut Sampler::none()).unwrap();
    let e0 = total(&mut e);
    let mut before = springs(&e);
    let mut p = powers(&mut e);
    let mut work = [0.0; 4];
    let mut broken = 0.0;
    let mut rows = Vec::new();
    for k in 1..=2000 {
        e.relax(1e-300, 1, 1, &mut Sampler::none()).unwrap();
        let now = springs(&e);
        for (key, xi) in &before {
            if !now.contains_key(key) {
                broken += 0.5 * kt * V3::from(*xi).norm_squared();
            }
        }
        before = now;
        let q = powers(&mut e);
        for a in 0..4 {
            work[a] += 0.5 * (p[a] + q[a]) * dt;
        }
        p = q;
        if k % 200 == 0 {
            rows.push(Balance {
                change: (total(&mut e) - e0) / stir,
                broken: broken / stir,
                arm: work[0] / stir,
                normal: work[1] / stir,
                tangential: work[2] / stir,
                background: work[3] / stir,
            });
        }
    }
    rows
}

#[test]
fn a_stirred_frictional_packing_balances_its_energy_term_by_term() {
    let worst = |rows: &[Balance], f: &dyn Fn(&Balance) -> f64| {
        rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max)
    };
    // The control: frictionless and undamped, the integrator keeps the energy.
    let control = stirred(0.0, false);
    let c = worst(&control, &|r| r.change);
    eprintln!("control {control:?}");
    assert!(c < 1e-4, "frictionless: drifts by {c:.2e} of the stir's");
    // Sticking and undamped: the energy changes by a few 10⁻² of the stir's, all of it
    // what the opened contacts' springs held and the torques' arm.
    let stick = stirred(1e6, false);
    eprintln!("sticking {stick:?}");
    let change = worst(&stick, &|r| r.change);
    let res_stick = worst(&stick, &Balance::residual);
    let res = res_stick;
    assert!(
        change > 1e-2,
        "sticking: the energy changes by only {change:.2e}"
    );
    assert!(
        res < 0.05 * change,
        "sticking: {res:.2e} of the stir's energy unaccounted for (changed by {change:.2e})"
    );
    // Damped (every dashpot and the background on): the dissipated work closes the balance.
    let damped = stirred(1e6, true);
    eprintln!("damped {damped:?}");
    let last = damped.last().unwrap();
    let lost = -(last.normal + last.tangential + last.background);
    let res = worst(&damped, &Balance::residual);
    assert!(
        lost > 0.5,
        "damped: only {lost:.2e} of the stir's energy dissipated"
    );
    assert!(
        res < 0.01 * lost,
        "damped: {res:.2e} of the stir's energy unaccounted for ({lost:.2e} dissipated)"
    );
    // Sliding and undamped: what is left is Coulomb's loss, which only grows.
    let slide = stirred(1e-3, false);
    eprintln!("sliding {slide:?}");
    let coulomb: Vec<f64> = slide.iter().map(|r| -r.residual()).collect();
    assert!(
        coulomb[coulomb.len() - 1] > 0.5,
        "sliding loses {coulomb:?}"
    );
    for w in coulomb.windows(2) {
        assert!(
            w[1] >= w[0] - res_stick,
            "Coulomb sliding gives energy back: {coulomb:?}"
        );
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

/// The backbone of a relaxed frictional packing just above its jamming point (μ = 0.5,
/// φ = 0.62, 1200 particles): the particles the balance rule removes carry next to no force
/// (they are rattlers), every particle it keeps is held in balance by its contacts, and the
/// paper's "fewer than 4 contacts" would have removed part of that backbone.
#[test]
fn the_balance_rule_keeps_the_force_carrying_backbone_of_a_frictional_packing() {
    use memjam::measure::coordination::{backbone, coordination, RattlerRule};
    let mut e = Engine::new(dense(0.5), EngineConfig::default()).unwrap();
    let rate = 1e-3 / e.state().material.contact_time();
    e.isotropic_to(0.62, rate, Profile::Constant, &mut Sampler::none())
        .unwrap();
    e.relax(1e-14, 100_000, 1000, &mut Sampler::none()).unwrap();
    let cs = e.contacts().unwrap();
    let s = e.state();
    let radii: Vec<f64> = s.pos.iter().map(|p| p[3]).collect();
    let alive = backbone(&radii, &cs, 0.5);
    let (mut on_backbone, mut on_rattlers) = (0.0, 0.0);
    for c in &cs {
        let f = V3::from(c.force).norm();
        if alive[c.i] && alive[c.j] {
            on_backbone += f;
        } else {
            on_rattlers += f;
        }
    }
    // Net force on each backbone particle from its backbone contacts, over their sum.
    let mut net = vec![V3::zeros(); radii.len()];
    let mut sum = vec![0.0; radii.len()];
    for c in cs.iter().filter(|c| alive[c.i] && alive[c.j]) {
        let f = V3::from(c.force);
        net[c.i] += f;
        net[c.j] -= f;
        sum[c.i] += f.norm();
        sum[c.j] += f.norm();
    }
    assert!((0..radii.len()).all(|i| !alive[i] || sum[i] > 0.0));
    let worst = (0..radii.len())
        .filter(|&i| alive[i])
        .map(|i| net[i].norm() / sum[i])
        .fold(0.0, f64::max);
    let bal = coordination(&radii, &cs, RattlerRule::Balance, 0.5);
    let count = coordination(&radii, &cs, RattlerRule::Iterative, 0.5);
    let paper = coordination(&radii, &cs, RattlerRule::Single, 0.5);
    eprintln!(
        "p {:.3e}: backbone {} of {} (C* {:?}), >= 4 once {} (C* {:?}), >= 4 iteratively {}; force on rattlers {:.2e} of the backbone's; worst imbalance {worst:.2e}",
        memjam::measure::stress::stress(s, &cs).p,
        bal.n4,
        radii.len(),
        bal.c_star,
        paper.n4,
        paper.c_star,
        count.n4,
        on_rattlers / on_backbone
    );
    // Measured: 7.6·10⁻⁷ and 1.5·10⁻² (the relaxation's own residual forces).
    assert!(on_rattlers < 1e-3 * on_backbone);
    assert!(
        worst < 5e-2,
        "a backbone particle out of balance: {worst:.2e}"
    );
    assert!(
        bal.n4 > count.n4,
        "the balance rule keeps what ≥ 4 contacts removes"
    );
    let c_star = bal.c_star.unwrap();
    assert!(c_star > 4.0 && c_star < 6.0, "C* = {c_star}");
}

/// A leg's steps leave the state's springs to be written when something reads them
/// (`Engine::steps_at`, the legs): through list rebuilds and storage reorders that gives the
/// bytes of steps that write them every time (`Engine::step_to`).
#[test]
fn steps_that_write_their_springs_late_give_the_same_bytes() {
    let cfg = EngineConfig {
        reorder_every: 4096,
        ..EngineConfig::default()
    };
    let mut e = Engine::new(dense(0.5), cfg.clone()).unwrap();
    let rate = 1e-3 / e.state().material.contact_time();
    e.isotropic_to(0.64, rate, Profile::Constant, &mut Sampler::none())
        .unwrap();
    let mut s = e.into_state();
    // Stirred at about 2 m/s: the packing rearranges and the list is rebuilt.
    for (k, v) in s.vel.iter_mut().enumerate() {
        let k = k as f64;
        *v = [(1.3 * k).sin(), (2.1 * k).cos(), (0.7 * k).sin()].map(|x| 2.0 * x);
    }
    let l = s.pbox.l;
    let steps = 20_000;
    let mut eager = Engine::new(s.clone(), cfg.clone()).unwrap();
    for _ in 0..steps {
        eager.step_to(l).unwrap();
    }
    let builds = eager.neighbor_builds();
    let mut late = Engine::new(s, cfg).unwrap();
    late.steps_at(l, steps).unwrap();
    assert!(builds >= 3, "{builds} list builds");
    assert_eq!(late.neighbor_builds(), builds);
    assert!(!late.state().springs.is_empty());
    assert_eq!(eager.into_state().to_json(), late.into_state().to_json());
}
