//! The stage kinds memjam knows, and their code hashes (baked in by build.rs from
//! `closures.txt`).

pub mod toy;

use crate::pipeline::stage::StageKind;

include!(concat!(env!("OUT_DIR"), "/code_hashes.rs"));

/// Every registered stage kind.
pub fn registry() -> Vec<&'static StageKind> {
    toy::KINDS.iter().collect()
}

pub fn lookup(name: &str) -> Option<&'static StageKind> {
    toy::KINDS.iter().find(|k| k.name == name)
}

/// The code hash of a stage kind. Every registered kind has one (a test checks it).
pub fn code_hash(kind: &str) -> String {
    CODE_HASHES
        .iter()
        .find(|(k, _)| *k == kind)
        .map(|(_, h)| h.to_string())
        .unwrap_or_else(|| panic!("stage kind '{kind}' has no code closure in closures.txt"))
}
