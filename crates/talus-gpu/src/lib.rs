//! # talus-gpu — the Talus engine on a GPU, through wgpu compute shaders
//!
//! The host [`talus::Simulation`] stays the owner of everything that is not a step: insertion,
//! outlets, outputs, analyses and checkpoints. A [`GpuSim`] mirrors its setup (material-pair
//! laws, walls, gravity, periodic box), takes its state ([`GpuSim::upload`]), advances it on
//! the device for many steps without the host ([`GpuSim::run`]) and gives it back
//! ([`GpuSim::download`]). [`drive`] runs that loop with the host's events in between.
//!
//! On the device, in f32 (see `docs/gpu.md` for the error this causes against the f64 engine):
//! * positions are an integer cell plus an offset within the cell, so that the round-off of a
//!   distance is relative to the cell, not to the domain;
//! * the Verlet list is rebuilt when a body has moved half the skin: bodies are binned by a
//!   counting sort (atomic counts, a multi-level prefix sum, a scatter), then each body
//!   gathers its neighbours from the 27 cells around its own and sorts them by index;
//! * forces: one thread per body sums over its own list in list order, so no float atomics
//!   are needed and a run is the same run to run; each pair is evaluated from both sides;
//! * contact history lives in a fixed number of slots per body keyed by the partner's stable
//!   id, carried across rebuilds untouched; a body that needs more slots stops the run with
//!   [`GpuError::SlotOverflow`] naming it, never silently.

mod clumps;
mod drive;
mod grid;
mod laws;
pub mod layout;
mod meshes;
mod servos;
mod slots;
mod state;
mod walls;

use std::collections::HashMap;

pub use drive::{drive, Ahead, DeviceRun, DriveStats, Look};
pub use grid::Grid;
pub use state::{
    bindings_for, check_supported, contact_network, Bindings, ContactRecord, GpuSim, KernelTime, Observation,
    PairCounts,
};

/// Why the GPU backend cannot run, or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    /// No adapter (no GPU driver, no Vulkan ICD such as lavapipe).
    #[error("no GPU adapter found ({0}); install a Vulkan driver (on Debian, mesa-vulkan-drivers gives lavapipe, a CPU device) or run with --backend cpu")]
    NoAdapter(String),
    /// The adapter refused the device or a buffer.
    #[error("GPU device error: {0}")]
    Device(String),
    /// A scenario feature the GPU backend does not have.
    #[error("the GPU backend does not support {0}; run this scenario with --backend cpu")]
    Unsupported(String),
    /// A body had more contacts than history slots.
    #[error("particle {id} has more than {slots} contacts (history slots per particle on the GPU): raise [gpu] slots")]
    SlotOverflow {
        /// Stable id of the first such particle.
        id: u64,
        /// Slots per particle.
        slots: u32,
    },
    /// A body had more neighbours within the cut-off than its list holds.
    #[error("particle {id} has more than {max} neighbours within the cut-off on the GPU: raise [gpu] max_neighbors")]
    NeighborOverflow {
        /// Stable id of the first such particle.
        id: u64,
        /// List capacity.
        max: u32,
    },
    /// Non-finite motion or too deep an overlap.
    #[error("blow-up on the GPU at step {step}: particle {id}: {reason}")]
    BlowUp {
        /// Step (of the host's count) by which it was seen.
        step: u64,
        /// Stable id of the particle.
        id: u64,
        /// What went wrong.
        reason: String,
    },
    /// More memory than the device has.
    #[error("the system needs about {need} MB of GPU memory; the adapter's binding limits allow about {have} MB")]
    TooLarge {
        /// Estimated need (MB).
        need: u64,
        /// Limit (MB).
        have: u64,
    },
    /// The host engine refused the state.
    #[error(transparent)]
    Host(#[from] talus::TalusError),
}

/// Capacities and limits of the device backend.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpuOptions {
    /// Contact-history slots per body (at most 32).
    pub slots: u32,
    /// Verlet-list capacity per body.
    pub max_neighbors: u32,
    /// Largest binding in bytes (`None`: the adapter's limit); tests set it small to exercise
    /// the split of arrays across bindings.
    pub max_binding: Option<u64>,
    /// The most steps recorded in one submission (the host checks the error flags after
    /// each); fewer where a submission would outlast [`SUBMISSION_SECONDS`].
    pub steps_per_submit: u32,
}

/// The wall time a submission is sized to: short enough that a display GPU's watchdog (two
/// seconds on Windows) never fires, even at 10⁸ spheres, long enough that recording and
/// submitting cost little beside the steps.
pub const SUBMISSION_SECONDS: f64 = 0.25;

/// The steps of the next submission after one of `steps` took `seconds`: scaled towards
/// [`SUBMISSION_SECONDS`], at most doubled at a time, between 1 and `most`. Where the
/// submissions end changes nothing of the trajectory, only when the host looks.
pub fn next_submission(steps: u32, seconds: f64, most: u32) -> u32 {
    let aim = if seconds > 0.0 { steps as f64 * SUBMISSION_SECONDS / seconds } else { f64::INFINITY };
    (aim.min(2.0 * steps as f64).floor() as u64).clamp(1, most.max(1) as u64) as u32
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions { slots: 16, max_neighbors: 48, max_binding: None, steps_per_submit: 200 }
    }
}

/// A GPU: adapter, device and queue.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// Adapter description (name, backend, driver).
    pub info: wgpu::AdapterInfo,
    /// Limits granted (the adapter's own).
    pub limits: wgpu::Limits,
    /// Compiled kernels by shape (and whether they observe a step's end), shared by every
    /// upload.
    pub(crate) pipelines: std::sync::Mutex<HashMap<(layout::Shape, state::KernelSet), state::Pipelines>>,
}

impl Gpu {
    /// The first adapter of the system (a discrete GPU preferred), with its own limits, so
    /// that large buffers are allowed.
    pub fn new() -> Result<Gpu, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("talus"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        Ok(Gpu { device, queue, info, limits, pipelines: Default::default() })
    }

    /// "name (backend, driver)".
    pub fn describe(&self) -> String {
        format!("{} ({:?}, {} {})", self.info.name, self.info.backend, self.info.driver, self.info.driver_info)
    }
}

/// Device bytes per clump and per clump member (`CBody`, `CMem` of `shaders/common.wgsl`),
/// besides the members' own per-particle arrays.
pub const CLUMP_BYTES: (u64, u64) = (128, 16);

/// Estimated device memory (bytes) of a system of `particles` bodies in `cells` grid cells.
pub fn device_memory(particles: u64, cells: u64, opts: &GpuOptions) -> u64 {
    particles * layout::bytes_per_particle(opts.slots, opts.max_neighbors) + cells * 8 + cells / 256 + 4096
}

/// The triangles of a setup's mesh walls on the device (long ones cut into pieces) and the
/// device memory they take with their hash (bytes; `src/meshes.rs`).
pub fn mesh_memory(setup: &talus::backend::DeviceSetup) -> (u64, u64) {
    // The anchors' grid changes nothing of the sizes.
    let grid = Grid { origin: glam::DVec3::ZERO, h: glam::DVec3::ONE, dims: [1; 3] };
    let (meshes, _) = walls::meshes_of(setup, &grid);
    (meshes.tris.len() as u64, meshes.bytes().iter().sum())
}

/// Contact histories of a state, per body, as the device stores them: (key, the slot's
/// words), a wall's with its contact's normal.
pub(crate) fn histories_by_body(state: &talus::backend::DeviceState) -> HashMap<u64, Vec<(u32, [f32; 8])>> {
    let fixed: HashMap<u64, bool> = state.particles.iter().map(|p| (p.id, p.fixed)).collect();
    let mut out: HashMap<u64, Vec<(u32, [f32; 8])>> = HashMap::new();
    for ((a, b), h) in &state.pair_hist {
        if !fixed.get(a).copied().unwrap_or(true) {
            out.entry(*a).or_default().push((*b as u32, slots::words(h, None)));
        }
        if !fixed.get(b).copied().unwrap_or(true) {
            out.entry(*b).or_default().push((*a as u32, slots::words(&h.reversed(), None)));
        }
    }
    for ((id, w), s) in &state.wall_hist {
        for k in 0..s.n as usize {
            out.entry(*id).or_default().push((state::WALL_KEY + *w, slots::words(&s.hist[k], Some(s.normal[k]))));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn submissions_are_sized_to_a_quarter_second() {
        // Fast steps: doubling towards the most allowed.
        assert_eq!(next_submission(16, 0.01, 200), 32);
        assert_eq!(next_submission(150, 0.01, 200), 200);
        // Slow ones (10⁸ spheres, 0.05 s a step): five steps a submission.
        assert_eq!(next_submission(200, 10.0, 200), 5);
        assert_eq!(next_submission(5, 0.25, 200), 5);
        // Never fewer than one, even when one step outlasts the aim.
        assert_eq!(next_submission(1, 3.0, 200), 1);
        assert_eq!(next_submission(8, 0.0, 200), 16);
    }
}
