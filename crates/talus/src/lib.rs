//! # Talus — a Discrete Element Method engine for granular materials
//!
//! Every grain is a rigid sphere. Each step finds the pairs in contact (a cell grid and a
//! Verlet list), computes their forces from a contact law (linear spring–dashpot or
//! Hertz–Mindlin with tangential history and the Coulomb limit), and integrates Newton's
//! equations for translation and rotation with velocity Verlet. SI units and `f64` throughout.
//!
//! ```
//! use talus::{ContactLaw, Material, ParticleSpec, SimConfig, Simulation, Wall};
//! use glam::DVec3;
//!
//! let cfg = SimConfig::new(2e-7).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
//! let mut sim = Simulation::new(cfg)?;
//! let glass = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4))?;
//! sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, glass)?.rigid())?;
//! for k in 0..10 {
//!     sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.002 + 0.0025 * k as f64), 1e-3, glass))?;
//! }
//! sim.run(1000)?;
//! println!("t = {} s, {} contacts", sim.time(), sim.contact_count());
//! # Ok::<(), talus::TalusError>(())
//! ```
//!
//! Module map: [`particles`] (storage), [`material`] (materials, pair table), [`contact`]
//! (laws), [`clump`] (multi-sphere templates and rigid-body rotation), [`wall`], [`insert`] (lattices, random packs, pouring, size distributions), [`neighbor`] (broad phase, history carry-over), [`integrate`],
//! [`timestep`], [`sim`] (the step loop), [`validation`] (published benchmark cases).
#![warn(missing_docs)]

pub mod analysis;
pub mod backend;
pub mod benchmarks;
pub mod boundary;
pub mod clump;
pub mod contact;
pub mod error;
pub mod insert;
pub mod integrate;
pub mod io;
pub mod material;
pub mod neighbor;
pub mod parallel;
pub mod particles;
pub mod sim;
pub mod timestep;
mod util;
pub mod validation;
pub mod wall;

pub use io::{checkpoint, lammps};
pub use parallel::pages;

pub use checkpoint::CheckpointError;
pub use contact::{ContactLaw, Damping, NormalModel, PairProps, TangentialModel};
pub use error::{ParamValue, Result, TalusError};
pub use insert::{NewParticle, PackTarget, Pour, Region, SizeDistribution};
pub use material::{Material, MaterialId, PairOverride};
pub use particles::Particles;
pub use sim::partition;
pub use sim::{
    AddedState, Body, BoxStress, ContactInfo, MemoryUse, ParticleSpec, ShearFlow, SimConfig, Simulation, StageTimers,
    StateInsert, DOMAIN_FACES,
};
pub use timestep::CriticalStep;
pub use wall::{Wall, WallShape};

pub use glam;
