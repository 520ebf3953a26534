//! memjam: a deterministic, content-addressed reproduction of Kumar & Luding,
//! *Memory of jamming – multiscale models for soft and granular matter*.
//!
//! Layers, each depending only on those listed after it (the binary's `cli` sits on top):
//! `bench` (measured commands) → `stages` (the study's steps as pipeline stages) →
//! `pipeline` (keys, store, event log, scheduler; knows no physics) and `report` (figures,
//! the constants table) → `formats` (particle states in and out of other tools' files) →
//! `model` (the paper's models) → `fit` (least squares and
//! the paper's relations) → `measure` (observables of one state) → `dem` (the particle
//! engine) → `material`. Two arrows run sideways, not up: `report::assemble` reads the
//! store (it writes the page around a stored report), and `dem::state` holds the drive's
//! leg in progress (a checkpoint resumes inside a leg). `pipeline::table` (typed columns
//! with units ⇄ Parquet) is the one piece of `pipeline` that `model` and `report` use: the
//! data type the layers exchange, which knows neither the store nor the physics.
//! See ARCHITECTURE.md for the whole plan.

// Index loops over 3-vectors read like the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod dem;
pub mod fit;
pub mod formats;
pub mod material;
pub mod measure;
pub mod model;
pub mod pipeline;
pub mod report;
pub mod stages;
