//! Triangle-mesh walls on the device against the CPU engine: contacts on faces, edges,
//! vertices and corners, turning meshes, a floor of a million triangles, a large tilted
//! triangle (part of the GPU test binary, `gpu.rs`).

use glam::DVec3;
use talus::{ContactLaw, Material, ParticleSpec, SimConfig, Simulation, Wall};
use talus_gpu::{GpuOptions, GpuSim};

use super::{gpu, turning_walls_move_spheres_as_on_the_cpu};

/// A rectangle of 2n² triangles in the plane through `center` spanned by `u` and `v`, their
/// normals along u × v.
pub(super) fn mesh_rect(center: DVec3, (u, v): (DVec3, DVec3), half: [f64; 2], n: usize) -> talus::wall::TriMesh {
    let at = |i: usize, j: usize| {
        center + u * half[0] * (2.0 * i as f64 / n as f64 - 1.0) + v * half[1] * (2.0 * j as f64 / n as f64 - 1.0)
    };
    let mut tris = Vec::with_capacity(2 * n * n);
    for i in 0..n {
        for j in 0..n {
            tris.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            tris.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    talus::wall::TriMesh::new(tris).unwrap()
}

/// How many contacts each sphere has with each wall, from a state's wall histories.
fn wall_contacts(state: &talus::backend::DeviceState) -> Vec<((u64, u32), u8)> {
    state.wall_hist.iter().map(|(k, s)| (*k, s.n)).collect()
}

/// A mesh floor of 2 mm triangles with a mesh wall rising from one edge, and a translating
/// mesh ceiling: spheres that land on a face, on an edge between triangles, on a vertex, into
/// the concave corner (two contacts, one per face), over the floor's open edge (one, on the
/// edge), that slide across triangles (their history following the patch by its normal) and
/// that are hit from above. After 40 µs every sphere has as many contacts with each mesh as on
/// the CPU; after 2 ms each one's velocity and spin are the CPU's within 1 % of the scene's
/// scales.
#[test]
fn meshes_catch_spheres_on_faces_edges_and_vertices_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    let r = 1e-3;
    let make = || {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4)).unwrap();
        let mut tris = mesh_rect(DVec3::ZERO, (DVec3::X, DVec3::Y), [6e-3, 6e-3], 6).triangles;
        let side = mesh_rect(DVec3::new(-6e-3, 0.0, 3e-3), (DVec3::Y, DVec3::Z), [6e-3, 3e-3], 3);
        tris.extend(side.triangles);
        sim.add_wall(Wall::mesh(talus::wall::TriMesh::new(tris).unwrap(), m)).unwrap();
        let lid = mesh_rect(DVec3::new(0.0, 0.0, 5e-3), (DVec3::X, DVec3::Y), [1.5e-3, 1.5e-3], 2);
        let slide = talus::wall::WallMotion { velocity: DVec3::new(0.0, 0.0, -0.1), ..Default::default() };
        sim.add_wall(Wall::mesh(lid, m).with_motion(slide).unwrap()).unwrap();
        // Every sphere slides a little, so that each contact has a tangential spring (the CPU
        // keeps no history that is all zeros).
        let down = DVec3::new(0.01, -0.02, -0.2);
        let rest = DVec3::new(-0.01, 0.02, 0.0);
        for (x, v) in [
            (DVec3::new(1.3e-3, 3.7e-3, r + 1e-6), down),
            (DVec3::new(4e-3, 3e-3, r + 1e-6), down),
            (DVec3::new(2e-3, -2e-3, r + 1e-6), down),
            (DVec3::new(-6e-3 + 0.97 * r, -3e-3, 0.97 * r), rest),
            (DVec3::new(3e-3, 6.3e-3, 0.93e-3), rest),
            (DVec3::new(-2.5e-3, -4.5e-3, 0.999 * r), DVec3::new(0.3, 0.1, 0.0)),
            (DVec3::new(0.0, 0.0, 5e-3 - r - 1e-6), rest),
        ] {
            sim.add_particle(ParticleSpec::new(x, r, m).velocity(v)).unwrap();
        }
        sim
    };
    let (mut cpu, mut sim) = (make(), make());
    cpu.run(40).unwrap();
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(40, 0).unwrap();
    let counted = wall_contacts(&cpu.device_state().unwrap());
    assert_eq!(wall_contacts(&dev.download().unwrap()), counted, "contacts per sphere and wall: CPU {counted:?}");
    let corner = counted.iter().find(|(k, _)| *k == (3, 0)).map(|c| c.1);
    assert!(counted.len() == 7 && corner == Some(2), "one contact each, two in the corner: {counted:?}");
    // Through the host and back (a return for an output, a checkpoint), each mesh contact
    // keeps its history and its normal (to the slot's 2×10⁻³ rad).
    let mut host = make();
    let before = dev.download().unwrap();
    host.set_device_state(before.clone(), 40).unwrap();
    let again = GpuSim::new(&g, &mut host, &GpuOptions::default()).unwrap().download().unwrap();
    assert_eq!(wall_contacts(&again), counted);
    for ((k, a), (_, b)) in before.wall_hist.iter().zip(&again.wall_hist) {
        for c in 0..a.n as usize {
            let m = (0..b.n as usize).find(|&d| b.normal[d].angle_between(a.normal[c]) < 2e-3).expect("its normal");
            assert_eq!(a.hist[c], b.hist[m], "sphere {} wall {}: the history came back changed", k.0, k.1);
        }
    }
    cpu.run(1960).unwrap();
    dev.run(1960, 40).unwrap();
    let (p, m) = (cpu.particles(), dev.motion().unwrap());
    let (v_scale, w_scale) = (0.2, 100.0);
    for (k, (_, v, w)) in m.iter().enumerate() {
        let (vc, wc) = (p.velocities()[k], p.angular_velocities()[k]);
        eprintln!("sphere {k}: GPU v {v:.5?} w {w:.3?}; CPU v {vc:.5?} w {wc:.3?}");
        assert!((*v - vc).length() < 0.01 * v_scale && (*w - wc).length() < 0.01 * w_scale, "sphere {k}");
    }
    // Face, edge and vertex threw theirs back up, the corner pushed its sphere out along +x,
    // the open edge its own outwards, the lid sent the last down.
    let v = p.velocities();
    assert!(v[0].z > 0.0 && v[1].z > 0.0 && v[2].z > 0.0, "{v:?}");
    assert!(v[3].x > 0.0 && v[4].y > 0.0 && v[6].z < -0.1, "{v:?}");
}

/// A flat floor of 10⁶ triangles (0.28 mm edges, 1 mm spheres) acts as the plane it is: 36
/// spheres dropped on it bounce on the device as on the CPU's analytic plane, each touching
/// it once however many triangles lie under it (velocities within 1 % of the impact speed).
#[test]
fn a_floor_of_a_million_triangles_acts_as_its_plane() {
    let Some(g) = gpu() else { return };
    let r = 1e-3;
    let make = |floor: Wall| {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4)).unwrap();
        sim.add_wall(floor).unwrap();
        for k in 0..36 {
            // Spread over the floor so that they land on faces, edges and vertices alike.
            let x = DVec3::new(-0.05 + 0.0173 * (k % 6) as f64, -0.05 + 0.0191 * (k / 6) as f64, r + 1e-6);
            let v = DVec3::new(0.05 * ((k % 3) as f64 - 1.0), 0.0, -0.2);
            sim.add_particle(ParticleSpec::new(x, r, m).velocity(v)).unwrap();
        }
        sim
    };
    let m = talus::MaterialId(0);
    let mut plane = make(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap());
    plane.run(800).unwrap();
    let floor = mesh_rect(DVec3::ZERO, (DVec3::X, DVec3::Y), [0.1, 0.1], 708);
    assert!(floor.triangles.len() > 1_000_000);
    let mut sim = make(Wall::mesh(floor, m));
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(100, 0).unwrap();
    let touching = wall_contacts(&dev.download().unwrap());
    assert!(touching.len() == 36 && touching.iter().all(|c| c.1 == 1), "{touching:?}");
    dev.run(700, 100).unwrap();
    for (k, (_, v, w)) in dev.motion().unwrap().iter().enumerate() {
        let (vc, wc) = (plane.particles().velocities()[k], plane.particles().angular_velocities()[k]);
        assert!(
            (*v - vc).length() < 0.01 * 0.2 && (*w - wc).length() < 0.01 * 100.0,
            "sphere {k}: {v} {w}; plane {vc} {wc}"
        );
    }
}

/// A mesh of two triangles 1 m across, tilted 20° about x, pushes spheres pressed 1 µm into
/// it up to half a metre from its vertices as the CPU's analytic plane does: each normal force
/// within 1 % of the plane's (measured 0.2 %; Hertz: 1.5 times the overlap's error). Measured
/// from vertices half a metre away in f32, the first sphere's was 1.6 % off; the device cuts
/// such triangles into pieces (`meshes.rs`).
#[test]
fn a_large_tilted_mesh_triangle_presses_spheres_as_its_plane() {
    let Some(g) = gpu() else { return };
    let (r, tilt) = (1e-3, 20f64.to_radians());
    let normal = DVec3::new(0.0, -tilt.sin(), tilt.cos());
    let along = normal.cross(DVec3::X);
    let make = |mesh: bool| {
        let cfg = SimConfig::new(1e-7).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.2, 0.8)).unwrap();
        let wall = if mesh {
            Wall::mesh(mesh_rect(DVec3::ZERO, (DVec3::X, along), [0.5, 0.5], 1), m)
        } else {
            Wall::plane(DVec3::ZERO, normal, m).unwrap()
        };
        sim.add_wall(wall).unwrap();
        for (u, v) in [(0.02, 0.01), (-0.13, 0.21), (0.31, -0.07), (-0.45, -0.43), (0.44, 0.47)] {
            let x = DVec3::X * u + along * v + normal * (r - 1e-6);
            sim.add_particle(ParticleSpec::new(x, r, m)).unwrap();
        }
        sim
    };
    let mut plane = make(false);
    plane.run(1).unwrap();
    let mut sim = make(true);
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(1, 0).unwrap();
    for (k, f) in dev.forces().unwrap().iter().enumerate() {
        let (on_mesh, on_plane) = (f.dot(normal), plane.particles().forces()[k].dot(normal));
        eprintln!("sphere {k}: {on_mesh:.6e} N from the mesh (GPU), {on_plane:.6e} N from the plane (CPU)");
        assert!(on_plane > 0.0 && (on_mesh / on_plane - 1.0).abs() < 0.01, "sphere {k}: {on_mesh} against {on_plane}");
    }
}

/// The same as meshes: a paddle of 32 triangles, a floor of 72.
#[test]
fn meshes_turning_about_any_axis_move_spheres_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    turning_walls_move_spheres_as_on_the_cpu(&g, |m| {
        let paddle = mesh_rect(DVec3::ZERO, (DVec3::X, DVec3::Y), [5e-3, 3e-3], 4);
        let floor = mesh_rect(DVec3::new(0.05, 0.0, 0.0), (DVec3::X, DVec3::Y), [0.015, 5e-3], 6);
        (Wall::mesh(paddle, m), Wall::mesh(floor, m))
    });
}
