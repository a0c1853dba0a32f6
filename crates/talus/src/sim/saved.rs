//! The persistent state of a simulation as a checkpoint holds it, and its restoration.

use crate::checkpoint::{
    self, CheckpointError, CheckpointError::Mismatch, Provenance, Saved, SavedBody, SavedShearBox,
};
use crate::clump::{ClumpBody, ClumpTemplate, Rotor};
use crate::neighbor::Schedule;
use crate::particles::Particles;

use super::phase::Phase;
use super::Simulation;

impl Simulation {
    /// The persistent state, for a checkpoint.
    pub(crate) fn saved_state(&self) -> Saved {
        let p = &self.particles;
        let set_up = self.phase.is_set_up();
        // The list holds the histories whenever it was built, also when particles were
        // appended since (a pour's last batch): a state saved then keeps them, as the
        // uninterrupted run does. The schedule is saved only when set up (otherwise the next
        // step sets up and rebuilds anyway).
        let x_ref = self.neighbors.reference_positions();
        let built = set_up || !x_ref.is_empty();
        let (pair_hist, wall_hist) = if built { self.neighbors.histories(p) } else { (Vec::new(), Vec::new()) };
        Saved {
            time: self.time,
            step: self.step,
            next_id: self.next_id,
            lost: self.removal.by_face,
            rebuilds: self.neighbors.rebuilds(),
            dt: self.config.dt,
            gravity: self.config.gravity,
            particles: (0..self.owned_count()).map(|i| self.particle_state(i)).collect(),
            skin: self.neighbors.skin(),
            t_build: self.neighbors.build_time(),
            x_ref: if set_up { x_ref[..self.owned_count()].to_vec() } else { Vec::new() },
            pair_hist,
            wall_hist,
            pours: self.pours.iter().map(|q| (q.inserted, q.deferred, q.next_batch, q.batches)).collect(),
            outlets: self.removal.by_outlet.clone(),
            n_walls: self.walls.len(),
            n_materials: self.materials.len(),
            n_templates: self.clumps.templates.len(),
            bodies: self.clumps.bodies.iter().map(|b| saved_body(b, p)).collect(),
            templates: self.clumps.templates.clone(),
            material_names: self.materials.iter().map(|m| m.name.clone()).collect(),
            wall_prints: self.walls.iter().map(|w| w.fingerprint()).collect(),
            wall_servos: (self.walls.iter().enumerate())
                .filter_map(|(k, w)| w.servo.as_ref().map(|s| (k as u32, [s.offset, s.speed, s.since, s.load])))
                .collect(),
            shear_box: self.saved_shear_box(),
            external: match p.external() {
                Some((f, t)) => f.iter().zip(t).take(self.owned_count()).map(|(f, t)| (*f, *t)).collect(),
                None => Vec::new(),
            },
        }
    }

    /// Applies a decoded checkpoint (see [`Simulation::restore`]).
    pub(crate) fn apply_saved(&mut self, s: Saved) -> Result<(), CheckpointError> {
        // A whole-system state: no ghosts, stepped as a serial simulation again.
        (self.share.ghosts, self.share.partitioned) = (0, false);
        self.neighbors.set_owned(None);
        self.inherited = None;
        self.check_fits(&s)?;
        let mut particles = self.particles_of(&s)?;
        let bodies = bodies_of(&s.bodies, &self.clumps.templates, &mut particles)?;
        self.ensure_table().map_err(|e| Mismatch(e.to_string()))?;
        self.restore_servos(&s.wall_servos)?;
        self.check_shear_box(s.shear_box.as_ref())?;
        self.particles = particles;
        self.clumps.bodies = bodies;
        self.config.dt = s.dt;
        self.config.gravity = s.gravity;
        self.time = s.time;
        self.step = s.step;
        self.next_id = s.next_id;
        self.removal.by_face = s.lost;
        self.removal.by_outlet = s.outlets;
        for (pour, (inserted, deferred, next, batches)) in self.pours.iter_mut().zip(s.pours) {
            pour.inserted = inserted;
            pour.deferred = deferred;
            pour.next_batch = next;
            pour.batches = batches;
        }
        let r_max = self.pours.iter().map(|p| p.sizes.max_radius()).fold(self.particles.max_radius(), f64::max);
        let table = self.table.as_ref().expect("table built");
        let (range, full_history) = (table.max_reach(r_max), table.needs_full_history());
        let periodic = self.periodic_box(r_max, s.skin, range).map_err(|e| Mismatch(e.to_string()))?;
        self.neighbors.configure(s.skin, range, periodic, full_history);
        // Saved set up (with the schedule of its last build), or saved where the next step
        // sets up first (a pour had just added particles): restored the same.
        let set_up = !s.x_ref.is_empty() || self.particles.is_empty();
        self.restore_shear_box(s.shear_box);
        let schedule = Schedule {
            skin: s.skin,
            time: s.time,
            t_build: s.t_build,
            x_ref: s.x_ref,
            rebuilds: s.rebuilds,
            slide_mark: s.shear_box.map(|b| b.mark),
        };
        self.neighbors.restore(&self.particles, &self.walls, schedule, (s.pair_hist, s.wall_hist));
        self.phase = if set_up { Phase::Ready } else { Phase::Stale };
        self.failed = None;
        Ok(())
    }

    /// A sheared box's state for a checkpoint; `None` without shear.
    fn saved_shear_box(&self) -> Option<SavedShearBox> {
        let per = self.neighbors.periodic();
        let s = per.shear?;
        Some(SavedShearBox {
            length: per.len[s.gradient],
            motion: per.motion,
            mark: self.neighbors.slide_mark(),
            servo: self.box_servo.as_ref().map(|s| [s.offset, s.speed, s.since, s.load]),
        })
    }

    /// Refuses a sheared box's state that does not fit this simulation: sheared or not, with
    /// a pressure servo or not.
    fn check_shear_box(&self, saved: Option<&SavedShearBox>) -> Result<(), CheckpointError> {
        let fits = |what: &str, saved: bool, here: bool| match (saved, here) {
            (true, false) => Err(Mismatch(format!("it has {what}, this simulation has none"))),
            (false, true) => Err(Mismatch(format!("it has no {what}, this simulation has one"))),
            _ => Ok(()),
        };
        fits("Lees-Edwards shear", saved.is_some(), self.config.shear.is_some())?;
        fits("shear pressure servo", saved.is_some_and(|b| b.servo.is_some()), self.box_servo.is_some())
    }

    /// Puts a sheared box back as it was saved (checked): its images, its length, its servo.
    fn restore_shear_box(&mut self, saved: Option<SavedShearBox>) {
        let Some(b) = saved else { return };
        self.neighbors.restore_box(b.length, b.motion);
        if let (Some([offset, speed, since, load]), Some(servo)) = (b.servo, self.box_servo.as_mut()) {
            (servo.offset, servo.speed, servo.since, servo.load) = (offset, speed, since, load);
        }
    }

    /// Refuses a state saved from a simulation built otherwise, or one whose settings or
    /// neighbour schedule no simulation can have.
    fn check_fits(&self, s: &Saved) -> Result<(), CheckpointError> {
        let counts = [
            ("materials", s.n_materials, self.materials.len()),
            ("walls", s.n_walls, self.walls.len()),
            ("pours", s.pours.len(), self.pours.len()),
            ("outlets", s.outlets.len(), self.removal.outlets.len()),
            ("clump templates", s.n_templates, self.clumps.templates.len()),
        ];
        for (what, a, b) in counts {
            if a != b {
                return Err(Mismatch(format!("it has {a} {what}, this simulation {b}")));
            }
        }
        if !(s.dt.is_finite() && s.dt > 0.0 && s.gravity.is_finite() && s.skin.is_finite() && s.skin >= 0.0) {
            return Err(Mismatch("its time step, gravity or skin is not valid".into()));
        }
        if (!s.x_ref.is_empty() && s.x_ref.len() != s.particles.len())
            || !s.x_ref.iter().all(|x| x.is_finite())
            || !(s.time.is_finite() && s.t_build.is_finite())
        {
            return Err(Mismatch("its neighbour schedule does not match its particles".into()));
        }
        Ok(())
    }

    /// Puts each saved servo state on its wall, which must have a servo (and every servo
    /// wall must have a saved state).
    fn restore_servos(&mut self, saved: &[(u32, [f64; 4])]) -> Result<(), CheckpointError> {
        let servos = self.walls.iter().filter(|w| w.servo.is_some()).count();
        if saved.len() != servos {
            return Err(Mismatch(format!("it has {} servo walls, this simulation {servos}", saved.len())));
        }
        for (w, [offset, speed, since, load]) in saved {
            let Some(servo) = self.walls.get_mut(*w as usize).and_then(|w| w.servo.as_mut()) else {
                return Err(Mismatch(format!("its wall {w} has a servo, this simulation's has none")));
            };
            (servo.offset, servo.speed, servo.since, servo.load) = (*offset, *speed, *since, *load);
        }
        Ok(())
    }

    /// The saved particles, checked (finite state, a known material, a positive radius).
    fn particles_of(&self, s: &Saved) -> Result<Particles, CheckpointError> {
        let mut parts = Particles::default();
        for q in &s.particles {
            let m = q.material as usize;
            let finite = q.x.is_finite()
                && q.v.is_finite()
                && q.w.is_finite()
                && q.f.is_finite()
                && q.t.is_finite()
                && q.q.is_finite();
            if !finite {
                return Err(Mismatch(format!("particle {} has a non-finite state", q.id)));
            }
            if m >= self.materials.len() || !(q.r.is_finite() && q.r > 0.0) {
                return Err(Mismatch(format!("particle {} has an unknown material or a bad radius", q.id)));
            }
            parts.push(q.id, q.x, q.v, q.w, q.r, self.materials[m].density, q.material, q.fixed);
            let i = parts.len() - 1;
            parts.orientation[i] = q.q;
            parts.force[i] = q.f;
            parts.torque[i] = q.t;
        }
        if !s.external.is_empty() {
            (parts.external_force, parts.external_torque) = s.external.iter().copied().unzip();
        }
        Ok(parts)
    }
}

/// A clump as a checkpoint holds it, its members by id.
pub(super) fn saved_body(b: &ClumpBody, p: &Particles) -> SavedBody {
    to_saved(b, b.members.iter().map(|&i| p.id[i as usize]).collect())
}

/// Clump `b` as a checkpoint holds it, its members the particles of ids `members`.
pub(super) fn to_saved(b: &ClumpBody, members: Vec<u64>) -> SavedBody {
    SavedBody {
        template: b.template,
        scale: b.scale,
        x: b.position,
        v: b.velocity,
        q: b.rotor.orientation,
        momentum: b.rotor.momentum,
        inertia: b.rotor.inertia,
        mass: b.mass,
        force: b.force,
        torque: b.torque,
        members,
        images: b.images.clone(),
    }
}

/// The saved clumps of `templates`, their members found among `parts` by id and made
/// members again.
fn bodies_of(
    saved: &[SavedBody],
    templates: &[ClumpTemplate],
    parts: &mut Particles,
) -> Result<Vec<ClumpBody>, CheckpointError> {
    let index: IdIndex = parts.id.iter().enumerate().map(|(i, &id)| (id, i as u32)).collect();
    saved.iter().enumerate().map(|(k, b)| body_of(b, k, templates, parts, &index)).collect()
}

/// Particle indices by stable id.
pub(super) type IdIndex = rustc_hash::FxHashMap<u64, u32>;

/// The saved clump `b`, body `k` of the simulation: its members found among `parts` by id
/// (`index`) and made members of it.
pub(super) fn body_of(
    b: &SavedBody,
    k: usize,
    templates: &[ClumpTemplate],
    parts: &mut Particles,
    index: &IdIndex,
) -> Result<ClumpBody, CheckpointError> {
    let members = b
        .members
        .iter()
        .map(|id| index.get(id).copied().ok_or_else(|| Mismatch(format!("clump {k} has no member {id}"))))
        .collect::<Result<Vec<u32>, _>>()?;
    let Some(template) = templates.get(b.template as usize) else {
        return Err(Mismatch(format!("clump {k} has no template {}", b.template)));
    };
    if members.len() != template.components.len() || b.images.len() != members.len() {
        return Err(Mismatch(format!("clump {k} has {} members, its template other spheres", members.len())));
    }
    for &i in &members {
        parts.set_member(i as usize, k as u32, b.mass);
    }
    let rotor = Rotor { orientation: b.q, momentum: b.momentum, inertia: b.inertia };
    Ok(ClumpBody {
        template: b.template,
        scale: b.scale,
        position: b.x,
        velocity: b.v,
        rotor,
        mass: b.mass,
        force: b.force,
        torque: b.torque,
        images: b.images.clone(),
        members,
    })
}

impl Simulation {
    /// The complete persistent state as checkpoint bytes, written for the inputs `provenance`
    /// (what built the simulation: the CLI lists the scenario text and the files it reads).
    pub fn checkpoint(&self, provenance: &Provenance) -> Vec<u8> {
        checkpoint::encode(&self.saved_state(), provenance)
    }

    /// Replaces the state of this simulation, built the same way as the one that wrote the
    /// checkpoint (same materials, walls, pours, outlets and settings), by the checkpoint's.
    pub fn restore(&mut self, bytes: &[u8], provenance: &Provenance) -> Result<(), CheckpointError> {
        let saved = checkpoint::decode(bytes, provenance)?;
        self.apply_saved(saved)
    }

    /// The persistent state (in a distributed run, this share's: its owned particles and the
    /// histories it keeps).
    pub fn state(&self) -> Saved {
        self.saved_state()
    }

    /// Replaces the state by `s` (see [`Simulation::restore`]).
    pub fn apply_state(&mut self, s: Saved) -> Result<(), CheckpointError> {
        self.apply_saved(s)
    }
}
