//! A frame's contact network taken on the device: the last step of a stretch runs
//! `forces_recorded` (`shaders/kernels.wgsl`), the observing force kernel that also writes
//! each contact it counts (a grain pair once, from the lower id's side or the free body's;
//! every wall contact) into a buffer of records, at the place a tally hands out. The host
//! downloads the records (48 B each, some 2–3 per sphere in a bed, against the state's
//! 900 B), sorts them by body and by their rank in the body's pass (a fixed order whatever the
//! order the threads took their places in), and turns them into the host's `ContactInfo`s
//! with the positions of the snapshot taken at the same step ([`contact_network`]).

use super::*;
use talus::ContactInfo;

/// One contact as the device recorded it (`CRec` of common.wgsl), in f32.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
struct CRec {
    n: [f32; 3],
    fn_: f32,
    ft: [f32; 3],
    overlap: f32,
    i: u32,
    key: u32,
    seq: u32,
    pad: u32,
}

/// Bytes of one record on the device.
const RECORD_BYTES: u64 = std::mem::size_of::<CRec>() as u64;

/// Records the buffer holds at first, per body: a settled bed's grain pairs counted once
/// (half its coordination number, about 2–3) and its wall contacts.
const FIRST_RECORDS_PER_BODY: u64 = 3;

/// One contact of a frame's contact network, as the device evaluated it in the step's force
/// pass: the body (by its index on the device) that counted it, the other's slot key, the
/// unit normal from the other to the body, the normal force on the body (positive
/// repulsive), the tangential force on it, the overlap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactRecord {
    pub body: u32,
    key: u32,
    pub normal: DVec3,
    pub normal_force: f64,
    pub tangential_force: DVec3,
    pub overlap: f64,
}

/// The recording step's launches and the buffer they record into.
pub(super) struct Recorder {
    passes: Vec<Pass>,
    crec: wgpu::Buffer,
    /// Records the buffer holds.
    capacity: u64,
}

impl GpuSim {
    /// Whether this device can record a frame's contact network: the recording force kernel
    /// binds one storage buffer more than the observing one.
    pub fn can_record(&self, gpu: &Gpu) -> bool {
        let needed = 7 * self.shape.pieces + layout::whole_bindings(self.shape.meshes) + 1;
        needed <= gpu.limits.max_storage_buffers_per_shader_stage
    }

    /// Advances `steps` (at least one) steps as [`GpuSim::run_observed`] does, the last one
    /// also recording its contacts: its observation, and its contacts sorted by body and by
    /// their order in the body's force pass; None for the contacts when there were more than
    /// the records' buffer held (the next recording's buffer holds them), the steps taken all
    /// the same. The state stays on the device.
    pub fn run_recorded(
        &mut self,
        gpu: &Gpu,
        steps: u64,
        host_step: u64,
    ) -> Result<(Observation, Option<Vec<ContactRecord>>), GpuError> {
        assert!(steps > 0, "a recorded stretch has a step to record");
        self.run(steps - 1, host_step)?;
        if self.recorder.is_none() {
            self.recorder = Some(self.recorder(gpu, FIRST_RECORDS_PER_BODY * self.n as u64)?);
        }
        let r = self.recorder.as_ref().expect("made above");
        let (seen, recorded) = self.observed_step(&r.passes, host_step + steps)?;
        if recorded > r.capacity {
            // Room for a quarter more next time, up to what one binding holds.
            let most = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size) / RECORD_BYTES;
            let capacity = (recorded + recorded / 4).min(most);
            if capacity > r.capacity {
                self.recorder = Some(self.recorder(gpu, capacity)?);
            }
            return Ok((seen, None));
        }
        let bytes = self.read_prefix(&r.crec, recorded * RECORD_BYTES)?;
        let mut records: Vec<CRec> = bytemuck::pod_collect_to_vec(&bytes);
        records.sort_unstable_by_key(|c| (c.i, c.seq));
        Ok((seen, Some(records.iter().map(ContactRecord::of).collect())))
    }

    /// The recording step for a buffer of `capacity` records.
    fn recorder(&mut self, gpu: &Gpu, capacity: u64) -> Result<Recorder, GpuError> {
        let capacity = capacity.max(1);
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
        let crec = new_buffer(&self.device, "crec", capacity * RECORD_BYTES, usage);
        let passes = self.observed_passes(gpu, Some(&crec))?;
        Ok(Recorder { passes, crec, capacity })
    }
}

impl ContactRecord {
    fn of(c: &CRec) -> ContactRecord {
        ContactRecord {
            body: c.i,
            key: c.key,
            normal: d3(c.n),
            normal_force: c.fn_ as f64,
            tangential_force: d3(c.ft),
            overlap: c.overlap as f64,
        }
    }

    /// The other body: a particle by its id, or a wall by its index.
    pub fn other(&self) -> talus::Body {
        match self.key {
            k if k >= WALL_KEY => talus::Body::Wall((k - WALL_KEY) as usize),
            k => talus::Body::Particle(k as u64),
        }
    }
}

/// The contact network of `records` in the host's terms, with `state` the device's snapshot
/// at the step they were recorded in ([`GpuSim::snapshot`]: its particles in the device's
/// order): each contact's point midway through its overlap, as the host's
/// `Simulation::contacts` places it.
pub fn contact_network(records: &[ContactRecord], state: &DeviceState) -> Vec<ContactInfo> {
    (records.iter())
        .map(|c| {
            let p = &state.particles[c.body as usize];
            ContactInfo {
                a: p.id,
                b: c.other(),
                point: p.x - (p.r - 0.5 * c.overlap) * c.normal,
                normal: c.normal,
                overlap: c.overlap,
                normal_force: c.normal_force,
                tangential_force: c.tangential_force,
            }
        })
        .collect()
}
