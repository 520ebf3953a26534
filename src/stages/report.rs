//! report: the paper's figures from the study's stored tables, one SVG and one PNG each,
//! and `figures.json` (id, title, caption, files, and what each panel shows).
//!
//! Inputs are families, so a scene without shear (or without models) still gets the
//! figures its data can make: `comp/…` (overcompress), `iso/…` (analyse.iso), `shear/…`
//! (shear), `sheared/…` (analyse.shear), whose names after the family prefix are a
//! `stages::id::Tag` (`s{seed}@{φ_max}[@{φ}]`), and `fit/…`, `model/…` (fit, predict,
//! extract, meso — told apart by their kind; the predict input named `model/predict@paper`
//! is the prediction with the paper's constants). Everything here is content: the HTML page with run costs and
//! provenance is assembled outside the store by `memjam report`, since wall times are not.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use crate::pipeline::stage::{normalise, parse, Ctx, Params, StageError, StageKind};
use crate::report::figures::{self, Data, Focus, Run};
use crate::stages::id::{family, StageId, Tag};

pub static KINDS: [StageKind; 1] = [StageKind {
    name: "report",
    inputs: &[
        "comp/*",
        "iso/*",
        "shear/*",
        "sheared/*",
        "fit/*",
        "model/*",
    ],
    params: normalise::<Report>,
    run: report,
}];

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Report {
    /// The scene in one line; every caption starts with it.
    #[serde(default)]
    pub scene: String,
    /// The shear state Figs. 3b, 4, 11c and 13 follow.
    #[serde(default)]
    pub focus: Option<Focus>,
}

impl Params for Report {}

fn runs(ctx: &Ctx, family: &str) -> Result<Vec<Run>, StageError> {
    let mut out = Vec::new();
    for input in ctx.inputs_with_prefix(family) {
        let tag: Tag = input[family.len()..]
            .parse()
            .map_err(|e| StageError::Input(format!("input '{input}': {e}")))?;
        out.push(Run {
            seed: tag.seed,
            phi_max: tag.phi_max,
            phi: tag.phi.unwrap_or(f64::NAN),
            tables: ctx.input_tables(&input)?,
        });
    }
    Ok(out)
}

fn report(v: &Value, ctx: &mut Ctx) -> Result<(), StageError> {
    let r: Report = parse(v)?;
    let mut d = Data {
        scene: r.scene.clone(),
        focus: r.focus,
        comp: runs(ctx, family::COMP)?,
        iso: runs(ctx, family::ISO)?,
        shear: runs(ctx, family::SHEAR)?,
        sheared: runs(ctx, family::SHEARED)?,
        ..Data::default()
    };
    for input in ctx
        .inputs_with_prefix(family::FIT)
        .into_iter()
        .chain(ctx.inputs_with_prefix(family::MODEL))
    {
        let paper = input
            .strip_prefix(family::MODEL)
            .and_then(|n| n.parse::<StageId>().ok())
            == Some(StageId::PredictPaper);
        let slot = match ctx.input_kind(&input)? {
            "fit" => &mut d.fit,
            "predict" if paper => &mut d.predict_paper,
            "predict" => &mut d.predict,
            "extract" => &mut d.extract,
            "meso" => &mut d.meso,
            other => {
                return Err(StageError::Input(format!(
                    "input '{input}' is a {other} stage; fit/ and model/ take fit, predict, extract and meso"
                )))
            }
        };
        if slot.is_some() {
            return Err(StageError::Input(format!(
                "input '{input}': a second {} input",
                ctx.input_kind(&input)?
            )));
        }
        *slot = Some(ctx.input_tables(&input)?);
    }
    let mut list = Vec::new();
    for f in figures::all(&d) {
        let svg = f.svg().map_err(|e| StageError::Failed(e.to_string()))?;
        let png = f.png().map_err(|e| StageError::Failed(e.to_string()))?;
        ctx.write_file(&format!("{}.svg", f.id), svg.as_bytes())?;
        ctx.write_file(&format!("{}.png", f.id), &png)?;
        ctx.write_table(&f.id, &f.table())?;
        let panels: Vec<Value> = f
            .panels
            .iter()
            .map(|p| {
                json!({
                    "title": p.title, "x": p.x_label, "y": p.y_label, "points": p.points(),
                    "series": p.series.iter().filter(|s| !s.name.is_empty())
                        .map(|s| json!({ "name": s.name, "points": s.points.len() })).collect::<Vec<_>>(),
                })
            })
            .collect();
        list.push(json!({
            "id": f.id, "title": f.title, "caption": f.caption,
            "svg": format!("{}.svg", f.id), "png": format!("{}.png", f.id),
            "data": format!("{}.parquet", f.id),
            "width": f.svg_size().0, "height": f.svg_size().1, "panels": panels,
            "legend": f.legend_labels(), "swatches": f.legend_swatches(),
        }));
    }
    ctx.write_json("figures", &json!({ "scene": r.scene, "figures": list }))
}

#[cfg(test)]
mod tests {
    use super::{family, KINDS};

    #[test]
    fn the_report_takes_every_family_the_scene_names_its_inputs_by() {
        let f = [
            family::COMP,
            family::ISO,
            family::SHEAR,
            family::SHEARED,
            family::FIT,
            family::MODEL,
        ];
        let want: Vec<String> = f.iter().map(|f| format!("{f}*")).collect();
        assert_eq!(KINDS[0].inputs, want);
    }
}
