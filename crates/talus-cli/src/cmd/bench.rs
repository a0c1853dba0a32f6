//! `talus bench`: speed on a benchmark deck (particle-steps per second, time per stage,
//! memory), on the CPU or the GPU.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use super::parse_backend;
use crate::scenario;

/// The arguments of `talus bench`.
#[derive(clap::Args)]
pub struct Args {
    /// The deck: `chute` (LAMMPS's bench/in.chute, 32,000 spheres), `bed` (a settled
    /// polydisperse Hertz-Mindlin bed; above 28,000 spheres, copies of one settled bed of
    /// at most 28,000 side by side), `gas` (a dilute granular gas), `clumps` (a settled bed of
    /// dimers and tetrahedral clumps; --particles counts clumps)
    name: String,
    /// Contact law: `hooke` (LAMMPS's gran/hooke/history: the chute's default, and the
    /// clumps' of bench/in.clumps) or `hertz` (Hertz-Mindlin: the clumps' default)
    #[arg(long)]
    model: Option<String>,
    /// Steps to time
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Chute: read the deck from this LAMMPS data file (atom_style sphere) instead of
    /// generating LAMMPS's chute (32,000 spheres on a frozen rough base, 26 degrees).
    /// Clumps: time the settled bed --write-data saved beside FILE as FILE.talus
    #[arg(long)]
    data: Option<PathBuf>,
    /// Write the deck as a LAMMPS data file and exit: the chute's for `lmp -in bench/in.chute
    /// -var DATA FILE`, the settled clumps' for bench/in.clumps (with their molecules, for
    /// fix rigid/small; Talus's own state of it goes to FILE.talus, since a data file holds
    /// no clump templates)
    #[arg(long, value_name = "FILE")]
    write_data: Option<PathBuf>,
    /// Chute: tile the deck NXxNY times in x and y (4x2: 256,000 spheres)
    #[arg(long, default_value = "1x1")]
    replicate: String,
    /// Bed and gas: number of spheres; clumps: number of clumps
    #[arg(long, default_value_t = 100_000)]
    particles: usize,
    /// Threads (results are bitwise the same for any number), or a list such as 1,2,1,2:
    /// the deck is built once (with the most threads named) and timed once per entry, one
    /// run after the other on the same state
    #[arg(long, default_value = "1")]
    threads: String,
    /// `cpu` or `gpu` (the bed's copies of a bed settled on the host then relax together on
    /// the device, under 1 g, for --settle steps)
    #[arg(long, value_parser = parse_backend, default_value = "cpu")]
    backend: scenario::Backend,
    /// GPU bed: steps the copies relax together on the device before the timed ones
    /// (default: 15 ms, as the CPU bed's copies relax)
    #[arg(long)]
    settle: Option<u64>,
}

/// Where the chute's deck comes from, and where to write it.
struct DeckSource {
    /// A LAMMPS data file to read (else the deck is generated).
    data: Option<PathBuf>,
    /// Write the deck here and time nothing.
    write: Option<PathBuf>,
}

/// The chute deck: read from `--data` or generated, and tiled.
fn chute_deck(source: &DeckSource, nx: usize, ny: usize) -> Result<talus::lammps::DataFile, String> {
    let deck = match &source.data {
        Some(path) => std::fs::read_to_string(path)
            .map_err(|e| e.to_string())
            .and_then(|t| talus::lammps::parse(&t).map_err(|e| e.to_string()))
            .map_err(|e| format!("{}: {e}", path.display()))?,
        None => talus::benchmarks::chute_deck().map_err(|e| format!("cannot generate the chute deck: {e}"))?,
    };
    Ok(talus::benchmarks::replicate(&deck, nx, ny))
}

/// Why `talus bench` stopped: a bad argument (exit code 2), or the engine or the device
/// (exit code 1: a blow-up while settling, a device error).
enum Failure {
    Usage(String),
    Engine(String),
}

type Outcome = Result<(), Failure>;

/// Runs `talus bench`.
pub fn main(args: Args) -> ExitCode {
    match bench(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Usage(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(Failure::Engine(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// A deck ready to time: the simulation, the steps it settled for, and its label.
type Deck = (talus::Simulation, u64, String);

fn bench(args: Args) -> Outcome {
    let Args { name, model, steps, data, write_data, replicate, particles, threads, backend, settle } = args;
    let source = DeckSource { data, write: write_data };
    let counts: Option<Vec<usize>> =
        threads.split(',').map(|t| t.trim().parse::<usize>().ok().filter(|&t| t > 0)).collect();
    let Some(counts) = counts else {
        return usage(format!("--threads {threads}: write a number of threads (1 or more) or a list such as 1,2"));
    };
    let most = counts.iter().copied().max().unwrap_or(1);
    if !matches!(name.as_str(), "chute" | "clumps") && (source.data.is_some() || source.write.is_some()) {
        return usage(format!(
            "--data and --write-data are the chute's and the clumps' decks'; the {name} deck is built in"
        ));
    }
    if !matches!(name.as_str(), "chute" | "clumps") && model.is_some() {
        return usage(format!("--model is the chute's and the clumps' decks'; the {name} deck has one law"));
    }
    let mem0 = talus::benchmarks::resident_memory();
    let deck = match name.as_str() {
        "chute" => match chute_sim(&source, model.as_deref().unwrap_or("hooke"), &replicate)? {
            Some(deck) => deck,
            None => return Ok(()),
        },
        "bed" | "gas" if !(1000..=200_000_000).contains(&particles) => {
            return usage(format!("--particles {particles}: use 1000 to 200,000,000"))
        }
        "bed" if backend == scenario::Backend::Gpu => return gpu_bed(particles, most, settle, steps, mem0),
        "bed" => settled_bed(particles, most)?,
        "gas" => talus::benchmarks::gas(particles, 1)
            .map(|s| (s, 0, "gas (5 % solid fraction, periodic)".to_string()))
            .map_err(|e| Failure::Usage(e.to_string()))?,
        "clumps" if !(100..=1_000_000).contains(&particles) => {
            return usage(format!("--particles {particles}: the clumps deck takes 100 to 1,000,000 clumps"))
        }
        "clumps" => match clump_bed(particles, most, model.as_deref().unwrap_or("hertz"), &source)? {
            Some(deck) => deck,
            None => return Ok(()),
        },
        other => return usage(format!("no benchmark '{other}'; available: chute, bed, gas, clumps")),
    };
    let (mut sim, settled, label) = deck;
    sim.set_threads(most).map_err(|e| Failure::Usage(format!("--threads: {e}")))?;
    if backend == scenario::Backend::Gpu {
        #[cfg(feature = "gpu")]
        return bench_gpu(
            move |gpu| talus_gpu::GpuSim::new(gpu, &mut sim, &Default::default()),
            &label,
            0,
            steps,
            mem0,
        );
        #[cfg(not(feature = "gpu"))]
        return usage("this build of talus has no GPU backend (built without the 'gpu' feature)".into());
    }
    sim.setup().map_err(|e| Failure::Engine(e.to_string()))?;
    for (round, &threads) in counts.iter().enumerate() {
        sim.set_threads(threads).map_err(|e| Failure::Usage(format!("--threads: {e}")))?;
        let what_ran = if round > 0 {
            " after the runs above".to_string()
        } else if settled > 0 {
            format!(" after {settled} settling steps")
        } else {
            String::new()
        };
        time_round(&mut sim, (steps, threads), &label, &what_ran, mem0)?;
    }
    Ok(())
}

fn usage(e: String) -> Outcome {
    Err(Failure::Usage(e))
}

/// The chute deck of `--model` and `--replicate`, read or generated (None: it was written
/// to `--write-data` instead).
fn chute_sim(source: &DeckSource, model: &str, replicate: &str) -> Result<Option<Deck>, Failure> {
    use talus::benchmarks::ChuteModel;
    let model = match model {
        "hooke" => ChuteModel::Hooke,
        "hertz" => ChuteModel::HertzMindlin,
        other => return Err(Failure::Usage(format!("--model {other}: use hooke or hertz"))),
    };
    let Some((nx, ny)) = replicate.split_once('x').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?))) else {
        return Err(Failure::Usage(format!("--replicate {replicate}: write it as NXxNY, e.g. 4x2")));
    };
    if nx == 0 || ny == 0 || nx * ny > 1024 {
        let e = format!("--replicate {replicate}: each factor must be 1 or more, the product at most 1024");
        return Err(Failure::Usage(e));
    }
    let deck = chute_deck(source, nx, ny).map_err(Failure::Usage)?;
    if let Some(path) = &source.write {
        let title = format!("LAMMPS chute deck ({} atoms) written by talus bench chute", deck.atoms.len());
        std::fs::write(path, talus::lammps::write(&deck, &title))
            .map_err(|e| Failure::Usage(format!("{}: cannot write: {e}", path.display())))?;
        println!("Wrote the chute deck, {} atoms, to {}", deck.atoms.len(), path.display());
        return Ok(None);
    }
    let sim = talus::benchmarks::chute(&deck, model).map_err(|e| Failure::Usage(e.to_string()))?;
    Ok(Some((sim, 0, format!("chute {model:?} {replicate}"))))
}

/// The settled bed of `particles` (settling is a run: a blow-up is an engine error).
fn settled_bed(particles: usize, threads: usize) -> Result<Deck, Failure> {
    let (sim, b) = talus::benchmarks::settled_bed(particles, 1, threads).map_err(|e| Failure::Engine(e.to_string()))?;
    let label = if b.tiles == 1 {
        "bed (polydisperse Hertz-Mindlin, size ratio 2)".to_string()
    } else {
        format!(
            "bed (polydisperse Hertz-Mindlin, size ratio 2; {} copies of a settled bed of {}, relaxed together for {} \
             steps)",
            b.tiles, b.base, b.relax_steps
        )
    };
    Ok((sim, b.settle_steps, label))
}

/// The settled bed of `clumps` dimers and tetrahedral clumps under the law `model`: settled
/// here (a blow-up is an engine error) or restored from `--data`'s FILE.talus, or written to
/// `--write-data` (None).
fn clump_bed(clumps: usize, threads: usize, model: &str, source: &DeckSource) -> Result<Option<Deck>, Failure> {
    use talus::benchmarks::ClumpLaw;
    let law = match model {
        "hooke" => ClumpLaw::Hooke,
        "hertz" => ClumpLaw::HertzMindlin,
        other => return Err(Failure::Usage(format!("--model {other}: use hooke or hertz"))),
    };
    let engine = |e: talus::TalusError| Failure::Engine(e.to_string());
    let label = format!("clumps {law:?} ({clumps} settled: half dimers of aspect ratio 1.5, half tetrahedral clumps)");
    // The state file is this deck's only: its provenance is the deck's definition.
    let provenance =
        talus::checkpoint::Provenance::default().with("the clumps deck", format!("{clumps} {law:?}").as_bytes());
    if let Some(path) = &source.data {
        let state = state_path(path);
        let bytes =
            std::fs::read(&state).map_err(|e| Failure::Usage(format!("{}: cannot read: {e}", state.display())))?;
        let mut sim = talus::benchmarks::clump_deck(clumps, 1, law).map_err(engine)?;
        sim.restore(&bytes, &provenance).map_err(|e| {
            Failure::Usage(format!(
                "{}: not the state of this deck (--particles {clumps} --model {model}?): {e}",
                state.display()
            ))
        })?;
        return Ok(Some((sim, 0, format!("{label}, from {}", state.display()))));
    }
    let sim = talus::benchmarks::clump_bed(clumps, 1, threads, law).map_err(engine)?;
    let Some(path) = &source.write else {
        return Ok(Some((sim, 0, label)));
    };
    let (data, molecules) = talus::benchmarks::clump_lammps_data(&sim);
    let title = format!(
        "LAMMPS clump deck ({} atoms in {clumps} rigid bodies) written by talus bench clumps",
        data.atoms.len()
    );
    let write = |p: &std::path::Path, bytes: &[u8]| {
        std::fs::write(p, bytes).map_err(|e| Failure::Usage(format!("{}: cannot write: {e}", p.display())))
    };
    write(path, talus::lammps::write_with_molecules(&data, &title, &molecules).as_bytes())?;
    write(&state_path(path), &sim.checkpoint(&provenance))?;
    println!(
        "Wrote the settled clumps deck, {} atoms in {clumps} bodies, to {} (and Talus's state of it to {})",
        data.atoms.len(),
        path.display(),
        state_path(path).display()
    );
    Ok(None)
}

/// Where `--write-data FILE` keeps Talus's state of the clumps deck: FILE.talus.
fn state_path(data: &std::path::Path) -> PathBuf {
    let mut s = data.as_os_str().to_owned();
    s.push(".talus");
    PathBuf::from(s)
}

/// The settled bed built into the device without a host simulation of it: copies of a bed
/// settled on the host (with `threads`), relaxed together on the device for `settle` steps
/// (default: 15 ms) and timed.
#[cfg(feature = "gpu")]
fn gpu_bed(particles: usize, threads: usize, settle: Option<u64>, steps: u64, mem0: Option<(u64, u64)>) -> Outcome {
    let (mut small, grains, b) =
        talus::benchmarks::settled_bed_parts(particles, 1, threads).map_err(|e| Failure::Engine(e.to_string()))?;
    let label = format!(
        "bed (polydisperse Hertz-Mindlin, size ratio 2; {} copies of a bed of {} settled on the host in {} steps)",
        b.tiles, b.base, b.settle_steps
    );
    let make = move |gpu: &talus_gpu::Gpu| {
        let setup = small.device_setup()?;
        let state = talus::backend::DeviceState { particles: grains, ..Default::default() };
        talus_gpu::GpuSim::from_parts(gpu, &setup, state, 0.0, &Default::default())
    };
    bench_gpu(make, &label, settle.unwrap_or(b.relax_steps), steps, mem0)
}

#[cfg(not(feature = "gpu"))]
fn gpu_bed(_: usize, _: usize, _: Option<u64>, _: u64, _: Option<(u64, u64)>) -> Outcome {
    usage("this build of talus has no GPU backend (built without the 'gpu' feature)".into())
}

/// Times `steps` steps of `sim` on its `threads` and prints the rate, each stage's share, the
/// memory and the kinetic energy before and after, under the deck's `label` (`what_ran`:
/// what ran before, for the first line).
fn time_round(
    sim: &mut talus::Simulation,
    (steps, threads): (u64, usize),
    label: &str,
    what_ran: &str,
    mem0: Option<(u64, u64)>,
) -> Outcome {
    let (t0, r0) = sim.kinetic_energy();
    let before = *sim.timers();
    let builds0 = sim.neighbor_rebuilds();
    let start = Instant::now();
    sim.run(steps).map_err(|e| Failure::Engine(e.to_string()))?;
    let secs = start.elapsed().as_secs_f64();
    let (t1, r1) = sim.kinetic_energy();
    let after = *sim.timers();
    let n = sim.particles().len();
    let plural = if threads == 1 { "" } else { "s" };
    println!("{label}: {n} spheres, {steps} steps timed{what_ran} in {secs:.2} s on {threads} thread{plural}");
    println!("  {:.3e} particle-steps/s", n as f64 * steps as f64 / secs);
    // Each stage's time per particle-step and its share of the whole.
    let share = |a: std::time::Duration, b: std::time::Duration| {
        let s = (a - b).as_secs_f64();
        format!("{:.1} ns ({:.0} %)", 1e9 * s / (n as f64 * steps as f64).max(1.0), 100.0 * s / secs)
    };
    println!(
        "  per particle-step: pair forces {}, integration {}, neighbour builds {} ({} builds), walls {}; contacts {}, \
         listed pairs {:.2} per sphere",
        share(after.pair_forces, before.pair_forces),
        share(after.integrate, before.integrate),
        share(after.neighbor, before.neighbor),
        sim.neighbor_rebuilds() - builds0,
        share(after.wall_forces, before.wall_forces),
        sim.contact_count(),
        sim.listed_pair_count() as f64 / n.max(1) as f64
    );
    print_memory(sim, mem0);
    println!("  kinetic energy: translational {t0:.6e} -> {t1:.6e}, rotational {r0:.6e} -> {r1:.6e}");
    Ok(())
}

/// The engine's arrays per sphere, and the process's resident memory above `mem0` (the
/// empty process's).
fn print_memory(sim: &talus::Simulation, mem0: Option<(u64, u64)>) {
    let n = sim.particles().len();
    let m = sim.memory();
    let per = |b: usize| b as f64 / n.max(1) as f64;
    println!(
        "  engine arrays {:.0} B per sphere: particles {:.0}, neighbour list {:.0}, pair history {:.0}, walls {:.0}, scratch {:.0}",
        per(m.total()),
        per(m.particles),
        per(m.neighbor_list),
        per(m.pair_history),
        per(m.walls),
        per(m.scratch)
    );
    if m.clumps > 0 {
        let bodies = sim.clumps().bodies().len().max(1) as f64;
        println!(
            "  clumps {:.0} B per sphere (bodies, their members, templates); per body: {:.0} B of clumps, {:.0} B in all",
            per(m.clumps),
            m.clumps as f64 / bodies,
            m.total() as f64 / bodies
        );
    }
    let rss = talus::benchmarks::resident_memory();
    talus::benchmarks::release_free_memory();
    if let (Some((rss0, _)), Some((rss, _)), Some((kept, peak))) = (mem0, rss, talus::benchmarks::resident_memory()) {
        println!(
            "  resident memory {:.1} MB ({:.0} B per sphere above the empty process), {:.1} MB ({:.0} B per sphere) \
             once the allocator returns what it keeps from freed blocks, peak {:.1} MB",
            rss as f64 / 1e6,
            rss.saturating_sub(rss0) as f64 / n as f64,
            kept as f64 / 1e6,
            kept.saturating_sub(rss0) as f64 / n as f64,
            peak as f64 / 1e6
        );
    }
}

/// What an output costs on the device against `step` (s, a step's time in the timed run): a
/// series row observed there (one step with its sums and their download, against one step
/// without, each submitted and waited for alone; the least of three), and the state brought
/// back to the host instead (its download, before the host's own evaluation of it).
#[cfg(feature = "gpu")]
fn output_costs(gpu: &talus_gpu::Gpu, dev: &mut talus_gpu::GpuSim, step: f64) -> Result<(), talus_gpu::GpuError> {
    // The observing and recording kernels compile at their first use.
    dev.run_observed(gpu, 1, 0)?;
    dev.run_recorded(gpu, 1, 0)?;
    let (mut plain, mut seen, mut recorded) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let mut contacts = 0;
    for _ in 0..3 {
        let t0 = Instant::now();
        dev.run(1, 0)?;
        plain = plain.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        dev.run_observed(gpu, 1, 0)?;
        seen = seen.min(t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        contacts = dev.run_recorded(gpu, 1, 0)?.1.map_or(0, |c| c.len());
        recorded = recorded.min(t0.elapsed().as_secs_f64());
    }
    let t0 = Instant::now();
    dev.snapshot()?;
    let shown = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    dev.download()?;
    let back = t0.elapsed().as_secs_f64();
    let (row, network) = ((seen - plain).max(0.0), (recorded - plain).max(0.0));
    println!(
        "  a series row observed on the device: {:.2} ms (a step alone {:.2} ms, with the row {:.2} ms), {:.2} steps' worth; \
         a VTK frame's contact network recorded there ({contacts} contacts, the row's figures with them): {:.2} ms, {:.2} steps' worth; \
         its particles' state from the device (before its file is written): {:.3} s, {:.1} steps' worth; \
         the whole state brought back instead: {:.3} s, {:.0} steps' worth (before the host's neighbour build and forces)",
        row * 1e3,
        plain * 1e3,
        seen * 1e3,
        row / step,
        network * 1e3,
        network / step,
        shown,
        shown / step,
        back,
        back / step
    );
    Ok(())
}

/// `talus bench NAME --backend gpu`: settles (beds) and times the deck on the device, with
/// the time of every kernel and what an output costs.
#[cfg(feature = "gpu")]
fn bench_gpu(
    make: impl FnOnce(&talus_gpu::Gpu) -> Result<talus_gpu::GpuSim, talus_gpu::GpuError>,
    label: &str,
    settle: u64,
    steps: u64,
    mem0: Option<(u64, u64)>,
) -> Outcome {
    let fail = |e: talus_gpu::GpuError| Failure::Engine(e.to_string());
    let gpu = talus_gpu::Gpu::new().map_err(fail)?;
    let t_up = Instant::now();
    let mut dev = make(&gpu).map_err(fail)?;
    let upload = t_up.elapsed().as_secs_f64();
    let n = dev.len();
    let t_settle = Instant::now();
    dev.run(settle, 0).map_err(fail)?;
    let settle_s = t_settle.elapsed().as_secs_f64();
    let start = Instant::now();
    dev.run(steps, settle).map_err(fail)?;
    let secs = start.elapsed().as_secs_f64();
    let (rebuilds, nmax, smax) = dev.counters();
    println!("{label}: {n} spheres on {}", gpu.describe());
    println!(
        "  {steps} steps timed in {secs:.2} s after {settle} untimed steps on the device ({settle_s:.1} s) and the upload ({upload:.1} s)"
    );
    println!("  {:.3e} particle-steps/s, {rebuilds} neighbour builds in all, most neighbours {nmax}, most history slots {smax}", n as f64 * steps as f64 / secs);
    let pairs = dev.pair_counts().map_err(fail)?;
    let per = |c: u64| c as f64 / n.max(1) as f64;
    println!(
        "  {:.2} contacts per sphere with other spheres (coordination; {} contacts) and {} with walls; {:.2} listed \
         neighbours per sphere (each pair listed by both)",
        per(pairs.grain_slots),
        pairs.grain_slots / 2,
        pairs.wall_contacts,
        per(pairs.listed)
    );
    let profiled = 6;
    let _ = dev.request_rebuild();
    let kernels = dev.profile(profiled).map_err(fail)?;
    let (r, i) = kernels.first().map_or((0, 0), |k| (k.rebuild_steps, k.idle_steps));
    println!(
        "  time per kernel launch, each submitted on its own, over {profiled} whole steps ({r} rebuilding the neighbour lists, \
         the first forced; {i} idle):"
    );
    println!("    {:<14} {:>12} {:>12}", "kernel", "rebuild (us)", "idle (us)");
    for k in &kernels {
        println!("    {:<14} {:12.1} {:12.1}", k.name, k.rebuild * 1e6, k.idle * 1e6);
    }
    output_costs(&gpu, &mut dev, secs / steps.max(1) as f64).map_err(fail)?;
    let (t, r) = dev.kinetic_energy().map_err(fail)?;
    println!("  kinetic energy at the end: translational {t:.6e} J, rotational {r:.6e} J");
    if let (Some((rss0, _)), Some((rss, _))) = (mem0, talus::benchmarks::resident_memory()) {
        println!(
            "  host resident memory {:.1} MB; device memory about {:.1} MB ({} B per sphere)",
            rss.saturating_sub(rss0) as f64 / 1e6,
            talus_gpu::device_memory(n as u64, dev.grid().dims.iter().map(|d| *d as u64).product(), &Default::default())
                as f64
                / 1e6,
            talus_gpu::layout::bytes_per_particle(16, 48)
        );
    }
    Ok(())
}
