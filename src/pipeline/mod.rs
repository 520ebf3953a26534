//! The content-addressed, event-sourced stage store and its scheduler.
//!
//! A stage instance's key is blake3(stage kind, the kind's code hash, canonical parameters,
//! the content hashes of its input objects); its outputs live under that key as an immutable
//! object. Keying on input *content* gives early cutoff: an upstream rerun that produces the
//! same bytes leaves its consumers cached. Everything a user asks (status, history, why,
//! provenance) is derived from the append-only event log. This layer knows nothing of the
//! physics: stage kinds plug in through [`stage::StageKind`].

pub mod codehash;
pub mod events;
pub mod host;
pub mod key;
pub mod plan;
pub mod progress;
pub mod queries;
pub mod run;
pub mod slurm;
pub mod stage;
pub mod store;
pub mod table;

/// The first 12 characters of a key or hash, for messages; never panics on a malformed one.
pub fn short(key: &str) -> &str {
    key.get(..12).unwrap_or(key)
}

/// Whether `s` is a 64-digit lowercase hex string (a blake3 key or hash).
pub fn is_hash(s: &str) -> bool {
    s.len() == 64
        && s.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}
