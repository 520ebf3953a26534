//! The key of a stage: blake3 of its kind, its code hash, its canonical parameters and the
//! content hashes of its inputs. The ground floor of the pipeline: the store validates
//! manifests with it, the planner and the event log use it, and it uses none of them.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The parts a key is made of, recorded so that `why` can say what changed.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyParts {
    pub kind: String,
    pub code_hash: String,
    pub params: serde_json::Value,
    /// Input name → content hash of the upstream object.
    pub inputs: BTreeMap<String, String>,
}

/// The key of a stage from its parts.
pub fn key_of(parts: &KeyParts) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"memjam-key-v1\0");
    h.update(parts.kind.as_bytes());
    h.update(b"\0");
    h.update(parts.code_hash.as_bytes());
    h.update(b"\0");
    // serde_json's map is ordered: this is the canonical form.
    h.update(
        serde_json::to_string(&parts.params)
            .expect("params serialise")
            .as_bytes(),
    );
    h.update(b"\0");
    for (name, content) in &parts.inputs {
        h.update(name.as_bytes());
        h.update(b"=");
        h.update(content.as_bytes());
        h.update(b"\0");
    }
    h.finalize().to_hex().to_string()
}
