//! Rigid clumps in the simulation: adding templates and bodies, and the clump stage of the
//! step (timed as integration) (a half kick, the drift and the members' placement after the spheres' opening; the
//! members' forces gathered and the closing half kick after the force stage). See
//! [`crate::clump::bodies`].

use glam::DVec3;

use crate::checkpoint::{SavedBody, SavedParticle};
use crate::clump::bodies::member_motions;
use crate::clump::{ClumpBody, ClumpSpec, ClumpTemplate, Clumps, Rotor};
use crate::error::{positive, Result, TalusError};

use super::saved::{body_of, IdIndex};
use super::{Grains, Simulation};

impl Simulation {
    /// Adds a clump template (its components in its principal frame, as
    /// [`ClumpTemplate::new`] makes it) and returns its index.
    pub fn add_clump_template(&mut self, template: ClumpTemplate) -> usize {
        self.clumps.templates.push(template);
        self.clumps.templates.len() - 1
    }

    /// Adds a clump: one particle per component sphere, placed rigidly, and the body that
    /// moves them. Returns the body's index.
    pub fn add_clump(&mut self, s: ClumpSpec) -> Result<usize> {
        let (body, members) = self.make_clump(s)?;
        let grains = Grains { particles: members, bodies: vec![body] };
        self.add_grains(&grains)?;
        Ok(self.clumps.bodies.len() - 1)
    }

    /// The clump `s` as the states of its body and its members (ids from the next free ones;
    /// the members placed rigidly, moving with the body), not yet added.
    pub(super) fn make_clump(&mut self, s: ClumpSpec) -> Result<(SavedBody, Vec<SavedParticle>)> {
        let obj = format!("clump {}", self.clumps.bodies.len());
        self.check_material(&obj, s.material)?;
        let Some(template) = self.clumps.templates.get(s.template) else {
            return Err(TalusError::Setup(format!(
                "{obj}: no template {} (the simulation has {})",
                s.template,
                self.clumps.templates.len()
            )));
        };
        let state = [("position", s.position), ("velocity", s.velocity), ("angular_velocity", s.angular_velocity)];
        super::finite_state(&obj, state)?;
        positive(&obj, "orientation length", s.orientation.length())?;
        positive(&obj, "scale", s.scale)?;
        let k = s.scale;
        let density = self.materials[s.material.0 as usize].density;
        let q = s.orientation.normalize();
        let body = ClumpBody {
            template: s.template as u32,
            scale: k,
            position: s.position,
            velocity: s.velocity,
            rotor: Rotor::new(q, density * template.principal * k.powi(5), s.angular_velocity),
            mass: density * template.volume * k.powi(3),
            force: DVec3::ZERO,
            torque: DVec3::ZERO,
            images: vec![[0; 3]; template.components.len()],
            members: Vec::new(),
        };
        let motions = member_motions(&body, template);
        let first = self.next_id;
        let members = template
            .components
            .iter()
            .zip(motions)
            .zip(first..)
            .map(|((c, (x, v, w, q)), id)| SavedParticle {
                id,
                x,
                v,
                w,
                q,
                f: DVec3::ZERO,
                t: DVec3::ZERO,
                r: k * c.radius,
                material: s.material.0,
                fixed: false,
            })
            .collect::<Vec<_>>();
        self.next_id += members.len() as u64;
        let ids = members.iter().map(|m| m.id).collect();
        Ok((super::saved::to_saved(&body, ids), members))
    }

    /// Adds `grains`: their particles, then their clumps' bodies over those members.
    pub(super) fn add_grains(&mut self, grains: &Grains) -> Result<()> {
        let first = self.particles.len();
        for q in &grains.particles {
            self.push_state(q, false)?;
        }
        self.attach_bodies(&grains.bodies, first)?;
        self.neighbors.invalidate();
        self.invalidate();
        Ok(())
    }

    /// Makes clumps of the `saved` bodies, whose members are among the particles from index
    /// `first` on (found by id).
    pub(super) fn attach_bodies(&mut self, saved: &[SavedBody], first: usize) -> Result<()> {
        if saved.is_empty() {
            return Ok(());
        }
        let p = &self.particles;
        let index: IdIndex = (first..p.len()).map(|i| (p.id[i], i as u32)).collect();
        for b in saved {
            let k = self.clumps.bodies.len();
            let body = body_of(b, k, &self.clumps.templates, &mut self.particles, &index)
                .map_err(|e| TalusError::Setup(format!("clump {k}: {e}")))?;
            self.clumps.bodies.push(body);
        }
        Ok(())
    }

    /// The clump a pour makes of the sphere `q` it drew (its place, velocity and material),
    /// of template `t`, scaled to its radius (the clump's bounding radius) and turned at
    /// random: the draw seeded by the sphere's id, which a restarted run draws again.
    pub(super) fn poured_clump(&mut self, t: usize, q: &SavedParticle) -> Result<(SavedBody, Vec<SavedParticle>)> {
        let mut rng = crate::insert::rng(q.id.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xC1A5_C1A5);
        let turn = crate::clump::shapes::random_orientation(&mut rng);
        let scale = q.r / self.clumps.templates[t].bounding_radius();
        let spec = ClumpSpec::new(t, q.x, crate::material::MaterialId(q.material)).scale(scale);
        self.make_clump(spec.orientation(turn).velocity(q.v))
    }

    /// Refuses a pour of clumps of a template `t` the simulation does not have.
    pub(super) fn check_poured_shape(&self, t: usize) -> Result<()> {
        match self.clumps.templates.get(t) {
            Some(_) => Ok(()),
            None => Err(TalusError::Setup(format!("pour: no clump template {t}"))),
        }
    }

    /// The clumps: templates and bodies.
    pub fn clumps(&self) -> &Clumps {
        &self.clumps
    }

    /// The clumps' part of a step's opening: a half kick by the last forces, the drift, the
    /// members placed; first, when `closing`, the last step's close left to it (the members'
    /// forces gathered and the closing half kick; their velocities are placed anew). True
    /// when a member moved far enough for a neighbour build.
    pub(super) fn open_clumps(&mut self, closing: bool) -> Result<bool> {
        if self.clumps.is_empty() {
            return Ok(false);
        }
        let t0 = std::time::Instant::now();
        let (len, half_skin) = (self.neighbors.periodic().len, 0.5 * self.neighbors.skin());
        let x_ref = self.neighbors.reference_positions();
        let step = (self.config.dt, len);
        let close = closing.then_some(self.config.gravity);
        let pool = self.pool.as_deref();
        let found = self.clumps.open(&mut self.particles, step, close, (x_ref, half_skin * half_skin), pool);
        self.timers.integrate += t0.elapsed();
        self.check_clumps_finite(found)?;
        Ok(found.moved_far)
    }

    /// The clumps' part of a step's close: the members' forces gathered, the closing half
    /// kick (`kick`: false for the setup's first evaluation), the members' velocities.
    pub(super) fn close_clumps(&mut self, kick: bool) -> Result<()> {
        if self.clumps.is_empty() {
            return Ok(());
        }
        let t0 = std::time::Instant::now();
        let h = if kick { 0.5 * self.config.dt } else { 0.0 };
        let found = self.clumps.close(&mut self.particles, self.config.gravity, h, self.pool.as_deref());
        self.timers.integrate += t0.elapsed();
        self.check_clumps_finite(found)
    }

    /// Fails on a clump whose motion the stage found not finite (naming its first member).
    fn check_clumps_finite(&mut self, found: crate::integrate::Opened) -> Result<()> {
        match found.non_finite {
            Some(member) => self.fail(member, "its clump's motion is not finite".into()),
            None => Ok(()),
        }
    }
}
