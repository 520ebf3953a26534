//! The throughput `plan` divides work by: measured once per CPU model, instruction-set tier,
//! engine code and contact law, then read from a small cache file.
//!
//! A contact law with friction or Hertz's force costs more than the paper's linear
//! frictionless contact per particle-step (its pair pass carries springs and torques, or a
//! square root), so each law a plan meets is measured on its own, with the scene's material;
//! the frictionless figure keeps the key it always had.
//!
//! The measurement is `bench dem`'s at N = 1000, φ = 0.66, one thread (a jammed packing at
//! fixed volume, three timed bursts of 1000 steps, their median), on a packing compressed ten
//! times faster than the bench's but relaxed as long (an agitated packing rebuilds its list
//! more often: after 2000 steps of relaxation it ran at 0.4 of the bench's figure).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::dem::cpu_model;
use crate::dem::drive::Sampler;
use crate::dem::init::{random_gas, GasSpec};
use crate::dem::law::Profile;
use crate::dem::{Engine, EngineConfig};
use crate::material::Material;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Calibration {
    /// Particle-steps per second on one core.
    pub per_core: f64,
    pub cpu: String,
    pub isa: String,
    /// Seconds since the epoch when it was measured.
    pub measured_at: u64,
}

/// Where the cache lives: `$MEMJAM_CACHE_DIR`, else `$XDG_CACHE_HOME/memjam`, else
/// `~/.cache/memjam`; none when no variable names a place (then every plan measures).
pub fn cache_dir() -> Option<PathBuf> {
    let var = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    var("MEMJAM_CACHE_DIR")
        .or_else(|| var("XDG_CACHE_HOME").map(|d| d.join("memjam")))
        .or_else(|| var("HOME").map(|d| d.join(".cache").join("memjam")))
}

/// The contact laws a calibration tells apart (the pair pass each runs).
pub fn law_of(m: &Material) -> &'static str {
    match (m.normal.is_hooke(), m.friction.is_some()) {
        (true, false) => "hooke",
        (true, true) => "hooke+friction",
        (false, false) => "hertz",
        (false, true) => "hertz+friction",
    }
}

/// What a calibration of `law` is valid for: [`cache_key`], and the law beyond Hooke's.
pub fn cache_key_of(law: &str) -> String {
    if law == "hooke" {
        cache_key()
    } else {
        format!("{} | {law}", cache_key())
    }
}

/// What a calibration is valid for: the CPU, the tier the engine picks, this engine's code.
pub fn cache_key() -> String {
    format!(
        "{} | {} | engine {}",
        cpu_model(),
        crate::dem::kernels::Isa::best().name(),
        &crate::stages::code_hash("prepare")[..16]
    )
}

/// Measures the per-core throughput (about 2 s: a preparation and 3000 steps, timed by the
/// thread's CPU time).
pub fn measure() -> Result<Calibration, String> {
    measure_with(&Material::default())
}

/// [`measure`] with another material (its contact law's throughput).
pub fn measure_with(material: &Material) -> Result<Calibration, String> {
    const N: usize = 1000;
    const PHI: f64 = 0.66;
    const STEPS: u64 = 1000;
    let material = material.clone();
    // Fast to φ, then as calm as the bench's packing (20 000 steps of relaxation).
    let gas = random_gas(
        &material,
        &GasSpec {
            n: N,
            phi: 0.3,
            seed: 1,
            v0: 0.01,
        },
    )
    .map_err(|x| x.to_string())?;
    let mut e = Engine::new(gas, EngineConfig::default()).map_err(|x| x.to_string())?;
    let rate = 1e-2 / material.contact_time();
    e.isotropic_to(PHI, rate, Profile::Cosine, &mut Sampler::none())
        .and_then(|_| e.relax(f64::MIN_POSITIVE, 20_000, 10_000, &mut Sampler::none()))
        .map_err(|x| x.to_string())?;
    let l = e.state().pbox.l;
    let mut times = Vec::new();
    for _ in 0..3 {
        let t = thread_cpu_seconds();
        e.steps_at(l, STEPS).map_err(|x| x.to_string())?;
        times.push(thread_cpu_seconds() - t);
    }
    times.sort_by(f64::total_cmp);
    Ok(Calibration {
        per_core: (N as f64 * STEPS as f64) / times[1],
        cpu: cpu_model(),
        isa: e.isa().name().to_string(),
        measured_at: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    })
}

/// The calling thread's CPU time (N = 1000 steps on the calling thread alone): a busy machine
/// stretches a measurement's wall time, not the time the thread spends on a core, so a plan
/// made while other work runs still prices the host as it is when idle.
fn thread_cpu_seconds() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec, which `ts` is.
        if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    START
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_secs_f64()
}

/// Where a throughput came from, for the plan's line.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    Cached(PathBuf),
    Measured(Option<PathBuf>),
}

/// The cached calibration for this host, or a new measurement (stored when there is a cache
/// folder; a damaged or foreign cache file is measured over, never trusted).
/// `again`: measure even when a calibration is cached, and replace it (one taken while the
/// machine was busy is as slow as the machine was).
pub fn throughput(dir: Option<&Path>, again: bool) -> Result<(Calibration, Source), String> {
    throughput_with(dir, again, "hooke", &measure)
}

/// [`throughput`] of `material`'s contact law (measured with that material the first time).
pub fn throughput_of(
    dir: Option<&Path>,
    again: bool,
    material: &Material,
) -> Result<(Calibration, Source), String> {
    throughput_with(dir, again, law_of(material), &|| measure_with(material))
}

fn throughput_with(
    dir: Option<&Path>,
    again: bool,
    law: &str,
    measure: &dyn Fn() -> Result<Calibration, String>,
) -> Result<(Calibration, Source), String> {
    let key = cache_key_of(law);
    let file = dir.map(|d| d.join("throughput.json"));
    let mut known: BTreeMap<String, Calibration> = file
        .as_ref()
        .and_then(|f| std::fs::read_to_string(f).ok())
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    if let (Some(c), Some(f), false) = (known.get(&key), &file, again) {
        if c.per_core.is_finite() && c.per_core > 0.0 {
            return Ok((c.clone(), Source::Cached(f.clone())));
        }
    }
    let c = measure()?;
    let Some(f) = file else {
        return Ok((c, Source::Measured(None)));
    };
    known.insert(key, c.clone());
    // Written aside and renamed: a concurrent plan never reads half a file. A cache that
    // cannot be written only costs the next plan another measurement.
    let stored = (|| -> std::io::Result<()> {
        std::fs::create_dir_all(f.parent().unwrap_or(Path::new(".")))?;
        let tmp = f.with_extension(format!("tmp{}", std::process::id()));
        std::fs::write(&tmp, serde_json::to_string_pretty(&known)?)?;
        std::fs::rename(&tmp, &f)
    })();
    Ok((c, Source::Measured(stored.ok().map(|_| f))))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    #[test]
    fn a_calibration_is_measured_once_then_read_and_a_damaged_cache_is_measured_over() {
        let dir = std::env::temp_dir().join(format!("memjam-calib-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let calls = Cell::new(0);
        let fake = || {
            calls.set(calls.get() + 1);
            Ok(Calibration {
                per_core: 1.5e7 + calls.get() as f64,
                cpu: "test".into(),
                isa: "scalar".into(),
                measured_at: 0,
            })
        };
        let file = dir.join("throughput.json");
        let (first, how) = throughput_with(Some(&dir), false, "hooke", &fake).unwrap();
        assert_eq!(how, Source::Measured(Some(file.clone())));
        let (again, how) = throughput_with(Some(&dir), false, "hooke", &fake).unwrap();
        assert_eq!(
            (again, how, calls.get()),
            (first, Source::Cached(file.clone()), 1)
        );
        std::fs::write(&file, "{ not json").unwrap();
        let (_, how) = throughput_with(Some(&dir), false, "hooke", &fake).unwrap();
        assert_eq!(
            (how, calls.get()),
            (Source::Measured(Some(file.clone())), 2)
        );
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains(&cache_key()), "{text}");
        // Asked to measure again: measured, and the cache holds the new figure.
        let (newer, how) = throughput_with(Some(&dir), true, "hooke", &fake).unwrap();
        assert_eq!(
            (how, calls.get()),
            (Source::Measured(Some(file.clone())), 3)
        );
        assert_eq!(
            throughput_with(Some(&dir), false, "hooke", &fake)
                .unwrap()
                .0,
            newer
        );
        // Another law has its own entry beside it; the frictionless one stays.
        let (_, how) = throughput_with(Some(&dir), false, "hooke+friction", &fake).unwrap();
        assert_eq!(
            (how, calls.get()),
            (Source::Measured(Some(file.clone())), 4)
        );
        assert_eq!(
            throughput_with(Some(&dir), false, "hooke", &fake)
                .unwrap()
                .0,
            newer
        );
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains(&cache_key_of("hooke+friction")), "{text}");
        // No cache folder: measured every time.
        let (_, how) = throughput_with(None, false, "hooke", &fake).unwrap();
        assert_eq!((how, calls.get()), (Source::Measured(None), 5));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_measurement_is_a_positive_throughput_of_this_host() {
        let c = measure().unwrap();
        assert!(c.per_core.is_finite() && c.per_core > 1e5, "{c:?}");
        assert_eq!(c.cpu, cpu_model());
    }
}
