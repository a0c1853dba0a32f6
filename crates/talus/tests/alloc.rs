//! A steady step allocates nothing: between neighbour builds the step reuses every array it
//! holds (forces, contact history, the force blocks' buffers, the wall stage's results). Its
//! own test binary, because it counts allocations with a global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use talus::glam::DVec3;
use talus::{Material, ParticleSpec, SimConfig, Simulation, Wall};

/// The system allocator, counting the allocations made while `COUNTING` is set.
struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_steps_allocate_nothing() {
    // A square stack of 4000 glass beads, 2 mm, resting on a floor between two walls: in
    // contact with each other and the walls (friction, tangential history), moving so little
    // that the neighbour list is not rebuilt.
    let mut sim = Simulation::new(SimConfig::new(2e-7).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
    let glass = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
    let (r, side, layers) = (1e-3, 20, 10);
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, glass).unwrap()).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::X, glass).unwrap()).unwrap();
    sim.add_wall(Wall::plane(DVec3::new(2.0 * r * side as f64, 0.0, 0.0), -DVec3::X, glass).unwrap()).unwrap();
    for l in 0..layers {
        for j in 0..side {
            for i in 0..side {
                let x = DVec3::new(2.0 * i as f64 + 1.0, 2.0 * j as f64 + 1.0, 2.0 * l as f64 + 1.0) * r * 0.99999;
                sim.add_particle(ParticleSpec::new(x, r, glass)).unwrap();
            }
        }
    }
    sim.run(200).unwrap();
    let (builds, contacts) = (sim.neighbor_rebuilds(), sim.contact_count());
    assert!(contacts > 10_000, "the stack is in contact: {contacts}");
    COUNTING.store(true, Ordering::Relaxed);
    sim.run(500).unwrap();
    COUNTING.store(false, Ordering::Relaxed);
    assert_eq!(sim.neighbor_rebuilds(), builds, "no neighbour build in the counted steps");
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0, "allocations in 500 steady steps");
}
