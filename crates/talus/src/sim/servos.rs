//! The servo walls' steering ([`crate::wall::servo`]): after each step's force evaluation,
//! every servo wall sets its speed from the load the grains put on it; and a sheared box's
//! servo on its gradient length, which holds the normal stress on the shear plane.

use super::Simulation;
use crate::error::{Result, TalusError};
use crate::wall::Servo;

impl Simulation {
    /// The normal load on each wall from this simulation's particles (N; zero for a wall
    /// without a servo), from the last force evaluation. A distributed driver sums it over
    /// its processes before [`Simulation::steer_servos`].
    pub fn servo_loads(&self) -> Vec<f64> {
        let forces = &self.last.wall_force;
        self.walls.iter().zip(forces).map(|(w, f)| if w.servo.is_some() { w.normal_load(*f) } else { 0.0 }).collect()
    }

    /// Steers every servo wall by its `loads` (one per wall, the whole system's) at the
    /// current time.
    pub fn steer_servos(&mut self, loads: &[f64]) {
        let t = self.time;
        let areas: Vec<Option<f64>> = self.walls.iter().map(|w| self.face_area(w, t)).collect();
        for ((w, load), area) in self.walls.iter_mut().zip(loads).zip(areas) {
            if let Some(s) = w.servo.as_mut() {
                if let (Some((pressure, _)), Some(area)) = (s.face, area) {
                    s.target = pressure * area;
                }
                s.steer(*load, t);
            }
        }
    }

    /// The area (m²) of the face a servo wall's pressure acts on at time `t`: the product of
    /// the spacings of its two pairs of facing planes; `None` without a face.
    fn face_area(&self, w: &crate::Wall, t: f64) -> Option<f64> {
        let (_, pairs) = w.servo.as_ref()?.face?;
        let spacing = |[a, b]: [usize; 2]| {
            let ((pa, na), (pb, _)) = (self.walls.get(a)?.plane_at(t)?, self.walls.get(b)?.plane_at(t)?);
            Some((pb - pa).dot(na))
        };
        Some(spacing(pairs[0])? * spacing(pairs[1])?)
    }

    /// Each servo wall where a backend moved it, at the current time.
    pub(crate) fn place_device_servos(&mut self, servos: &[crate::backend::DeviceServo]) -> Result<()> {
        let now = self.time;
        for d in servos {
            let servo = self.walls.get_mut(d.wall as usize).and_then(|w| w.servo.as_mut());
            let Some(servo) = servo else {
                return Err(TalusError::Setup(format!("state from the device: wall {} has no servo", d.wall)));
            };
            (servo.offset, servo.speed, servo.since, servo.load, servo.flips) =
                (d.offset, d.speed, now, d.load, d.flips);
        }
        Ok(())
    }

    /// True when some wall has a servo.
    pub fn has_servos(&self) -> bool {
        self.walls.iter().any(|w| w.servo.is_some())
    }

    /// A serial step's steering: by this simulation's own loads.
    pub(super) fn steer_own_servos(&mut self) -> Result<()> {
        if self.has_servos() {
            let loads = self.servo_loads();
            self.steer_servos(&loads);
        }
        self.steer_box()
    }

    /// Holds the normal stress on a sheared box's shear plane at `pressure` (Pa) by moving
    /// its top face (the gradient length changes; the grains are not remapped): a servo of
    /// the walls' control law ([`crate::wall::servo`]) on the load σ_gg A over the plane's
    /// area A = L_f L_v, with speed limit `max_speed` (m/s), `gain` (m/(N s); `None`: v_max
    /// over the target load) and `ramp` (s). The box's stress is measured after every force
    /// evaluation, which costs a second pass over the contacts.
    pub fn hold_shear_pressure(&mut self, pressure: f64, max_speed: f64, gain: Option<f64>, ramp: f64) -> Result<()> {
        let Some(area) = self.shear_plane_area() else {
            return Err(TalusError::Setup("a shear pressure needs a box sheared by Lees-Edwards images".into()));
        };
        let mut servo = Servo::new(pressure * area, max_speed)?.ramp(ramp)?;
        if let Some(g) = gain {
            servo = servo.with_gain(g)?;
        }
        self.box_servo = Some(servo);
        Ok(())
    }

    /// The servo on a sheared box's gradient length, if it has one (its offset: how far the
    /// top face moved down, m).
    pub fn box_servo(&self) -> Option<&Servo> {
        self.box_servo.as_ref()
    }

    /// The area of a sheared box's shear plane, L_f L_v (m²; the gradient length does not
    /// enter it, so a servo on that length leaves it as it is); `None` without shear.
    fn shear_plane_area(&self) -> Option<f64> {
        let (s, d) = (self.config.shear?, self.config.domain?);
        let len = d.max - d.min;
        Some(len[s.flow] * len[3 - s.flow - s.gradient])
    }

    /// Steers a sheared box's gradient length by the normal stress on its shear plane; fails
    /// when the length has fallen to twice the interaction cut-off, where a grain would
    /// touch two images of another (as the set-up refuses such a box).
    fn steer_box(&mut self) -> Result<()> {
        let (Some(shear), Some(area)) = (self.config.shear, self.shear_plane_area()) else {
            return Ok(());
        };
        // Only a box with a servo pays for the pass over the contacts.
        let Some(stress) = self.box_servo.as_ref().and_then(|_| self.box_stress()) else {
            return Ok(());
        };
        let t = self.time;
        let length = self.neighbors.periodic().mark(t)[1];
        let cut = 2.0 * self.particles.max_radius() + self.neighbors.skin() + self.neighbors.range();
        if length <= 2.0 * cut {
            let reason = format!(
                "the sheared box's servo closed its gradient length to {length:.4e} m, within twice the interaction \
                 cut-off ({cut:.4e} m): hold a lower pressure or shear more grains"
            );
            // The run cannot go on: later steps refuse as this one does.
            let e = TalusError::Setup(reason);
            self.failed = Some(e.clone());
            return Err(e);
        }
        let servo = self.box_servo.as_mut().expect("checked above");
        servo.steer(stress.component(shear.gradient, shear.gradient) * area, t);
        // Towards the grains is down: the length shrinks at the servo's speed.
        self.neighbors.steer_box(t, -servo.speed);
        Ok(())
    }
}
