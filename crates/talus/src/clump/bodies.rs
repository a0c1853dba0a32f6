//! The clumps of a simulation: each body's state and its member spheres.
//!
//! Members are ordinary particles for the neighbour list, the contact laws and the walls, so
//! every law works on clumps unchanged; two members of one body are never listed as a pair.
//! Each member carries its body's mass, which is the effective mass its contacts' damping
//! sees (as LIGGGHTS's `fix multisphere` does); its inverse mass is zero, so the spheres'
//! kicks leave its velocity alone, and the body places it after the spheres' pass. The body integrates as a rigid body:
//! velocity Verlet for its centre of mass, [`Rotor`] for its rotation. After each drift the
//! members are placed rigidly and given the body's velocity field v + ω × r
//! ([`Clumps::open`]); after a force evaluation the members' forces become the body's force
//! and torque about its centre ([`Clumps::close`]).
//!
//! Several contacts between two bodies (members of each touching members of the other) act
//! in parallel: their forces add, so the bodies' effective normal stiffness is the sum of
//! the contacts' (Kodam et al., Chem. Eng. Sci. 65 (2010) 5852; Höhner et al., Powder
//! Technol. 208 (2011) 643 discuss the resulting dependence on the overlap of the members).

use glam::{DMat3, DQuat, DVec3};

use super::{ClumpTemplate, Rotor};
use crate::integrate::Opened;
use crate::parallel::{on_pieces, Chunks, Shared};
use crate::particles::Particles;

/// One rigid clump in a simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct ClumpBody {
    /// Index of its template.
    pub template: u32,
    /// Its size: the template's lengths (its components' centres and radii) times this.
    pub scale: f64,
    /// Centre of mass (m).
    pub position: DVec3,
    /// Velocity of the centre of mass (m/s).
    pub velocity: DVec3,
    /// Orientation, angular momentum and principal moments.
    pub rotor: Rotor,
    /// Mass (kg).
    pub mass: f64,
    /// Force of the last evaluation, gravity included (N).
    pub force: DVec3,
    /// Torque about the centre of mass of the last evaluation (N m).
    pub torque: DVec3,
    /// Its members' particle indices, in the template's order.
    pub members: Vec<u32>,
    /// Per member, the periodic image it is kept at, in box lengths along each axis: a member
    /// stands at X + q·c + image·L, inside the box after every neighbour build although its
    /// body's centre may be across a periodic face ([`Clumps::wrap`]).
    pub images: Vec<[i32; 3]>,
}

/// The templates and bodies of a simulation's clumps.
#[derive(Debug, Clone, Default)]
pub struct Clumps {
    pub(crate) templates: Vec<ClumpTemplate>,
    pub(crate) bodies: Vec<ClumpBody>,
}

impl Clumps {
    /// True when the simulation holds no clump.
    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// The bodies.
    pub fn bodies(&self) -> &[ClumpBody] {
        &self.bodies
    }

    /// The templates.
    pub fn templates(&self) -> &[ClumpTemplate] {
        &self.templates
    }

    /// Body `b`'s stable id: the particle id of its first member (its template's first
    /// sphere). A body's index changes as bodies leave and as they are put in their members'
    /// order ([`Clumps::renumber`]); its id does not.
    pub fn body_id(&self, p: &Particles, b: usize) -> u64 {
        p.ids()[self.bodies[b].members[0] as usize]
    }

    /// The largest bounding radius of a body (m), 0 without clumps.
    pub(crate) fn max_bounding_radius(&self) -> f64 {
        self.bodies.iter().map(|b| b.scale * self.templates[b.template as usize].bounding_radius()).fold(0.0, f64::max)
    }

    /// Heap bytes held (capacities): the bodies with their members' indices and images, the
    /// templates with their components.
    pub(crate) fn heap_bytes(&self) -> usize {
        use crate::util::heap_bytes as held;
        held(&self.bodies)
            + self.bodies.iter().map(|b| held(&b.members) + held(&b.images)).sum::<usize>()
            + held(&self.templates)
            + self.templates.iter().map(|t| held(&t.components)).sum::<usize>()
    }

    /// The opening of a step for every body: with `closing` (gravity), first the last step's
    /// close left to it ([`close_body`]: the members' velocities that [`Clumps::close`] also
    /// sets are placed anew below); the half kick by its last force and torque, the drift
    /// over `dt` (its centre at its velocity, its rotation free), its members placed
    /// ([`place_members`]); what it found: the first member of a body whose motion is not
    /// finite, and whether a member moved farther than √`lim2` from its reference position
    /// in `x_ref` (the neighbour list's; none checked when their number differs from the
    /// particles'). On the pool when there is one, a chunk of bodies per task: each body
    /// writes its own members only, so the bits are the same on any number of threads.
    /// `len`: the periodic box's lengths (where members have images).
    pub(crate) fn open(
        &mut self,
        p: &mut Particles,
        (dt, len): (f64, DVec3),
        closing: Option<DVec3>,
        (x_ref, lim2): (&[DVec3], f64),
        pool: Option<&rayon::ThreadPool>,
    ) -> Opened {
        let templates = &self.templates;
        let check = x_ref.len() == p.len();
        let (force, torque) = (&p.force, &p.torque);
        let at = Motion::cells_of(&mut p.position, &mut p.velocity, &mut p.omega, &mut p.orientation);
        let place = |b: &ClumpBody| {
            // SAFETY: no two bodies share a member, and nothing else touches the members'
            // motion during the stage.
            unsafe { place_members(b, &templates[b.template as usize], &at, len) };
            let moved_far = check
                && b.members
                    .iter()
                    .any(|&i| (at.position[i as usize].get() - x_ref[i as usize]).length_squared() > lim2);
            Opened { non_finite: not_finite(b), moved_far }
        };
        on_body_runs(&mut self.bodies, pool, |run| {
            if let Some(gravity) = closing {
                for b in run.iter_mut() {
                    close_body(b, &templates[b.template as usize], (force, torque), (gravity, 0.5 * dt));
                }
            }
            for b in run.iter_mut() {
                kick_body(b, 0.5 * dt);
                b.position += b.velocity * dt;
            }
            drift_rotors(run, dt);
            run.iter().map(place).fold(Opened::default(), Opened::and)
        })
    }

    /// At a neighbour build, with periodic axes: every body's centre moved into the box, and
    /// each member given the image that puts it inside the box too (a body across a face has
    /// members on both sides), then placed there. Between builds the images hold, so members
    /// move as their bodies do, without jumps.
    pub(crate) fn wrap(&mut self, per: &crate::boundary::Periodic, p: &mut Particles) {
        for b in &mut self.bodies {
            b.position = per.wrap(b.position);
            let template = &self.templates[b.template as usize];
            // The members' places as `place_members` computes them.
            let arm = frame(b).0;
            for (k, c) in template.components.iter().enumerate() {
                let u = b.position + arm * c.centre;
                let mut image = [0i32; 3];
                for (a, im) in image.iter_mut().enumerate() {
                    if per.axes[a] {
                        *im = -((u[a] - per.min[a]) / per.len[a]).floor() as i32;
                    }
                }
                b.images[k] = image;
            }
        }
        let at = Motion::cells(p);
        for b in &self.bodies {
            // SAFETY: one thread, and no two bodies share a member.
            unsafe { place_members(b, &self.templates[b.template as usize], &at, per.len) };
        }
    }

    /// The close of a step for every body: its members' forces and torques of the last
    /// evaluation gathered into its force and its torque about its centre of mass
    /// ([`gather_body`]), the half kick `h` (none when 0: the setup's first evaluation), its
    /// members' velocities and spins set from its own. On the pool as [`Clumps::open`].
    /// What it found: the first member of a body whose motion is not finite.
    pub(crate) fn close(
        &mut self,
        p: &mut Particles,
        gravity: DVec3,
        h: f64,
        pool: Option<&rayon::ThreadPool>,
    ) -> Opened {
        let (force, torque) = (&p.force, &p.torque);
        let at = Motion::cells_of(&mut p.position, &mut p.velocity, &mut p.omega, &mut p.orientation);
        let templates = &self.templates;
        on_bodies(&mut self.bodies, pool, |b| {
            let template = &templates[b.template as usize];
            let turn = close_body(b, template, (force, torque), (gravity, h));
            // SAFETY: as in `open`.
            unsafe { set_member_velocities(b, template, turn, &at) };
            Opened { non_finite: not_finite(b), moved_far: false }
        })
    }
    /// Follows a renumbering of the particles `p` (already renumbered): particle i is now
    /// `new_of_old[i]`, `u32::MAX` when removed. A body whose members went (they go together,
    /// [`Clumps::judged_position`]) goes with them; the others are put in the order of their
    /// members and their members told their bodies' new indices. After a sort of the
    /// particles by cell a run of bodies then has its members in one stretch of the particle
    /// arrays: the body stages read and write forwards, and two threads' runs of bodies
    /// write apart (not the same cache lines).
    pub(crate) fn renumber(&mut self, new_of_old: &[u32], p: &mut Particles) {
        if self.bodies.is_empty() {
            return;
        }
        for m in self.bodies.iter_mut().flat_map(|b| &mut b.members) {
            *m = new_of_old[*m as usize];
        }
        self.bodies.retain(|b| b.members.iter().all(|&m| m != u32::MAX));
        // Stable and keyed by particle indices alone: the same order on any number of threads.
        self.bodies.sort_by_key(|b| b.members.iter().copied().min());
        for (k, b) in self.bodies.iter().enumerate() {
            for &i in &b.members {
                p.body[i as usize] = k as u32;
            }
        }
    }

    /// Where the removal judges particle `i`: a member at its body's centre of mass, so that a
    /// body leaves the domain or enters an outlet whole; any other particle at its own centre.
    pub(crate) fn judged_position(&self, p: &Particles, i: usize) -> DVec3 {
        p.body_of(i).map_or(p.position[i], |b| self.bodies[b as usize].position)
    }

    /// Particle `i`'s own mass: a member's share of its body's (it carries the whole body's
    /// for its contacts), a sphere's own.
    pub(crate) fn own_mass(&self, p: &Particles, i: usize) -> f64 {
        match p.body_of(i) {
            Some(b) => {
                let b = &self.bodies[b as usize];
                b.mass / b.members.len() as f64
            }
            None => p.mass[i],
        }
    }

    /// A lower bound of the effective mass at any contact of body `b`, for the critical time
    /// step: 1/m_eff = 1/M + (r×n)·I⁻¹(r×n) (Goldsmith, Impact, 1960, ch. 2) with |r×n| at
    /// most the bounding radius R and I⁻¹ at most 1/I_min, so m_eff ≥ 1/(1/M + R²/I_min).
    pub(crate) fn contact_mass_bound(&self, b: usize) -> f64 {
        let body = &self.bodies[b];
        let reach = body.scale * self.templates[body.template as usize].bounding_radius();
        contact_mass_bound(body.mass, body.rotor.inertia.min_element(), reach)
    }

    /// Kinetic energy of the bodies, translational and rotational (J).
    pub(crate) fn kinetic_energy(&self) -> (f64, f64) {
        let t = self.bodies.iter().map(|b| 0.5 * b.mass * b.velocity.length_squared()).sum();
        let r = self.bodies.iter().map(|b| b.rotor.energy()).sum();
        (t, r)
    }

    /// Linear momentum of the bodies (kg m/s).
    pub(crate) fn momentum(&self) -> DVec3 {
        self.bodies.iter().map(|b| b.mass * b.velocity).sum()
    }

    /// Angular momentum of the bodies about the origin (kg m²/s).
    pub(crate) fn angular_momentum(&self) -> DVec3 {
        self.bodies.iter().map(|b| b.mass * b.position.cross(b.velocity) + b.rotor.space_momentum()).sum()
    }

    /// Gravitational energy of the bodies, −Σ M g·X (J).
    pub(crate) fn gravitational_energy(&self, gravity: DVec3) -> f64 {
        self.bodies.iter().map(|b| -b.mass * gravity.dot(b.position)).sum()
    }
}

/// Bodies per task on a pool.
const BODIES_PER_TASK: usize = 256;

/// `f` on every body, on the pool in chunks of [`BODIES_PER_TASK`] when there is one and more
/// than one chunk; what the bodies found, merged by [`Opened::and`] (whose result does not
/// depend on the order).
fn on_bodies(
    bodies: &mut [ClumpBody],
    pool: Option<&rayon::ThreadPool>,
    f: impl Fn(&mut ClumpBody) -> Opened + Sync,
) -> Opened {
    on_body_runs(bodies, pool, |run| run.iter_mut().map(&f).fold(Opened::default(), Opened::and))
}

/// [`on_bodies`] with `f` given a run of consecutive bodies (at most [`BODIES_PER_TASK`])
/// at a time.
fn on_body_runs(
    bodies: &mut [ClumpBody],
    pool: Option<&rayon::ThreadPool>,
    f: impl Fn(&mut [ClumpBody]) -> Opened + Sync,
) -> Opened {
    match pool {
        Some(pool) if bodies.len() > BODIES_PER_TASK => {
            let chunks = Chunks::new(bodies, BODIES_PER_TASK);
            on_pieces(pool, &chunks, |_, _, run: &mut [ClumpBody]| f(run), Opened::and)
        }
        _ => bodies.chunks_mut(BODIES_PER_TASK).map(f).fold(Opened::default(), Opened::and),
    }
}

/// The free rotation over `dt` of every body of `run`, four side by side
/// ([`Rotor::drift_each`]: the same bits as one by one).
fn drift_rotors(run: &mut [ClumpBody], dt: f64) {
    let mut fours = run.chunks_exact_mut(4);
    for four in &mut fours {
        let [a, b, c, d] = four else { unreachable!("chunks of four") };
        Rotor::drift_each([&mut a.rotor, &mut b.rotor, &mut c.rotor, &mut d.rotor], dt);
    }
    for b in fours.into_remainder() {
        b.rotor.drift(dt);
    }
}

/// The bound of [`Clumps::contact_mass_bound`] for a body of `mass`, least principal moment
/// `i_min` and bounding radius `reach`.
pub(crate) fn contact_mass_bound(mass: f64, i_min: f64, reach: f64) -> f64 {
    1.0 / (1.0 / mass + reach * reach / i_min)
}

/// Body `b`'s first member when its motion is not finite.
fn not_finite(b: &ClumpBody) -> Option<usize> {
    let finite = b.position.is_finite() && b.velocity.is_finite() && b.rotor.momentum.is_finite();
    (!finite).then(|| b.members[0] as usize)
}

/// The close of body `b`'s step but for its members' velocities: their forces of the last
/// evaluation gathered ([`gather_body`]) and the half kick `h` (none when 0); its rotation
/// matrix, which the members' velocities take.
fn close_body(
    b: &mut ClumpBody,
    template: &ClumpTemplate,
    arrays: (&[DVec3], &[DVec3]),
    (gravity, h): (DVec3, f64),
) -> DMat3 {
    let turn = DMat3::from_quat(b.rotor.orientation);
    gather_body(b, template, turn * b.scale, arrays, gravity);
    if h != 0.0 {
        kick_body(b, h);
    }
    turn
}

/// v += h F/m, L += h T.
fn kick_body(b: &mut ClumpBody, h: f64) {
    b.velocity += b.force * (h / b.mass);
    b.rotor.kick(b.torque, h);
}

/// Body `b`'s orientation as a matrix, times its scale (a template centre's lever arm is then
/// nine products, where rotating by the quaternion takes eighteen), and its angular velocity
/// in space, ω = R·(L/I).
fn frame(b: &ClumpBody) -> (DMat3, DVec3) {
    let turn = DMat3::from_quat(b.rotor.orientation);
    (turn * b.scale, turn * b.rotor.body_omega())
}

/// The particles' motion as cells, which the clump stage writes member by member.
struct Motion<'a> {
    position: &'a [Shared<DVec3>],
    velocity: &'a [Shared<DVec3>],
    omega: &'a [Shared<DVec3>],
    orientation: &'a [Shared<DQuat>],
}

impl<'a> Motion<'a> {
    fn cells(p: &'a mut Particles) -> Self {
        Self::cells_of(&mut p.position, &mut p.velocity, &mut p.omega, &mut p.orientation)
    }

    fn cells_of(
        position: &'a mut [DVec3],
        velocity: &'a mut [DVec3],
        omega: &'a mut [DVec3],
        orientation: &'a mut [DQuat],
    ) -> Self {
        Motion {
            position: Shared::cells(position),
            velocity: Shared::cells(velocity),
            omega: Shared::cells(omega),
            orientation: Shared::cells(orientation),
        }
    }
}

/// The shift of a periodic `image` in a box of lengths `len` (no shift along an axis whose
/// image is 0, whatever its length).
fn image_shift(image: &[i32; 3], len: DVec3) -> DVec3 {
    let along = |k: usize| if image[k] == 0 { 0.0 } else { image[k] as f64 * len[k] };
    DVec3::new(along(0), along(1), along(2))
}

/// One cell's value set.
///
/// # Safety
/// Nothing else reads or writes element `i` of `cells` meanwhile.
unsafe fn set<T>(cells: &[Shared<T>], i: usize, v: T) {
    // SAFETY: the caller's promise.
    unsafe { Shared::slice_mut(cells, i..i + 1)[0] = v };
}

/// Body `b`'s members where it holds them, x = X + s q·c (its scale s; plus their images'
/// shifts), moving with its velocity field, v = V + ω × (x − X), spinning at ω. Their
/// orientation, which no force reads, is the body's from its close ([`set_member_velocities`]).
///
/// # Safety
/// Nothing else reads or writes the motion of `b`'s members meanwhile.
unsafe fn place_members(b: &ClumpBody, template: &ClumpTemplate, at: &Motion, len: DVec3) {
    let frame = frame(b);
    for ((c, &i), image) in template.components.iter().zip(&b.members).zip(&b.images) {
        let (x, v) = member_at(b, frame, c.centre, image_shift(image, len));
        let i = i as usize;
        // SAFETY: the caller's promise.
        unsafe {
            set(at.position, i, x);
            set(at.velocity, i, v);
            set(at.omega, i, frame.1);
        }
    }
}

/// The centre and velocity of the member at template centre `c` of body `b` (its `frame`),
/// shifted by `shift`: x = X + r + shift, v = V + ω × r with r = s q·c.
fn member_at(b: &ClumpBody, (arm, omega): (DMat3, DVec3), c: DVec3, shift: DVec3) -> (DVec3, DVec3) {
    let r = arm * c;
    (b.position + r + shift, b.velocity + omega.cross(r))
}

/// Body `b`'s members as [`place_members`] puts them at no periodic image, in the template's
/// order: centre, velocity, spin and orientation each.
pub(crate) fn member_motions(b: &ClumpBody, template: &ClumpTemplate) -> Vec<(DVec3, DVec3, DVec3, DQuat)> {
    let frame = frame(b);
    let at = |c: DVec3| member_at(b, frame, c, DVec3::ZERO);
    template.components.iter().map(|c| at(c.centre)).map(|(x, v)| (x, v, frame.1, b.rotor.orientation)).collect()
}

/// Body `b`'s members' velocities and spins from its own (after a kick, which moves
/// nothing): v = V + ω × q·c, ω; and their orientation, the body's. A step whose close is
/// left to the next opening skips this: the members' velocities are placed anew there, and
/// their orientation is read by no force, only by what looks at the state after a run.
///
/// # Safety
/// As [`place_members`].
unsafe fn set_member_velocities(b: &ClumpBody, template: &ClumpTemplate, turn: DMat3, at: &Motion) {
    let (arm, omega) = (turn * b.scale, turn * b.rotor.body_omega());
    for (c, &i) in template.components.iter().zip(&b.members) {
        let i = i as usize;
        let v = b.velocity + omega.cross(arm * c.centre);
        // SAFETY: the caller's promise.
        unsafe {
            set(at.velocity, i, v);
            set(at.omega, i, omega);
            set(at.orientation, i, b.rotor.orientation);
        }
    }
}

/// Body `b`'s members' forces and torques of the last evaluation as its force and its torque
/// about its centre of mass (lever arms `arm`·c: the body's rotation matrix times its scale,
/// on the template's centres). The pair stage starts every free particle at m·g and a member
/// carries its whole body's mass M ([`Particles::set_member`]), so each member's M·g is taken
/// back and the body's own, acting at its centre, added once.
fn gather_body(
    b: &mut ClumpBody,
    template: &ClumpTemplate,
    arm: DMat3,
    (force, torque): (&[DVec3], &[DVec3]),
    gravity: DVec3,
) {
    let weight = b.mass * gravity;
    let (mut f, mut t) = (DVec3::ZERO, DVec3::ZERO);
    for (c, &i) in template.components.iter().zip(&b.members) {
        let i = i as usize;
        let contact = force[i] - weight;
        f += contact;
        // The lever arm, whichever image the member stands at.
        t += (arm * c.centre).cross(contact) + torque[i];
    }
    (b.force, b.torque) = (f + weight, t);
}

/// A new clump: a template and its scale, its material, and its initial centre of mass,
/// orientation (template frame to space), velocity and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClumpSpec {
    /// Index of the template ([`crate::Simulation::add_clump_template`]).
    pub template: usize,
    /// The template's lengths times this (its volume times the cube, its moments the fifth
    /// power); 1 by default.
    pub scale: f64,
    /// Material of every member.
    pub material: crate::material::MaterialId,
    /// Centre of mass (m).
    pub position: DVec3,
    /// Template frame to space.
    pub orientation: DQuat,
    /// Velocity (m/s).
    pub velocity: DVec3,
    /// Angular velocity in space (rad/s).
    pub angular_velocity: DVec3,
}

impl ClumpSpec {
    /// A clump of `template` at rest at `position`, unturned.
    pub fn new(template: usize, position: DVec3, material: crate::material::MaterialId) -> Self {
        ClumpSpec {
            template,
            scale: 1.0,
            material,
            position,
            orientation: DQuat::IDENTITY,
            velocity: DVec3::ZERO,
            angular_velocity: DVec3::ZERO,
        }
    }

    /// Scaled by `s` about the template's centre of mass.
    pub fn scale(mut self, s: f64) -> Self {
        self.scale = s;
        self
    }

    /// With the orientation `q`.
    pub fn orientation(mut self, q: DQuat) -> Self {
        self.orientation = q;
        self
    }

    /// With the velocity `v`.
    pub fn velocity(mut self, v: DVec3) -> Self {
        self.velocity = v;
        self
    }

    /// With the angular velocity `w` (in space).
    pub fn angular_velocity(mut self, w: DVec3) -> Self {
        self.angular_velocity = w;
        self
    }
}
