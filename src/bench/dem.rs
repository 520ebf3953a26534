//! `memjam bench dem`: engine throughput on a jammed packing at fixed volume.

use serde::Serialize;
use std::time::Instant;

use crate::dem::drive::{Profile, Sampler};
use crate::dem::init::{random_gas, GasSpec};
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
}

#[derive(Clone, Debug, Serialize)]
pub struct DemBenchResult {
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

/// Prepares a jammed packing at `phi` (untimed), then times `steps` steps at fixed volume.
pub fn run(b: &DemBench) -> Result<DemBenchResult, EngineError> {
    let t0 = Instant::now();
    let mut e = prepare_packing(b)?;
    let prepare_seconds = t0.elapsed().as_secs_f64();

    e.timers = Default::default();
    let builds0 = e.neighbor_builds();
    let l = e.state().pbox.l;
    let t1 = Instant::now();
    for _ in 0..b.steps {
        e.step_to(l)?;
    }
    let seconds = t1.elapsed().as_secs_f64();
    let contacts = e.contacts()?.len();
    Ok(DemBenchResult {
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
