//! Velocity Verlet for translation and rotation (Allen & Tildesley, Computer Simulation of
//! Liquids, 2nd ed. 2017, eq. 3.13–3.15): half kick, drift, forces, half kick.
//! Spheres have an isotropic inertia tensor, so ω̇ = T/I exactly; the orientation quaternion
//! is advanced by the exact rotation exp(ω Δt) of the half-step angular velocity.

use glam::DQuat;

use crate::particles::Particles;

/// v += h F/m, ω += h T/I for every free particle. Returns the index of the first particle
/// whose velocity became non-finite.
pub(crate) fn kick(p: &mut Particles, h: f64) -> Option<usize> {
    let mut bad = None;
    for i in 0..p.len() {
        if p.fixed[i] {
            continue;
        }
        p.velocity[i] += p.force[i] * (h * p.inv_mass[i]);
        p.omega[i] += p.torque[i] * (h * p.inv_inertia[i]);
        if bad.is_none() && !(p.velocity[i].is_finite() && p.omega[i].is_finite()) {
            bad = Some(i);
        }
    }
    bad
}

/// x += Δt v, q ← exp(ω Δt) q. Returns the index of the first non-finite position.
pub(crate) fn drift(p: &mut Particles, dt: f64) -> Option<usize> {
    let mut bad = None;
    for i in 0..p.len() {
        if p.fixed[i] {
            continue;
        }
        p.position[i] += p.velocity[i] * dt;
        let w = p.omega[i];
        if w != glam::DVec3::ZERO {
            p.orientation[i] = (DQuat::from_scaled_axis(w * dt) * p.orientation[i]).normalize();
        }
        if bad.is_none() && !p.position[i].is_finite() {
            bad = Some(i);
        }
    }
    bad
}
