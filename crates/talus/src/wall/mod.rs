//! Walls. A wall answers one question for a sphere centre: the closest point of its surface,
//! the distance to it and the normal there (the MercuryDPM interface); the contact law does
//! the rest, with the wall as the second body of infinite mass and radius.
//!
//! Shapes are defined in the wall's body frame; a [`WallMotion`] (translation, rotation about
//! an axis, sinusoidal vibration, or all three) places that frame in the world at time t and
//! gives the surface velocity that enters the contact's relative velocity.

pub mod mesh;
pub mod servo;
mod surface;

use std::sync::Arc;

use glam::{DQuat, DVec3};

use crate::error::{ParamValue, Result, TalusError};
use crate::material::MaterialId;
pub use mesh::TriMesh;
pub use servo::Servo;
pub use surface::Surface;

thread_local! {
    /// Scratch for mesh contacts, so that the per-contact path allocates nothing.
    static MESH_SCRATCH: std::cell::RefCell<Vec<mesh::MeshContact>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// The shape of a wall, in its body frame.
#[derive(Debug, Clone, PartialEq)]
pub enum WallShape {
    /// An infinite plane through `point` with unit `normal` pointing into the region where the
    /// particles live. Particles behind it are pushed out (it is a half-space).
    Plane {
        /// A point on the plane (m).
        point: DVec3,
        /// Unit normal towards the particles.
        normal: DVec3,
    },
    /// A bounded plane: the rectangle `center ± a u ± b v` (v = normal × u), touched from
    /// either side and at its edges.
    Rect {
        /// Centre (m).
        center: DVec3,
        /// Unit normal.
        normal: DVec3,
        /// Unit in-plane axis, perpendicular to `normal`.
        u: DVec3,
        /// Half-lengths along u and along normal × u (m).
        half: [f64; 2],
    },
    /// A surface of revolution segment about the axis through `base` along unit `axis`:
    /// radius `r0` at axial coordinate `h0` to `r1` at `h1` (h measured from `base`). Equal
    /// radii make a cylinder, unequal ones a cone (a hopper section). `inside`: the particles
    /// live inside it. Open at both ends: beyond [h0, h1] the closest point is the rim.
    Revolution {
        /// A point on the axis (m).
        base: DVec3,
        /// Unit axis.
        axis: DVec3,
        /// Radius at h0 (m).
        r0: f64,
        /// Axial coordinate of the first end (m).
        h0: f64,
        /// Radius at h1 (m).
        r1: f64,
        /// Axial coordinate of the second end (m), > h0.
        h1: f64,
        /// Particles inside.
        inside: bool,
    },
    /// A triangle mesh (from an STL file), touched from either side.
    Mesh(Arc<TriMesh>),
}

/// How a wall moves: x_world(t) = c + s(t) + R(t)(x_body − c), with c = `center`,
/// s(t) = `velocity` t + `amplitude` sin(2π `frequency` t) `direction` and R(t) the rotation by
/// `angular_velocity` t about c.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WallMotion {
    /// Translation velocity (m/s).
    pub velocity: DVec3,
    /// Angular velocity (rad/s); its direction is the axis.
    pub angular_velocity: DVec3,
    /// Centre of rotation in the body frame at t = 0 (m).
    pub center: DVec3,
    /// Vibration amplitude (m).
    pub amplitude: f64,
    /// Vibration frequency (Hz).
    pub frequency: f64,
    /// Unit vibration direction.
    pub direction: DVec3,
}

impl WallMotion {
    /// True when the wall never moves.
    pub fn is_static(&self) -> bool {
        self.velocity == DVec3::ZERO
            && self.angular_velocity == DVec3::ZERO
            && (self.amplitude == 0.0 || self.frequency == 0.0)
    }

    fn omega_t(&self) -> f64 {
        2.0 * std::f64::consts::PI * self.frequency
    }

    fn vibrates(&self) -> bool {
        self.amplitude != 0.0 && self.frequency != 0.0
    }

    /// Translation s(t) (m).
    pub fn shift(&self, t: f64) -> DVec3 {
        if !self.vibrates() {
            return self.velocity * t;
        }
        self.velocity * t + self.direction * (self.amplitude * (self.omega_t() * t).sin())
    }

    /// Translational velocity ṡ(t) (m/s).
    pub fn shift_velocity(&self, t: f64) -> DVec3 {
        if !self.vibrates() {
            return self.velocity;
        }
        self.velocity + self.direction * (self.amplitude * self.omega_t() * (self.omega_t() * t).cos())
    }

    /// Rotation R(t).
    pub fn rotation(&self, t: f64) -> DQuat {
        if self.angular_velocity == DVec3::ZERO {
            DQuat::IDENTITY
        } else {
            DQuat::from_scaled_axis(self.angular_velocity * t)
        }
    }
}

/// One contact of a sphere with a wall, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallContact {
    /// Signed distance from the sphere centre to the surface (negative: behind a half-space).
    pub distance: f64,
    /// Unit normal from the wall towards the sphere centre.
    pub normal: DVec3,
    /// Closest point of the surface (m).
    pub point: DVec3,
    /// Velocity of the surface at `point` (m/s).
    pub velocity: DVec3,
}

/// A wall: a shape, its motion, a material and whether it is rigid.
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    /// Geometry, in the body frame.
    pub shape: WallShape,
    /// Motion of the body frame.
    pub motion: WallMotion,
    /// Wall material.
    pub material: MaterialId,
    /// A rigid wall does not deform: E* and G* come from the particle's material alone.
    pub rigid: bool,
    /// Time (s) from which the wall is gone (a gate opened, a silo orifice uncovered); `None`:
    /// always there.
    pub until: Option<f64>,
    /// A conveyor: the velocity its surface slides at while its geometry stays (a belt), in
    /// its body frame (m/s). At each contact its part tangent to the surface joins the
    /// surface's velocity (LIGGGHTS's `surface_vel`, EDEM's conveyors); zero for none.
    pub conveyor: DVec3,
    /// A servo: the wall (a plane or rectangle, otherwise still) moves along its normal to
    /// hold a normal load ([`servo`]); `None` for none.
    pub servo: Option<Servo>,
}

fn invalid(object: &str, field: &'static str, value: impl Into<ParamValue>, problem: &str) -> TalusError {
    TalusError::InvalidParameter { object: object.into(), field, value: value.into(), problem: problem.into() }
}

fn unit(object: &str, field: &'static str, v: DVec3) -> Result<DVec3> {
    let l = v.length();
    if !v.is_finite() {
        Err(invalid(object, field, v, "every component must be a finite number"))
    } else if l > 0.0 && l.is_finite() {
        Ok(v / l)
    } else {
        Err(invalid(object, field, v, "must not be the zero vector (it gives a direction)"))
    }
}

fn finite(object: &str, field: &'static str, v: DVec3) -> Result<DVec3> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(object, field, v, "every component must be a finite number"))
    }
}

impl Wall {
    fn new(shape: WallShape, material: MaterialId) -> Self {
        Wall {
            shape,
            motion: WallMotion::default(),
            material,
            rigid: false,
            until: None,
            conveyor: DVec3::ZERO,
            servo: None,
        }
    }

    /// An infinite plane; `normal` need not be unit length but must not be zero.
    pub fn plane(point: DVec3, normal: DVec3, material: MaterialId) -> Result<Self> {
        let normal = unit("plane wall", "normal", normal)?;
        Ok(Wall::new(WallShape::Plane { point: finite("plane wall", "point", point)?, normal }, material))
    }

    /// A rectangle `center ± a u ± b (normal × u)` with half-lengths `half = [a, b]`.
    pub fn rect(center: DVec3, normal: DVec3, u: DVec3, half: [f64; 2], material: MaterialId) -> Result<Self> {
        let obj = "rect wall";
        let normal = unit(obj, "normal", normal)?;
        let u = unit(obj, "u", u - u.dot(normal) * normal)?;
        for h in half {
            crate::error::positive(obj, "half_size", h)?;
        }
        Ok(Wall::new(WallShape::Rect { center: finite(obj, "center", center)?, normal, u, half }, material))
    }

    /// A cylinder of `radius` about the axis through `base` along `axis`, from axial
    /// coordinate `h0` to `h1` (use ±infinity for an infinite one).
    pub fn cylinder(
        base: DVec3,
        axis: DVec3,
        radius: f64,
        h: [f64; 2],
        inside: bool,
        material: MaterialId,
    ) -> Result<Self> {
        Wall::revolution("cylinder wall", base, axis, [radius, radius], h, inside, material)
    }

    /// A cone section (a hopper): radius `r[0]` at axial coordinate `h[0]` to `r[1]` at `h[1]`.
    pub fn cone(
        base: DVec3,
        axis: DVec3,
        r: [f64; 2],
        h: [f64; 2],
        inside: bool,
        material: MaterialId,
    ) -> Result<Self> {
        Wall::revolution("cone wall", base, axis, r, h, inside, material)
    }

    fn revolution(
        obj: &str,
        base: DVec3,
        axis: DVec3,
        r: [f64; 2],
        h: [f64; 2],
        inside: bool,
        material: MaterialId,
    ) -> Result<Self> {
        let axis = unit(obj, "axis", axis)?;
        for rr in r {
            if !(rr.is_finite() && rr >= 0.0) {
                return Err(invalid(obj, "radius", rr, "must be finite and >= 0"));
            }
        }
        if r[0] == 0.0 && r[1] == 0.0 {
            return Err(invalid(obj, "radius", 0.0, "at least one radius must be > 0"));
        }
        // Equal ends with different radii make a flat ring (an annulus: a silo floor with an
        // orifice).
        if h[0].is_nan() || h[1].is_nan() || h[1] < h[0] || (h[1] == h[0] && r[0] == r[1]) {
            return Err(invalid(
                obj,
                "height",
                h[1],
                "the second axial end must lie beyond the first (or equal it, with two different radii, for a flat ring)",
            ));
        }
        if (h[0].is_infinite() || h[1].is_infinite()) && r[0] != r[1] {
            return Err(invalid(obj, "height", h[1], "a cone must have finite ends"));
        }
        let shape = WallShape::Revolution {
            base: finite(obj, "base", base)?,
            axis,
            r0: r[0],
            h0: h[0],
            r1: r[1],
            h1: h[1],
            inside,
        };
        Ok(Wall::new(shape, material))
    }

    /// A triangle mesh wall.
    pub fn mesh(mesh: TriMesh, material: MaterialId) -> Self {
        Wall::new(WallShape::Mesh(Arc::new(mesh)), material)
    }

    /// The same wall, declared rigid.
    pub fn rigid(mut self) -> Self {
        self.rigid = true;
        self
    }

    /// Removes the wall at time `t` (s): from then on it touches nothing.
    pub fn until(mut self, t: f64) -> Result<Self> {
        if !t.is_finite() {
            return Err(invalid("wall", "until", t, "must be a finite time"));
        }
        self.until = Some(t);
        Ok(self)
    }

    /// True while the wall exists (before its `until` time).
    pub fn present(&self, t: f64) -> bool {
        self.until.is_none_or(|u| t < u)
    }

    /// A hash of where the surface is and how it moves (its shape, a mesh by its triangles,
    /// its motion, and whether a servo moves it; not its material, lifetime, belt speed or
    /// servo settings): two walls of one print touch a grain at the same place (a servo wall
    /// once it stands where the other stood), so that a contact history with one holds for
    /// the other.
    /// FNV-1a 64 of the exact bits.
    pub fn fingerprint(&self) -> u64 {
        use crate::checkpoint::{fnv1a_more, FNV_OFFSET};
        // Debug prints every f64 exactly (shortest round trip); a mesh by its vertices, not
        // its search grid.
        let shape = match &self.shape {
            WallShape::Mesh(mesh) => mesh
                .triangles
                .iter()
                .flatten()
                .flat_map(|v| v.to_array())
                .fold(FNV_OFFSET, |h, x| fnv1a_more(h, &x.to_le_bytes())),
            plain => fnv1a_more(FNV_OFFSET, format!("{plain:?}").as_bytes()),
        };
        // A servo wall as a servo wall, whatever its settings and wherever it stands (a state
        // started in another scenario brings where it stood).
        fnv1a_more(shape, format!("{:?}{}", self.motion, self.servo.is_some()).as_bytes())
    }

    /// Moves the wall's shape (and its centre of rotation) by `d` (m): the same wall standing
    /// elsewhere at every time.
    pub fn translate(&mut self, d: DVec3) {
        match &mut self.shape {
            WallShape::Plane { point, .. } => *point += d,
            WallShape::Rect { center, .. } => *center += d,
            WallShape::Revolution { base, .. } => *base += d,
            WallShape::Mesh(mesh) => *mesh = Arc::new(mesh.translated(d)),
        }
        self.motion.center += d;
    }

    /// The same wall with a motion. An infinite plane may only rotate about its normal, and
    /// an infinite cylinder only about its own axis (their shapes would sweep all space).
    pub fn with_motion(mut self, m: WallMotion) -> Result<Self> {
        let obj = "wall motion";
        finite(obj, "velocity", m.velocity)?;
        finite(obj, "angular_velocity", m.angular_velocity)?;
        finite(obj, "center", m.center)?;
        if !(m.amplitude.is_finite() && m.amplitude >= 0.0) {
            return Err(invalid(obj, "amplitude", m.amplitude, "must be finite and >= 0"));
        }
        if !(m.frequency.is_finite() && m.frequency >= 0.0) {
            return Err(invalid(obj, "frequency", m.frequency, "must be finite and >= 0"));
        }
        let mut m = m;
        if m.amplitude > 0.0 {
            m.direction = unit(obj, "direction", m.direction)?;
        }
        let w = m.angular_velocity;
        if w != DVec3::ZERO {
            let about_own_axis = |axis: DVec3, p: DVec3| {
                w.cross(axis).length() <= 1e-12 * w.length()
                    && (m.center - p).cross(axis).length() <= 1e-12 * (1.0 + p.length())
            };
            let ok = match &self.shape {
                WallShape::Plane { normal, .. } => w.cross(*normal).length() <= 1e-12 * w.length(),
                WallShape::Revolution { base, axis, h0, h1, .. } if h0.is_infinite() || h1.is_infinite() => {
                    about_own_axis(*axis, *base)
                }
                _ => true,
            };
            if !ok {
                return Err(invalid(
                    obj,
                    "angular_velocity",
                    w.length(),
                    "an unbounded wall can only rotate about its own normal or axis",
                ));
            }
        }
        self.motion = m;
        Ok(self)
    }

    /// Largest displacement of any point of the wall that can matter between times `t0` and
    /// `t1` (m): the translation plus the rotation swept at the shape's bounding radius about
    /// the centre (zero for rotation of a surface of revolution about its own axis).
    pub(crate) fn displacement_bound(&self, t0: f64, t1: f64) -> f64 {
        if self.motion.is_static() {
            return 0.0;
        }
        let m = &self.motion;
        let shift = (m.shift(t1) - m.shift(t0)).length();
        let w = m.angular_velocity.length();
        if w == 0.0 {
            return shift;
        }
        let radius = match &self.shape {
            WallShape::Plane { .. } => 0.0,
            WallShape::Rect { center, half, .. } => (*center - m.center).length() + half[0].hypot(half[1]),
            WallShape::Revolution { base, axis, r0, h0, r1, h1, .. } => {
                let on_axis = m.angular_velocity.cross(*axis).length() <= 1e-12 * w
                    && (m.center - *base).cross(*axis).length() <= 1e-12 * (1.0 + base.length());
                if on_axis {
                    0.0
                } else {
                    (*base - m.center).length() + r0.max(*r1) + h0.abs().max(h1.abs())
                }
            }
            WallShape::Mesh(mesh) => m.center.length() + mesh.bounding_radius,
        };
        shift + (w * (t1 - t0)).min(2.0) * radius
    }

    fn to_body(&self, x: DVec3, t: f64) -> (DVec3, DQuat) {
        if self.motion.is_static() {
            // A servo wall does not otherwise move (`with_servo`); every other static wall
            // is where it was defined.
            let x = if self.servo.is_some() { x - self.servo_shift(t) } else { x };
            return (x, DQuat::IDENTITY);
        }
        let m = &self.motion;
        let q = m.rotation(t);
        (m.center + q.inverse() * (x - m.center - m.shift(t)), q)
    }

    fn surface_velocity(&self, point: DVec3, t: f64) -> DVec3 {
        if self.motion.is_static() {
            return DVec3::ZERO;
        }
        let m = &self.motion;
        m.shift_velocity(t) + m.angular_velocity.cross(point - m.center - m.shift(t))
    }

    /// The same wall steered by `servo` along its normal (towards the particles when the
    /// load is short of the target). Planes and rectangles that do not otherwise move.
    pub fn with_servo(mut self, servo: Servo) -> Result<Self> {
        if !matches!(self.shape, WallShape::Plane { .. } | WallShape::Rect { .. }) {
            return Err(invalid("wall", "servo", 0.0, "only a plane or a rectangle can be a servo wall"));
        }
        if !self.motion.is_static() {
            return Err(invalid("wall", "servo", 0.0, "a servo wall cannot also have a motion"));
        }
        self.servo = Some(servo);
        Ok(self)
    }

    /// The unit normal of a plane or rectangle (towards the particles; `None` for the other
    /// shapes).
    pub fn flat_normal(&self) -> Option<DVec3> {
        match &self.shape {
            WallShape::Plane { normal, .. } | WallShape::Rect { normal, .. } => Some(*normal),
            _ => None,
        }
    }

    /// How far a servo has moved the wall by time `t` (zero for a wall without one).
    pub fn servo_shift(&self, t: f64) -> DVec3 {
        let Some(s) = &self.servo else { return DVec3::ZERO };
        self.flat_normal().map_or(DVec3::ZERO, |n| s.offset_at(t) * n)
    }

    /// Where a plane or rectangle that does not rotate stands at time `t`: a point of it and
    /// its normal (`None` for the other shapes, or a rotating one).
    pub fn plane_at(&self, t: f64) -> Option<(DVec3, DVec3)> {
        let (point, normal) = match &self.shape {
            WallShape::Plane { point, normal } => (*point, *normal),
            WallShape::Rect { center, normal, .. } => (*center, *normal),
            _ => return None,
        };
        (self.motion.angular_velocity == DVec3::ZERO)
            .then(|| (point + self.motion.shift(t) + self.servo_shift(t), normal))
    }

    /// The load on the wall along its normal from the force `f` the particles exert on it
    /// (N; positive when they push it back).
    pub fn normal_load(&self, f: DVec3) -> f64 {
        self.flat_normal().map_or(0.0, |n| -f.dot(n))
    }

    /// With a conveyor surface sliding at `velocity` (m/s, in the wall's body frame; only its
    /// part tangent to the surface at a contact counts): see [`Wall::conveyor`].
    pub fn with_conveyor(mut self, velocity: DVec3) -> Result<Self> {
        self.conveyor = finite("wall", "conveyor velocity", velocity)?;
        Ok(self)
    }

    /// Angular velocity of the wall (rad/s).
    pub fn angular_velocity(&self) -> DVec3 {
        self.motion.angular_velocity
    }

    /// Signed distance, unit normal and closest point (body frame) of the analytic shapes;
    /// `None` for a mesh.
    fn analytic(&self, xb: DVec3) -> Option<(f64, DVec3, DVec3)> {
        Some(match &self.shape {
            WallShape::Plane { point, normal } => {
                let d = (xb - *point).dot(*normal);
                (d, *normal, xb - d * *normal)
            }
            WallShape::Rect { center, normal, u, half } => {
                let v = normal.cross(*u);
                let r = xb - *center;
                let (a, b) = (r.dot(*u).clamp(-half[0], half[0]), r.dot(v).clamp(-half[1], half[1]));
                let p = *center + a * *u + b * v;
                let d = (xb - p).length();
                (d, if d > 1e-15 { (xb - p) / d } else { *normal }, p)
            }
            WallShape::Revolution { base, axis, r0, h0, r1, h1, inside } => {
                let rel = xb - *base;
                let h = rel.dot(*axis);
                let radial = rel - h * *axis;
                let rho = radial.length();
                let e_r = if rho > 1e-15 { radial / rho } else { axis.any_orthonormal_vector() };
                // Closest point of the generator segment (r0, h0)–(r1, h1) in the (ρ, h) plane;
                // an unbounded cylinder's generator is the line ρ = r0. `on_rim`: the closest
                // point is an end circle, where the surface is open: the distance to it is
                // unsigned, like a mesh edge.
                let unbounded = h0.is_infinite() || h1.is_infinite();
                let (gr, gh) = if unbounded { (0.0, 1.0) } else { (r1 - r0, h1 - h0) };
                let (s, cr, on_rim) = if unbounded {
                    (h.clamp(*h0, *h1), *r0, h < *h0 || h > *h1)
                } else {
                    let t = ((rho - r0) * gr + (h - h0) * gh) / (gr * gr + gh * gh);
                    let tc = t.clamp(0.0, 1.0);
                    (h0 + tc * gh, r0 + tc * gr, !(0.0..=1.0).contains(&t))
                };
                let (dr, dh) = (rho - cr, h - s);
                let dist = dr.hypot(dh);
                // Normal of the generator towards the particles' side.
                let l = gr.hypot(gh);
                let (pr, ph) = (gh / l, -gr / l); // outward (increasing ρ) perpendicular
                let (nr, nh) = if *inside { (-pr, -ph) } else { (pr, ph) };
                let side = dr * nr + dh * nh;
                let (n2r, n2h) = if dist > 1e-15 { (dr / dist, dh / dist) } else { (nr, nh) };
                // Past the surface (the centre on the wrong side): push back towards the inside.
                // A flat ring (gh = 0) is a thin plate with grains on both sides (a silo floor
                // with the jet under its orifice): unsigned, like a mesh.
                let two_sided = gh == 0.0;
                let (n2r, n2h, d) =
                    if side < 0.0 && !on_rim && !two_sided { (-n2r, -n2h, -dist) } else { (n2r, n2h, dist) };
                (d, n2r * e_r + n2h * *axis, *base + s * *axis + cr * e_r)
            }
            WallShape::Mesh(_) => return None,
        })
    }

    /// The contacts of a sphere centred at `x` at time `t`: for analytic shapes exactly one
    /// (whatever the distance), for meshes every surface patch closer than `reach` among the
    /// triangles `cands` (see [`TriMesh::contacts`]).
    pub fn contacts(&self, x: DVec3, t: f64, reach: f64, cands: &[u32], out: &mut Vec<WallContact>) {
        let (xb, q) = self.to_body(x, t);
        let start = out.len();
        let push = |(d, nb, pb): (f64, DVec3, DVec3), out: &mut Vec<WallContact>| {
            out.push(WallContact { distance: d, normal: nb, point: pb, velocity: DVec3::ZERO });
        };
        match &self.shape {
            WallShape::Mesh(mesh) => MESH_SCRATCH.with(|buf| {
                let mut found = buf.borrow_mut();
                found.clear();
                mesh.contacts(xb, reach, cands, &mut found);
                for c in found.iter() {
                    push((c.distance, c.normal, c.point), out);
                }
            }),
            _ => push(self.analytic(xb).expect("an analytic shape"), out),
        }
        if !self.motion.is_static() {
            let m = self.motion;
            for c in &mut out[start..] {
                c.normal = q * c.normal;
                c.point = m.center + m.shift(t) + q * (c.point - m.center);
                c.velocity = self.surface_velocity(c.point, t);
            }
        }
        if let (Some(servo), Some(n)) = (&self.servo, self.flat_normal()) {
            let (shift, v) = (servo.offset_at(t) * n, servo.speed * n);
            for c in &mut out[start..] {
                c.point += shift;
                c.velocity += v;
            }
        }
        if self.conveyor != DVec3::ZERO {
            let belt = q * self.conveyor;
            for c in &mut out[start..] {
                c.velocity += belt - belt.dot(c.normal) * c.normal;
            }
        }
    }

    /// Mesh triangles that may come within `reach` of `x` at time `t` (empty for other shapes).
    pub(crate) fn candidates(&self, x: DVec3, t: f64, reach: f64, out: &mut Vec<u32>) {
        if let WallShape::Mesh(mesh) = &self.shape {
            let (xb, _) = self.to_body(x, t);
            let from = out.len();
            mesh.candidates(xb, reach, out);
            mesh.prune(xb, reach, out, from);
        }
    }

    /// True for a mesh wall.
    pub fn is_mesh(&self) -> bool {
        matches!(self.shape, WallShape::Mesh(_))
    }

    /// Signed distance from `x` to the nearest point of the surface at time `t` (analytic
    /// shapes; for a mesh, the nearest of the given candidates, infinity without any).
    pub fn distance(&self, x: DVec3, t: f64, cands: &[u32]) -> f64 {
        let (xb, _) = self.to_body(x, t);
        if let Some((d, _, _)) = self.analytic(xb) {
            return d;
        }
        let mut out = Vec::new();
        self.contacts(x, t, f64::INFINITY, cands, &mut out);
        out.iter().map(|c| c.distance).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(w: &Wall, x: DVec3, t: f64) -> WallContact {
        let mut v = Vec::new();
        w.contacts(x, t, 1.0, &[], &mut v);
        v[0]
    }

    #[test]
    fn cylinder_inside_and_outside() {
        let m = MaterialId(0);
        let c = Wall::cylinder(DVec3::ZERO, DVec3::Z, 1.0, [f64::NEG_INFINITY, f64::INFINITY], true, m).unwrap();
        let k = one(&c, DVec3::new(0.8, 0.0, 5.0), 0.0);
        assert!((k.distance - 0.2).abs() < 1e-12 && (k.normal + DVec3::X).length() < 1e-12);
        let k = one(&c, DVec3::new(1.1, 0.0, 0.0), 0.0);
        assert!((k.distance + 0.1).abs() < 1e-12 && (k.normal + DVec3::X).length() < 1e-12, "behind the wall: {k:?}");
        let o = Wall::cylinder(DVec3::ZERO, DVec3::Z, 1.0, [0.0, 2.0], false, m).unwrap();
        let k = one(&o, DVec3::new(0.0, 1.5, 1.0), 0.0);
        assert!((k.distance - 0.5).abs() < 1e-12 && (k.normal - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn open_ends_are_rims_not_half_spaces() {
        // Falling out through a hopper's orifice (radius 12 mm at h = 0): no contact.
        let w = Wall::cone(DVec3::ZERO, DVec3::Z, [0.012, 0.03], [0.0, 0.018], true, MaterialId(0)).unwrap();
        let k = one(&w, DVec3::new(0.0073, 0.0, -0.0048), 0.0);
        assert!(k.distance > 0.006, "{k:?}");
    }

    #[test]
    fn cone_distance_is_perpendicular_to_its_generator() {
        // A 45° hopper: radius 1 at h = 1 down to 0 at h = 0 (apex at the origin).
        let w = Wall::cone(DVec3::ZERO, DVec3::Z, [0.0, 1.0], [0.0, 1.0], true, MaterialId(0)).unwrap();
        let k = one(&w, DVec3::new(0.0, 0.0, 0.5), 0.0);
        assert!((k.distance - 0.5 / 2f64.sqrt()).abs() < 1e-12, "{k:?}");
        let n = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let k = one(&w, DVec3::new(0.2, 0.0, 0.5), 0.0);
        assert!((k.normal - n).length() < 1e-12, "{k:?}");
    }

    #[test]
    fn a_conveyor_slides_its_surface_tangentially_and_stays_in_place() {
        let m = MaterialId(0);
        let belt = Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().with_conveyor(DVec3::new(0.3, 0.0, 0.2)).unwrap();
        let k = one(&belt, DVec3::new(0.5, 0.1, 0.1), 7.0);
        // The part along the normal does not count; the geometry has not moved.
        assert_eq!((k.velocity, k.distance), (DVec3::new(0.3, 0.0, 0.0), 0.1));
        // On a cylinder along z, a belt along its axis slides along it wherever it is touched.
        let c = Wall::cylinder(DVec3::ZERO, DVec3::Z, 1.0, [f64::NEG_INFINITY, f64::INFINITY], true, m).unwrap();
        let c = c.with_conveyor(DVec3::new(0.0, 0.0, 2.0)).unwrap();
        let k = one(&c, DVec3::new(0.0, 0.8, 0.0), 0.0);
        assert!((k.velocity - DVec3::new(0.0, 0.0, 2.0)).length() < 1e-15, "{}", k.velocity);
        assert!(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().with_conveyor(DVec3::splat(f64::NAN)).is_err());
    }

    #[test]
    fn moving_plane_reports_its_surface_velocity() {
        let motion = WallMotion { amplitude: 0.01, frequency: 5.0, direction: DVec3::Z, ..Default::default() };
        let w = Wall::plane(DVec3::ZERO, DVec3::Z, MaterialId(0)).unwrap().with_motion(motion).unwrap();
        let t = 0.01;
        let k = one(&w, DVec3::new(0.0, 0.0, 0.1), t);
        let z = 0.01 * (2.0 * std::f64::consts::PI * 5.0 * t).sin();
        assert!((k.distance - (0.1 - z)).abs() < 1e-15);
        let vz = 0.01 * 2.0 * std::f64::consts::PI * 5.0 * (2.0 * std::f64::consts::PI * 5.0 * t).cos();
        assert!((k.velocity.z - vz).abs() < 1e-12);
        // Rotation of an infinite plane about an in-plane axis is refused.
        let spin = WallMotion { angular_velocity: DVec3::X, ..Default::default() };
        assert!(Wall::plane(DVec3::ZERO, DVec3::Z, MaterialId(0)).unwrap().with_motion(spin).is_err());
    }

    #[test]
    fn rotating_drum_surface_moves_tangentially() {
        let motion = WallMotion { angular_velocity: DVec3::Y * 2.0, ..Default::default() };
        let w = Wall::cylinder(DVec3::ZERO, DVec3::Y, 0.1, [f64::NEG_INFINITY, f64::INFINITY], true, MaterialId(0))
            .unwrap()
            .with_motion(motion)
            .unwrap();
        let k = one(&w, DVec3::new(0.0, 0.0, -0.09), 0.3);
        assert!((k.distance - 0.01).abs() < 1e-12);
        assert!((k.velocity - DVec3::new(-0.2, 0.0, 0.0)).length() < 1e-12, "{:?}", k.velocity);
        assert_eq!(w.displacement_bound(0.0, 1.0), 0.0);
    }
}
