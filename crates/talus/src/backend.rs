//! What an accelerator backend (the GPU crate `talus-gpu`) needs from the engine: the
//! setup it mirrors (pair tables, walls, grid parameters) and an exchange of the persistent
//! state, so that the host [`Simulation`] stays the one place where insertion, outlets,
//! outputs, analyses and checkpoints happen.
//!
//! The pattern: [`Simulation::device_setup`] once; [`Simulation::device_state`] to upload;
//! the device advances some steps; [`Simulation::set_device_state`] with what it read back
//! (time and step advance as in as many CPU steps); [`Simulation::host_events`] removes
//! escaped particles and runs due pours, and says whether the particles changed, in which
//! case the device takes the state again.

use glam::DVec3;

use crate::checkpoint::{SavedBody, SavedParticle};
use crate::contact::{History, PairProps};
use crate::error::{Result, TalusError};
use crate::insert::Region;
use crate::neighbor::WallSlots;
use crate::sim::Simulation;
use crate::wall::Wall;

/// The static description of a simulation, as a backend mirrors it.
#[derive(Debug, Clone)]
pub struct DeviceSetup {
    /// Time step Δt (s).
    pub dt: f64,
    /// Gravity (m/s²).
    pub gravity: DVec3,
    /// Verlet skin (m).
    pub skin: f64,
    /// Largest reach of any pair beyond contact (m): 0 without long-range cohesion.
    pub range: f64,
    /// Largest radius present or still to pour (m).
    pub max_radius: f64,
    /// The domain, if any (required for periodic axes).
    pub domain: Option<Region>,
    /// Periodic axes.
    pub periodic: [bool; 3],
    /// Lees–Edwards shear of the periodic box, when its images slide.
    pub shear: Option<crate::boundary::Shear>,
    /// Number of materials.
    pub materials: usize,
    /// Density of each material (kg/m³).
    pub densities: Vec<f64>,
    /// Regions of the pours (the backend's grid covers them).
    pub pour_regions: Vec<Region>,
    /// `particle_pairs[a * materials + b]`: properties of materials a and b.
    pub particle_pairs: Vec<PairProps>,
    /// `wall_pairs[w * materials + m]`: wall w against material m.
    pub wall_pairs: Vec<PairProps>,
    /// The walls.
    pub walls: Vec<Wall>,
    /// Overlap fraction reported as a blow-up.
    pub max_overlap_fraction: f64,
    /// Whether orientations turn ([`crate::sim::SimConfig::orientation`]).
    pub orientation: bool,
    /// Per clump template, its components' centres in its principal frame (m, at scale 1).
    pub clump_templates: Vec<Vec<DVec3>>,
    /// Regions that remove particles (outlets), checked by [`Simulation::host_events`].
    pub outlets: Vec<Region>,
}

/// The persistent state that moves between host and device.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceState {
    /// Particles, in the host's order.
    pub particles: Vec<SavedParticle>,
    /// Pair histories keyed by (lower id, higher id), oriented as the lower id relative to
    /// the higher one.
    pub pair_hist: Vec<((u64, u64), History)>,
    /// The histories of each (particle id, wall) in contact, each with its contact's normal
    /// (one for an analytic wall, one per touching surface patch of a mesh).
    pub wall_hist: Vec<((u64, u32), WallSlots)>,
    /// The clumps, their members among the particles by id.
    pub bodies: Vec<SavedBody>,
    /// The servo walls as the backend moved them (none: the host's servos stay as they are).
    pub servos: Vec<DeviceServo>,
}

/// A servo wall's state as a backend returns it ([`crate::wall::Servo`]): where its servo has
/// moved it and how it moves now.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DeviceServo {
    /// The wall's index.
    pub wall: u32,
    /// Its displacement along its normal, towards the grains, now (m).
    pub offset: f64,
    /// Its speed towards the grains (m/s).
    pub speed: f64,
    /// The load it last measured (N).
    pub load: f64,
    /// Its speed's flips between the limits in all (the diagnosis of a gain too high).
    pub flips: u64,
}

impl Simulation {
    /// Sets up (pair table, time-step check, neighbour list, initial forces) and returns what
    /// a backend mirrors.
    pub fn device_setup(&mut self) -> Result<DeviceSetup> {
        self.setup()?;
        let nm = self.materials().len();
        let table = self.table_ref();
        let particle_pairs = (0..nm as u32)
            .flat_map(|a| (0..nm as u32).map(move |b| (a, b)))
            .map(|(a, b)| *table.particle(a, b))
            .collect();
        let wall_pairs = (0..self.walls().len())
            .flat_map(|w| (0..nm as u32).map(move |m| (w, m)))
            .map(|(w, m)| *table.wall(w, m))
            .collect();
        let cfg = self.config();
        Ok(DeviceSetup {
            dt: cfg.dt,
            gravity: cfg.gravity,
            skin: self.skin(),
            range: self.neighbor_range(),
            max_radius: self.pours().iter().map(|p| p.sizes.max_radius()).fold(self.particles().max_radius(), f64::max),
            domain: cfg.domain,
            periodic: cfg.periodic,
            shear: cfg.shear,
            materials: nm,
            densities: self.materials().iter().map(|m| m.density).collect(),
            pour_regions: self.pours().iter().map(|p| p.region).collect(),
            particle_pairs,
            wall_pairs,
            walls: self.walls().to_vec(),
            max_overlap_fraction: cfg.max_overlap_fraction,
            orientation: cfg.orientation,
            clump_templates: self
                .clumps()
                .templates()
                .iter()
                .map(|t| t.components.iter().map(|c| c.centre).collect())
                .collect(),
            outlets: self.outlets().to_vec(),
        })
    }

    /// The state to upload (sets up first if particles were added).
    pub fn device_state(&mut self) -> Result<DeviceState> {
        self.setup()?;
        let s = self.saved_state();
        let wall_hist = s.wall_hist.into_iter().filter(|(_, slots)| slots.n > 0).collect();
        Ok(DeviceState {
            particles: s.particles,
            pair_hist: s.pair_hist,
            wall_hist,
            bodies: s.bodies,
            servos: Vec::new(),
        })
    }

    /// Takes the state a backend computed after advancing `steps` steps. Time and step count
    /// advance exactly as in `steps` CPU steps; the neighbour list is rebuilt from the new
    /// positions and the forces re-evaluated (in f64) at the next [`Simulation::setup`].
    pub fn set_device_state(&mut self, state: DeviceState, steps: u64) -> Result<()> {
        let mut s = self.saved_state();
        let dt = s.dt;
        for _ in 0..steps {
            s.time += dt;
        }
        s.step += steps;
        s.particles = state.particles;
        s.pair_hist = state.pair_hist;
        s.bodies = state.bodies;
        s.wall_hist = state.wall_hist;
        s.x_ref = Vec::new();
        self.apply_saved(s).map_err(|e| TalusError::Setup(format!("state from the device: {e}")))?;
        self.place_device_servos(&state.servos)?;
        // Contact counts, wall forces and the f64 forces are evaluated afresh at the next setup.
        self.invalidate();
        Ok(())
    }

    /// Runs what only the host does between device steps: particles that left the domain or
    /// entered an outlet are removed, due pours insert their batch. Returns true when the
    /// particles changed (the device must take the state again).
    pub fn host_events(&mut self) -> Result<bool> {
        let before = (self.particles().len(), self.lost_particles(), self.outlet_removed().to_vec());
        self.setup()?;
        let n = self.particles().len();
        self.run_due_pours()?;
        let after = (self.particles().len(), self.lost_particles(), self.outlet_removed().to_vec());
        Ok(after != before || self.particles().len() != n)
    }

    /// The earliest time a pour batch is due, if any is left.
    pub fn next_pour_time(&self) -> Option<f64> {
        self.pours().iter().filter(|p| p.inserted < p.total()).map(|p| p.next_batch).reduce(f64::min)
    }
}
