//! Measured commands: `bench dem|observables|accuracy|stability` and `material`. A bad
//! argument exits 2, a benchmark that fails exits 1.

use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

use memjam::bench::dem::{run as run_dem_bench, DemBench};
use memjam::dem::EngineConfig;
use memjam::material::{Derived, Material};

use super::common::{MaterialArgs, StoreArg};
use super::{failed, Failure};

#[derive(Subcommand)]
pub enum BenchCmd {
    /// Engine throughput on a jammed packing at fixed volume.
    Dem {
        /// Particles.
        #[arg(long, default_value_t = 9261)]
        n: usize,
        /// Volume fraction of the packing (0.3 < φ < 1).
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        /// Engine steps timed.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Seed of the random initial gas.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Verlet skin in units of ⟨r⟩.
        #[arg(long, default_value_t = EngineConfig::default().skin)]
        skin: f64,
        /// Peak strain rate of the untimed preparation, ε̇·t_c.
        #[arg(long, default_value_t = 1e-3)]
        prep_rate: f64,
        /// Keep the prepared packing in DIR and reuse it (the timed steps start from the
        /// same bits as a fresh preparation would give).
        #[arg(long, value_name = "DIR")]
        cache: Option<PathBuf>,
        /// The timed steps' instruction set: scalar, avx, avx2 or avx512 (default: the best
        /// this CPU runs; every tier gives the same bits).
        #[arg(long, value_name = "ISA")]
        isa: Option<memjam::dem::kernels::Isa>,
        #[command(flatten)]
        mat: MaterialArgs,
        /// Time LAMMPS (`lmp`, or $MEMJAM_LAMMPS; `mpirun -np T` for T threads) on the same
        /// packing, contact law, dt, skin and steps, interleaved with memjam's runs (with
        /// --cache, its data file and input stay in DIR/lammps-n<N>-s<seed>/).
        #[arg(long)]
        lammps: bool,
        /// With `--lammps`: interleaved pairs of runs (medians are reported).
        #[arg(long, default_value_t = 5)]
        pairs: usize,
        /// One JSON document on standard output instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Run time against error: one over-compression cycle with one knob at a time varied
    /// (dt, rate, N and seeds, profile, skin), run through the pipeline into the store.
    Accuracy {
        /// Stop starting new runs once this much wall time is spent [minutes].
        #[arg(long, default_value_t = 20.0)]
        budget: f64,
        /// Seeds at each N (default 3), of each rate-law setting (default 5), or of each
        /// protocol setting (default 8).
        #[arg(long)]
        seeds: Option<u64>,
        /// Only this knob's sweep (with the reference): dt, rate, n, profile, skin,
        /// rate-law (state-controlled rates against a uniform slow reference over 5 cycles),
        /// or protocol (dt, the isotropic law and the shear law together, over 15 cycles and
        /// a shear cycle).
        #[arg(long, value_parser = ["dt", "rate", "n", "profile", "skin", "rate-law", "protocol"])]
        knob: Option<String>,
        /// With `--knob rate-law` or `protocol`: only this setting (repeatable, run in the
        /// order given; the reference is added). Unknown labels are refused with the list.
        #[arg(long, value_name = "LABEL")]
        setting: Vec<String>,
        /// With `--knob protocol`: cycles of each setting but the reference, which always
        /// runs 15 (a short sweep is compared with the same cycles of it).
        #[arg(long, default_value_t = 15)]
        cycles: u64,
        /// With `--knob protocol`: take the reference's runs from this earlier protocol.json
        /// instead of running them (valid while the engine's bits at dt = t_c/50 are
        /// unchanged: rerun one reference seed to check).
        #[arg(long, value_name = "FILE", value_hint = clap::ValueHint::FilePath)]
        reference_from: Option<PathBuf>,
        /// Where accuracy.parquet and the plot go.
        #[arg(long, default_value = "bench-accuracy")]
        out: PathBuf,
        /// Tolerances for the summary: φ_J, p(φ_max) relative, C*(φ_max), ε_SJ(φ = 0.66).
        #[arg(long, default_value_t = 1e-3)]
        tol_phi_j: f64,
        /// Tolerance of p(φ_max), relative.
        #[arg(long, default_value_t = 0.02)]
        tol_p: f64,
        /// Tolerance of C*(φ_max).
        #[arg(long, default_value_t = 0.05)]
        tol_c_star: f64,
        /// Tolerance of ε_SJ(φ = 0.66).
        #[arg(long, default_value_t = 0.02)]
        tol_eps_sj: f64,
        /// One JSON document on standard output instead of tables.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        store: StoreArg,
    },
    /// The engine under stress: dt up to past the stability limit (energy error and order),
    /// extreme compression and rates, tiny systems, a long isochoric shear.
    Stability {
        /// Steps of the long isochoric shear (the issue asks for 10⁷; a minute per 10⁶ here).
        #[arg(long, default_value_t = 1_000_000)]
        shear_steps: u64,
        /// Steps of the energy bookkeeping at dt = t_c/50 (twice as many at t_c/100, the
        /// same physical time); powers are sampled every step, ≈ 2 engine steps each.
        #[arg(long, default_value_t = 100_000)]
        energy_steps: u64,
        /// The time steps t_c/d the time-step group checks (collisions, a compression to
        /// φ = 0.82, a relaxation's energy balance), comma-separated divisors d; the first is
        /// the one the others' pressure is compared with. `none` skips the group.
        #[arg(long, default_value = "50,35,25,20")]
        dt_divisors: String,
        /// One JSON document on standard output instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// ε_SJ of a pipeline's stored first shear loadings by several readings of "C* ≥ C₀ for
    /// good", each with its master-curve fit, scatter and seed-to-seed spread.
    Criteria {
        /// The pipeline file whose shears and fit are stored.
        #[arg(value_hint = clap::ValueHint::FilePath)]
        pipeline: PathBuf,
        /// One JSON document on standard output instead of tables.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        store: StoreArg,
    },
    /// Cost of each observable relative to one engine step, on a jammed packing.
    Observables {
        /// Particles.
        #[arg(long, default_value_t = 9261)]
        n: usize,
        /// Volume fraction of the packing (0.3 < φ < 1).
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        /// Engine steps timed for the reference step cost.
        #[arg(long, default_value_t = 500)]
        steps: u64,
        /// Repetitions of each measurement (the median is reported).
        #[arg(long, default_value_t = 11)]
        reps: usize,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Seed of the random initial gas.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// One JSON document on standard output instead of tables.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
pub struct MaterialCmd {
    #[command(flatten)]
    mat: MaterialArgs,
    /// One JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Failure> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(failed)
}

/// The engine benchmark's setup (`bench dem` and `bench observables`), its φ checked.
#[allow(clippy::too_many_arguments)]
fn dem_bench(
    n: usize,
    phi: f64,
    steps: u64,
    seed: u64,
    material: Material,
    config: EngineConfig,
    prep_rate_tc: f64,
    cache: Option<PathBuf>,
) -> Result<DemBench, Failure> {
    if !(phi > 0.3 && phi < 1.0) {
        return Err(Failure::Input(format!(
            "--phi {phi}: the benchmark packing needs 0.3 < φ < 1"
        )));
    }
    Ok(DemBench {
        n,
        phi,
        steps,
        seed,
        material,
        config,
        prep_rate_tc,
        cache,
        isa: None,
    })
}

pub fn bench(which: BenchCmd) -> Result<(), Failure> {
    match which {
        BenchCmd::Accuracy {
            knob: Some(k),
            seeds,
            out,
            json,
            store,
            setting,
            ..
        } if k == "rate-law" => rate_law(seeds.unwrap_or(5), &setting, &out, json, &store),
        BenchCmd::Accuracy {
            knob: Some(k),
            seeds,
            out,
            json,
            store,
            setting,
            cycles,
            reference_from,
            ..
        } if k == "protocol" => protocol(
            seeds.unwrap_or(8),
            cycles,
            &setting,
            reference_from.as_deref(),
            &out,
            json,
            &store,
        ),
        BenchCmd::Accuracy {
            budget,
            seeds,
            knob,
            out,
            tol_phi_j,
            tol_p,
            tol_c_star,
            tol_eps_sj,
            json,
            store,
            setting,
            ..
        } if setting.is_empty() => accuracy(
            budget,
            seeds.unwrap_or(3),
            knob.as_deref(),
            &out,
            [tol_phi_j, tol_p, tol_c_star, tol_eps_sj],
            json,
            &store,
        ),
        BenchCmd::Accuracy { .. } => Err(Failure::Input(
            "--setting names a rate-law or protocol setting: it needs --knob rate-law or \
             --knob protocol"
                .into(),
        )),
        BenchCmd::Stability {
            shear_steps,
            energy_steps,
            dt_divisors,
            json,
        } => stability(shear_steps, energy_steps, &dt_divisors, json),
        BenchCmd::Criteria {
            pipeline,
            json,
            store,
        } => criteria(&pipeline, json, &store),
        BenchCmd::Observables {
            n,
            phi,
            steps,
            reps,
            threads,
            seed,
            json,
        } => {
            let b = dem_bench(
                n,
                phi,
                steps,
                seed,
                Material::default(),
                EngineConfig::default(),
                1e-3,
                None,
            )?;
            let r = thread_pool(threads)?
                .install(|| memjam::bench::observables::run(&b, reps))
                .map_err(failed)?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(failed)?);
                return Ok(());
            }
            println!(
                "N = {}, φ = {:.4}, {} threads: one engine step {:.3e} s",
                r.n, r.phi, r.threads, r.step_seconds
            );
            for c in std::iter::once(&r.contacts).chain(&r.observables) {
                println!(
                    "{:<14} {:.3e} s  = {:>7.3} steps",
                    c.name, c.seconds, c.steps
                );
            }
            Ok(())
        }
        BenchCmd::Dem {
            n,
            phi,
            steps,
            threads,
            seed,
            skin,
            prep_rate,
            cache,
            isa,
            mat,
            lammps,
            pairs,
            json,
        } => {
            let config = EngineConfig {
                skin,
                ..EngineConfig::default()
            };
            let mut b = dem_bench(
                n,
                phi,
                steps,
                seed,
                mat.material()?,
                config,
                prep_rate,
                cache,
            )?;
            b.isa = isa;
            if lammps {
                return thread_pool(threads)?.install(|| versus_lammps(&b, pairs, json));
            }
            let r = thread_pool(threads)?
                .install(|| run_dem_bench(&b))
                .map_err(|e| match e {
                    memjam::dem::EngineError::Input(m) => Failure::Input(m),
                    e => failed(e),
                })?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(failed)?);
                return Ok(());
            }
            println!("cpu                   {}", r.cpu);
            println!("isa                   {}", r.isa);
            println!("n                     {}", r.n);
            println!("phi                   {:.6}", r.phi);
            println!("steps                 {}", r.steps);
            println!("threads               {}", r.threads);
            println!("seconds               {:.4}", r.seconds);
            println!("particle_steps_per_s  {:.4e}", r.particle_steps_per_s);
            println!(
                "split                 forces {:.3} s (pair pass {:.3} s) · neighbour {:.3} s ({} builds) · integration {:.3} s",
                r.forces_s, r.pair_pass_s, r.neighbor_s, r.neighbor_builds, r.integration_s
            );
            println!("contacts/particle     {:.3}", r.contacts_per_particle);
            println!("list/particle         {:.3}", r.list_per_particle);
            println!("prepare (untimed)     {:.2} s", r.prepare_seconds);
            println!("state_hash            {}", r.state_hash);
            Ok(())
        }
    }
}

/// `bench dem --lammps`: memjam and LAMMPS on one packing, `pairs` interleaved runs each,
/// on as many threads (memjam) as ranks (LAMMPS).
fn versus_lammps(b: &DemBench, pairs: usize, json: bool) -> Result<(), Failure> {
    use memjam::bench::{dem, lammps};
    if pairs == 0 {
        return Err(Failure::Input(
            "--pairs 0: at least one pair of runs".into(),
        ));
    }
    let version = lammps::version().map_err(Failure::Input)?;
    let engine_err = |e: memjam::dem::EngineError| match e {
        memjam::dem::EngineError::Input(m) => Failure::Input(m),
        e => failed(e),
    };
    let t0 = std::time::Instant::now();
    let state = dem::prepared(b).map_err(engine_err)?.state().clone();
    let prepare_seconds = t0.elapsed().as_secs_f64();
    let threads = rayon::current_num_threads();
    // With --cache the inputs stay there, to be rerun or read by hand; otherwise they go.
    let (dir, _cleanup) = match &b.cache {
        Some(c) => (c.join(format!("lammps-n{}-s{}", b.n, b.seed)), None),
        None => {
            let d =
                std::env::temp_dir().join(format!("memjam-bench-lammps-{}", std::process::id()));
            (d.clone(), Some(RemoveOnDrop(d)))
        }
    };
    let skin = b.config.skin * b.material.r_mean;
    lammps::write_inputs(&dir, &state, &b.material, skin, b.steps).map_err(failed)?;
    let mut runs = Vec::new();
    for i in 0..pairs {
        let e = memjam::dem::Engine::new(state.clone(), b.config.clone()).map_err(engine_err)?;
        let m = dem::time_steps(b, e, prepare_seconds).map_err(engine_err)?;
        let l = lammps::run(&dir, threads).map_err(failed)?;
        if !json {
            if i == 0 {
                println!("cpu {} · memjam tier {} · {version}", m.cpu, m.isa);
                println!(
                    "N = {}, φ = {:.4}, {} steps, {threads} threads (LAMMPS: {threads} MPI ranks)",
                    m.n, m.phi, m.steps
                );
                println!("pair  memjam [s]  LAMMPS [s]  ratio  (memjam pair+gather / LAMMPS pair [s], list builds)");
            }
            println!(
                "{:>4}  {:>10.3}  {:>10.3}  {:>5.2}  ({:.3} / {:.3}, {} / {})",
                i + 1,
                m.seconds,
                l.seconds,
                l.seconds / m.seconds,
                m.forces_s,
                l.pair_s,
                m.neighbor_builds,
                l.neighbor_builds
            );
        }
        runs.push((m, l));
    }
    let med = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let k = v.len();
        if k % 2 == 1 {
            v[k / 2]
        } else {
            0.5 * (v[k / 2 - 1] + v[k / 2])
        }
    };
    let memjam_s = med(runs.iter().map(|r| r.0.seconds).collect());
    let lammps_s = med(runs.iter().map(|r| r.1.seconds).collect());
    let ratio = med(runs.iter().map(|r| r.1.seconds / r.0.seconds).collect());
    if json {
        let v = serde_json::json!({
            "cpu": runs[0].0.cpu, "isa": runs[0].0.isa, "lammps": version, "threads": threads,
            "median_memjam_s": memjam_s, "median_lammps_s": lammps_s,
            "median_pair_ratio": ratio,
            "runs": runs.iter().map(|(m, l)| serde_json::json!({"memjam": m, "lammps": l})).collect::<Vec<_>>(),
        });
        println!("{v}");
    } else {
        println!(
            "median  {memjam_s:>8.3}  {lammps_s:>10.3}  {ratio:>5.2}   memjam/LAMMPS speed: {ratio:.2}× (median of the pairs' ratios; ratio of medians {:.2}×)",
            lammps_s / memjam_s
        );
        println!("state_hash (memjam, every run) {}", runs[0].0.state_hash);
    }
    Ok(())
}

struct RemoveOnDrop(PathBuf);

impl Drop for RemoveOnDrop {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn stability(
    shear_steps: u64,
    energy_steps: u64,
    dt_divisors: &str,
    json: bool,
) -> Result<(), Failure> {
    if shear_steps == 0 || energy_steps == 0 {
        return Err(Failure::Input(format!(
            "--shear-steps {shear_steps} --energy-steps {energy_steps}: both need at least one step"
        )));
    }
    let divisors = divisors(dt_divisors)?;
    let cases = memjam::bench::stability::run(shear_steps, energy_steps, &divisors, &mut |c| {
        if !json {
            println!(
                "{:<12} {:<55} {:>9} steps {:>7.1} s  {}",
                c.group, c.name, c.steps, c.seconds, c.outcome
            );
        }
    });
    if json {
        println!("{}", serde_json::to_string(&cases).map_err(failed)?);
    }
    Ok(())
}

/// `--dt-divisors 50,35,25,20` (or `none`): each a finite d > 1 (dt = t_c/d).
fn divisors(list: &str) -> Result<Vec<f64>, Failure> {
    if list.trim() == "none" {
        return Ok(Vec::new());
    }
    list.split(',')
        .map(|x| {
            let d: f64 = x.trim().parse().map_err(|_| {
                Failure::Input(format!("--dt-divisors: '{x}' is not a number (dt = t_c/d)"))
            })?;
            if d.is_finite() && d > 1.0 {
                Ok(d)
            } else {
                Err(Failure::Input(format!(
                    "--dt-divisors: {d} must be a finite divisor above 1 (dt = t_c/d)"
                )))
            }
        })
        .collect()
}

pub fn material(a: MaterialCmd) -> Result<(), Failure> {
    let m = a.mat.material()?;
    let d = Derived::of(&m);
    if a.json {
        let mut v = serde_json::to_value(&d).map_err(failed)?;
        v["k"] = m.k.into();
        v["gamma"] = m.gamma.into();
        v["gamma_b"] = m.gamma_b.into();
        v["rho"] = m.rho.into();
        v["r_mean"] = m.r_mean.into();
        v["w"] = m.w.into();
        v["lammps"] = memjam::formats::export::lammps_input_lines(&m).into();
        println!("{}", serde_json::to_string(&v).map_err(failed)?);
        return Ok(());
    }
    match m.normal.hertz() {
        None => {
            println!("k                          {:.6e} kg/s²", m.k);
            println!("γ (contact viscosity)      {:.6e} kg/s", m.gamma);
        }
        Some(h) => {
            println!(
                "Hertz: E, ν                {:.6e} Pa, {}",
                h.youngs, h.poisson
            );
            println!("(4/3)E* (f = (4/3)E*·a·δ)  {:.6e} Pa", h.stiffness());
            println!("η (viscoelastic damping)   {:.6e} 1/(m·s)", h.damping);
            println!("δ_max/r_min (sets t_c, dt) {}", h.max_overlap);
            println!("stiffness at δ_max         {:.6e} kg/s²", m.stiffness());
        }
    }
    println!("γ_b (background damping)   {:.6e} kg/s", m.gamma_b);
    println!("ρ                          {:.6e} kg/m³", m.rho);
    println!("⟨r⟩, w (r_max/r_min)       {:.6e} m, {}", m.r_mean, m.w);
    println!("r_min                      {:.6e} m", d.r_min);
    println!("r_max                      {:.6e} m", d.r_max);
    println!("m_min                      {:.6e} kg", d.m_min);
    println!("m_max                      {:.6e} kg", d.m_max);
    println!(
        "t_c (smallest pair{})  {:.6e} s",
        if m.normal.is_hooke() {
            ")      "
        } else {
            ", at δ_max)"
        },
        d.t_c
    );
    println!("dt (= {:.4} t_c)         {:.6e} s", d.dt_over_tc, d.dt);
    println!("stability limit 2/ω        {:.6e} s", d.stability_limit_dt);
    println!(
        "restitution (smallest{}  {:.6}",
        if m.normal.is_hooke() {
            ")   "
        } else {
            ", at δ_max)"
        },
        d.restitution_smallest_pair
    );
    println!("\nThe same material in a LAMMPS input (memjam export --format lammps-data writes the state):");
    print!("{}", memjam::formats::export::lammps_input_lines(&m));
    Ok(())
}

/// The rate-law and protocol benches compare seed spreads: at least two seeds.
fn seed_spread(seeds: u64) -> Result<(), Failure> {
    if seeds < 2 {
        return Err(Failure::Input(format!(
            "--seeds {seeds}: a seed spread needs at least 2"
        )));
    }
    Ok(())
}

fn rate_law(
    seeds: u64,
    labels: &[String],
    out: &Path,
    json: bool,
    store: &StoreArg,
) -> Result<(), Failure> {
    use memjam::bench::rate_law as law;
    seed_spread(seeds)?;
    let settings = law::select(labels).map_err(Failure::Input)?;
    let st = store.open()?;
    let runs = law::sweep(&st, &settings, seeds, &mut |r| {
        eprintln!(
            "{:<56} seed {} φ_J {:.5} → {:.5} p {:.4e} C* {:.3} ε_SJ {:?} {:.2e} p-steps ({:.2e} shear) {:.0} s",
            r.setting, r.seed, r.phi_j, r.phi_j_last, r.p_max, r.c_star_max, r.eps_sj,
            r.particle_steps, r.particle_steps_shear, r.seconds
        )
    })
    .map_err(Failure::Run)?;
    let summary = law::summarise(&runs);
    std::fs::create_dir_all(out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let w = |name: &str, bytes: &[u8]| {
        std::fs::write(out.join(name), bytes)
            .map_err(|e| Failure::Run(format!("{}: {e}", out.join(name).display())))
    };
    w(
        "rate_law.parquet",
        &law::table(&runs).to_parquet().map_err(failed)?,
    )?;
    let fig = law::figure(&summary);
    w(
        "accuracy-rate-law.svg",
        fig.svg().map_err(failed)?.as_bytes(),
    )?;
    w("accuracy-rate-law.png", &fig.png().map_err(failed)?)?;
    let best = law::cheapest(&summary);
    if json {
        let v = serde_json::json!({ "runs": runs, "summary": summary, "cheapest": best.map(|b| &b.setting) });
        println!("{}", serde_json::to_string(&v).map_err(failed)?);
        return Ok(());
    }
    let (head, rows) = law::summary_rows(&summary);
    print_rows(&head, &rows);
    match best {
        Some(b) => println!(
            "cheapest within φ_J ± {:e} (first and last cycle) and one seed spread in ε_SJ: {} at {:.3} of the reference's particle-steps",
            law::TOL_PHI_J, b.setting, b.cost_ratio
        ),
        None => println!("no law setting is within tolerance of the reference (see the verdicts)"),
    }
    println!(
        "wrote {}/rate_law.parquet, accuracy-rate-law.svg, accuracy-rate-law.png",
        out.display()
    );
    Ok(())
}

/// A summary as aligned columns: the first and the last (words) left-aligned, figures right.
fn print_rows(head: &[String], rows: &[Vec<String>]) {
    let width = |k: usize| {
        rows.iter()
            .map(|r| r[k].chars().count())
            .chain([head[k].chars().count()])
            .max()
            .unwrap_or(0)
    };
    let widths: Vec<usize> = (0..head.len()).map(width).collect();
    let line = |cells: &[String]| {
        let last = cells.len() - 1;
        let out: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(k, c)| {
                let pad = " ".repeat(widths[k].saturating_sub(c.chars().count()));
                if k == 0 || k == last {
                    format!("{c}{pad}")
                } else {
                    format!("{pad}{c}")
                }
            })
            .collect();
        println!("{}", out.join("  ").trim_end());
    };
    line(head);
    for r in rows {
        line(r);
    }
}

fn protocol(
    seeds: u64,
    cycles: u64,
    labels: &[String],
    reference_from: Option<&Path>,
    out: &Path,
    json: bool,
    store: &StoreArg,
) -> Result<(), Failure> {
    use memjam::bench::protocol as pr;
    seed_spread(seeds)?;
    if !(1..=pr::FULL_CYCLES).contains(&cycles) {
        return Err(Failure::Input(format!(
            "--cycles {cycles} must lie in 1..={} (the reference runs {})",
            pr::FULL_CYCLES,
            pr::FULL_CYCLES
        )));
    }
    let mut settings = pr::select(labels).map_err(Failure::Input)?;
    let mut runs = Vec::new();
    if let Some(f) = reference_from {
        let text = std::fs::read_to_string(f)
            .map_err(|e| Failure::Input(format!("--reference-from {}: {e}", f.display())))?;
        let rs = pr::reference_runs(&text, seeds)
            .map_err(|e| Failure::Input(format!("--reference-from {}: {e}", f.display())))?;
        eprintln!(
            "the reference's {} seeds from {} (not run again)",
            rs.len(),
            f.display()
        );
        runs.extend(rs);
        settings.retain(|s| !s.is_reference());
    }
    let st = store.open()?;
    let log = memjam::pipeline::events::EventLog::create(&st).map_err(failed)?;
    std::fs::create_dir_all(out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let w = |name: &str, bytes: &[u8]| {
        std::fs::write(out.join(name), bytes)
            .map_err(|e| Failure::Run(format!("{}: {e}", out.join(name).display())))
    };
    for s in &settings {
        let rs = pr::measure(s, seeds, cycles, &st, &log).map_err(Failure::Run)?;
        for r in &rs {
            eprintln!(
                "{:<72} seed {} φ_J c1 {:.5} c5 {:.5} c15 {:.5} ∞ {:.5} p {:.4e} ε_SJ {:?} ε_SJ,R {:.3} β_s {:.1} {:.3e} p-steps ({:.2e} shear) {:.0} s",
                r.setting, r.seed, r.phi_j, r.phi_j_c5, r.phi_j_last, r.phi_j_inf, r.p_max,
                r.eps_sj, r.eps_sj_r, r.beta_s, r.particle_steps, r.particle_steps_shear, r.seconds
            );
        }
        runs.extend(rs);
        // Written after every setting: a sweep cut short keeps what it measured.
        w(
            "protocol.parquet",
            &pr::table(&runs).to_parquet().map_err(failed)?,
        )?;
    }
    let summary = pr::summarise(&runs);
    let fig = pr::figure(&summary);
    w(
        "accuracy-protocol.svg",
        fig.svg().map_err(failed)?.as_bytes(),
    )?;
    w("accuracy-protocol.png", &fig.png().map_err(failed)?)?;
    let best = pr::winner(&summary);
    let text = {
        let v = serde_json::json!({
            "runs": runs,
            "summary": summary,
            "winner": best.map(|b| &b.setting),
            "winner_cost": best.map(|b| b.cost_ratio),
            "reference_from": reference_from.map(|f| f.display().to_string()),
            "cpu": memjam::bench::dem::cpu_model(),
        });
        serde_json::to_string(&v).map_err(failed)?
    };
    w("protocol.json", text.as_bytes())?;
    if json {
        println!("{text}");
        return Ok(());
    }
    let (head, rows) = pr::summary_rows(&summary);
    print_rows(&head, &rows);
    match best {
        Some(b) => println!(
            "winner (cheapest within tolerance): {} at {:.3} of the reference's particle-steps",
            b.setting, b.cost_ratio
        ),
        None => println!("no setting is within tolerance of the reference (see the verdicts)"),
    }
    println!(
        "wrote {}/protocol.parquet, protocol.json, accuracy-protocol.svg, accuracy-protocol.png",
        out.display()
    );
    Ok(())
}

fn accuracy(
    budget: f64,
    seeds: u64,
    knob: Option<&str>,
    out: &Path,
    tol: [f64; 4],
    json: bool,
    store: &StoreArg,
) -> Result<(), Failure> {
    use memjam::bench::accuracy;
    // Written so that NaN fails too.
    let positive = |x: f64| x > 0.0;
    if !positive(budget) || seeds == 0 || !tol.into_iter().all(positive) {
        return Err(Failure::Input(
            "--budget, --seeds and the tolerances must be positive".into(),
        ));
    }
    let st = store.open()?;
    let opts = accuracy::Options {
        budget_minutes: budget,
        seeds,
        throughput: 1.7e7,
        knob: knob.map(str::to_string),
    };
    let rows = accuracy::sweep(&st, &opts, &mut |o| {
        let s = &o.setting;
        match &o.skipped {
            Some(why) => eprintln!("skip {:<9} {:>8} ({why})", s.knob, s.value()),
            None => eprintln!(
                "{:<9} {:>8} n={:<5} seed={} φ_J={:.5} p={:.4e} C*={:.3} ε_SJ={:.3} {:.1} s",
                s.knob,
                s.value(),
                s.n,
                s.seed,
                o.phi_j,
                o.p_max,
                o.c_star_max,
                o.eps_sj,
                o.seconds
            ),
        }
    })
    .map_err(Failure::Run)?;
    std::fs::create_dir_all(out).map_err(|e| Failure::Run(format!("{}: {e}", out.display())))?;
    let t = accuracy::table(&rows);
    let w = |name: &str, bytes: &[u8]| {
        std::fs::write(out.join(name), bytes)
            .map_err(|e| Failure::Run(format!("{}: {e}", out.join(name).display())))
    };
    w("accuracy.parquet", &t.to_parquet().map_err(failed)?)?;
    let fig = accuracy::figure(&rows);
    w("accuracy.svg", fig.svg().map_err(failed)?.as_bytes())?;
    w("accuracy.png", &fig.png().map_err(failed)?)?;
    let cheapest = accuracy::cheapest(&rows, tol);
    let spread = accuracy::seed_spread(&rows);
    if json {
        let v = serde_json::json!({ "runs": rows, "cheapest": cheapest, "seed_spread": spread });
        println!("{}", serde_json::to_string(&v).map_err(failed)?);
        return Ok(());
    }
    println!(
        "{:<9} {:>8} {:>5} {:>4} {:>9} {:>10} {:>7} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "knob",
        "value",
        "n",
        "seed",
        "φ_J",
        "p(φmax)",
        "C*",
        "ε_SJ",
        "seconds",
        "p-steps",
        "|Δφ_J|",
        "|Δp|/p",
        "|ΔC*|",
        "|Δε_SJ|"
    );
    for o in &rows {
        let s = &o.setting;
        if let Some(why) = &o.skipped {
            println!(
                "{:<9} {:>8} {:>5} {:>4} skipped: {why}",
                s.knob,
                s.value(),
                s.n,
                s.seed
            );
            continue;
        }
        println!(
            "{:<9} {:>8} {:>5} {:>4} {:>9.5} {:>10.4e} {:>7.3} {:>6.3} {:>9.1} {:>9.2e} {:>9.1e} {:>9.1e} {:>9.1e} {:>9.1e} {}",
            s.knob, s.value(), s.n, s.seed, o.phi_j, o.p_max, o.c_star_max, o.eps_sj, o.seconds, o.particle_steps, o.err_phi_j, o.err_p, o.err_c_star, o.err_eps_sj, o.note
        );
    }
    println!();
    for s in &spread {
        println!(
            "seed spread at N = {}: φ_J {:.2e} ({} seeds), ε_SJ {:.2e} ({} seeds that jammed; mean {:.3})",
            s.n, s.sd[0], s.seeds[0], s.sd[3], s.seeds[3], s.mean[3]
        );
    }
    for l in &cheapest {
        println!("{l}");
    }
    println!(
        "wrote {}/accuracy.parquet, accuracy.svg, accuracy.png",
        out.display()
    );
    Ok(())
}

fn criteria(pipeline: &Path, json: bool, store: &StoreArg) -> Result<(), Failure> {
    use memjam::bench::criteria::{compare, gather};
    let plan = super::common::load_plan(pipeline)?;
    let st = store.open()?;
    let (loadings, phi_c, c0) = gather(&plan, &st).map_err(Failure::Run)?;
    let r = compare(&loadings, phi_c, c0);
    if json {
        let v = serde_json::json!({ "phi_c": phi_c, "c0": c0, "loadings": loadings.len(), "criteria": r });
        println!("{}", serde_json::to_string_pretty(&v).map_err(failed)?);
        return Ok(());
    }
    println!(
        "{} first loadings, φ_c = {phi_c:.5} (the fit's), C₀ = {c0}; eq:scalejamming per reading:",
        loadings.len()
    );
    println!(
        "{:<48} {:>9} {:>16} {:>14} {:>11} {:>8}",
        "reading", "jammed", "ε⁰", "α", "ln scatter", "seed cv"
    );
    for c in &r {
        println!(
            "{:<48} {:>4}/{:<4} {:>8.4}±{:<7.4} {:>6.3}±{:<7.3} {:>11.3} {:>8.3} {}",
            c.criterion,
            c.jammed,
            c.states,
            c.eps0,
            c.eps0_se,
            c.alpha,
            c.alpha_se,
            c.log_scatter,
            c.seed_cv,
            c.note
        );
    }
    Ok(())
}
