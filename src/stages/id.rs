//! What a stage of a scene is: its kind and the parameters that tell it apart from its
//! siblings (seed, φ_max, φ). The one place a stage name is written (`Display`) and read back
//! (`FromStr`): the scene names its stages with it, the report stage reads its inputs' labels
//! with it, the benches find their stages with it.

use std::fmt;
use std::str::FromStr;

use crate::fit::label;

/// `s{seed}@{φ_max}[@{φ}]`: one seed's branch to φ_max, or one state on it (φ written by
/// [`label`], six decimals at most).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tag {
    pub seed: u64,
    pub phi_max: f64,
    pub phi: Option<f64>,
}

impl fmt::Display for Tag {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "s{}@{}", self.seed, label(self.phi_max))?;
        match self.phi {
            Some(phi) => write!(f, "@{}", label(phi)),
            None => Ok(()),
        }
    }
}

impl FromStr for Tag {
    type Err = String;
    fn from_str(s: &str) -> Result<Tag, String> {
        let bad = || format!("'{s}' is not s{{seed}}@{{φ_max}}[@{{φ}}]");
        let mut it = s.split('@');
        let seed = it
            .next()
            .and_then(|x| x.strip_prefix('s'))
            .and_then(|x| x.parse().ok())
            .ok_or_else(bad)?;
        let phi_max = it.next().and_then(|x| x.parse().ok()).ok_or_else(bad)?;
        let phi = match it.next() {
            Some(x) => Some(x.parse().map_err(|_| bad())?),
            None => None,
        };
        if it.next().is_some() {
            return Err(bad());
        }
        Ok(Tag { seed, phi_max, phi })
    }
}

/// A stage of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StageId {
    Prepare {
        seed: u64,
    },
    /// M cycles to φ_max (`tag.phi` is None).
    Overcompress(Tag),
    /// φ_J per unloading branch of one overcompress (`tag.phi` is None).
    AnalyseIso(Tag),
    /// A saved state relaxed, sheared, and the shear's analysis (`tag.phi` is Some).
    Relax(Tag),
    Shear(Tag),
    AnalyseShear(Tag),
    Fit,
    Meso,
    Predict,
    PredictPaper,
    Extract,
    Report,
}

impl StageId {
    /// The stages a scene has one of.
    pub const ONE_PER_SCENE: [StageId; 6] = [
        StageId::Fit,
        StageId::Meso,
        StageId::Predict,
        StageId::PredictPaper,
        StageId::Extract,
        StageId::Report,
    ];

    fn branch(seed: u64, phi_max: f64, phi: Option<f64>) -> Tag {
        Tag { seed, phi_max, phi }
    }
    pub fn overcompress(seed: u64, phi_max: f64) -> StageId {
        StageId::Overcompress(Self::branch(seed, phi_max, None))
    }
    pub fn analyse_iso(seed: u64, phi_max: f64) -> StageId {
        StageId::AnalyseIso(Self::branch(seed, phi_max, None))
    }
    pub fn relax(seed: u64, phi_max: f64, phi: f64) -> StageId {
        StageId::Relax(Self::branch(seed, phi_max, Some(phi)))
    }
    pub fn shear(seed: u64, phi_max: f64, phi: f64) -> StageId {
        StageId::Shear(Self::branch(seed, phi_max, Some(phi)))
    }
    pub fn analyse_shear(seed: u64, phi_max: f64, phi: f64) -> StageId {
        StageId::AnalyseShear(Self::branch(seed, phi_max, Some(phi)))
    }

    /// The seed of a stage that has one.
    pub fn seed(&self) -> Option<u64> {
        match self {
            StageId::Prepare { seed } => Some(*seed),
            StageId::Overcompress(t)
            | StageId::AnalyseIso(t)
            | StageId::Relax(t)
            | StageId::Shear(t)
            | StageId::AnalyseShear(t) => Some(t.seed),
            _ => None,
        }
    }

    /// The name of the report stage's input that carries this stage (its figure family and
    /// the stage's tag), if the report draws it.
    pub fn report_input(&self) -> Option<String> {
        match self {
            StageId::Overcompress(t) => Some(format!("{}{t}", family::COMP)),
            StageId::AnalyseIso(t) => Some(format!("{}{t}", family::ISO)),
            StageId::Shear(t) => Some(format!("{}{t}", family::SHEAR)),
            StageId::AnalyseShear(t) => Some(format!("{}{t}", family::SHEARED)),
            StageId::Fit => Some(format!("{}{self}", family::FIT)),
            StageId::Meso | StageId::Predict | StageId::PredictPaper | StageId::Extract => {
                Some(format!("{}{self}", family::MODEL))
            }
            StageId::Prepare { .. } | StageId::Relax(_) | StageId::Report => None,
        }
    }
}

/// The report stage's input families: an input's name is its family and the stage's tag.
pub mod family {
    pub const COMP: &str = "comp/";
    pub const ISO: &str = "iso/";
    pub const SHEAR: &str = "shear/";
    pub const SHEARED: &str = "sheared/";
    pub const FIT: &str = "fit/";
    pub const MODEL: &str = "model/";
}

impl fmt::Display for StageId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StageId::Prepare { seed } => write!(f, "prepare@s{seed}"),
            StageId::Overcompress(t) => write!(f, "comp@{t}"),
            StageId::AnalyseIso(t) | StageId::AnalyseShear(t) => write!(f, "analyse@{t}"),
            StageId::Relax(t) => write!(f, "relax@{t}"),
            StageId::Shear(t) => write!(f, "shear@{t}"),
            StageId::Fit => f.write_str("fit"),
            StageId::Meso => f.write_str("meso"),
            StageId::Predict => f.write_str("predict"),
            StageId::PredictPaper => f.write_str("predict@paper"),
            StageId::Extract => f.write_str("extract"),
            StageId::Report => f.write_str("report"),
        }
    }
}

impl FromStr for StageId {
    type Err = String;
    fn from_str(s: &str) -> Result<StageId, String> {
        if let Some(id) = StageId::ONE_PER_SCENE
            .into_iter()
            .find(|id| id.to_string() == s)
        {
            return Ok(id);
        }
        let (kind, rest) = s
            .split_once('@')
            .ok_or_else(|| format!("'{s}' is not a scene's stage name"))?;
        let tag = || rest.parse::<Tag>().map_err(|e| format!("stage '{s}': {e}"));
        let need = |t: Tag, with_phi: bool| {
            if t.phi.is_some() == with_phi {
                Ok(t)
            } else {
                Err(format!(
                    "stage '{s}': {kind} takes {}",
                    if with_phi {
                        "s{seed}@{φ_max}@{φ}"
                    } else {
                        "s{seed}@{φ_max}"
                    }
                ))
            }
        };
        match kind {
            "prepare" => rest
                .strip_prefix('s')
                .and_then(|x| x.parse().ok())
                .map(|seed| StageId::Prepare { seed })
                .ok_or_else(|| format!("stage '{s}': prepare takes s{{seed}}")),
            "comp" => Ok(StageId::Overcompress(need(tag()?, false)?)),
            "analyse" => {
                let t = tag()?;
                Ok(match t.phi {
                    Some(_) => StageId::AnalyseShear(t),
                    None => StageId::AnalyseIso(t),
                })
            }
            "relax" => Ok(StageId::Relax(need(tag()?, true)?)),
            "shear" => Ok(StageId::Shear(need(tag()?, true)?)),
            _ => Err(format!("'{s}' is not a scene's stage name")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_reads_back_as_the_stage_it_names() {
        let per_seed = [
            StageId::Prepare { seed: 3 },
            StageId::overcompress(1, 0.82),
            StageId::analyse_iso(1, 0.82),
            StageId::relax(2, 0.73, 0.6584),
            StageId::shear(2, 0.73, 0.6584),
            StageId::analyse_shear(2, 0.73, 0.6584),
        ];
        for id in per_seed.into_iter().chain(StageId::ONE_PER_SCENE) {
            assert_eq!(id.to_string().parse::<StageId>(), Ok(id), "{id}");
        }
        assert_eq!(
            StageId::shear(2, 0.73, 0.6584).to_string(),
            "shear@s2@0.73@0.6584"
        );
        assert_eq!(
            StageId::analyse_shear(1, 0.82, 0.66)
                .report_input()
                .unwrap(),
            "sheared/s1@0.82@0.66"
        );
        assert_eq!(
            StageId::PredictPaper.report_input().unwrap(),
            "model/predict@paper"
        );
        for bad in [
            "comp@s1@0.82@0.66",
            "shear@s1@0.82",
            "prepare@1",
            "comp@x@0.8",
            "nope",
        ] {
            assert!(bad.parse::<StageId>().is_err(), "{bad}");
        }
        assert_eq!(
            "s4@0.8@0.661".parse::<Tag>(),
            Ok(Tag {
                seed: 4,
                phi_max: 0.8,
                phi: Some(0.661)
            })
        );
        for bad in ["s4@0.8@0.661@1", "s1", "x1@0.8"] {
            assert!(bad.parse::<Tag>().is_err(), "{bad}");
        }
    }
}
