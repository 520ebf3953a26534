//! Particle states in the files of the tools our users have: out (`export`: ParaView's
//! VTU, OVITO's extended XYZ, LAMMPS data files and dumps) and in (`import`: a LAMMPS data
//! file or an extended XYZ file, the starting packing of someone else's study).

pub mod export;
pub mod import;
