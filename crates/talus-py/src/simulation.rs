//! `talus.Simulation`: a scenario built into the CPU engine, stepped from Python.

use std::path::{Path, PathBuf};
use std::time::Instant;

use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::{PyIndexError, PyNotImplementedError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use talus::checkpoint::Provenance;
use talus::glam::DVec3;
use talus::sim::Body;
use talus::{MaterialId, ParticleSpec};
use talus_cli::output::frames::{FrameOptions, FrameWriter};

use crate::arrays::{ids_in, quaternions, vector_in, vectors, vectors_in};
use crate::{engine_error, ScenarioError};

/// Steps are run in stretches the engine fuses (as `talus run` does); between stretches the
/// GIL is taken back to look for Ctrl-C. A stretch is grown or shrunk to last about this long.
const STRETCH_SECONDS: f64 = 0.05;

/// A simulation built from a scenario: the engine, what built it (for checkpoints), and the
/// frames it writes on request.
#[pyclass(module = "talus._talus")]
pub struct Simulation {
    sim: talus::Simulation,
    provenance: Provenance,
    /// The scenario's own step count.
    scenario_steps: u64,
    /// What the scenario said but probably does not mean.
    warnings: Vec<String>,
    frames: Option<(PathBuf, FrameWriter)>,
    /// Steps of the next stretch (see [`STRETCH_SECONDS`]), kept from call to call so that
    /// short calls (a coupling's few steps) are not cut into stretches of one.
    stretch: u64,
}

/// A Python float vector of three components.
type V3 = [f64; 3];

#[pymethods]
impl Simulation {
    /// Builds the scenario text `text` (named `label` in messages; relative paths from
    /// `base_dir`) on `threads` threads.
    #[new]
    #[pyo3(signature = (label, text, base_dir=None, threads=1))]
    fn new(py: Python<'_>, label: &str, text: &str, base_dir: Option<&str>, threads: usize) -> PyResult<Self> {
        let base = crate::scenario::base_dir(base_dir).to_path_buf();
        let built = py
            .detach(|| talus_cli::scenario::build_in(label, &base, text))
            .map_err(|e| ScenarioError::new_err(e.to_string()))?;
        if built.scenario.run.backend == talus_cli::scenario::Backend::Gpu {
            return Err(PyNotImplementedError::new_err(format!(
                "{label} runs on the GPU (run.backend = \"gpu\"), which the Python package does not drive: \
                 run it with `talus run --backend gpu`, or set run.backend = \"cpu\""
            )));
        }
        let mut sim = built.sim;
        sim.set_threads(threads.max(1)).map_err(engine_error)?;
        Ok(Simulation {
            sim,
            provenance: built.provenance,
            scenario_steps: built.steps,
            warnings: built.warnings,
            frames: None,
            stretch: 1,
        })
    }

    /// Advances `n` steps with the GIL released; Ctrl-C stops between steps with
    /// KeyboardInterrupt, the state valid.
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<()> {
        let mut left = n;
        while left > 0 {
            let k = self.stretch.min(left);
            let t0 = Instant::now();
            let sim = &mut self.sim;
            py.detach(|| sim.run(k)).map_err(engine_error)?;
            left -= k;
            let took = t0.elapsed().as_secs_f64();
            // A stretch cut short by the end of the call says nothing about its speed.
            if k == self.stretch {
                self.stretch = if took < 0.5 * STRETCH_SECONDS {
                    (2 * k).min(1 << 24)
                } else if took > 2.0 * STRETCH_SECONDS {
                    (k / 2).max(1)
                } else {
                    k
                };
            }
            py.check_signals()?;
        }
        Ok(())
    }

    /// Simulated time (s).
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time()
    }
    /// Steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.sim.step_count()
    }
    /// The time step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.sim.config().dt
    }
    /// The scenario's step count (`run.duration` over the time step).
    #[getter]
    fn scenario_steps(&self) -> u64 {
        self.scenario_steps
    }
    /// What the scenario says but probably does not mean.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.warnings.clone()
    }
    /// Gravity (m/s²).
    #[getter]
    fn gravity(&self) -> V3 {
        self.sim.config().gravity.to_array()
    }
    /// Number of particles.
    fn __len__(&self) -> usize {
        self.sim.particles().len()
    }

    // The state, as copies.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.particles().positions())
    }
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.particles().velocities())
    }
    #[getter]
    fn angular_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.particles().angular_velocities())
    }
    #[getter]
    fn orientations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        quaternions(py, self.sim.particles().orientations())
    }
    #[getter]
    fn forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.particles().forces())
    }
    #[getter]
    fn torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.particles().torques())
    }
    #[getter]
    fn radii<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.sim.particles().radii())
    }
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.sim.particles().masses())
    }
    #[getter]
    fn ids<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let ids: Vec<i64> = self.sim.particles().ids().iter().map(|&i| i as i64).collect();
        PyArray1::from_vec(py, ids)
    }
    #[getter]
    fn materials<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let m: Vec<i64> = self.sim.particles().materials().iter().map(|&m| m as i64).collect();
        PyArray1::from_vec(py, m)
    }
    #[getter]
    fn fixed<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, self.sim.particles().fixed())
    }
    /// The clump of each particle (−1: none).
    #[getter]
    fn bodies<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let p = self.sim.particles();
        let b: Vec<i64> = (0..p.len()).map(|i| p.body_of(i).map_or(-1, |b| b as i64)).collect();
        PyArray1::from_vec(py, b)
    }
    /// The names of the materials, in the order of their indices.
    #[getter]
    fn material_names(&self) -> Vec<String> {
        self.sim.materials().iter().map(|m| m.name.clone()).collect()
    }
    /// The external forces held now, `(N, 3)` (zeros when none are).
    #[getter]
    fn external_forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        match self.sim.particles().external() {
            Some((f, _)) => vectors(py, f),
            None => vectors(py, &vec![DVec3::ZERO; self.sim.particles().len()]),
        }
    }
    /// The external torques held now, `(N, 3)`.
    #[getter]
    fn external_torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        match self.sim.particles().external() {
            Some((_, t)) => vectors(py, t),
            None => vectors(py, &vec![DVec3::ZERO; self.sim.particles().len()]),
        }
    }

    // Changes between steps.
    fn set_velocities(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let v = self.finite_vectors(v, "velocities")?;
        v.iter().enumerate().for_each(|(i, v)| self.sim.set_velocity(i, *v));
        Ok(())
    }
    fn set_angular_velocities(&mut self, w: &Bound<'_, PyAny>) -> PyResult<()> {
        let w = self.finite_vectors(w, "angular_velocities")?;
        w.iter().enumerate().for_each(|(i, w)| self.sim.set_angular_velocity(i, *w));
        Ok(())
    }
    fn set_positions(&mut self, x: &Bound<'_, PyAny>) -> PyResult<()> {
        let x = self.finite_vectors(x, "positions")?;
        let p = self.sim.particles();
        if let Some(i) = (0..p.len()).find(|&i| p.body_of(i).is_some() && p.positions()[i] != x[i]) {
            let id = p.ids()[i];
            return Err(PyValueError::new_err(format!("particle {id} is a member of a clump: it moves with its body")));
        }
        for (i, x) in x.iter().enumerate() {
            if *x != self.sim.particles().positions()[i] {
                self.sim.set_position(i, *x).map_err(engine_error)?;
            }
        }
        Ok(())
    }
    #[pyo3(signature = (forces, torques=None))]
    fn set_external_forces(&mut self, forces: &Bound<'_, PyAny>, torques: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let n = self.sim.particles().len();
        let f = vectors_in(forces, n, "forces")?;
        let t = torques.map(|t| vectors_in(t, n, "torques")).transpose()?;
        self.sim.set_external_forces(&f, t.as_deref()).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    fn clear_external_forces(&mut self) {
        self.sim.clear_external_forces();
    }
    /// Adds a sphere; returns its id.
    #[pyo3(signature = (position, radius, material, velocity=[0.0; 3], angular_velocity=[0.0; 3], fixed=false))]
    fn add_particle(
        &mut self,
        position: V3,
        radius: f64,
        material: &Bound<'_, PyAny>,
        velocity: V3,
        angular_velocity: V3,
        fixed: bool,
    ) -> PyResult<u64> {
        let m = self.material_of(material)?;
        let mut spec = ParticleSpec::new(vector_in(position), radius, m)
            .velocity(vector_in(velocity))
            .angular_velocity(vector_in(angular_velocity));
        if fixed {
            spec = spec.fixed();
        }
        self.sim.add_particle(spec).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    /// Removes the particles with these ids; returns how many went.
    fn remove_particles(&mut self, ids: &Bound<'_, PyAny>) -> PyResult<usize> {
        let ids = ids_in(ids, "ids")?;
        self.sim.remove_particles(&ids).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    fn move_wall(&mut self, wall: usize, displacement: V3) -> PyResult<()> {
        self.sim.move_wall(wall, vector_in(displacement)).map_err(wall_error)
    }
    fn set_wall_velocity(&mut self, wall: usize, velocity: V3) -> PyResult<()> {
        self.sim.set_wall_velocity(wall, vector_in(velocity)).map_err(wall_error)
    }
    fn set_gravity(&mut self, g: V3) -> PyResult<()> {
        self.sim.set_gravity(vector_in(g)).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    // What it finds.
    /// The particle–particle and particle–wall contacts now, as a dict of arrays.
    fn contacts<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.sim.setup().map_err(engine_error)?;
        let cs = self.sim.contacts();
        let d = PyDict::new(py);
        let other = |c: &talus::ContactInfo| match c.b {
            Body::Particle(j) => (j as i64, -1i64),
            Body::Wall(w) => (-1, w as i64),
        };
        d.set_item("i", PyArray1::from_vec(py, cs.iter().map(|c| c.a as i64).collect()))?;
        d.set_item("j", PyArray1::from_vec(py, cs.iter().map(|c| other(c).0).collect()))?;
        d.set_item("wall", PyArray1::from_vec(py, cs.iter().map(|c| other(c).1).collect()))?;
        d.set_item("point", vectors(py, &cs.iter().map(|c| c.point).collect::<Vec<_>>()))?;
        d.set_item("normal", vectors(py, &cs.iter().map(|c| c.normal).collect::<Vec<_>>()))?;
        d.set_item("overlap", PyArray1::from_vec(py, cs.iter().map(|c| c.overlap).collect()))?;
        d.set_item("normal_force", vectors(py, &cs.iter().map(|c| c.normal_force * c.normal).collect::<Vec<_>>()))?;
        d.set_item("tangential_force", vectors(py, &cs.iter().map(|c| c.tangential_force).collect::<Vec<_>>()))?;
        Ok(d)
    }
    /// The force (N) the particles exert on each wall, `(W, 3)`.
    #[getter]
    fn wall_forces<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.wall_forces())
    }
    /// The torque (N m) on each wall about its centre of motion, `(W, 3)`.
    #[getter]
    fn wall_torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        vectors(py, self.sim.wall_torques())
    }
    /// Translational and rotational kinetic energy (J).
    fn kinetic_energy(&self) -> (f64, f64) {
        self.sim.kinetic_energy()
    }
    /// Mean contacts per particle (particle–particle pairs, walls left out).
    fn coordination_number(&mut self) -> PyResult<f64> {
        self.sim.setup().map_err(engine_error)?;
        Ok(self.sim.coordination_number())
    }
    /// An analysis of the state now (`repose`, `forces` or `bulk`, with its options), as the
    /// JSON of `analysis.json` (`talus.Simulation` turns it into a dict); `None` where there
    /// is nothing to fit.
    fn analyse(&mut self, what: &str, options: &Bound<'_, PyDict>) -> PyResult<Option<String>> {
        self.sim.setup().map_err(engine_error)?;
        let json = |v: serde_json::Result<String>| v.map_err(|e| PyValueError::new_err(e.to_string()));
        match what {
            "repose" => self.repose(options)?.map(|f| json(serde_json::to_string(&f))).transpose(),
            "forces" => self.force_statistics(options)?.map(|f| json(serde_json::to_string(&f))).transpose(),
            "bulk" => Ok(Some(json(serde_json::to_string(&self.bulk(options)?))?)),
            other => Err(PyValueError::new_err(format!("no analysis '{other}': repose, forces or bulk"))),
        }
    }

    // Files.
    /// Writes a VTK frame into `dir` (particles, contacts, walls, and their `.pvd`
    /// collections, continued from call to call), as `talus run` writes its frames.
    fn write_frame(&mut self, dir: &str) -> PyResult<()> {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).map_err(|e| io_error(&dir, e))?;
        if self.frames.as_ref().is_none_or(|(d, _)| *d != dir) {
            let opts = FrameOptions { contacts: true, walls: !self.sim.walls().is_empty(), compress: true };
            self.frames = Some((dir.clone(), FrameWriter::new(&dir, opts)));
        }
        self.sim.setup().map_err(engine_error)?;
        let (_, w) = self.frames.as_mut().expect("set above");
        w.write(&self.sim).map_err(|e| io_error(&dir, e))
    }
    /// Writes every particle's final state as `talus run`'s `final_state.csv`.
    fn write_state(&self, path: &str) -> PyResult<()> {
        let bytes = talus_cli::output::final_state_csv(&self.sim);
        talus_cli::output::write_atomic(Path::new(path), &bytes).map_err(|e| io_error(Path::new(path), e))
    }
    /// Writes a checkpoint (the format of `talus run`'s `checkpoint.bin`).
    fn save_checkpoint(&self, path: &str) -> PyResult<()> {
        let bytes = self.sim.checkpoint(&self.provenance);
        talus_cli::output::write_atomic(Path::new(path), &bytes).map_err(|e| io_error(Path::new(path), e))
    }
    /// Replaces the state by a checkpoint's, written by this scenario (from Python or by
    /// `talus run`).
    fn load_checkpoint(&mut self, path: &str) -> PyResult<()> {
        let bytes = std::fs::read(path).map_err(|e| io_error(Path::new(path), e))?;
        self.sim
            .restore(&bytes, &self.provenance)
            .map_err(|e| crate::TalusError::new_err(format!("checkpoint {path}: {e}")))
    }
}

impl Simulation {
    /// `(N, 3)` finite vectors, one per particle.
    fn finite_vectors(&self, a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<DVec3>> {
        let v = vectors_in(a, self.sim.particles().len(), what)?;
        match v.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(PyValueError::new_err(format!(
                "{what} of particle {} (index {i}) is not finite: {}",
                self.sim.particles().ids()[i],
                v[i]
            ))),
            None => Ok(v),
        }
    }

    /// A material by index or name.
    fn material_of(&self, m: &Bound<'_, PyAny>) -> PyResult<MaterialId> {
        let names: Vec<&str> = self.sim.materials().iter().map(|m| m.name.as_str()).collect();
        if let Ok(name) = m.extract::<String>() {
            return match names.iter().position(|n| *n == name) {
                Some(k) => Ok(MaterialId(k as u32)),
                None => Err(PyValueError::new_err(format!("no material '{name}': {}", names.join(", ")))),
            };
        }
        let k: usize = m.extract()?;
        if k < names.len() {
            Ok(MaterialId(k as u32))
        } else {
            Err(PyIndexError::new_err(format!("no material {k} (there are {})", names.len())))
        }
    }

    /// The heap's angle of repose (options `center`, `base`, `sectors`).
    fn repose(&self, options: &Bound<'_, PyDict>) -> PyResult<Option<talus::analysis::repose::HeapFit>> {
        let defaults = talus::analysis::repose::HeapOptions::default();
        let o = talus::analysis::repose::HeapOptions {
            center: option(options, "center")?,
            base: option(options, "base")?,
            sectors: option(options, "sectors")?.unwrap_or(defaults.sectors),
            ..defaults
        };
        let p = self.sim.particles();
        Ok(talus::analysis::repose::heap_angle(p.positions(), p.radii(), &o))
    }

    /// The statistics of the normal contact forces (option `bin`).
    fn force_statistics(&self, options: &Bound<'_, PyDict>) -> PyResult<Option<talus::analysis::forces::ForceStats>> {
        let f: Vec<f64> = self.pair_contacts().iter().map(|c| c.normal_force).collect();
        let defaults = talus::analysis::forces::ForceOptions::default();
        let o =
            talus::analysis::forces::ForceOptions { bin: option(options, "bin")?.unwrap_or(defaults.bin), ..defaults };
        Ok(talus::analysis::forces::force_statistics(&f, None, &o))
    }

    /// Solid fraction and coordination in a box (options `min`, `max`, `points`).
    fn bulk(&self, options: &Bound<'_, PyDict>) -> PyResult<talus::analysis::bulk::Bulk> {
        let lo: V3 = option(options, "min")?.unwrap_or([f64::MIN; 3]);
        let hi: V3 = option(options, "max")?.unwrap_or([f64::MAX; 3]);
        let points: usize = option(options, "points")?.unwrap_or(60);
        let p = self.sim.particles();
        let index: std::collections::HashMap<u64, usize> = p.ids().iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let pairs: Vec<(usize, usize)> = (self.pair_contacts().iter())
            .filter_map(|c| match c.b {
                Body::Particle(j) => Some((index[&c.a], index[&j])),
                Body::Wall(_) => None,
            })
            .collect();
        let sample = talus::analysis::bulk::Sample { min: vector_in(lo), max: vector_in(hi) };
        Ok(talus::analysis::bulk::bulk(p.positions(), p.radii(), Some(&pairs), &sample, points))
    }

    /// The particle–particle contacts now.
    fn pair_contacts(&self) -> Vec<talus::ContactInfo> {
        self.sim.contacts().into_iter().filter(|c| matches!(c.b, Body::Particle(_))).collect()
    }
}

/// Option `key` of an analysis, when given.
fn option<'py, T: FromPyObjectOwned<'py>>(options: &Bound<'py, PyDict>, key: &str) -> PyResult<Option<T>> {
    options.get_item(key)?.map(|v| v.extract().map_err(Into::into)).transpose()
}

fn wall_error(e: talus::TalusError) -> PyErr {
    match e {
        talus::TalusError::Setup(m) if m.starts_with("there is no wall") => PyIndexError::new_err(m),
        e => PyValueError::new_err(e.to_string()),
    }
}

fn io_error(path: &Path, e: std::io::Error) -> PyErr {
    pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", path.display()))
}
