//! Benchmarks as commands: they print measured figures, they assert nothing.

pub mod accuracy;
pub mod calibrate;
pub mod collision;
pub mod criteria;
pub mod dem;
pub mod lammps;
pub mod observables;
pub mod protocol;
pub mod rate_law;
pub mod stability;
