//! memjam: a deterministic, content-addressed reproduction of Kumar & Luding,
//! *Memory of jamming – multiscale models for soft and granular matter*.
//!
//! Layers, each depending only on those listed after it: `stages` (the study's steps as
//! pipeline stages) → `pipeline` (keys, store, event log, scheduler; knows no physics) and
//! `bench` (measured commands) → `measure` (observables of one state) → `dem` (the particle
//! engine) → `material`.
//! See ARCHITECTURE.md for the whole plan.

// Index loops over 3-vectors read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod dem;
pub mod fit;
pub mod material;
pub mod measure;
pub mod model;
pub mod pipeline;
pub mod report;
pub mod stages;
