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
    constants_by(BIN, pipeline, store)
}

fn constants_by(bin: &str, pipeline: &std::path::Path, store: &std::path::Path) -> Value {
    let o = Command::new(bin)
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
    let dir = scratch("constants", "smoke");
    let store = dir.join("store");
    common::smoke_store_copy(&store);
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
    check_report(&store, c.as_object().unwrap().len());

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
    // No store there yet: refused (exit 2) without creating one, and the message says what
    // creates it.
    let o = Command::new(BIN)
        .arg("constants")
        .arg(smoke())
        .arg("--store")
        .arg(&*store)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("no store at") && err.contains("memjam run"),
        "{err}"
    );
    assert!(
        !store.join("objects").exists(),
        "a read-only command created a store"
    );
    // A store without the fit: exit 1, and the message says what to run.
    std::fs::create_dir_all(store.join("objects")).unwrap();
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

/// A headless Chromium: `MEMJAM_CHROMIUM`, else `chromium` or `chromium-browser` on PATH.
fn chromium() -> Option<std::path::PathBuf> {
    if let Some(p) = std::env::var_os("MEMJAM_CHROMIUM") {
        return Some(p.into());
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .flat_map(|d| [d.join("chromium"), d.join("chromium-browser")])
        .find(|p| p.is_file())
}

/// `memjam report` on the smoke store: every figure as SVG and PNG, the page in a real
/// browser with every image loaded and a row per constant, and the same bytes again.
fn check_report(store: &std::path::Path, constants: usize) {
    let out = store.join("report-out");
    let report = |dir: &std::path::Path| {
        let o = Command::new(BIN)
            .arg("report")
            .arg(smoke())
            .arg("--store")
            .arg(store)
            .arg("--out")
            .arg(dir)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "memjam report: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8(o.stdout).unwrap()
    };
    let said = report(&out);
    // The smoke run made the report already: this is a cache hit.
    assert!(said.contains("ran 0,"), "{said}");
    let objs = objects(store);
    let (_, _, files) = objs
        .iter()
        .find(|o| o.1 == "report")
        .expect("a report object");
    let list: Value =
        serde_json::from_slice(&files.iter().find(|f| f.0 == "figures.json").unwrap().1).unwrap();
    let figs = list["figures"].as_array().unwrap();
    let ids: Vec<&str> = figs.iter().map(|f| f["id"].as_str().unwrap()).collect();
    // The smoke scene has isotropic cycles, shear states, the fit and the models.
    for id in [
        "fig1a", "fig1b", "fig2a", "fig2b", "fig5", "fig6a", "fig8a", "fig11a", "fig11c", "fig12",
        "fig13",
    ] {
        assert!(ids.contains(&id), "no {id} in {ids:?}");
    }
    for f in figs {
        let id = f["id"].as_str().unwrap();
        assert!(
            f["caption"].as_str().unwrap().contains("N = 300"),
            "{id}: the caption names the scene"
        );
        let drawn: u64 = f["panels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["points"].as_u64().unwrap())
            .sum();
        assert!(drawn > 0, "{id} draws no data");
        // Every legend entry is a series with a drawn point or a reference line, read from
        // the figure's own data table (issue 33: no entry without its series).
        let data =
            Table::from_parquet(&fs::read(out.join(format!("{id}.parquet"))).unwrap()).unwrap();
        let (series, kind) = (
            data.get_str("series").unwrap(),
            data.get_str("kind").unwrap(),
        );
        let (x, y) = (data.get_f64("x").unwrap(), data.get_f64("y").unwrap());
        for entry in f["legend"].as_array().unwrap() {
            let entry = entry.as_str().unwrap();
            let there = (0..data.rows()).any(|i| {
                series[i] == entry && (kind[i] != "data" || (x[i].is_finite() && y[i].is_finite()))
            });
            assert!(
                there,
                "{id}: the legend lists '{entry}', which is not drawn"
            );
        }
        // One swatch, one meaning: no two entries drawn alike (issue 33, item 4).
        let labels = f["legend"].as_array().unwrap();
        let swatches = f["swatches"].as_array().unwrap();
        assert_eq!(labels.len(), swatches.len(), "{id}");
        for i in 0..swatches.len() {
            for j in 0..i {
                assert_ne!(
                    swatches[i], swatches[j],
                    "{id}: '{}' and '{}' are drawn alike",
                    labels[i], labels[j]
                );
            }
        }
        let png = fs::read(out.join(format!("{id}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{id}.png");
        let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
        assert!(w >= 560 && w % 560 == 0, "{id}.png is {w} px wide");
        let svg = fs::read_to_string(out.join(format!("{id}.svg"))).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{id}.svg"
        );
    }
    let html = fs::read_to_string(out.join("index.html")).unwrap();
    assert_eq!(html.matches("<tr class=\"constant\"").count(), constants);
    assert!(fs::read_to_string(out.join("README.md"))
        .unwrap()
        .contains("| phi_c |"));
    // Written again elsewhere: the figures are the same bytes.
    let again = store.join("report-again");
    report(&again);
    for id in &ids {
        for ext in ["svg", "png"] {
            let name = format!("{id}.{ext}");
            assert!(
                fs::read(out.join(&name)).unwrap() == fs::read(again.join(&name)).unwrap(),
                "{name} differs"
            );
        }
    }
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("MEMJAM_REQUIRE_BROWSER").is_none(),
            "MEMJAM_REQUIRE_BROWSER is set but no chromium is on PATH (apt-get install chromium)"
        );
        eprintln!("warning: no chromium on PATH: the report page was not checked in a browser");
        return;
    };
    let profile = store.join("chromium-profile");
    let o = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
        ])
        .args([
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(["--virtual-time-budget=10000", "--dump-dom"])
        .arg(format!("file://{}", out.join("index.html").display()))
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&o.stdout);
    let check = dom
        .split("<pre id=\"check\" hidden=\"\">")
        .nth(1)
        .and_then(|r| r.split("</pre>").next())
        .unwrap_or_else(|| {
            panic!(
                "{} printed no page: {}",
                browser.display(),
                String::from_utf8_lossy(&o.stderr)
            )
        });
    let v: Value =
        serde_json::from_str(check).unwrap_or_else(|e| panic!("the page's check '{check}': {e}"));
    assert_eq!(v["images"].as_u64(), Some(ids.len() as u64), "{v}");
    assert_eq!(
        v["broken"].as_array().map(Vec::len),
        Some(0),
        "images that did not load: {v}"
    );
    assert_eq!(v["constants"].as_u64(), Some(constants as u64), "{v}");
}

/// The converged scene's constants (`pipelines/converged.toml`, ≈ 1.2 h: not run in CI). With
/// MEMJAM_CONVERGED_STORE pointing at a store where the scene ran, `cargo test --test constants
/// -- --ignored converged` holds them against snapshots/converged_constants.snap; the README
/// says which commit and run produced it. A store's keys are those of the code that ran it:
/// MEMJAM_BIN names that commit's binary when it is not this one.
#[test]
#[ignore]
fn converged_scene_constants() {
    let store = std::env::var("MEMJAM_CONVERGED_STORE")
        .expect("MEMJAM_CONVERGED_STORE: a store where pipelines/converged.toml ran");
    let pipeline =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pipelines/converged.toml");
    let bin = std::env::var("MEMJAM_BIN").unwrap_or_else(|_| BIN.to_string());
    let c = constants_by(&bin, &pipeline, std::path::Path::new(&store));
    insta::with_settings!({ snapshot_path => "../snapshots", prepend_module_to_snapshot => false }, {
        insta::assert_snapshot!("converged_constants", snapshot_text(&c));
    });
}
