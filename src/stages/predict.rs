//! predict: section 5's model against our DEM (the paper's Fig. 11).
//!
//! Inputs: `constants` (a fit stage), `iso` (an overcompress stage), `shear` (a shear stage)
//! and `start` (the analyse.iso of the shear state's source, whose first-cycle φ_J is the
//! shear's initial φ_J). The model runs along each DEM series' own path — the same φ
//! samples with their cycle and branch, the same ε_d samples with their half cycles — so
//! every predicted quantity sits next to the measured one, and `rms` gives their RMS
//! difference. `fig11_iso` is the model alone for M = 1 and M = `many` cycles to the same
//! φ_max, `fig11_shear` for three cycles at the shear series' φ and amplitude. The isotropic prediction starts from φ_J = φ_c (a freshly prepared state).
//!
//! `source`: `ours` (every constant from our fit; fails naming the missing ones), `paper`,
//! or `ours_then_paper` (default: ours where fitted, the paper's for the rest, listed in the
//! `constants_used` table).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::model::constants::{Constants, Source};
use crate::model::constitutive::{Model, Point, Shear};
use crate::model::rms_difference;
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "predict",
    inputs: &["constants", "iso", "shear", "start"],
    params: normalise::<Predict>,
    run: predict,
}];

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Predict {
    #[serde(default = "default_source")]
    pub source: Source,
    /// The "many cycles" curve of `fig11_iso` (the paper shows M = 300).
    #[serde(default = "many")]
    pub many: u64,
}

fn default_source() -> Source {
    Source::OursThenPaper
}
fn many() -> u64 {
    300
}

impl Params for Predict {
    fn check(&self) -> Result<(), String> {
        if self.many == 0 {
            return Err("many must be at least 1".into());
        }
        Ok(())
    }
}

fn model_cols(t: Table, pts: &[Point], shear: bool) -> Table {
    let col = |f: fn(&Point) -> f64| pts.iter().map(f).collect::<Vec<f64>>();
    let t = t
        .f64("phi_j_model", "1", col(|p| p.phi_j))
        .f64("p_model", "1", col(|p| p.p))
        .f64("c_star_model", "1", col(|p| p.c_star))
        .f64("f_nr_model", "1", col(|p| p.f_nr));
    let t = if shear {
        t.f64("tau_over_p_model", "1", col(|p| p.ratio))
            .f64("fd_model", "1", col(|p| p.fd))
    } else {
        t
    };
    // The isotropic table has no τ/p or F_d of the model.
    present(t, MODEL)
}

/// [`columns::describe`] with those of `own` the table has (the lists serve several tables).
fn present(t: Table, own: &[(&str, &str)]) -> Table {
    let own: Vec<(&str, &str)> = own
        .iter()
        .copied()
        .filter(|(n, _)| t.column(n).is_ok())
        .collect();
    columns::describe(t, &own)
}

/// The model's columns beside the DEM's (which keep their shared meaning).
const MODEL: &[(&str, &str)] = &[
    ("phi_j_model", "the model's phi_J at the sample"),
    ("p_model", "the model's p at the sample"),
    ("c_star_model", "the model's C* at the sample"),
    ("f_nr_model", "the model's f_NR at the sample"),
    ("tau_over_p_model", "the model's tau/p at the sample"),
    ("fd_model", "the model's F_d at the sample"),
    (
        "phi_j0",
        "first-cycle phi_J of the sheared state's source branch (the model's start)",
    ),
];

/// The model alone (the paper's Fig. 11 curves): every column is the model's.
const ALONE: &[(&str, &str)] = &[
    ("m", "cycle M of the model's isotropic cycles"),
    ("half", "half cycle of the model's shear, 0 = first loading"),
    ("phi_j", "the model's phi_J"),
    ("p", "the model's p"),
    ("c_star", "the model's C*"),
    ("f_nr", "the model's f_NR"),
    ("tau_over_p", "the model's tau/p"),
    ("fd", "the model's F_d"),
];

/// One row of the `rms` table: (protocol, quantity, RMS difference, points compared).
type Rms = (String, String, f64, u64);

fn predict(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let a: Predict = parse(v)?;
    let table = ctx.input_table("constants", "constants")?;
    let thresholds = ctx.input_table("constants", "thresholds").ok();
    let bad = |e: crate::model::constants::ConstantsError| StageError::Input(e.to_string());
    let (k, borrowed) = Constants::select(a.source, &table, thresholds.as_ref()).map_err(bad)?;
    let m = Model::new(k.clone());
    let mut rms_rows = iso_path(ctx, &m, &k)?;
    iso_alone(ctx, &m, &k, a.many)?;
    let (shear_rows, path) = shear_path(ctx, &m)?;
    rms_rows.extend(shear_rows);
    shear_alone(ctx, &m, path)?;
    ctx.write_table(
        "rms",
        &columns::describe(
            Table::new()
                .str("protocol", rms_rows.iter().map(|r| r.0.clone()).collect())
                .str("quantity", rms_rows.iter().map(|r| r.1.clone()).collect())
                .f64("rms", "1", rms_rows.iter().map(|r| r.2).collect())
                .u64("points", "1", rms_rows.iter().map(|r| r.3).collect()),
            &[
                (
                    "rms",
                    "RMS difference of the model from the DEM along the DEM's own path",
                ),
                ("points", "samples compared"),
            ],
        ),
    )?;
    let source = |n: &str| {
        if borrowed.iter().any(|b| b == n) {
            "paper".to_string()
        } else {
            "ours".to_string()
        }
    };
    let (names, values): (Vec<String>, Vec<f64>) = k.by_name().into_iter().unzip();
    let sources: Vec<String> = names.iter().map(|n| source(n)).collect();
    ctx.write_table(
        "constants_used",
        &columns::describe(
            Table::new()
                .str("name", names)
                .f64("value", "1", values)
                .str("source", sources),
            &[
                ("name", "constant of the model"),
                ("value", "the value the model used"),
                (
                    "source",
                    "ours (this study's fit) or paper (borrowed where our fit has none)",
                ),
            ],
        ),
    )
}

fn dem(t: &Table, n: &str) -> Result<Vec<f64>, StageError> {
    Ok(t.get_f64(n)?.to_vec())
}

/// Isotropic: the model along the overcompress series' own φ path (the `iso` table), and
/// its RMS difference from the DEM's p, C*, f_NR.
fn iso_path(ctx: &mut Ctx, m: &Model, k: &Constants) -> Result<Vec<Rms>, StageError> {
    let iso = ctx.input_table("iso", "series")?;
    let (phi, cycle, branch) = (
        iso.get_f64("phi")?,
        iso.get_u64("cycle")?,
        iso.get_i64("branch")?,
    );
    let mut phi_j = k.phi_c;
    let pts: Vec<Point> = (0..phi.len())
        .map(|i| {
            if branch[i] == 1 {
                phi_j = m.phi_j_loading(phi_j, phi[i], cycle[i]);
            }
            m.isotropic_point(phi[i], phi_j, cycle[i], branch[i])
        })
        .collect();
    let (p_d, cs_d, f_d) = (dem(&iso, "p")?, dem(&iso, "c_star")?, dem(&iso, "f_nr")?);
    let mut rows = Vec::new();
    for (q, d, f) in [
        ("p", &p_d, (|p: &Point| p.p) as fn(&Point) -> f64),
        (
            "c_star",
            &cs_d,
            |p: &Point| if p.p > 0.0 { p.c_star } else { f64::NAN },
        ),
        ("f_nr", &f_d, |p: &Point| p.f_nr),
    ] {
        let model: Vec<f64> = pts.iter().map(f).collect();
        let (r, n) = rms_difference(d, &model);
        rows.push(("isotropic".into(), q.into(), r, n));
    }
    let t = Table::new()
        .f64("phi", "1", phi.to_vec())
        .u64("cycle", "1", cycle.to_vec())
        .i64("branch", "1", branch.to_vec())
        .f64("p", "1", p_d)
        .f64("c_star", "1", cs_d)
        .f64("f_nr", "1", f_d);
    ctx.write_table("iso", &model_cols(t, &pts, false))?;
    Ok(rows)
}

/// The model alone, M = 1 and M = many, between the series' φ_t and φ_max (`fig11_iso`).
fn iso_alone(ctx: &mut Ctx, m: &Model, k: &Constants, many: u64) -> Result<(), StageError> {
    let iso = ctx.input_table("iso", "series")?;
    let (lo, hi) = iso
        .get_f64("phi")?
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let mut fig: Vec<(u64, Point)> = Vec::new();
    for mm in [1, many] {
        let all = m.isotropic_cycles(lo, hi, mm, 1e-3, k.phi_c);
        fig.extend(all.into_iter().filter(|p| p.cycle == mm).map(|p| (mm, p)));
    }
    let col = |f: fn(&Point) -> f64| fig.iter().map(|(_, p)| f(p)).collect::<Vec<f64>>();
    ctx.write_table(
        "fig11_iso",
        &present(
            Table::new()
                .u64("m", "1", fig.iter().map(|f| f.0).collect())
                .i64("branch", "1", fig.iter().map(|f| f.1.branch).collect())
                .f64("phi", "1", col(|p| p.phi))
                .f64("phi_j", "1", col(|p| p.phi_j))
                .f64("p", "1", col(|p| p.p))
                .f64("c_star", "1", col(|p| p.c_star)),
            ALONE,
        ),
    )
}

/// Where the shear series starts and how far it goes: its φ, the first-cycle φ_J of its
/// source, its amplitude in ε_d.
struct ShearStart {
    phi: f64,
    phi_j0: f64,
    amplitude: f64,
}

/// Shear: the model along the series' own ε_d path from the first-cycle φ_J of its source
/// (the `shear` table), and its RMS difference from the DEM's.
fn shear_path(ctx: &mut Ctx, m: &Model) -> Result<(Vec<Rms>, ShearStart), StageError> {
    let start = ctx.input_table("start", "phi_j")?;
    let (cy, ok, pj) = (
        start.get_u64("cycle")?,
        start.get_bool("converged")?,
        start.get_f64("phi_j")?,
    );
    let phi_j0 = (0..start.rows())
        .find(|&i| cy[i] == 1 && ok[i])
        .map(|i| pj[i])
        .ok_or_else(|| {
            StageError::Input("the start input has no converged first-cycle φ_J".into())
        })?;
    let sh = ctx.input_table("shear", "series")?;
    let (eps, scy, sbr) = (
        sh.get_f64("eps_d")?,
        sh.get_u64("cycle")?,
        sh.get_i64("branch")?,
    );
    let sphi = sh.get_f64("phi")?[0];
    let mut state = Shear::new(sphi, phi_j0);
    let half = |i: usize| 2 * (scy[i] - 1) + u64::from(sbr[i] < 0);
    let spts: Vec<Point> = (0..eps.len())
        .map(|i| state.at(m, half(i), eps[i]))
        .collect();
    let names = ["p", "c_star", "f_nr", "tau_over_p", "fd"];
    let dems: Vec<Vec<f64>> = names
        .iter()
        .map(|n| dem(&sh, n))
        .collect::<Result<_, _>>()?;
    let getters: [fn(&Point) -> f64; 5] = [
        |p| p.p,
        |p| if p.p > 0.0 { p.c_star } else { f64::NAN },
        |p| p.f_nr,
        |p| p.ratio,
        |p| p.fd,
    ];
    let mut rows = Vec::new();
    for ((q, d), g) in names.iter().zip(&dems).zip(getters) {
        let model: Vec<f64> = spts.iter().map(g).collect();
        let (r, n) = rms_difference(d, &model);
        rows.push(("shear".into(), q.to_string(), r, n));
    }
    let mut t = Table::new()
        .f64("eps_d", "1", eps.to_vec())
        .u64("cycle", "1", scy.to_vec())
        .i64("branch", "1", sbr.to_vec())
        .f64("phi", "1", vec![sphi; eps.len()])
        .f64("phi_j0", "1", vec![phi_j0; eps.len()]);
    for (n, d) in names.iter().zip(dems) {
        t = t.f64(n, "1", d);
    }
    ctx.write_table("shear", &model_cols(t, &spts, true))?;
    let amplitude = eps.iter().fold(0.0f64, |a, e| a.max(e.abs()));
    Ok((
        rows,
        ShearStart {
            phi: sphi,
            phi_j0,
            amplitude,
        },
    ))
}

/// The model alone: three cycles at the series' amplitude (the paper's Fig. 11c).
fn shear_alone(ctx: &mut Ctx, m: &Model, s: ShearStart) -> Result<(), StageError> {
    let f11 = m.shear_cycles(s.phi, s.phi_j0, s.amplitude, 3, 1e-3);
    let col = |f: fn(&Point) -> f64| f11.iter().map(f).collect::<Vec<f64>>();
    ctx.write_table(
        "fig11_shear",
        &present(
            Table::new()
                .u64("half", "1", f11.iter().map(|p| p.cycle).collect())
                .f64("eps_d", "1", col(|p| p.eps_d))
                .f64("phi_j", "1", col(|p| p.phi_j))
                .f64("p", "1", col(|p| p.p))
                .f64("c_star", "1", col(|p| p.c_star))
                .f64("f_nr", "1", col(|p| p.f_nr))
                .f64("tau_over_p", "1", col(|p| p.ratio))
                .f64("fd", "1", col(|p| p.fd)),
            ALONE,
        ),
    )
}
