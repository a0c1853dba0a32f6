//! The simulation: persistent state (materials, particles, walls, contact history, time) plus
//! scratch (pair table, timers), and the step loop.

use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};

use crate::boundary::Periodic;
use crate::contact::{contact_force, elastic_energy, ContactInput, ContactLaw, History, PairProps, RollingModel};
use crate::error::{positive, Result, TalusError};
use crate::insert::{NewParticle, Pour, Region};
use crate::integrate;
use crate::material::{Material, MaterialId, PairOverride, PairTable};
use crate::neighbor::WallSlots;
use crate::neighbor::{HistMut, NeighborList};
use crate::particles::Particles;
use crate::shared::{Buffers, Chunks, Shared};
use crate::timestep::{critical_step, CriticalStep, SAFETY_FRACTION};
use crate::wall::{Wall, WallContact, WallShape};

#[path = "lanes.rs"]
mod lanes;
#[path = "partition.rs"]
pub mod partition;

/// Global settings of a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Time step Δt (s).
    pub dt: f64,
    /// Gravitational acceleration (m/s²).
    pub gravity: DVec3,
    /// Verlet skin (m); `None` picks a quarter of the largest radius at the first step.
    pub skin: Option<f64>,
    /// Contact law of every material pair without an override.
    pub contact_law: ContactLaw,
    /// Run even when Δt exceeds the safety fraction of the critical step.
    pub allow_unstable_dt: bool,
    /// Particles whose centre leaves this box are removed (and counted) at the next
    /// neighbour-list build; `None` keeps every particle.
    pub domain: Option<Region>,
    /// Periodic axes (x, y, z) of the domain, which is then required: positions wrap around
    /// and particles interact across the faces.
    pub periodic: [bool; 3],
    /// An overlap above this fraction of the smaller radius is reported as a blow-up
    /// (`f64::INFINITY` switches the check off).
    pub max_overlap_fraction: f64,
    /// Threads of the force and integration stages (1: serial). Results are bitwise the same
    /// for any number.
    pub threads: usize,
    /// Advance every particle's orientation quaternion (on by default). Spheres do not need it
    /// for their dynamics, only for output that shows how grains turned; off, orientations stay
    /// where they are and each step skips a rotation per particle (as LAMMPS's `fix
    /// nve/sphere`, which integrates no orientation).
    pub orientation: bool,
}

impl SimConfig {
    /// Defaults: no gravity, Hertz–Mindlin, automatic skin, blow-up at an overlap of 30 % of
    /// the radius.
    pub fn new(dt: f64) -> Self {
        SimConfig {
            dt,
            gravity: DVec3::ZERO,
            skin: None,
            contact_law: ContactLaw::hertz_mindlin(),
            allow_unstable_dt: false,
            max_overlap_fraction: 0.3,
            threads: 1,
            domain: None,
            periodic: [false; 3],
            orientation: true,
        }
    }
    /// Sets gravity.
    pub fn gravity(mut self, g: DVec3) -> Self {
        self.gravity = g;
        self
    }
    /// Sets the default contact law.
    pub fn contact_law(mut self, law: ContactLaw) -> Self {
        self.contact_law = law;
        self
    }
    /// Sets the Verlet skin (m).
    pub fn skin(mut self, skin: f64) -> Self {
        self.skin = Some(skin);
        self
    }
    /// Runs the force and integration stages on `n` threads (results are bitwise the same
    /// for any number).
    pub fn threads(mut self, n: usize) -> Self {
        self.threads = n;
        self
    }

    /// Allows a time step above the safety fraction of the critical one.
    pub fn allow_unstable_dt(mut self, allow: bool) -> Self {
        self.allow_unstable_dt = allow;
        self
    }
}

/// What a new particle looks like.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleSpec {
    /// Centre (m).
    pub position: DVec3,
    /// Velocity (m/s).
    pub velocity: DVec3,
    /// Angular velocity (rad/s).
    pub angular_velocity: DVec3,
    /// Radius (m).
    pub radius: f64,
    /// Material.
    pub material: MaterialId,
    /// Frozen in place: not integrated, but felt by others as an immovable body.
    pub fixed: bool,
}

impl ParticleSpec {
    /// A particle at rest.
    pub fn new(position: DVec3, radius: f64, material: MaterialId) -> Self {
        ParticleSpec { position, velocity: DVec3::ZERO, angular_velocity: DVec3::ZERO, radius, material, fixed: false }
    }
    /// Sets the velocity.
    pub fn velocity(mut self, v: DVec3) -> Self {
        self.velocity = v;
        self
    }
    /// Sets the angular velocity.
    pub fn angular_velocity(mut self, w: DVec3) -> Self {
        self.angular_velocity = w;
        self
    }
    /// Makes the particle fixed.
    pub fn fixed(mut self) -> Self {
        self.fixed = true;
        self
    }
}

/// The other side of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// A particle, by stable id.
    Particle(u64),
    /// A wall, by index.
    Wall(usize),
}

/// One contact as seen now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactInfo {
    /// Stable id of the first particle.
    pub a: u64,
    /// The other body.
    pub b: Body,
    /// Contact point (m), midway through the overlap.
    pub point: DVec3,
    /// Unit normal from `b` to `a`.
    pub normal: DVec3,
    /// Overlap δ (m).
    pub overlap: f64,
    /// Normal force on `a` (N, positive repulsive).
    pub normal_force: f64,
    /// Tangential force on `a` (N).
    pub tangential_force: DVec3,
}

/// The faces of the domain, in the order of [`Simulation::lost_by_face`].
pub const DOMAIN_FACES: [&str; 6] = ["x min", "x max", "y min", "y max", "z min", "z max"];

/// Where a particle that leaves goes: out of the domain through a face, or into an outlet.
enum Fate {
    /// Through this face of the domain ([`DOMAIN_FACES`]).
    Leaves(usize),
    /// Into this outlet.
    Outlet(usize),
}

/// Wall-clock time spent in each stage of the step since the simulation was built.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimers {
    /// Neighbour-list builds.
    pub neighbor: Duration,
    /// Particle–particle forces.
    pub pair_forces: Duration,
    /// Particle–wall forces.
    pub wall_forces: Duration,
    /// Kicks and drifts.
    pub integrate: Duration,
}

/// Heap memory held by a simulation's arrays (bytes, by capacity), by part; see
/// [`Simulation::memory`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryUse {
    /// The particle arrays.
    pub particles: usize,
    /// The neighbour list: offsets, partners, reference positions, the cell grid.
    pub neighbor_list: usize,
    /// Contact history of the listed pairs.
    pub pair_history: usize,
    /// Particle–wall pairs with their histories, and the wall stage's results.
    pub walls: usize,
    /// Scratch of the force stage (contributions that cross force blocks).
    pub scratch: usize,
}

impl MemoryUse {
    /// Everything.
    pub fn total(&self) -> usize {
        self.particles + self.neighbor_list + self.pair_history + self.walls + self.scratch
    }
}

/// Bytes a vector holds (its capacity).
pub(crate) fn held<T>(v: &Vec<T>) -> usize {
    v.capacity() * std::mem::size_of::<T>()
}

/// A DEM simulation of spheres and walls.
///
/// ```
/// use talus::{Material, ParticleSpec, SimConfig, Simulation, Wall};
/// use glam::DVec3;
/// let mut sim = Simulation::new(SimConfig::new(2e-7).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
/// let glass = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
/// sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, glass).unwrap()).unwrap();
/// sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.0011), 1e-3, glass)).unwrap();
/// sim.run(100).unwrap();
/// assert!(sim.particles().positions()[0].z < 0.0011);
/// ```
#[derive(Debug, Clone)]
pub struct Simulation {
    config: SimConfig,
    materials: Vec<Material>,
    overrides: Vec<((MaterialId, MaterialId), PairOverride)>,
    particles: Particles,
    walls: Vec<Wall>,
    neighbors: NeighborList,
    table: Option<PairTable>,
    ready: bool,
    time: f64,
    step: u64,
    next_id: u64,
    wall_force: Vec<DVec3>,
    wall_torque: Vec<DVec3>,
    contact_count: usize,
    pair_contact_count: usize,
    max_overlap_ratio: f64,
    timers: StageTimers,
    failed: Option<TalusError>,
    pours: Vec<Pour>,
    /// Particles removed for leaving the domain, by the face they crossed ([`DOMAIN_FACES`]).
    lost: [u64; 6],
    outlets: Vec<Region>,
    removed: Vec<(u64, f64)>,
    /// Worker threads (`None`: serial).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    /// Contributions of pairs that cross force blocks, one buffer per block (kept between steps).
    pair_cross: Buffers<CrossBuf>,
    /// One force block's forces and torques per thread, for force blocks with the opening pass
    /// fused (see [`pair_forces`]): kept between steps, so that no step allocates them.
    block_forces: Buffers<BlockForces>,
    /// The threaded force stage's flags and results per block (kept between steps).
    block_sched: BlockSched,
    /// Every pair through the general kernel, never the fast path (for tests).
    general_path: bool,
    /// Per-wall-pair results of the threaded wall stage.
    wall_out: Vec<WallOut>,
    /// The threaded wall stage's worst overlap per chunk of wall pairs, and one contact
    /// buffer per thread (the serial stage uses the first; kept between steps, so that no
    /// step allocates them).
    wall_worst: Vec<(f64, usize)>,
    wall_bufs: Buffers<Vec<WallContact>>,
    /// The last step's closing half kick is still to do (only between the steps of one
    /// [`Simulation::run`]).
    kick_pending: bool,
    /// The next step's opening pass already ran inside the force stage (see
    /// [`Simulation::compute_forces_then`]): the first particle it found non-finite and whether
    /// one moved half the skin. The clock has not advanced yet.
    opened: Option<Opened>,
    /// Trailing particles that are ghosts of a distributed run (see [`crate::partition`]).
    pub(crate) ghosts: usize,
    /// Set by [`Simulation::install`]: the particles are one process's share of a distributed
    /// run, stepped by [`Simulation::begin_step`] and its companions only.
    pub(crate) partitioned: bool,
    /// An in-place repartition between its phases (see [`crate::partition`]).
    pub(crate) repart: Option<partition::Repart>,
}

impl Simulation {
    /// An empty simulation.
    pub fn new(config: SimConfig) -> Result<Self> {
        positive("simulation", "dt", config.dt)?;
        if !config.gravity.is_finite() {
            return Err(TalusError::InvalidParameter {
                object: "simulation".into(),
                field: "gravity",
                value: config.gravity.into(),
                problem: "every component must be a finite number".into(),
            });
        }
        if let Some(s) = config.skin {
            if !(s.is_finite() && s >= 0.0) {
                return Err(TalusError::InvalidParameter {
                    object: "simulation".into(),
                    field: "skin",
                    value: s.into(),
                    problem: "must be finite and >= 0".into(),
                });
            }
        }
        if config.max_overlap_fraction.is_nan() || config.max_overlap_fraction <= 0.0 {
            return Err(TalusError::InvalidParameter {
                object: "simulation".into(),
                field: "max_overlap_fraction",
                value: config.max_overlap_fraction.into(),
                problem: "must be > 0 (infinity switches the check off)".into(),
            });
        }
        config.contact_law.validate("default contact law")?;
        let pool = thread_pool(config.threads)?;
        Ok(Simulation {
            config,
            materials: Vec::new(),
            overrides: Vec::new(),
            particles: Particles::default(),
            walls: Vec::new(),
            neighbors: NeighborList::new(0.0),
            table: None,
            ready: false,
            time: 0.0,
            step: 0,
            next_id: 0,
            wall_force: Vec::new(),
            wall_torque: Vec::new(),
            contact_count: 0,
            pair_contact_count: 0,
            max_overlap_ratio: 0.0,
            timers: StageTimers::default(),
            failed: None,
            pours: Vec::new(),
            lost: [0; 6],
            outlets: Vec::new(),
            removed: Vec::new(),
            pool,
            pair_cross: Buffers::default(),
            block_forces: Buffers::default(),
            block_sched: BlockSched::default(),
            general_path: false,
            wall_out: Vec::new(),
            wall_worst: Vec::new(),
            wall_bufs: Buffers::default(),
            kick_pending: false,
            opened: None,
            ghosts: 0,
            partitioned: false,
            repart: None,
        })
    }

    /// Sends every particle pair through the general contact kernel, never the fast path of
    /// plain laws (`lanes`); both give the same bits, which tests check.
    #[doc(hidden)]
    pub fn use_general_path(&mut self, on: bool) {
        self.general_path = on;
    }

    /// Runs on `n` threads from now on (1: serial); the trajectory is bitwise the same.
    pub fn set_threads(&mut self, n: usize) -> Result<()> {
        self.pool = thread_pool(n)?;
        self.config.threads = n;
        Ok(())
    }

    /// Adds a material and returns its index.
    pub fn add_material(&mut self, m: Material) -> Result<MaterialId> {
        m.validate()?;
        self.materials.push(m);
        self.table = None;
        Ok(MaterialId(self.materials.len() as u32 - 1))
    }

    /// Gives the pair (a, b) its own law, restitution or friction instead of the mixing rules.
    pub fn set_pair(&mut self, a: MaterialId, b: MaterialId, ov: PairOverride) -> Result<()> {
        for m in [a, b] {
            self.check_material("pair override", m)?;
        }
        self.overrides.retain(|((x, y), _)| !((*x == a && *y == b) || (*x == b && *y == a)));
        self.overrides.push(((a, b), ov));
        self.table = None;
        Ok(())
    }

    fn check_material(&self, object: &str, m: MaterialId) -> Result<()> {
        if (m.0 as usize) < self.materials.len() {
            Ok(())
        } else {
            Err(TalusError::UnknownMaterial { object: object.into(), index: m.0 as usize, count: self.materials.len() })
        }
    }

    /// Adds a particle and returns its stable id.
    pub fn add_particle(&mut self, s: ParticleSpec) -> Result<u64> {
        let id = self.next_id;
        let obj = format!("particle {id}");
        self.check_material(&obj, s.material)?;
        positive(&obj, "radius", s.radius)?;
        for (field, v) in [("position", s.position), ("velocity", s.velocity), ("angular_velocity", s.angular_velocity)]
        {
            if !v.is_finite() {
                return Err(TalusError::InvalidParameter {
                    object: obj,
                    field,
                    value: v.into(),
                    problem: "every component must be a finite number".into(),
                });
            }
        }
        let density = self.materials[s.material.0 as usize].density;
        let (v, w) = if s.fixed { (DVec3::ZERO, DVec3::ZERO) } else { (s.velocity, s.angular_velocity) };
        self.particles.push(id, s.position, v, w, s.radius, density, s.material.0, s.fixed);
        self.next_id += 1;
        // The next step re-checks the time step and re-evaluates forces (history untouched).
        self.neighbors.invalidate();
        self.ready = false;
        Ok(id)
    }

    /// Adds a wall and returns its index.
    pub fn add_wall(&mut self, w: Wall) -> Result<usize> {
        self.check_material("wall", w.material)?;
        self.walls.push(w);
        self.wall_force.push(DVec3::ZERO);
        self.wall_torque.push(DVec3::ZERO);
        self.table = None;
        self.ready = false;
        Ok(self.walls.len() - 1)
    }

    /// Sets the velocity of the particle at index `i`.
    pub fn set_velocity(&mut self, i: usize, v: DVec3) {
        self.particles.velocity[i] = v;
    }

    /// Sets the angular velocity of the particle at index `i`.
    pub fn set_angular_velocity(&mut self, i: usize, w: DVec3) {
        self.particles.omega[i] = w;
    }

    /// The particles (in a distributed run: the owned ones, then the ghosts; see
    /// [`Simulation::owned_count`]).
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// How many of [`Simulation::particles`] this simulation owns: all of them, except in one
    /// process of a distributed run, where the trailing [`Simulation::ghost_count`] are ghosts
    /// (copies of particles other processes own). Energies, momenta and checkpoints count the
    /// owned particles only.
    pub fn owned_count(&self) -> usize {
        self.particles.len() - self.ghosts
    }

    /// Ghosts among the particles (0 outside a distributed run).
    pub fn ghost_count(&self) -> usize {
        self.ghosts
    }
    /// The walls.
    pub fn walls(&self) -> &[Wall] {
        &self.walls
    }
    /// The materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }
    /// The settings.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }
    /// Neighbour-list builds so far.
    pub fn neighbor_rebuilds(&self) -> u64 {
        self.neighbors.rebuilds
    }
    /// The Verlet skin in use (m), once the first step has fixed it.
    pub fn skin(&self) -> f64 {
        self.neighbors.skin
    }
    /// Force exerted by the particles on each wall at the last force evaluation (N).
    pub fn wall_forces(&self) -> &[DVec3] {
        &self.wall_force
    }
    /// Torque exerted by the particles on each wall about its centre of motion at the last
    /// force evaluation (N m).
    pub fn wall_torques(&self) -> &[DVec3] {
        &self.wall_torque
    }
    /// Number of contacts (particle–particle and particle–wall) at the last force evaluation.
    pub fn contact_count(&self) -> usize {
        self.contact_count
    }
    /// Heap memory held by the particle, neighbour, history and scratch arrays (capacities, not
    /// the process's resident size, which adds the allocator's own and the program's).
    pub fn memory(&self) -> MemoryUse {
        let p = &self.particles;
        let nl = &self.neighbors;
        MemoryUse {
            particles: p.heap_bytes(),
            neighbor_list: held(&nl.start)
                + held(&nl.partner)
                + held(&nl.row)
                + held(&nl.direct)
                + held(&nl.x_ref)
                + nl.grid_bytes()
                + (held(&nl.spare.start) + held(&nl.spare.partner)),
            pair_history: nl.hist.bytes() + nl.spare.hist.bytes(),
            walls: held(&nl.wall_pairs)
                + held(&nl.mesh_cands)
                + held(&self.wall_out)
                + self.wall_out.iter().map(|o| held(&o.extra)).sum::<usize>()
                + held(&self.wall_worst)
                + self.wall_bufs.bytes(held),
            scratch: self.pair_cross.bytes(|c| held(&c.items))
                + self.block_forces.bytes(|(f, t)| held(f) + held(t))
                + self.block_sched.bytes(),
        }
    }

    /// Number of particle pairs in the neighbour list (within contact range plus the skin).
    pub fn listed_pair_count(&self) -> usize {
        self.neighbors.partner.len()
    }
    /// Number of particle–particle contacts at the last force evaluation.
    pub fn pair_contact_count(&self) -> usize {
        self.pair_contact_count
    }
    /// Mean coordination number: particle–particle contacts per free particle, 2C/N.
    pub fn coordination_number(&self) -> f64 {
        let free = self.particles.fixed[..self.owned_count()].iter().filter(|f| !**f).count();
        if free == 0 {
            0.0
        } else {
            2.0 * self.pair_contact_count as f64 / free as f64
        }
    }
    /// Largest overlap divided by the smaller radius at the last force evaluation.
    pub fn max_overlap_ratio(&self) -> f64 {
        self.max_overlap_ratio
    }
    /// Time spent per stage.
    pub fn timers(&self) -> &StageTimers {
        &self.timers
    }

    /// The pair properties of two materials as the engine uses them.
    pub fn pair_props(&mut self, a: MaterialId, b: MaterialId) -> Result<PairProps> {
        self.check_material("pair", a)?;
        self.check_material("pair", b)?;
        self.ensure_table()?;
        Ok(*self.table.as_ref().expect("table built").particle(a.0, b.0))
    }

    /// The properties of the contact between wall `w` and particles of material `m`, as the
    /// engine uses them (a rigid wall's E* and G* come from the particle's material alone).
    pub fn wall_props(&mut self, w: usize, m: MaterialId) -> Result<PairProps> {
        self.check_material("wall pair", m)?;
        if w >= self.walls.len() {
            return Err(TalusError::Setup(format!("there is no wall {w} ({} walls)", self.walls.len())));
        }
        self.ensure_table()?;
        Ok(*self.table.as_ref().expect("table built").wall(w, m.0))
    }

    fn ensure_table(&mut self) -> Result<()> {
        if self.table.is_none() {
            let walls: Vec<_> = self.walls.iter().map(|w| (w.material, w.rigid)).collect();
            self.table = Some(PairTable::build(&self.materials, &walls, &self.config.contact_law, &self.overrides)?);
            self.ready = false;
        }
        Ok(())
    }

    /// The pair table (built).
    pub(crate) fn table_ref(&self) -> &PairTable {
        self.table.as_ref().expect("table built by setup")
    }

    /// The reach of the longest-range pair beyond contact (m), known after setup.
    pub fn neighbor_range(&self) -> f64 {
        self.neighbors.range
    }

    /// The outlet regions.
    pub fn outlets(&self) -> &[Region] {
        &self.outlets
    }

    /// Marks the state as changed from outside: the next setup rebuilds the list and
    /// evaluates the forces.
    pub(crate) fn invalidate(&mut self) {
        self.ready = false;
    }

    /// Runs the pours whose batch is due now.
    pub(crate) fn run_due_pours(&mut self) -> Result<()> {
        if self.pours.is_empty() {
            return Ok(());
        }
        self.run_pours()
    }

    /// The critical time step over all particles and laws in use.
    pub fn critical_step(&mut self) -> Result<Option<CriticalStep>> {
        self.ensure_table()?;
        let nm = self.materials.len();
        let (mut r_min, mut m_min) = (vec![f64::INFINITY; nm], vec![f64::INFINITY; nm]);
        let p = &self.particles;
        for i in 0..p.len() {
            let m = p.material[i] as usize;
            r_min[m] = r_min[m].min(p.radius[i]);
            m_min[m] = m_min[m].min(p.mass[i]);
        }
        for pour in &self.pours {
            let m = pour.material.0 as usize;
            let r = pour.sizes.min_radius();
            r_min[m] = r_min[m].min(r);
            m_min[m] = m_min[m].min(self.materials[m].density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r);
        }
        let table = self.table.as_ref().expect("table built");
        Ok(critical_step(&r_min, &m_min, &self.materials, table, self.walls.len()))
    }

    /// The periodic box, checked: each periodic length must exceed twice the interaction
    /// cut-off so that the nearest image is the only one that can touch.
    fn periodic_box(&self, r_max: f64) -> Result<Periodic> {
        let axes = self.config.periodic;
        if !axes.iter().any(|a| *a) {
            return Ok(Periodic::default());
        }
        let d = self.config.domain.ok_or_else(|| TalusError::Setup("periodic boundaries need a domain".into()))?;
        let len = d.max - d.min;
        let cut = 2.0 * r_max + self.neighbors.skin + self.neighbors.range;
        for k in 0..3 {
            if axes[k] && len[k] <= 2.0 * cut {
                return Err(TalusError::InvalidParameter {
                    object: "domain".into(),
                    field: "periodic",
                    value: len[k].into(),
                    problem: format!(
                        "a periodic length must exceed twice the interaction cut-off (2 r_max + skin + range = {cut:.4e} m)"
                    ),
                });
            }
        }
        Ok(Periodic { min: d.min, len, axes })
    }

    /// Changes the time step (s); checked against the critical step at the next step.
    pub fn set_dt(&mut self, dt: f64) -> Result<()> {
        positive("simulation", "dt", dt)?;
        self.config.dt = dt;
        self.ready = false;
        Ok(())
    }

    /// Changes gravity (m/s²) from the next step on (for loading ramps).
    pub fn set_gravity(&mut self, g: DVec3) -> Result<()> {
        if !g.is_finite() {
            return Err(TalusError::InvalidParameter {
                object: "simulation".into(),
                field: "gravity",
                value: g.into(),
                problem: "every component must be a finite number".into(),
            });
        }
        self.config.gravity = g;
        Ok(())
    }

    /// Adds a pour, run by [`Simulation::step`] on its schedule.
    pub fn add_pour(&mut self, pour: Pour) -> Result<()> {
        self.check_material("pour", pour.material)?;
        self.pours.push(pour);
        self.ready = false;
        Ok(())
    }

    /// The pours.
    pub fn pours(&self) -> &[Pour] {
        &self.pours
    }

    /// Particles removed so far for leaving the domain.
    pub fn lost_particles(&self) -> u64 {
        self.lost.iter().sum()
    }

    /// Particles removed so far for leaving the domain, by the face they crossed (in the
    /// order of [`DOMAIN_FACES`]; a particle past two faces at once counts at the first).
    pub fn lost_by_face(&self) -> [u64; 6] {
        self.lost
    }

    /// Adds an outlet: particles whose centre enters `region` are removed (at the next
    /// neighbour-list build) and their mass counted. Returns its index.
    pub fn add_outlet(&mut self, region: Region) -> Result<usize> {
        region.validate("outlet")?;
        self.outlets.push(region);
        self.removed.push((0, 0.0));
        Ok(self.outlets.len() - 1)
    }

    /// Particles and mass (kg) removed by each outlet so far.
    pub fn outlet_removed(&self) -> &[(u64, f64)] {
        &self.removed
    }

    /// Which particles stay: `None` when all do; otherwise those that left the domain (along
    /// its non-periodic axes) or entered an outlet are marked, and counted.
    ///
    /// A particle that left the domain by tunnelling through a wall (its centre behind a
    /// plane, or outside a closed cylinder or cone it belongs in) is not lost quietly: that
    /// is a blow-up, reported with its id.
    fn escaped(&mut self) -> Result<Option<Vec<bool>>> {
        let per = self.neighbors.periodic.axes;
        // Ghosts of a distributed run are their owners' to judge.
        let n = self.owned_count();
        let p = &self.particles;
        let (domain, outlets) = (&self.config.domain, &self.outlets);
        // Where a centre x goes: `None` stays, `Some(Fate::Leaves(face))` leaves the domain
        // through that face, `Some(Fate::Outlet(o))` falls into outlet o.
        let fate = |x: &DVec3| -> Option<Fate> {
            if let Some(d) = domain {
                let past = |k: usize| (!per[k]).then(|| [x[k] < d.min[k], x[k] > d.max[k]]);
                if let Some(face) = (0..3).find_map(|k| past(k)?.iter().position(|&p| p).map(|side| 2 * k + side)) {
                    return Some(Fate::Leaves(face));
                }
            }
            outlets.iter().position(|r| x.cmpge(r.min).all() && x.cmple(r.max).all()).map(Fate::Outlet)
        };
        // Most builds remove nothing: find that out first (in parallel on a pool).
        let any_goes = match &self.pool {
            Some(_) => {
                use rayon::prelude::*;
                p.position[..n].par_iter().any(|x| fate(x).is_some())
            }
            None => p.position[..n].iter().any(|x| fate(x).is_some()),
        };
        if !any_goes {
            return Ok(None);
        }
        let mut keep = vec![true; p.len()];
        let mut tunnelled = None;
        let (mut lost, mut removed) = ([0; 6], Vec::new());
        for (i, k) in keep.iter_mut().enumerate().take(n) {
            let x = p.position[i];
            match fate(&x) {
                None => continue,
                Some(Fate::Leaves(face)) => {
                    let behind = self.walls.iter().enumerate().find_map(|(w, wall)| {
                        if !wall.present(self.time) {
                            return None;
                        }
                        let signed = !matches!(wall.shape, WallShape::Rect { .. } | WallShape::Mesh(_));
                        let dist = if signed { wall.distance(x, self.time, &[]) } else { f64::INFINITY };
                        (dist < 0.0).then_some((w, -dist))
                    });
                    if let (Some((w, depth)), None) = (behind, tunnelled) {
                        tunnelled = Some((i, w, depth));
                    }
                    lost[face] += 1;
                }
                Some(Fate::Outlet(o)) => removed.push((o, p.mass[i])),
            }
            *k = false;
        }
        for (total, l) in self.lost.iter_mut().zip(lost) {
            *total += l;
        }
        for (o, m) in removed {
            self.removed[o].0 += 1;
            self.removed[o].1 += m;
        }
        if let Some((i, w, depth)) = tunnelled {
            let reason = format!("it passed through wall {w} (its centre is {depth:.3e} m behind it)");
            return self.fail(i, reason);
        }
        Ok(Some(keep))
    }

    /// Builds the pair table, checks the time step and evaluates the initial forces. Called
    /// by the first [`Simulation::step`] (and again after particles or walls are added); call
    /// it directly to inspect contacts or the time-step check before stepping.
    pub fn setup(&mut self) -> Result<()> {
        self.ensure_table()?;
        if self.ready {
            return Ok(());
        }
        if let Some(c) = self.critical_step()? {
            let max = SAFETY_FRACTION * c.dt;
            if self.config.dt > max && !self.config.allow_unstable_dt {
                return Err(TalusError::UnstableTimestep {
                    dt: self.config.dt,
                    critical: c.dt,
                    fraction: SAFETY_FRACTION,
                    max,
                    limiter: c.limiter,
                });
            }
        }
        // Grains still to pour count for the automatic skin and the cohesion range.
        let r_max = self.pours.iter().map(|p| p.sizes.max_radius()).fold(self.particles.max_radius(), f64::max);
        if self.neighbors.skin == 0.0 {
            // Automatic skin: a quarter of the largest radius.
            self.neighbors.skin = self.config.skin.unwrap_or(0.25 * r_max);
        }
        let table = self.table.as_ref().expect("table built");
        self.neighbors.range = table.max_reach(r_max);
        self.neighbors.set_full_history(table.needs_full_history());
        self.neighbors.periodic = self.periodic_box(r_max)?;
        self.neighbors.invalidate();
        self.rebuild_neighbors()?;
        // Initial forces: like LAMMPS's setup, evaluate without advancing the history.
        self.compute_forces(false)?;
        self.ready = true;
        Ok(())
    }

    fn rebuild_neighbors(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let per = self.neighbors.periodic;
        if per.any() {
            let wrap = |xs: &mut [DVec3]| xs.iter_mut().for_each(|x| *x = per.wrap(*x));
            match &self.pool {
                Some(_) => {
                    use rayon::prelude::*;
                    self.particles.position.par_chunks_mut(4096).for_each(wrap);
                }
                None => wrap(&mut self.particles.position),
            }
        }
        let keep = if self.config.domain.is_some() || !self.outlets.is_empty() { self.escaped()? } else { None };
        // Every REORDER_EVERY-th build of a large system sorts the particles by cell, for cache
        // locality; the schedule depends only on the build count, so it is the same in a
        // restarted run.
        let reorder = self.particles.len() >= REORDER_MIN && self.neighbors.rebuilds % REORDER_EVERY == 0;
        if keep.is_some() || reorder {
            // Indices change: particle i becomes new_of_old[i] (removed: u32::MAX), and the
            // histories are renumbered with it.
            let n_old = self.particles.len();
            let mut new_of_old: Vec<u32> = (0..n_old as u32).collect();
            if let Some(keep) = keep {
                let mut k = 0;
                for (i, m) in new_of_old.iter_mut().enumerate() {
                    *m = if keep[i] { k } else { u32::MAX };
                    k += keep[i] as u32;
                }
                self.particles.retain(&keep);
            }
            if reorder {
                let new_of_kept = self.sort_by_cell();
                for m in new_of_old.iter_mut().filter(|m| **m != u32::MAX) {
                    *m = new_of_kept[*m as usize];
                }
            }
            self.neighbors.parallel = self.pool.is_some();
            let (nl, p, w, t) = (&mut self.neighbors, &self.particles, &self.walls, self.time);
            match &self.pool {
                Some(pool) => pool.install(|| nl.rebuild_remapped(p, w, t, &new_of_old)),
                None => nl.rebuild_remapped(p, w, t, &new_of_old),
            }
        } else {
            // Indices unchanged (particles at most appended): carry it over by index.
            self.neighbors.parallel = self.pool.is_some();
            let (nl, p, w, t) = (&mut self.neighbors, &self.particles, &self.walls, self.time);
            match &self.pool {
                Some(pool) => pool.install(|| nl.rebuild_keeping_indices(p, w, t)),
                None => nl.rebuild_keeping_indices(p, w, t),
            }
        }
        self.timers.neighbor += t0.elapsed();
        Ok(())
    }

    /// Runs the pours whose batch is due; the new particles are felt from the next step on.
    fn run_pours(&mut self) -> Result<()> {
        let r_max = self.particles.max_radius();
        let new = self.pour_batches(r_max, |p, lo, hi| {
            (0..p.len())
                .filter(|&i| p.position[i].cmpge(lo).all() && p.position[i].cmple(hi).all())
                .map(|i| NewParticle { position: p.position[i], radius: p.radius[i] })
                .collect()
        })?;
        for q in &new {
            self.push_state(q, false)?;
        }
        if !new.is_empty() {
            // The next step re-checks the time step and re-evaluates forces (history untouched).
            self.neighbors.invalidate();
            self.ready = false;
        }
        Ok(())
    }

    /// Sorts the particles cell by cell for locality (see [`REORDER_EVERY`]) and returns
    /// where each went: particle i is now `new_of_old[i]`.
    pub(crate) fn sort_by_cell(&mut self) -> Vec<u32> {
        let cell = 2.0 * self.particles.max_radius() + self.neighbors.skin + self.neighbors.range;
        let order = crate::neighbor::spatial_order(&self.particles, cell, &self.neighbors.periodic);
        let mut new_of_old = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_of_old[o as usize] = k as u32;
        }
        self.particles.permute(&order);
        new_of_old
    }

    /// Advances one time step with velocity Verlet.
    pub fn step(&mut self) -> Result<()> {
        self.advance(false)
    }

    /// One step. With `defer`, the closing half kick is left to the opening pass of the next
    /// step (one pass over the particles instead of two, the same arithmetic): only
    /// [`Simulation::run`] asks for it, for every step but its last, so that no caller ever
    /// sees a state with a kick pending; a step that pours closes at once.
    fn advance(&mut self, defer: bool) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if self.partitioned {
            return Err(TalusError::Setup(
                "this simulation is one share of a distributed run: it steps with its driver (talus-mpi)".into(),
            ));
        }
        if self.kick_pending && !self.ready {
            self.close_step()?;
        }
        // A fused opening pass is left only between the steps of one `run`, where nothing
        // changes the state from outside (a step that pours never fuses).
        debug_assert!(self.opened.is_none() || self.ready, "an opened step was invalidated");
        self.setup()?;
        let rebuild = match self.opened.take() {
            // The opening pass ran with the last step's forces (fused into them).
            Some(opened) => self.finish_open(opened)?,
            None => {
                let closing = std::mem::take(&mut self.kick_pending);
                self.open_pass(closing)?
            }
        };
        if rebuild {
            self.rebuild_neighbors()?;
        }
        // When the next step follows at once (no pour due), its opening pass may run inside
        // this step's force stage; otherwise the closing kick is deferred or done now.
        let next_follows = defer && !self.pours_due();
        self.compute_forces_then(true, next_follows)?;
        if self.opened.is_none() {
            if next_follows {
                self.kick_pending = true;
            } else {
                self.close_step()?;
            }
        }
        if !self.pours.is_empty() {
            self.run_pours()?;
        }
        Ok(())
    }

    /// The opening pass of a step over the owned particles (the deferred closing kick when
    /// `closing`, the half kick, the drift); the clock advances. True when the neighbour list
    /// must be rebuilt (a particle moved half the skin, or a wall moved).
    pub(crate) fn open_pass(&mut self, closing: bool) -> Result<bool> {
        let dt = self.config.dt;
        let t0 = Instant::now();
        let half = 0.5 * self.neighbors.skin;
        let n = self.owned_count();
        let (bad, moved) = integrate::open_step(
            &mut self.particles,
            n,
            0.5 * dt,
            dt,
            closing,
            &self.neighbors.x_ref,
            half * half,
            self.config.orientation,
            self.pool.as_deref(),
        );
        self.timers.integrate += t0.elapsed();
        self.finish_open((bad, moved))
    }

    /// After an opening pass that found `(bad, moved)`: fails on a non-finite particle,
    /// advances the clock, and says whether the neighbour list must be rebuilt.
    fn finish_open(&mut self, (bad, moved): (Option<usize>, bool)) -> Result<bool> {
        if let Some(i) = bad {
            return self.fail(i, "position or velocity is not finite".into());
        }
        self.time += self.config.dt;
        self.step += 1;
        Ok(moved || self.neighbors.needs_rebuild(&self.particles, &self.walls, self.time))
    }

    /// The closing half kick of the current step.
    fn close_step(&mut self) -> Result<()> {
        self.kick_pending = false;
        let t0 = Instant::now();
        let n = self.owned_count();
        let bad = integrate::kick(&mut self.particles, n, 0.5 * self.config.dt, self.pool.as_deref());
        self.timers.integrate += t0.elapsed();
        match bad {
            Some(i) => self.fail(i, "velocity is not finite".into()),
            None => Ok(()),
        }
    }

    /// True when some pour has a batch due now (see [`Simulation::run_pours`]).
    fn pours_due(&self) -> bool {
        self.pours.iter().any(|p| p.is_due(self.time))
    }

    /// Advances `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<()> {
        self.in_team(|sim| {
            for s in 0..n {
                if let Err(e) = sim.advance(s + 1 < n) {
                    // A failed step never leaves its kick pending (see `advance`).
                    debug_assert!(!sim.kick_pending);
                    return Err(e);
                }
            }
            debug_assert!(!sim.kick_pending);
            Ok(())
        })
    }

    /// Runs `f` on one of the simulation's worker threads (directly when serial). A loop of
    /// steps inside it hands no work between threads at every stage: the thread that runs
    /// the loop takes its share of each parallel stage at once, the others join as they wake
    /// (a sleeping core can take a long time to wake on a virtual machine).
    pub fn in_pool<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        match self.pool.clone() {
            Some(pool) => pool.install(|| f(self)),
            None => f(self),
        }
    }

    /// [`Simulation::in_pool`], with the pool's other threads kept awake for the stages of
    /// `f` ([`crate::shared::Team`]): for a run of steps, not for work between them (output,
    /// a GPU's turn), during which the other threads would spin.
    fn in_team<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        match self.pool.clone() {
            Some(pool) => crate::shared::Team::lead(&pool, || f(self)),
            None => f(self),
        }
    }

    fn fail<T>(&mut self, i: usize, reason: String) -> Result<T> {
        let e = TalusError::BlowUp { step: self.step, time: self.time, particle_id: self.particles.id[i], reason };
        self.failed = Some(e.clone());
        Err(e)
    }

    /// Zeroes forces, adds gravity, then every particle–particle and particle–wall contact.
    /// The summation order is fixed by the neighbour list, so results are deterministic.
    fn compute_forces(&mut self, update_history: bool) -> Result<()> {
        self.compute_forces_then(update_history, false)
    }

    /// [`Simulation::compute_forces`]; with `open_next`, when no wall can touch a particle,
    /// the next step's opening pass (this step's deferred closing kick, the next half kick and
    /// drift) runs inside the force stage, block by block as each block's forces are final
    /// (the same arithmetic as [`Simulation::open_pass`], with the particles still in cache),
    /// and its outcome waits in `opened` for the next step.
    fn compute_forces_then(&mut self, update_history: bool, open_next: bool) -> Result<()> {
        let t0 = Instant::now();
        let half_skin = 0.5 * self.neighbors.skin;
        let open = (open_next && self.neighbors.wall_pairs.is_empty()).then_some(FusedOpen {
            h: 0.5 * self.config.dt,
            dt: self.config.dt,
            lim2: half_skin * half_skin,
            rotate: self.config.orientation,
        });
        let dt_hist = if update_history { self.config.dt } else { 0.0 };
        let owned = self.owned_count();
        let table = self.table.as_ref().expect("table built before forces");
        let p = &mut self.particles;
        let g = self.config.gravity;
        let nl = &mut self.neighbors;
        // Blocks of particles in parallel (serially without threads: the same arithmetic in
        // the same order), see [`pair_forces`].
        // The fast path when every particle pair has the same plain law.
        let plain = if self.general_path { None } else { table.uniform_particle().and_then(lanes::Plain::of) };
        let (mut contacts, mut worst, opened) = pair_forces(
            p,
            owned,
            nl,
            table,
            plain,
            g,
            dt_hist,
            update_history,
            &mut self.pair_cross,
            &mut self.block_forces,
            &mut self.block_sched,
            open,
            self.pool.as_deref(),
        );
        let t1 = Instant::now();
        // The fused opening pass counts as integration.
        let t_open = opened.map_or(Duration::ZERO, |o| o.1);
        self.timers.pair_forces += t1 - t0 - t_open;
        self.timers.integrate += t_open;
        self.opened = opened.map(|o| o.0);
        self.pair_contact_count = contacts;
        for f in &mut self.wall_force {
            *f = DVec3::ZERO;
        }
        for t in &mut self.wall_torque {
            *t = DVec3::ZERO;
        }
        let time = self.time;
        let walls = &self.walls;
        let mesh_cands = &nl.mesh_cands;
        let range = nl.range;
        // Each wall pair's contacts into its slot (in parallel with threads), then the slots
        // applied in list order: the same sums whatever the number of threads.
        // Every slot is overwritten below: resized only when the list changes length.
        let out = &mut self.wall_out;
        out.resize(nl.wall_pairs.len(), WallOut::default());
        let pp = &*p;
        let eval = |wps: &mut [crate::neighbor::WallPair], outs: &mut [WallOut], buf: &mut Vec<WallContact>| {
            let mut worst = (0.0_f64, 0usize);
            for (wp, o) in wps.iter_mut().zip(outs.iter_mut()) {
                wall_kernel(pp, walls, table, wp, mesh_cands, range, time, buf, dt_hist, update_history, &mut worst, o);
            }
            worst
        };
        let mut merge = |w: (f64, usize)| {
            if w.0 > worst.0 {
                worst = w;
            }
        };
        match &self.pool {
            Some(pool) if nl.wall_pairs.len() >= 256 => {
                // In runs of chunks per thread, each chunk's worst overlap into its own place,
                // merged in chunk order below (ties go to the first, as serially); each thread
                // with its own contact buffer. Kept between steps: nothing is allocated.
                let worsts = &mut self.wall_worst;
                worsts.resize(nl.wall_pairs.len().div_ceil(256), (0.0, 0));
                self.wall_bufs.at_least(pool.current_num_threads());
                let bufs = &self.wall_bufs;
                let pieces = ((Chunks::new(&mut nl.wall_pairs, 256), Chunks::new(out, 256)), Chunks::new(worsts, 1));
                let work = |t: usize, _, ((wps, outs), w): ((&mut [_], &mut [_]), &mut [(f64, usize)])| {
                    w[0] = eval(wps, outs, &mut bufs.lock(t));
                };
                crate::shared::on_pieces(pool, &pieces, work, |(), ()| ());
                self.wall_worst.iter().copied().for_each(&mut merge);
            }
            _ => {
                self.wall_bufs.at_least(1);
                merge(eval(&mut nl.wall_pairs, out, self.wall_bufs.get_mut(0)))
            }
        }
        for (wp, o) in nl.wall_pairs.iter().zip(self.wall_out.iter()) {
            contacts += apply_wall(p, &mut self.wall_force, &mut self.wall_torque, wp, o);
        }
        // Fixed particles were zeroed by the pair stage; walls never touch them (no wall pairs).
        self.timers.wall_forces += t1.elapsed();
        self.contact_count = contacts;
        self.max_overlap_ratio = worst.0;
        if worst.0 > self.config.max_overlap_fraction {
            let reason =
                format!("overlap reached {:.3} of its radius (limit {})", worst.0, self.config.max_overlap_fraction);
            return self.fail(worst.1, reason);
        }
        Ok(())
    }

    /// Translational and rotational kinetic energy (J).
    pub fn kinetic_energy(&self) -> (f64, f64) {
        let p = &self.particles;
        let mut t = 0.0;
        let mut r = 0.0;
        for i in 0..self.owned_count() {
            t += 0.5 * p.mass[i] * p.velocity[i].length_squared();
            r += 0.5 * p.omega[i].length_squared() / p.inv_inertia[i];
        }
        (t, r)
    }

    /// Gravitational potential energy −Σ m g·x (J), zero at the origin.
    pub fn gravitational_energy(&self) -> f64 {
        let p = &self.particles;
        (0..self.owned_count())
            .filter(|&i| !p.fixed[i])
            .map(|i| -p.mass[i] * self.config.gravity.dot(p.position[i]))
            .sum()
    }

    /// Linear momentum Σ m v (kg m/s).
    pub fn momentum(&self) -> DVec3 {
        let p = &self.particles;
        (0..self.owned_count()).map(|i| p.mass[i] * p.velocity[i]).sum()
    }

    /// Angular momentum about the origin Σ (x × m v + I ω) (kg m²/s).
    pub fn angular_momentum(&self) -> DVec3 {
        let p = &self.particles;
        (0..self.owned_count())
            .map(|i| p.mass[i] * p.position[i].cross(p.velocity[i]) + p.omega[i] / p.inv_inertia[i])
            .sum()
    }

    /// Elastic energy stored in all contacts (normal and tangential springs, J).
    pub fn elastic_energy(&self) -> f64 {
        let Some(table) = self.table.as_ref() else {
            return 0.0;
        };
        if !self.ready {
            return 0.0;
        }
        let (p, nl) = (&self.particles, &self.neighbors);
        let mut e = 0.0;
        for i in 0..p.len() {
            for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                let j = nl.partner[k] as usize;
                let (ri, rj) = (p.radius[i], p.radius[j]);
                let overlap = ri + rj - nl.periodic.image(p.position[i] - p.position[j]).length();
                let props = table.particle(p.material[i], p.material[j]);
                e += elastic_energy(props, overlap, ri * rj / (ri + rj), &nl.hist.get(k));
            }
        }
        self.for_each_wall_contact(|i, w, wc, h| {
            let props = table.wall(w, p.material[i]);
            e += elastic_energy(props, p.radius[i] - wc.distance, p.radius[i], h);
        });
        e
    }

    /// Every current contact with its force, evaluated from the present state (positions,
    /// full-step velocities and stored history; the history is not advanced).
    pub fn contacts(&self) -> Vec<ContactInfo> {
        let mut out = Vec::new();
        let Some(table) = self.table.as_ref() else {
            return out;
        };
        if !self.ready {
            return out;
        }
        let (p, nl) = (&self.particles, &self.neighbors);
        for i in 0..p.len() {
            for k in nl.start[i] as usize..nl.start[i + 1] as usize {
                let j = nl.partner[k] as usize;
                let d = nl.periodic.image(p.position[i] - p.position[j]);
                let dist = d.length();
                let overlap = p.radius[i] + p.radius[j] - dist;
                if overlap <= 0.0 && !nl.hist.view().bonded(k) {
                    continue;
                }
                let n = if dist > 0.0 { d / dist } else { DVec3::X };
                let props = table.particle(p.material[i], p.material[j]);
                let (c, ai, _) = pair_input(p, i, j, n, overlap, props.law.rolling != RollingModel::None);
                let mut h = nl.hist.get(k);
                let cf = contact_force(props, &c, &mut h, 0.0);
                if !cf.broken {
                    out.push(ContactInfo {
                        a: p.id[i],
                        b: Body::Particle(p.id[j]),
                        point: p.position[i] - ai * c.n,
                        normal: c.n,
                        overlap,
                        normal_force: cf.normal,
                        tangential_force: cf.tangential,
                    });
                }
            }
        }
        self.for_each_wall_contact(|i, w, wc, h| {
            let overlap = p.radius[i] - wc.distance;
            let (c, ai) = wall_input(p, i, wc, self.walls[w].angular_velocity(), overlap);
            let mut h = *h;
            let cf = contact_force(table.wall(w, p.material[i]), &c, &mut h, 0.0);
            if !cf.broken {
                out.push(ContactInfo {
                    a: p.id[i],
                    b: Body::Wall(w),
                    point: p.position[i] - ai * wc.normal,
                    normal: wc.normal,
                    overlap,
                    normal_force: cf.normal,
                    tangential_force: cf.tangential,
                });
            }
        });
        out
    }
}

impl Simulation {
    /// The persistent state, for a checkpoint.
    pub(crate) fn saved_state(&self) -> crate::checkpoint::Saved {
        let p = &self.particles;
        let (pair_hist, wall_hist) = if self.ready { self.neighbors.histories(p) } else { (Vec::new(), Vec::new()) };
        crate::checkpoint::Saved {
            time: self.time,
            step: self.step,
            next_id: self.next_id,
            lost: self.lost,
            rebuilds: self.neighbors.rebuilds,
            dt: self.config.dt,
            gravity: self.config.gravity,
            particles: (0..self.owned_count()).map(|i| self.particle_state(i)).collect(),
            skin: self.neighbors.skin,
            t_build: self.neighbors.t_build,
            x_ref: if self.ready { self.neighbors.x_ref[..self.owned_count()].to_vec() } else { Vec::new() },
            pair_hist,
            wall_hist,
            pours: self.pours.iter().map(|q| (q.inserted, q.deferred, q.next_batch, q.batches)).collect(),
            outlets: self.removed.clone(),
            n_walls: self.walls.len(),
            n_materials: self.materials.len(),
        }
    }

    /// Applies a decoded checkpoint (see [`Simulation::restore`]).
    pub(crate) fn apply_saved(
        &mut self,
        s: crate::checkpoint::Saved,
    ) -> std::result::Result<(), crate::checkpoint::CheckpointError> {
        use crate::checkpoint::CheckpointError::Mismatch;
        // A whole-system state: no ghosts, stepped as a serial simulation again.
        (self.ghosts, self.partitioned, self.neighbors.owned) = (0, false, None);
        let counts = [
            ("materials", s.n_materials, self.materials.len()),
            ("walls", s.n_walls, self.walls.len()),
            ("pours", s.pours.len(), self.pours.len()),
            ("outlets", s.outlets.len(), self.outlets.len()),
        ];
        for (what, a, b) in counts {
            if a != b {
                return Err(Mismatch(format!("it has {a} {what}, this simulation {b}")));
            }
        }
        if !(s.dt.is_finite() && s.dt > 0.0 && s.gravity.is_finite() && s.skin.is_finite() && s.skin >= 0.0) {
            return Err(Mismatch("its time step, gravity or skin is not valid".into()));
        }
        if (!s.x_ref.is_empty() && s.x_ref.len() != s.particles.len())
            || !s.x_ref.iter().all(|x| x.is_finite())
            || !(s.time.is_finite() && s.t_build.is_finite())
        {
            return Err(Mismatch("its neighbour schedule does not match its particles".into()));
        }
        let mut parts = Particles::default();
        for q in &s.particles {
            let m = q.material as usize;
            let finite = q.x.is_finite()
                && q.v.is_finite()
                && q.w.is_finite()
                && q.f.is_finite()
                && q.t.is_finite()
                && q.q.is_finite();
            if !finite {
                return Err(Mismatch(format!("particle {} has a non-finite state", q.id)));
            }
            if m >= self.materials.len() || !(q.r.is_finite() && q.r > 0.0) {
                return Err(Mismatch(format!("particle {} has an unknown material or a bad radius", q.id)));
            }
            parts.push(q.id, q.x, q.v, q.w, q.r, self.materials[m].density, q.material, q.fixed);
            let i = parts.len() - 1;
            parts.orientation[i] = q.q;
            parts.force[i] = q.f;
            parts.torque[i] = q.t;
        }
        self.ensure_table().map_err(|e| Mismatch(e.to_string()))?;
        self.particles = parts;
        self.config.dt = s.dt;
        self.config.gravity = s.gravity;
        self.time = s.time;
        self.step = s.step;
        self.next_id = s.next_id;
        self.lost = s.lost;
        self.removed = s.outlets;
        for (pour, (inserted, deferred, next, batches)) in self.pours.iter_mut().zip(s.pours) {
            pour.inserted = inserted;
            pour.deferred = deferred;
            pour.next_batch = next;
            pour.batches = batches;
        }
        let r_max = self.pours.iter().map(|p| p.sizes.max_radius()).fold(self.particles.max_radius(), f64::max);
        self.neighbors.skin = s.skin;
        let table = self.table.as_ref().expect("table built");
        self.neighbors.range = table.max_reach(r_max);
        self.neighbors.set_full_history(table.needs_full_history());
        self.neighbors.periodic = self.periodic_box(r_max).map_err(|e| Mismatch(e.to_string()))?;
        let nl = &mut self.neighbors;
        nl.carry = s.pair_hist.into_iter().collect();
        nl.wall_carry = s.wall_hist.into_iter().collect();
        // The list is built from the restored positions with twice the skin: until the next
        // scheduled rebuild (the saved reference positions and time decide when), a particle
        // can move up to one skin from where it is now.
        nl.skin = 2.0 * s.skin;
        nl.build(&self.particles, &self.walls, s.time);
        nl.skin = s.skin;
        if !s.x_ref.is_empty() {
            nl.x_ref = s.x_ref;
            nl.t_build = s.t_build;
        }
        nl.rebuilds = s.rebuilds;
        self.ready = !self.neighbors.x_ref.is_empty() || self.particles.is_empty();
        self.failed = None;
        Ok(())
    }

    /// Calls `f(particle index, wall index, contact, history)` for every current wall contact
    /// (touching, or bonded across a gap), with its stored history; nothing is advanced.
    fn for_each_wall_contact(&self, mut f: impl FnMut(usize, usize, &WallContact, &History)) {
        let (p, nl) = (&self.particles, &self.neighbors);
        let mut buf = Vec::new();
        for wp in &nl.wall_pairs {
            let i = wp.particle as usize;
            let w = wp.wall as usize;
            buf.clear();
            let cands = &nl.mesh_cands[wp.cands.0 as usize..wp.cands.1 as usize];
            self.walls[w].contacts(p.position[i], self.time, p.radius[i] + nl.range, cands, &mut buf);
            for wc in &buf {
                let h = wp.slots.matching(wc.normal);
                if p.radius[i] - wc.distance > 0.0 || h.bonded {
                    f(i, w, wc, &h);
                }
            }
        }
    }
}

/// The contacts of one particle–wall pair: up to four (one per surface patch), each the force
/// on the particle, the torque on it, and the force and torque the wall feels.
#[derive(Debug, Clone, Default)]
pub(crate) struct WallOut {
    n: u8,
    c: [(DVec3, DVec3, DVec3); 4],
    /// Beyond four contacts (a sphere in a mesh crevice): rare, allocated only then.
    extra: Vec<(DVec3, DVec3, DVec3)>,
}

/// Evaluates the contacts of wall pair `wp` into its slot `out` (written in place: a slot is
/// 320 bytes, most of them unused), and stores their histories in `wp` when `update_history`;
/// shared by the serial and threaded wall loops.
#[inline]
#[allow(clippy::too_many_arguments)]
fn wall_kernel(
    p: &Particles,
    walls: &[Wall],
    table: &PairTable,
    wp: &mut crate::neighbor::WallPair,
    mesh_cands: &[u32],
    range: f64,
    time: f64,
    buf: &mut Vec<WallContact>,
    dt_hist: f64,
    update_history: bool,
    worst: &mut (f64, usize),
    out: &mut WallOut,
) {
    let i = wp.particle as usize;
    let wall = &walls[wp.wall as usize];
    let w_center =
        if wall.motion.is_static() { wall.motion.center } else { wall.motion.center + wall.motion.shift(time) };
    buf.clear();
    let cands = &mesh_cands[wp.cands.0 as usize..wp.cands.1 as usize];
    wall.contacts(p.position[i], time, p.radius[i] + range, cands, buf);
    let mut slots = WallSlots::default();
    out.n = 0;
    out.extra.clear();
    for wc in buf.iter() {
        let overlap = p.radius[i] - wc.distance;
        let mut h = wp.slots.matching(wc.normal);
        if overlap <= 0.0 && !h.bonded {
            continue;
        }
        let ratio = overlap / p.radius[i];
        if ratio > worst.0 {
            *worst = (ratio, i);
        }
        let (c, ai) = wall_input(p, i, wc, wall.angular_velocity(), overlap);
        let cf = contact_force(table.wall(wp.wall as usize, p.material[i]), &c, &mut h, dt_hist);
        if cf.broken {
            continue;
        }
        slots.push(wc.normal, h);
        // The wall feels −F at the contact point and the opposite rolling torque.
        let e = (
            cf.force,
            cf.torque - ai * wc.normal.cross(cf.tangential),
            (wc.point - w_center).cross(cf.force) + cf.torque,
        );
        if (out.n as usize) < out.c.len() {
            out.c[out.n as usize] = e;
            out.n += 1;
        } else {
            out.extra.push(e);
        }
    }
    if update_history {
        wp.slots = slots;
    }
}

/// Adds one wall pair's contacts to its particle and its wall; returns how many there were.
#[inline]
fn apply_wall(
    p: &mut Particles,
    wall_force: &mut [DVec3],
    wall_torque: &mut [DVec3],
    wp: &crate::neighbor::WallPair,
    o: &WallOut,
) -> usize {
    let (i, w) = (wp.particle as usize, wp.wall as usize);
    for &(f, t, wt) in o.c[..o.n as usize].iter().chain(&o.extra) {
        p.force[i] += f;
        p.torque[i] += t;
        wall_force[w] -= f;
        wall_torque[w] -= wt;
    }
    o.n as usize + o.extra.len()
}

/// A rayon pool of `n` threads, or `None` for 1 (the serial loops).
fn thread_pool(n: usize) -> Result<Option<std::sync::Arc<rayon::ThreadPool>>> {
    let bad = |problem: String| TalusError::InvalidParameter {
        object: "simulation".into(),
        field: "threads",
        value: (n as f64).into(),
        problem,
    };
    if n == 0 || n > 4096 {
        return Err(bad("must be 1 to 4096".into()));
    }
    if n == 1 {
        return Ok(None);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| bad(format!("cannot start the threads: {e}")))?;
    Ok(Some(std::sync::Arc::new(pool)))
}

/// What one pair contributes: the force on i (j feels −force), the torque added to i and the
/// torque subtracted from j.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PairOut {
    force: DVec3,
    ti: DVec3,
    tj: DVec3,
}

/// The contributions one force block leaves for particles of later blocks: (j, force to
/// subtract, torque to subtract), in the block's pair order, and the range of the j's.
/// Aligned to two cache lines, so that blocks running on different threads never write to
/// one line (false sharing).
#[derive(Debug, Clone, Default)]
#[repr(align(128))]
pub(crate) struct CrossBuf {
    items: Vec<(u32, DVec3, DVec3)>,
    j_min: u32,
    j_max: u32,
    /// The fast path's batch of pairs (made at the block's first use).
    batch: Option<Box<lanes::Batch>>,
}

/// The contact of listed pair k = (i, j) (`hist` index k) at separation `d` (the minimum
/// image of xᵢ − xⱼ): updates its history and the worst overlap ratio; `None` when the pair is
/// apart (history reset) or its bond broke.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn pair_kernel<B: Bodies>(
    p: &B,
    table: &PairTable,
    d: DVec3,
    i: usize,
    j: usize,
    hist: &mut HistMut,
    k: usize,
    dt_hist: f64,
    update_history: bool,
    worst: &mut (f64, usize),
) -> Option<PairOut> {
    let (r_i, r_j) = (p.radius(i), p.radius(j));
    let rs = r_i + r_j;
    let dist2 = d.length_squared();
    if dist2 >= rs * rs {
        if !hist.live(k) {
            return None;
        }
        if !hist.bonded(k) {
            hist.set(k, History::default());
            return None;
        }
    }
    let dist = dist2.sqrt();
    let overlap = rs - dist;
    // Coincident centres (only a broken input makes them): push apart along x.
    // One division for the normal, and none for the overlap check unless it sets a new worst.
    let n = if dist > 0.0 { d * (1.0 / dist) } else { DVec3::X };
    let r_min = r_i.min(r_j);
    if overlap > worst.0 * r_min {
        let ratio = overlap / r_min;
        if ratio > worst.0 {
            *worst = (ratio, if r_i <= r_j { i } else { j });
        }
    }
    let props = table.particle(p.material(i), p.material(j));
    let (c, ai, aj) = pair_input(p, i, j, n, overlap, props.law.rolling != RollingModel::None);
    let mut h = hist.get(k);
    let cf = contact_force(props, &c, &mut h, dt_hist);
    if update_history || cf.broken {
        hist.set(k, h);
    }
    if cf.broken {
        return None;
    }
    let nxt = c.n.cross(cf.tangential);
    Some(PairOut { force: cf.force, ti: cf.torque - ai * nxt, tj: cf.torque + aj * nxt })
}

/// The particles lo..hi of force block `b` (blocks of `bs` of the `n` particles).
fn block_range(b: usize, bs: usize, n: usize) -> (usize, usize) {
    (b * bs, ((b + 1) * bs).min(n))
}

/// Particles per force block for `n` particles: a function of n alone, never of the number
/// of threads, so that the order of every sum is the same for any number of threads.
pub(crate) fn force_block(n: usize) -> usize {
    (n / 32).next_power_of_two().clamp(2048, 16384)
}

/// Gravity and every pair force and torque, deterministic for any number of threads.
///
/// The particles are cut into blocks of [`force_block`] consecutive indices. Each block, on
/// its own (in parallel), starts its particles at gravity and runs its rows of the half list
/// in order, adding each pair's contribution to i and, when j is in the same block, to j at
/// once (the serial scatter, restricted to the block); a contribution to a j of a later block
/// is kept in the block's [`CrossBuf`]. Then each block adds the contributions kept for its
/// particles by earlier blocks, block after block, each in its pair order. Every particle's
/// sum therefore has one order, fixed by the list and the block size; threads only decide
/// which block runs where. Without threads each block goes through both passes before the
/// next (every row's partners come after it, so nothing touches a block's particles once it
/// is through). Only touching pairs that cross a block boundary cost memory (about a tenth of
/// the contacts), unlike one slot per listed pair.
///
/// With `plain` (one plain law for every particle pair) the rows run through the batched fast
/// path of [`lanes`], with the same bits. With `open`, each block whose forces are final also
/// goes through the next step's opening pass, at once (with threads, as soon as every block
/// whose rows read its particles is through its first pass: see [`block_deps`]). Returns the
/// number of touching pairs, the worst overlap ratio (reduced in block order, as the serial
/// loop finds it), and with `open` what the opening pass found and the time it took.
#[allow(clippy::too_many_arguments)]
fn pair_forces(
    p: &mut Particles,
    owned: usize,
    nl: &mut NeighborList,
    table: &PairTable,
    plain: Option<lanes::Plain>,
    g: DVec3,
    dt_hist: f64,
    update_history: bool,
    cross: &mut Buffers<CrossBuf>,
    scratch: &mut Buffers<BlockForces>,
    sched: &mut BlockSched,
    open: Option<FusedOpen>,
    pool: Option<&rayon::ThreadPool>,
) -> (usize, (f64, usize), Option<(Opened, Duration)>) {
    let n = p.len();
    if n == 0 {
        return (0, (0.0, 0), open.map(|_| ((None, false), Duration::ZERO)));
    }
    let bs = force_block(n);
    let nb = n.div_ceil(bs);
    cross.resize(nb);
    // Forces and torques are written by blocks, everything else only read.
    let b = &nl.blocks;
    if pool.is_some() && (b.size, b.particles, b.of.len()) != (bs, n, nb) {
        nl.blocks =
            crate::neighbor::BlockDeps { size: bs, particles: n, of: block_deps(&nl.start, &nl.partner, bs, n) };
    }
    let (mut force, mut torque) = (std::mem::take(&mut p.force), std::mem::take(&mut p.torque));
    // With the opening fused, a block opened at once after its first pass (always without
    // threads) sums its forces in its thread's scratch: see the serial case below.
    if open.is_some() {
        let threads = pool.map_or(1, |pool| pool.current_num_threads().clamp(1, nb));
        scratch.at_least(threads);
        for k in 0..threads {
            let (f, t) = scratch.get_mut(k);
            if f.len() < bs.min(n) {
                f.resize(bs.min(n), DVec3::ZERO);
                t.resize(bs.min(n), DVec3::ZERO);
            }
        }
    }
    let (start, partner, periodic, direct, row) = (&nl.start, &nl.partner, &nl.periodic, &nl.direct, &nl.row);
    let deps = &nl.blocks.of;
    {
        // Positions, velocities and spins as cells: a block's opening pass writes its own while
        // later blocks' pair passes read theirs (see `second` below for why they never meet).
        let Particles {
            position,
            velocity,
            omega,
            orientation,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            fixed,
            material,
            ..
        } = &mut *p;
        let orientation = Shared::cells(orientation);
        let st = PairState {
            position: Shared::cells(position),
            velocity: Shared::cells(velocity),
            omega: Shared::cells(omega),
            props: Props { radius, mass, fixed, material, inv_inertia },
        };
        let (inv_mass, inv_inertia, fixed) = (&inv_mass[..], st.props.inv_inertia, st.props.fixed);
        let block = |pr: &PairState,
                     (lo, hi, mut hist, f, t, buf): (
            usize,
            usize,
            HistMut,
            &mut [DVec3],
            &mut [DVec3],
            &mut CrossBuf,
        )| {
            if g.to_array().map(f64::to_bits) == [0; 3] {
                // m·(+0) is +0 for every mass: the masses need not be read.
                f.fill(DVec3::ZERO);
            } else {
                for i in lo..hi {
                    // A ghost collects only its contacts' forces, for its owner.
                    f[i - lo] = if pr.fixed(i) || i >= owned { DVec3::ZERO } else { pr.mass(i) * g };
                }
            }
            t.fill(DVec3::ZERO);
            buf.items.clear();
            (buf.j_min, buf.j_max) = (u32::MAX, 0);
            let base = start[lo] as usize;
            let mut contacts = 0usize;
            let mut worst = (0.0_f64, 0usize);
            let (pos, rad, per) = (pr.position, pr.props.radius, periodic.imager());
            let sep = |i: usize, j: usize| separation(pos, direct, &per, i, j);
            let CrossBuf { items, j_min, j_max, batch } = buf;
            // A contribution to i and to j: at once within the block, kept for later
            // blocks otherwise (see [`Scatter`]).
            let mut sc = Scatter { f, t, lo, hi, items, j_min, j_max };
            if let Some(law) = &plain {
                // The fast path: the candidates of many rows in one batch, evaluated lane by
                // lane (see `lanes`), then applied in list order.
                let bt = &mut **batch.get_or_insert_with(lanes::Batch::new);
                let mut flush = |bt: &mut lanes::Batch, hist: &mut HistMut| {
                    bt.gather(pr, sep, |k| hist.tangential(k - base));
                    bt.run(law, dt_hist);
                    for l in 0..bt.len {
                        let (i, j, k) = (bt.i[l] as usize, bt.j[l], bt.k[l] as usize - base);
                        let (c, q) = (l / lanes::W, l % lanes::W);
                        if !bt.inside[c][q] {
                            hist.set(k, History::default());
                            continue;
                        }
                        let (ri, rj, overlap) = (bt.ri[c][q], bt.rj[c][q], bt.overlap[c][q]);
                        let r_min = ri.min(rj);
                        if overlap > worst.0 * r_min {
                            let ratio = overlap / r_min;
                            if ratio > worst.0 {
                                worst = (ratio, if ri <= rj { i } else { j as usize });
                            }
                        }
                        if update_history {
                            let xi = DVec3::new(bt.xi[0][c][q], bt.xi[1][c][q], bt.xi[2][c][q]);
                            if overlap > 0.0 {
                                hist.set_tangential(k, xi);
                            } else {
                                hist.set(k, History::default());
                            }
                        }
                        contacts += 1;
                        let v = |a: &[lanes::Lanes; 3]| DVec3::new(a[0][c][q], a[1][c][q], a[2][c][q]);
                        sc.add(i, j, v(&bt.f), v(&bt.ti), v(&bt.tj));
                    }
                    bt.len = 0;
                };
                // Lanes taken so far (in a register, not the batch).
                let mut m = 0;
                // One flat loop over the block's listed pairs (row by row, in order), in
                // stretches that fill the batch.
                let (a, b) = (start[lo] as usize, start[hi] as usize);
                let mut k = a;
                while k < b {
                    let live = &hist.live_flags()[k - base..b - base];
                    (m, k) = bt.fill(m, (k, b), (row, partner, live), pos, rad, direct, &per, (pr.velocity, pr.omega));
                    if m == lanes::LANES {
                        bt.len = m;
                        flush(bt, &mut hist);
                        m = 0;
                    }
                }
                if m > 0 {
                    bt.len = m;
                    flush(bt, &mut hist);
                }
                return (contacts, worst);
            }
            // The pairs of a row that touch or hold history, gathered a few at a time.
            const CAND: usize = 32;
            let mut cand = [(0u32, DVec3::ZERO); CAND];
            for i in lo..hi {
                let (a, b) = (start[i] as usize, start[i + 1] as usize);
                let ri = rad[i];
                // First the candidates, in list order, a few at a time (a tight loop: most
                // listed pairs neither touch nor hold history), then their contacts.
                let mut next = a;
                while next < b {
                    let mut m = 0;
                    while next < b && m < CAND {
                        let j = partner[next] as usize;
                        let rs = ri + rad[j];
                        let d = sep(i, j);
                        if d.length_squared() < rs * rs || hist.live(next - base) {
                            cand[m] = (next as u32, d);
                            m += 1;
                        }
                        next += 1;
                    }
                    for &(k, d) in &cand[..m] {
                        let (k, j) = (k as usize, partner[k as usize]);
                        let Some(q) = pair_kernel(
                            pr,
                            table,
                            d,
                            i,
                            j as usize,
                            &mut hist,
                            k - base,
                            dt_hist,
                            update_history,
                            &mut worst,
                        ) else {
                            continue;
                        };
                        contacts += 1;
                        sc.add(i, j, q.force, q.ti, q.tj);
                    }
                }
            }
            (contacts, worst)
        };
        // Counts added and the worst overlap taken in block order, as the serial loop finds it.
        let reduce =
            |(c0, w0): (usize, (f64, usize)), (c, w): (usize, (f64, usize))| (c0 + c, if w.0 > w0.0 { w } else { w0 });
        // The second pass of a block (from particle `lo`): what each earlier block left for its
        // particles, block after block, then a fixed particle feels nothing (as LAMMPS
        // `fix freeze`).
        let add_cross = |lo: usize, f: &mut [DVec3], t: &mut [DVec3], buf: &CrossBuf| {
            let (lo32, hi32) = (lo as u32, (lo + f.len()) as u32);
            if buf.j_max < lo32 || buf.j_min >= hi32 {
                return;
            }
            for &(j, fj, tj) in &buf.items {
                if (lo32..hi32).contains(&j) {
                    f[(j - lo32) as usize] -= fj;
                    t[(j - lo32) as usize] -= tj;
                }
            }
        };
        let freeze = |lo: usize, f: &mut [DVec3], t: &mut [DVec3]| {
            for (o, &fixed) in fixed[lo..lo + f.len()].iter().enumerate() {
                if fixed {
                    (f[o], t[o]) = (DVec3::ZERO, DVec3::ZERO);
                }
            }
        };
        let x_ref = &nl.x_ref;
        // The next step's opening pass over a block whose forces are final.
        let open_block = |o: &FusedOpen, lo: usize, (f, t): (&[DVec3], &[DVec3]), (xs, qs, vs, ws): Motion| {
            let hi = lo + f.len();
            let read = integrate::Opening {
                force: f,
                torque: t,
                inv_mass: &inv_mass[lo..hi],
                inv_inertia: &inv_inertia[lo..hi],
                fixed: &fixed[lo..hi],
                x_ref: if x_ref.len() == n { &x_ref[lo..hi] } else { &[][..] },
            };
            integrate::open_chunk(lo, xs, qs, vs, ws, &read, o.h, o.dt, true, o.lim2, o.rotate)
        };
        let merge = |a: (Option<usize>, bool), b: (Option<usize>, bool)| (integrate::first(a.0, b.0), a.1 | b.1);
        let (contacts, worst, opened, t_open) = match pool {
            Some(pool) => {
                use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
                // Both passes in one parallel region. Each thread runs the first passes of a
                // run of consecutive blocks, then takes single blocks from the end of the
                // longest run left. A block's second pass (and opening) follows as soon as the
                // first passes of every block whose rows reach it are over (`deps`), usually
                // at once on the thread whose cache holds it. The same arithmetic per
                // particle, and the same order of every sum, as serially. Nothing is
                // allocated: the blocks' flags and results are kept from step to step.
                sched.reset(nb);
                let BlockSched { done, opening: open_claimed, out } = &*sched;
                let crosses = &*cross;
                // Forces, torques and the pairs' history as cells: a block's share of them is
                // written by one thread at a time, as the schedule below keeps them apart.
                let (fc, tc) = (Shared::cells(&mut force), Shared::cells(&mut torque));
                let hc = nl.hist.cells();
                let rows = |b: usize| block_range(b, bs, n);
                // Block c's second pass and opening, its forces in `fb`, `tb`.
                let second_in = |c: usize, fb: &mut [DVec3], tb: &mut [DVec3]| {
                    let lo = c * bs;
                    // Blocks before the first one that reaches this one leave it nothing (and
                    // may still be running).
                    for a in deps[c].0 as usize..c {
                        add_cross(lo, fb, tb, &crosses.lock(a));
                    }
                    freeze(lo, fb, tb);
                    if let Some(o) = &open {
                        let t0 = Instant::now();
                        // SAFETY: block c is claimed once (`open_claimed`), and opened only when
                        // the first passes of blocks deps[c].0..=c are all over (`ready`, or for
                        // a block opened at once the check before its first pass). A first
                        // pass still running is then of a later block, whose rows read only
                        // particles after their own (every row's partners come after it), or of
                        // a block before deps[c].0, whose rows read no particle of block c
                        // (`block_deps`, made from this very list: every build empties it).
                        // Nothing else reads or writes block c's state while it is opened.
                        let m = unsafe { motion_mut(&st, orientation, lo..lo + fb.len()) };
                        let opened = open_block(o, lo, (&*fb, &*tb), m);
                        let mut slot = out.lock(c);
                        (slot.opened, slot.t_open) = (opened, t0.elapsed());
                    }
                };
                // Block c's second pass on the forces its first pass left in the arrays.
                let second = |c: usize| {
                    let (lo, hi) = rows(c);
                    // SAFETY: block c's first pass, the only other writer of its forces, is
                    // over (`ready(c)`, read after its `done` flag was set), and its second pass
                    // runs once (claimed in `open_claimed`); no other block touches them.
                    let (fb, tb) = unsafe { (Shared::slice_mut(fc, lo..hi), Shared::slice_mut(tc, lo..hi)) };
                    second_in(c, fb, tb);
                };
                // Block b's first pass. Its forces go to its part of the arrays, for its second
                // pass; or, with `scratch` (block b claimed for opening at once: the blocks
                // whose rows reach it are through their first passes), to a thread's scratch,
                // and its second pass and opening follow at once.
                let first = |b: usize, scratch: Option<&mut BlockForces>| {
                    let (lo, hi) = rows(b);
                    // SAFETY: `runs` hands block b out once, and the history of its rows' pairs
                    // (start[lo]..start[hi]) belongs to no other block.
                    let h = unsafe { hc.range(start[lo] as usize..start[hi] as usize) };
                    let pass = |h, f: &mut [DVec3], t: &mut [DVec3]| {
                        let found = block(&st, (lo, hi, h, f, t, &mut crosses.lock(b)));
                        out.lock(b).found = found;
                    };
                    match scratch {
                        None => {
                            // SAFETY: block b's forces are written by its first pass (this one,
                            // run once) and then by its second, which waits for `done[b]`.
                            let (fb, tb) = unsafe { (Shared::slice_mut(fc, lo..hi), Shared::slice_mut(tc, lo..hi)) };
                            pass(h, fb, tb);
                            done[b].store(true, SeqCst);
                        }
                        Some((sf, sq)) => {
                            let (sf, sq) = (&mut sf[..hi - lo], &mut sq[..hi - lo]);
                            pass(h, &mut *sf, &mut *sq);
                            done[b].store(true, SeqCst);
                            second_in(b, sf, sq);
                        }
                    }
                };
                let threads = pool.current_num_threads().clamp(1, nb);
                let n_open = AtomicUsize::new(0);
                // Block c can be opened once the first passes of the blocks from the first one
                // whose rows reach it up to c itself are over (earlier blocks never read it):
                // deps[c].0 is that first block.
                let ready = |c: usize| (deps[c].0 as usize..=c).all(|b| done[b].load(SeqCst));
                let try_open = |c: usize| {
                    if !open_claimed[c].swap(true, SeqCst) {
                        n_open.fetch_add(1, SeqCst);
                        second(c);
                    }
                };
                // Each thread starts on a run of consecutive blocks (so that a block's opening
                // finds what its first pass left in the cache, and the blocks it reads are its
                // own), then takes single blocks from the end of the longest run left.
                let runs = crate::shared::Runs::new(nb, threads);
                let scratch = &*scratch;
                let worker = |t: usize| {
                    let mut idle = 0u32;
                    // Only with the opening fused: otherwise the forces must reach the arrays.
                    let mut own = open.as_ref().map(|_| scratch.lock(t));
                    loop {
                        if n_open.load(SeqCst) == nb {
                            break;
                        }
                        if let Some(b) = runs.next(t) {
                            let at_once = own.is_some()
                                && (deps[b].0 as usize..b).all(|a| done[a].load(SeqCst))
                                && !open_claimed[b].swap(true, SeqCst);
                            if at_once {
                                n_open.fetch_add(1, SeqCst);
                            }
                            first(b, own.as_deref_mut().filter(|_| at_once));
                            // The block itself, and those after it that waited for it.
                            for c in b..=deps[b].1 as usize {
                                if deps[c].0 as usize <= b && !open_claimed[c].load(SeqCst) && ready(c) {
                                    try_open(c);
                                }
                            }
                        } else if let Some(c) = (0..nb).find(|&c| !open_claimed[c].load(SeqCst) && ready(c)) {
                            try_open(c);
                        } else {
                            // The first passes some opening waits for are under way elsewhere
                            // (more threads than cores: let the one that holds them run).
                            idle += 1;
                            if idle % 64 == 0 {
                                std::thread::yield_now();
                            } else {
                                std::hint::spin_loop();
                            }
                        }
                    }
                };
                crate::shared::Runs::on_threads(pool, threads, worker);
                let (mut acc, mut opened, mut t_open) = ((0, (0.0, 0)), (None, false), Duration::ZERO);
                for b in 0..nb {
                    let slot = out.lock(b);
                    (acc, opened) = (reduce(acc, slot.found), merge(opened, slot.opened));
                    t_open += slot.t_open;
                }
                // The opening's share of the stage's time: its time summed over the threads,
                // divided by their number.
                (acc.0, acc.1, opened, t_open / threads as u32)
            }
            None => {
                // Serially, block after block through both passes and the opening pass: once
                // blocks 0..=b are through the first pass, nothing reads or adds to block b's
                // particles any more (every row's partners come after it). Nothing is allocated.
                // With the opening fused, nothing reads a block's forces after its opening:
                // they are summed in one block's scratch, which stays in the cache, and the
                // particles' force arrays are neither written nor read (each one of them is
                // 24 bytes per particle to and from memory at every step). The same sums.
                let (mut acc, mut opened, mut t_open) = ((0, (0.0, 0)), (None, false), Duration::ZERO);
                // The blocks' pieces, in order: its rows lo..hi, its forces and torques, its
                // piece of the history.
                let mut hist_rest = nl.hist.view_mut();
                let (mut f_rest, mut t_rest) = (&mut force[..], &mut torque[..]);
                for b in 0..nb {
                    let (lo, hi) = block_range(b, bs, n);
                    let h;
                    (h, hist_rest) = hist_rest.split_at((start[hi] - start[lo]) as usize);
                    let (fb, fr) = std::mem::take(&mut f_rest).split_at_mut(hi - lo);
                    let (tb, tr) = std::mem::take(&mut t_rest).split_at_mut(hi - lo);
                    (f_rest, t_rest) = (fr, tr);
                    let (fb, tb) = match open {
                        Some(_) => {
                            let (sf, sq) = scratch.get_mut(0);
                            (&mut sf[..hi - lo], &mut sq[..hi - lo])
                        }
                        None => (fb, tb),
                    };
                    acc = reduce(acc, block(&st, (lo, hi, h, &mut *fb, &mut *tb, cross.get_mut(b))));
                    for a in 0..b {
                        add_cross(lo, fb, tb, cross.get_mut(a));
                    }
                    freeze(lo, fb, tb);
                    if let Some(o) = &open {
                        let t0 = Instant::now();
                        // SAFETY: one thread, and block b's pair pass is over: nothing else
                        // touches its state while these slices live.
                        let m = unsafe { motion_mut(&st, orientation, lo..hi) };
                        opened = merge(opened, open_block(o, lo, (&*fb, &*tb), m));
                        t_open += t0.elapsed();
                    }
                }
                (acc.0, acc.1, opened, t_open)
            }
        };
        (p.force, p.torque) = (force, torque);
        (contacts, worst, open.map(|_| (opened, t_open)))
    }
}

/// Where a force block's pair contributions go: to its own particles `lo..hi` at once (forces
/// `f` and torques `t` from `lo`), to particles of later blocks into `items` (with their range).
struct Scatter<'a> {
    f: &'a mut [DVec3],
    t: &'a mut [DVec3],
    lo: usize,
    hi: usize,
    items: &'a mut Vec<(u32, DVec3, DVec3)>,
    j_min: &'a mut u32,
    j_max: &'a mut u32,
}

impl Scatter<'_> {
    /// Pair (i, j)'s force on i (−force on j) and torques on i and (−) j. Always inlined: as a
    /// call it took its vectors from the stack, stored as three numbers and loaded as pairs,
    /// a stalled load on every contact.
    #[inline(always)]
    fn add(&mut self, i: usize, j: u32, force: DVec3, ti: DVec3, tj: DVec3) {
        let lo = self.lo;
        self.f[i - lo] += force;
        self.t[i - lo] += ti;
        if (j as usize) < self.hi {
            self.f[j as usize - lo] -= force;
            self.t[j as usize - lo] -= tj;
        } else {
            self.items.push((j, force, tj));
            *self.j_min = (*self.j_min).min(j);
            *self.j_max = (*self.j_max).max(j);
        }
    }
}

/// A force block's forces and torques, summed apart from the particles' arrays.
type BlockForces = (Vec<DVec3>, Vec<DVec3>);

/// The threaded force stage's record of each block (see [`pair_forces`]), kept from step to
/// step so that no step allocates it: whether its first pass is over, whether it has been
/// claimed for its second pass and opening, and what its passes found. Scratch, not state: a
/// clone starts with none.
#[derive(Debug, Default)]
pub(crate) struct BlockSched {
    done: Vec<std::sync::atomic::AtomicBool>,
    opening: Vec<std::sync::atomic::AtomicBool>,
    out: Buffers<BlockOut>,
}

/// What a force block's passes found: touching pairs and the worst overlap, what its opening
/// pass found and the time it took.
#[derive(Debug, Default)]
struct BlockOut {
    found: (usize, (f64, usize)),
    opened: Opened,
    t_open: Duration,
}

impl BlockSched {
    /// `nb` blocks, none through a pass.
    fn reset(&mut self, nb: usize) {
        for flags in [&mut self.done, &mut self.opening] {
            flags.resize_with(nb, Default::default);
            flags.iter_mut().for_each(|f| *f.get_mut() = false);
        }
        self.out.resize(nb);
        (0..nb).for_each(|b| *self.out.get_mut(b) = BlockOut::default());
    }

    fn bytes(&self) -> usize {
        held(&self.done) + held(&self.opening) + self.out.bytes(|_| 0)
    }
}

impl Clone for BlockSched {
    fn clone(&self) -> Self {
        BlockSched::default()
    }
}

/// What an opening pass found: the first particle whose state is not finite, and whether one
/// moved half the skin.
type Opened = (Option<usize>, bool);

/// The next step's opening pass, fused into the force stage (see [`pair_forces`]): half the
/// time step, the time step, the squared limit of displacement from the neighbour list's
/// reference positions, whether orientations turn.
pub(crate) struct FusedOpen {
    h: f64,
    dt: f64,
    lim2: f64,
    rotate: bool,
}

/// Per block of `bs` of the `n` particles, for the list `start`/`partner`: the first block
/// whose rows read particles of the block, and the last block whose particles the rows of the
/// blocks up to this one read (see [`crate::neighbor::BlockDeps`]).
fn block_deps(start: &[u32], partner: &[u32], bs: usize, n: usize) -> Vec<(u32, u32)> {
    let nb = n.div_ceil(bs);
    // The last particle each block's rows read (its own last one at least).
    let reach: Vec<usize> = (0..nb)
        .map(|b| {
            let (lo, hi) = block_range(b, bs, n);
            let rows = &partner[start[lo] as usize..start[hi] as usize];
            rows.iter().map(|&j| j as usize).max().unwrap_or(0).max(hi - 1)
        })
        .collect();
    let first: Vec<u32> = (0..nb).map(|c| (0..=c).find(|&b| reach[b] >= c * bs).unwrap_or(c) as u32).collect();
    (0..nb)
        .map(|b| {
            let last = (b..nb).rev().find(|&c| first[c] as usize <= b).unwrap_or(b);
            (first[b], last as u32)
        })
        .collect()
}

/// A block's positions, orientations, velocities and spins, to advance.
type Motion<'a> = (&'a mut [DVec3], &'a mut [DQuat], &'a mut [DVec3], &'a mut [DVec3]);

/// The particles `r`'s state in `st` (and `orientation`) as mutable slices.
///
/// # Safety
/// Nothing else reads or writes these particles' positions, orientations, velocities or spins
/// while the slices live.
unsafe fn motion_mut<'a>(
    st: &PairState<'a>,
    orientation: &'a [Shared<DQuat>],
    r: std::ops::Range<usize>,
) -> Motion<'a> {
    // SAFETY: the caller's promise is the one `Shared::slice_mut` asks for.
    unsafe {
        (
            Shared::slice_mut(st.position, r.clone()),
            Shared::slice_mut(orientation, r.clone()),
            Shared::slice_mut(st.velocity, r.clone()),
            Shared::slice_mut(st.omega, r),
        )
    }
}

/// xᵢ − xⱼ, through the minimum image only for rows that may need it
/// ([`NeighborList::direct`]).
#[inline(always)]
fn separation(pos: &[Shared<DVec3>], direct: &[bool], per: &crate::boundary::Image, i: usize, j: usize) -> DVec3 {
    let d = pos[i].get() - pos[j].get();
    if direct[i] {
        d
    } else {
        per.of(d)
    }
}

/// The contact input of pair (i, j) with unit normal `n` (from j to i) and `overlap`, and the
/// lever arms aᵢ, aⱼ. Both forces act at one point, the middle of the overlap (or gap), at −aᵢn
/// from i and +aⱼn from j, so that the torques conserve angular momentum exactly.
#[inline(always)]
fn pair_input<B: Bodies>(p: &B, i: usize, j: usize, n: DVec3, overlap: f64, rolling: bool) -> (ContactInput, f64, f64) {
    let (ri, rj) = (p.radius(i), p.radius(j));
    let (ai, aj) = (ri - 0.5 * overlap, rj - 0.5 * overlap);
    let (wi, wj) = (p.omega(i), p.omega(j));
    let c = ContactInput {
        n,
        overlap,
        r1: ri,
        r2: rj,
        r_eff: ri * rj / (ri + rj),
        m_eff: effective_mass(p.mass(i), p.fixed(i), p.mass(j), p.fixed(j)),
        v_rel: p.velocity(i) - p.velocity(j) - (ai * wi + aj * wj).cross(n),
        w_rel: wi - wj,
        rolling_inertia: if rolling { rolling_inertia(p, i, Some(j)) } else { 0.0 },
    };
    (c, ai, aj)
}

/// The contact input of particle i against the wall contact `wc` (a wall spinning at
/// `wall_omega`), and the lever arm.
#[inline]
fn wall_input(p: &Particles, i: usize, wc: &WallContact, wall_omega: DVec3, overlap: f64) -> (ContactInput, f64) {
    let ri = p.radius[i];
    let ai = ri - 0.5 * overlap;
    let n = wc.normal;
    let c = ContactInput {
        n,
        overlap,
        r1: ri,
        r2: f64::INFINITY,
        r_eff: ri,
        m_eff: p.mass[i],
        v_rel: p.velocity[i] - (ai * p.omega[i]).cross(n) - wc.velocity,
        w_rel: p.omega[i] - wall_omega,
        rolling_inertia: rolling_inertia(p, i, None),
    };
    (c, ai)
}

/// I_r = [1/(I₁ + m₁r₁²) + 1/(I₂ + m₂r₂²)]⁻¹ (Ai et al., Powder Technol. 206 (2011) 269), the
/// inertia of rolling without slip; a fixed body or a wall contributes nothing.
#[inline]
fn rolling_inertia<B: Bodies>(p: &B, i: usize, j: Option<usize>) -> f64 {
    let inv = |k: usize| {
        if p.fixed(k) {
            0.0
        } else {
            1.0 / (1.0 / p.inv_inertia(k) + p.mass(k) * p.radius(k) * p.radius(k))
        }
    };
    let s = inv(i) + j.map_or(0.0, inv);
    if s > 0.0 {
        1.0 / s
    } else {
        f64::INFINITY
    }
}

/// What the contact kernels read of the particles, by index: [`Particles`] itself, or the
/// force stage's [`PairState`]. Radii, masses, fixed flags, materials and inverse inertias are
/// plain slices in both ([`Props`]); velocities and spins are read as each stores them.
pub(crate) trait Bodies {
    fn props(&self) -> Props<'_>;
    fn velocity(&self, i: usize) -> DVec3;
    fn omega(&self, i: usize) -> DVec3;
    #[inline(always)]
    fn radius(&self, i: usize) -> f64 {
        self.props().radius[i]
    }
    #[inline(always)]
    fn mass(&self, i: usize) -> f64 {
        self.props().mass[i]
    }
    #[inline(always)]
    fn fixed(&self, i: usize) -> bool {
        self.props().fixed[i]
    }
    #[inline(always)]
    fn material(&self, i: usize) -> u32 {
        self.props().material[i]
    }
    #[inline(always)]
    fn inv_inertia(&self, i: usize) -> f64 {
        self.props().inv_inertia[i]
    }
}

/// The particle properties no stage of a step changes.
#[derive(Clone, Copy)]
pub(crate) struct Props<'a> {
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub fixed: &'a [bool],
    pub material: &'a [u32],
    pub inv_inertia: &'a [f64],
}

impl Bodies for Particles {
    #[inline(always)]
    fn props(&self) -> Props<'_> {
        let Particles { radius, mass, fixed, material, inv_inertia, .. } = self;
        Props { radius, mass, fixed, material, inv_inertia }
    }
    #[inline(always)]
    fn velocity(&self, i: usize) -> DVec3 {
        self.velocity[i]
    }
    #[inline(always)]
    fn omega(&self, i: usize) -> DVec3 {
        self.omega[i]
    }
}

/// The particles as the force stage reads them while it opens blocks of them for the next
/// step: positions, velocities and spins as [`Shared`] cells (a block's are written by its
/// opening pass while later blocks' pair passes read theirs), the rest plain slices that
/// nothing writes during the stage.
pub(crate) struct PairState<'a> {
    pub position: &'a [Shared<DVec3>],
    pub velocity: &'a [Shared<DVec3>],
    pub omega: &'a [Shared<DVec3>],
    pub props: Props<'a>,
}

impl Bodies for PairState<'_> {
    #[inline(always)]
    fn props(&self) -> Props<'_> {
        self.props
    }
    #[inline(always)]
    fn velocity(&self, i: usize) -> DVec3 {
        self.velocity[i].get()
    }
    #[inline(always)]
    fn omega(&self, i: usize) -> DVec3 {
        self.omega[i].get()
    }
}

/// Systems of at least this many particles are reordered by cell every [`REORDER_EVERY`]-th
/// neighbour build (particle indices then change; stable ids never do).
pub const REORDER_MIN: usize = 1024;
/// See [`REORDER_MIN`].
pub const REORDER_EVERY: u64 = 16;

/// m* = m₁m₂/(m₁+m₂); against a fixed body, the moving body's own mass (as LAMMPS
/// `fix freeze` with `gran/*` pair styles).
#[inline]
fn effective_mass(m1: f64, fixed1: bool, m2: f64, fixed2: bool) -> f64 {
    match (fixed1, fixed2) {
        (true, false) => m2,
        (false, true) => m1,
        _ => m1 * m2 / (m1 + m2),
    }
}

#[cfg(test)]
mod tests {
    /// Three blocks of two particles; rows 0 → {1, 3}, 2 → {3}, 4 → {5}: block 0 reads block 1,
    /// nothing reads block 2 from outside.
    #[test]
    fn block_deps_follow_the_rows() {
        let (start, partner) = ([0, 2, 2, 3, 3, 4, 4], [1, 3, 3, 5]);
        assert_eq!(super::block_deps(&start, &partner, 2, 6), [(0, 1), (0, 1), (2, 2)]);
        // A row of block 0 reaching block 2 makes block 2 wait for blocks 0 and 1.
        let (start, partner) = ([0, 2, 2, 3, 3, 4, 4], [1, 5, 3, 5]);
        assert_eq!(super::block_deps(&start, &partner, 2, 6), [(0, 2), (0, 2), (0, 2)]);
    }
}
