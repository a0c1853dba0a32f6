//! The particle–wall stage: each wall pair's contacts into its slot (in parallel with
//! threads), then the slots applied in list order: the same sums whatever the number of
//! threads.

use glam::DVec3;

use crate::contact::contact_force;
use crate::material::PairTable;
use crate::neighbor::{WallPair, WallPairsMut, WallSlots};
use crate::parallel::Chunks;
use crate::particles::Particles;
use crate::wall::{Wall, WallContact};

use super::bodies::wall_input;
use super::pairs::Worst;
use super::scratch::WallScratch;

/// Wall pairs per piece of the threaded stage; fewer pairs than this run serially.
const CHUNK: usize = 256;

/// One wall contact's effect: the force and torque on the particle, and the torque the wall
/// feels about its centre of motion (it feels −`force`, and −`wall_torque`).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct WallEffect {
    force: DVec3,
    torque: DVec3,
    wall_torque: DVec3,
}

/// The contacts of one particle–wall pair: up to four (one per surface patch) in place.
#[derive(Debug, Clone, Default)]
pub(crate) struct WallOut {
    n: u8,
    c: [WallEffect; 4],
    /// Beyond four contacts (a sphere in a mesh crevice): rare, allocated only then.
    pub(super) extra: Vec<WallEffect>,
}

/// What the wall stage reads besides the particles and the wall pairs.
pub(super) struct WallSettings<'a> {
    pub walls: &'a [Wall],
    pub table: &'a PairTable,
    pub time: f64,
    /// The time step the histories advance by (0: evaluate without advancing).
    pub dt_hist: f64,
    pub update_history: bool,
}

/// Every wall contact's force and torque added to its particle and (with the opposite sign)
/// to its wall's totals `wall_force`, `wall_torque`, which start at zero. Returns the number of
/// contacts and the worst overlap.
pub(super) fn wall_forces(
    p: &mut Particles,
    pairs: WallPairsMut,
    s: &WallSettings,
    scratch: &mut WallScratch,
    (wall_force, wall_torque): (&mut [DVec3], &mut [DVec3]),
    pool: Option<&rayon::ThreadPool>,
) -> (usize, Worst) {
    wall_force.fill(DVec3::ZERO);
    wall_torque.fill(DVec3::ZERO);
    let WallPairsMut { pairs, mesh_cands, range } = pairs;
    // Every slot is overwritten below: resized only when the list changes length.
    scratch.out.resize(pairs.len(), WallOut::default());
    let pp = &*p;
    let eval = |wps: &mut [WallPair], outs: &mut [WallOut], buf: &mut Vec<WallContact>| {
        let mut worst = Worst::default();
        for (wp, o) in wps.iter_mut().zip(outs.iter_mut()) {
            wall_kernel(pp, s, wp, (mesh_cands, range), buf, &mut worst, o);
        }
        worst
    };
    let worst = match pool {
        Some(pool) if pairs.len() >= CHUNK => {
            // In runs of chunks per thread, each chunk's worst overlap into its own place,
            // merged in chunk order below (ties go to the first, as serially); each thread
            // with its own contact buffer. Kept between steps: nothing is allocated.
            scratch.worst.resize(pairs.len().div_ceil(CHUNK), Worst::default());
            scratch.contacts.at_least(pool.current_num_threads());
            let bufs = &scratch.contacts;
            let pieces =
                ((Chunks::new(pairs, CHUNK), Chunks::new(&mut scratch.out, CHUNK)), Chunks::new(&mut scratch.worst, 1));
            let work = |t: usize, _, ((wps, outs), w): ((&mut [_], &mut [_]), &mut [Worst])| {
                w[0] = eval(wps, outs, &mut bufs.lock(t));
            };
            crate::parallel::on_pieces(pool, &pieces, work, |(), ()| ());
            scratch.worst.iter().fold(Worst::default(), |a, &w| a.or_later(w))
        }
        _ => {
            scratch.contacts.at_least(1);
            eval(pairs, &mut scratch.out, scratch.contacts.get_mut(0))
        }
    };
    let mut contacts = 0;
    for (wp, o) in pairs.iter().zip(scratch.out.iter()) {
        contacts += apply_wall(p, wall_force, wall_torque, wp, o);
    }
    (contacts, worst)
}

/// Evaluates the contacts of wall pair `wp` into its slot `out` (written in place: a slot is
/// 320 bytes, most of them unused), and stores their histories in `wp` when the histories
/// advance; `mesh` gives the candidate triangles of mesh walls and the reach beyond contact.
#[inline]
fn wall_kernel(
    p: &Particles,
    s: &WallSettings,
    wp: &mut WallPair,
    (mesh_cands, range): (&[u32], f64),
    buf: &mut Vec<WallContact>,
    worst: &mut Worst,
    out: &mut WallOut,
) {
    let i = wp.particle as usize;
    let wall = &s.walls[wp.wall as usize];
    let time = s.time;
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
        if ratio > worst.ratio {
            *worst = Worst { ratio, particle: i };
        }
        let (c, ai) = wall_input(p, i, wc, wall.angular_velocity(), overlap);
        let cf = contact_force(s.table.wall(wp.wall as usize, p.material[i]), &c, &mut h, s.dt_hist);
        if cf.broken {
            continue;
        }
        slots.push(wc.normal, h);
        // The wall feels −F at the contact point and the opposite rolling torque.
        let e = WallEffect {
            force: cf.force,
            torque: cf.torque - ai * wc.normal.cross(cf.tangential),
            wall_torque: (wc.point - w_center).cross(cf.force) + cf.torque,
        };
        if (out.n as usize) < out.c.len() {
            out.c[out.n as usize] = e;
            out.n += 1;
        } else {
            out.extra.push(e);
        }
    }
    if s.update_history {
        wp.slots = slots;
    }
}

/// Adds one wall pair's contacts to its particle and its wall; returns how many there were.
#[inline]
fn apply_wall(
    p: &mut Particles,
    wall_force: &mut [DVec3],
    wall_torque: &mut [DVec3],
    wp: &WallPair,
    o: &WallOut,
) -> usize {
    let (i, w) = (wp.particle as usize, wp.wall as usize);
    for e in o.c[..o.n as usize].iter().chain(&o.extra) {
        p.force[i] += e.force;
        p.torque[i] += e.torque;
        wall_force[w] -= e.force;
        wall_torque[w] -= e.wall_torque;
    }
    o.n as usize + o.extra.len()
}
