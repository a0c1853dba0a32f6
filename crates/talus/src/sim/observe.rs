//! What a simulation reports about itself: energies, momenta, the current contacts, where
//! the time went and the memory its arrays hold.

use glam::DVec3;
use std::time::Duration;

use crate::contact::elastic_energy;
use crate::contact::History;
use crate::contact::RollingModel;
use crate::contact::{contact_force, ContactForce};
use crate::wall::WallContact;

use super::bodies::pair_input;
use super::bodies::wall_input;
use super::Simulation;

/// The other side of a contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// A particle, by stable id.
    Particle(u64),
    /// A wall, by index.
    Wall(usize),
}

/// One contact as seen now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactInfo {
    /// Stable id of the first particle.
    pub a: u64,
    /// The other body.
    pub b: Body,
    /// Contact point (m), midway through the overlap.
    pub point: DVec3,
    /// Unit normal from `b` to `a`.
    pub normal: DVec3,
    /// Overlap δ (m).
    pub overlap: f64,
    /// Normal force on `a` (N, positive repulsive).
    pub normal_force: f64,
    /// Tangential force on `a` (N).
    pub tangential_force: DVec3,
}

/// A particle–particle contact as [`Simulation::for_each_pair_contact`] finds it: particles
/// i and j (indices), xᵢ − xⱼ (minimum image), the unit normal from j to i, the overlap, the
/// lever arm from i to the contact point, and the force on i.
pub(super) struct PairContact {
    pub i: usize,
    pub j: usize,
    pub separation: DVec3,
    pub normal: DVec3,
    pub overlap: f64,
    pub lever: f64,
    pub force: ContactForce,
}

/// Wall-clock time spent in each stage of the step since the simulation was built.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimers {
    /// Neighbour-list builds.
    pub neighbor: Duration,
    /// Particle–particle forces.
    pub pair_forces: Duration,
    /// Particle–wall forces.
    pub wall_forces: Duration,
    /// Kicks and drifts.
    pub integrate: Duration,
}

/// Heap memory held by a simulation's arrays (bytes, by capacity), by part; see
/// [`Simulation::memory`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MemoryUse {
    /// The particle arrays.
    pub particles: usize,
    /// The neighbour list: offsets, partners, reference positions, the cell grid.
    pub neighbor_list: usize,
    /// Contact history of the listed pairs.
    pub pair_history: usize,
    /// Particle–wall pairs with their histories, and the wall stage's results.
    pub walls: usize,
    /// Scratch of the force stage (contributions that cross force blocks).
    pub scratch: usize,
    /// The clumps: bodies with their members lists, and templates.
    pub clumps: usize,
}

impl MemoryUse {
    /// Everything.
    pub fn total(&self) -> usize {
        self.particles + self.neighbor_list + self.pair_history + self.walls + self.scratch + self.clumps
    }
}

impl Simulation {
    /// Heap memory held by the particle, neighbour, history and scratch arrays (capacities, not
    /// the process's resident size, which adds the allocator's own and the program's).
    pub fn memory(&self) -> MemoryUse {
        let nl = &self.neighbors;
        MemoryUse {
            particles: self.particles.heap_bytes(),
            neighbor_list: nl.list_bytes(),
            pair_history: nl.history_bytes(),
            walls: nl.wall_pair_bytes() + self.scratch.walls.bytes(),
            scratch: self.scratch.pairs.bytes(),
            clumps: self.clumps.heap_bytes(),
        }
    }

    /// Translational and rotational kinetic energy (J).
    pub fn kinetic_energy(&self) -> (f64, f64) {
        let p = &self.particles;
        let mut t = 0.0;
        let mut r = 0.0;
        for i in self.free_spheres() {
            t += 0.5 * p.mass[i] * p.velocity[i].length_squared();
            r += 0.5 * p.omega[i].length_squared() / p.inv_inertia[i];
        }
        let (tc, rc) = self.clumps.kinetic_energy();
        (t + tc, r + rc)
    }

    /// The owned particles that are no clump's members (a clump counts as its body).
    fn free_spheres(&self) -> impl Iterator<Item = usize> + '_ {
        let p = &self.particles;
        (0..self.owned_count()).filter(move |&i| p.body_of(i).is_none())
    }

    /// Gravitational potential energy −Σ m g·x (J), zero at the origin.
    pub fn gravitational_energy(&self) -> f64 {
        let p = &self.particles;
        let spheres: f64 = self
            .free_spheres()
            .filter(|&i| !p.fixed[i])
            .map(|i| -p.mass[i] * self.config.gravity.dot(p.position[i]))
            .sum();
        spheres + self.clumps.gravitational_energy(self.config.gravity)
    }

    /// Linear momentum Σ m v (kg m/s).
    pub fn momentum(&self) -> DVec3 {
        let p = &self.particles;
        self.free_spheres().map(|i| p.mass[i] * p.velocity[i]).sum::<DVec3>() + self.clumps.momentum()
    }

    /// Angular momentum about the origin Σ (x × m v + I ω) (kg m²/s).
    pub fn angular_momentum(&self) -> DVec3 {
        let p = &self.particles;
        let spheres: DVec3 = self
            .free_spheres()
            .map(|i| p.mass[i] * p.position[i].cross(p.velocity[i]) + p.omega[i] / p.inv_inertia[i])
            .sum();
        spheres + self.clumps.angular_momentum()
    }

    /// Elastic energy stored in all contacts (normal and tangential springs, J).
    pub fn elastic_energy(&self) -> f64 {
        let Some(table) = self.table.as_ref() else {
            return 0.0;
        };
        if !self.phase.is_set_up() {
            return 0.0;
        }
        let (p, nl) = (&self.particles, &self.neighbors);
        let image = nl.periodic().at(self.time);
        let mut e = 0.0;
        for i in 0..p.len() {
            for (k, j) in nl.pairs_of(i) {
                let (ri, rj) = (p.radius[i], p.radius[j]);
                let overlap = ri + rj - image.of(p.position[i] - p.position[j]).length();
                let props = table.particle(p.material[i], p.material[j]);
                e += elastic_energy(props, overlap, ri * rj / (ri + rj), &nl.history(k));
            }
        }
        self.for_each_wall_contact(|i, w, wc, h| {
            let props = table.wall(w, p.material[i]);
            e += elastic_energy(props, p.radius[i] - wc.distance, p.radius[i], h);
        });
        e
    }

    /// Every current contact with its force, evaluated from the present state (positions,
    /// full-step velocities and stored history; the history is not advanced).
    pub fn contacts(&self) -> Vec<ContactInfo> {
        let mut out = Vec::new();
        let Some(table) = self.table.as_ref() else {
            return out;
        };
        if !self.phase.is_set_up() {
            return out;
        }
        let p = &self.particles;
        self.for_each_pair_contact(|pc| {
            out.push(ContactInfo {
                a: p.id[pc.i],
                b: Body::Particle(p.id[pc.j]),
                point: p.position[pc.i] - pc.lever * pc.normal,
                normal: pc.normal,
                overlap: pc.overlap,
                normal_force: pc.force.normal,
                tangential_force: pc.force.tangential,
            })
        });
        self.for_each_wall_contact(|i, w, wc, h| {
            let overlap = p.radius[i] - wc.distance;
            let (c, ai) = wall_input(p, i, wc, self.walls[w].angular_velocity(), overlap);
            let mut h = *h;
            let cf = contact_force(table.wall(w, p.material[i]), &c, &mut h, 0.0);
            if !cf.broken {
                out.push(ContactInfo {
                    a: p.id[i],
                    b: Body::Wall(w),
                    point: p.position[i] - ai * wc.normal,
                    normal: wc.normal,
                    overlap,
                    normal_force: cf.normal,
                    tangential_force: cf.tangential,
                });
            }
        });
        out
    }

    /// Calls `f` for every current particle–particle contact (touching, or bonded across a
    /// gap, and not broken), evaluated from the present state with its stored history; nothing
    /// is advanced. The simulation is set up.
    pub(super) fn for_each_pair_contact(&self, mut f: impl FnMut(PairContact)) {
        let Some(table) = self.table.as_ref() else {
            return;
        };
        let (p, nl) = (&self.particles, &self.neighbors);
        let image = nl.periodic().at(self.time);
        for i in 0..p.len() {
            for (k, j) in nl.pairs_of(i) {
                let (d, w) = image.of_moving(p.position[i] - p.position[j]);
                let dist = d.length();
                let overlap = p.radius[i] + p.radius[j] - dist;
                if overlap <= 0.0 && !nl.is_bonded(k) {
                    continue;
                }
                let n = if dist > 0.0 { d / dist } else { DVec3::X };
                let props = table.particle(p.material[i], p.material[j]);
                let (c, ai, _) = pair_input(p, i, j, n, overlap, props.law.rolling != RollingModel::None, w);
                let mut h = nl.history(k);
                let cf = contact_force(props, &c, &mut h, 0.0);
                if !cf.broken {
                    f(PairContact { i, j, separation: d, normal: n, overlap, lever: ai, force: cf });
                }
            }
        }
    }

    /// Calls `f(particle index, wall index, contact, history)` for every current wall contact
    /// (touching, or bonded across a gap), with its stored history; nothing is advanced.
    pub(super) fn for_each_wall_contact(&self, mut f: impl FnMut(usize, usize, &WallContact, &History)) {
        let (p, nl) = (&self.particles, &self.neighbors);
        let mut buf = Vec::new();
        for wp in nl.wall_pairs() {
            let i = wp.particle as usize;
            let w = wp.wall as usize;
            buf.clear();
            let cands = nl.mesh_candidates(wp);
            self.walls[w].contacts(p.position[i], self.time, p.radius[i] + nl.range(), cands, &mut buf);
            for wc in &buf {
                let h = wp.slots.matching(wc.normal);
                if p.radius[i] - wc.distance > 0.0 || h.bonded {
                    f(i, w, wc, &h);
                }
            }
        }
    }

    /// Number of particle pairs in the neighbour list (within contact range plus the skin).
    pub fn listed_pair_count(&self) -> usize {
        self.neighbors.pair_count()
    }

    /// Number of particle–particle contacts at the last force evaluation.
    pub fn pair_contact_count(&self) -> usize {
        self.last.pair_contacts
    }

    /// Mean coordination number: particle–particle contacts per free particle, 2C/N.
    pub fn coordination_number(&self) -> f64 {
        let free = self.particles.fixed[..self.owned_count()].iter().filter(|f| !**f).count();
        if free == 0 {
            0.0
        } else {
            2.0 * self.last.pair_contacts as f64 / free as f64
        }
    }

    /// Largest overlap divided by the smaller radius at the last force evaluation.
    pub fn max_overlap_ratio(&self) -> f64 {
        self.last.max_overlap_ratio
    }

    /// Time spent per stage.
    pub fn timers(&self) -> &StageTimers {
        &self.timers
    }

    /// Number of contacts (particle–particle and particle–wall) at the last force evaluation.
    pub fn contact_count(&self) -> usize {
        self.last.contacts
    }

    /// Force exerted by the particles on each wall at the last force evaluation (N).
    pub fn wall_forces(&self) -> &[DVec3] {
        &self.last.wall_force
    }

    /// Torque exerted by the particles on each wall about its centre of motion at the last
    /// force evaluation (N m).
    pub fn wall_torques(&self) -> &[DVec3] {
        &self.last.wall_torque
    }
}
