//! extract: φ_J(H) from the measured C*, f_NR and p of DEM series (section 6, Figs. 12–13).
//!
//! Inputs: `constants` (a fit stage), `iso` (an overcompress stage) with `iso_fit` (its
//! analyse.iso: the unloading fits to compare with), and `shear` (a shear stage) with
//! `start` (the analyse.iso of its source: the initial φ_J for `eq:scalejamming2`). Every
//! sample gets φ_J from each of the three inversions (NaN where an inversion is undefined:
//! C* ≤ C₀, f_NR ≤ 1 − φ_c of f_NR, p ≤ 0 — marked in `defined_*` counts, not invented),
//! and the references: the branch's fitted φ_J (isotropic unloading) or eq:scalejamming2
//! (shear). `summary` gives, per protocol and method, how many samples it covers and the
//! RMS difference from the reference, and for each pair of methods (`c_star-p`, …) the RMS
//! difference between them where both are defined.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::model::constants::{Constants, Source};
use crate::model::constitutive::Model;
use crate::model::extract::{from_c_star, from_f_nr, from_pressure};
use crate::model::rms_difference;
use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::pipeline::table::Table;
use crate::stages::columns;

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "extract",
    inputs: &["constants", "iso", "iso_fit", "shear", "start"],
    params: normalise::<Extract>,
    run: extract,
}];

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extract {
    #[serde(default = "default_source")]
    pub source: Source,
}

fn default_source() -> Source {
    Source::OursThenPaper
}

impl Params for Extract {}

fn nan(x: Option<f64>) -> f64 {
    x.unwrap_or(f64::NAN)
}

/// φ_J from C*, f_NR and p of each sample.
fn invert(k: &Constants, t: &Table) -> Result<[Vec<f64>; 3], StageError> {
    let (phi, cs, f) = (t.get_f64("phi")?, t.get_f64("c_star")?, t.get_f64("f_nr")?);
    let (p, c) = (t.get_f64("p")?, t.get_f64("c")?);
    let n = phi.len();
    Ok([
        (0..n).map(|i| nan(from_c_star(k, phi[i], cs[i]))).collect(),
        (0..n).map(|i| nan(from_f_nr(k, phi[i], f[i]))).collect(),
        (0..n)
            .map(|i| nan(from_pressure(k, phi[i], c[i], p[i])))
            .collect(),
    ])
}

/// (samples compared, RMS difference).
fn compare(got: &[f64], reference: &[f64]) -> (u64, f64) {
    let (rms, n) = rms_difference(got, reference);
    (n, rms)
}

/// Per method: samples where it is defined, and its RMS difference from `reference`; then
/// each pair of methods against each other where both are defined.
fn score(summary: &mut Vec<Scored>, protocol: &str, got: &[Vec<f64>; 3], reference: &[f64]) {
    let names = ["c_star", "f_nr", "p"];
    for (name, g) in names.iter().zip(got) {
        let defined = g.iter().filter(|x| x.is_finite()).count() as u64;
        let (n, rms) = compare(g, reference);
        summary.push((protocol.into(), name.to_string(), defined, n, rms));
    }
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let (n, rms) = compare(&got[i], &got[j]);
        summary.push((
            protocol.into(),
            format!("{}-{}", names[i], names[j]),
            n,
            n,
            rms,
        ));
    }
}

fn first_phi_j(t: &Table) -> Result<Vec<(u64, f64)>, StageError> {
    let (cy, ok, pj) = (
        t.get_u64("cycle")?,
        t.get_bool("converged")?,
        t.get_f64("phi_j")?,
    );
    Ok((0..t.rows())
        .filter(|&i| ok[i])
        .map(|i| (cy[i], pj[i]))
        .collect())
}

fn extract(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let a: Extract = parse(v)?;
    let table = ctx.input_table("constants", "constants")?;
    let thresholds = ctx.input_table("constants", "thresholds").ok();
    let (k, _) = Constants::select(a.source, &table, thresholds.as_ref())
        .map_err(|e| StageError::Input(e.to_string()))?;
    let m = Model::new(k.clone());
    let mut summary = Vec::new();
    extract_iso(ctx, &k, &mut summary)?;
    extract_shear(ctx, &k, &m, &mut summary)?;
    ctx.write_table(
        "summary",
        &columns::describe(Table::new()
            .str("protocol", summary.iter().map(|r| r.0.clone()).collect())
            .str("method", summary.iter().map(|r| r.1.clone()).collect())
            .u64("defined", "1", summary.iter().map(|r| r.2).collect())
            .u64("compared", "1", summary.iter().map(|r| r.3).collect())
            .f64(
                "rms_vs_reference",
                "1",
                summary.iter().map(|r| r.4).collect(),
            ), &[
                ("method", "the observable phi_J(H) is inverted from (c_star, f_nr, p)"),
                ("defined", "samples where the inversion is defined"),
                ("compared", "samples compared with the reference"),
                ("rms_vs_reference", "RMS of phi_J(H) minus the reference (the unloading fit's phi_J, or eq:scalejamming2)"),
            ]),
    )
}

/// One row of the `summary` table: (protocol, method, defined, compared, RMS vs reference).
type Scored = (String, String, u64, u64, f64);

/// φ_J(H) inverted from the isotropic series, against the unloading branches' fitted φ_J.
fn extract_iso(ctx: &mut Ctx, k: &Constants, summary: &mut Vec<Scored>) -> Result<(), StageError> {
    let iso = ctx.input_table("iso", "series")?;
    let fits = first_phi_j(&ctx.input_table("iso_fit", "phi_j")?)?;
    let (cycle, branch) = (iso.get_u64("cycle")?, iso.get_i64("branch")?);
    let reference: Vec<f64> = (0..iso.rows())
        .map(|i| {
            let f = fits.iter().find(|f| f.0 == cycle[i]).map(|f| f.1);
            if branch[i] == -1 {
                nan(f)
            } else {
                f64::NAN
            }
        })
        .collect();
    let got = invert(k, &iso)?;
    score(summary, "isotropic", &got, &reference);
    let [a1, a2, a3] = got;
    ctx.write_table(
        "iso",
        &columns::describe(Table::new()
            .f64("phi", "1", iso.get_f64("phi")?.to_vec())
            .u64("cycle", "1", cycle.to_vec())
            .i64("branch", "1", branch.to_vec())
            .f64("phi_j_c_star", "1", a1)
            .f64("phi_j_f_nr", "1", a2)
            .f64("phi_j_p", "1", a3)
            .f64("phi_j_unloading_fit", "1", reference), &[
                ("phi_j_c_star", "phi_J(H) inverted from C* through eq:cstareqn (NULL: not invertible there)"),
                ("phi_j_f_nr", "phi_J(H) inverted from f_NR through eq:fNReqn"),
                ("phi_j_p", "phi_J(H) inverted from p through eq:pstareqn"),
                ("phi_j_unloading_fit", "phi_J fitted on the sample's unloading branch (analyse.iso; NULL off the unloading)"),
            ]),
    )?;

    Ok(())
}

/// φ_J(H) inverted from the shear series, against eq:scalejamming2 along its first loading.
fn extract_shear(
    ctx: &mut Ctx,
    k: &Constants,
    m: &Model,
    summary: &mut Vec<Scored>,
) -> Result<(), StageError> {
    let sh = ctx.input_table("shear", "series")?;
    let start = first_phi_j(&ctx.input_table("start", "phi_j")?)?;
    let phi_j0 = start
        .iter()
        .find(|f| f.0 == 1)
        .map(|f| f.1)
        .ok_or_else(|| StageError::Input("start has no converged first-cycle φ_J".into()))?;
    let eps = sh.get_f64("eps_d")?;
    // eq:scalejamming2 along the first loading (the law of the first shear only).
    let (scy, sbr) = (sh.get_u64("cycle")?, sh.get_i64("branch")?);
    let model: Vec<f64> = (0..sh.rows())
        .map(|i| {
            if scy[i] == 1 && sbr[i] == 1 {
                m.phi_j_shear(phi_j0, eps[i].abs())
            } else {
                f64::NAN
            }
        })
        .collect();
    let got = invert(k, &sh)?;
    score(summary, "shear", &got, &model);
    let [b1, b2, b3] = got;
    ctx.write_table(
        "shear",
        &columns::describe(Table::new()
            .f64("eps_d", "1", eps.to_vec())
            .u64("cycle", "1", scy.to_vec())
            .i64("branch", "1", sbr.to_vec())
            .f64("phi_j_c_star", "1", b1)
            .f64("phi_j_f_nr", "1", b2)
            .f64("phi_j_p", "1", b3)
            .f64("phi_j_scalejamming2", "1", model), &[
                ("phi_j_c_star", "phi_J(H) inverted from C* through eq:cstareqn (NULL: not invertible there)"),
                ("phi_j_f_nr", "phi_J(H) inverted from f_NR through eq:fNReqn"),
                ("phi_j_p", "phi_J(H) inverted from p through eq:pstareqn"),
                ("phi_j_scalejamming2", "phi_J under shear by eq:scalejamming2 along the first loading (NULL elsewhere)"),
            ]),
    )?;
    Ok(())
}
