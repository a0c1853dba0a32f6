//! A bed of 4000 spheres settling on a floor: an analytic plane against a triangle mesh of
//! about 10⁵ triangles. Prints particle-steps per second and the share of the wall stage, so
//! that the cost of finding triangles through the grid can be compared in one run.
//!
//! `cargo bench -p talus --bench mesh_floor`

use std::time::Instant;

use talus::glam::DVec3;
use talus::wall::TriMesh;
use talus::{Material, ParticleSpec, SimConfig, Simulation, Wall};

fn floor_mesh(n: usize, side: f64) -> TriMesh {
    TriMesh::flat_square(DVec3::ZERO, side, n).expect("valid mesh")
}

fn bed(mesh: Option<&TriMesh>) -> Simulation {
    let mut sim = Simulation::new(SimConfig::new(4e-6).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
    let m = sim.add_material(Material::new("glass", 5e7, 0.24, 2500.0, 0.5, 0.4)).unwrap();
    let floor = match mesh {
        Some(t) => Wall::mesh(t.clone(), m),
        None => Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap(),
    };
    sim.add_wall(floor).unwrap();
    let side = 0.1;
    for (p, n) in [
        (DVec3::X * -0.5 * side, DVec3::X),
        (DVec3::X * 0.5 * side, -DVec3::X),
        (DVec3::Y * -0.5 * side, DVec3::Y),
        (DVec3::Y * 0.5 * side, -DVec3::Y),
    ] {
        sim.add_wall(Wall::plane(p, n, m).unwrap()).unwrap();
    }
    let r = 1e-3;
    let a = 2.2 * r;
    let per_side = (0.09 / a) as usize;
    let mut k = 0;
    'fill: for iz in 0.. {
        for iy in 0..per_side {
            for ix in 0..per_side {
                if k == 4000 {
                    break 'fill;
                }
                let x = DVec3::new(-0.045 + ix as f64 * a, -0.045 + iy as f64 * a, 1.1 * r + iz as f64 * a);
                sim.add_particle(ParticleSpec::new(x, r * (0.95 + 0.05 * ((k * 7919) % 100) as f64 / 100.0), m))
                    .unwrap();
                k += 1;
            }
        }
    }
    sim
}

fn main() {
    // 224² squares = 100 352 triangles, once over 1 m² (triangles 4.5 mm, like the grains,
    // the bed touching 1 % of them) and once over the bed's 0.1 m × 0.1 m alone (triangles
    // 0.45 mm, much finer than the 2 mm grains: the worst case).
    let wide = floor_mesh(224, 1.0);
    let fine = floor_mesh(224, 0.1);
    println!("mesh floors: {} triangles each", wide.triangles.len());
    for (name, m) in [("analytic plane", None), ("mesh, 4.5 mm", Some(&wide)), ("mesh, 0.45 mm", Some(&fine))] {
        let mut sim = bed(m);
        sim.run(20_000).unwrap(); // settle
        let t0 = Instant::now();
        let w0 = sim.timers().wall_forces;
        let steps = 5_000;
        sim.run(steps).unwrap();
        let secs = t0.elapsed().as_secs_f64();
        let wall = (sim.timers().wall_forces - w0).as_secs_f64();
        let n = sim.particles().len() as f64;
        println!(
            "{name:<15} {:.3e} particle-steps/s, wall stage {:.0} % of the step, {} contacts",
            n * steps as f64 / secs,
            100.0 * wall / secs,
            sim.contact_count()
        );
    }
}
