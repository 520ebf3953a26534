#![allow(clippy::needless_range_loop)]
//! The engine's bookkeeping: neighbour search, drives, determinism, resume, bad input.

use memjam::dem::drive::{Flow, Sampler};
use memjam::dem::init::{random_gas, GasSpec};
use memjam::dem::law::Profile;
use memjam::dem::neighbor::NeighborList;
use memjam::dem::pbox::{norm2, PeriodicBox};
use memjam::dem::{state_from_particles, Contact, Engine, EngineConfig, EngineError, State};
use memjam::material::{Material, MaterialError};

fn gas(n: usize, phi: f64, seed: u64) -> State {
    random_gas(
        &Material::default(),
        &GasSpec {
            n,
            phi,
            seed,
            v0: 0.05,
        },
    )
    .unwrap()
}

fn rate(tc_rate: f64) -> f64 {
    tc_rate / Material::default().contact_time()
}

/// All overlapping pairs by brute force over every pair (minimum image), as (id, id).
fn brute_force_pairs(s: &State) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..s.len() {
        for j in i + 1..s.len() {
            let (p, q) = (s.pos[i], s.pos[j]);
            let mut d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            for a in 0..3 {
                d[a] -= s.pbox.l[a] * (d[a] / s.pbox.l[a]).round();
            }
            if norm2(d) < (p[3] + q[3]) * (p[3] + q[3]) {
                let (a, b) = (s.id[i], s.id[j]);
                out.push((a.min(b), a.max(b)));
            }
        }
    }
    out.sort_unstable();
    out
}

fn engine_pairs(s: &State, c: &[Contact]) -> Vec<(u32, u32)> {
    let mut out: Vec<(u32, u32)> = c
        .iter()
        .map(|c| {
            let (a, b) = (s.id[c.i], s.id[c.j]);
            (a.min(b), a.max(b))
        })
        .collect();
    out.sort_unstable();
    out
}

#[test]
fn neighbour_list_sees_every_contact_through_large_deformation() {
    let mut e = Engine::new(
        gas(700, 0.3, 11),
        EngineConfig {
            reorder_every: 500,
            ..EngineConfig::default()
        },
    )
    .unwrap();
    let mut checks = 0;
    let mut with_contacts = 0;
    let mut check = |e: &mut Engine| -> Result<Flow, EngineError> {
        // The list as the force loop uses it, possibly many steps old.
        let seen = engine_pairs(e.state(), &e.contacts_with_list());
        let truth = brute_force_pairs(e.state());
        assert_eq!(seen, truth, "step {}", e.state().step);
        // Between its exact checks the rebuild criterion uses a bound: it must hold (up to
        // the rounding of the build's positions, kept as fractions of the box).
        if let Some((bound, exact)) = e.displacement_bound_and_exact() {
            let rounding = 1e-14 * e.state().pbox.l[0];
            assert!(
                bound + rounding >= exact,
                "step {}: {bound} < {exact}",
                e.state().step
            );
        }
        checks += 1;
        with_contacts += usize::from(!truth.is_empty());
        Ok(Flow::Continue)
    };
    // Compress hard and fast, then shear far in both directions.
    e.isotropic_to(
        0.7,
        rate(2e-3),
        Profile::Constant,
        &mut Sampler::every(997, &mut check),
    )
    .unwrap();
    e.begin_shear();
    e.shear_to(
        0.6,
        rate(2e-3),
        Profile::Cosine,
        &mut Sampler::every(997, &mut check),
    )
    .unwrap();
    e.shear_to(
        -0.4,
        rate(2e-3),
        Profile::Constant,
        &mut Sampler::every(997, &mut check),
    )
    .unwrap();
    assert!(
        checks > 20 && with_contacts > 10,
        "{checks} checks, {with_contacts} with contacts"
    );
    let l = e.state().pbox.l;
    assert!(
        (l[0] / l[1]).ln().abs() > 0.3,
        "the box must really be sheared: {l:?}"
    );
}

/// Every pair within r_i + r_j + skin, by brute force, as storage indices.
fn brute_force_list(pos: &[[f64; 4]], bx: &PeriodicBox, skin: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for i in 0..pos.len() {
        for j in 0..pos.len() {
            let (p, q) = (pos[i], pos[j]);
            let mut d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            for a in 0..3 {
                d[a] -= bx.l[a] * (d[a] / bx.l[a]).round();
            }
            let cut = p[3] + q[3] + skin;
            if i != j && norm2(d) < cut * cut {
                out.push((i, j));
            }
        }
    }
    out
}

#[test]
fn neighbour_list_equals_brute_force_in_odd_boxes() {
    let m = Material::default();
    let mut rng = memjam::dem::rng::Rng::from_seed(4);
    // Long and thin (all-pairs path along z), cubic (cells), and elongated with cells.
    for l in [[40e-3, 30e-3, 7e-3], [30e-3; 3], [90e-3, 14e-3, 20e-3]] {
        let bx = PeriodicBox { l };
        let pos: Vec<[f64; 4]> = (0..600)
            .map(|_| {
                [
                    rng.range(0.0, l[0]),
                    rng.range(0.0, l[1]),
                    rng.range(0.0, l[2]),
                    rng.range(m.r_min(), m.r_max()),
                ]
            })
            .collect();
        let skin = 0.1 * m.r_mean;
        let mut nl = NeighborList::new(skin);
        nl.build(&pos, &bx).unwrap();
        let mut got = Vec::new();
        for i in 0..pos.len() {
            let js = nl.neighbors(i);
            assert!(js.windows(2).all(|w| w[0] < w[1]), "sorted, no duplicates");
            got.extend(js.iter().map(|&j| (i, j as usize)));
        }
        assert_eq!(got, brute_force_list(&pos, &bx, skin), "box {l:?}");
    }
}

#[test]
fn isotropic_drive_ends_on_target_phi() {
    for profile in [Profile::Constant, Profile::Cosine] {
        let mut e = Engine::new(gas(300, 0.3, 2), EngineConfig::default()).unwrap();
        let r = e
            .isotropic_to(0.55, rate(1e-3), profile, &mut Sampler::none())
            .unwrap();
        assert!(r.completed && r.steps > 100);
        let phi = e.state().volume_fraction();
        assert!((phi / 0.55 - 1.0).abs() < 1e-12, "{profile:?}: φ = {phi}");
        // And back down.
        e.isotropic_to(0.45, rate(1e-3), profile, &mut Sampler::none())
            .unwrap();
        let phi = e.state().volume_fraction();
        assert!((phi / 0.45 - 1.0).abs() < 1e-12, "{profile:?}: φ = {phi}");
    }
}

#[test]
fn cosine_profile_peaks_at_the_requested_rate() {
    let mut e = Engine::new(gas(200, 0.3, 2), EngineConfig::default()).unwrap();
    let target = rate(1e-3);
    let mut peak: f64 = 0.0;
    let mut first: Option<f64> = None;
    let mut hook = |e: &mut Engine| {
        let r = e.state().strain_rate[0].abs();
        first.get_or_insert(r);
        peak = peak.max(r);
        Ok(Flow::Continue)
    };
    e.isotropic_to(
        0.4,
        target,
        Profile::Cosine,
        &mut Sampler::every(1, &mut hook),
    )
    .unwrap();
    assert!(
        (peak / target - 1.0).abs() < 1e-3,
        "peak {peak} vs {target}"
    );
    assert!(
        first.unwrap() < 1e-3 * target,
        "the cosine leg starts at rest"
    );
}

#[test]
fn shear_keeps_volume_and_reaches_target_strain() {
    let mut e = Engine::new(gas(400, 0.3, 9), EngineConfig::default()).unwrap();
    e.isotropic_to(0.6, rate(2e-3), Profile::Cosine, &mut Sampler::none())
        .unwrap();
    e.begin_shear();
    let v0 = e.state().pbox.volume();
    let mut worst: f64 = 0.0;
    let mut hook = |e: &mut Engine| {
        worst = worst.max((e.state().pbox.volume() / v0 - 1.0).abs());
        Ok(Flow::Continue)
    };
    for target in [0.3, -0.3, 0.3] {
        let r = e
            .shear_to(
                target,
                rate(2e-3),
                Profile::Cosine,
                &mut Sampler::every(7, &mut hook),
            )
            .unwrap();
        assert!(r.completed);
        let eps = e.state().shear_strain();
        assert!((eps - target).abs() < 1e-12, "ε_d = {eps}, target {target}");
    }
    assert!(worst < 1e-12, "volume drift {worst:e}");
    // Loading extends x and compresses y.
    let (l, o) = (e.state().pbox.l, e.state().shear_origin);
    assert!(l[0] > o[0] && l[1] < o[1] && l[2] == o[2]);
}

fn run_protocol(threads: usize, seed: u64) -> String {
    run_protocol_with(
        threads,
        seed,
        EngineConfig {
            reorder_every: 700,
            ..EngineConfig::default()
        },
    )
}

fn run_protocol_with(threads: usize, seed: u64, cfg: EngineConfig) -> String {
    run_protocol_on(threads, seed, cfg, None)
}

fn run_protocol_on(
    threads: usize,
    seed: u64,
    cfg: EngineConfig,
    isa: Option<memjam::dem::kernels::Isa>,
) -> String {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        // N = 1500: above the size below which the engine runs its passes on one thread.
        let mut e = Engine::new(gas(1500, 0.3, seed), cfg).unwrap();
        if let Some(isa) = isa {
            e.set_isa(isa);
        }
        e.isotropic_to(0.62, rate(3e-3), Profile::Cosine, &mut Sampler::none())
            .unwrap();
        e.begin_shear();
        e.shear_to(0.05, rate(3e-3), Profile::Constant, &mut Sampler::none())
            .unwrap();
        e.state().hash()
    })
}

#[test]
fn same_bits_on_one_and_two_threads_and_across_runs() {
    let a = run_protocol(1, 21);
    let b = run_protocol(2, 21);
    let c = run_protocol(2, 21);
    let d = run_protocol(2, 22);
    assert_eq!(a, b, "1 vs 2 threads");
    assert_eq!(b, c, "two runs");
    assert_ne!(c, d, "different seeds");
}

/// Every instruction set this CPU runs (scalar, AVX, AVX2, AVX-512VL) gives the engine's
/// bits through compression and shear, on 1 and 2 threads.
#[test]
fn every_instruction_set_gives_the_same_bits() {
    let want = run_protocol_on(2, 23, EngineConfig::default(), None);
    for isa in memjam::dem::kernels::Isa::available() {
        for threads in [1, 2] {
            let got = run_protocol_on(threads, 23, EngineConfig::default(), Some(isa));
            assert_eq!(got, want, "{isa:?} on {threads} threads");
        }
    }
}

#[test]
fn half_list_skin_and_kernels_change_cost_not_bits() {
    let base = EngineConfig {
        reorder_every: 700,
        ..EngineConfig::default()
    };
    let want = run_protocol_with(2, 21, base.clone());
    let full = EngineConfig {
        half_list: false,
        ..base.clone()
    };
    assert_eq!(run_protocol_with(2, 21, full), want, "full list");
    let scalar = EngineConfig {
        simd: false,
        ..base.clone()
    };
    assert_eq!(run_protocol_with(1, 21, scalar), want, "scalar kernels");
    // The skin decides which non-contacts the list holds and when it is rebuilt: neither
    // may change a bit. Reordering at other steps changes summation order, so it may.
    for skin in [0.03, 0.3] {
        let cfg = EngineConfig {
            skin,
            ..base.clone()
        };
        assert_eq!(run_protocol_with(1, 21, cfg), want, "skin {skin}");
    }
    let plain = EngineConfig {
        dashpot_window: false,
        ..base
    };
    assert_ne!(
        run_protocol_with(2, 21, plain),
        want,
        "the dashpot window is physics-level"
    );
}

#[test]
fn resumed_run_gives_the_same_bits() {
    let cfg = EngineConfig {
        reorder_every: 300,
        ..EngineConfig::default()
    };
    let rate = rate(3e-3);
    // Uninterrupted.
    let mut e = Engine::new(gas(800, 0.3, 5), cfg.clone()).unwrap();
    e.isotropic_to(0.6, rate, Profile::Cosine, &mut Sampler::none())
        .unwrap();
    e.relax(1e-30, 3000, 500, &mut Sampler::none()).unwrap();
    let want = e.state().hash();

    // Stopped inside the isotropic leg, saved as JSON, reloaded, resumed; then stopped
    // inside the relaxation, saved and resumed again.
    let mut e = Engine::new(gas(800, 0.3, 5), cfg.clone()).unwrap();
    let mut stop_once = |e: &mut Engine| {
        Ok(if e.state().step == 4321 {
            Flow::Stop
        } else {
            Flow::Continue
        })
    };
    let r = e
        .isotropic_to(
            0.6,
            rate,
            Profile::Cosine,
            &mut Sampler::every(1, &mut stop_once),
        )
        .unwrap();
    assert!(!r.completed);
    let saved = e.state().to_json();
    let restored = State::from_json(&saved).unwrap();
    assert_eq!(&restored, e.state(), "exact round trip through JSON");
    drop(e);
    let mut e = Engine::new(restored, cfg.clone()).unwrap();
    e.isotropic_to(0.6, rate, Profile::Cosine, &mut Sampler::none())
        .unwrap();
    let start = e.state().step;
    let mut stop_relax = |e: &mut Engine| {
        Ok(if e.state().step == start + 1234 {
            Flow::Stop
        } else {
            Flow::Continue
        })
    };
    let r = e
        .relax(1e-30, 3000, 500, &mut Sampler::every(1, &mut stop_relax))
        .unwrap();
    assert!(!r.completed);
    let mut e = Engine::new(State::from_json(&e.state().to_json()).unwrap(), cfg).unwrap();
    let r = e.relax(1e-30, 3000, 500, &mut Sampler::none()).unwrap();
    assert_eq!(
        r.converged,
        Some(false),
        "1e-30 J cannot be reached in 3000 steps"
    );
    assert_eq!(e.state().hash(), want);
}

#[test]
fn relaxation_converges_and_says_so() {
    let mut e = Engine::new(gas(300, 0.3, 1), EngineConfig::default()).unwrap();
    e.isotropic_to(0.5, rate(1e-3), Profile::Cosine, &mut Sampler::none())
        .unwrap();
    let ke0 = e.kinetic_energy() / 300.0;
    let r = e
        .relax(ke0 * 0.5, 2_000_000, 100, &mut Sampler::none())
        .unwrap();
    assert_eq!(r.converged, Some(true));
    assert!(r.ke_per_particle < 0.5 * ke0);
    let r = e
        .relax(r.ke_per_particle * 1e-9, 50, 10, &mut Sampler::none())
        .unwrap();
    assert_eq!(r.converged, Some(false));
    assert_eq!(r.steps, 50);
}

#[test]
fn bad_input_gets_clear_errors() {
    let m = Material::default();
    let spec = GasSpec {
        n: 100,
        phi: 0.3,
        seed: 1,
        v0: 0.0,
    };
    let err = |r: Result<State, EngineError>| r.unwrap_err().to_string();
    assert!(err(random_gas(
        &m,
        &GasSpec {
            n: 0,
            ..spec.clone()
        }
    ))
    .contains("N = 0"));
    assert!(err(random_gas(
        &m,
        &GasSpec {
            phi: 1.2,
            ..spec.clone()
        }
    ))
    .contains("(0, 1)"));
    assert!(err(random_gas(
        &m,
        &GasSpec {
            phi: 0.0,
            ..spec.clone()
        }
    ))
    .contains("(0, 1)"));
    assert!(err(random_gas(
        &m,
        &GasSpec {
            phi: 0.7,
            ..spec.clone()
        }
    ))
    .contains("too dense"));
    let w = Material {
        w: 0.5,
        ..m.clone()
    };
    assert!(err(random_gas(&w, &spec)).contains("w = 0.5"));
    let k = Material {
        k: -1.0,
        ..m.clone()
    };
    assert!(matches!(
        random_gas(&k, &spec),
        Err(EngineError::Material(MaterialError::Invalid {
            name: "k",
            ..
        }))
    ));
    let dt = Material {
        dt_over_tc: 0.9,
        ..m.clone()
    };
    assert!(err(random_gas(&dt, &spec)).contains("stability limit"));

    let mut s = random_gas(&m, &spec).unwrap();
    s.mass[3] = -1.0;
    let e = Engine::new(s, EngineConfig::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("mass -1") && e.contains("particle 3"), "{e}");
    let mut s = random_gas(&m, &spec).unwrap();
    s.vel[5][1] = f64::NAN;
    let e = Engine::new(s, EngineConfig::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("non-finite"), "{e}");

    let mut e = Engine::new(random_gas(&m, &spec).unwrap(), EngineConfig::default()).unwrap();
    for bad in [f64::NAN, 0.0, -0.3, 1.0] {
        assert!(e
            .isotropic_to(bad, 1.0, Profile::Cosine, &mut Sampler::none())
            .is_err());
    }
    assert!(e
        .isotropic_to(0.4, -1.0, Profile::Cosine, &mut Sampler::none())
        .is_err());
    assert!(e
        .shear_to(f64::INFINITY, 1.0, Profile::Cosine, &mut Sampler::none())
        .is_err());
    assert!("sine".parse::<Profile>().unwrap_err().contains("sine"));
}

#[test]
fn blow_ups_stop_the_run_naming_step_and_particles() {
    let m = Material::default();
    // A particle shot through its neighbours: more than a radius per step.
    let mut s = random_gas(
        &m,
        &GasSpec {
            n: 100,
            phi: 0.3,
            seed: 1,
            v0: 0.0,
        },
    )
    .unwrap();
    s.vel[7] = [2e5, 0.0, 0.0];
    let id = s.id[7];
    let mut e = Engine::new(s, EngineConfig::default()).unwrap();
    let l = e.state().pbox.l;
    let msg = e.step_to(l).unwrap_err().to_string();
    assert!(
        msg.contains("step 1") && msg.contains(&format!("particle {id} ")),
        "{msg}"
    );

    // Two particles driven into each other far beyond a radius of overlap.
    let r = m.r_min();
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(20e-3),
        vec![[9e-3, 10e-3, 10e-3, r], [9e-3 + 2.0 * r, 10e-3, 10e-3, r]],
        vec![[5000.0, 0.0, 0.0], [-5000.0, 0.0, 0.0]],
        0,
    );
    let mut e = Engine::new(st, EngineConfig::default()).unwrap();
    let l = e.state().pbox.l;
    let err = (0..100_000)
        .find_map(|_| e.step_to(l).err())
        .expect("must fail");
    match err {
        EngineError::Overlap { i, j, step, .. } => {
            assert_eq!((i, j), (0, 1));
            assert!(step > 0);
        }
        other => panic!("expected an overlap error, got {other}"),
    }

    // A box too small for the particles.
    let st = state_from_particles(
        m.clone(),
        PeriodicBox::cube(5e-3),
        vec![[1e-3, 1e-3, 1e-3, m.r_max()], [4e-3, 4e-3, 4e-3, r]],
        vec![[0.0; 3]; 2],
        0,
    );
    let msg = Engine::new(st, EngineConfig::default())
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("too few particles"), "{msg}");
}

#[test]
fn the_energy_budget_of_a_sheared_damped_packing_closes() {
    // ΔE(kinetic + elastic) = work of the box on the contacts − dashpot and background
    // dissipation, over 2·10⁴ steps of isochoric shear (bench stability runs 10⁵ and 2·10⁵).
    let (n, de, w, d) =
        memjam::bench::stability::energy_budget(&Material::default(), 20_000, 1e-3).unwrap();
    assert_eq!(n, 20_000);
    assert!(w > 0.0 && d > 0.0, "work {w:e}, dissipation {d:e}");
    let residual = (de - (w - d)).abs() / w;
    assert!(
        residual < 3e-3,
        "the budget misses by {residual:e} of the box work"
    );
}

#[test]
fn a_box_sheared_long_keeps_its_volume_or_stops_on_its_short_edge() {
    let m = Material::default();
    let tc = m.contact_time();
    let sheared = |eps: f64| {
        let mut e = Engine::new(gas(1000, 0.3, 1), EngineConfig::default()).unwrap();
        e.isotropic_to(0.7, 1e-3 / tc, Profile::Cosine, &mut Sampler::none())
            .unwrap();
        e.begin_shear();
        let v0 = e.state().pbox.volume();
        let r = e.shear_to(eps, 1e-2 / tc, Profile::Cosine, &mut Sampler::none());
        (r, e.state().pbox.l, e.state().pbox.volume() / v0 - 1.0)
    };
    // ε_d = 1: L_x/L_y = exp(2/√3) ≈ 3.2, the volume kept.
    let (r, l, dv) = sheared(1.0);
    assert!(r.is_ok(), "{:?}", r.err());
    assert!(
        (l[0] / l[1] - (2.0 / 3f64.sqrt()).exp()).abs() < 1e-9,
        "{l:?}"
    );
    assert!(dv.abs() < 1e-12, "volume drift {dv:e}");
    // ε_d = 2 at N = 1000: the short edge falls below twice the interaction range; the run
    // stops with that error instead of searching neighbours wrongly.
    let (r, l, _) = sheared(2.0);
    let msg = r
        .expect_err("the y edge cannot stay above twice the range")
        .to_string();
    assert!(
        msg.contains("box edge 1") && msg.contains("interaction range"),
        "{msg}"
    );
    assert!(l[0] / l[1] > 9.0, "{l:?}");
}

#[test]
fn bench_dem_reuses_its_prepared_packing_bit_for_bit() {
    use memjam::bench::dem::{run, DemBench};
    let dir = std::env::temp_dir().join(format!("memjam-demcache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let b = |cache: Option<std::path::PathBuf>| DemBench {
        n: 300,
        phi: 0.66,
        steps: 50,
        seed: 4,
        material: Material::default(),
        config: EngineConfig::default(),
        prep_rate_tc: 1e-2,
        cache,
        isa: None,
    };
    let fresh = run(&b(None)).unwrap();
    let first = run(&b(Some(dir.clone()))).unwrap();
    let files: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(files.len(), 1, "one cached packing, no temporary left");
    let second = run(&b(Some(dir.clone()))).unwrap();
    assert_eq!(fresh.state_hash, first.state_hash);
    assert_eq!(first.state_hash, second.state_hash);
    // A damaged cache file is prepared again, with the same result.
    let f = files[0].as_ref().unwrap().path();
    std::fs::write(&f, "{ not a state").unwrap();
    let third = run(&b(Some(dir.clone()))).unwrap();
    assert_eq!(third.state_hash, fresh.state_hash);
    assert!(serde_json::from_str::<State>(&std::fs::read_to_string(&f).unwrap()).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}
