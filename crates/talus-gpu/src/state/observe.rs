//! A series row's figures taken on the device at the end of a step, without the state's
//! return to the host: kinetic, potential and elastic energy, contacts, the largest overlap,
//! the particles that left the domain, and each wall's force and torque. The kernels
//! `forces_observed`, `observe_bodies` and `observe_sum` (`shaders/kernels.wgsl`) sum them per
//! workgroup in a fixed tree, then per block of [`OBS_BLOCK`] workgroups; the host downloads
//! the blocks (a few kilobytes at 10⁷ spheres, instead of the state's gigabytes) and adds them
//! up in f64. Every sum has a fixed order: the same bits every run.

use super::*;
use crate::layout::OBS_BLOCK;

/// What the device saw at the end of an observed step: the figures of a series row that
/// the host's `Simulation` would give after taking the state back (its `kinetic_energy`,
/// `gravitational_energy`, `elastic_energy`, `contact_count`, `pair_contact_count`,
/// `max_overlap_ratio`, `wall_forces`, `wall_torques`), summed in f32 per workgroup.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Observation {
    /// Translational and rotational kinetic energy (J).
    pub kinetic: (f64, f64),
    /// Gravitational potential energy −Σ m g·x (J).
    pub potential: f64,
    /// Elastic energy stored in the contacts (J).
    pub elastic: f64,
    /// Contacts, particle–particle and particle–wall.
    pub contacts: u64,
    /// Particle–particle contacts.
    pub pair_contacts: u64,
    /// Largest overlap over the smaller radius.
    pub max_overlap_ratio: f64,
    /// Particles whose centre (a clump member: its clump's) has left the domain along a
    /// non-periodic axis since the state was uploaded; the host removes them at its next
    /// return, and the figures above leave them out.
    pub left: u64,
    /// Force of the particles on each wall (N).
    pub wall_forces: Vec<DVec3>,
    /// Torque of the particles on each wall about its centre of motion (N m).
    pub wall_torques: Vec<DVec3>,
    /// How far each servo wall's servo has moved it along its normal, in wall order (m).
    pub servo_offsets: Vec<f64>,
}

/// The observation's uniform parameters (`OParams` of common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
struct OParams {
    lo: [f32; 3],
    domain: u32,
    hi: [f32; 3],
    records: u32,
    fields: u32,
    pad: [u32; 3],
}

/// Fields of a workgroup's record before the walls' (`O_WALLS` of common.wgsl).
const O_WALLS: usize = 5;
/// The integer tallies of an observation (`T_*` of common.wgsl): contacts, grain pairs, the
/// largest overlap's bits, particles out of the domain; the contacts recorded follow them.
const TALLIES: usize = 4;

/// What the figures are measured against: the domain (removal), gravity, and the grid's
/// origin, about which the device takes positions.
pub(super) struct Frame {
    domain: Option<talus::Region>,
    gravity: DVec3,
    origin: DVec3,
}

impl Frame {
    pub(super) fn of(setup: &DeviceSetup, grid: &Grid) -> Frame {
        Frame { domain: setup.domain, gravity: setup.gravity, origin: grid.origin }
    }
}

/// The buffers an observation's sums go to: each workgroup's record, each block's sums and
/// the observation's parameters (the tallies are in the control block); and the launch of
/// `observe_sum` over them.
pub(super) struct Sums {
    obs: wgpu::Buffer,
    sums: wgpu::Buffer,
    oparams: wgpu::Buffer,
    fields: usize,
    /// Workgroups of `observe_sum`.
    sum_groups: u32,
}

impl Sums {
    /// The buffers, by their names in the kernels, for [`GpuSim::bind`].
    pub(super) fn named(&self) -> [(&'static str, &wgpu::Buffer); 3] {
        [("obs", &self.obs), ("obs_sum", &self.sums), ("oparams", &self.oparams)]
    }

    /// The workgroups of `observe_sum`.
    pub(super) fn sum_groups(&self) -> (u32, u32) {
        (self.sum_groups, 1)
    }
}

/// The observed step's kernels, bound.
pub(super) struct Observer {
    passes: Vec<Pass>,
}

impl GpuSim {
    /// Advances `steps` (at least one) steps as [`GpuSim::run`] does and observes the end of
    /// the last: its figures come back, the state stays on the device. `host_step` is the
    /// host's step count before them (for the error messages).
    pub fn run_observed(&mut self, gpu: &Gpu, steps: u64, host_step: u64) -> Result<Observation, GpuError> {
        assert!(steps > 0, "an observed stretch has a step to observe");
        self.run(steps - 1, host_step)?;
        if self.observer.is_none() {
            self.observer = Some(Observer { passes: self.observed_passes(gpu, None)? });
        }
        let o = self.observer.as_ref().expect("made above");
        Ok(self.observed_step(&o.passes, host_step + steps)?.0)
    }

    /// Runs the observed step `passes` (the last of a stretch ending at the host's step
    /// `step`) and takes its figures, and the number of contacts it recorded (none but in a
    /// recording step); the tallies start from zero. The control block is read once, for its
    /// flags and its tallies.
    pub(super) fn observed_step(&self, passes: &[Pass], step: u64) -> Result<(Observation, u64), GpuError> {
        let sums = self.sums.as_ref().expect("made with the observed step's launches");
        self.queue.write_buffer(&self.whole["ctrl"], 4 * TALLY_AT as u64, bytemuck::cast_slice(&[0u32; TALLIES + 1]));
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("observed") });
        {
            let mut pass = enc
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("observed"), timestamp_writes: None });
            for (p, bg, l) in passes {
                launch(&mut pass, p, bg, *l, &self.whole["nbargs"]);
            }
        }
        self.queue.submit([enc.finish()]);
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(&self.read(&self.whole["ctrl"])?);
        self.check(words[..16].try_into().expect("the control words"), step)?;
        let block_sums: Vec<f32> = bytemuck::cast_slice(&self.read(&sums.sums)?).to_vec();
        let tally = &words[TALLY_AT..TALLY_AT + TALLIES];
        let mut seen = self.frame.observation(&block_sums, tally, sums.fields);
        seen.servo_offsets = self.servo_states()?.iter().map(|s| s.offset).collect();
        Ok((seen, words[TALLY_AT + TALLIES] as u64))
    }

    /// The buffers of the observation's sums.
    pub(super) fn make_sums(&self) -> Sums {
        let fields = O_WALLS + 6 * self.params.n_walls as usize;
        let (gx, gy) = groups(self.n as u64, WG);
        let records = gx as u64 * gy as u64;
        let blocks = records.div_ceil(OBS_BLOCK as u64);
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| new_buffer(&self.device, label, size, usage);
        use wgpu::BufferUsages as U;
        let oparams = self.frame.params(records as u32, fields as u32);
        Sums {
            obs: buffer("obs", 4 * records * fields as u64, U::STORAGE),
            sums: buffer("obs_sum", 4 * blocks * fields as u64, U::STORAGE | U::COPY_SRC),
            oparams: self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("oparams"),
                contents: bytemuck::bytes_of(&oparams),
                usage: U::UNIFORM,
            }),
            fields,
            sum_groups: (blocks * fields as u64).div_ceil(64) as u32,
        }
    }

    /// The observed step: the step's launches with `forces_observed` in place of `forces`
    /// (where the step has not observed its forces already, for servo walls), then
    /// `observe_bodies` and `observe_sum`; with `records` (the buffer the contacts are
    /// recorded into), `forces_recorded` in place of either.
    pub(super) fn observed_passes(&mut self, gpu: &Gpu, records: Option<&wgpu::Buffer>) -> Result<Vec<Pass>, GpuError> {
        let pipelines = self.pipelines(gpu, KernelSet::Observing)?;
        if self.sums.is_none() {
            self.sums = Some(self.make_sums());
        }
        let sums = self.sums.as_ref().expect("made above");
        let mut extra = sums.named().to_vec();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut passes = self.passes.clone();
        let force_pass = |name: &str| self.names.iter().position(|n| n == name);
        let forces = match records {
            None => force_pass("forces").map(|at| (at, pipelines.clone(), "forces_observed")),
            Some(crec) => {
                extra.push(("crec", crec));
                let at = force_pass("forces").or(force_pass("forces_observed")).expect("a step has a force pass");
                Some((at, self.pipelines(gpu, KernelSet::Recording)?, "forces_recorded"))
            }
        };
        if let Some((at, kernels, name)) = forces {
            let (p, bg) = self.bind(&kernels, name, &extra);
            passes[at] = (p, bg, passes[at].2);
        }
        let (gx, gy) = groups(self.n as u64, WG);
        let (p, bg) = self.bind(&pipelines, "observe_bodies", &extra);
        passes.push((p, bg, Launch::Direct(gx, gy)));
        let (p, bg) = self.bind(&pipelines, "observe_sum", &extra);
        let (x, y) = sums.sum_groups();
        passes.push((p, bg, Launch::Direct(x, y)));
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(e.to_string()));
        }
        Ok(passes)
    }
}

impl Frame {
    /// The kernels' parameters: the domain relative to the grid's origin.
    fn params(&self, records: u32, fields: u32) -> OParams {
        let mut p = OParams { records, fields, ..Default::default() };
        if let Some(d) = &self.domain {
            p.domain = 1;
            p.lo = f3(d.min - self.origin);
            p.hi = f3(d.max - self.origin);
        }
        p
    }

    /// The figures from the blocks' sums (`fields` each) and the tallies, added in f64 in
    /// block order; the potential energy taken back from the grid's origin to the world's.
    fn observation(&self, sums: &[f32], tally: &[u32], fields: usize) -> Observation {
        let mut total = vec![0.0f64; fields];
        for block in sums.chunks_exact(fields) {
            for (t, v) in total.iter_mut().zip(block) {
                *t += *v as f64;
            }
        }
        let v3 = |k: usize| DVec3::new(total[k], total[k + 1], total[k + 2]);
        let walls = (fields - O_WALLS) / 6;
        Observation {
            kinetic: (total[0], total[1]),
            // −Σ m g·x = −Σ m g·(x − origin) − (Σ m) g·origin.
            potential: total[2] - total[3] * self.gravity.dot(self.origin),
            elastic: total[4],
            contacts: tally[0] as u64,
            pair_contacts: tally[1] as u64,
            max_overlap_ratio: f32::from_bits(tally[2]) as f64,
            left: tally[3] as u64,
            wall_forces: (0..walls).map(|w| v3(O_WALLS + 6 * w)).collect(),
            wall_torques: (0..walls).map(|w| v3(O_WALLS + 6 * w + 3)).collect(),
            servo_offsets: Vec::new(),
        }
    }
}
