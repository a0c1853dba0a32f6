//! The force stage of a step: gravity and the pair forces ([`super::pairs`]), then the wall
//! forces ([`super::walls`]).

use glam::DVec3;
use std::time::Duration;
use std::time::Instant;

use crate::error::Result;
use crate::parallel::Chunks;
use crate::wall::WallContact;

use super::lanes;
use super::pairs::pair_forces;
use super::pairs::FusedOpen;
use super::walls::apply_wall;
use super::walls::wall_kernel;
use super::walls::WallOut;
use super::Simulation;

impl Simulation {
    /// Zeroes forces, adds gravity, then every particle–particle and particle–wall contact.
    /// The summation order is fixed by the neighbour list, so results are deterministic.
    pub(super) fn compute_forces(&mut self, update_history: bool) -> Result<()> {
        self.compute_forces_then(update_history, false)
    }

    /// [`Simulation::compute_forces`]; with `open_next`, when no wall can touch a particle,
    /// the next step's opening pass (this step's deferred closing kick, the next half kick and
    /// drift) runs inside the force stage, block by block as each block's forces are final
    /// (the same arithmetic as [`Simulation::open_pass`], with the particles still in cache),
    /// and its outcome waits in `opened` for the next step.
    pub(super) fn compute_forces_then(&mut self, update_history: bool, open_next: bool) -> Result<()> {
        let t0 = Instant::now();
        let half_skin = 0.5 * self.neighbors.skin;
        let open = (open_next && self.neighbors.wall_pairs.is_empty()).then_some(FusedOpen {
            h: 0.5 * self.config.dt,
            dt: self.config.dt,
            lim2: half_skin * half_skin,
            rotate: self.config.orientation,
        });
        let dt_hist = if update_history { self.config.dt } else { 0.0 };
        let owned = self.owned_count();
        let table = self.table.as_ref().expect("table built before forces");
        let p = &mut self.particles;
        let g = self.config.gravity;
        let nl = &mut self.neighbors;
        // Blocks of particles in parallel (serially without threads: the same arithmetic in
        // the same order), see [`pair_forces`].
        // The fast path when every particle pair has the same plain law.
        let plain = if self.general_path { None } else { table.uniform_particle().and_then(lanes::Plain::of) };
        let (mut contacts, mut worst, opened) = pair_forces(
            p,
            owned,
            nl,
            table,
            plain,
            g,
            dt_hist,
            update_history,
            &mut self.pair_cross,
            &mut self.block_forces,
            &mut self.block_sched,
            open,
            self.pool.as_deref(),
        );
        let t1 = Instant::now();
        // The fused opening pass counts as integration.
        let t_open = opened.map_or(Duration::ZERO, |o| o.1);
        self.timers.pair_forces += t1 - t0 - t_open;
        self.timers.integrate += t_open;
        self.opened = opened.map(|o| o.0);
        self.pair_contact_count = contacts;
        for f in &mut self.wall_force {
            *f = DVec3::ZERO;
        }
        for t in &mut self.wall_torque {
            *t = DVec3::ZERO;
        }
        let time = self.time;
        let walls = &self.walls;
        let mesh_cands = &nl.mesh_cands;
        let range = nl.range;
        // Each wall pair's contacts into its slot (in parallel with threads), then the slots
        // applied in list order: the same sums whatever the number of threads.
        // Every slot is overwritten below: resized only when the list changes length.
        let out = &mut self.wall_out;
        out.resize(nl.wall_pairs.len(), WallOut::default());
        let pp = &*p;
        let eval = |wps: &mut [crate::neighbor::WallPair], outs: &mut [WallOut], buf: &mut Vec<WallContact>| {
            let mut worst = (0.0_f64, 0usize);
            for (wp, o) in wps.iter_mut().zip(outs.iter_mut()) {
                wall_kernel(pp, walls, table, wp, mesh_cands, range, time, buf, dt_hist, update_history, &mut worst, o);
            }
            worst
        };
        let mut merge = |w: (f64, usize)| {
            if w.0 > worst.0 {
                worst = w;
            }
        };
        match &self.pool {
            Some(pool) if nl.wall_pairs.len() >= 256 => {
                // In runs of chunks per thread, each chunk's worst overlap into its own place,
                // merged in chunk order below (ties go to the first, as serially); each thread
                // with its own contact buffer. Kept between steps: nothing is allocated.
                let worsts = &mut self.wall_worst;
                worsts.resize(nl.wall_pairs.len().div_ceil(256), (0.0, 0));
                self.wall_bufs.at_least(pool.current_num_threads());
                let bufs = &self.wall_bufs;
                let pieces = ((Chunks::new(&mut nl.wall_pairs, 256), Chunks::new(out, 256)), Chunks::new(worsts, 1));
                let work = |t: usize, _, ((wps, outs), w): ((&mut [_], &mut [_]), &mut [(f64, usize)])| {
                    w[0] = eval(wps, outs, &mut bufs.lock(t));
                };
                crate::parallel::on_pieces(pool, &pieces, work, |(), ()| ());
                self.wall_worst.iter().copied().for_each(&mut merge);
            }
            _ => {
                self.wall_bufs.at_least(1);
                merge(eval(&mut nl.wall_pairs, out, self.wall_bufs.get_mut(0)))
            }
        }
        for (wp, o) in nl.wall_pairs.iter().zip(self.wall_out.iter()) {
            contacts += apply_wall(p, &mut self.wall_force, &mut self.wall_torque, wp, o);
        }
        // Fixed particles were zeroed by the pair stage; walls never touch them (no wall pairs).
        self.timers.wall_forces += t1.elapsed();
        self.contact_count = contacts;
        self.max_overlap_ratio = worst.0;
        if worst.0 > self.config.max_overlap_fraction {
            let reason =
                format!("overlap reached {:.3} of its radius (limit {})", worst.0, self.config.max_overlap_fraction);
            return self.fail(worst.1, reason);
        }
        Ok(())
    }
}
