//! A steady step allocates nothing, on one thread or several: between neighbour builds the
//! step reuses every array it holds (forces, contact history, the force blocks' buffers and
//! flags, the wall stage's results) and posts its stages to a team of threads that waits for
//! them. Its own test binary, because it counts allocations with a global allocator.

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

/// Allocations made by `sim.run(steps)`; the neighbour list must not be rebuilt in it, so that
/// every step is steady.
fn allocations(sim: &mut Simulation, steps: u64) -> usize {
    let builds = sim.neighbor_rebuilds();
    ALLOCATIONS.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    sim.run(steps).unwrap();
    COUNTING.store(false, Ordering::Relaxed);
    assert_eq!(sim.neighbor_rebuilds(), builds, "no neighbour build in the counted steps");
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// One test for every case: the counter is global, and tests of one binary run in parallel.
/// Runs of 100 steps and of 300 must allocate alike: the steps allocate nothing. With threads,
/// a run's start allocates a few times (its team's call to the pool's threads, `shared::Team`,
/// or rayon's queue of jobs from outside the pool), never per step; on one thread nothing at
/// all. Now and then one run allocates once more than the others (rayon's job queues take
/// memory as jobs come and go: seen 5 against 4 in one of eight runs on 4 threads, 6 against 5
/// on 2 with the machine busy), so each length is run three times and the fewest counted: one
/// allocation per step would add 200 to every run of 300.
#[test]
fn steady_steps_allocate_nothing() {
    for threads in [1, 2, 4] {
        for (name, mut sim, warm) in
            [("walled stack", stack(threads), 200), ("periodic block", periodic_block(threads), 50)]
        {
            sim.run(warm).unwrap();
            let contacts = sim.contact_count();
            assert!(contacts > 10_000, "the {name} is in contact: {contacts}");
            let mut fewest = |steps| (0..3).map(|_| allocations(&mut sim, steps)).min().expect("three runs");
            let (short, long) = (fewest(100), fewest(300));
            assert_eq!(short, long, "allocations in 100 and 300 steady steps of the {name} on {threads} threads");
            let most = if threads == 1 { 0 } else { 16 };
            assert!(short <= most, "{short} allocations in a run of the {name} on {threads} threads");
        }
    }
}

/// A square stack of 4000 glass beads, 2 mm, resting on a floor between two walls: in contact
/// with each other and the walls (friction, tangential history), moving so little that the
/// neighbour list is not rebuilt. The walls take the unfused step and the wall stage.
fn stack(threads: usize) -> Simulation {
    let cfg = SimConfig::new(2e-7).gravity(DVec3::new(0.0, 0.0, -9.81)).threads(threads);
    let mut sim = Simulation::new(cfg).unwrap();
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
    sim
}

/// A periodic cubic lattice of 4096 touching beads (16 a side, no walls, no gravity), each
/// with a small velocity of its own: contacts with tangential history in a step whose
/// opening pass is fused into the force stage, on several force blocks.
fn periodic_block(threads: usize) -> Simulation {
    let (r, side) = (1e-3, 16);
    let a = 2.0 * r * 0.9999;
    let mut cfg = SimConfig::new(2e-7).threads(threads);
    cfg.domain = Some(talus::Region { min: DVec3::ZERO, max: DVec3::splat(a * side as f64) });
    cfg.periodic = [true; 3];
    let mut sim = Simulation::new(cfg).unwrap();
    let glass = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
    for k in 0..side {
        for j in 0..side {
            for i in 0..side {
                let x = (DVec3::new(i as f64, j as f64, k as f64) + 0.5) * a;
                let s = (i * 7 + j * 13 + k * 29) as f64;
                let v = DVec3::new(s.sin(), s.cos(), (0.5 * s).sin()) * 1e-5;
                sim.add_particle(ParticleSpec::new(x, r, glass).velocity(v)).unwrap();
            }
        }
    }
    sim
}
