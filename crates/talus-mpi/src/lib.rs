//! # talus-mpi — distributed runs of the Talus DEM engine over MPI
//!
//! Spatial domain decomposition (Plimpton, J. Comput. Phys. 117, 1–19, 1995): the domain is
//! cut into a grid of sub-domains ([`decomp::Decomposition`]), one per rank. Each rank steps a
//! [`talus::Simulation`] that holds the particles it owns and *ghosts* of the particles other
//! ranks own within `rc = 2 r_max + skin + range` of its sub-domain (the largest listed pair
//! distance). Every step it sends its ghosts' positions and velocities to the ranks that
//! hold them (forward communication) and, after the forces, returns the forces its ghosts
//! collected (reverse communication): every pair is computed once, by the rank owning its
//! smaller-id particle, which also keeps the pair's tangential history. When any rank's list
//! needs rebuilding (a particle moved half the skin), all rebuild together: particles that
//! left their sub-domain migrate with their full state and the histories they hold, the cuts
//! move to balance particle counts if that is asked for, and the ghost layers are rebuilt.
//!
//! The same scenario gives bitwise the same trajectory for a given number of ranks (and any
//! number of threads per rank); across rank counts, forces on a particle are summed in
//! another order, so trajectories agree to round-off, which the MPI tests bound (see
//! `docs/distributed.md`).

//!
//! Everything that talks to MPI is behind this crate's `mpi` feature, so that `cargo build
//! --workspace` needs no MPI library; `cargo build --release -p talus-cli --features mpi`
//! builds `talus run` under `mpirun` (docs/distributed.md).

pub mod decomp;
#[cfg(feature = "mpi")]
mod distributed;

pub use decomp::Decomposition;
#[cfg(feature = "mpi")]
pub use distributed::*;
#[cfg(feature = "mpi")]
pub use mpi;
