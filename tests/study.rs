//! The study's DEM stages on the smoke scene: physics sanity, determinism, resume after a
//! kill, and that a scene runs only what its targets need.

use std::fs;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use memjam::dem::State;
mod common;

use common::{
    events, kill_after_checkpoints, object_diff, objects, smoke, smoke_reference, Scratch,
};
use memjam::pipeline::events::{Event, EventKind};
use memjam::pipeline::store::Store;
use memjam::pipeline::table::Table;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

fn scratch(name: &str) -> Scratch {
    common::scratch("study", name)
}

fn run(pipeline: &Path, store: &Path, extra: &[&str]) -> Output {
    common::run(BIN, pipeline, store, extra)
}

fn table(files: &[(String, Vec<u8>)], name: &str) -> Table {
    let file = format!("{name}.parquet");
    let (_, b) = files
        .iter()
        .find(|(n, _)| *n == file)
        .unwrap_or_else(|| panic!("no {file}"));
    Table::from_parquet(b).unwrap()
}

#[test]
fn smoke_scene_end_to_end_physics() {
    let objs = objects(&smoke_reference());
    let mut seen = std::collections::BTreeMap::new();
    for (_, kind, files) in &objs {
        *seen.entry(kind.as_str()).or_insert(0) += 1;
        // Issue 33: an analysis, fit or model table says what each column holds (the DEM
        // stages' tables are described where they are written).
        let dem = ["prepare", "overcompress", "relax", "shear"].contains(&kind.as_str());
        for (name, bytes) in files
            .iter()
            .filter(|(n, _)| !dem && n.ends_with(".parquet"))
        {
            let t = Table::from_parquet(bytes).unwrap();
            let bare: Vec<&str> = t
                .columns
                .iter()
                .filter(|c| c.description.is_empty())
                .map(|c| c.name.as_str())
                .collect();
            assert!(
                bare.is_empty(),
                "{kind} {name}: no description for {bare:?}"
            );
        }
        match kind.as_str() {
            "overcompress" => {
                let t = table(files, "series");
                let (phi, p, cs) = (
                    t.get_f64("phi").unwrap(),
                    t.get_f64("p").unwrap(),
                    t.get_f64("c_star").unwrap(),
                );
                let top = (0..phi.len())
                    .max_by(|&a, &b| phi[a].total_cmp(&phi[b]))
                    .unwrap();
                assert!(p[top] > 1e-3, "p = {} at φ_max", p[top]);
                let last = phi.len() - 1;
                assert!(
                    (phi[last] - 0.64).abs() < 1e-12,
                    "back at φ_t: {}",
                    phi[last]
                );
                assert!(p[last] < 1e-6, "p = {} back at φ_t", p[last]);
                // At this scene's rate the collisional pressure of a still-agitated packing
                // near jamming reaches ~1.5e-3 with C* just below 6 (measured): "clearly
                // positive" is twice that.
                for k in 0..phi.len() {
                    if p[k] > 3e-3 {
                        assert!(
                            cs[k] >= 6.0,
                            "C* = {} at p = {} (φ = {})",
                            cs[k],
                            p[k],
                            phi[k]
                        );
                    }
                }
                // Dense sampling where p → 0 on unloading.
                let branch = t.get_i64("branch").unwrap();
                let small = (0..phi.len())
                    .filter(|&k| branch[k] == -1 && p[k] > 0.0 && p[k] < 5e-3)
                    .count();
                assert!(
                    small >= 30,
                    "only {small} samples with 0 < p < 5e-3 on unloading"
                );
                let saved = table(files, "states");
                for (k, want) in saved.get_f64("phi_requested").unwrap().iter().enumerate() {
                    let (_, b) = files
                        .iter()
                        .find(|(n, _)| *n == format!("state_{k}.json"))
                        .unwrap();
                    let s: State = serde_json::from_slice(b).unwrap();
                    assert!(
                        (s.volume_fraction() / want - 1.0).abs() < 1e-12,
                        "saved state at {want}: {}",
                        s.volume_fraction()
                    );
                }
            }
            "shear" => {
                let t = table(files, "series");
                let phi = t.get_f64("phi").unwrap();
                let spread = phi.iter().cloned().fold(f64::MIN, f64::max)
                    - phi.iter().cloned().fold(f64::MAX, f64::min);
                assert!(
                    spread < 1e-12 * phi[0],
                    "φ drifts by {spread:e} under isochoric shear"
                );
                let eps = t.get_f64("eps_d").unwrap();
                assert!((eps.iter().cloned().fold(f64::MIN, f64::max) - 0.15).abs() < 1e-12);
                assert!((eps.iter().cloned().fold(f64::MAX, f64::min) + 0.15).abs() < 1e-12);
                assert!(
                    t.column("xi_x").is_ok() && t.column("class").is_ok(),
                    "percolation recorded"
                );
                assert_eq!(
                    table(files, "saturation").rows(),
                    4,
                    "two cycles, two half cycles each"
                );
            }
            "analyse.iso" => {
                // φ_J of every unloading branch, from our own fit, between φ_t and φ_max.
                let t = table(files, "phi_j");
                assert_eq!(t.rows(), 3, "one row per cycle");
                assert!(t.get_bool("converged").unwrap().iter().all(|&c| c), "{t:?}");
                for (k, &pj) in t.get_f64("phi_j").unwrap().iter().enumerate() {
                    let se = t.get_f64("phi_j_se").unwrap()[k];
                    assert!(
                        pj > 0.64 && pj < 0.72 && se > 0.0 && se < 1e-3,
                        "φ_J = {pj} ± {se}"
                    );
                    assert!(t.get_f64("p0").unwrap()[k] > 0.0);
                }
            }
            "relax" => {
                // The table says what the summary says: whether the state is calm, and how
                // many steps the relaxation took.
                let t = table(files, "series");
                let (_, summary) = files.iter().find(|(n, _)| n == "summary.json").unwrap();
                let v: serde_json::Value = serde_json::from_slice(summary).unwrap();
                assert_eq!(
                    t.get_bool("converged").unwrap(),
                    [v["converged"].as_bool().unwrap()]
                );
                assert_eq!(
                    t.get_u64("relax_steps").unwrap(),
                    [v["steps"].as_u64().unwrap()]
                );
            }
            _ => {}
        }
    }
    assert_eq!(seen.get("analyse.iso"), Some(&2));
    assert_eq!(seen.get("prepare"), Some(&1));
    assert_eq!(seen.get("overcompress"), Some(&2));
    assert_eq!(seen.get("relax"), Some(&3));
    assert_eq!(seen.get("shear"), Some(&3));
    assert_eq!(seen.get("analyse.shear"), Some(&3));
    assert_eq!(seen.get("fit"), Some(&1));
}

#[test]
fn every_output_byte_is_the_same_on_one_and_two_threads() {
    // --jobs 1: each stage gets both cores; --jobs 2 (the reference): two stages side by side,
    // one core each.
    let a = scratch("det-a");
    run(&smoke(), &a, &["--jobs", "1"]);
    let (oa, ob) = (objects(&a), objects(&smoke_reference()));
    assert_eq!(oa.len(), 20);
    assert_eq!(oa, ob, "same keys and same bytes");
}

#[test]
fn a_killed_shear_stage_resumes_from_its_checkpoint_to_the_same_bytes() {
    let store = scratch("kill");
    let clean = smoke_reference();
    // Checkpoint often, kill the run once a shear stage has checkpointed twice.
    let mut child = Command::new(BIN)
        .args(["run"])
        .arg(smoke())
        .arg("--store")
        .arg(&store)
        .env("MEMJAM_CHECKPOINT_SECS", "0.2")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    kill_after_checkpoints(
        &mut child,
        &store,
        |s| s.starts_with("shear@"),
        2,
        Duration::from_secs(1800),
    );
    let before = events(&store);
    run(&smoke(), &store, &[]);
    let after: Vec<Event> = events(&store).into_iter().skip(before.len()).collect();
    let resumed: Vec<&Event> = after
        .iter()
        .filter(|e| e.event == EventKind::Started && e.resumed == Some(true))
        .collect();
    assert!(
        resumed.iter().any(|e| e.stage.starts_with("shear@")),
        "a shear stage resumed from its checkpoint: {:?}",
        resumed.iter().map(|e| &e.stage).collect::<Vec<_>>()
    );
    let diff = object_diff(&objects(&store), &objects(&clean));
    assert!(
        diff.is_empty(),
        "resumed run ends with other bytes: {diff:?}"
    );
}

#[test]
fn a_scene_runs_only_what_its_targets_need() {
    let store = scratch("skip");
    // Isotropic targets only: no relax or shear stage runs.
    let o = run(&smoke(), &store, &["--target", "isotropic"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("ran 3, cached 0"), "{out}");
    let ev = events(&store);
    assert!(ev
        .iter()
        .all(|e| !e.stage.starts_with("shear@") && !e.stage.starts_with("relax@")));
    // Without percolation the shear series has no percolation columns.
    let dir = scratch("skip-files");
    let text = fs::read_to_string(smoke()).unwrap();
    let no_perc = dir.join("smoke.toml");
    fs::write(
        &no_perc,
        text.replace("percolation = true", "percolation = false"),
    )
    .unwrap();
    run(&no_perc, &store, &[]);
    for (_, kind, files) in objects(&store) {
        if kind == "shear" {
            assert!(table(&files, "series").column("xi_x").is_err());
        }
    }
    // Editing the shear parameters leaves prepare and overcompress untouched.
    let edited = dir.join("edited.toml");
    fs::write(
        &edited,
        text.replace("shear_amplitude = 0.15", "shear_amplitude = 0.12"),
    )
    .unwrap();
    let n = events(&store).len();
    run(&edited, &store, &[]);
    let new: Vec<Event> = events(&store).into_iter().skip(n).collect();
    let finished: Vec<&str> = new
        .iter()
        .filter(|e| e.event == EventKind::Finished)
        .map(|e| e.stage.as_str())
        .collect();
    // The shear stages, their analyses, the fit, the models and the figures; nothing
    // upstream.
    assert!(
        finished.iter().all(|s| s.starts_with("shear@")
            || s.starts_with("analyse@s1@0.8@")
            || *s == "fit"
            || s.starts_with("predict")
            || *s == "extract"
            || *s == "report"),
        "{finished:?}"
    );
    assert_eq!(
        finished.iter().filter(|s| s.starts_with("shear@")).count(),
        3
    );
    for e in &new {
        if e.stage.starts_with("prepare@")
            || e.stage.starts_with("comp@")
            || e.stage.starts_with("relax@")
        {
            assert!(
                matches!(e.event, EventKind::Planned | EventKind::CacheHit),
                "{e:?}"
            );
        }
    }
}

#[test]
fn killing_the_quick_scenes_longest_isotropic_stage_midway_resumes_to_the_same_bytes() {
    // comp@s1@0.82: ten cycles to φ_max = 0.82 at N = 1000, about a minute of DEM.
    let quick = Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/quick.toml");
    let target = ["--target", "comp@s1@0.82", "--jobs", "2"];
    let store = scratch("quick-kill");
    let clean = scratch("quick-clean");
    let mut killed = Command::new(BIN)
        .arg("run")
        .arg(&quick)
        .arg("--store")
        .arg(&store)
        .args(target)
        .env("MEMJAM_CHECKPOINT_SECS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // The reference runs at the same time, on the other core.
    let reference = std::thread::spawn({
        let (quick, clean) = (quick.clone(), clean.to_path_buf());
        move || run(&quick, &clean, &target)
    });
    let t0 = Instant::now();
    let halfway = loop {
        let ck: Vec<Event> = events(&store)
            .into_iter()
            .filter(|e| e.event == EventKind::Checkpoint && e.stage == "comp@s1@0.82")
            .collect();
        if let Some(e) = ck.iter().find(|e| e.progress.is_some_and(|p| p.0 >= 10)) {
            break e.progress.unwrap().0;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "no checkpoint halfway"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    killed.kill().unwrap();
    killed.wait().unwrap();
    assert!(halfway < 20, "killed before the end");
    let st = Store::open(store.to_path_buf()).unwrap();
    assert!(
        st.keys()
            .unwrap()
            .iter()
            .all(|k| st.manifest(k).unwrap().kind == "prepare"),
        "the killed stage left no object"
    );
    let n = events(&store).len();
    run(&quick, &store, &target);
    let resumed: Vec<Event> = events(&store)
        .into_iter()
        .skip(n)
        .filter(|e| e.event == EventKind::Started && e.stage == "comp@s1@0.82")
        .collect();
    assert_eq!(resumed.len(), 1);
    assert_eq!(
        resumed[0].resumed,
        Some(true),
        "resumed from the checkpoint, not from zero"
    );
    reference.join().unwrap();
    assert_eq!(
        objects(&store),
        objects(&clean),
        "the same bytes as an uninterrupted run"
    );
}

/// φ of a checkpointed engine state (the checkpoint's JSON).
fn checkpoint_phi(v: &serde_json::Value) -> Option<f64> {
    let l = v["state"]["pbox"]["l"].as_array()?;
    let vol: f64 = l.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).product();
    let solid: f64 = v["state"]["pos"]
        .as_array()?
        .iter()
        .map(|p| p[3].as_f64().unwrap_or(f64::NAN).powi(3) * 4.0 / 3.0 * std::f64::consts::PI)
        .sum();
    Some(solid / vol)
}

#[test]
fn a_run_killed_between_two_saved_states_resumes_to_the_same_bytes() {
    // comp@s1@0.8 saves states at φ = 0.655 and 0.645 on its first unloading branch (phase
    // 1); kill it once a checkpoint lies between the two, then resume.
    let target = ["--target", "comp@s1@0.8"];
    let clean = scratch("capture-clean");
    run(&smoke(), &clean, &target);
    let mut caught = false;
    for attempt in 0..4 {
        let store = scratch(&format!("capture-kill-{attempt}"));
        let mut child = Command::new(BIN)
            .arg("run")
            .arg(smoke())
            .arg("--store")
            .arg(&store)
            .args(target)
            .env("MEMJAM_CHECKPOINT_SECS", "0.01")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        while child.try_wait().unwrap().is_none() && !caught {
            for dir in fs::read_dir(store.join("checkpoints"))
                .into_iter()
                .flatten()
                .flatten()
            {
                let Ok(bytes) = fs::read(dir.path().join("checkpoint.bin")) else {
                    continue;
                };
                let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) else {
                    continue;
                };
                let phi = checkpoint_phi(&v).unwrap_or(1.0);
                caught |= v["phase"] == 1 && phi < 0.655 && phi > 0.645;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = child.kill();
        child.wait().unwrap();
        if caught {
            run(&smoke(), &store, &target);
            assert_eq!(
                objects(&store),
                objects(&clean),
                "same bytes as an uninterrupted run"
            );
            break;
        }
    }
    assert!(caught, "no attempt was killed between the two saved states");
}

/// The row of `name` in the `stages` list of a `status --json` or `plan --format json`.
fn stage_row<'a>(v: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["name"] == name)
        .unwrap_or_else(|| panic!("no {name}"))
}

/// The particle-steps the finished run of `stage` recorded.
fn work_of(ev: &[Event], stage: &str) -> f64 {
    ev.iter()
        .find(|e| e.event == EventKind::Finished && e.stage == stage)
        .and_then(|e| e.work)
        .unwrap_or_else(|| panic!("no finished run of {stage} with its work"))
}

/// A stage whose sibling on another seed is stored is priced by what the sibling took (its
/// estimate scaled by measured over estimated); stored stages count nothing, and the wall
/// time is at least the longest chain.
#[test]
fn the_plan_prices_a_seed_by_its_stored_sibling() {
    let s = scratch("sibling");
    let p = s.join("sib.toml");
    fs::write(
        &p,
        "[pipeline]\nname = \"sib\"\n[scene]\nn = 200\nseeds = [1, 2]\n\
         rate_tc = 1e-3\nprofile = { agitation = { ratio = 1e-2, floor_tc = 1e-4 } }\n\
         phi_max = [0.7]\ncycles = 1\n",
    )
    .unwrap();
    let store = s.join("store");
    run(&p, &store, &["--target", "comp@s1@0.7"]);
    let o = Command::new(BIN)
        .args([
            "plan",
            p.to_str().unwrap(),
            "--format",
            "json",
            "--throughput",
            "1e7",
            "--store",
        ])
        .arg(&store)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let done = work_of(&events(&store), "comp@s1@0.7");
    let (s1, s2) = (stage_row(&v, "comp@s1@0.7"), stage_row(&v, "comp@s2@0.7"));
    assert_eq!(s1["state"], "cached");
    assert_eq!(s1["particle_steps_to_run"], 0.0);
    assert_eq!(
        s1["particle_steps"], s2["particle_steps"],
        "same N, same estimate"
    );
    let priced = s2["particle_steps_to_run"].as_f64().unwrap();
    assert!(
        (priced / done - 1.0).abs() < 1e-12,
        "{priced} against {done}"
    );
    assert!(v["priced_by_sibling"].as_u64().unwrap() >= 1, "{v}");
    // The wall time covers the work over the cores, and at least the longest chain.
    let hours = v["hours"].as_f64().unwrap();
    let to_run = v["particle_steps_to_run"].as_f64().unwrap();
    let cores = v["cores"].as_f64().unwrap();
    assert!(
        hours * 3600.0 * 1e7 >= to_run / cores * (1.0 - 1e-12),
        "{v}"
    );
    assert!(hours * 3600.0 * 1e7 >= priced * (1.0 - 1e-12), "{v}");
}

/// `plan`'s cost model against what the stages did: a scene that halves dt and changes N
/// (both set upstream of the stages that pay for them). Cosine legs are estimated to the
/// step (the shear's saturation relaxation is held to one step, which its work counts).
#[test]
fn the_plan_estimates_the_particle_steps_the_stages_take() {
    let s = scratch("cost");
    let p = s.join("cost.toml");
    fs::write(
        &p,
        "[pipeline]\nname = \"cost\"\ntargets = [\"shear\"]\n[scene]\nn = 250\nseeds = [1]\n\
         material = { dt_over_tc = 0.01 }\nrate_tc = 1e-3\nphi_max = [0.7]\ncycles = 1\n\
         shear = [{ phi_max = 0.7, phi = [0.68] }]\nshear_rate_tc = 2e-3\nshear_amplitude = 0.1\n\
         shear_loading_only = true\nshear_relax = { ke_tol = 1e-9, max_steps = 1, check_every = 1 }\n",
    )
    .unwrap();
    let store = s.join("store");
    run(&p, &store, &[]);
    let o = Command::new(BIN)
        .args(["status", p.to_str().unwrap(), "--json", "--store"])
        .arg(&store)
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let ev = events(&store);
    for stage in ["comp@s1@0.7", "shear@s1@0.7@0.68"] {
        let planned = stage_row(&v, stage)["cost"].as_f64().unwrap();
        let done = work_of(&ev, stage);
        let rel = (planned / done - 1.0).abs();
        assert!(
            rel < 0.02,
            "{stage}: planned {planned:.4e}, took {done:.4e} particle-steps"
        );
    }
}
