//! The host's walls as the kernels read them (`Wall` of `shaders/common.wgsl`): planes,
//! rectangles, surfaces of revolution and triangle meshes (their triangles in `meshes`), their
//! motions at the device clock's start, their rows of laws; a wall the device does not have
//! is refused naming it.

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use talus::backend::DeviceSetup;
use talus::WallShape;

use crate::grid::Grid;
use crate::meshes::{DeviceMeshes, MeshPlace};
use crate::state::f3;
use crate::GpuError;

/// One wall as the kernels hold it; the parts of its motion that depend on time are set for
/// the device clock's start ([`WallG::at`]).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
pub(crate) struct WallG {
    kind: u32,
    inside: u32,
    until: f32,
    row: u32,
    mc: [i32; 3],
    /// 1: the wall's rotation moves its shape (positions go into its body frame).
    turn: u32,
    a: [f32; 3],
    /// The rotation's angle |ω| t at the device clock's start, reduced to [0, 4π).
    spin0: f32,
    nrm: [f32; 3],
    /// A mesh's first bucket of the mesh hash.
    bucket0: u32,
    r0: f32,
    h0: f32,
    r1: f32,
    h1: f32,
    vel: [f32; 3],
    amp: f32,
    dir: [f32; 3],
    omega_t: f32,
    omega: [f32; 3],
    phase0: f32,
    center: [f32; 3],
    /// A mesh's buckets less one (a power of two less one).
    mask: u32,
    s0: [f32; 3],
    pad5: u32,
    belt: [f32; 3],
    pad6: u32,
    u: [f32; 3],
    pad7: u32,
}

impl WallG {
    /// Sets the parts of the motion that depend on the host's time `t` (f64): the device
    /// then counts time from `t`.
    pub(crate) fn at(mut self, w: &talus::Wall, t: f64) -> WallG {
        let m = &w.motion;
        let omega = 2.0 * std::f64::consts::PI * m.frequency;
        self.phase0 = (omega * t).rem_euclid(2.0 * std::f64::consts::PI) as f32;
        self.spin0 = (m.angular_velocity.length() * t).rem_euclid(4.0 * std::f64::consts::PI) as f32;
        // A servo wall (otherwise still) moves along its normal at its servo's speed, which
        // the kernel `servo_steer` sets at every step.
        let servo_velocity = w.servo.as_ref().zip(w.flat_normal()).map_or(DVec3::ZERO, |(s, n)| s.speed * n);
        self.s0 = f3(m.velocity * t + w.servo_shift(t));
        self.vel = f3(m.velocity + servo_velocity);
        self.until = w.until.map_or(f32::MAX, |u| (u - t) as f32);
        self
    }
}

impl WallG {
    /// How far it has moved along its normal by `t` (s since the device clock's start): a
    /// servo wall's offset.
    pub(crate) fn offset_along_normal(&self, t: f32) -> f64 {
        let n = glam::Vec3::from(self.nrm);
        n.dot(glam::Vec3::from(self.s0) + glam::Vec3::from(self.vel) * t) as f64
    }
}

/// Wall `k` (its laws from row `row` on), its reference point in `grid`'s cells.
fn wall(w: &talus::Wall, k: usize, row: u32, grid: &Grid) -> Result<WallG, GpuError> {
    let what = |s: &str| GpuError::Unsupported(format!("{s} (wall {k})"));
    let m = &w.motion;
    let mut u = DVec3::ZERO;
    let (kind, reference, nrm, dims, inside) = match &w.shape {
        WallShape::Plane { point, normal } => (0u32, *point, *normal, [0.0; 4], false),
        WallShape::Revolution { base, axis, r0, h0, r1, h1, inside } => {
            (1, *base, *axis, [*r0, *h0, *r1, *h1], *inside)
        }
        WallShape::Rect { center, normal, u: side, half } => {
            u = *side;
            (2, *center, *normal, [half[0], half[1], 0.0, 0.0], false)
        }
        WallShape::Mesh(mesh) => {
            // A mesh's `nrm` is its bounding box's half-extent about the reference point, so
            // that a sphere far from it looks into no bucket.
            let (reference, half) = crate::meshes::bounds_of(mesh);
            (3, reference, half, [0.0; 4], false)
        }
    };
    let mut turn = false;
    if m.angular_velocity != DVec3::ZERO {
        // A rotation that leaves the shape in place (a plane about its normal, a surface of
        // revolution about its own axis) moves only its surface; any other turns the shape,
        // and the kernels then take each position into the wall's body frame.
        let w_dir = m.angular_velocity.normalize();
        let on_axis = kind < 2
            && w_dir.cross(nrm).length() < 1e-9
            && (kind == 0 || (m.center - reference).cross(nrm).length() < 1e-9);
        turn = !on_axis;
        if w.conveyor != DVec3::ZERO {
            return Err(what("a conveyor surface on a rotating wall"));
        }
    }
    // The reference point in grid terms: cell mc and offset a, so that a particle's position
    // relative to it is (c − mc) h + (o − a) without large f32 numbers.
    let (mc, a) = grid.split(reference);
    let big = |x: f64| if x.is_finite() { x as f32 } else { x.signum() as f32 * f32::MAX };
    Ok(WallG {
        kind,
        turn: turn as u32,
        inside: inside as u32,
        until: f32::MAX,
        row,
        mc,
        a,
        nrm: f3(nrm),
        r0: dims[0] as f32,
        h0: big(dims[1]),
        r1: dims[2] as f32,
        h1: big(dims[3]),
        vel: f3(m.velocity),
        amp: m.amplitude as f32,
        dir: f3(m.direction),
        omega_t: (2.0 * std::f64::consts::PI * m.frequency) as f32,
        omega: f3(m.angular_velocity),
        center: f3(m.center - reference),
        // A translating wall does not turn: its conveyor's velocity is the same in space.
        belt: f3(w.conveyor),
        u: f3(u),
        ..Default::default()
    })
}

/// The meshes of `setup`'s walls in device memory, and where each mesh wall (by index) lies in
/// them.
pub(crate) fn meshes_of(setup: &DeviceSetup, grid: &Grid) -> (DeviceMeshes, Vec<(usize, MeshPlace)>) {
    let mut meshes = DeviceMeshes::default();
    let reach = setup.max_radius + setup.range;
    let mut places = Vec::new();
    for (k, w) in setup.walls.iter().enumerate() {
        if let WallShape::Mesh(mesh) = &w.shape {
            places.push((k, meshes.add(mesh, grid, reach)));
        }
    }
    (meshes, places)
}

impl WallG {
    /// Points a mesh wall at its buckets, its hash grid's cell in `r0`.
    pub(crate) fn place_mesh(&mut self, place: &MeshPlace) {
        self.r0 = place.cell as f32;
        self.bucket0 = place.first_bucket;
        self.mask = place.mask;
    }
}

/// The walls as the device holds them (each pointing at its row of laws), at most 255.
pub(crate) fn walls_of(setup: &DeviceSetup, grid: &Grid) -> Result<Vec<WallG>, GpuError> {
    let nm = setup.materials;
    let walls: Vec<WallG> = setup
        .walls
        .iter()
        .enumerate()
        .map(|(k, w)| wall(w, k, (nm * nm + k * nm) as u32, grid))
        .collect::<Result<_, _>>()?;
    if walls.len() > 255 {
        return Err(GpuError::Unsupported("more than 255 walls".into()));
    }
    Ok(walls)
}
