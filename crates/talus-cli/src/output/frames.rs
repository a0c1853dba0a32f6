//! The VTK frames of a run, each series with its ParaView collection: particles
//! (`particles.pvd`), the contact network (`contacts.pvd`), the walls (`walls.pvd`) and the
//! clumps' bodies (`bodies.pvd`).

use std::borrow::Cow;
use std::collections::HashMap;
use std::io;
use std::path::{Path, PathBuf};

use talus::checkpoint::SavedParticle;
use talus::glam::{DQuat, DVec3};
use talus::{Body, Simulation};

use super::write_atomic;
use crate::vtk::{pvd, pvtu, read_pvd, Array, Entry, FieldValue, Grid, VTK_LINE, VTK_TRIANGLE};

/// What a frame shows: a simulation's particles, clumps and walls at a time, taken from the
/// host's state ([`Shown::of`]) or from a device's snapshot ([`Shown::device`], without the
/// state's return to the host).
pub struct Shown<'a> {
    sim: &'a Simulation,
    time: f64,
    particles: Columns<'a>,
    bodies: Vec<BodyRow>,
    /// The servo walls' offsets along their normals (wall, m) where they are not the host's
    /// walls' own (a device's, which steers them).
    servos: Vec<(usize, f64)>,
    /// Where its contact network comes from.
    network: Network,
}

/// The contact network a frame shows: the host's, listed from its state when a frame shows
/// it; one a device recorded; or none (a device's state without its contacts).
enum Network {
    Host,
    Recorded(Vec<talus::ContactInfo>),
    Unknown,
}

/// The particles' columns of a frame.
struct Columns<'a> {
    ids: Cow<'a, [u64]>,
    radii: Cow<'a, [f64]>,
    materials: Cow<'a, [u32]>,
    masses: Cow<'a, [f64]>,
    positions: Cow<'a, [DVec3]>,
    velocities: Cow<'a, [DVec3]>,
    angular_velocities: Cow<'a, [DVec3]>,
    forces: Cow<'a, [DVec3]>,
    torques: Cow<'a, [DVec3]>,
    /// Which clump each particle belongs to, by the clump's id (−1: none); None where there
    /// are no clumps.
    bodies: Option<Vec<i64>>,
}

/// A clump as a frame shows it.
struct BodyRow {
    /// Its id: its first member's.
    id: u64,
    template: u32,
    scale: f64,
    mass: f64,
    position: DVec3,
    velocity: DVec3,
    /// Orientation, body to space.
    orientation: DQuat,
    /// Angular momentum in the body frame (kg m²/s) and principal moments (kg m²).
    momentum: DVec3,
    inertia: DVec3,
}

impl BodyRow {
    /// Angular velocity in space (rad/s), as `Rotor::omega` computes it.
    fn omega(&self) -> DVec3 {
        self.orientation * (self.momentum / self.inertia)
    }
}

impl<'a> Shown<'a> {
    /// The host's state of `sim` (in a distributed run, this rank's owned particles).
    pub fn of(sim: &'a Simulation) -> Self {
        let p = sim.particles();
        let n = sim.owned_count();
        let clumps = sim.clumps();
        let bodies = (!clumps.is_empty())
            .then(|| (0..n).map(|i| p.body_of(i).map_or(-1, |b| clumps.body_id(p, b as usize) as i64)).collect());
        let particles = Columns {
            ids: Cow::Borrowed(&p.ids()[..n]),
            radii: Cow::Borrowed(&p.radii()[..n]),
            materials: Cow::Borrowed(&p.materials()[..n]),
            masses: Cow::Borrowed(&p.masses()[..n]),
            positions: Cow::Borrowed(&p.positions()[..n]),
            velocities: Cow::Borrowed(&p.velocities()[..n]),
            angular_velocities: Cow::Borrowed(&p.angular_velocities()[..n]),
            forces: Cow::Borrowed(&p.forces()[..n]),
            torques: Cow::Borrowed(&p.torques()[..n]),
            bodies,
        };
        let bodies = (clumps.bodies().iter().enumerate())
            .map(|(k, b)| BodyRow {
                id: clumps.body_id(p, k),
                template: b.template,
                scale: b.scale,
                mass: b.mass,
                position: b.position,
                velocity: b.velocity,
                orientation: b.rotor.orientation,
                momentum: b.rotor.momentum,
                inertia: b.rotor.inertia,
            })
            .collect();
        Shown { sim, time: sim.time(), particles, bodies, servos: Vec::new(), network: Network::Host }
    }

    /// A device's state of `sim` at `time` (its snapshot, `talus_gpu::DeviceRun::snapshot`)
    /// and its contact network at that step, if recorded: the particles and clumps in the
    /// device's order, less those whose centre (a member: its clump's) has left the domain,
    /// which the host removes when it takes the state back (and their contacts); masses as
    /// the host computes them; the servo walls where the device has moved them.
    pub fn device(
        sim: &'a Simulation,
        state: &talus::backend::DeviceState,
        contacts: Option<Vec<talus::ContactInfo>>,
        time: f64,
    ) -> Self {
        let body_of: HashMap<u64, usize> =
            state.bodies.iter().enumerate().flat_map(|(b, body)| body.members.iter().map(move |&id| (id, b))).collect();
        let stays = |x: DVec3| sim.face_crossed(x).is_none();
        let clumps = !state.bodies.is_empty();
        let kept: Vec<_> = (state.particles.iter())
            .map(|p| (p, if clumps { body_of.get(&p.id).copied() } else { None }))
            .filter(|(p, b)| b.map_or(stays(p.x), |b| stays(state.bodies[b].x)))
            .collect();
        let column = |f: &dyn Fn(&SavedParticle) -> DVec3| Cow::Owned(kept.iter().map(|(p, _)| f(p)).collect());
        let mass = |p: &SavedParticle, b: Option<usize>| match b {
            Some(b) => state.bodies[b].mass,
            None => talus::particles::sphere_mass(sim.materials()[p.material as usize].density, p.r),
        };
        let particles = Columns {
            ids: Cow::Owned(kept.iter().map(|(p, _)| p.id).collect()),
            radii: Cow::Owned(kept.iter().map(|(p, _)| p.r).collect()),
            materials: Cow::Owned(kept.iter().map(|(p, _)| p.material).collect()),
            masses: Cow::Owned(kept.iter().map(|(p, b)| mass(p, *b)).collect()),
            positions: column(&|p| p.x),
            velocities: column(&|p| p.v),
            angular_velocities: column(&|p| p.w),
            forces: column(&|p| p.f),
            torques: column(&|p| p.t),
            bodies: clumps
                .then(|| kept.iter().map(|(_, b)| b.map_or(-1, |b| state.bodies[b].members[0] as i64)).collect()),
        };
        let bodies = (state.bodies.iter().filter(|b| stays(b.x)))
            .map(|b| BodyRow {
                id: b.members[0],
                template: b.template,
                scale: b.scale,
                mass: b.mass,
                position: b.x,
                velocity: b.v,
                orientation: b.q,
                momentum: b.momentum,
                inertia: b.inertia,
            })
            .collect();
        let servos = state.servos.iter().map(|s| (s.wall as usize, s.offset)).collect();
        let network = contacts.map_or(Network::Unknown, Network::Recorded);
        Shown { sim, time, particles, bodies, servos, network }
    }
}

/// The particles: a vertex cell each, with id, radius, material, mass, velocity, angular
/// velocity, force and torque; the material names as field data (`material NAME` = its
/// index). In a distributed run, this rank's owned particles (its piece).
pub fn particle_grid(sim: &Simulation) -> Grid {
    shown_particles(&Shown::of(sim))
}

/// The particles of a frame ([`particle_grid`]).
fn shown_particles(shown: &Shown) -> Grid {
    let p = &shown.particles;
    let mut g = Grid { points: p.positions.iter().flat_map(|x| x.to_array()).collect(), ..Default::default() };
    g.vertices();
    g.point_data = vec![
        Array::u64s("id", p.ids.iter().copied()),
        Array::f64s("radius", 1, p.radii.iter().copied()),
        Array::i32s("material", p.materials.iter().map(|&m| m as i32)),
        Array::f64s("mass", 1, p.masses.iter().copied()),
        Array::vec3s("velocity", p.velocities.iter()),
        Array::vec3s("angular_velocity", p.angular_velocities.iter()),
        Array::vec3s("force", p.forces.iter()),
        Array::vec3s("torque", p.torques.iter()),
    ];
    if let Some(bodies) = &p.bodies {
        // Which clump each sphere belongs to, by the clump's id (−1: none); a member's mass is
        // its body's.
        g.point_data.push(Array::i64s("body", bodies.iter().copied()));
    }
    g.field_data = material_names(shown.sim);
    g
}

/// The clumps as bodies: one point per clump at its centre of mass, with its id (the
/// particles' `body`), template and its scale, mass, velocity, angular velocity, orientation as a
/// quaternion (x, y, z, w: body to space) and as its three principal axes in space.
pub fn body_grid(sim: &Simulation) -> Grid {
    shown_bodies(&Shown::of(sim))
}

/// The clumps of a frame ([`body_grid`]).
fn shown_bodies(shown: &Shown) -> Grid {
    let bodies = &shown.bodies;
    let mut g = Grid { points: bodies.iter().flat_map(|b| b.position.to_array()).collect(), ..Default::default() };
    g.vertices();
    let axis = |a: DVec3| bodies.iter().map(move |b| b.orientation * a).collect::<Vec<_>>();
    let (ax, ay, az) = (axis(DVec3::X), axis(DVec3::Y), axis(DVec3::Z));
    let omega: Vec<_> = bodies.iter().map(BodyRow::omega).collect();
    let velocity: Vec<_> = bodies.iter().map(|b| b.velocity).collect();
    g.point_data = vec![
        Array::i64s("body", bodies.iter().map(|b| b.id as i64)),
        Array::i32s("template", bodies.iter().map(|b| b.template as i32)),
        Array::f64s("scale", 1, bodies.iter().map(|b| b.scale)),
        Array::f64s("mass", 1, bodies.iter().map(|b| b.mass)),
        // 1 − I₁/I₃: 0 for a clump with no long axis (a tetrahedron, a cube), whose axis_1 is
        // then arbitrary.
        Array::f64s("anisotropy", 1, bodies.iter().map(|b| 1.0 - b.inertia.x / b.inertia.z)),
        Array::vec3s("velocity", velocity.iter()),
        Array::vec3s("angular_velocity", omega.iter()),
        Array::f64s("orientation", 4, bodies.iter().flat_map(|b| b.orientation.to_array())),
        Array::vec3s("axis_1", ax.iter()),
        Array::vec3s("axis_2", ay.iter()),
        Array::vec3s("axis_3", az.iter()),
    ];
    g
}

/// `material NAME` = index, for every material.
fn material_names(sim: &Simulation) -> Vec<FieldValue> {
    sim.materials()
        .iter()
        .enumerate()
        .map(|(k, m)| FieldValue { name: format!("material {}", m.name), value: k as i64 })
        .collect()
}

/// The contact network: one line cell per contact from the particle's centre to the other
/// particle's centre (or to the contact point on a wall), with the ids, the wall (−1 for
/// pairs), the normal force on `a` as a vector and its signed magnitude (positive when
/// repulsive), the tangential force and its magnitude, and the overlap.
pub fn contact_grid(sim: &Simulation) -> Grid {
    // All the particles, a distributed run's ghosts too: a contact across a cut ends at one.
    let p = sim.particles();
    network(&sim.contacts(), (p.ids(), p.positions(), p.radii()))
}

/// The network of `contacts` between particles of these ids, positions and radii
/// ([`contact_grid`]); a contact of a particle not among them is left out.
fn network(contacts: &[talus::ContactInfo], (ids, positions, radii): (&[u64], &[DVec3], &[f64])) -> Grid {
    let index_of: HashMap<u64, usize> = ids.iter().enumerate().map(|(i, id)| (*id, i)).collect();
    // Each contact among them with its particle's index and the other's (None: a wall).
    let among: Vec<(&talus::ContactInfo, usize, Option<usize>)> = (contacts.iter())
        .filter_map(|c| {
            let j = match c.b {
                Body::Particle(id) => Some(*index_of.get(&id)?),
                Body::Wall(_) => None,
            };
            Some((c, *index_of.get(&c.a)?, j))
        })
        .collect();
    let mut g = Grid::default();
    for (k, &(c, i, j)) in among.iter().enumerate() {
        let a = positions[i];
        // The other centre as seen from `a` (its nearest periodic image).
        let b = match j {
            Some(j) => a - c.normal * (radii[i] + radii[j] - c.overlap),
            None => c.point,
        };
        g.points.extend_from_slice(&a.to_array());
        g.points.extend_from_slice(&b.to_array());
        g.cell(VTK_LINE, &[2 * k as i64, 2 * k as i64 + 1]);
    }
    let contacts: Vec<_> = among.iter().map(|(c, _, _)| *c).collect();
    let other = |c: &talus::ContactInfo| match c.b {
        Body::Particle(id) => (id as i64, -1),
        Body::Wall(w) => (-1, w as i32),
    };
    g.cell_data = vec![
        Array::u64s("a", contacts.iter().map(|c| c.a)),
        Array::i64s("b", contacts.iter().map(|c| other(c).0)),
        Array::i32s("wall", contacts.iter().map(|c| other(c).1)),
        Array::f64s("normal_force", 3, contacts.iter().flat_map(|c| (c.normal * c.normal_force).to_array())),
        Array::f64s("normal_force_magnitude", 1, contacts.iter().map(|c| c.normal_force)),
        Array::vec3s("tangential_force", contacts.iter().map(|c| &c.tangential_force)),
        Array::f64s("tangential_force_magnitude", 1, contacts.iter().map(|c| c.tangential_force.length())),
        Array::f64s("overlap", 1, contacts.iter().map(|c| c.overlap)),
    ];
    g
}

/// Walls as triangles at the time of `sim`, infinite ones cut to the domain, with the wall
/// index as cell data: the walls `pick` selects.
pub fn wall_grid(sim: &Simulation, pick: impl Fn(&talus::Wall) -> bool) -> Grid {
    shown_walls(&Shown::of(sim), pick)
}

/// The walls of a frame ([`wall_grid`]) at its time, a servo wall where its servo stands.
fn shown_walls(shown: &Shown, pick: impl Fn(&talus::Wall) -> bool) -> Grid {
    let (sim, t) = (shown.sim, shown.time);
    let mut g = Grid::default();
    let Some(bounds) = sim.config().domain else { return g };
    let mut wall_of = Vec::new();
    for (w, wall) in sim.walls().iter().enumerate().filter(|(_, w)| pick(w)) {
        let s = match shown.servos.iter().find(|(k, _)| *k == w) {
            Some(&(_, offset)) => at_offset(wall, offset, t).surface(t, &bounds),
            None => wall.surface(t, &bounds),
        };
        let first = (g.points.len() / 3) as i64;
        g.points.extend(s.vertices.iter().flat_map(|x| x.to_array()));
        for t in &s.triangles {
            g.cell(VTK_TRIANGLE, &t.map(|k| first + k as i64));
            wall_of.push(w as i32);
        }
    }
    g.cell_data = vec![Array::i32s("wall", wall_of.into_iter())];
    g
}

/// A servo wall (a plane or rectangle, light to copy) standing at `offset` along its normal
/// at time `t`.
fn at_offset(wall: &talus::Wall, offset: f64, t: f64) -> talus::Wall {
    let mut w = wall.clone();
    if let Some(servo) = w.servo.as_mut() {
        (servo.offset, servo.since) = (offset, t);
    }
    w
}

/// A wall that looks the same in every frame: still, not steered by a servo, and never
/// removed.
fn constant(w: &talus::Wall) -> bool {
    w.motion.is_static() && w.servo.is_none() && w.until.is_none()
}

/// Lines as a `.vtu` (one line cell each) with one scalar per line: the strong force network
/// exported by `talus render`.
pub fn lines_vtu(lines: &[([f64; 3], [f64; 3])], name: &str, values: &[f64]) -> Vec<u8> {
    let mut g = Grid {
        points: lines.iter().flat_map(|(a, b)| a.iter().chain(b.iter()).copied()).collect(),
        ..Default::default()
    };
    for k in 0..lines.len() as i64 {
        g.cell(VTK_LINE, &[2 * k, 2 * k + 1]);
    }
    g.cell_data = vec![Array::f64s(name, 1, values.iter().copied())];
    g.vtu(false)
}

/// What the frames hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameOptions {
    /// The contact network too.
    pub contacts: bool,
    /// The walls too.
    pub walls: bool,
    /// zlib-compressed arrays.
    pub compress: bool,
}

/// The VTK frames of one run, with their `.pvd` collections.
pub struct FrameWriter {
    dir: PathBuf,
    opts: FrameOptions,
    /// In a distributed run: (this rank, ranks). Each rank writes its piece
    /// `particles_NNNNN_R.vtu`; rank 0 also the `.pvtu` that joins them and the `.pvd`.
    piece: Option<(usize, usize)>,
    particle_frames: Vec<Entry>,
    contact_frames: Vec<Entry>,
    wall_frames: Vec<Entry>,
    body_frames: Vec<Entry>,
}

/// Name of the file of the walls that never change, written once.
const STATIC_WALLS: &str = "walls_static.vtu";

impl FrameWriter {
    /// Writes into `dir`: `particles_NNNNN.vtu`, `contacts_NNNNN.vtu`, `walls_NNNNN.vtu`.
    pub fn new(dir: &Path, opts: FrameOptions) -> Self {
        FrameWriter {
            dir: dir.to_path_buf(),
            opts,
            piece: None,
            particle_frames: Vec::new(),
            contact_frames: Vec::new(),
            wall_frames: Vec::new(),
            body_frames: Vec::new(),
        }
    }

    /// Continues the collections in `dir`, keeping the frames up to time `t` (s).
    pub fn resume(dir: &Path, opts: FrameOptions, t: f64) -> io::Result<Self> {
        let keep = |name: &str| -> io::Result<Vec<Entry>> {
            let path = dir.join(name);
            if !path.exists() {
                return Ok(Vec::new());
            }
            Ok(read_pvd(&std::fs::read_to_string(path)?).into_iter().filter(|e| e.time <= t * (1.0 + 1e-9)).collect())
        };
        let mut w = FrameWriter::new(dir, opts);
        w.particle_frames = keep("particles.pvd")?;
        if opts.contacts {
            w.contact_frames = keep("contacts.pvd")?;
        }
        if opts.walls {
            w.wall_frames = keep("walls.pvd")?;
        }
        w.body_frames = keep("bodies.pvd")?;
        Ok(w)
    }

    /// Writes pieces of a distributed run: this is `rank` of `ranks`.
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub fn pieces(mut self, rank: usize, ranks: usize) -> Self {
        self.piece = Some((rank, ranks));
        self
    }

    /// Writes one frame of the host's state of `sim` and rewrites the collections.
    pub fn write(&mut self, sim: &Simulation) -> io::Result<()> {
        self.write_shown(&Shown::of(sim))
    }

    /// Whether the frames show the contact network.
    pub fn shows_contacts(&self) -> bool {
        self.opts.contacts
    }

    /// Writes one frame of what `shown` shows and rewrites the collections: the contact
    /// network it holds (a device's), or the host's, listed from its state.
    pub fn write_shown(&mut self, shown: &Shown) -> io::Result<()> {
        let (sim, k, t) = (shown.sim, self.particle_frames.len(), shown.time);
        let network = match (&shown.network, self.opts.contacts) {
            (_, false) => None,
            (Network::Host, true) => Some(contact_grid(sim)),
            (Network::Recorded(contacts), true) => {
                let p = &shown.particles;
                Some(network(contacts, (&p.ids, &p.positions, &p.radii)))
            }
            (Network::Unknown, true) => {
                let why = "a frame of a device's state shows the contacts the device recorded: none were given";
                return Err(io::Error::new(io::ErrorKind::InvalidInput, why));
            }
        };
        self.series("particles", k, t, &shown_particles(shown))?;
        if let Some(network) = network {
            self.series("contacts", k, t, &network)?;
        }
        if self.opts.walls && self.piece.is_none_or(|(rank, _)| rank == 0) {
            self.walls(shown, k)?;
        }
        // A scenario with clump templates writes the bodies' series from its first frame (a
        // pour's clumps may come later; in a distributed run, every rank writes its piece).
        if !sim.clumps().templates().is_empty() {
            self.series("bodies", k, t, &shown_bodies(shown))?;
        }
        Ok(())
    }

    /// Frame `k` of the series `kind` (particles, contacts or bodies): a file, or a piece per
    /// rank joined by a `.pvtu`; then its collection.
    fn series(&mut self, kind: &str, k: usize, t: f64, grid: &Grid) -> io::Result<()> {
        let base = format!("{kind}_{k:05}");
        let (file, rank) = match self.piece {
            Some((rank, ranks)) => {
                let pieces: Vec<String> = (0..ranks).map(|r| format!("{base}_{r}.vtu")).collect();
                write_atomic(&self.dir.join(&pieces[rank]), &grid.vtu(self.opts.compress))?;
                if rank == 0 {
                    write_atomic(&self.dir.join(format!("{base}.pvtu")), &pvtu(grid, &pieces))?;
                }
                (format!("{base}.pvtu"), rank)
            }
            None => {
                let file = format!("{base}.vtu");
                write_atomic(&self.dir.join(&file), &grid.vtu(self.opts.compress))?;
                (file, 0)
            }
        };
        let frames = match kind {
            "particles" => &mut self.particle_frames,
            "contacts" => &mut self.contact_frames,
            _ => &mut self.body_frames,
        };
        frames.push(Entry { time: t, part: 0, file });
        if rank == 0 {
            write_atomic(&self.dir.join(format!("{kind}.pvd")), &pvd(frames))?;
        }
        Ok(())
    }

    /// The walls of frame `k`: those that never change in one file written once (part 0 of
    /// every time), the others (moving, or removed at some time) in a file per frame (part 1).
    fn walls(&mut self, shown: &Shown, k: usize) -> io::Result<()> {
        let (sim, t) = (shown.sim, shown.time);
        if sim.walls().iter().any(constant) {
            if self.wall_frames.is_empty() || !self.dir.join(STATIC_WALLS).exists() {
                write_atomic(&self.dir.join(STATIC_WALLS), &shown_walls(shown, constant).vtu(self.opts.compress))?;
            }
            self.wall_frames.push(Entry { time: t, part: 0, file: STATIC_WALLS.into() });
        }
        if sim.walls().iter().any(|w| !constant(w)) {
            let file = format!("walls_{k:05}.vtu");
            write_atomic(&self.dir.join(&file), &shown_walls(shown, |w| !constant(w)).vtu(self.opts.compress))?;
            self.wall_frames.push(Entry { time: t, part: 1, file });
        }
        if !self.wall_frames.is_empty() {
            write_atomic(&self.dir.join("walls.pvd"), &pvd(&self.wall_frames))?;
        }
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.particle_frames.len()
    }

    /// Time of the last frame written.
    pub fn last_time(&self) -> Option<f64> {
        self.particle_frames.last().map(|f| f.time)
    }
}
