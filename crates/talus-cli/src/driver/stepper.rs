//! Where a serial run steps: on the CPU, in the engine's own threads, or on the GPU
//! (`talus_gpu::drive`, in the builds with the `gpu` feature).

#[cfg(feature = "gpu")]
use anyhow::Context;
use anyhow::Result;

use super::{Due, Given};
#[cfg(feature = "gpu")]
use crate::output::series::Row;
use crate::scenario::{Backend, GpuDef};

/// The longest run of CPU steps between two looks at outputs, progress and stop requests.
const CPU_RUN: u64 = 64;

/// The backend a run steps on.
pub(crate) enum Stepper {
    Cpu,
    #[cfg(feature = "gpu")]
    Gpu(Box<GpuRun>),
}

impl Stepper {
    /// Starts `backend` for `sim` (the GPU with the scenario's `[gpu]` settings `def`),
    /// naming the device unless `quiet`.
    pub fn start(backend: Backend, def: &GpuDef, sim: &mut talus::Simulation, quiet: bool) -> Result<Stepper> {
        match backend {
            Backend::Cpu => Ok(Stepper::Cpu),
            #[cfg(feature = "gpu")]
            Backend::Gpu => {
                let g = GpuRun::new(def, sim).context("the GPU backend cannot start")?;
                if !quiet {
                    println!("Backend: GPU, {}", g.gpu.describe());
                }
                Ok(Stepper::Gpu(Box::new(g)))
            }
            #[cfg(not(feature = "gpu"))]
            Backend::Gpu => {
                let _ = (def, sim, quiet);
                anyhow::bail!("this build of talus has no GPU backend (it was built without the 'gpu' feature)")
            }
        }
    }

    /// Advances `sim` by up to `n` steps: on the device all `n` (each stretch brings the
    /// state back to the host); on the CPU at most [`CPU_RUN`] of them, so that a stop
    /// request waits for one stretch at most. Inside `Simulation::run` each step's opening
    /// pass joins the last step's force stage, one pass over the particles less per step
    /// than `Simulation::step`, with the same bits.
    pub fn advance(&mut self, sim: &mut talus::Simulation, n: u64) -> std::result::Result<(), talus::TalusError> {
        match self {
            Stepper::Cpu => sim.run(n.min(CPU_RUN)),
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.advance(sim, n),
        }
    }

    /// Advances up to `n` steps as [`Stepper::advance`] does, or, on the device when nothing
    /// of the host's falls due in them, all `n` with what `due` asks of the last one given
    /// there (its series row observed, its state for a frame): they come back and the state
    /// stays on the device ([`Stepper::ahead`]).
    pub fn advance_to_outputs(
        &mut self,
        sim: &mut talus::Simulation,
        n: u64,
        due: Due,
    ) -> std::result::Result<Option<Given>, talus::TalusError> {
        match self {
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.advance_to_outputs(sim, n, due),
            _ => {
                let _ = due;
                self.advance(sim, n).map(|()| None)
            }
        }
    }

    /// Particle-steps the device has run so far (None on the CPU).
    pub fn device_work(&self) -> Option<u64> {
        match self {
            Stepper::Cpu => None,
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => Some(g.run.stats.particle_steps),
        }
    }

    /// Steps the backend has taken beyond `sim`'s state.
    pub fn ahead(&self) -> u64 {
        match self {
            Stepper::Cpu => 0,
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.run.ahead(),
        }
    }

    /// Brings the backend's state into `sim`, where it was ahead.
    pub fn catch_up(&mut self, sim: &mut talus::Simulation) -> std::result::Result<(), talus::TalusError> {
        match self {
            Stepper::Cpu => Ok(()),
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.catch_up(sim),
        }
    }

    /// The backend's part of `summary.json`.
    pub fn summary(&self) -> serde_json::Value {
        match self {
            Stepper::Cpu => serde_json::json!({ "kind": "cpu" }),
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.summary(),
        }
    }
}

/// The GPU side of a run: the device, and its run of the state.
#[cfg(feature = "gpu")]
pub(crate) struct GpuRun {
    gpu: talus_gpu::Gpu,
    run: talus_gpu::DeviceRun,
}

#[cfg(feature = "gpu")]
impl GpuRun {
    fn new(def: &GpuDef, sim: &mut talus::Simulation) -> Result<GpuRun> {
        let gpu = talus_gpu::Gpu::new()?;
        let setup = sim.device_setup().context("the simulation cannot start")?;
        talus_gpu::check_supported(&setup)?;
        let opts = talus_gpu::GpuOptions { slots: def.slots, max_neighbors: def.max_neighbors, ..Default::default() };
        Ok(GpuRun { gpu, run: talus_gpu::DeviceRun::new(opts) })
    }

    /// Advances `n` steps on the device, the state then on the host.
    fn advance(&mut self, sim: &mut talus::Simulation, n: u64) -> std::result::Result<(), talus::TalusError> {
        let done = self.run.advance(&self.gpu, sim, n);
        done.map_err(|e| self.engine_error(sim, e))
    }

    /// Advances `n` steps on the device and gives what `due` asks of the last one, when the
    /// host has nothing to do in them: its row observed there, its state for a frame and the
    /// frame's contact network recorded there (None: the state came back instead).
    fn advance_to_outputs(
        &mut self,
        sim: &mut talus::Simulation,
        n: u64,
        due: Due,
    ) -> std::result::Result<Option<Given>, talus::TalusError> {
        let look = talus_gpu::Look { row: due.row, contacts: due.contacts };
        let ahead = self.run.advance_ahead(&self.gpu, sim, n, look).map_err(|e| self.engine_error(sim, e))?;
        let Some(ahead) = ahead else { return Ok(None) };
        let step = sim.step_count() + self.run.ahead();
        let frame = match due.frame {
            true => self.run.snapshot().map_err(|e| self.engine_error(sim, e))?,
            false => None,
        };
        let contacts = match (&frame, &ahead.contacts) {
            (Some(state), Some(records)) => Some(talus_gpu::contact_network(records, state)),
            _ => None,
        };
        let row = ahead.seen.filter(|_| due.row).map(|o| self.row_of(sim, &o));
        Ok(Some(Given { step, time: self.run.time_at(sim, step), row, frame, contacts }))
    }

    fn catch_up(&mut self, sim: &mut talus::Simulation) -> std::result::Result<(), talus::TalusError> {
        let done = self.run.catch_up(&self.gpu, sim);
        done.map_err(|e| self.engine_error(sim, e))
    }

    /// The series row of the device's state at the end of an observed stretch, from what the
    /// device summed and what the host keeps (particles removed, outlets' counts); the
    /// particles that left the domain since the host last took the state are counted lost,
    /// as the host counts them when it takes it.
    fn row_of(&self, sim: &talus::Simulation, seen: &talus_gpu::Observation) -> Row {
        let step = sim.step_count() + self.run.ahead();
        let owned = sim.owned_count() as u64;
        let fixed = sim.particles().fixed()[..sim.owned_count()].iter().filter(|f| **f).count() as u64;
        let free = owned.saturating_sub(fixed + seen.left);
        Row {
            time: self.run.time_at(sim, step),
            step,
            particles: owned.saturating_sub(seen.left),
            kinetic: seen.kinetic,
            potential: seen.potential,
            elastic: seen.elastic,
            contacts: seen.contacts,
            coordination: if free == 0 { 0.0 } else { 2.0 * seen.pair_contacts as f64 / free as f64 },
            max_overlap_ratio: seen.max_overlap_ratio,
            lost: sim.lost_particles() + seen.left,
            // Sheared boxes do not run on the device.
            shear: None,
            wall_forces: seen.wall_forces.clone(),
            wall_torques: seen.wall_torques.clone(),
            servo_offsets: seen.servo_offsets.clone(),
            outlets: sim.outlet_removed().to_vec(),
        }
    }

    /// The engine's error for a device's: a blow-up at its step and time.
    fn engine_error(&self, sim: &talus::Simulation, e: talus_gpu::GpuError) -> talus::TalusError {
        match e {
            talus_gpu::GpuError::Host(e) => e,
            talus_gpu::GpuError::BlowUp { step, id, reason } => talus::TalusError::BlowUp {
                step,
                time: self.run.time_at(sim, step),
                particle_id: id,
                reason: format!("{reason} (on the GPU)"),
            },
            other => talus::TalusError::Setup(other.to_string()),
        }
    }

    fn summary(&self) -> serde_json::Value {
        let stats = &self.run.stats;
        serde_json::json!({
            "kind": "gpu",
            "device": self.gpu.describe(),
            "device_steps": stats.steps,
            "uploads": stats.uploads,
            "host_returns": stats.returns,
            "rows_observed_on_device": stats.observed,
            "contact_networks_recorded_on_device": stats.recorded,
            "device_rebuilds": stats.rebuilds,
            "max_neighbors": stats.max_neighbors,
            "max_slots_used": stats.max_slots,
            "slots": self.run.opts().slots,
            "device_seconds": stats.device_seconds,
            "host_sync_seconds": stats.host_seconds,
        })
    }
}
