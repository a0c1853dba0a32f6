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

/// The unit quaternion of the rotation by the vector `theta` (angle |θ| about θ/|θ|):
/// (cos(|θ|/2), sin(|θ|/2) θ/|θ|). For the small angles of a time step the sine and cosine are
/// their Taylor series to h⁶ (h = |θ|/2 < 10⁻², error below 10⁻¹⁸), which avoids calling them.
#[inline]
fn rotation(theta: glam::DVec3) -> DQuat {
    let h2 = 0.25 * theta.length_squared();
    if h2 < 1e-4 {
        let s = 1.0 - h2 * (1.0 / 6.0) * (1.0 - h2 * (1.0 / 20.0) * (1.0 - h2 * (1.0 / 42.0))); // sin(h)/h
        let c = 1.0 - h2 * 0.5 * (1.0 - h2 * (1.0 / 12.0) * (1.0 - h2 * (1.0 / 30.0))); // cos(h)
        let v = 0.5 * s * theta;
        DQuat::from_xyzw(v.x, v.y, v.z, c)
    } else {
        DQuat::from_scaled_axis(theta)
    }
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
            let q = rotation(w * dt) * p.orientation[i];
            // A product of unit quaternions stays unit to round-off; renormalise (a square
            // root) only once it has drifted by 10⁻¹².
            let n2 = q.length_squared();
            p.orientation[i] = if (n2 - 1.0).abs() > 1e-12 { q / n2.sqrt() } else { q };
        }
        if bad.is_none() && !p.position[i].is_finite() {
            bad = Some(i);
        }
    }
    bad
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_angle_rotation_matches_the_exact_one() {
        for theta in
            [glam::DVec3::new(1e-3, -2e-3, 5e-4), glam::DVec3::new(0.0, 0.0, 0.019), glam::DVec3::new(0.5, 0.1, 0.0)]
        {
            let (a, b) = (rotation(theta), DQuat::from_scaled_axis(theta));
            assert!(
                (a.to_array().iter().zip(b.to_array()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)) < 1e-16,
                "{theta}"
            );
        }
    }
}
