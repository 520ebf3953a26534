//! The same state in LAMMPS: a jammed packing prepared and stored by memjam, exported with
//! `memjam export --format lammps-data`, run by LAMMPS with the paper's contact law (`pair
//! granular hooke … damping velocity`, `fix viscous` for the background damping) at fixed
//! volume. At step 0 the contact pressure and the number of contacts equal memjam's on the
//! same state to rounding; after a short run both engines' agree to what the README states
//! (the integrators differ: memjam applies the dashpot over the part of each kick window in
//! which a pair overlaps, LAMMPS the plain velocity Verlet).
//!
//! LAMMPS is Debian's `lammps` package (`lmp`); `.ci/run` installs it. Without it the test
//! fails, saying so, unless MEMJAM_SKIP_LAMMPS=1.

use std::path::{Path, PathBuf};
use std::process::Command;

use memjam::dem::pbox::PeriodicBox;
use memjam::dem::{state_from_particles, Engine, EngineConfig, State};
use memjam::formats::import;
use memjam::material::Material;
use memjam::measure::stress::stress;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

struct Scratch(PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn memjam(args: &[&str], store: &Path) -> String {
    let o = Command::new(BIN)
        .args(args)
        .arg("--store")
        .arg(store)
        .output()
        .expect("memjam runs");
    assert!(
        o.status.success(),
        "memjam {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// One thermo line of LAMMPS: the virial pressure, its diagonal (P_xx, P_yy, P_zz) and
/// Σ contacts per atom (twice the contacts).
#[derive(Clone, Copy, Debug)]
struct Thermo {
    step: u64,
    p: f64,
    diag: [f64; 3],
    nc: f64,
}

/// LAMMPS's thermo lines after each `run` at fixed volume.
fn lammps(dir: &Path, m: &Material, steps: u64) -> Vec<Thermo> {
    lammps_with(dir, m, steps, "")
}

/// [`lammps`] with `fixes` (e.g. a `fix deform`) after the pair style.
fn lammps_with(dir: &Path, m: &Material, steps: u64, fixes: &str) -> Vec<Thermo> {
    // The lines `memjam material` prints for this material, then the data and the probes.
    let lines = memjam::formats::export::lammps_input_lines(m);
    let (head, tail) = lines.split_once("pair_style").unwrap();
    let input = format!(
        "{head}newton off\n\
         read_data state.data\nneighbor 2e-4 bin\nneigh_modify delay 0 every 1 check yes\n\
         pair_style{tail}{fixes}\
         compute cc all contact/atom\ncompute nc all reduce sum c_cc\n\
         compute pv all pressure NULL virial\n\
         thermo_style custom step c_pv c_pv[1] c_pv[2] c_pv[3] c_nc\n\
         thermo_modify format float %.17g\nthermo {steps}\nrun 0\nrun {steps}\nwrite_data after.data\n"
    );
    std::fs::write(dir.join("in.memjam"), input).unwrap();
    let o = Command::new("lmp")
        .args([
            "-in",
            "in.memjam",
            "-log",
            "none",
            "-echo",
            "none",
            "-screen",
            "out.txt",
        ])
        .current_dir(dir)
        .output()
        .expect("lmp runs");
    let out = std::fs::read_to_string(dir.join("out.txt")).unwrap_or_default();
    assert!(o.status.success(), "LAMMPS failed:\n{out}");
    let mut rows = Vec::new();
    let mut on = false;
    for line in out.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if w.first() == Some(&"Step") {
            on = true;
            continue;
        }
        if on {
            let num = |k: usize| w[k].parse::<f64>().unwrap();
            match (w.len(), w.first().and_then(|s| s.parse::<u64>().ok())) {
                (6, Some(step)) => rows.push(Thermo {
                    step,
                    p: num(1),
                    diag: [num(2), num(3), num(4)],
                    nc: num(5),
                }),
                _ => on = false,
            }
        }
    }
    rows
}

/// False (the test returns) only when LAMMPS is missing and MEMJAM_SKIP_LAMMPS=1 says so.
fn lammps_installed() -> bool {
    if Command::new("lmp").arg("-h").output().is_err() {
        if std::env::var("MEMJAM_SKIP_LAMMPS").is_ok_and(|v| v == "1") {
            eprintln!("LAMMPS (lmp) not installed: skipped as MEMJAM_SKIP_LAMMPS=1 asks");
            return false;
        }
        panic!("LAMMPS (lmp) is not installed: apt-get install lammps (or MEMJAM_SKIP_LAMMPS=1)");
    }
    true
}

/// `bench dem --lammps` gives LAMMPS an input it runs, on 1 rank and on 2 (mpirun), for the
/// steps and atoms memjam timed; both sides' timings and list builds are read.
#[test]
fn bench_dem_times_lammps_on_the_same_packing() {
    if !lammps_installed() {
        return;
    }
    for threads in ["1", "2"] {
        let o = Command::new(BIN)
            .args([
                "bench", "dem", "--n", "300", "--steps", "200", "--pairs", "1",
            ])
            .args(["--lammps", "--json", "--threads", threads])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let run = &v["runs"][0];
        assert_eq!(run["lammps"]["steps"], 200);
        assert_eq!(run["lammps"]["atoms"], 300);
        assert_eq!(run["lammps"]["procs"].to_string(), threads);
        assert_eq!(run["memjam"]["steps"], 200);
        assert!(run["lammps"]["seconds"].as_f64().unwrap() > 0.0);
        assert!(v["lammps"].as_str().unwrap().starts_with("LAMMPS "));
    }
}

#[test]
fn lammps_gives_memjams_pressure_and_contacts_on_the_same_state() {
    if !lammps_installed() {
        return;
    }
    let dir = Scratch(std::env::temp_dir().join(format!("memjam-lammps-{}", std::process::id())));
    let _ = std::fs::remove_dir_all(&dir.0);
    std::fs::create_dir_all(&dir.0).unwrap();
    let store = dir.0.join("store");
    // A jammed packing: N = 500 compressed to φ = 0.70 and relaxed.
    let pipeline = dir.0.join("p.toml");
    std::fs::write(
        &pipeline,
        "[pipeline]\nname = \"lammps\"\ntargets = [\"packing\"]\n\n[stage.packing]\n\
         kind = \"prepare\"\n\
         params = { n = 500, seed = 3, phi_t = 0.70, rate_tc = 1e-3, relax = { ke_tol = 1e-9, max_steps = 20000, check_every = 1000 } }\n",
    )
    .unwrap();
    memjam(&["run", pipeline.to_str().unwrap()], &store);
    let status = memjam(&["status", pipeline.to_str().unwrap()], &store);
    let key = status
        .lines()
        .find_map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            (w.get(1) == Some(&"packing")).then(|| w[3].to_string())
        })
        .expect("the packing is stored");
    let data = dir.0.join("state.data");
    memjam(
        &[
            "export",
            &key,
            "--format",
            "lammps-data",
            "--out",
            data.to_str().unwrap(),
        ],
        &store,
    );
    // memjam's own reading of the same object.
    let json = memjam(&["export", &key, "--format", "xyz"], &store);
    assert!(json.starts_with("500\n"));
    let state_json = std::fs::read_dir(store.join("objects"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.file_name().unwrap().to_string_lossy().starts_with(&key))
        .map(|p| std::fs::read_to_string(p.join("state.json")).unwrap())
        .unwrap();
    let state = State::from_json(&state_json).unwrap();
    let m = state.material.clone();
    let m_box = state.pbox.l;
    let mut e = Engine::new(state, EngineConfig::default()).unwrap();
    let measure = |e: &mut Engine| {
        let c = e.contacts().unwrap();
        (stress(e.state(), &c).pressure, c.len() as f64)
    };
    let (p0, n0) = measure(&mut e);
    assert!(
        p0 > 0.0 && n0 > 500.0,
        "a jammed packing: P = {p0}, {n0} contacts"
    );

    let steps = 2000;
    assert_eq!(e.dt(), m.dt());
    let rows = lammps(&dir.0, &m, steps);
    let at = |s: u64| rows.iter().rev().find(|r| r.step == s).copied().unwrap();
    let (lp0, lc0) = (at(0).p, at(0).nc);
    assert_eq!(lc0 / 2.0, n0, "contacts at step 0");
    assert!(
        ((lp0 - p0) / p0).abs() < 1e-12,
        "pressure at step 0: LAMMPS {lp0}, memjam {p0}"
    );
    // The same steps in memjam at fixed volume.
    e.relax(
        1e-300,
        steps,
        steps,
        &mut memjam::dem::drive::Sampler::none(),
    )
    .unwrap();
    let (p1, n1) = measure(&mut e);
    let (lp1, lc1) = (at(steps).p, at(steps).nc);
    let dp = (lp1 - p1) / p1;
    let dn = lc1 / 2.0 - n1;
    eprintln!(
        "after {steps} steps: P memjam {p1:.6e} LAMMPS {lp1:.6e} (rel. {dp:.2e}); contacts \
         memjam {n1} LAMMPS {} (Δ {dn}); at step 0 P {p0:.6e} (rel. {:.2e}), {n0} contacts",
        lc1 / 2.0,
        (lp0 - p0) / p0
    );
    // Measured: 1.4e-6 and no contact apart (README, "LAMMPS").
    assert!(
        dp.abs() < 1e-4,
        "pressure after the run differs by {dp:.2e}"
    );
    assert!(
        dn.abs() <= 0.005 * n1,
        "contacts after the run differ by {dn}"
    );
    // LAMMPS's own data file of its final state, read by memjam (what `prepare` from a
    // file starts from): memjam's pressure on it is LAMMPS's up to the dashpot term, which
    // LAMMPS's last force call evaluated with the velocities half a step before those the
    // file holds (measured 5.8e-8 relative; the elastic part agrees to rounding, as at step 0).
    let text = std::fs::read_to_string(dir.0.join("after.data")).unwrap();
    // What a prepare stage's `start` makes of it: LAMMPS's radii and densities pass the
    // checks against our material.
    let st = import::Start {
        file: dir.0.join("after.data").to_str().unwrap().into(),
        format: "lammps-data".into(),
        blake3: None,
        phi: None,
    };
    let (started, _) = import::load(&st, 500, &m, 1).expect("LAMMPS's file starts a stage");
    let p = import::read(&text, import::Format::LammpsData).unwrap();
    assert_eq!(started.pos, p.pos);
    assert_eq!(p.pos.len(), 500);
    for a in 0..3 {
        assert!(
            (p.l[a] / m_box[a] - 1.0).abs() < 1e-12,
            "box {:?} vs {m_box:?}",
            p.l
        );
    }
    let back = state_from_particles(m.clone(), PeriodicBox { l: p.l }, p.pos, p.vel, 1);
    let c = contacts_of(back);
    let lp = stress(&c.0, &c.1).pressure;
    eprintln!("LAMMPS's write_data read back: P {lp:.6e} vs LAMMPS {lp1:.6e}");
    assert!(
        ((lp - lp1) / lp1).abs() < 1e-6,
        "pressure of LAMMPS's data file in memjam {lp}, LAMMPS {lp1}"
    );
}

/// The state and its contacts.
fn contacts_of(s: State) -> (State, Vec<memjam::dem::Contact>) {
    let mut e = Engine::new(s, EngineConfig::default()).unwrap();
    let c = e.contacts().unwrap();
    (e.into_state(), c)
}

/// The frictional contact against LAMMPS's `pair granular hooke … tangential linear_history
/// … damping velocity` with `fix nve/sphere`: a frictional packing (μ = 0.5, k_t/k = 2/7,
/// γ_t/γ = 0.5) at φ = 0.70 with its velocities and spins, the springs zeroed (a data file
/// carries none), through [`same_run_in_lammps`].
#[test]
fn lammps_gives_memjams_frictional_pressure_and_contacts() {
    use memjam::material::Friction;
    let m = Material {
        friction: Some(Friction {
            mu: 0.5,
            kt_over_kn: 2.0 / 7.0,
            damping_t_over_n: 0.5,
        }),
        ..Material::default()
    };
    same_run_in_lammps("frictional", &m, 0.70, 1e-4);
}

/// The paper's frictionless contact through the same fixed-volume run and pure shear (its
/// own scheme's bound is wider: a looser packing that moves more).
#[test]
fn lammps_gives_memjams_frictionless_shear() {
    same_run_in_lammps("frictionless", &Material::default(), 0.70, 5e-4);
}

/// Hertz's contact against LAMMPS's `hertz/material E η ν … damping viscoelastic`, with
/// friction (`tangential linear_history`, its dashpot scaled by the normal one's η·m_eff·a
/// in both), through [`same_run_in_lammps`].
#[test]
fn lammps_gives_memjams_hertz_pressure_and_contacts() {
    use memjam::material::{Friction, Hertz, NormalLaw};
    let m = Material {
        normal: NormalLaw::Hertz(Hertz {
            youngs: 1e9,
            poisson: 0.3,
            damping: 1e6,
            max_overlap: 0.05,
        }),
        friction: Some(Friction {
            mu: 0.5,
            kt_over_kn: 2.0 / 7.0,
            damping_t_over_n: 0.5,
        }),
        ..Material::default()
    };
    same_run_in_lammps("hertz", &m, 0.68, 1e-4);
}

/// A packing of `m` compressed to `phi` and relaxed, exported as a LAMMPS data file with its
/// velocities and spins (the springs zeroed: a data file carries none), run 2000 steps by
/// both engines from the file's own numbers, at fixed volume and then in a pure shear at
/// ε̇·t_c = 10⁻³ (x stretched, y compressed, the volume kept: `fix deform … trate … remap
/// x`): pressure (the virial of normal and tangential forces), the shear stress
/// (σ_xx − σ_yy)/2 and contacts at step 0 and at the end.
///
/// memjam runs each twice. With LAMMPS's kinematics (`EngineConfig::lammps_kinematics`:
/// half-step velocities in the dashpots and the drag, peculiar velocities in the contacts,
/// the remap before the move) and each box LAMMPS's (a step's forces see the box the
/// previous step ended in, which LAMMPS deforms after the forces), and measured as LAMMPS's
/// virial is (the forces of the last step, from its half-step velocities), it must agree to
/// 10⁻⁹ with the same contacts: the same arithmetic in another order (the figures: README,
/// *LAMMPS*). memjam's own scheme is printed beside it and bounded at
/// fixed volume by `tol_after`: its dashpots read the velocities predicted at the step's
/// end, and under shear its contacts also see the affine flow's relative velocity
/// rate ⊙ d, which LAMMPS's remap x leaves out of the dashpots and springs.
fn same_run_in_lammps(label: &str, m: &Material, phi: f64, tol_after: f64) {
    use memjam::dem::drive::Sampler;
    use memjam::dem::init::{random_gas, GasSpec};
    use memjam::dem::law::Profile;
    use memjam::formats::export::{export, Format};
    if !lammps_installed() {
        return;
    }
    let dir =
        Scratch(std::env::temp_dir().join(format!("memjam-lammps-{label}-{}", std::process::id())));
    let _ = std::fs::remove_dir_all(&dir.0);
    std::fs::create_dir_all(&dir.0).unwrap();
    m.validate().unwrap();
    let gas = random_gas(
        m,
        &GasSpec {
            n: 500,
            phi: 0.5,
            seed: 3,
            v0: 0.0,
        },
    )
    .unwrap();
    let mut e = Engine::new(gas, EngineConfig::default()).unwrap();
    let rate = 1e-3 / m.contact_time();
    e.isotropic_to(phi, rate, Profile::Constant, &mut Sampler::none())
        .unwrap();
    e.relax(1e-300, 3000, 3000, &mut Sampler::none()).unwrap();
    let mut s = e.into_state();
    s.springs.clear();
    s.strain_rate = [0.0; 3];
    let text = export(&s, &[], Format::LammpsData, 0.0);
    std::fs::write(dir.0.join("state.data"), text).unwrap();
    // memjam from the state LAMMPS reads: the file's own numbers.
    let p = import::read(
        &std::fs::read_to_string(dir.0.join("state.data")).unwrap(),
        import::Format::LammpsData,
    )
    .unwrap();
    let mut st = state_from_particles(m.clone(), PeriodicBox { l: p.l }, p.pos, p.vel, 1);
    // The file holds the spins too; memjam's reader keeps the particles in id order.
    if m.friction.is_some() {
        st.omega = vec![[0.0; 3]; s.len()];
        for (k, &id) in s.id.iter().enumerate() {
            st.omega[id as usize] = s.omega[k];
        }
    }
    let on = |s: State, lammps_kinematics: bool| {
        let cfg = EngineConfig {
            dashpot_window: false,
            lammps_kinematics,
            ..EngineConfig::default()
        };
        Engine::new(s, cfg).unwrap()
    };
    let engine = |lammps_kinematics: bool| on(st.clone(), lammps_kinematics);
    // Pressure, shear stress, contacts.
    let measure = |e: &mut Engine| {
        let c = e.contacts().unwrap();
        let st = stress(e.state(), &c);
        (
            st.pressure,
            0.5 * (st.sigma[0][0] - st.sigma[1][1]),
            c.len() as f64,
        )
    };
    // LAMMPS's virial at a step is that of the forces the step computed, from the half-step
    // velocities: the same measure of a copy whose velocities and spins are put back half
    // a kick.
    let at_half_step = |e: &Engine| {
        let mut s = e.state().clone();
        let h = 0.5 * m.dt();
        for (v, a) in s.vel.iter_mut().zip(&s.acc) {
            *v = std::array::from_fn(|k| v[k] - h * a[k]);
        }
        for (w, a) in s.omega.iter_mut().zip(&s.alpha) {
            *w = std::array::from_fn(|k| w[k] - h * a[k]);
        }
        measure(&mut on(s, true))
    };
    let steps = 2000;
    let (p0, _, n0) = measure(&mut engine(false));
    let rows = lammps(&dir.0, m, steps);
    let at = |rows: &[Thermo], s: u64| rows.iter().rev().find(|r| r.step == s).copied().unwrap();
    let (lp0, lc0) = (at(&rows, 0).p, at(&rows, 0).nc);
    let (lp1, lc1) = (at(&rows, steps).p, at(&rows, steps).nc / 2.0);
    let fixed = |lammps_kinematics: bool| {
        let mut e = engine(lammps_kinematics);
        e.relax(1e-300, steps, steps, &mut Sampler::none()).unwrap();
        if lammps_kinematics {
            at_half_step(&e)
        } else {
            measure(&mut e)
        }
    };
    let (pl, _, nl) = fixed(true);
    let (p1, _, n1) = fixed(false);
    let rel = |a: f64, b: f64| (a - b) / b;
    eprintln!(
        "{label}: step 0 P memjam {p0:.9e} LAMMPS {lp0:.9e} ({:.2e}), contacts {n0} / {}; \
         after {steps} at fixed volume: LAMMPS P {lp1:.9e} contacts {lc1}; memjam with \
         LAMMPS's kinematics P {:.2e} contacts {nl}; memjam's own scheme P {:.2e} contacts {n1}",
        rel(p0, lp0),
        lc0 / 2.0,
        rel(pl, lp1),
        rel(p1, lp1),
    );
    // The pure shear. LAMMPS's box at the end of step k: its centre kept, its edge
    // L₀·exp(±r·k·dt), evaluated as fix deform does.
    let r = 1e-3 / m.contact_time();
    let sheared = lammps_with(
        &dir.0,
        m,
        steps,
        &format!(
            "fix 3 all deform 1 x trate {r:e} y trate {:e} remap x\n",
            -r
        ),
    );
    let l0 = st.pbox.l;
    let dt = m.dt();
    let box_after = |k: u64| -> [f64; 3] {
        let delt = k as f64 * dt;
        let edge = |l: f64, rate: f64| {
            let (lo, hi) = (0.0, l);
            let mid = 0.5 * (lo + hi);
            (mid + 0.5 * ((hi - lo) * (rate * delt).exp()))
                - (mid - 0.5 * ((hi - lo) * (rate * delt).exp()))
        };
        [edge(l0[0], r), edge(l0[1], -r), l0[2]]
    };
    let shear = |lammps_kinematics: bool| {
        let mut e = engine(lammps_kinematics);
        for k in 1..=steps {
            e.step_to(box_after(k - 1)).unwrap();
        }
        if lammps_kinematics {
            return at_half_step(&e);
        }
        if m.friction.is_some() {
            history_through_dumps(label, &mut e);
        }
        measure(&mut e)
    };
    let (lp, ld, lc) = {
        let t = at(&sheared, steps);
        (t.p, 0.5 * (t.diag[0] - t.diag[1]), t.nc / 2.0)
    };
    let (ps, taus, ns) = shear(true);
    let (pm, taum, nm) = shear(false);
    eprintln!(
        "{label}, sheared {steps} steps at ε̇·t_c = 1e-3: LAMMPS P {lp:.9e} τ {ld:.9e} \
         contacts {lc}; memjam with LAMMPS's kinematics P {:.2e} τ {:.2e} contacts {ns}; \
         memjam's own scheme P {:.2e} τ {:.2e} contacts {nm}",
        rel(ps, lp),
        rel(taus, ld),
        rel(pm, lp),
        rel(taum, ld),
    );
    assert_eq!(lc0 / 2.0, n0, "{label}: contacts at step 0");
    assert!(rel(p0, lp0).abs() < 1e-9, "{label}: pressure at step 0");
    assert!(
        rel(pl, lp1).abs() < 1e-9 && nl == lc1,
        "{label}: after {steps} steps at fixed volume, memjam with LAMMPS's kinematics"
    );
    assert!(
        rel(p1, lp1).abs() < tol_after && (lc1 - n1).abs() <= 0.005 * n1,
        "{label}: after {steps} steps at fixed volume, memjam's own scheme"
    );
    assert!(
        ld.abs() > 1e-2 * lp,
        "{label}: the shear built a shear stress: τ {ld}, P {lp}"
    );
    assert!(
        rel(ps, lp).abs() < 1e-9 && rel(taus, ld).abs() < 1e-9 && ns == lc,
        "{label}: sheared, memjam with LAMMPS's kinematics P {ps} τ {taus} contacts {ns}, \
         LAMMPS P {lp} τ {ld} contacts {lc}"
    );
}

/// A sheared frictional state's history in the LAMMPS dumps: the spins in the atom dump and
/// every contact's spring in the local dump, each number read back to the same f64.
fn history_through_dumps(label: &str, e: &mut Engine) {
    use memjam::formats::export::{export, Format};
    let c = e.contacts().unwrap();
    let s = e.state();
    let local = export(s, &c, Format::LammpsDumpLocal, 2.2);
    let head = "ITEM: ENTRIES id1 id2 bx by bz fx fy fz fn overlap sliding xix xiy xiz\n";
    let (_, rows) = local.split_once(head).expect("a local dump's entries");
    let mut read: Vec<(u32, u32, [f64; 3])> = rows
        .lines()
        .map(|l| {
            let w: Vec<&str> = l.split(' ').collect();
            let id = |k: usize| w[k].parse::<u32>().unwrap() - 1;
            let x = |k: usize| w[k].parse::<f64>().unwrap();
            (id(0), id(1), [x(11), x(12), x(13)])
        })
        .filter(|r| r.2 != [0.0; 3])
        .collect();
    read.sort_by_key(|r| (r.0, r.1));
    let mut held: Vec<(u32, u32, [f64; 3])> = s
        .springs
        .iter()
        .map(|x| (x.i, x.j, x.xi))
        .filter(|r| r.2 != [0.0; 3])
        .collect();
    held.sort_by_key(|r| (r.0, r.1));
    assert!(held.len() > 100, "{label}: a sheared packing holds springs");
    assert_eq!(read, held, "{label}: the local dump's springs");
    assert_eq!(
        rows.lines().count(),
        c.len(),
        "{label}: one row per contact"
    );
    let atoms = export(s, &c, Format::LammpsDump, 2.2);
    let (head, rows) = atoms.split_once("ITEM: ATOMS ").unwrap();
    assert!(head.contains("ITEM: TIMESTEP"));
    let mut lines = rows.lines();
    let columns: Vec<&str> = lines.next().unwrap().split(' ').collect();
    assert_eq!(&columns[11..], ["omegax", "omegay", "omegaz"]);
    for l in lines {
        let w: Vec<&str> = l.split(' ').collect();
        let k =
            s.id.iter()
                .position(|&id| id + 1 == w[0].parse::<u32>().unwrap())
                .unwrap();
        let spin: Vec<f64> = w[11..].iter().map(|x| x.parse().unwrap()).collect();
        assert_eq!(spin, s.omega[k], "{label}: atom {}'s spin", w[0]);
    }
}
