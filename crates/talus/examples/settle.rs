//! Pours a small column of glass beads onto a steel floor and prints how it settles.
//!
//! Run with `cargo run --release -p talus --example settle`.

use talus::glam::DVec3;
use talus::{ContactLaw, Material, ParticleSpec, SimConfig, Simulation, Wall};

fn main() -> Result<(), talus::TalusError> {
    let r = 1e-3;
    let cfg = SimConfig::new(4e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
    let mut sim = Simulation::new(cfg)?;
    // Glass beads with the stiffness lowered from 6.3e10 Pa to 1e8 Pa, the usual DEM trade
    // (25x larger stable step; bulk behaviour barely changes), on a steel floor.
    let glass = sim.add_material(Material::new("glass", 1e8, 0.24, 2500.0, 0.9, 0.4))?;
    let steel = sim.add_material(Material::new("steel", 2.0e11, 0.29, 7800.0, 0.8, 0.3))?;
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, steel)?)?;
    for (p, n) in [(DVec3::new(-0.006, 0.0, 0.0), DVec3::X), (DVec3::new(0.006, 0.0, 0.0), -DVec3::X)] {
        sim.add_wall(Wall::plane(p, n, steel)?)?;
    }
    for (p, n) in [(DVec3::new(0.0, -0.006, 0.0), DVec3::Y), (DVec3::new(0.0, 0.006, 0.0), -DVec3::Y)] {
        sim.add_wall(Wall::plane(p, n, steel)?)?;
    }
    let mut k = 0.0_f64;
    for iz in 0..8 {
        for iy in 0..5 {
            for ix in 0..5 {
                k += 1.0;
                let jitter = 0.1 * r * (k * 0.618).fract();
                let x = DVec3::new(
                    -0.0045 + ix as f64 * 2.2 * r + jitter,
                    -0.0045 + iy as f64 * 2.2 * r,
                    0.002 + iz as f64 * 2.2 * r,
                );
                sim.add_particle(ParticleSpec::new(x, r * (0.9 + 0.2 * (k * 0.377).fract()), glass))?;
            }
        }
    }
    let crit = sim.critical_step()?.expect("particles exist");
    println!(
        "{} particles, dt = {:.2e} s (critical {:.2e} s: {})",
        sim.particles().len(),
        sim.config().dt,
        crit.dt,
        crit.limiter
    );
    for _ in 0..10 {
        sim.run(5_000)?;
        let (kt, kr) = sim.kinetic_energy();
        println!(
            "t = {:.3} s  kinetic {:.3e} J  rotational {:.3e} J  contacts {}  floor force {:.4} N",
            sim.time(),
            kt,
            kr,
            sim.contact_count(),
            sim.wall_forces()[0].z
        );
    }
    let weight: f64 = sim.particles().masses().iter().sum::<f64>() * 9.81;
    println!("weight {weight:.4} N; neighbour rebuilds {}; timers {:?}", sim.neighbor_rebuilds(), sim.timers());
    Ok(())
}
