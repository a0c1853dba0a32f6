//! Restitution and damping: the damping ratio of a requested coefficient of restitution, and
//! its numerical calibration when the normal force is clipped at zero.

use super::{ContactLaw, SQRT_5_6};

use crate::error::{Result, TalusError};

/// Damping ratio β' = −ln e / √(ln² e + π²) ∈ [0, 1] of a spring–dashpot with restitution e
/// (the damped harmonic oscillator; Schwager & Pöschel 2008, eq. 4; β = −β' in LIGGGHTS).
pub fn damping_ratio(e: f64) -> f64 {
    if e <= 0.0 {
        1.0
    } else if e >= 1.0 {
        0.0
    } else {
        let l = e.ln();
        -l / (l * l + std::f64::consts::PI * std::f64::consts::PI).sqrt()
    }
}

/// Restitution of a normal impact for damping ratio `beta` under `law`, found by integrating
/// the dimensionless collision (m* = 1, impact speed 1, kₙ = 1 or E*√R* = 1; both laws are
/// scale-free in velocity, so e depends on β' alone) with classical RK4.
/// With clipping the bodies separate when the normal force reaches zero while unloading.
pub fn simulated_restitution(hertz: bool, clip: bool, beta: f64) -> f64 {
    let force = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        let f = if hertz {
            (4.0 / 3.0) * x * x.sqrt() + 2.0 * SQRT_5_6 * beta * (2.0 * x.sqrt()).sqrt() * v
        } else {
            x + 2.0 * beta * v
        };
        if clip && f < 0.0 {
            0.0
        } else {
            f
        }
    };
    let acc = |x: f64, v: f64| -force(x, v);
    let (mut x, mut v) = (0.0_f64, 1.0_f64);
    let h = 2e-4;
    let mut t = 0.0;
    while t < 1.0e3 {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        t += h;
        if x <= 0.0 {
            return (-v).max(0.0);
        }
        // Clipped and separating: no force acts any more, the exit speed is final.
        if clip && v < 0.0 && force(x, v) == 0.0 {
            return -v;
        }
        // Unclipped overdamped contact creeping back: it never leaves.
        if !clip && v.abs() < 1e-9 && x < 1e-12 {
            return 0.0;
        }
    }
    0.0
}

/// Damping ratio β' that gives restitution `e` under `law`, by bisection on
/// [`simulated_restitution`] when the law clips attractive forces (Schwager & Pöschel 2008
/// show that clipping raises e: unclipped β' for 0.5 gives 0.55), or the closed form
/// [`damping_ratio`] when it does not. Errors when `e` cannot be reached with β' ≤ 10.
pub fn calibrate_damping_ratio(law: &ContactLaw, e: f64, pair: &str) -> Result<f64> {
    if !law.clip_attractive {
        return Ok(damping_ratio(e));
    }
    if e >= 1.0 {
        return Ok(0.0);
    }
    let hertz = law.is_hertz();
    let beta_max = 10.0;
    let e_min = simulated_restitution(hertz, true, beta_max);
    if e < e_min {
        return Err(TalusError::Calibration {
            pair: pair.into(),
            problem: format!(
                "restitution {e} cannot be reached with clip_attractive = true (the lowest \
                 reachable is {e_min:.4}); raise the restitution or switch clipping off"
            ),
        });
    }
    let (mut lo, mut hi) = (0.0, beta_max);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if simulated_restitution(hertz, true, mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-7 {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unclipped_closed_form_matches_integration() {
        for &e in &[0.1, 0.3, 0.5, 0.7, 0.9] {
            let b = damping_ratio(e);
            assert!((simulated_restitution(false, false, b) - e).abs() < 1e-4, "linear e={e}");
            assert!((simulated_restitution(true, false, b) - e).abs() < 1e-4, "hertz e={e}");
        }
    }

    #[test]
    fn clipping_raises_restitution_as_schwager_poschel() {
        // VALIDATION.md section 2: unclipped formula under clipping yields 0.397/0.550/0.718/0.902.
        for &(e, clipped) in &[(0.3, 0.397), (0.5, 0.550), (0.7, 0.718), (0.9, 0.902)] {
            let got = simulated_restitution(false, true, damping_ratio(e));
            assert!((got - clipped).abs() < 2e-3, "e={e}: {got} vs {clipped}");
        }
    }

    #[test]
    fn calibration_under_clipping_hits_target() {
        for hertz in [false, true] {
            let law =
                if hertz { ContactLaw::hertz_mindlin() } else { ContactLaw::linear(1.0, 1.0) }.with_clipping(true);
            for &e in &[0.2, 0.5, 0.8] {
                let b = calibrate_damping_ratio(&law, e, "test").unwrap();
                assert!((simulated_restitution(hertz, true, b) - e).abs() < 1e-4);
                assert!(b > damping_ratio(e));
            }
        }
    }
}
