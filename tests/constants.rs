//! The fit stage on the smoke scene: `memjam constants` prints every constant the issue
//! names, the values are snapshotted (snapshots/, rounded to what the scene resolves), and
//! they follow the data: another polydispersity gives another φ_c.

use serde_json::Value;
use std::fs;
use std::process::Command;

mod common;
use common::{objects, run, scratch, smoke};
use memjam::pipeline::table::Table;

const BIN: &str = env!("CARGO_BIN_EXE_memjam");

fn constants(pipeline: &std::path::Path, store: &std::path::Path) -> Value {
    let o = Command::new(BIN)
        .args(["constants", "--json"])
        .arg(pipeline)
        .arg("--store")
        .arg(store)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A value rounded to the decade of its standard error, the error to one digit: what the
/// scene can honestly resolve.
fn resolved(v: f64, se: Option<f64>) -> String {
    match se.filter(|s| s.is_finite() && *s > 0.0) {
        Some(s) => {
            let d = s.log10().floor() as i32;
            let digits = (-d).max(0) as usize;
            let q = 10f64.powi(d);
            let round = |x: f64| (x / q).round() * q;
            format!("{:.digits$} ± {:.digits$}", round(v), round(s).max(q))
        }
        None => format!("{v:.4}"),
    }
}

fn snapshot_text(c: &Value) -> String {
    let mut s = String::new();
    for (name, row) in c.as_object().unwrap() {
        let line = match row["error"].as_str() {
            Some(e) => format!("{name}: not fitted ({e})"),
            None => format!(
                "{name}: {}",
                resolved(row["value"].as_f64().unwrap(), row["stderr"].as_f64())
            ),
        };
        s.push_str(&line);
        s.push('\n');
    }
    s
}

#[test]
fn smoke_scene_constants() {
    let store = scratch("constants", "smoke");
    run(BIN, &smoke(), &store, &[]);
    let c = constants(&smoke(), &store);
    // Every constant the issue names has a row (with a value or the reason it has none).
    for name in [
        "phi_c",
        "mu_i",
        "beta_i",
        "alpha_max",
        "beta",
        "alpha",
        "eps0",
        "eps0_r",
        "phi_cr",
        "p0",
        "gamma_p",
        "c1",
        "theta",
        "phi_c_fnr",
        "phi_v",
        "phi_j_first@0.72",
        "phi_j_first@0.8",
        "phi_j_inf@0.72",
        "phi_j_inf@0.8",
    ] {
        let row = &c[name];
        assert!(row.is_object(), "no row for {name}");
        assert!(
            row["value"].is_number() != row["error"].is_string(),
            "{name}: a value or an error, not both or neither: {row}"
        );
        if row["value"].is_number() {
            assert!(
                row["stderr"].as_f64().is_some_and(|s| s > 0.0),
                "{name}: {row}"
            );
        }
    }
    // What this scene can resolve is resolved.
    for name in ["phi_c", "phi_j_first@0.8", "p0", "c1", "theta"] {
        assert!(c[name]["value"].is_number(), "{name}: {}", c[name]);
    }
    let phi_c = c["phi_c"]["value"].as_f64().unwrap();
    let first = c["phi_j_first@0.8"]["value"].as_f64().unwrap();
    assert!(
        phi_c > 0.63 && phi_c < first,
        "φ_c = {phi_c}, φ_J^1 = {first}"
    );
    // The paper's values are the reference column, not a result.
    assert_eq!(c["phi_c"]["paper"].as_f64(), Some(0.6567));
    assert_ne!(c["phi_c"]["value"], c["phi_c"]["paper"]);
    // The model against the DEM: an RMS per quantity, and which constants were borrowed.
    let objs = objects(&store);
    // Two predict objects (ours and predict@paper): take ours by its parameters.
    let source_of = |key: &str| -> String {
        let m = fs::read(store.join("objects").join(key).join("manifest.json")).unwrap();
        let m: Value = serde_json::from_slice(&m).unwrap();
        m["params"]["source"]
            .as_str()
            .unwrap_or_default()
            .to_string()
    };
    let (_, _, files) = objs
        .iter()
        .find(|o| o.1 == "predict" && source_of(&o.0) == "ours_then_paper")
        .expect("a predict stage with our constants");
    let table = |name: &str| {
        let f = files
            .iter()
            .find(|f| f.0 == format!("{name}.parquet"))
            .unwrap();
        Table::from_parquet(&f.1).unwrap()
    };
    let rms = table("rms");
    let (proto, qty, val) = (
        rms.get_str("protocol").unwrap(),
        rms.get_str("quantity").unwrap(),
        rms.get_f64("rms").unwrap(),
    );
    let p_iso = (0..rms.rows())
        .find(|&k| proto[k] == "isotropic" && qty[k] == "p")
        .unwrap();
    // The model's pressure follows the DEM's to a fraction of its peak (≈ 0.08 at φ_max).
    assert!(
        val[p_iso] > 0.0 && val[p_iso] < 0.01,
        "RMS of p: {}",
        val[p_iso]
    );
    let used = table("constants_used");
    let (names, sources) = (
        used.get_str("name").unwrap(),
        used.get_str("source").unwrap(),
    );
    for (n, src) in names.iter().zip(sources) {
        let ours = c[n.as_str()]["value"].is_number();
        assert_eq!(src, if ours { "ours" } else { "paper" }, "{n}");
    }
    // φ_J(H) extracted three ways from the same series: on the isotropic cycles each
    // inversion is defined (the packing is compressed well past jamming), and where there is
    // a reference (unloading fits, eq:scalejamming2) they agree with it to a few 10⁻².
    let (_, _, files) = objs
        .iter()
        .find(|o| o.1 == "extract")
        .expect("an extract stage");
    let f = files.iter().find(|f| f.0 == "summary.parquet").unwrap();
    let ex = Table::from_parquet(&f.1).unwrap();
    let (defined, compared) = (
        ex.get_u64("defined").unwrap(),
        ex.get_u64("compared").unwrap(),
    );
    let rms_ref = ex.get_f64("rms_vs_reference").unwrap();
    let protocol = ex.get_str("protocol").unwrap();
    for k in 0..ex.rows() {
        if protocol[k] == "isotropic" {
            assert!(
                defined[k] > 0,
                "row {k}: no sample where the inversion is defined"
            );
        }
        let method = &ex.get_str("method").unwrap()[k];
        if compared[k] > 0 {
            assert!(rms_ref[k].is_finite(), "row {k}: RMS {}", rms_ref[k]);
            if !method.contains('-') {
                assert!(rms_ref[k] < 0.05, "row {k} ({method}): RMS {}", rms_ref[k]);
            }
        }
    }
    // `memjam predict` prints the RMS table of either prediction.
    for which in ["ours", "paper"] {
        let o = Command::new(BIN)
            .args(["predict", "--constants", which])
            .arg(smoke())
            .arg("--store")
            .arg(&*store)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(String::from_utf8_lossy(&o.stdout).contains("isotropic  p"));
    }
    let o = Command::new(BIN)
        .args(["predict", "--constants", "mine"])
        .arg(smoke())
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    // A stored state for ParaView and OVITO: counts and radii read back exactly.
    let (key, _, files) = objs.iter().find(|o| o.1 == "relax").expect("a relax stage");
    let state: memjam::dem::State =
        serde_json::from_slice(&files.iter().find(|f| f.0 == "state.json").unwrap().1).unwrap();
    let export = |format: &str| {
        let o = Command::new(BIN)
            .args(["export", &key[..16], "--format", format, "--store"])
            .arg(&*store)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let n = state.len();
    let xyz = export("xyz");
    let lines: Vec<&str> = xyz.lines().collect();
    assert_eq!(lines[0], n.to_string());
    assert_eq!(lines.len(), n + 2);
    for (k, l) in lines[2..].iter().enumerate() {
        let radius: f64 = l.split_whitespace().nth(4).unwrap().parse().unwrap();
        assert_eq!(radius, state.pos[k][3], "particle {k}");
    }
    let vtu = export("vtu");
    assert!(vtu.contains(&format!("NumberOfPoints=\"{n}\"")));
    let radii: Vec<f64> = vtu
        .split("Name=\"radius\"")
        .nth(1)
        .unwrap()
        .lines()
        .skip(1)
        .take(n)
        .map(|l| l.trim().parse().unwrap())
        .collect();
    assert_eq!(radii, state.pos.iter().map(|p| p[3]).collect::<Vec<_>>());
    let net = export("network");
    let pts: Vec<[f64; 3]> = net
        .split("Name=\"Points\"")
        .nth(1)
        .unwrap()
        .lines()
        .skip(1)
        .take_while(|l| !l.contains("</DataArray>"))
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert!(
        !pts.is_empty() && pts.len() % 2 == 0,
        "{} points",
        pts.len()
    );
    let r_max = state.pos.iter().map(|p| p[3]).fold(0.0, f64::max);
    for seg in pts.chunks(2) {
        let d = ((seg[0][0] - seg[1][0]).powi(2)
            + (seg[0][1] - seg[1][1]).powi(2)
            + (seg[0][2] - seg[1][2]).powi(2))
        .sqrt();
        assert!(
            d > 0.0 && d < 2.0 * r_max,
            "a contact segment of length {d}"
        );
    }
    assert!(net.contains(&format!("NumberOfLines=\"{}\"", pts.len() / 2)));
    // The landscape model: compaction slower than exponential with an exponent stable over
    // seeds; shear undoing it faster than exponential, for every seed.
    let (_, _, files) = objs.iter().find(|o| o.1 == "meso").expect("a meso stage");
    let read = |n: &str| {
        let f = files
            .iter()
            .find(|f| f.0 == format!("{n}.parquet"))
            .unwrap();
        Table::from_parquet(&f.1).unwrap()
    };
    let fits = read("fits");
    let (seed, proto, name, value) = (
        fits.get_u64("seed").unwrap(),
        fits.get_str("protocol").unwrap(),
        fits.get_str("name").unwrap(),
        fits.get_f64("value").unwrap(),
    );
    let get = |s: u64, p: &str, n: &str| {
        (0..fits.rows())
            .find(|&k| seed[k] == s && proto[k] == p && name[k] == n)
            .map(|k| value[k])
            .unwrap_or_else(|| panic!("seed {s}: no {p} {n}"))
    };
    let seeds: std::collections::BTreeSet<u64> = seed.iter().copied().collect();
    let betas: Vec<f64> = seeds
        .iter()
        .map(|&s| get(s, "compaction", "beta"))
        .collect();
    let mean = betas.iter().sum::<f64>() / betas.len() as f64;
    for (&s, &b) in seeds.iter().zip(&betas) {
        assert!(
            b < 1.0 && (b - mean).abs() < 0.25 * mean,
            "seed {s}: β = {b} (mean {mean})"
        );
        let a = get(s, "shear", "alpha");
        assert!(a > 1.0, "seed {s}: shear exponent α = {a} not above 1");
    }
    insta::with_settings!({ snapshot_path => "../snapshots", prepend_module_to_snapshot => false }, {
        insta::assert_snapshot!("smoke_constants", snapshot_text(&c));
    });

    // Another polydispersity, otherwise the same scene: the data move, and φ_c with them.
    let dir = scratch("constants", "w2");
    let text = fs::read_to_string(smoke()).unwrap();
    let w2 = dir.join("smoke-w2.toml");
    fs::write(
        &w2,
        text.replace("[scene]\n", "[scene]\nmaterial = { w = 2.0 }\n"),
    )
    .unwrap();
    let store2 = dir.join("store");
    run(BIN, &w2, &store2, &["--target", "constants"]);
    let c2 = constants(&w2, &store2);
    let (v2, se2) = (
        c2["phi_c"]["value"].as_f64().unwrap(),
        c2["phi_c"]["stderr"].as_f64().unwrap(),
    );
    let se = c["phi_c"]["stderr"].as_f64().unwrap();
    // A narrower size distribution packs less densely (random close packing rises with
    // polydispersity), by far more than the fits' errors.
    assert!(
        phi_c - v2 > 2.0 * (se * se + se2 * se2).sqrt(),
        "φ_c(w = 2) = {v2} ± {se2} is not clearly below φ_c(w = 3) = {phi_c} ± {se}"
    );
}

#[test]
fn constants_explains_what_is_missing() {
    let store = scratch("constants", "empty");
    // Nothing computed yet: exit 1, and the message says what to run.
    let o = Command::new(BIN)
        .arg("constants")
        .arg(smoke())
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("memjam run") && err.contains("fit"), "{err}");
    // A pipeline without a fit stage: an input error (exit 2).
    let toy = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/toy.toml");
    let o = Command::new(BIN)
        .arg("constants")
        .arg(&toy)
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no fit stage"));
}
