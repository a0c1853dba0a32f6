//! Output writers (`docs/output.md`): VTK XML frames with a `.pvd` collection, the contact
//! network, the time series, the final state and the run summary.
//!
//! Every file except the time series is written atomically: to a temporary name in the same
//! folder, then renamed, so that a run killed at any moment leaves complete files only. The
//! time series is appended a line at a time and flushed after each line.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use talus::{Body, Simulation};

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_data()?;
    }
    fs::rename(&tmp, path)
}

/// One data array of a VTK XML file: name, VTK type, components and raw little-endian bytes.
struct Array {
    name: &'static str,
    vtk_type: &'static str,
    components: usize,
    bytes: Vec<u8>,
}

fn f64s(name: &'static str, components: usize, values: impl Iterator<Item = f64>) -> Array {
    Array { name, vtk_type: "Float64", components, bytes: values.flat_map(f64::to_le_bytes).collect() }
}

fn vec3s<'a>(name: &'static str, v: impl Iterator<Item = &'a talus::glam::DVec3>) -> Array {
    f64s(name, 3, v.flat_map(|x| x.to_array()))
}

/// An unstructured grid in VTK XML with raw appended binary data and UInt64 block headers
/// (VTK file formats, "XML File Formats", VTK User's Guide 11th ed., §19.3).
fn unstructured_grid(
    points: Vec<f64>,
    cells: &[(u8, Vec<i64>)],
    point_data: Vec<Array>,
    cell_data: Vec<Array>,
) -> Vec<u8> {
    let n_points = points.len() / 3;
    let mut connectivity = Vec::new();
    let mut offsets = Vec::new();
    let mut types = Vec::new();
    for (t, ids) in cells {
        connectivity.extend_from_slice(ids);
        offsets.push(connectivity.len() as i64);
        types.push(*t);
    }
    let point_arr = Array {
        name: "Points",
        vtk_type: "Float64",
        components: 3,
        bytes: points.iter().flat_map(|x| x.to_le_bytes()).collect(),
    };
    let conn = Array {
        name: "connectivity",
        vtk_type: "Int64",
        components: 1,
        bytes: connectivity.iter().flat_map(|x| x.to_le_bytes()).collect(),
    };
    let offs = Array {
        name: "offsets",
        vtk_type: "Int64",
        components: 1,
        bytes: offsets.iter().flat_map(|x| x.to_le_bytes()).collect(),
    };
    let typs = Array { name: "types", vtk_type: "UInt8", components: 1, bytes: types };

    // Every array is declared with its offset into the appended block, in file order.
    let mut xml = String::new();
    let mut order: Vec<&Array> = Vec::new();
    let mut offset = 0usize;
    let mut decl = |xml: &mut String, a: &Array| {
        xml.push_str(&format!(
            "        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"appended\" offset=\"{}\"/>\n",
            a.vtk_type, a.name, a.components, offset
        ));
        offset += 8 + a.bytes.len();
    };
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n");
    xml.push_str(&format!("    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">\n", n_points, cells.len()));
    xml.push_str("      <PointData>\n");
    for a in &point_data {
        decl(&mut xml, a);
        order.push(a);
    }
    xml.push_str("      </PointData>\n      <CellData>\n");
    for a in &cell_data {
        decl(&mut xml, a);
        order.push(a);
    }
    xml.push_str("      </CellData>\n      <Points>\n");
    decl(&mut xml, &point_arr);
    order.push(&point_arr);
    xml.push_str("      </Points>\n      <Cells>\n");
    for a in [&conn, &offs, &typs] {
        decl(&mut xml, a);
        order.push(a);
    }
    xml.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _");
    let mut out = xml.into_bytes();
    for a in order {
        out.extend_from_slice(&(a.bytes.len() as u64).to_le_bytes());
        out.extend_from_slice(&a.bytes);
    }
    out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
    out
}

/// The particles as a `.vtu`: vertex cells, with id, radius, material, velocity, angular
/// velocity and force. In a distributed run, this rank's owned particles (its piece).
pub fn particles_vtu(sim: &Simulation) -> Vec<u8> {
    let (points, cells, data) = particle_arrays(sim);
    unstructured_grid(points, &cells, data, Vec::new())
}

/// The parts of an unstructured grid: points (x, y, z after each other), cells (VTK type,
/// point indices) and one set of data arrays.
type Grid = (Vec<f64>, Vec<(u8, Vec<i64>)>, Vec<Array>);

/// The parts of [`particles_vtu`]: points, cells and point data.
fn particle_arrays(sim: &Simulation) -> Grid {
    let p = sim.particles();
    let n = sim.owned_count();
    let points: Vec<f64> = p.positions()[..n].iter().flat_map(|x| x.to_array()).collect();
    let cells: Vec<(u8, Vec<i64>)> = (0..n as i64).map(|i| (1u8, vec![i])).collect(); // VTK_VERTEX
    let data = vec![
        Array {
            name: "id",
            vtk_type: "UInt64",
            components: 1,
            bytes: p.ids()[..n].iter().flat_map(|x| x.to_le_bytes()).collect(),
        },
        f64s("radius", 1, p.radii()[..n].iter().copied()),
        Array {
            name: "material",
            vtk_type: "Int32",
            components: 1,
            bytes: p.materials()[..n].iter().flat_map(|m| (*m as i32).to_le_bytes()).collect(),
        },
        vec3s("velocity", p.velocities()[..n].iter()),
        vec3s("angular_velocity", p.angular_velocities()[..n].iter()),
        vec3s("force", p.forces()[..n].iter()),
    ];
    (points, cells, data)
}

/// A parallel collection (`.pvtu`) of `pieces`, each a `.vtu` with these arrays (VTK User's
/// Guide 11th ed., §19.3, "Parallel File Formats").
fn pvtu(point_data: &[Array], cell_data: &[Array], pieces: &[String]) -> Vec<u8> {
    let decl = |a: &Array| {
        format!(
            "      <PDataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\"/>\n",
            a.vtk_type, a.name, a.components
        )
    };
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PUnstructuredGrid GhostLevel=\"0\">\n    <PPointData>\n",
    );
    point_data.iter().for_each(|a| xml.push_str(&decl(a)));
    xml.push_str("    </PPointData>\n    <PCellData>\n");
    cell_data.iter().for_each(|a| xml.push_str(&decl(a)));
    xml.push_str("    </PCellData>\n    <PPoints>\n      <PDataArray type=\"Float64\" NumberOfComponents=\"3\"/>\n    </PPoints>\n");
    for p in pieces {
        xml.push_str(&format!("    <Piece Source=\"{p}\"/>\n"));
    }
    xml.push_str("  </PUnstructuredGrid>\n</VTKFile>\n");
    xml.into_bytes()
}

/// The contact network as a `.vtu`: one line cell per contact from the particle's centre to
/// the other particle's centre (or to the contact point on a wall), with the normal force
/// magnitude, the tangential force vector, the overlap and the wall index (−1 for pairs).
pub fn contacts_vtu(sim: &Simulation) -> Vec<u8> {
    let (points, cells, data) = contact_arrays(sim);
    unstructured_grid(points, &cells, Vec::new(), data)
}

/// The parts of [`contacts_vtu`]: points, cells and cell data.
fn contact_arrays(sim: &Simulation) -> Grid {
    let p = sim.particles();
    let contacts = sim.contacts();
    let index_of: std::collections::HashMap<u64, usize> = p.ids().iter().enumerate().map(|(i, id)| (*id, i)).collect();
    let mut points = Vec::with_capacity(contacts.len() * 6);
    let mut cells = Vec::with_capacity(contacts.len());
    for (k, c) in contacts.iter().enumerate() {
        let a = p.positions()[index_of[&c.a]];
        // The other centre as seen from `a` (its nearest periodic image).
        let b = match c.b {
            Body::Particle(id) => a - c.normal * (p.radii()[index_of[&c.a]] + p.radii()[index_of[&id]] - c.overlap),
            Body::Wall(_) => c.point,
        };
        points.extend_from_slice(&a.to_array());
        points.extend_from_slice(&b.to_array());
        cells.push((3u8, vec![2 * k as i64, 2 * k as i64 + 1])); // VTK_LINE
    }
    let data = vec![
        Array {
            name: "a",
            vtk_type: "UInt64",
            components: 1,
            bytes: contacts.iter().flat_map(|c| c.a.to_le_bytes()).collect(),
        },
        Array {
            name: "b",
            vtk_type: "Int64",
            components: 1,
            bytes: contacts
                .iter()
                .flat_map(|c| {
                    match c.b {
                        Body::Particle(id) => id as i64,
                        Body::Wall(_) => -1,
                    }
                    .to_le_bytes()
                })
                .collect(),
        },
        f64s("normal_force", 1, contacts.iter().map(|c| c.normal_force)),
        vec3s("tangential_force", contacts.iter().map(|c| &c.tangential_force)),
        f64s("overlap", 1, contacts.iter().map(|c| c.overlap)),
        Array {
            name: "wall",
            vtk_type: "Int32",
            components: 1,
            bytes: contacts
                .iter()
                .flat_map(|c| {
                    match c.b {
                        Body::Wall(w) => w as i32,
                        Body::Particle(_) => -1,
                    }
                    .to_le_bytes()
                })
                .collect(),
        },
    ];
    (points, cells, data)
}

/// Line segments as a `.vtu` (one `VTK_LINE` cell each) with one scalar per line: used for the
/// strong force network exported by `talus render`.
pub fn lines_vtu(lines: &[([f64; 3], [f64; 3])], name: &'static str, values: &[f64]) -> Vec<u8> {
    let points: Vec<f64> = lines.iter().flat_map(|(a, b)| a.iter().chain(b.iter()).copied()).collect();
    let cells: Vec<(u8, Vec<i64>)> = (0..lines.len() as i64).map(|k| (3u8, vec![2 * k, 2 * k + 1])).collect();
    unstructured_grid(points, &cells, Vec::new(), vec![f64s(name, 1, values.iter().copied())])
}

/// A ParaView collection of frames with their times.
pub fn pvd(frames: &[(f64, String)]) -> Vec<u8> {
    let mut s = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <Collection>\n");
    for (t, file) in frames {
        s.push_str(&format!("    <DataSet timestep=\"{t:.15e}\" part=\"0\" file=\"{file}\"/>\n"));
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s.into_bytes()
}

/// The (time, file) entries of a `.pvd` collection written by [`pvd`].
pub fn read_pvd(text: &str) -> Vec<(f64, String)> {
    text.lines()
        .filter_map(|l| {
            let t = l.split("timestep=\"").nth(1)?.split('"').next()?.parse().ok()?;
            let f = l.split("file=\"").nth(1)?.split('"').next()?.to_string();
            Some((t, f))
        })
        .collect()
}

/// VTK frames of one run: particles and, optionally, contacts, each with its `.pvd`.
pub struct FrameWriter {
    dir: PathBuf,
    contacts: bool,
    /// In a distributed run: (this rank, ranks). Each rank writes its piece
    /// `particles_NNNNN_R.vtu`; rank 0 also the `.pvtu` that joins them and the `.pvd`.
    piece: Option<(usize, usize)>,
    particle_frames: Vec<(f64, String)>,
    contact_frames: Vec<(f64, String)>,
}

impl FrameWriter {
    /// Writes into `dir/particles_NNNNN.vtu` and `dir/contacts_NNNNN.vtu`.
    pub fn new(dir: &Path, contacts: bool) -> Self {
        FrameWriter {
            dir: dir.to_path_buf(),
            contacts,
            piece: None,
            particle_frames: Vec::new(),
            contact_frames: Vec::new(),
        }
    }

    /// Continues the collections in `dir`, keeping the frames up to time `t` (s).
    pub fn resume(dir: &Path, contacts: bool, t: f64) -> io::Result<Self> {
        let keep = |name: &str| -> io::Result<Vec<(f64, String)>> {
            let path = dir.join(name);
            if !path.exists() {
                return Ok(Vec::new());
            }
            Ok(read_pvd(&std::fs::read_to_string(path)?)
                .into_iter()
                .filter(|(ft, _)| *ft <= t * (1.0 + 1e-9))
                .collect())
        };
        let mut w = FrameWriter::new(dir, contacts);
        w.particle_frames = keep("particles.pvd")?;
        if contacts {
            w.contact_frames = keep("contacts.pvd")?;
        }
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
        if let Some((rank, ranks)) = self.piece {
            let k = self.particle_frames.len();
            let kinds: &[&str] = if self.contacts { &["particles", "contacts"] } else { &["particles"] };
            for kind in kinds {
                let base = format!("{kind}_{k:05}");
                let (points, cells, pd, cd) = match *kind {
                    "particles" => {
                        let (a, b, c) = particle_arrays(sim);
                        (a, b, c, Vec::new())
                    }
                    _ => {
                        let (a, b, c) = contact_arrays(sim);
                        (a, b, Vec::new(), c)
                    }
                };
                let pieces: Vec<String> = (0..ranks).map(|r| format!("{base}_{r}.vtu")).collect();
                let collection = pvtu(&pd, &cd, &pieces);
                write_atomic(&self.dir.join(&pieces[rank]), &unstructured_grid(points, &cells, pd, cd))?;
                let frames = if *kind == "particles" { &mut self.particle_frames } else { &mut self.contact_frames };
                frames.push((sim.time(), format!("{base}.pvtu")));
                if rank == 0 {
                    write_atomic(&self.dir.join(format!("{base}.pvtu")), &collection)?;
                    write_atomic(&self.dir.join(format!("{kind}.pvd")), &pvd(frames))?;
                }
            }
            return Ok(());
        }
        let k = self.particle_frames.len();
        let name = format!("particles_{k:05}.vtu");
        write_atomic(&self.dir.join(&name), &particles_vtu(sim))?;
        self.particle_frames.push((sim.time(), name));
        write_atomic(&self.dir.join("particles.pvd"), &pvd(&self.particle_frames))?;
        if self.contacts {
            let name = format!("contacts_{k:05}.vtu");
            write_atomic(&self.dir.join(&name), &contacts_vtu(sim))?;
            self.contact_frames.push((sim.time(), name));
            write_atomic(&self.dir.join("contacts.pvd"), &pvd(&self.contact_frames))?;
        }
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> usize {
        self.particle_frames.len()
    }

    /// Time of the last frame written.
    pub fn last_time(&self) -> Option<f64> {
        self.particle_frames.last().map(|f| f.0)
    }
}

/// The time series CSV, one row per sample.
pub struct Series {
    out: BufWriter<File>,
    walls: usize,
    outlets: usize,
}

impl Series {
    /// Creates `path` with its header.
    pub fn create(path: &Path, walls: usize, outlets: usize) -> io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        write!(
            out,
            "time,step,particles,kinetic_translational,kinetic_rotational,potential_gravity,elastic,contacts,coordination,max_overlap_ratio,lost"
        )?;
        for w in 0..walls {
            write!(out, ",wall{w}_fx,wall{w}_fy,wall{w}_fz,wall{w}_tx,wall{w}_ty,wall{w}_tz")?;
        }
        for o in 0..outlets {
            write!(out, ",outlet{o}_count,outlet{o}_mass")?;
        }
        writeln!(out)?;
        out.flush()?;
        Ok(Series { out, walls, outlets })
    }

    /// Continues `path`, dropping the rows later than time `t` (s).
    pub fn resume(path: &Path, walls: usize, outlets: usize, t: f64) -> io::Result<Self> {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        let mut kept = String::new();
        for (k, line) in text.lines().enumerate() {
            let time: Option<f64> = line.split(',').next().and_then(|v| v.parse().ok());
            if k == 0 || time.is_some_and(|x| x <= t * (1.0 + 1e-9)) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        if kept.is_empty() {
            return Series::create(path, walls, outlets);
        }
        write_atomic(path, kept.as_bytes())?;
        let out = BufWriter::new(std::fs::OpenOptions::new().append(true).open(path)?);
        Ok(Series { out, walls, outlets })
    }

    /// Appends the current state.
    pub fn row(&mut self, sim: &Simulation) -> io::Result<()> {
        self.write_row(&Row::of(sim))
    }

    /// Appends one row.
    pub fn write_row(&mut self, r: &Row) -> io::Result<()> {
        write!(
            self.out,
            "{:.9e},{},{},{:.9e},{:.9e},{:.9e},{:.9e},{},{:.6},{:.6e},{}",
            r.time,
            r.step,
            r.particles,
            r.kinetic.0,
            r.kinetic.1,
            r.potential,
            r.elastic,
            r.contacts,
            r.coordination,
            r.max_overlap_ratio,
            r.lost
        )?;
        for w in 0..self.walls {
            let (f, t) = (r.wall_forces[w], r.wall_torques[w]);
            write!(self.out, ",{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}", f.x, f.y, f.z, t.x, t.y, t.z)?;
        }
        for o in 0..self.outlets {
            let (n, kg) = r.outlets[o];
            write!(self.out, ",{n},{kg:.9e}")?;
        }
        writeln!(self.out)?;
        self.out.flush()
    }
}

/// One row of the time series: the whole system's figures at one moment (a distributed run
/// sums them over its ranks).
pub struct Row {
    pub time: f64,
    pub step: u64,
    pub particles: u64,
    /// Translational and rotational kinetic energy (J).
    pub kinetic: (f64, f64),
    pub potential: f64,
    pub elastic: f64,
    pub contacts: u64,
    pub coordination: f64,
    pub max_overlap_ratio: f64,
    pub lost: u64,
    pub wall_forces: Vec<talus::glam::DVec3>,
    pub wall_torques: Vec<talus::glam::DVec3>,
    pub outlets: Vec<(u64, f64)>,
}

impl Row {
    /// The row of a serial simulation.
    pub fn of(sim: &Simulation) -> Row {
        Row {
            time: sim.time(),
            step: sim.step_count(),
            particles: sim.owned_count() as u64,
            kinetic: sim.kinetic_energy(),
            potential: sim.gravitational_energy(),
            elastic: sim.elastic_energy(),
            contacts: sim.contact_count() as u64,
            coordination: sim.coordination_number(),
            max_overlap_ratio: sim.max_overlap_ratio(),
            lost: sim.lost_particles(),
            wall_forces: sim.wall_forces().to_vec(),
            wall_torques: sim.wall_torques().to_vec(),
            outlets: sim.outlet_removed().to_vec(),
        }
    }
}

/// The final state of every particle as CSV.
pub fn final_state_csv(sim: &Simulation) -> Vec<u8> {
    let p = sim.particles();
    let mut s = String::from("id,radius,material,x,y,z,vx,vy,vz,wx,wy,wz\n");
    // By id: large systems are reordered in memory for locality.
    let mut by_id: Vec<usize> = (0..p.len()).collect();
    by_id.sort_by_key(|&i| p.ids()[i]);
    for i in by_id {
        let (x, v, w) = (p.positions()[i], p.velocities()[i], p.angular_velocities()[i]);
        s.push_str(&format!(
            "{},{:.9e},{},{:.12e},{:.12e},{:.12e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}\n",
            p.ids()[i],
            p.radii()[i],
            p.materials()[i],
            x.x,
            x.y,
            x.z,
            v.x,
            v.y,
            v.z,
            w.x,
            w.y,
            w.z
        ));
    }
    s.into_bytes()
}
