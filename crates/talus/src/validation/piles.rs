//! A small bulk check: a column of grains in the corner of two walls collapses into a
//! quarter heap. Rolling resistance and cohesion both make the heap steeper (Zhou et al.,
//! Powder Technol. 125 (2002) 45 for rolling friction; cohesive powders stand steeper).

use glam::DVec3;
use rand::RngExt;

use super::{Check, Tolerance};
use crate::contact::{CohesionModel, ContactLaw, RollingModel};
use crate::error::Result;
use crate::insert::{lattice, rng, Region, SizeDistribution};
use crate::material::Material;
use crate::sim::{ParticleSpec, SimConfig, Simulation};
use crate::wall::Wall;

const R: f64 = 2e-3;

/// Collapses a 5 × 5 × 12 column (300 grains) against the walls x = 0 and y = 0 and returns
/// the heap's angle in degrees, atan(H/L) with H the top of the heap and L the radius
/// (from the corner) that holds 95 % of the grains.
fn heap_angle(law: ContactLaw, mu_r: f64) -> Result<f64> {
    let mat = Material::new("grain", 5e6, 0.3, 2500.0, 0.3, 0.5).with_rolling_friction(mu_r);
    let mut sim = Simulation::new(SimConfig::new(2e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(law))?;
    let m = sim.add_material(mat)?;
    for n in [DVec3::Z, DVec3::X, DVec3::Y] {
        sim.add_wall(Wall::plane(DVec3::ZERO, n, m)?)?;
    }
    // A loose lattice with random lateral offsets, so that the column is not a set of
    // perfectly balanced vertical stacks.
    let a = 2.2 * R;
    let region = Region { min: DVec3::ZERO, max: DVec3::new(5.0 * a, 5.0 * a, 12.0 * a) };
    let sizes = SizeDistribution::Uniform { min: 0.95 * R, max: R };
    let mut g = rng(17);
    for p in lattice(&region, &sizes, Some(a), None, 0.0, &mut g, "column")? {
        let jitter = DVec3::new(g.random_range(-0.08..0.08), g.random_range(-0.08..0.08), 0.0) * R;
        sim.add_particle(ParticleSpec::new(p.position + jitter, p.radius, m))?;
    }
    sim.run(50_000)?; // 1 s
    let p = sim.particles();
    let h = p.positions().iter().zip(p.radii()).map(|(x, r)| x.z + r).fold(0.0, f64::max);
    let mut reach: Vec<f64> = p.positions().iter().map(|x| x.truncate().length()).collect();
    reach.sort_by(f64::total_cmp);
    let l = reach[(0.95 * reach.len() as f64) as usize] + R;
    Ok((h / l).atan().to_degrees())
}

pub(super) fn pile_steepness() -> Result<Vec<Check>> {
    let plain = heap_angle(ContactLaw::hertz_mindlin(), 0.0)?;
    let rolling = heap_angle(ContactLaw::hertz_mindlin().with_rolling(RollingModel::Epsd { damping_ratio: 0.3 }), 0.2)?;
    let cohesive =
        heap_angle(ContactLaw::hertz_mindlin().with_cohesion(CohesionModel::Sjkr { energy_density: 3e5 }), 0.0)?;
    Ok(vec![
        Check::new(
            "pile / rolling resistance",
            "heap angle (deg) at least plain + 5",
            plain + 5.0,
            rolling,
            Tolerance::AtLeast,
        ),
        Check::new(
            "pile / cohesion (SJKR)",
            "heap angle (deg) at least plain + 5",
            plain + 5.0,
            cohesive,
            Tolerance::AtLeast,
        ),
    ])
}
