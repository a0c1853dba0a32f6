//! Files the engine reads and writes itself: checkpoints ([`checkpoint`]) and LAMMPS data
//! files ([`lammps`]).

pub mod checkpoint;
pub mod lammps;
