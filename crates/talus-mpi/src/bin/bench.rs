//! `talus-mpi-bench`: distributed speed on LAMMPS's chute deck, run under `mpirun -np N`.
//!
//! ```text
//! mpirun -np 2 talus-mpi-bench [--replicate 4x2] [--steps 1000] [--model hooke|hertz] [--data FILE]
//! ```
//!
//! Without `--data`, the deck Talus generates (`talus::benchmarks::chute_deck`).
//!
//! Prints one `BENCH` line on rank 0: particle-steps per second of the whole system over the
//! timed steps (after 100 warm-up steps), the slowest rank's time in the per-step exchanges
//! and in rebuilds, the messages and bytes one rank sends per step, ghosts per rank and the
//! particle counts per rank.

use mpi::traits::*;
use talus::benchmarks::{chute, replicate, ChuteModel};
use talus_mpi::{all_gather_f64, Distributed};

/// Large arrays in transparent huge pages, as in the `talus` command (see `talus::pages`).
#[global_allocator]
static ALLOC: talus::pages::HugePages = talus::pages::HugePages;

fn main() {
    let universe = mpi::initialize().expect("MPI initialises");
    let world = universe.world();
    let rank = world.rank();
    let args: Vec<String> = std::env::args().collect();
    let opt = |name: &str, default: &str| -> String {
        args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned().unwrap_or(default.to_string())
    };
    let steps: u64 = opt("--steps", "1000").parse().expect("--steps N");
    let rep = opt("--replicate", "4x2");
    let (nx, ny) = rep.split_once('x').map(|(a, b)| (a.parse().expect("NX"), b.parse().expect("NY"))).expect("NXxNY");
    let model = match opt("--model", "hooke").as_str() {
        "hertz" => ChuteModel::HertzMindlin,
        _ => ChuteModel::Hooke,
    };
    // The generated deck (each rank makes the same bits), or a LAMMPS data file.
    let deck = match args.iter().position(|a| a == "--data").and_then(|i| args.get(i + 1)) {
        Some(data) => {
            let text = std::fs::read_to_string(data).unwrap_or_else(|e| panic!("{data}: {e}"));
            talus::lammps::parse(&text).expect("the chute data parses")
        }
        None => talus::benchmarks::chute_deck().expect("the chute deck generates"),
    };
    let deck = replicate(&deck, nx, ny);
    let mut sim = chute(&deck, model).expect("the chute builds");
    sim.setup().expect("setup");
    let n = sim.particles().len();
    let mut d = Distributed::new(world, sim, None).expect("distributed start");
    d.run(100).expect("warm-up");
    let before = d.stats.clone();
    let tb = *d.share().timers();
    d.world().barrier();
    let t0 = std::time::Instant::now();
    d.run(steps).expect("timed run");
    d.world().barrier();
    let wall = t0.elapsed().as_secs_f64();
    let s = &d.stats;
    let local = [
        (s.step_comm - before.step_comm).as_secs_f64(),
        (s.rebuild_time - before.rebuild_time).as_secs_f64(),
        (s.step_bytes - before.step_bytes) as f64 / steps as f64,
        s.ghost_peers as f64,
        s.ghosts as f64,
        (s.rebuilds - before.rebuilds) as f64,
    ];
    let all = all_gather_f64(d.world(), &local);
    let counts = d.counts();
    let ta = *d.share().timers();
    if rank == 0 {
        println!(
            "STAGES rank 0: pair {:.3} s, walls {:.3} s, integrate {:.3} s, neighbour build {:.3} s",
            (ta.pair_forces - tb.pair_forces).as_secs_f64(),
            (ta.wall_forces - tb.wall_forces).as_secs_f64(),
            (ta.integrate - tb.integrate).as_secs_f64(),
            (ta.neighbor - tb.neighbor).as_secs_f64()
        );
        let col = |k: usize| all.chunks(local.len()).map(|c| c[k]).collect::<Vec<f64>>();
        let max = |v: Vec<f64>| v.into_iter().fold(0.0, f64::max);
        println!(
            "BENCH ranks={} particles={n} steps={steps} wall_s={wall:.3} particle_steps_per_s={:.4e} \
             exchange_s_max={:.3} rebuild_s_max={:.3} rebuilds={} bytes_per_step_max={:.0} peers_max={} \
             ghosts={:?} per_rank={counts:?}",
            d.size(),
            n as f64 * steps as f64 / wall,
            max(col(0)),
            max(col(1)),
            col(5)[0],
            max(col(2)),
            max(col(3)),
            col(4).iter().map(|g| *g as u64).collect::<Vec<_>>(),
        );
    }
}
