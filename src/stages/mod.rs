//! The stage kinds memjam knows, and their code hashes (baked in by build.rs from the
//! closures it derives from the code: see `pipeline/codehash`).

pub mod analyse;
pub mod columns;
pub mod cost;
pub mod extract;
pub mod fit;
pub mod id;
pub mod meso;
pub mod predict;
pub mod report;
pub mod scene;
pub mod study;
pub mod toy;

use crate::pipeline::plan::{Catalog, Expanded};
use crate::pipeline::stage::StageKind;

include!(concat!(env!("OUT_DIR"), "/code_hashes.rs"));

/// Every registered stage kind.
pub fn registry() -> Vec<&'static StageKind> {
    [
        &study::prepare::KIND,
        &study::overcompress::KIND,
        &study::relax::KIND,
        &study::shear::KIND,
        &analyse::iso::KIND,
        &analyse::shear::KIND,
    ]
    .into_iter()
    .chain(fit::KINDS.iter())
    .chain(predict::KINDS.iter())
    .chain(extract::KINDS.iter())
    .chain(meso::KINDS.iter())
    .chain(report::KINDS.iter())
    .chain(toy::KINDS.iter())
    .collect()
}

pub fn lookup(name: &str) -> Option<&'static StageKind> {
    registry().into_iter().find(|k| k.name == name)
}

/// The catalog pipeline files are read against.
pub struct Stages;

impl Catalog for Stages {
    fn kind(&self, name: &str) -> Option<&'static StageKind> {
        lookup(name)
    }

    fn expand(&self, scene: &toml::Table) -> Result<Expanded, (String, String)> {
        scene::expand(scene)
    }

    fn cost(&self, kind: &str) -> Option<crate::pipeline::plan::CostFn> {
        cost::model(kind)
    }

    fn resolve(
        &self,
        kind: &str,
        params: &mut serde_json::Value,
        dir: &std::path::Path,
    ) -> Result<(), String> {
        match kind {
            "prepare" => {
                let mut p: study::prepare::Prepare =
                    serde_json::from_value(params.clone()).map_err(|e| e.to_string())?;
                if let Some(st) = &mut p.start {
                    crate::formats::import::resolve(st, dir, p.n, &p.material)?;
                    params["start"] = serde_json::to_value(st).map_err(|e| e.to_string())?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// The code hash of a stage kind. Every registered kind has one (a test checks it).
pub fn code_hash(kind: &str) -> String {
    CODE_HASHES
        .iter()
        .find(|(k, _)| *k == kind)
        .map(|(_, h)| h.to_string())
        .unwrap_or_else(|| panic!("stage kind '{kind}' has no code hash: build.rs found no `StageKind {{ name: \"{kind}\", … }}`"))
}
