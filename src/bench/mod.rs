//! Benchmarks as commands: they print measured figures, they assert nothing.

pub mod dem;
pub mod observables;
pub mod accuracy;
pub mod stability;
