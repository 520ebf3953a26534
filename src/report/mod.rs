//! What users read: the constants table as text and JSON, exported states, the paper's
//! figures from our runs (`plot` draws, `figures` decides what to show) and the report.

pub mod assemble;
pub mod compare;
pub mod constants;
pub mod figures;
pub mod names;
pub mod page;
pub mod plot;
pub mod rate_law;
