//! Where a serial run steps: on the CPU, in the engine's own threads, or on the GPU
//! (`talus_gpu::drive`, in the builds with the `gpu` feature).

#[cfg(feature = "gpu")]
use anyhow::Context;
use anyhow::Result;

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

    /// The backend's part of `summary.json`.
    pub fn summary(&self) -> serde_json::Value {
        match self {
            Stepper::Cpu => serde_json::json!({ "kind": "cpu" }),
            #[cfg(feature = "gpu")]
            Stepper::Gpu(g) => g.summary(),
        }
    }
}

/// The GPU side of a run: the device, its copy of the state, and what it did.
#[cfg(feature = "gpu")]
pub(crate) struct GpuRun {
    gpu: talus_gpu::Gpu,
    dev: Option<talus_gpu::GpuSim>,
    opts: talus_gpu::GpuOptions,
    stats: talus_gpu::DriveStats,
}

#[cfg(feature = "gpu")]
impl GpuRun {
    fn new(def: &GpuDef, sim: &mut talus::Simulation) -> Result<GpuRun> {
        let gpu = talus_gpu::Gpu::new()?;
        let setup = sim.device_setup().context("the simulation cannot start")?;
        talus_gpu::check_supported(&setup)?;
        let opts = talus_gpu::GpuOptions { slots: def.slots, max_neighbors: def.max_neighbors, ..Default::default() };
        Ok(GpuRun { gpu, dev: None, opts, stats: Default::default() })
    }

    /// Advances `n` steps on the device; an engine-style error when it stops.
    fn advance(&mut self, sim: &mut talus::Simulation, n: u64) -> std::result::Result<(), talus::TalusError> {
        talus_gpu::drive(&self.gpu, &mut self.dev, sim, n, &self.opts, &mut self.stats).map_err(|e| match e {
            talus_gpu::GpuError::Host(e) => e,
            talus_gpu::GpuError::BlowUp { step, id, reason } => talus::TalusError::BlowUp {
                step,
                time: sim.time(),
                particle_id: id,
                reason: format!("{reason} (on the GPU)"),
            },
            other => talus::TalusError::Setup(other.to_string()),
        })
    }

    fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "kind": "gpu",
            "device": self.gpu.describe(),
            "device_steps": self.stats.steps,
            "uploads": self.stats.uploads,
            "device_rebuilds": self.stats.rebuilds,
            "max_neighbors": self.stats.max_neighbors,
            "max_slots_used": self.stats.max_slots,
            "slots": self.opts.slots,
            "device_seconds": self.stats.device_seconds,
            "host_sync_seconds": self.stats.host_seconds,
        })
    }
}
