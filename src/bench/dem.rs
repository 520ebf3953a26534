//! `memjam bench dem`: engine throughput on a jammed packing at fixed volume.

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::dem::drive::Sampler;
use crate::dem::init::{random_gas, GasSpec};
use crate::dem::law::Profile;
use crate::dem::{Engine, EngineConfig, EngineError};
use crate::material::Material;

#[derive(Clone, Debug)]
pub struct DemBench {
    pub n: usize,
    pub phi: f64,
    pub steps: u64,
    pub seed: u64,
    pub material: Material,
    pub config: EngineConfig,
    /// Peak per-axis strain rate of the (untimed) preparation, in units of 1/t_c.
    pub prep_rate_tc: f64,
    /// Where prepared packings are kept between runs (profiling repeats the timed part
    /// only). The file name hashes everything the preparation depends on, this build's
    /// engine code included.
    pub cache: Option<PathBuf>,
    /// The timed steps' instruction set (default: the best this CPU runs); the preparation
    /// always runs on the default, so every tier times the same packing.
    pub isa: Option<crate::dem::kernels::Isa>,
}

#[derive(Clone, Debug, Serialize)]
pub struct DemBenchResult {
    /// The host's CPU and the tier the timed steps ran on.
    pub cpu: String,
    pub isa: &'static str,
    pub n: usize,
    pub phi: f64,
    pub steps: u64,
    pub threads: usize,
    pub seconds: f64,
    pub particle_steps_per_s: f64,
    pub forces_s: f64,
    pub pair_pass_s: f64,
    pub neighbor_s: f64,
    pub integration_s: f64,
    pub neighbor_builds: u64,
    pub contacts_per_particle: f64,
    pub list_per_particle: f64,
    pub prepare_seconds: f64,
    pub state_hash: String,
}

/// A jammed packing at `b.phi` (gas at 0.3, isotropic compression, relaxation; untimed).
pub fn prepare_packing(b: &DemBench) -> Result<Engine, EngineError> {
    let gas = random_gas(
        &b.material,
        &GasSpec {
            n: b.n,
            phi: 0.3_f64.min(b.phi),
            seed: b.seed,
            v0: 0.01,
        },
    )?;
    let mut e = Engine::new(gas, b.config.clone())?;
    // Fast through the gas, ten times slower across jamming, so that the timed steps see a
    // packing as calm as the study's quasi-static ones rather than a violently quenched one.
    let rate = b.prep_rate_tc / b.material.contact_time();
    let phi_gas = b.phi.min(0.6);
    e.isotropic_to(phi_gas, rate, Profile::Cosine, &mut Sampler::none())?;
    if b.phi > phi_gas {
        e.isotropic_to(b.phi, 0.1 * rate, Profile::Cosine, &mut Sampler::none())?;
    }
    // About two background-damping times m/γ_b of a mean particle: rattlers calm down.
    e.relax(f64::MIN_POSITIVE, 20_000, 10_000, &mut Sampler::none())?;
    Ok(e)
}

fn cache_file(b: &DemBench, dir: &Path) -> PathBuf {
    let what = format!(
        "{} {:e} {} {:?} {:?} {:e} {}",
        b.n,
        b.phi,
        b.seed,
        b.material,
        b.config,
        b.prep_rate_tc,
        crate::stages::code_hash("prepare")
    );
    dir.join(format!(
        "bench-dem-{}.json",
        &blake3::hash(what.as_bytes()).to_hex()[..16]
    ))
}

/// The prepared packing, from the cache when it holds one (a damaged file is prepared
/// again and replaced, with a warning).
pub fn prepared(b: &DemBench) -> Result<Engine, EngineError> {
    let Some(dir) = &b.cache else {
        return prepare_packing(b);
    };
    let file = cache_file(b, dir);
    if let Ok(text) = std::fs::read_to_string(&file) {
        match serde_json::from_str(&text) {
            Ok(state) => return Engine::new(state, b.config.clone()),
            Err(e) => eprintln!("{}: {e}; preparing again", file.display()),
        }
    }
    let e = prepare_packing(b)?;
    let text = serde_json::to_string(e.state()).map_err(|x| EngineError::Input(x.to_string()))?;
    // Written aside and renamed: a concurrent or interrupted run never sees half a file.
    let tmp = file.with_extension(format!("tmp{}", std::process::id()));
    let io = |x: std::io::Error| EngineError::Input(format!("{}: {x}", file.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, &file).map_err(io)?;
    Ok(e)
}

/// Prepares a jammed packing at `phi` (untimed), then times `steps` steps at fixed volume.
pub fn run(b: &DemBench) -> Result<DemBenchResult, EngineError> {
    let t0 = Instant::now();
    let e = prepared(b)?;
    time_steps(b, e, t0.elapsed().as_secs_f64())
}

/// Times `b.steps` steps of the prepared engine `e` at fixed volume.
pub fn time_steps(
    b: &DemBench,
    mut e: Engine,
    prepare_seconds: f64,
) -> Result<DemBenchResult, EngineError> {
    if let Some(isa) = b.isa {
        if !isa.detected() {
            let runs: Vec<&str> = crate::dem::kernels::Isa::available()
                .iter()
                .map(|i| i.name())
                .collect();
            return Err(EngineError::Input(format!(
                "--isa {}: this CPU ({}) runs {}",
                isa.name(),
                cpu_model(),
                runs.join(", ")
            )));
        }
        e.set_isa(isa);
    }

    e.timers = Default::default();
    let builds0 = e.neighbor_builds();
    let l = e.state().pbox.l;
    let t1 = Instant::now();
    e.steps_at(l, b.steps)?;
    let seconds = t1.elapsed().as_secs_f64();
    let contacts = e.contacts()?.len();
    Ok(DemBenchResult {
        cpu: cpu_model(),
        isa: e.isa().name(),
        n: b.n,
        phi: e.state().volume_fraction(),
        steps: b.steps,
        threads: rayon::current_num_threads(),
        seconds,
        particle_steps_per_s: (b.n as f64 * b.steps as f64) / seconds,
        forces_s: e.timers.forces.as_secs_f64(),
        pair_pass_s: e.timers.pairs.as_secs_f64(),
        neighbor_s: e.timers.neighbor.as_secs_f64(),
        integration_s: e.timers.integration.as_secs_f64(),
        neighbor_builds: e.neighbor_builds() - builds0,
        contacts_per_particle: 2.0 * contacts as f64 / b.n as f64,
        list_per_particle: e.neighbor_list_mean(),
        prepare_seconds,
        state_hash: e.state().hash(),
    })
}

/// The host's CPU model (`/proc/cpuinfo`'s first "model name"), written next to every timing:
/// machines differ, and a figure without its CPU cannot be compared.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}
