//! A dilute granular gas sheared by Lees–Edwards images (Lees & Edwards, J. Phys. C 5 (1972)
//! 1921): started with no mean flow, it develops the uniform shear profile
//! v_flow = γ̇ (z − z_c), whose slope is the imposed rate and which runs on through the sliding
//! faces without a jump (the flow just above the top face is the flow at the floor plus the
//! images' speed γ̇ L_z). Inelastic collisions (e = 0.9) balance the shear heating, so the gas
//! reaches a steady temperature (Campbell, Annu. Rev. Fluid Mech. 22 (1990) 57).

use glam::DVec3;

use super::{unit, Check, Tolerance};
use crate::boundary::Shear;
use crate::error::Result;
use crate::insert::{rng, Region};
use crate::material::Material;
use crate::sim::{ParticleSpec, SimConfig, Simulation};

/// The box (m): flow along x, vorticity y, gradient z.
const BOX: DVec3 = DVec3::new(0.012, 0.008, 0.008);
const RADIUS: f64 = 0.5e-3;
/// Shear rate γ̇ (1/s).
const RATE: f64 = 50.0;
const DT: f64 = 5e-6;
/// Layers across the gradient that the profile is measured in.
const LAYERS: usize = 8;

/// 175 grains (solid fraction 0.12) on a lattice with random velocities of up to 0.05 m/s
/// and no mean flow, in a box sheared at [`RATE`] along x across z.
fn sheared_gas() -> Result<Simulation> {
    let mut cfg = SimConfig::new(DT);
    cfg.domain = Some(Region { min: DVec3::ZERO, max: BOX });
    cfg.periodic = [true, true, true];
    cfg.shear = Some(Shear { flow: 0, gradient: 2, rate: RATE });
    let mut sim = Simulation::new(cfg)?;
    let m = sim.add_material(Material::new("grain", 1e7, 0.3, 2500.0, 0.9, 0.3))?;
    let mut g = rng(5);
    let a = 1.6e-3;
    for ix in 0..7 {
        for iy in 0..5 {
            for iz in 0..5 {
                let x = (DVec3::new(ix as f64, iy as f64, iz as f64) + 0.5) * a;
                sim.add_particle(ParticleSpec::new(x, RADIUS, m).velocity(unit(&mut g) * 0.05))?;
            }
        }
    }
    Ok(sim)
}

/// A straight line through (zₖ, vₖ) by least squares: (slope, value at z = 0).
fn fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (sz, sv) = points.iter().fold((0.0, 0.0), |(a, b), &(z, v)| (a + z, b + v));
    let (mz, mv) = (sz / n, sv / n);
    let (szz, szv) =
        points.iter().fold((0.0, 0.0), |(a, b), &(z, v)| (a + (z - mz) * (z - mz), b + (z - mz) * (v - mv)));
    let slope = szv / szz;
    (slope, mv - slope * mz)
}

/// The gas sheared for 1.5 s (75 strains from no mean flow), then
/// its mean flow velocity in each of [`LAYERS`] layers across z over the next 4 s (the slope of
/// a shorter average scatters by 1.5 % from one seed to another, of this one by 0.3 %): the
/// slope against γ̇ (2 %), and the jump across the faces, v(top face) − v(floor) − γ̇ L_z from
/// lines through the three layers at each face, against 0 (2 % of γ̇ L_z).
pub fn lees_edwards_gas() -> Result<Vec<Check>> {
    let mut sim = sheared_gas()?;
    sim.run((1.5 / DT) as u64)?;
    let (mut sum, mut count) = ([0.0; LAYERS], [0.0; LAYERS]);
    let h = BOX.z / LAYERS as f64;
    for _ in 0..4000 {
        sim.run(200)?;
        let p = sim.particles();
        for (x, v) in p.positions().iter().zip(p.velocities()) {
            let k = ((x.z / h) as usize).min(LAYERS - 1);
            sum[k] += v.x;
            count[k] += 1.0;
        }
    }
    let profile: Vec<(f64, f64)> = (0..LAYERS).map(|k| ((k as f64 + 0.5) * h, sum[k] / count[k])).collect();
    let (slope, _) = fit(&profile);
    let (s_low, v_low) = fit(&profile[..3]);
    let (s_top, v_top) = fit(&profile[LAYERS - 3..]);
    let u = RATE * BOX.z;
    let jump = (v_top + s_top * BOX.z) - (v_low + s_low * 0.0) - u;
    Ok(vec![
        Check::new("lees-edwards gas", "profile slope (1/s)", RATE, slope, Tolerance::Relative(0.02)),
        Check::new(
            "lees-edwards gas",
            "flow jump across the sliding faces (m/s)",
            0.0,
            jump,
            Tolerance::Absolute(0.02 * u),
        ),
    ])
}
