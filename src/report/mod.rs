//! What users read: the constants table as text and JSON (the figures and the HTML report
//! come with issue 8).

pub mod constants;
pub mod export;
