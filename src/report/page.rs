//! The report page: `index.html` and `README.md` beside the figures.
//!
//! Built from the report stage's `figures.json`, the fit's constants table, and the run
//! costs and keys gathered by `memjam report` (wall times are not content, so the page lives
//! outside the store). Every number names the object it came from, for `memjam provenance`.

use serde_json::Value;
use std::fmt::Write;

use super::constants::num;
use super::plot;
use crate::pipeline::table::{Table, TableError};

/// One stage's cost and identity.
#[derive(Clone, Debug)]
pub struct CostRow {
    pub stage: String,
    pub kind: String,
    pub key: Option<String>,
    pub code_hash: Option<String>,
    /// What this invocation did: "ran", "cache hit", or the stage's stored state.
    pub outcome: String,
    /// Wall time of the run that computed it [s].
    pub seconds: Option<f64>,
    /// Particle-steps of that run (DEM stages).
    pub work: Option<f64>,
}

/// How a stage's outcome cell ends when its stored summary says its relaxation stopped at
/// its step limit.
pub const NOT_CONVERGED: &str = "; its relaxation did not converge";

pub struct Page<'a> {
    pub pipeline: String,
    pub scene: String,
    /// The report stage's `figures.json`.
    pub figures: &'a Value,
    pub report_key: String,
    pub fit_key: Option<String>,
    pub constants: Option<&'a Table>,
    pub costs: Vec<CostRow>,
    /// (what, ours, the paper's) for the protocol's settings.
    pub settings: Vec<(String, String, String)>,
    /// `memjam bench accuracy`'s table, when given (its plot is accuracy.png beside).
    pub accuracy: Option<&'a Table>,
    /// `memjam bench accuracy --knob rate-law`'s summary (heads, rows) and protocol, when
    /// given (its plot is accuracy-rate-law.png beside).
    pub rate_law: Option<RateLaw>,
}

/// The rate-law bench's summary as text (from `report::rate_law::summary_rows`).
pub struct RateLaw {
    pub note: String,
    pub head: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// The accuracy bench's rows that ran: (knob, value, N, seed, φ_J, |Δφ_J|, p, |Δp|/p, C*,
/// |ΔC*|, ε_SJ, |Δε_SJ|, particle-steps). Tables from before the bench measured ε_SJ show —.
fn accuracy_rows(t: &Table) -> Result<Vec<[String; 13]>, TableError> {
    let knob = t.get_str("knob")?;
    let skipped = t.get_str("skipped")?;
    let (n, seed) = (t.get_u64("n")?, t.get_u64("seed")?);
    let f = |c: &str| t.get_f64(c);
    let (dt, rate, skin, prof) = (
        f("dt_over_tc")?,
        f("rate_tc")?,
        f("skin")?,
        t.get_str("profile")?,
    );
    let (pj, ep, p, epr, c, ec, w) = (
        f("phi_j")?,
        f("err_phi_j")?,
        f("p_max")?,
        f("err_p_rel")?,
        f("c_star_max")?,
        f("err_c_star")?,
        f("particle_steps")?,
    );
    let nan = vec![f64::NAN; t.rows()];
    let (sj, esj) = (f("eps_sj").unwrap_or(&nan), f("err_eps_sj").unwrap_or(&nan));
    let e = |x: f64| {
        if x.is_finite() {
            format!("{x:.1e}")
        } else {
            "—".into()
        }
    };
    Ok((0..t.rows())
        .filter(|&i| skipped[i].is_empty())
        .map(|i| {
            let value = match knob[i].as_str() {
                "dt" | "reference" => format!("dt = {} t_c", num(dt[i])),
                "rate" => format!("ε̇·t_c = {:e}", rate[i]),
                "n" => format!("N = {}", n[i]),
                "profile" => prof[i].clone(),
                "skin" => format!("skin {}", num(skin[i])),
                _ => String::new(),
            };
            [
                knob[i].clone(),
                value,
                n[i].to_string(),
                seed[i].to_string(),
                num(pj[i]),
                e(ep[i]),
                num(p[i]),
                e(epr[i]),
                num(c[i]),
                e(ec[i]),
                num(sj[i]),
                e(esj[i]),
                format!("{:.2e}", w[i]),
            ]
        })
        .collect())
}

/// A bench's measured table on the page: heading, note, table (its HTML id), plot.
struct BenchSection {
    title: &'static str,
    note: String,
    id: &'static str,
    head: Vec<String>,
    rows: Vec<Vec<String>>,
    png: &'static str,
    alt: &'static str,
}

/// The sections of the benches given to `memjam report --accuracy DIR`.
fn bench_sections(p: &Page) -> Result<Vec<BenchSection>, TableError> {
    let mut v = Vec::new();
    if let Some(t) = p.accuracy {
        v.push(BenchSection {
            title: "Measured: what each setting changes",
            note: ACCURACY_NOTE.into(),
            id: "accuracy",
            head: ACCURACY_HEAD.iter().map(|h| h.to_string()).collect(),
            rows: accuracy_rows(t)?.into_iter().map(Vec::from).collect(),
            png: "accuracy.png",
            alt: "run time against error",
        });
    }
    if let Some(r) = &p.rate_law {
        v.push(BenchSection {
            title: "Measured: rate laws against a uniform slow rate",
            note: r.note.clone(),
            id: "rate-law",
            head: r.head.clone(),
            rows: r.rows.clone(),
            png: "accuracy-rate-law.png",
            alt: "rate laws: error against particle-steps",
        });
    }
    Ok(v)
}

const ACCURACY_HEAD: [&str; 13] = [
    "knob",
    "setting",
    "N",
    "seed",
    "φ_J",
    "|Δφ_J|",
    "p(φ_max)",
    "|Δp|/p",
    "C*(φ_max)",
    "|ΔC*|",
    "ε_SJ(0.66)",
    "|Δε_SJ|",
    "particle-steps",
];
const ACCURACY_NOTE: &str =
    "One over-compression cycle to φ_max = 0.82 (then, for ε_SJ, the packing relaxed at \
φ = 0.66 and sheared to ε_d = 0.5 at half the isotropic rate), one knob at a time around \
N = 1000, dt = t_c/50, ε̇·t_c = 10⁻⁴, cosine profile, skin 0.1; errors against the knob's most \
converged run (smallest dt, slowest rate, largest N as a seed mean). Differences between runs \
that only change dt or N mix the systematic effect with realisation noise of the size of the \
seed spread.";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn short(k: &Option<String>) -> String {
    k.as_deref()
        .map(|k| k[..k.len().min(12)].to_string())
        .unwrap_or_else(|| "—".into())
}

/// One row per constant: name, ours, ± error, seed spread, the paper's, Δ/σ, equation, or
/// the reason it was not fitted.
pub struct ConstantRow {
    pub name: String,
    pub value: String,
    pub stderr: String,
    pub spread: String,
    pub paper: String,
    pub diff_sigma: Option<f64>,
    pub equation: String,
    pub error: String,
}

pub fn constant_rows(t: &Table) -> Result<Vec<ConstantRow>, TableError> {
    let name = t.get_str("name")?;
    let eq = t.get_str("equation")?;
    let err = t.get_str("error")?;
    let (v, se, sp) = (
        t.get_f64("value")?,
        t.get_f64("stderr")?,
        t.get_f64("seed_spread")?,
    );
    let (pa, pm, ds) = (
        t.get_f64("paper")?,
        t.get_f64("paper_pm")?,
        t.get_f64("diff_sigma")?,
    );
    Ok((0..t.rows())
        .map(|i| ConstantRow {
            name: name[i].clone(),
            value: if err[i].is_empty() {
                num(v[i])
            } else {
                "not fitted".into()
            },
            stderr: num(se[i]),
            spread: num(sp[i]),
            paper: if pm[i].is_finite() {
                format!("{} ± {}", num(pa[i]), num(pm[i]))
            } else {
                num(pa[i])
            },
            diff_sigma: ds[i].is_finite().then_some(ds[i]),
            equation: eq[i].clone(),
            error: err[i].clone(),
        })
        .collect())
}

/// The constants more than `sigmas` of our errors from the paper's value, largest first.
pub fn differences(rows: &[ConstantRow], sigmas: f64) -> Vec<String> {
    let mut far: Vec<&ConstantRow> = rows
        .iter()
        .filter(|r| r.diff_sigma.is_some_and(|d| d.abs() > sigmas))
        .collect();
    far.sort_by(|a, b| {
        b.diff_sigma
            .unwrap_or(0.0)
            .abs()
            .total_cmp(&a.diff_sigma.unwrap_or(0.0).abs())
    });
    far.iter()
        .map(|r| {
            format!(
                "{} ({}): ours {} ± {}, the paper's {} — {:+.1} σ",
                super::names::symbol(&r.name),
                super::names::equation(&r.equation),
                r.value,
                r.stderr,
                r.paper,
                r.diff_sigma.unwrap_or(0.0)
            )
        })
        .collect()
}

/// Markdown's `code` spans as HTML `<code>` (the notes are written for both outputs).
fn code_spans(text: &str) -> String {
    let mut out = String::new();
    for (k, piece) in text.split('`').enumerate() {
        if k % 2 == 1 {
            out.push_str(&format!("<code>{piece}</code>"));
        } else {
            out.push_str(piece);
        }
    }
    out
}

fn figures<'a>(p: &Page<'a>) -> Vec<&'a Value> {
    p.figures
        .get("figures")
        .and_then(Value::as_array)
        .map(|a| a.iter().collect())
        .unwrap_or_default()
}

fn field<'v>(v: &'v Value, k: &str) -> &'v str {
    v.get(k).and_then(Value::as_str).unwrap_or("")
}

const WHY: &str = "Where our numbers differ from the paper's, the protocol differs first: the \
settings table above lists each one. Which setting moves which output, and by how much, is \
what `memjam bench accuracy` measures (the table after this list, when the report is written \
with --accuracy DIR); the list states the differences, the table the measured effects.";

/// The cells of one run-cost row: stage, kind, this run, wall time, particle-steps, key,
/// code hash.
fn cost_cells(c: &CostRow) -> [String; 7] {
    [
        c.stage.clone(),
        c.kind.clone(),
        c.outcome.clone(),
        c.seconds
            .map(|s| format!("{s:.2}"))
            .unwrap_or_else(|| "—".into()),
        c.work
            .map(|w| format!("{w:.3e}"))
            .unwrap_or_else(|| "—".into()),
        short(&c.key),
        short(&c.code_hash),
    ]
}

fn rows_of(p: &Page) -> Result<Vec<ConstantRow>, TableError> {
    p.constants.map_or(Ok(Vec::new()), constant_rows)
}

pub fn html(p: &Page) -> Result<String, TableError> {
    let rows = rows_of(p)?;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n<title>memjam report: {}</title>\n<style>\n\
body{{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}}\n\
table{{border-collapse:collapse;font-size:0.9em}} td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}\n\
td:first-child,th:first-child{{text-align:left}} .far{{background:#fde}} .nf{{color:#888}}\n\
figure{{margin:2em 0}} figure img{{max-width:100%;border:1px solid #eee}} figcaption{{font-size:0.9em}}\n\
code{{font-size:0.9em}} .code-name{{color:#888;font-size:0.75em}}\n</style></head><body>\n",
        esc(&p.pipeline)
    );
    let _ = write!(
        h,
        "<h1>Memory of jamming — our reproduction</h1>\n<p>Pipeline <code>{}</code>. Scene: {}.</p>\n\
<p>Report object <code>{}</code>{}: trace any figure or number with <code>memjam provenance KEY</code>, or a figure file itself (<code>memjam provenance fig1a.png</code>).</p>\n",
        esc(&p.pipeline),
        plot::html(&p.scene, esc),
        esc(&p.report_key[..p.report_key.len().min(16)]),
        p.fit_key.as_ref().map(|k| format!(", constants from the fit object <code>{}</code>", esc(&k[..k.len().min(16)]))).unwrap_or_default()
    );
    h.push_str("<h2>Protocol: ours and the paper's</h2>\n<table><tr><th>setting</th><th>ours</th><th>paper</th></tr>\n");
    for (a, b, c) in &p.settings {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
            plot::html(a, esc),
            plot::html(b, esc),
            plot::html(c, esc)
        );
    }
    h.push_str("</table>\n<h2>Constants</h2>\n");
    h.push_str("<table id=\"constants\"><tr><th>name</th><th>ours</th><th>± error</th><th>seed spread</th><th>paper</th><th>Δ/σ</th><th>equation</th></tr>\n");
    for r in &rows {
        let cls = if !r.error.is_empty() {
            " class=\"nf\""
        } else if r.diff_sigma.is_some_and(|d| d.abs() > 3.0) {
            " class=\"far\""
        } else {
            ""
        };
        let ds = r
            .diff_sigma
            .map(|d| format!("{d:+.1}"))
            .unwrap_or_else(|| "—".into());
        let title = if r.error.is_empty() {
            String::new()
        } else {
            format!(" title=\"{}\"", esc(&r.error))
        };
        let _ = writeln!(
            h,
            "<tr class=\"constant\"{title}><td>{} <code class=\"code-name\">{}</code></td><td{cls}>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{ds}</td><td title=\"{}\">{}</td></tr>",
            plot::html(&super::names::symbol(&r.name), esc), esc(&r.name), esc(&r.value), esc(&r.stderr), esc(&r.spread), esc(&r.paper),
            esc(&r.equation), plot::html(&super::names::equation(&r.equation), esc)
        );
    }
    h.push_str("</table>\n<p>Not fitted: hover for the reason (also in <code>memjam constants</code>).</p>\n");
    let _ = write!(
        h,
        "<h2>Where we differ from the paper</h2>\n<p>{}</p>\n<ul>\n",
        code_spans(&esc(WHY))
    );
    for d in differences(&rows, 3.0) {
        let _ = writeln!(h, "<li>{}</li>", plot::html(&d, esc));
    }
    h.push_str("</ul>\n");
    for b in bench_sections(p)? {
        let _ = write!(
            h,
            "<h2>{}</h2>\n<p>{}</p>\n<table id=\"{}\"><tr>",
            esc(b.title),
            code_spans(&esc(&b.note)),
            b.id
        );
        for c in &b.head {
            let _ = write!(h, "<th>{}</th>", esc(c));
        }
        h.push_str("</tr>\n");
        for row in &b.rows {
            h.push_str("<tr>");
            for c in row {
                let _ = write!(h, "<td>{}</td>", esc(c));
            }
            h.push_str("</tr>\n");
        }
        let _ = writeln!(
            h,
            "</table>\n<figure><img src=\"{}\" alt=\"{}\"></figure>",
            b.png, b.alt
        );
    }
    h.push_str("<h2>Figures</h2>\n");
    for f in figures(p) {
        let _ = writeln!(
            h,
            "<figure id=\"{id}\"><h3>{t}</h3><img src=\"{png}\" alt=\"{a}\"{w}><figcaption>{c} <a href=\"{svg}\">SVG</a>{data}</figcaption></figure>",
            id = esc(field(f, "id")),
            t = plot::html(field(f, "title"), esc),
            a = esc(&plot::plain(field(f, "title"))),
            png = esc(field(f, "png")),
            svg = esc(field(f, "svg")),
            c = plot::html(field(f, "caption"), esc),
            // The PNG has 2× pixels: shown at the SVG's size.
            w = f["width"]
                .as_u64()
                .map_or(String::new(), |w| format!(" width=\"{w}\"")),
            data = match f["data"].as_str() {
                Some(d) => format!(" · <a href=\"{}\">data (Parquet)</a>", esc(d)),
                None => String::new(),
            },
        );
    }
    let restless: Vec<&str> = p
        .costs
        .iter()
        .filter(|c| c.outcome.ends_with(NOT_CONVERGED))
        .map(|c| c.stage.as_str())
        .collect();
    h.push_str("<h2>Run cost and keys</h2>\n");
    if !restless.is_empty() {
        let _ = writeln!(
            h,
            "<p class=\"far\">{} relaxation(s) stopped at their step limit before the kinetic-energy criterion held: {}. Their stored states are not at rest: each object's <code>summary.json</code> says so, and a relax stage's table carries it as the column <code>converged</code>.</p>",
            restless.len(),
            esc(&restless.join(", "))
        );
    }
    h.push_str("<table id=\"costs\"><tr><th>stage</th><th>kind</th><th>this run</th><th>wall time [s]</th><th>particle-steps</th><th>key</th><th>code hash</th></tr>\n");
    let (mut secs, mut work) = (0.0, 0.0);
    for c in &p.costs {
        secs += c.seconds.unwrap_or(0.0);
        work += c.work.unwrap_or(0.0);
        let [stage, kind, outcome, secs_cell, work_cell, key, code] =
            cost_cells(c).map(|x| esc(&x));
        let _ = writeln!(
            h,
            "<tr><td>{stage}</td><td>{kind}</td><td>{outcome}</td><td>{secs_cell}</td><td>{work_cell}</td><td><code>{key}</code></td><td><code>{code}</code></td></tr>"
        );
    }
    let _ = write!(
        h,
        "<tr><td>sum over the stages</td><td></td><td></td><td>{secs:.1}</td><td>{work:.3e}</td><td></td><td></td></tr>\n</table>\n\
<p>Wall times are those of the run that computed each object (cache hits cost nothing now). \
Where stages ran side by side (<code>run --jobs 2</code> and more, the default on two cores), their sum is more than the run's own wall time; <code>memjam log</code> gives each stage's start and end.</p>\n"
    );
    // The page checks itself: headless browsers (and the test) read the verdict from #check.
    h.push_str(
        "<pre id=\"check\" hidden></pre>\n<script>\n\
window.addEventListener('load', function () {\n\
  var imgs = Array.prototype.slice.call(document.images);\n\
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); }).map(function (i) { return i.getAttribute('src'); });\n\
  var rows = document.querySelectorAll('#constants tr.constant').length;\n\
  document.getElementById('check').textContent = JSON.stringify({ images: imgs.length, broken: broken, constants: rows });\n\
});\n</script>\n</body></html>\n",
    );
    Ok(h)
}

pub fn markdown(p: &Page) -> Result<String, TableError> {
    let rows = rows_of(p)?;
    let mut m = String::new();
    let _ = write!(
        m,
        "# Memory of jamming — our reproduction\n\nPipeline `{}`. Scene: {}.\n\nReport object `{}`{}; trace any number with `memjam provenance KEY`, or a figure file itself (`memjam provenance fig1a.png`).\n\n## Protocol: ours and the paper's\n\n| setting | ours | paper |\n|---|---|---|\n",
        p.pipeline,
        p.scene,
        &p.report_key[..p.report_key.len().min(16)],
        p.fit_key.as_ref().map(|k| format!(", constants from the fit object `{}`", &k[..k.len().min(16)])).unwrap_or_default()
    );
    for (a, b, c) in &p.settings {
        let _ = writeln!(m, "| {a} | {b} | {c} |");
    }
    m.push_str("\n## Constants\n\n| name | ours | ± error | seed spread | paper | Δ/σ | equation |\n|---|---:|---:|---:|---:|---:|---|\n");
    for r in &rows {
        let ds = r
            .diff_sigma
            .map(|d| format!("{d:+.1}"))
            .unwrap_or_else(|| "—".into());
        let v = if r.error.is_empty() {
            r.value.clone()
        } else {
            format!("not fitted: {}", r.error.replace('|', "/"))
        };
        let _ = writeln!(
            m,
            "| {} | {v} | {} | {} | {} | {ds} | {} |",
            r.name, r.stderr, r.spread, r.paper, r.equation
        );
    }
    let _ = write!(m, "\n## Where we differ from the paper\n\n{WHY}\n\n");
    for d in differences(&rows, 3.0) {
        // Markdown takes the indices as inline HTML.
        let _ = writeln!(m, "- {}", plot::html(&d, |t| t.to_string()));
    }
    for b in bench_sections(p)? {
        let _ = write!(
            m,
            "\n## {}\n\n{}\n\n| {} |\n|{}\n",
            b.title,
            b.note,
            b.head.join(" | "),
            "---|".repeat(b.head.len())
        );
        for row in &b.rows {
            let _ = writeln!(m, "| {} |", row.join(" | "));
        }
        let _ = writeln!(m, "\n![{}]({})", b.alt, b.png);
    }
    m.push_str("\n## Figures\n\n");
    for f in figures(p) {
        let _ = write!(
            m,
            "### {}\n\n![{}]({})\n\n{} ([SVG]({}){})\n\n",
            field(f, "title"),
            field(f, "id"),
            field(f, "png"),
            field(f, "caption"),
            field(f, "svg"),
            match f["data"].as_str() {
                Some(d) => format!(", [data]({d})"),
                None => String::new(),
            }
        );
    }
    m.push_str("## Run cost and keys\n\n| stage | kind | this run | wall time [s] | particle-steps | key | code hash |\n|---|---|---|---:|---:|---|---|\n");
    for c in &p.costs {
        let [stage, kind, outcome, secs, work, key, code] = cost_cells(c);
        let _ = writeln!(
            m,
            "| {stage} | {kind} | {outcome} | {secs} | {work} | `{key}` | `{code}` |"
        );
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn table() -> Table {
        Table::new()
            .str("name", vec!["phi_c".into(), "beta".into(), "eps0".into()])
            .str("equation", vec!["§3".into(), "eq:a".into(), "eq:b".into()])
            .f64("value", "1", vec![0.6558, 0.44, f64::NAN])
            .f64("stderr", "1", vec![0.0004, 0.1, f64::NAN])
            .f64("seed_spread", "1", vec![f64::NAN; 3])
            .f64("paper", "1", vec![0.6567, 0.3, 0.102])
            .f64("paper_pm", "1", vec![0.0005, f64::NAN, f64::NAN])
            .f64("diff_sigma", "1", vec![-2.25, 1.4, f64::NAN])
            .str(
                "error",
                vec![String::new(), String::new(), "fit: 1 point <2".into()],
            )
    }

    #[test]
    fn the_page_lists_every_constant_figure_and_stage() {
        let t = table();
        let figs = json!({ "figures": [{ "id": "fig1a", "title": "Fig. 1a", "caption": "p & φ", "png": "fig1a.png", "svg": "fig1a.svg" }] });
        let page = Page {
            pipeline: "smoke".into(),
            scene: "N = 300".into(),
            figures: &figs,
            report_key: "ab".repeat(32),
            fit_key: Some("cd".repeat(32)),
            constants: Some(&t),
            costs: vec![CostRow {
                stage: "fit".into(),
                kind: "fit".into(),
                key: Some("cd".repeat(32)),
                code_hash: None,
                outcome: "ran".into(),
                seconds: Some(0.2),
                work: None,
            }],
            settings: vec![("N".into(), "300".into(), "9261".into())],
            accuracy: None,
            rate_law: Some(RateLaw {
                note: "N = 1000 & more".into(),
                head: vec!["setting".into(), "verdict".into()],
                rows: vec![vec!["uniform 1e-5".into(), "reference".into()]],
            }),
        };
        let h = html(&page).unwrap();
        assert_eq!(h.matches("<tr class=\"constant\"").count(), 3);
        assert!(
            h.contains("src=\"fig1a.png\"")
                && h.contains("p &amp; φ")
                && h.contains("title=\"fit: 1 point &lt;2\"")
        );
        assert!(h.contains("<code>cdcdcdcdcdcd</code>"));
        assert!(
            h.contains("<table id=\"rate-law\"><tr><th>setting</th><th>verdict</th></tr>")
                && h.contains("<td>uniform 1e-5</td><td>reference</td>")
                && h.contains("N = 1000 &amp; more")
                && h.contains("src=\"accuracy-rate-law.png\"")
        );
        let m = markdown(&page).unwrap();
        assert!(
            m.contains("| eps0 | not fitted: fit: 1 point <2 |")
                && m.contains("![fig1a](fig1a.png)")
        );
        assert!(
            m.contains("| setting | verdict |\n|---|---|\n| uniform 1e-5 | reference |")
                && m.contains("(accuracy-rate-law.png)")
        );
    }

    #[test]
    fn differences_are_those_beyond_the_threshold_largest_first() {
        let rows = constant_rows(&table()).unwrap();
        assert!(differences(&rows, 3.0).is_empty());
        let d = differences(&rows, 1.0);
        assert_eq!(d.len(), 2);
        assert!(d[0].starts_with("φ_c") && d[1].starts_with("β"), "{d:?}");
    }
}
