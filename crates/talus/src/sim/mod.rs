//! The simulation: persistent state (materials, particles, walls, contact history, time) plus
//! scratch (pair table, timers), and the step loop.

use glam::DVec3;

use crate::boundary::{Periodic, Shear};
use crate::clump::Clumps;
use crate::contact::{ContactLaw, PairProps};
use crate::error::{positive, Result, TalusError};
use crate::insert::{Pour, Region};
use crate::material::{Material, MaterialId, PairOverride, PairTable};
use crate::neighbor::NeighborList;
use crate::particles::Particles;
use crate::timestep::{critical_step, CriticalStep};
use crate::wall::Wall;

mod bodies;
mod clumps;
mod edit;
mod external;
mod forces;
mod inherit;
mod lanes;
mod observe;
mod pairs;
pub mod partition;
mod phase;
mod removal;
mod saved;
mod scratch;
mod servos;
mod step;
mod stress;
mod walls;

pub use inherit::{AddedState, StateInsert};
pub use observe::{Body, ContactInfo, MemoryUse, StageTimers};
pub use partition::{Ghost, Grains};
use phase::Phase;
use removal::Removal;
pub use removal::DOMAIN_FACES;
use scratch::Scratch;
pub use step::{REORDER_EVERY, REORDER_MIN};
pub use stress::{BoxStress, ShearFlow};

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
    /// Lees–Edwards shear across two periodic axes ([`Shear`]): the images beyond the gradient
    /// faces slide along the flow axis.
    pub shear: Option<Shear>,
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
            shear: None,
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
    // What it simulates.
    config: SimConfig,
    materials: Vec<Material>,
    overrides: Vec<((MaterialId, MaterialId), PairOverride)>,
    walls: Vec<Wall>,
    pours: Vec<Pour>,
    // Its state: what a checkpoint holds.
    particles: Particles,
    /// The neighbour list, which holds the contact histories.
    neighbors: NeighborList,
    time: f64,
    step: u64,
    next_id: u64,
    removal: Removal,
    // Where it stands.
    phase: Phase,
    /// Within one run, the clumps' close of the last step is left to this step's clump
    /// opening (one pass over the bodies instead of two, the same arithmetic): never seen
    /// by a caller, as [`Phase::KickPending`].
    clumps_close_pending: bool,
    /// The error that stopped it: every later step returns it.
    failed: Option<TalusError>,
    /// In a distributed run, this process's share (see [`crate::partition`]).
    share: Share,
    // What it derives, and how it runs.
    /// The pair table, built from the materials, walls and laws at setup.
    table: Option<PairTable>,
    /// What the last force evaluation found.
    last: LastForces,
    timers: StageTimers,
    /// Worker threads (`None`: serial).
    pool: Option<std::sync::Arc<rayon::ThreadPool>>,
    scratch: Scratch,
    /// Rigid clumps of spheres: their templates and bodies (members are particles).
    clumps: Clumps,
    /// Every pair through the general kernel, never the fast path (for tests).
    general_path: bool,
    /// What saved states added before the first step leave for its setup.
    inherited: Option<inherit::Inherited>,
    /// The forces a continued state brought, until the first step (see
    /// [`Simulation::keep_inherited_forces`]).
    inherited_forces: Option<inherit::SavedForces>,
    /// The servo on a sheared box's gradient length that holds the normal stress on the
    /// shear plane (its target the stress times the plane's area, N).
    box_servo: Option<crate::wall::Servo>,
}

/// What the last force evaluation found, besides the forces themselves.
#[derive(Debug, Clone, Default)]
struct LastForces {
    /// The force (N) and torque (N m, about its centre of motion) the particles exert on each
    /// wall.
    wall_force: Vec<DVec3>,
    wall_torque: Vec<DVec3>,
    /// Particle–particle and particle–wall contacts.
    contacts: usize,
    /// Particle–particle contacts.
    pair_contacts: usize,
    /// The largest overlap over the smaller radius of its pair.
    max_overlap_ratio: f64,
}

/// One process's share of a distributed run (see [`crate::partition`]).
#[derive(Debug, Clone, Default)]
struct Share {
    /// Trailing particles that are ghosts (copies of other processes' particles).
    ghosts: usize,
    /// Set by [`Simulation::finish_repartition`]: the particles are one process's share,
    /// stepped by [`Simulation::begin_step`] and its companions only.
    partitioned: bool,
    /// An in-place repartition between its phases.
    repart: Option<partition::Repart>,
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
            walls: Vec::new(),
            pours: Vec::new(),
            particles: Particles::default(),
            neighbors: NeighborList::new(0.0),
            time: 0.0,
            step: 0,
            next_id: 0,
            removal: Removal::default(),
            phase: Phase::Stale,
            clumps_close_pending: false,
            failed: None,
            share: Share::default(),
            table: None,
            last: LastForces::default(),
            timers: StageTimers::default(),
            pool,
            scratch: Scratch::default(),
            clumps: Clumps::default(),
            general_path: false,
            inherited: None,
            inherited_forces: None,
            box_servo: None,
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
        finite_state(
            &obj,
            [("position", s.position), ("velocity", s.velocity), ("angular_velocity", s.angular_velocity)],
        )?;
        let density = self.materials[s.material.0 as usize].density;
        let (v, w) = if s.fixed { (DVec3::ZERO, DVec3::ZERO) } else { (s.velocity, s.angular_velocity) };
        self.particles.push(id, s.position, v, w, s.radius, density, s.material.0, s.fixed);
        self.next_id += 1;
        // The next step re-checks the time step and re-evaluates forces (history untouched).
        self.neighbors.invalidate();
        self.invalidate();
        Ok(id)
    }

    /// Adds a wall and returns its index.
    pub fn add_wall(&mut self, w: Wall) -> Result<usize> {
        self.check_material("wall", w.material)?;
        self.walls.push(w);
        self.last.wall_force.push(DVec3::ZERO);
        self.last.wall_torque.push(DVec3::ZERO);
        self.table = None;
        self.invalidate();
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
        self.particles.len() - self.share.ghosts
    }

    /// Ghosts among the particles (0 outside a distributed run).
    pub fn ghost_count(&self) -> usize {
        self.share.ghosts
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
        self.neighbors.rebuilds()
    }
    /// The Verlet skin in use (m), once the first step has fixed it.
    pub fn skin(&self) -> f64 {
        self.neighbors.skin()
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
            self.invalidate();
        }
        Ok(())
    }

    /// The pair table (built).
    pub(crate) fn table_ref(&self) -> &PairTable {
        self.table.as_ref().expect("table built by setup")
    }

    /// The reach of the longest-range pair beyond contact (m), known after setup.
    pub fn neighbor_range(&self) -> f64 {
        self.neighbors.range()
    }

    /// Marks the state as changed from outside: the next setup rebuilds the list and
    /// evaluates the forces. Never between two steps of one run, which no caller sees.
    pub(crate) fn invalidate(&mut self) {
        debug_assert!(matches!(self.phase, Phase::Stale | Phase::Ready), "state changed inside a run");
        self.phase = Phase::Stale;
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
            // A member's contact moves less than its body's mass (the body turns).
            let mass = p.body_of(i).map_or(p.mass[i], |b| self.clumps.contact_mass_bound(b as usize));
            m_min[m] = m_min[m].min(mass);
        }
        for pour in &self.pours {
            let m = pour.material.0 as usize;
            let density = self.materials[m].density;
            let (r, mass) = match pour.shape.and_then(|t| self.clumps.templates().get(t)) {
                // Clumps to come: the smallest member and the bound of the bodies' mass of the
                // smallest clump (the template scaled to the smallest radius drawn).
                Some(t) => {
                    let k = pour.sizes.min_radius() / t.bounding_radius();
                    let r = k * t.components.iter().map(|c| c.radius).fold(f64::INFINITY, f64::min);
                    let (m, i) = (density * t.volume * k.powi(3), density * t.principal.x * k.powi(5));
                    (r, crate::clump::bodies::contact_mass_bound(m, i, k * t.bounding_radius()))
                }
                None => {
                    let r = pour.sizes.min_radius();
                    (r, density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
                }
            };
            r_min[m] = r_min[m].min(r);
            m_min[m] = m_min[m].min(mass);
        }
        let table = self.table.as_ref().expect("table built");
        Ok(critical_step(&r_min, &m_min, &self.materials, table, self.walls.len()))
    }

    /// The periodic box, checked: each periodic length must exceed twice the interaction
    /// cut-off (largest radius `r_max`, Verlet `skin`, bonded `range`) so that the nearest
    /// image is the only one that can touch, and twice the widest clump.
    fn periodic_box(&self, r_max: f64, skin: f64, range: f64) -> Result<Periodic> {
        let axes = self.config.periodic;
        if !axes.iter().any(|a| *a) {
            return Ok(Periodic::default());
        }
        let d = self.config.domain.ok_or_else(|| TalusError::Setup("periodic boundaries need a domain".into()))?;
        let len = d.max - d.min;
        let cut = 2.0 * r_max + skin + range;
        // A clump spans twice its bounding radius: a box shorter than twice that would hold a
        // clump beside its own image, and members more than one box length from its centre.
        let span = 2.0 * self.clumps.max_bounding_radius();
        for k in 0..3 {
            if axes[k] && len[k] <= 2.0 * cut.max(span) {
                return Err(TalusError::InvalidParameter {
                    object: "domain".into(),
                    field: "periodic",
                    value: len[k].into(),
                    problem: format!(
                        "a periodic length must exceed twice the interaction cut-off (2 r_max + skin + range = {cut:.4e} m) \
                         and twice the widest clump ({span:.4e} m)"
                    ),
                });
            }
        }
        let shear = self.config.shear;
        if let Some(s) = shear {
            self.check_shear(&s, axes)?;
        }
        Ok(Periodic { min: d.min, len, axes, shear, motion: Default::default() })
    }

    /// Lees–Edwards shear needs its flow and gradient axes periodic and distinct, a finite
    /// rate, and no clumps (a clump across the sliding faces would need members at moving
    /// images).
    fn check_shear(&self, s: &Shear, axes: [bool; 3]) -> Result<()> {
        let bad = |field: &'static str, value: f64, problem: &str| {
            Err(TalusError::InvalidParameter {
                object: "shear".into(),
                field,
                value: value.into(),
                problem: problem.into(),
            })
        };
        if s.flow > 2 || s.gradient > 2 || s.flow == s.gradient {
            return bad("gradient", s.gradient as f64, "the flow and gradient axes must be two different axes");
        }
        if !axes[s.flow] || !axes[s.gradient] {
            return bad("flow", s.flow as f64, "Lees–Edwards shear needs the flow and gradient axes periodic");
        }
        if !s.rate.is_finite() {
            return bad("rate", s.rate, "must be finite");
        }
        if !self.clumps.is_empty() {
            return bad("rate", s.rate, "Lees–Edwards shear of clumps is not supported yet (spheres only)");
        }
        Ok(())
    }

    /// Changes the time step (s); checked against the critical step at the next step.
    pub fn set_dt(&mut self, dt: f64) -> Result<()> {
        positive("simulation", "dt", dt)?;
        self.config.dt = dt;
        self.invalidate();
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
        if let Some(t) = pour.shape {
            self.check_poured_shape(t)?;
        }
        self.pours.push(pour);
        self.invalidate();
        Ok(())
    }

    /// The pours.
    pub fn pours(&self) -> &[Pour] {
        &self.pours
    }
}

/// Refuses a new particle's or clump's `state` (field, vector) with a component that is not
/// a finite number.
pub(super) fn finite_state(obj: &str, state: [(&'static str, DVec3); 3]) -> Result<()> {
    match state.into_iter().find(|(_, v)| !v.is_finite()) {
        Some((field, v)) => Err(TalusError::InvalidParameter {
            object: obj.to_string(),
            field,
            value: v.into(),
            problem: "every component must be a finite number".into(),
        }),
        None => Ok(()),
    }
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
