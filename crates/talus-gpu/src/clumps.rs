//! Rigid clumps on the device: their bodies and members as the kernels `clump_open` and
//! `clump_close` read them (`shaders/kernels.wgsl`), packed from the host's state and back.
//! Each clump is integrated by one thread, which alone writes its members: the same bits run
//! to run. Members are particles of the device like spheres; each carries its clump's index
//! (`Body::clump`) and mass, and the neighbour build never lists two members of one clump.

use bytemuck::{Pod, Zeroable};
use glam::DQuat;
use std::collections::HashMap;
use talus::backend::DeviceSetup;
use talus::checkpoint::SavedBody;

use crate::grid::Grid;
use crate::state::{d3, f3, wrapped};

/// A clump as the kernels hold it (`CBody` of common.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
pub(crate) struct CBody {
    c: [i32; 3],
    nm: u32,
    o: [f32; 3],
    m: f32,
    v: [f32; 3],
    first: u32,
    q: [f32; 4],
    l: [f32; 3],
    pad0: u32,
    inertia: [f32; 3],
    pad1: u32,
    f: [f32; 3],
    pad2: u32,
    t: [f32; 3],
    pad3: u32,
}

/// A member as the kernels hold it (`CMem`): its centre in the body frame and its index.
const _: () = assert!(
    std::mem::size_of::<CBody>() as u64 == crate::CLUMP_BYTES.0
        && std::mem::size_of::<CMem>() as u64 == crate::CLUMP_BYTES.1
);

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
pub(crate) struct CMem {
    arm: [f32; 3],
    i: u32,
}

/// The clumps of a state packed for the device, and what each member particle carries.
pub(crate) struct PackedClumps {
    pub bodies: Vec<CBody>,
    pub members: Vec<CMem>,
    /// Member id → (1 + its clump's index, the clump's mass).
    pub member_of: HashMap<u64, (u32, f64)>,
}

/// Packs `bodies` (their members found among the particles of ids `ids`, by id).
pub(crate) fn pack(setup: &DeviceSetup, grid: &Grid, bodies: &[SavedBody], ids: &[u64]) -> PackedClumps {
    let index: HashMap<u64, u32> = ids.iter().enumerate().map(|(i, &id)| (id, i as u32)).collect();
    let mut out = PackedClumps { bodies: Vec::new(), members: Vec::new(), member_of: HashMap::new() };
    for (k, b) in bodies.iter().enumerate() {
        let (c, o) = grid.split(wrapped(setup, b.x));
        let centres = &setup.clump_templates[b.template as usize];
        out.bodies.push(CBody {
            c,
            nm: b.members.len() as u32,
            o,
            m: b.mass as f32,
            v: f3(b.v),
            first: out.members.len() as u32,
            q: b.q.to_array().map(|x| x as f32),
            l: f3(b.momentum),
            inertia: f3(b.inertia),
            f: f3(b.force),
            t: f3(b.torque),
            ..Default::default()
        });
        for (id, centre) in b.members.iter().zip(centres) {
            out.members.push(CMem { arm: f3(b.scale * *centre), i: index[id] });
            out.member_of.insert(*id, (k as u32 + 1, b.mass));
        }
    }
    out
}

/// The device's clumps as the host's bodies: `host` gives what the device does not change
/// (template, scale, mass, moments, members, images), the device the motion and the forces.
/// The orientation is renormalised in f64.
pub(crate) fn unpack(grid: &Grid, device: &[CBody], host: &[SavedBody]) -> Vec<SavedBody> {
    device
        .iter()
        .zip(host)
        .map(|(d, h)| SavedBody {
            x: grid.join(d.c, d.o),
            v: d3(d.v),
            q: DQuat::from_array(d.q.map(|x| x as f64)).normalize(),
            momentum: d3(d.l),
            force: d3(d.f),
            torque: d3(d.t),
            ..h.clone()
        })
        .collect()
}

/// Translational and rotational kinetic energy of the device's clumps (J), in f64.
pub(crate) fn kinetic_energy(device: &[CBody]) -> (f64, f64) {
    let t = device.iter().map(|b| 0.5 * b.m as f64 * d3(b.v).length_squared()).sum();
    let r = device.iter().map(|b| 0.5 * (d3(b.l) * d3(b.l) / d3(b.inertia)).element_sum()).sum();
    (t, r)
}
