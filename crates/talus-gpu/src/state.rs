//! The device state and the step: buffers, pipelines, upload and download.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};
use glam::{DQuat, DVec3};
use talus::backend::{DeviceSetup, DeviceState};
use talus::checkpoint::SavedParticle;
use talus::neighbor::WallSlots;
use talus::Simulation;
use wgpu::util::DeviceExt;

use crate::clumps::{CBody, PackedClumps};
use crate::grid::{grid_for, Grid};
use crate::laws::{laws_of, Law};
use crate::layout::{self, Binding, Shape, GROUPS_X, SCAN_BLOCK, WG, WG_SCAN};
use crate::meshes::{DeviceMeshes, TriG};
use crate::walls::{meshes_of, walls_of, WallG};
use crate::{Gpu, GpuError, GpuOptions};

mod observe;
mod passes;
mod record;
pub use observe::Observation;
use passes::{groups, launch, scan_levels, Launch, Level, Pass};
pub(crate) use passes::{KernelSet, Pipelines};
pub use record::{contact_network, ContactRecord};

/// Slot key of wall w: `WALL_KEY + w`.
pub(crate) const WALL_KEY: u32 = 0xffff_ff00;
const EMPTY: u32 = u32::MAX;

// Control words (the C_* constants of common.wgsl).
const C_REBUILD: usize = 0;
const C_STEP: usize = 1;
const C_REBUILDS: usize = 2;
const C_NBR_OVER: usize = 3;
const C_NBR_ID: usize = 4;
const C_SLOT_OVER: usize = 5;
const C_SLOT_ID: usize = 6;
const C_BAD: usize = 7;
const C_BAD_ID: usize = 8;
const C_DEEP: usize = 9;
const C_DEEP_ID: usize = 10;
const C_NBR_MAX: usize = 11;
const C_SLOT_MAX: usize = 12;
/// Words of the control block: the control words, then an observation's tallies
/// (`T_*` of common.wgsl).
const CTRL_WORDS: usize = 32;
/// The first tally's word.
const TALLY_AT: usize = 16;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
struct Params {
    n: u32,
    n_cells: u32,
    n_walls: u32,
    n_mat: u32,
    dims: [i32; 3],
    per_mask: u32,
    h: [f32; 3],
    dt: f32,
    g: [f32; 3],
    half_skin2: f32,
    cut_extra: f32,
    t0: f32,
    max_overlap: f32,
    row: u32,
    n_clumps: u32,
    /// 1 when the spheres' orientations turn.
    turn: u32,
    /// 1 when some law holds a contact across a gap (JKR, liquid bridges).
    gap_laws: u32,
    /// The farthest reach of a contact beyond touching (m): how far past a sphere's radius a
    /// mesh is searched.
    range: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
struct Body {
    o: [f32; 3],
    r: f32,
    c: [i32; 3],
    mat: u32,
    v: [f32; 3],
    m: f32,
    w: [f32; 3],
    inv_i: f32,
    inv_m: f32,
    fixed: u32,
    id: u32,
    clump: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
struct ScanP {
    m: u32,
    blocks: u32,
    groups_x: u32,
    pad: u32,
}

/// A buffer of `size` bytes on `device`, its contents to be written.
pub(crate) fn new_buffer(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
}

pub(crate) fn f3(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// A device vector back in f64.
pub(crate) fn d3(a: [f32; 3]) -> DVec3 {
    DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)
}

/// Whether the GPU backend can run a setup: every contact law and wall must be one it has
/// (Lees–Edwards shear is CPU-only for now).
pub fn check_supported(setup: &DeviceSetup) -> Result<(), GpuError> {
    if setup.shear.is_some() {
        return Err(GpuError::Unsupported(
            "Lees-Edwards shear of the periodic box (run it on the CPU, threaded)".into(),
        ));
    }
    laws_of(setup)?;
    walls_of(setup, &Grid { origin: DVec3::ZERO, h: DVec3::ONE, dims: [1; 3] })?;
    Ok(())
}

/// One kernel launch's wall time in a profile ([`GpuSim::profile`]), submission and wait
/// included: the mean over the steps that rebuilt the neighbour lists and over those that did
/// not (seconds; zero where there were none).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct KernelTime {
    /// The kernel.
    pub name: String,
    /// Mean seconds in a rebuilding step.
    pub rebuild: f64,
    /// Rebuilding steps profiled.
    pub rebuild_steps: u32,
    /// Mean seconds in an idle step.
    pub idle: f64,
    /// Idle steps profiled.
    pub idle_steps: u32,
}

/// Pair counts on the device ([`GpuSim::pair_counts`]). A pair of free bodies is listed and
/// kept by both, so `listed` and `grain_slots` count it twice; divided by the bodies they are
/// the mean list length and the mean coordination number.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PairCounts {
    /// Entries of all neighbour lists.
    pub listed: u64,
    /// History slots of touching grain pairs, over all bodies.
    pub grain_slots: u64,
    /// Touching body–wall contacts.
    pub wall_contacts: u64,
}

/// A simulation state on the device, and the step.
pub struct GpuSim {
    device: wgpu::Device,
    queue: wgpu::Queue,
    shape: Shape,
    grid: Grid,
    n: u32,
    params: Params,
    split: HashMap<&'static str, Vec<wgpu::Buffer>>,
    whole: HashMap<&'static str, wgpu::Buffer>,
    levels: Vec<Level>,
    passes: Vec<Pass>,
    names: Vec<String>,
    /// The frame a series row's figures are taken in (domain, gravity, the grid's origin).
    frame: observe::Frame,
    /// The kernels of an observed step, made at the first observation.
    observer: Option<observe::Observer>,
    /// The kernels of a step whose contacts a frame shows, and their records' buffer: made at
    /// the first such frame, again when the contacts outgrow it.
    recorder: Option<record::Recorder>,
    /// The buffers of the observations' sums: made at the first observation, or at the upload
    /// where servo walls observe their loads at every step.
    sums: Option<observe::Sums>,
    /// Each servo's speed flips before the device clock's last start.
    servo_flips: Vec<u64>,
    ids: Vec<u64>,
    /// What the host keeps of each particle, in the device's order.
    host: Vec<Kept>,
    /// The clumps as uploaded (what the device does not change of them).
    host_bodies: Vec<talus::checkpoint::SavedBody>,
    walls_host: Vec<talus::Wall>,
    walls_g: Vec<WallG>,
    steps_per_submit: u32,
    /// Steps of the next submission, sized by the last one's time ([`crate::next_submission`]).
    submit_steps: u32,
}

/// What the host keeps of a particle on the device: what the device holds in f32 only (the
/// radius; the orientation of a sphere it does not turn, given back to the bit) or not at all.
struct Kept {
    r: f64,
    q: DQuat,
    material: u32,
    fixed: bool,
}

impl Kept {
    fn of(p: &SavedParticle) -> Kept {
        Kept { r: p.r, q: p.q, material: p.material, fixed: p.fixed }
    }
}

/// Refuses more clumps or members than one binding holds (their arrays are not split).
fn check_clumps(gpu: &Gpu, c: &PackedClumps) -> Result<(), GpuError> {
    let max = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size);
    let bytes = (c.bodies.len() * std::mem::size_of::<CBody>()) as u64;
    if bytes > max || (c.members.len() * std::mem::size_of::<crate::clumps::CMem>()) as u64 > max {
        let what =
            format!("{} clumps of {} spheres (more than one storage binding holds)", c.bodies.len(), c.members.len());
        return Err(GpuError::Unsupported(what));
    }
    Ok(())
}

/// Refuses particles the device cannot hold: an unknown material, a bad radius or position,
/// an id that is a wall's key.
fn check_particles(setup: &DeviceSetup, particles: &[SavedParticle]) -> Result<(), GpuError> {
    for p in particles {
        if p.material as usize >= setup.densities.len() || !(p.r.is_finite() && p.r > 0.0) || !p.x.is_finite() {
            return Err(GpuError::Device(format!(
                "particle {} has an unknown material, a bad radius or position",
                p.id
            )));
        }
    }
    if particles.iter().any(|p| p.id >= WALL_KEY as u64) {
        return Err(GpuError::Unsupported(format!("particle ids of {WALL_KEY} and above")));
    }
    Ok(())
}

/// How `n` particles' arrays split across storage bindings on a device, against what it
/// allows ([`bindings_for`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bindings {
    /// Particles per piece of every split array.
    pub per_piece: u32,
    /// Pieces of each array.
    pub pieces: u32,
    /// Storage bindings of the kernel that binds the most (the force kernel).
    pub needed: u32,
    /// Storage bindings per shader stage the device allows.
    pub allowed: u32,
}

/// How `n` particles' arrays split into pieces that each fit one storage binding of `gpu`,
/// and the storage bindings the observing force kernel then needs: seven split arrays (body,
/// frc, trq, nbr, nbrn, skey, shist) of `pieces` each, ctrl, laws, walls, the observation's
/// records, and with mesh walls (`meshes`) their triangles, buckets and bucket
/// contents.
pub fn bindings_for(gpu: &Gpu, opts: &GpuOptions, n: u64, meshes: bool) -> Bindings {
    let max_binding =
        opts.max_binding.unwrap_or(gpu.limits.max_storage_buffer_binding_size).min(gpu.limits.max_buffer_size);
    let per_piece = layout::particles_per_piece(max_binding, opts.slots, opts.max_neighbors);
    let pieces = n.div_ceil(per_piece as u64).max(1) as u32;
    let needed = 7 * pieces + layout::whole_bindings(meshes);
    Bindings { per_piece, pieces, needed, allowed: gpu.limits.max_storage_buffers_per_shader_stage }
}

/// The pieces of `n` particles' arrays, refused when the force kernel would need more
/// bindings than the device has.
fn shape_for(gpu: &Gpu, opts: &GpuOptions, n: usize, grid: &Grid, meshes: bool) -> Result<Shape, GpuError> {
    let b = bindings_for(gpu, opts, n as u64, meshes);
    if b.needed > b.allowed {
        let need = crate::device_memory(n as u64, grid.cells(), opts) >> 20;
        let per_particle = crate::layout::bytes_per_particle(opts.slots, opts.max_neighbors);
        let pieces = b.allowed.saturating_sub(layout::whole_bindings(meshes)) / 7;
        let have = (pieces as u64 * b.per_piece as u64 * per_particle) >> 20;
        return Err(GpuError::TooLarge { need, have });
    }
    Ok(Shape { slots: opts.slots, max_nbr: opts.max_neighbors, ppp: b.per_piece, pieces: b.pieces, meshes })
}

/// The particles packed for the device: their bodies, forces and torques, and their
/// histories as (slot index, key, values), in slot order; the slot arrays themselves are
/// built one piece at a time ([`upload_split`]), so that the host never holds all of them.
struct Packed {
    bodies: Vec<Body>,
    frc: Vec<[f32; 4]>,
    trq: Vec<[f32; 4]>,
    /// Orientations (x, y, z, w).
    quat: Vec<[f32; 4]>,
    hist: Vec<(usize, u32, [f32; 8])>,
    clumps: PackedClumps,
}

impl Packed {
    fn of(setup: &DeviceSetup, state: &DeviceState, grid: &Grid, slots: u32) -> Result<Packed, GpuError> {
        let n = state.particles.len();
        let by_body = crate::histories_by_body(state);
        let ids: Vec<u64> = state.particles.iter().map(|p| p.id).collect();
        let mut packed = Packed {
            bodies: Vec::with_capacity(n),
            frc: Vec::with_capacity(n),
            trq: Vec::with_capacity(n),
            quat: Vec::with_capacity(n),
            hist: vec![],
            clumps: crate::clumps::pack(setup, grid, &state.bodies, &ids),
        };
        for (i, p) in state.particles.iter().enumerate() {
            packed.bodies.push(body(setup, grid, p, packed.clumps.member_of.get(&p.id).copied()));
            packed.frc.push([p.f.x as f32, p.f.y as f32, p.f.z as f32, 0.0]);
            packed.trq.push([p.t.x as f32, p.t.y as f32, p.t.z as f32, 0.0]);
            packed.quat.push([p.q.x as f32, p.q.y as f32, p.q.z as f32, p.q.w as f32]);
            let Some(list) = by_body.get(&p.id) else { continue };
            if list.len() > slots as usize {
                return Err(GpuError::SlotOverflow { id: p.id, slots });
            }
            for (k, (key, words)) in list.iter().enumerate() {
                packed.hist.push((i * slots as usize + k, *key, *words));
            }
        }
        Ok(packed)
    }
}

/// `x` wrapped into the periodic box along its periodic axes.
pub(crate) fn wrapped(setup: &DeviceSetup, mut x: DVec3) -> DVec3 {
    if let Some(d) = setup.domain {
        for k in 0..3 {
            if setup.periodic[k] {
                let l = d.max[k] - d.min[k];
                x[k] = d.min[k] + (x[k] - d.min[k]).rem_euclid(l);
            }
        }
    }
    x
}

/// One particle's body on the device: its position wrapped into a periodic box and split
/// into its grid cell and the offset in it, its mass and inertia as the host computes them.
/// A clump's member (`member`: 1 + its clump's index, and the clump's mass) carries its
/// clump's mass, as on the host (`Particles::set_member`), and no inverse mass: its clump
/// moves it.
fn body(setup: &DeviceSetup, grid: &Grid, p: &SavedParticle, member: Option<(u32, f64)>) -> Body {
    let (c, o) = grid.split(wrapped(setup, p.x));
    // The host's mass, computed as `Particles::push` does.
    let own = talus::particles::sphere_mass(setup.densities[p.material as usize], p.r);
    let m = member.map_or(own, |(_, mass)| mass);
    let inertia = talus::particles::SPHERE_INERTIA_FACTOR * m * p.r * p.r;
    Body {
        o,
        r: p.r as f32,
        c,
        mat: p.material,
        v: f3(p.v),
        m: m as f32,
        w: f3(p.w),
        inv_i: (1.0 / inertia) as f32,
        inv_m: if p.fixed || member.is_some() { 0.0 } else { (1.0 / m) as f32 },
        fixed: p.fixed as u32,
        id: p.id as u32,
        clump: member.map_or(0, |(k, _)| k),
    }
}

/// The particles' arrays on the device, each in `shape.pieces` buffers: bodies, forces,
/// torques and histories uploaded, the rest (the neighbour lists) left to the kernels.
fn upload_split(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    shape: &Shape,
    n: usize,
    packed: &Packed,
) -> HashMap<&'static str, Vec<wgpu::Buffer>> {
    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let ppp = shape.ppp as u64;
    let mut split = HashMap::new();
    for a in &layout::SPLIT {
        let stride = layout::stride(a.name, shape.slots, shape.max_nbr) as u64;
        let bytes: Option<&[u8]> = match a.name {
            "body" => Some(bytemuck::cast_slice(&packed.bodies)),
            "frc" => Some(bytemuck::cast_slice(&packed.frc)),
            "trq" => Some(bytemuck::cast_slice(&packed.trq)),
            "quat" => Some(bytemuck::cast_slice(&packed.quat)),
            _ => None,
        };
        let mut buffers = Vec::new();
        for k in 0..shape.pieces as u64 {
            let first = k * ppp;
            let count = (n as u64).saturating_sub(first).min(ppp).max(1);
            let size = count * stride * a.elem;
            let buf = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(a.name),
                size,
                usage,
                mapped_at_creation: false,
            });
            if let Some(b) = bytes {
                let from = (first * stride * a.elem) as usize;
                let to = (from + size as usize).min(b.len());
                if from < to {
                    queue.write_buffer(&buf, 0, &b[from..to]);
                }
            }
            let slots = (first * stride) as usize..((first + count) * stride) as usize;
            match a.name {
                "skey" => queue.write_buffer(&buf, 0, bytemuck::cast_slice(&slot_keys(&packed.hist, slots))),
                "shist" => {
                    if let Some(vals) = slot_values(&packed.hist, slots) {
                        queue.write_buffer(&buf, 0, bytemuck::cast_slice(&vals));
                    }
                }
                _ => {}
            }
            buffers.push(buf);
        }
        split.insert(a.name, buffers);
    }
    split
}

/// The keys of the history slots `slots`: every one empty but the uploaded histories'.
fn slot_keys(hist: &[(usize, u32, [f32; 8])], slots: std::ops::Range<usize>) -> Vec<u32> {
    let (lo, hi) = (hist.partition_point(|e| e.0 < slots.start), hist.partition_point(|e| e.0 < slots.end));
    let mut keys = vec![EMPTY; slots.len()];
    for e in &hist[lo..hi] {
        keys[e.0 - slots.start] = e.1;
    }
    keys
}

/// The values of the history slots `slots`, or None when none of them holds one (the
/// buffer's zeros stand).
fn slot_values(hist: &[(usize, u32, [f32; 8])], slots: std::ops::Range<usize>) -> Option<Vec<[f32; 8]>> {
    let (lo, hi) = (hist.partition_point(|e| e.0 < slots.start), hist.partition_point(|e| e.0 < slots.end));
    if hi == lo {
        return None;
    }
    let mut vals = vec![[0f32; 8]; slots.len()];
    for e in &hist[lo..hi] {
        vals[e.0 - slots.start] = e.2;
    }
    Some(vals)
}

/// The kernels' uniform parameters for `n` particles and `n_walls` walls at `time`.
fn params_of(
    setup: &DeviceSetup,
    grid: &Grid,
    (n, n_clumps): (usize, usize),
    n_walls: usize,
    time: f64,
) -> Result<Params, GpuError> {
    let cells = grid.cells();
    if cells > u32::MAX as u64 / 2 {
        return Err(GpuError::Unsupported(format!("a grid of {cells} cells")));
    }
    let per = setup.periodic;
    Ok(Params {
        n: n as u32,
        n_cells: cells as u32,
        n_walls: n_walls as u32,
        n_mat: setup.materials as u32,
        dims: grid.dims,
        per_mask: (per[0] as u32) | (per[1] as u32) << 1 | (per[2] as u32) << 2,
        h: f3(grid.h),
        dt: setup.dt as f32,
        g: f3(setup.gravity),
        half_skin2: (0.25 * setup.skin * setup.skin) as f32,
        cut_extra: (setup.skin + setup.range) as f32,
        t0: time as f32,
        max_overlap: setup.max_overlap_fraction.min(f32::MAX as f64) as f32,
        row: GROUPS_X * WG,
        n_clumps: n_clumps as u32,
        turn: setup.orientation as u32,
        gap_laws: setup.particle_pairs.iter().chain(&setup.wall_pairs).any(|p| p.law.needs().bond) as u32,
        range: setup.range as f32,
    })
}

/// The buffers not split into pieces: the parameters, the control words (a rebuild asked
/// for, no particle named), the laws, the walls at `time`, and the grid's counts and starts.
fn whole_buffers(
    device: &wgpu::Device,
    params: &Params,
    (laws, walls, clumps): (&[Law], &[WallG], &PackedClumps),
    setup: &DeviceSetup,
    time: f64,
    cells: u64,
) -> HashMap<&'static str, wgpu::Buffer> {
    use wgpu::BufferUsages as U;
    let usage = U::STORAGE | U::COPY_SRC | U::COPY_DST;
    let init = |label: &str, contents: &[u8], usage: U| {
        device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
    };
    let mut whole = HashMap::new();
    whole.insert("params", init("params", bytemuck::bytes_of(params), U::UNIFORM | U::COPY_DST));
    let mut ctrl = [0u32; CTRL_WORDS];
    ctrl[C_REBUILD] = 1;
    for k in [C_NBR_ID, C_SLOT_ID, C_BAD_ID, C_DEEP_ID] {
        ctrl[k] = u32::MAX;
    }
    whole.insert("ctrl", init("ctrl", bytemuck::cast_slice(&ctrl), usage));
    whole.insert("laws", init("laws", bytemuck::cast_slice(laws), U::STORAGE));
    let walls_now: Vec<WallG> = if walls.is_empty() {
        vec![WallG::default()]
    } else {
        walls.iter().zip(&setup.walls).map(|(g, w)| g.at(w, time)).collect()
    };
    whole.insert("walls", init("walls", bytemuck::cast_slice(&walls_now), usage));
    // Without clumps, one empty element each: the clump kernels are then never dispatched.
    let one_body = [CBody::default()];
    let bodies = if clumps.bodies.is_empty() { &one_body[..] } else { &clumps.bodies[..] };
    whole.insert("cbody", init("cbody", bytemuck::cast_slice(bodies), usage));
    let one_member = [crate::clumps::CMem::default()];
    let members = if clumps.members.is_empty() { &one_member[..] } else { &clumps.members[..] };
    whole.insert("cmem", init("cmem", bytemuck::cast_slice(members), U::STORAGE));
    let cell_buf = |label| new_buffer(device, label, cells * 4, usage);
    whole.insert("gcount", cell_buf("gcount"));
    whole.insert("gstart", cell_buf("gstart"));
    whole
}

/// The mesh walls' triangles, hash buckets and bucket contents (one empty element each
/// without meshes).
fn mesh_buffers(device: &wgpu::Device, meshes: &DeviceMeshes) -> [(&'static str, wgpu::Buffer); 3] {
    let init = |label: &'static str, contents: &[u8]| {
        let usage = wgpu::BufferUsages::STORAGE;
        (label, device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage }))
    };
    let one_tri = [TriG::default()];
    let tris = if meshes.tris.is_empty() { &one_tri[..] } else { &meshes.tris[..] };
    let (one_bucket, one_entry) = ([[0u32; 2]], [0u32]);
    let buckets = if meshes.buckets.is_empty() { &one_bucket[..] } else { &meshes.buckets[..] };
    let entries = if meshes.entries.is_empty() { &one_entry[..] } else { &meshes.entries[..] };
    [
        init("mtri", bytemuck::cast_slice(tris)),
        init("mbucket", bytemuck::cast_slice(buckets)),
        init("midx", bytemuck::cast_slice(entries)),
    ]
}

/// Refuses meshes whose arrays exceed one binding of the adapter (about 2×10⁶ triangles under
/// lavapipe's 128 MiB, 3×10⁷ under 2 GiB), saying how large they are.
fn check_meshes(gpu: &Gpu, opts: &GpuOptions, meshes: &DeviceMeshes) -> Result<(), GpuError> {
    let limit = opts.max_binding.unwrap_or(gpu.limits.max_storage_buffer_binding_size).min(gpu.limits.max_buffer_size);
    let widest = meshes.bytes().into_iter().max().unwrap_or(0);
    if widest > limit {
        return Err(GpuError::Unsupported(format!(
            "meshes of {} triangles in all: an array of {widest} bytes, more than the {limit} bytes one binding of this adapter holds",
            meshes.tris.len()
        )));
    }
    Ok(())
}

impl GpuSim {
    /// Uploads the state of `sim` (set up first) to the device.
    pub fn new(gpu: &Gpu, sim: &mut Simulation, opts: &GpuOptions) -> Result<GpuSim, GpuError> {
        if sim.particles().external().is_some() {
            // Set by a driver between steps of the host's engine (a coupled solver), which
            // the device's step loop does not call back.
            return Err(GpuError::Unsupported("external forces (run the coupling on the CPU, threaded)".into()));
        }
        let setup = sim.device_setup()?;
        let state = sim.device_state()?;
        Self::from_parts(gpu, &setup, state, sim.time(), opts)
    }

    /// Uploads a state built without a host [`Simulation`] holding it (benchmarks of 10⁸
    /// spheres, where the host's own copy with its neighbour list would not fit): `setup`
    /// from a simulation with the same materials, walls and settings, `state` the particles
    /// (with forces of zero, the first half kick then uses none) and histories, at `time`.
    pub fn from_parts(
        gpu: &Gpu,
        setup: &DeviceSetup,
        state: DeviceState,
        time: f64,
        opts: &GpuOptions,
    ) -> Result<GpuSim, GpuError> {
        if opts.slots == 0 || opts.slots > 32 {
            return Err(GpuError::Unsupported(format!("{} history slots (1 to 32)", opts.slots)));
        }
        let setup = setup.clone();
        check_supported(&setup)?;
        check_particles(&setup, &state.particles)?;
        let grid = grid_for(&setup, &state.particles);
        let laws = laws_of(&setup)?;
        let mut walls = walls_of(&setup, &grid)?;
        let (meshes, places) = meshes_of(&setup, &grid);
        places.iter().for_each(|(k, place)| walls[*k].place_mesh(place));
        check_meshes(gpu, opts, &meshes)?;
        let n = state.particles.len();
        let shape = shape_for(gpu, opts, n, &grid, !meshes.tris.is_empty())?;
        let packed = Packed::of(&setup, &state, &grid, opts.slots)?;
        let (device, queue) = (gpu.device.clone(), gpu.queue.clone());
        let split = upload_split(&device, &queue, &shape, n, &packed);
        let n_clumps = packed.clumps.bodies.len();
        check_clumps(gpu, &packed.clumps)?;
        let params = params_of(&setup, &grid, (n, n_clumps), walls.len(), time)?;
        let mut whole = whole_buffers(&device, &params, (&laws, &walls, &packed.clumps), &setup, time, grid.cells());
        whole.extend(mesh_buffers(&device, &meshes));
        let servos = crate::servos::servos_of(&setup.walls, time);
        if !servos.is_empty() {
            let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
            let contents = bytemuck::cast_slice(&servos);
            whole.insert(
                "servo",
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("servo"), contents, usage }),
            );
        }
        drop(meshes);
        drop(packed);
        let levels = scan_levels(&device, grid.cells());
        let mut sim_gpu = GpuSim {
            device,
            queue,
            shape,
            grid,
            n: n as u32,
            params,
            split,
            whole,
            levels,
            passes: Vec::new(),
            names: Vec::new(),
            frame: observe::Frame::of(&setup, &grid),
            observer: None,
            recorder: None,
            sums: None,
            servo_flips: setup.walls.iter().filter_map(|w| w.servo.as_ref().map(|s| s.flips)).collect(),
            ids: state.particles.iter().map(|p| p.id).collect(),
            host: state.particles.iter().map(Kept::of).collect(),
            host_bodies: state.bodies,
            walls_host: setup.walls.clone(),
            walls_g: walls,
            steps_per_submit: opts.steps_per_submit.max(1),
            submit_steps: opts.steps_per_submit.clamp(1, 16),
        };
        sim_gpu.build_passes(gpu)?;
        Ok(sim_gpu)
    }

    /// Particles on the device.
    pub fn len(&self) -> usize {
        self.n as usize
    }

    /// True without particles.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The cell grid.
    pub fn grid(&self) -> Grid {
        self.grid
    }

    /// Pieces each per-particle array is split into.
    pub fn pieces(&self) -> u32 {
        self.shape.pieces
    }

    /// Advances `steps` steps on the device; `host_step` is the host's step count before
    /// them (for the error messages). Checks the error flags after every submission.
    pub fn run(&mut self, steps: u64, host_step: u64) -> Result<(), GpuError> {
        let mut done = 0;
        while done < steps {
            let k = (steps - done).min(self.submit_steps as u64);
            let t0 = std::time::Instant::now();
            let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("steps") });
            {
                let mut pass = enc
                    .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("step"), timestamp_writes: None });
                let args = &self.whole["nbargs"];
                for _ in 0..k {
                    for (p, bg, l) in &self.passes {
                        launch(&mut pass, p, bg, *l, args);
                    }
                }
            }
            self.queue.submit([enc.finish()]);
            done += k;
            let ctrl = self.ctrl()?;
            self.submit_steps = crate::next_submission(k as u32, t0.elapsed().as_secs_f64(), self.steps_per_submit);
            self.check(&ctrl, host_step + done)?;
        }
        Ok(())
    }

    /// Times every kernel launch of `steps` whole steps, each launch submitted and waited for
    /// on its own but in the step's order, so that the state advances exactly as [`run`] would
    /// advance it (a kernel that accumulates, such as the cell count or the scan's add, runs
    /// once per step). Steps that rebuilt the neighbour lists (the first, when a rebuild was
    /// requested, and any whose grains moved half the skin) are timed apart from the idle ones,
    /// in which the neighbour-build kernels launch and return at once.
    ///
    /// [`run`]: GpuSim::run
    pub fn profile(&mut self, steps: u32) -> Result<Vec<KernelTime>, GpuError> {
        let mut out: Vec<KernelTime> =
            self.names.iter().map(|n| KernelTime { name: n.clone(), ..Default::default() }).collect();
        let mut rebuilds = self.ctrl()?[C_REBUILDS];
        for _ in 0..steps {
            let mut times = Vec::with_capacity(self.passes.len());
            for (p, bg, l) in &self.passes {
                let t0 = std::time::Instant::now();
                let mut enc =
                    self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
                {
                    let mut pass =
                        enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
                    launch(&mut pass, p, bg, *l, &self.whole["nbargs"]);
                }
                self.queue.submit([enc.finish()]);
                self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Device(e.to_string()))?;
                times.push(t0.elapsed().as_secs_f64());
            }
            let ctrl = self.ctrl()?;
            let rebuilt = ctrl[C_REBUILDS] != rebuilds;
            rebuilds = ctrl[C_REBUILDS];
            for (k, t) in out.iter_mut().zip(times) {
                let (sum, count) =
                    if rebuilt { (&mut k.rebuild, &mut k.rebuild_steps) } else { (&mut k.idle, &mut k.idle_steps) };
                *sum += t;
                *count += 1;
            }
        }
        for k in &mut out {
            k.rebuild /= k.rebuild_steps.max(1) as f64;
            k.idle /= k.idle_steps.max(1) as f64;
        }
        Ok(out)
    }

    fn read(&self, buf: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        self.read_prefix(buf, buf.size())
    }

    /// The first `size` bytes of `buf` (a multiple of 4; none when zero).
    fn read_prefix(&self, buf: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
        if size == 0 {
            return Ok(Vec::new());
        }
        let staging =
            new_buffer(&self.device, "readback", size, wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST);
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("read") });
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, size);
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| GpuError::Device(e.to_string()))?;
        rx.recv().map_err(|e| GpuError::Device(e.to_string()))?.map_err(|e| GpuError::Device(e.to_string()))?;
        let data = slice.get_mapped_range().map_err(|e| GpuError::Device(e.to_string()))?.to_vec();
        staging.unmap();
        Ok(data)
    }

    fn read_split<T: Pod>(&self, name: &str) -> Result<Vec<T>, GpuError> {
        let mut out = Vec::new();
        for b in &self.split[name] {
            out.extend_from_slice(bytemuck::cast_slice::<u8, T>(&self.read(b)?));
        }
        Ok(out)
    }

    /// The control words (the observation's tallies follow them: [`GpuSim::observed_step`]).
    fn ctrl(&self) -> Result<[u32; 16], GpuError> {
        let b = self.read(&self.whole["ctrl"])?;
        let mut c = [0u32; 16];
        c.copy_from_slice(&bytemuck::cast_slice(&b)[..16]);
        Ok(c)
    }

    fn check(&self, c: &[u32; 16], step: u64) -> Result<(), GpuError> {
        if c[C_BAD] > 0 {
            let reason = "position or velocity is not finite".into();
            return Err(GpuError::BlowUp { step, id: c[C_BAD_ID] as u64, reason });
        }
        if c[C_DEEP] > 0 {
            let reason = format!("an overlap above {} of its radius", self.params.max_overlap);
            return Err(GpuError::BlowUp { step, id: c[C_DEEP_ID] as u64, reason });
        }
        if c[C_NBR_OVER] > 0 {
            return Err(GpuError::NeighborOverflow { id: c[C_NBR_ID] as u64, max: self.shape.max_nbr });
        }
        if c[C_SLOT_OVER] > 0 {
            return Err(GpuError::SlotOverflow { id: c[C_SLOT_ID] as u64, slots: self.shape.slots });
        }
        Ok(())
    }

    /// Neighbour builds since the last reset, the most neighbours and the most slots one
    /// body had.
    pub fn counters(&self) -> (u64, u32, u32) {
        match self.ctrl() {
            Ok(c) => (c[C_REBUILDS] as u64, c[C_NBR_MAX], c[C_SLOT_MAX]),
            Err(_) => (0, 0, 0),
        }
    }

    /// After the host took the state without changing it: the device's clock restarts at
    /// the host's time and step.
    pub fn reset_counters(&mut self, sim: &Simulation) -> Result<(), GpuError> {
        self.restart_clock(sim.time())
    }

    /// The device's clock restarted at `t` (s), the host's time now, and its counters
    /// cleared: the walls' phases and positions at `t` computed in f64, so that the kernels'
    /// f32 time stays small.
    pub fn restart_clock(&mut self, t: f64) -> Result<(), GpuError> {
        self.params.t0 = t as f32;
        self.queue.write_buffer(&self.whole["params"], 0, bytemuck::bytes_of(&self.params));
        if !self.servo_flips.is_empty() {
            // The servos' states carried over into the walls' description at `t`.
            let states = self.servo_states()?;
            for d in &states {
                let servo = self.walls_host[d.wall as usize].servo.as_mut().expect("a servo wall");
                (servo.offset, servo.speed, servo.since, servo.load) = (d.offset, d.speed, t, d.load);
            }
            self.servo_flips = states.iter().map(|d| d.flips).collect();
            let servos = crate::servos::servos_of(&self.walls_host, t);
            self.queue.write_buffer(&self.whole["servo"], 0, bytemuck::cast_slice(&servos));
        }
        if !self.walls_g.is_empty() {
            let w: Vec<WallG> = self.walls_g.iter().zip(&self.walls_host).map(|(g, w)| g.at(w, t)).collect();
            self.queue.write_buffer(&self.whole["walls"], 0, bytemuck::cast_slice(&w));
        }
        let c = self.ctrl()?;
        let mut fresh = [0u32; 16];
        fresh[C_REBUILD] = c[C_REBUILD];
        for k in [C_NBR_ID, C_SLOT_ID, C_BAD_ID, C_DEEP_ID] {
            fresh[k] = u32::MAX;
        }
        fresh[C_STEP] = 0;
        self.queue.write_buffer(&self.whole["ctrl"], 0, bytemuck::cast_slice(&fresh));
        Ok(())
    }

    /// Each servo wall's state now: where its servo has moved it, its speed, its load, its
    /// flips in all.
    pub(crate) fn servo_states(&self) -> Result<Vec<talus::backend::DeviceServo>, GpuError> {
        if self.servo_flips.is_empty() {
            return Ok(Vec::new());
        }
        let servos: Vec<crate::servos::ServoG> = self.read_whole("servo")?;
        let walls: Vec<WallG> = self.read_whole("walls")?;
        let t = self.ctrl()?[C_STEP] as f32 * self.params.dt;
        let offsets: Vec<f64> = servos.iter().map(|s| walls[s.wall()].offset_along_normal(t)).collect();
        Ok(crate::servos::states(&servos, &offsets, &self.servo_flips))
    }

    /// The state on the device, in the host's terms (f64, histories keyed by ids; each sphere
    /// the device turns with its orientation renormalised in f64, as the host keeps them
    /// unit).
    pub fn download(&self) -> Result<DeviceState, GpuError> {
        let mut out = self.snapshot()?;
        self.histories_into(&mut out)?;
        Ok(out)
    }

    /// The state on the device as [`GpuSim::download`] gives it, without the contacts'
    /// histories: what a VTK frame shows (the particles in the device's order, the clumps,
    /// the servos). Reads the bodies, forces, torques, orientations where the device turns
    /// them, and the clumps.
    pub fn snapshot(&self) -> Result<DeviceState, GpuError> {
        let n = self.n as usize;
        let bodies: Vec<Body> = self.read_split("body")?;
        let turns = self.params.turn != 0;
        let quat: Vec<[f32; 4]> = if turns { self.read_split("quat")? } else { Vec::new() };
        let frc: Vec<[f32; 4]> = self.read_split("frc")?;
        let trq: Vec<[f32; 4]> = self.read_split("trq")?;
        let mut out = DeviceState::default();
        for i in 0..n {
            let b = &bodies[i];
            let h = &self.host[i];
            out.particles.push(SavedParticle {
                id: self.ids[i],
                x: self.grid.join(b.c, b.o),
                v: d3(b.v),
                w: d3(b.w),
                q: if turns && b.fixed == 0 && b.clump == 0 {
                    let [x, y, z, w] = quat[i].map(f64::from);
                    DQuat::from_xyzw(x, y, z, w).normalize()
                } else {
                    // Not turned on the device: the host's own, to the bit.
                    h.q
                },
                f: d3([frc[i][0], frc[i][1], frc[i][2]]),
                t: d3([trq[i][0], trq[i][1], trq[i][2]]),
                r: h.r,
                material: h.material,
                fixed: h.fixed,
            });
        }
        if self.params.n_clumps > 0 {
            out.bodies = crate::clumps::unpack(&self.grid, &self.read_whole("cbody")?, &self.host_bodies);
            // A member turns with its clump.
            let index: HashMap<u64, usize> = self.ids.iter().enumerate().map(|(i, &id)| (id, i)).collect();
            for b in &out.bodies {
                b.members.iter().for_each(|id| out.particles[index[id]].q = b.q);
            }
        }
        out.servos = self.servo_states()?;
        Ok(out)
    }

    /// The contacts' histories on the device, into `out` (keyed by ids, each pair once, in
    /// key order).
    fn histories_into(&self, out: &mut DeviceState) -> Result<(), GpuError> {
        let skey: Vec<u32> = self.read_split("skey")?;
        let shist: Vec<[f32; 8]> = self.read_split("shist")?;
        let s = self.shape.slots as usize;
        let fixed: HashMap<u64, bool> = self.ids.iter().zip(&self.host).map(|(&id, p)| (id, p.fixed)).collect();
        for (i, &id) in self.ids.iter().enumerate().take(self.n as usize) {
            let first_wall = out.wall_hist.len();
            for k in 0..s {
                let key = skey[i * s + k];
                if key == EMPTY {
                    continue;
                }
                let (hist, normal) = crate::slots::history(shist[i * s + k]);
                if key >= WALL_KEY {
                    // A body's slots of one wall go into one entry, in slot order.
                    let wall = (id, key - WALL_KEY);
                    match out.wall_hist[first_wall..].iter_mut().find(|(k, _)| *k == wall) {
                        Some((_, slots)) => slots.push(normal, hist),
                        None => {
                            let mut slots = WallSlots::default();
                            slots.push(normal, hist);
                            out.wall_hist.push((wall, slots));
                        }
                    }
                } else {
                    let other = key as u64;
                    // Each pair once: from the lower id, or from the higher when the lower is
                    // frozen (a frozen body keeps no slots).
                    if id < other {
                        out.pair_hist.push(((id, other), hist));
                    } else if fixed.get(&other).copied().unwrap_or(false) {
                        out.pair_hist.push(((other, id), hist.reversed()));
                    }
                }
            }
        }
        out.pair_hist.sort_by_key(|(k, _)| *k);
        out.wall_hist.sort_by_key(|(k, _)| *k);
        Ok(())
    }

    fn read_whole<T: Pod>(&self, name: &str) -> Result<Vec<T>, GpuError> {
        Ok(bytemuck::cast_slice::<u8, T>(&self.read(&self.whole[name])?).to_vec())
    }

    /// Positions, velocities and angular velocities on the device (reads one array).
    pub fn motion(&self) -> Result<Vec<(DVec3, DVec3, DVec3)>, GpuError> {
        let bodies: Vec<Body> = self.read_split("body")?;
        Ok(bodies.iter().take(self.n as usize).map(|b| (self.grid.join(b.c, b.o), d3(b.v), d3(b.w))).collect())
    }

    /// Translational and rotational kinetic energy on the device (J), summed in f64: the
    /// spheres', then the clumps' as bodies.
    pub fn kinetic_energy(&self) -> Result<(f64, f64), GpuError> {
        let bodies: Vec<Body> = self.read_split("body")?;
        let (mut t, mut r) = match self.params.n_clumps {
            0 => (0.0, 0.0),
            _ => crate::clumps::kinetic_energy(&self.read_whole("cbody")?),
        };
        for b in bodies.iter().take(self.n as usize).filter(|b| b.fixed == 0 && b.clump == 0) {
            let v2 = b.v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>();
            let w2 = b.w.iter().map(|x| (*x as f64).powi(2)).sum::<f64>();
            t += 0.5 * b.m as f64 * v2;
            r += 0.5 / b.inv_i as f64 * w2;
        }
        Ok((t, r))
    }

    /// What the bodies list and touch on the device: the neighbour lists' lengths and the
    /// history slots in use (a slot lives while its pair touches). Reads two arrays.
    pub fn pair_counts(&self) -> Result<PairCounts, GpuError> {
        let n = self.n as usize;
        let listed: u64 = self.read_split::<u32>("nbrn")?.iter().take(n).map(|&m| m as u64).sum();
        let (mut grain, mut wall) = (0, 0);
        for &key in self.read_split::<u32>("skey")?.iter().take(n * self.shape.slots as usize) {
            match key {
                EMPTY => {}
                k if k >= WALL_KEY => wall += 1,
                _ => grain += 1,
            }
        }
        Ok(PairCounts { listed, grain_slots: grain, wall_contacts: wall })
    }

    /// Forces of the last evaluation on the device.
    pub fn forces(&self) -> Result<Vec<DVec3>, GpuError> {
        let f: Vec<[f32; 4]> = self.read_split("frc")?;
        Ok(f.iter().take(self.n as usize).map(|a| DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64)).collect())
    }

    /// Asks for a neighbour-list build at the next step (tests of the history carry-over).
    pub fn request_rebuild(&mut self) -> Result<(), GpuError> {
        let mut c = self.ctrl()?;
        c[C_REBUILD] = 1;
        self.queue.write_buffer(&self.whole["ctrl"], 0, bytemuck::cast_slice(&c));
        Ok(())
    }
}
