//! The VTK frames of a run, each series with its ParaView collection: particles
//! (`particles.pvd`), the contact network (`contacts.pvd`), the walls (`walls.pvd`) and the
//! clumps' bodies (`bodies.pvd`).

use std::io;
use std::path::{Path, PathBuf};

use talus::{Body, Simulation};

use super::write_atomic;
use crate::vtk::{pvd, pvtu, read_pvd, Array, Entry, FieldValue, Grid, VTK_LINE, VTK_TRIANGLE};

/// The particles: a vertex cell each, with id, radius, material, mass, velocity, angular
/// velocity, force and torque; the material names as field data (`material NAME` = its
/// index). In a distributed run, this rank's owned particles (its piece).
pub fn particle_grid(sim: &Simulation) -> Grid {
    let p = sim.particles();
    let n = sim.owned_count();
    let mut g = Grid { points: p.positions()[..n].iter().flat_map(|x| x.to_array()).collect(), ..Default::default() };
    g.vertices();
    g.point_data = vec![
        Array::u64s("id", p.ids()[..n].iter().copied()),
        Array::f64s("radius", 1, p.radii()[..n].iter().copied()),
        Array::i32s("material", p.materials()[..n].iter().map(|&m| m as i32)),
        Array::f64s("mass", 1, p.masses()[..n].iter().copied()),
        Array::vec3s("velocity", p.velocities()[..n].iter()),
        Array::vec3s("angular_velocity", p.angular_velocities()[..n].iter()),
        Array::vec3s("force", p.forces()[..n].iter()),
        Array::vec3s("torque", p.torques()[..n].iter()),
    ];
    if !sim.clumps().is_empty() {
        // Which clump each sphere belongs to, by the clump's id (−1: none); a member's mass is
        // its body's.
        let clumps = sim.clumps();
        g.point_data.push(Array::i64s(
            "body",
            (0..n).map(|i| p.body_of(i).map_or(-1, |b| clumps.body_id(p, b as usize) as i64)),
        ));
    }
    g.field_data = material_names(sim);
    g
}

/// The clumps as bodies: one point per clump at its centre of mass, with its id (the
/// particles' `body`), template and its scale, mass, velocity, angular velocity, orientation as a
/// quaternion (x, y, z, w: body to space) and as its three principal axes in space.
pub fn body_grid(sim: &Simulation) -> Grid {
    let bodies = sim.clumps().bodies();
    let mut g = Grid { points: bodies.iter().flat_map(|b| b.position.to_array()).collect(), ..Default::default() };
    g.vertices();
    let q = |b: &talus::clump::ClumpBody| b.rotor.orientation;
    let axis = |a: talus::glam::DVec3| bodies.iter().map(move |b| q(b) * a).collect::<Vec<_>>();
    let (ax, ay, az) = (axis(talus::glam::DVec3::X), axis(talus::glam::DVec3::Y), axis(talus::glam::DVec3::Z));
    let omega: Vec<_> = bodies.iter().map(|b| b.rotor.omega()).collect();
    let velocity: Vec<_> = bodies.iter().map(|b| b.velocity).collect();
    g.point_data = vec![
        Array::i64s("body", (0..bodies.len()).map(|b| sim.clumps().body_id(sim.particles(), b) as i64)),
        Array::i32s("template", bodies.iter().map(|b| b.template as i32)),
        Array::f64s("scale", 1, bodies.iter().map(|b| b.scale)),
        Array::f64s("mass", 1, bodies.iter().map(|b| b.mass)),
        // 1 − I₁/I₃: 0 for a clump with no long axis (a tetrahedron, a cube), whose axis_1 is
        // then arbitrary.
        Array::f64s("anisotropy", 1, bodies.iter().map(|b| 1.0 - b.rotor.inertia.x / b.rotor.inertia.z)),
        Array::vec3s("velocity", velocity.iter()),
        Array::vec3s("angular_velocity", omega.iter()),
        Array::f64s("orientation", 4, bodies.iter().flat_map(|b| q(b).to_array())),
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
    let p = sim.particles();
    let contacts = sim.contacts();
    let index_of: std::collections::HashMap<u64, usize> = p.ids().iter().enumerate().map(|(i, id)| (*id, i)).collect();
    let mut g = Grid::default();
    for (k, c) in contacts.iter().enumerate() {
        let a = p.positions()[index_of[&c.a]];
        // The other centre as seen from `a` (its nearest periodic image).
        let b = match c.b {
            Body::Particle(id) => a - c.normal * (p.radii()[index_of[&c.a]] + p.radii()[index_of[&id]] - c.overlap),
            Body::Wall(_) => c.point,
        };
        g.points.extend_from_slice(&a.to_array());
        g.points.extend_from_slice(&b.to_array());
        g.cell(VTK_LINE, &[2 * k as i64, 2 * k as i64 + 1]);
    }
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
    let mut g = Grid::default();
    let Some(bounds) = sim.config().domain else { return g };
    let mut wall_of = Vec::new();
    for (w, wall) in sim.walls().iter().enumerate().filter(|(_, w)| pick(w)) {
        let s = wall.surface(sim.time(), &bounds);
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

/// A wall that looks the same in every frame: still, and never removed.
fn constant(w: &talus::Wall) -> bool {
    w.motion.is_static() && w.until.is_none()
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

    /// Writes one frame and rewrites the collections.
    pub fn write(&mut self, sim: &Simulation) -> io::Result<()> {
        let k = self.particle_frames.len();
        let t = sim.time();
        self.series("particles", k, t, &particle_grid(sim))?;
        if self.opts.contacts {
            self.series("contacts", k, t, &contact_grid(sim))?;
        }
        if self.opts.walls && self.piece.is_none_or(|(rank, _)| rank == 0) {
            self.walls(sim, k)?;
        }
        // A scenario with clump templates writes the bodies' series from its first frame (a
        // pour's clumps may come later; in a distributed run, every rank writes its piece).
        if !sim.clumps().templates().is_empty() {
            self.series("bodies", k, t, &body_grid(sim))?;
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
    fn walls(&mut self, sim: &Simulation, k: usize) -> io::Result<()> {
        let t = sim.time();
        if sim.walls().iter().any(constant) {
            if self.wall_frames.is_empty() || !self.dir.join(STATIC_WALLS).exists() {
                write_atomic(&self.dir.join(STATIC_WALLS), &wall_grid(sim, constant).vtu(self.opts.compress))?;
            }
            self.wall_frames.push(Entry { time: t, part: 0, file: STATIC_WALLS.into() });
        }
        if sim.walls().iter().any(|w| !constant(w)) {
            let file = format!("walls_{k:05}.vtu");
            write_atomic(&self.dir.join(&file), &wall_grid(sim, |w| !constant(w)).vtu(self.opts.compress))?;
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
