//! The `memjam` command line: parse, call the library, print.

use clap::{Args, Parser, Subcommand};
use std::process::ExitCode;

use memjam::bench::dem::{run as run_dem_bench, DemBench};
use memjam::dem::EngineConfig;
use memjam::material::{Derived, Material};

#[derive(Parser)]
#[command(
    name = "memjam",
    version,
    about = "Memory of jamming: the paper's study, reproducible"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Measured benchmarks.
    Bench {
        #[command(subcommand)]
        which: BenchCmd,
    },
    /// The material's derived quantities (radii, masses, t_c, dt, restitution).
    Material {
        #[command(flatten)]
        mat: MaterialArgs,
        /// One JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Engine throughput on a jammed packing at fixed volume.
    Dem {
        #[arg(long, default_value_t = 9261)]
        n: usize,
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Verlet skin in units of ⟨r⟩.
        #[arg(long, default_value_t = EngineConfig::default().skin)]
        skin: f64,
        /// Peak strain rate of the untimed preparation, ε̇·t_c.
        #[arg(long, default_value_t = 1e-3)]
        prep_rate: f64,
        #[command(flatten)]
        mat: MaterialArgs,
        #[arg(long)]
        json: bool,
    },
    /// Cost of each observable relative to one engine step, on a jammed packing.
    Observables {
        #[arg(long, default_value_t = 9261)]
        n: usize,
        #[arg(long, default_value_t = 0.66)]
        phi: f64,
        /// Engine steps timed for the reference step cost.
        #[arg(long, default_value_t = 500)]
        steps: u64,
        /// Repetitions of each measurement (the median is reported).
        #[arg(long, default_value_t = 11)]
        reps: usize,
        #[arg(long)]
        threads: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct MaterialArgs {
    /// Contact stiffness k [kg/s²].
    #[arg(long, default_value_t = Material::default().k)]
    k: f64,
    /// Contact viscosity γ [kg/s].
    #[arg(long, default_value_t = Material::default().gamma)]
    gamma: f64,
    /// Background damping γ_b [kg/s].
    #[arg(long, default_value_t = Material::default().gamma_b)]
    gamma_b: f64,
    /// Density ρ [kg/m³].
    #[arg(long, default_value_t = Material::default().rho)]
    rho: f64,
    /// Mean radius ⟨r⟩ [m].
    #[arg(long, default_value_t = Material::default().r_mean)]
    r_mean: f64,
    /// Polydispersity w = r_max/r_min.
    #[arg(long, default_value_t = Material::default().w)]
    w: f64,
    /// Time step dt/t_c.
    #[arg(long, default_value_t = Material::default().dt_over_tc)]
    dt_over_tc: f64,
}

impl MaterialArgs {
    fn material(&self) -> Result<Material, String> {
        let m = Material {
            k: self.k,
            gamma: self.gamma,
            gamma_b: self.gamma_b,
            rho: self.rho,
            r_mean: self.r_mean,
            w: self.w,
            dt_over_tc: self.dt_over_tc,
        };
        m.validate().map_err(|e| e.to_string())?;
        Ok(m)
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("memjam: {msg}");
            ExitCode::from(2)
        }
    }
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| e.to_string())
}

fn check_bench_phi(phi: f64) -> Result<(), String> {
    if phi > 0.3 && phi < 1.0 {
        Ok(())
    } else {
        Err(format!(
            "--phi {phi}: the benchmark packing needs 0.3 < φ < 1"
        ))
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.cmd {
        Cmd::Bench {
            which:
                BenchCmd::Observables {
                    n,
                    phi,
                    steps,
                    reps,
                    threads,
                    seed,
                    json,
                },
        } => {
            check_bench_phi(phi)?;
            let b = DemBench {
                n,
                phi,
                steps,
                seed,
                material: Material::default(),
                config: EngineConfig::default(),
                prep_rate_tc: 1e-3,
            };
            let r = thread_pool(threads)?
                .install(|| memjam::bench::observables::run(&b, reps))
                .map_err(|e| e.to_string())?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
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
            }
            Ok(())
        }
        Cmd::Material { mat, json } => {
            let d = Derived::of(&mat.material()?);
            if json {
                println!("{}", serde_json::to_string(&d).map_err(|e| e.to_string())?);
            } else {
                println!("r_min                      {:.6e} m", d.r_min);
                println!("r_max                      {:.6e} m", d.r_max);
                println!("m_min                      {:.6e} kg", d.m_min);
                println!("m_max                      {:.6e} kg", d.m_max);
                println!("t_c (smallest pair)        {:.6e} s", d.t_c);
                println!("dt (= {:.4} t_c)         {:.6e} s", d.dt_over_tc, d.dt);
                println!("stability limit 2/ω        {:.6e} s", d.stability_limit_dt);
                println!(
                    "restitution (smallest)     {:.6}",
                    d.restitution_smallest_pair
                );
            }
            Ok(())
        }
        Cmd::Bench {
            which:
                BenchCmd::Dem {
                    n,
                    phi,
                    steps,
                    threads,
                    seed,
                    skin,
                    prep_rate,
                    mat,
                    json,
                },
        } => {
            let b = DemBench {
                n,
                phi,
                steps,
                seed,
                material: mat.material()?,
                config: EngineConfig {
                    skin,
                    ..EngineConfig::default()
                },
                prep_rate_tc: prep_rate,
            };
            if !(phi > 0.3 && phi < 1.0) {
                return Err(format!(
                    "--phi {phi}: the benchmark packing needs 0.3 < φ < 1"
                ));
            }
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads.unwrap_or(0))
                .build()
                .map_err(|e| e.to_string())?;
            let r = pool
                .install(|| run_dem_bench(&b))
                .map_err(|e| e.to_string())?;
            if json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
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
            }
            Ok(())
        }
    }
}
