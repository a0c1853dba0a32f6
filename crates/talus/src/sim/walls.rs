//! The particle–wall stage: each wall pair's contacts into its slot, then the slots applied
//! in list order (the same sums whatever the number of threads).

use glam::DVec3;

use crate::contact::contact_force;
use crate::material::PairTable;
use crate::neighbor::WallSlots;
use crate::particles::Particles;
use crate::wall::Wall;
use crate::wall::WallContact;

use super::bodies::wall_input;

/// The contacts of one particle–wall pair: up to four (one per surface patch), each the force
/// on the particle, the torque on it, and the force and torque the wall feels.
#[derive(Debug, Clone, Default)]
pub(crate) struct WallOut {
    n: u8,
    c: [(DVec3, DVec3, DVec3); 4],
    /// Beyond four contacts (a sphere in a mesh crevice): rare, allocated only then.
    pub(super) extra: Vec<(DVec3, DVec3, DVec3)>,
}

/// Evaluates the contacts of wall pair `wp` into its slot `out` (written in place: a slot is
/// 320 bytes, most of them unused), and stores their histories in `wp` when `update_history`;
/// shared by the serial and threaded wall loops.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(super) fn wall_kernel(
    p: &Particles,
    walls: &[Wall],
    table: &PairTable,
    wp: &mut crate::neighbor::WallPair,
    mesh_cands: &[u32],
    range: f64,
    time: f64,
    buf: &mut Vec<WallContact>,
    dt_hist: f64,
    update_history: bool,
    worst: &mut (f64, usize),
    out: &mut WallOut,
) {
    let i = wp.particle as usize;
    let wall = &walls[wp.wall as usize];
    let w_center =
        if wall.motion.is_static() { wall.motion.center } else { wall.motion.center + wall.motion.shift(time) };
    buf.clear();
    let cands = &mesh_cands[wp.cands.0 as usize..wp.cands.1 as usize];
    wall.contacts(p.position[i], time, p.radius[i] + range, cands, buf);
    let mut slots = WallSlots::default();
    out.n = 0;
    out.extra.clear();
    for wc in buf.iter() {
        let overlap = p.radius[i] - wc.distance;
        let mut h = wp.slots.matching(wc.normal);
        if overlap <= 0.0 && !h.bonded {
            continue;
        }
        let ratio = overlap / p.radius[i];
        if ratio > worst.0 {
            *worst = (ratio, i);
        }
        let (c, ai) = wall_input(p, i, wc, wall.angular_velocity(), overlap);
        let cf = contact_force(table.wall(wp.wall as usize, p.material[i]), &c, &mut h, dt_hist);
        if cf.broken {
            continue;
        }
        slots.push(wc.normal, h);
        // The wall feels −F at the contact point and the opposite rolling torque.
        let e = (
            cf.force,
            cf.torque - ai * wc.normal.cross(cf.tangential),
            (wc.point - w_center).cross(cf.force) + cf.torque,
        );
        if (out.n as usize) < out.c.len() {
            out.c[out.n as usize] = e;
            out.n += 1;
        } else {
            out.extra.push(e);
        }
    }
    if update_history {
        wp.slots = slots;
    }
}

/// Adds one wall pair's contacts to its particle and its wall; returns how many there were.
#[inline]
pub(super) fn apply_wall(
    p: &mut Particles,
    wall_force: &mut [DVec3],
    wall_torque: &mut [DVec3],
    wp: &crate::neighbor::WallPair,
    o: &WallOut,
) -> usize {
    let (i, w) = (wp.particle as usize, wp.wall as usize);
    for &(f, t, wt) in o.c[..o.n as usize].iter().chain(&o.extra) {
        p.force[i] += f;
        p.torque[i] += t;
        wall_force[w] -= f;
        wall_torque[w] -= wt;
    }
    o.n as usize + o.extra.len()
}
