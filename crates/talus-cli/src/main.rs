//! `talus`: run, check and validate discrete element simulations of granular materials.

#[cfg(feature = "mpi")]
mod mpi_run;
mod output;
mod render;
mod report;
mod run;
mod scenario;
mod sweep;
mod vtu;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use talus::contact::{CohesionModel, RollingModel};
use talus::{ContactLaw, Damping, MaterialId, NormalModel, TangentialModel};

use scenario::{Built, BYTES_PER_PARTICLE, DEFAULT_SCENARIO};

/// Large arrays in transparent huge pages (see `talus::pages`).
#[global_allocator]
static ALLOC: talus::pages::HugePages = talus::pages::HugePages;

const ABOUT: &str = "Talus: discrete element simulation of granular materials.

Every grain is a sphere; contacts follow linear spring-dashpot or Hertz-Mindlin laws with
friction; a scenario file (TOML, SI units) says what to simulate.

Start here:
  talus run                      run the built-in demo (glass beads poured into a box)
  talus run my.toml --out res    run a scenario of your own
  talus check my.toml            check a scenario and see what it would do
  talus validate                 reproduce the published benchmark cases

Scenario fields are documented in docs/scenario.md; examples are in scenarios/.";

#[derive(Parser)]
#[command(name = "talus", version, about = "Talus: discrete element simulation of granular materials", long_about = ABOUT)]
struct Cli {
    /// Print nothing but errors
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario; without a file, the built-in demo
    Run {
        /// Scenario file (TOML); omit it to run the built-in default scenario
        scenario: Option<PathBuf>,
        /// Output folder (default: out/<scenario name>)
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Stop after this many steps (for a quick look at a long scenario)
        #[arg(long)]
        steps: Option<u64>,
        /// Continue from a checkpoint written by an earlier run of the same scenario
        #[arg(long, value_name = "CHECKPOINT")]
        resume: Option<PathBuf>,
        /// In a sweep ([[variant]] tables), run only this variant
        #[arg(long)]
        variant: Option<String>,
        /// In a sweep, how many variants run at once (each on one thread)
        #[arg(long, short, default_value_t = 1)]
        jobs: usize,
        /// Threads of one run (default 1). Results are bitwise the same for any number; the
        /// speed-up on the machine at hand is what `talus bench chute --threads 1,2` shows
        #[arg(long)]
        threads: Option<usize>,
        /// Where the steps run: `cpu` (the f64 engine) or `gpu` (the f32 wgpu backend, see
        /// docs/gpu.md); default: the scenario's `run.backend`, else cpu
        #[arg(long, value_parser = parse_backend)]
        backend: Option<scenario::Backend>,
    },
    /// Analyse a finished run: report, pictures and plots from its frames and time series
    Render {
        /// The run's output folder
        dir: PathBuf,
    },
    /// Check a scenario file and print what it would do, without running it
    Check {
        /// Scenario file (TOML); omit it to check the built-in default
        scenario: Option<PathBuf>,
    },
    /// Measure speed on a benchmark deck (particle-steps per second, time per stage, memory)
    Bench {
        /// The deck: `chute` (LAMMPS's bench/in.chute, 32,000 spheres), `bed` (a settled
        /// polydisperse Hertz-Mindlin bed; above 28,000 spheres, copies of one settled bed of
        /// at most 28,000 side by side), `gas` (a dilute granular gas)
        name: String,
        /// Chute contact model: `hooke` (the LAMMPS deck) or `hertz` (Hertz-Mindlin variant)
        #[arg(long, default_value = "hooke")]
        model: String,
        /// Steps to time
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Chute: read the deck from this LAMMPS data file (atom_style sphere) instead of
        /// generating LAMMPS's chute (32,000 spheres on a frozen rough base, 26 degrees)
        #[arg(long)]
        data: Option<PathBuf>,
        /// Chute: write the deck as a LAMMPS data file (for `lmp -in bench/in.chute -var DATA
        /// FILE`) and exit
        #[arg(long, value_name = "FILE")]
        write_data: Option<PathBuf>,
        /// Chute: tile the deck NXxNY times in x and y (4x2: 256,000 spheres)
        #[arg(long, default_value = "1x1")]
        replicate: String,
        /// Bed and gas: number of spheres
        #[arg(long, default_value_t = 100_000)]
        particles: usize,
        /// Threads (results are bitwise the same for any number), or a list such as 1,2,1,2:
        /// the deck is built once (with the most threads named) and timed once per entry, one
        /// run after the other on the same state
        #[arg(long, default_value = "1")]
        threads: String,
        /// `cpu` or `gpu` (the bed then settles on the device, under 1 g, for --settle steps)
        #[arg(long, value_parser = parse_backend, default_value = "cpu")]
        backend: scenario::Backend,
        /// GPU bed: settling steps before the timed ones
        #[arg(long, default_value_t = 20_000)]
        settle: u64,
    },
    /// Run the validation cases against their analytical or published values
    Validate {
        /// Run only these cases (see --list)
        #[arg(long)]
        case: Vec<String>,
        /// List the cases and exit
        #[arg(long)]
        list: bool,
    },
}

fn load(path: Option<&Path>) -> Result<(String, String, Built), String> {
    let (name, text) = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: cannot read the file: {e}", p.display()))?;
            (p.display().to_string(), text)
        }
        None => ("default (built in)".to_string(), DEFAULT_SCENARIO.to_string()),
    };
    let built = scenario::build(&name, &text).map_err(|e| e.to_string())?;
    Ok((name, text, built))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run { scenario, out, steps, resume, variant, jobs, threads, backend } => {
            cmd_run(scenario.as_deref(), out, steps, resume, variant, jobs, threads, backend, cli.quiet)
        }
        Command::Render { dir } => cmd_render(&dir, cli.quiet),
        Command::Check { scenario } => cmd_check(scenario.as_deref()),
        Command::Validate { case, list } => cmd_validate(&case, list, cli.quiet),
        Command::Bench { name, model, steps, data, write_data, replicate, particles, threads, backend, settle } => {
            let deck = DeckSource { data, write: write_data };
            cmd_bench(&name, &model, steps, &deck, &replicate, particles, &threads, backend, settle)
        }
    }
}

/// This process's rank and the number of processes when `mpirun`/`mpiexec` started it, from
/// the launcher's environment (Open MPI, MPICH/PMI); `None` otherwise. Read before MPI starts,
/// so that a build without MPI can still tell.
fn launcher() -> Option<(usize, usize)> {
    let var = |names: &[&str]| names.iter().find_map(|v| std::env::var(v).ok()?.parse().ok());
    let size = var(&["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"])?;
    Some((var(&["OMPI_COMM_WORLD_RANK", "PMI_RANK"]).unwrap_or(0), size))
}

/// This process's rank under mpirun (0 otherwise).
fn mpi_rank() -> usize {
    launcher().map_or(0, |l| l.0)
}

/// The number of processes mpirun started (1 otherwise).
fn mpi_size() -> usize {
    launcher().map_or(1, |l| l.1)
}

fn parse_backend(s: &str) -> Result<scenario::Backend, String> {
    match s {
        "cpu" => Ok(scenario::Backend::Cpu),
        "gpu" => Ok(scenario::Backend::Gpu),
        other => Err(format!("'{other}' is not a backend: cpu or gpu")),
    }
}

fn cmd_render(dir: &Path, quiet: bool) -> ExitCode {
    match report::render(dir) {
        Ok(r) => {
            if !quiet {
                print!("{}", report::text(&r, None));
                println!("Written to {}: analysis.json, report.md and the pictures.", dir.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn read_scenario(path: Option<&Path>) -> Result<(String, String), String> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("{}: cannot read the file: {e}", p.display()))?;
            Ok((p.display().to_string(), text))
        }
        None => Ok(("default (built in)".to_string(), DEFAULT_SCENARIO.to_string())),
    }
}

/// How a run computes: threads of the CPU engine, and the backend (over the scenario's).
#[derive(Debug, Clone, Copy)]
struct Exec {
    threads: usize,
    backend: Option<scenario::Backend>,
}

/// Runs one scenario text into `out`; returns the exit code and, when the run finished and
/// the scenario has an `[analysis]` table, its report.
#[allow(clippy::too_many_arguments)]
fn run_one(
    name: String,
    base_dir: &Path,
    text: String,
    out: PathBuf,
    steps: Option<u64>,
    resume: Option<PathBuf>,
    exec: Exec,
    quiet: bool,
) -> (ExitCode, Option<report::Report>) {
    let threads = exec.threads;
    let mut built = match scenario::build_in(&name, base_dir, &text) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: {e}");
            return (ExitCode::from(2), None);
        }
    };
    if let Err(e) = built.sim.set_threads(threads) {
        eprintln!("error: --threads: {e}");
        return (ExitCode::from(2), None);
    }
    let analyse = built.scenario.analysis.is_some();
    let title = built.scenario.title.clone();
    if !quiet && mpi_rank() == 0 {
        println!(
            "Running {name}: {} particles now, {} to pour, {} steps of {:.3e} s.",
            built.sim.particles().len(),
            built.pending_pour,
            steps.map_or(built.steps, |s| s.min(built.steps)),
            built.sim.config().dt
        );
    }
    let opts = run::RunOptions {
        out,
        quiet,
        max_steps: steps,
        scenario_name: name,
        scenario_text: text,
        resume,
        backend: exec.backend,
    };
    #[cfg(feature = "mpi")]
    let result = if launcher().is_some() { mpi_run::run(built, &opts) } else { run::run(built, &opts) };
    #[cfg(not(feature = "mpi"))]
    let result = run::run(built, &opts);
    match result {
        Ok(outcome) => {
            if let Some(e) = outcome.error {
                eprintln!("error: {e}");
                let frame = outcome.frame_time.map_or("none".to_string(), |t| format!("t = {t:.6} s"));
                eprintln!(
                    "Kept in {}: the frames up to the last one ({frame}), series.csv, and the last good checkpoint \
                     (step {}, t = {:.6} s, checkpoint.bin).",
                    opts.out.display(),
                    outcome.checkpoint.0,
                    outcome.checkpoint.1
                );
                return (ExitCode::from(1), None);
            }
            let code = if outcome.interrupted { ExitCode::from(130) } else { ExitCode::SUCCESS };
            // Under mpirun the first process analyses what all wrote.
            if !analyse || mpi_rank() > 0 {
                return (code, None);
            }
            match report::render(&opts.out) {
                Ok(r) => {
                    if !quiet {
                        println!();
                        print!("{}", report::text(&r, title.as_deref()));
                    }
                    (code, Some(r))
                }
                Err(e) => {
                    eprintln!("error: the run finished but its analysis failed: {e:#}");
                    (ExitCode::from(1), None)
                }
            }
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            (ExitCode::from(1), None)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn cmd_run(
    path: Option<&Path>,
    out: Option<PathBuf>,
    steps: Option<u64>,
    resume: Option<PathBuf>,
    variant: Option<String>,
    jobs: usize,
    threads: Option<usize>,
    backend: Option<scenario::Backend>,
    quiet: bool,
) -> ExitCode {
    let exec = Exec { threads: threads.unwrap_or(1), backend };
    let (name, text) = match read_scenario(path) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let stem = path.and_then(|p| p.file_stem()).map_or("default".into(), |s| s.to_string_lossy().to_string());
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(stem));
    run::install_signal_handler();
    if mpi_size() > 1 && !cfg!(feature = "mpi") {
        eprintln!(
            "error: started by mpirun on {} processes, but this build of talus has no MPI support: \
             build it with `cargo build --release -p talus-cli --features mpi` (docs/distributed.md)",
            mpi_size()
        );
        return ExitCode::from(2);
    }
    let vars = match sweep::variants(&name, &text) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if vars.is_empty() {
        if let Some(v) = variant {
            eprintln!("error: {name} has no [[variant]] tables, so --variant {v} means nothing");
            return ExitCode::from(2);
        }
        let base = path.and_then(|p| p.parent()).unwrap_or(Path::new(""));
        return run_one(name, base, text, out, steps, resume, exec, quiet).0;
    }
    if mpi_size() > 1 && (variant.is_none() || jobs > 1) {
        eprintln!("error: under mpirun a sweep runs one variant at a time: name it with --variant");
        return ExitCode::from(2);
    }
    // A sweep: check every variant before running any.
    let chosen: Vec<sweep::Variant> = match &variant {
        Some(v) => match vars.iter().find(|x| &x.name == v) {
            Some(x) => vec![x.clone()],
            None => {
                let names: Vec<&str> = vars.iter().map(|x| x.name.as_str()).collect();
                eprintln!("error: {name} has no variant `{v}`; it has {}", names.join(", "));
                return ExitCode::from(2);
            }
        },
        None => vars.clone(),
    };
    if resume.is_some() && chosen.len() != 1 {
        eprintln!("error: --resume continues one run: name it with --variant");
        return ExitCode::from(2);
    }
    for x in &chosen {
        if let Err(e) = scenario::parse(&format!("{name} (variant {}, as rewritten)", x.name), &x.text) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    if !quiet {
        println!("Sweep of {} variants from {name} into {}.", chosen.len(), out.display());
    }
    let jobs = jobs.max(1);
    type Outcome = (ExitCode, Option<report::Report>);
    let results: Vec<Outcome> = {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let slots: Vec<std::sync::Mutex<Option<Outcome>>> =
            chosen.iter().map(|_| std::sync::Mutex::new(None)).collect();
        std::thread::scope(|s| {
            for _ in 0..jobs.min(chosen.len()) {
                s.spawn(|| loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let Some(sweep::Variant { name: v, text: t, .. }) = chosen.get(k) else { break };
                    let q = quiet || jobs > 1;
                    if jobs > 1 && !quiet {
                        println!("  variant {v}: started");
                    }
                    let base = path.and_then(|p| p.parent()).unwrap_or(Path::new(""));
                    let label = format!("{name} (variant {v}, as rewritten)");
                    let r = run_one(label, base, t.clone(), out.join(v), steps, resume.clone(), exec, q);
                    if jobs > 1 && !quiet {
                        println!("  variant {v}: finished");
                    }
                    *slots[k].lock().expect("no panic") = Some(r);
                });
            }
        });
        slots.into_iter().map(|m| m.into_inner().expect("no panic").expect("every variant ran")).collect()
    };
    let mut code = ExitCode::SUCCESS;
    let mut done = Vec::new();
    for (x, (c, r)) in chosen.iter().zip(results) {
        if c != ExitCode::SUCCESS {
            code = c;
        }
        if let Some(r) = r {
            done.push((x.name.clone(), x.set.clone(), r));
        }
    }
    if !done.is_empty() {
        let title = scenario::parse(&name, &text).ok().and_then(|s| s.title).unwrap_or_else(|| name.clone());
        match sweep::summarise(&out, &title, &done) {
            Ok(s) => {
                if !quiet {
                    println!();
                    print!("{s}");
                    println!("Written to {}: sweep.md, sweep.json and one folder per variant.", out.display());
                }
            }
            Err(e) => {
                eprintln!("error: cannot summarise the sweep: {e:#}");
                code = ExitCode::from(1);
            }
        }
    }
    code
}

fn damping_name(d: Damping) -> String {
    match d {
        Damping::None => "undamped".into(),
        Damping::Restitution => "damping from restitution".into(),
        Damping::PerMass(g) => format!("damping {g} 1/s per unit mass"),
    }
}

fn describe(law: &ContactLaw) -> String {
    let n = match law.normal {
        NormalModel::Hertz { damping } => format!("Hertz, {}", damping_name(damping)),
        NormalModel::Linear { stiffness, damping } => {
            format!("linear kn = {stiffness:.4e} N/m, {}", damping_name(damping))
        }
    };
    let t = match law.tangential {
        TangentialModel::Frictionless => "frictionless".to_string(),
        TangentialModel::Mindlin { damping } => format!("Mindlin, {}", damping_name(damping)),
        TangentialModel::Linear { stiffness, damping } => {
            format!("linear kt = {stiffness:.4e} N/m, {}", damping_name(damping))
        }
    };
    let r = match law.rolling {
        RollingModel::None => String::new(),
        RollingModel::ConstantTorque => "; rolling: constant torque".into(),
        RollingModel::Epsd { damping_ratio } => format!("; rolling: EPSD (damping ratio {damping_ratio})"),
    };
    let c = match law.cohesion {
        CohesionModel::None => String::new(),
        CohesionModel::Sjkr { energy_density } => format!("; cohesion: SJKR {energy_density:.3e} J/m3"),
        CohesionModel::Jkr { work_of_adhesion } => format!("; cohesion: JKR {work_of_adhesion} J/m2"),
        CohesionModel::Dmt { work_of_adhesion } => format!("; cohesion: DMT {work_of_adhesion} J/m2"),
        CohesionModel::Capillary { surface_tension, contact_angle, volume } => format!(
            "; cohesion: liquid bridge gamma {surface_tension} N/m, angle {:.1} deg, volume {volume:.3e} m3",
            contact_angle.to_degrees()
        ),
    };
    format!(
        "normal {n}; tangential {t}{r}{}{c}{}",
        if law.twisting { "; twisting resistance" } else { "" },
        if law.clip_attractive { "; attractive force clipped" } else { "" }
    )
}

/// Single-thread speed of the default scenario on the 2-core development machine
/// (`talus run`, 7.6e6 particle-steps/s measured).
const PARTICLE_STEPS_PER_SECOND: f64 = 7.5e6;

fn cmd_check(path: Option<&Path>) -> ExitCode {
    let (name, text, mut built) = match load(path) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Every variant of a sweep is built too: a bad `set` is found before any run.
    let vars = match sweep::variants(&name, &text) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let base = path.and_then(|p| p.parent()).unwrap_or(Path::new(""));
    for x in &vars {
        if let Err(e) = scenario::build_in(&format!("{name} (variant {}, as rewritten)", x.name), base, &x.text) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    let sim = &mut built.sim;
    let dt = sim.config().dt;
    let n0 = sim.particles().len() as u64;
    let total = n0 + built.pending_pour;
    println!("Scenario {name}{}", built.scenario.title.as_ref().map_or(String::new(), |t| format!(": {t}")));
    println!("Particles: {n0} placed at the start, {} to pour, {total} in all", built.pending_pour);
    if !vars.is_empty() {
        let names: Vec<&str> = vars.iter().map(|x| x.name.as_str()).collect();
        println!("Sweep: {} variants, each checked: {}", vars.len(), names.join(", "));
    }
    println!("Materials:");
    for m in sim.materials() {
        println!(
            "  {:<12} E = {:.3e} Pa, nu = {}, rho = {} kg/m3, e = {}, mu = {}",
            m.name, m.youngs_modulus, m.poisson, m.density, m.restitution, m.friction
        );
    }
    println!("Contact laws by material pair:");
    let nm = sim.materials().len();
    for a in 0..nm {
        for b in a..nm {
            match sim.pair_props(MaterialId(a as u32), MaterialId(b as u32)) {
                Ok(p) => println!(
                    "  {}-{}: {}; e = {:.3}, mu = {:.3}, mu_r = {:.3}, E* = {:.3e} Pa, G* = {:.3e} Pa",
                    sim.materials()[a].name,
                    sim.materials()[b].name,
                    describe(&p.law),
                    p.restitution,
                    p.friction,
                    p.rolling_friction,
                    p.e_star,
                    p.g_star
                ),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            }
        }
    }
    println!("Walls: {}", sim.walls().len());
    for (k, w) in sim.walls().iter().enumerate() {
        let kind = match &w.shape {
            talus::WallShape::Plane { .. } => "plane".to_string(),
            talus::WallShape::Rect { .. } => "rectangle".to_string(),
            talus::WallShape::Revolution { r0, r1, inside, .. } => {
                format!(
                    "{} {}",
                    if r0 == r1 { "cylinder" } else { "cone" },
                    if *inside { "(inside)" } else { "(outside)" }
                )
            }
            talus::WallShape::Mesh(m) => format!("mesh of {} triangles", m.triangles.len()),
        };
        let moving = if w.motion.is_static() { "" } else { ", moving" };
        println!(
            "  wall[{k}]: {kind}, material '{}'{}{moving}",
            sim.materials()[w.material.0 as usize].name,
            if w.rigid { ", rigid" } else { "" }
        );
    }
    if !sim.outlet_removed().is_empty() {
        println!("Outlets: {}", sim.outlet_removed().len());
    }
    match &built.critical {
        Some(c) => println!("Time step: critical {:.4e} s, set by {}", c.dt, c.limiter),
        None => println!("Time step: no particles, no critical step"),
    }
    println!(
        "           chosen {dt:.4e} s ({}; {:.3} of critical)",
        if built.dt_auto { "auto" } else { "from the file" },
        built.critical.as_ref().map_or(f64::NAN, |c| dt / c.dt)
    );
    println!(
        "Steps: {} ({:.4} s simulated); a VTK frame every {} steps ({} frames), a series row every {} steps",
        built.steps,
        built.steps as f64 * dt,
        built.frame_every,
        built.steps / built.frame_every + 1,
        built.series_every
    );
    let mem = total as f64 * BYTES_PER_PARTICLE;
    println!("Estimated memory: {:.1} MB ({BYTES_PER_PARTICLE:.0} B per particle)", mem / 1e6);
    // A poured particle is present, on average, from the middle of its pour window on.
    let t_end = built.steps as f64 * dt;
    let poured: f64 =
        sim.pours().iter().map(|p| p.total() as f64 * (t_end - 0.5 * (p.start + p.end.min(t_end))).max(0.0) / dt).sum();
    let particle_steps = n0 as f64 * built.steps as f64 + poured;
    println!(
        "Estimated run time: {:.0} s on one core (at {PARTICLE_STEPS_PER_SECOND:.1e} particle-steps/s)",
        particle_steps / PARTICLE_STEPS_PER_SECOND
    );
    #[cfg(feature = "gpu")]
    {
        let g = &built.scenario.gpu;
        let opts = talus_gpu::GpuOptions { slots: g.slots, max_neighbors: g.max_neighbors, ..Default::default() };
        let chosen = built.scenario.run.backend == scenario::Backend::Gpu;
        match sim.device_setup().map_err(talus_gpu::GpuError::from).and_then(|s| talus_gpu::check_supported(&s)) {
            Ok(()) => {
                // The grid has at most about four cells per particle (or 10^5).
                let cells = (4 * total).max(100_000);
                let bytes = talus_gpu::device_memory(total, cells, &opts);
                println!(
                    "GPU backend{}: supported; about {:.1} MB of device memory ({} B per particle with {} history slots and {} neighbours)",
                    if chosen { " (chosen in [run])" } else { "" },
                    bytes as f64 / 1e6,
                    talus_gpu::layout::bytes_per_particle(opts.slots, opts.max_neighbors),
                    opts.slots,
                    opts.max_neighbors
                );
            }
            Err(e) if chosen => {
                eprintln!("error: run.backend = \"gpu\": {e}");
                return ExitCode::from(2);
            }
            Err(e) => println!("GPU backend: not available for this scenario: {e}"),
        }
    }
    println!("OK");
    ExitCode::SUCCESS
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

#[allow(clippy::too_many_arguments)]
fn cmd_bench(
    name: &str,
    model: &str,
    steps: u64,
    source: &DeckSource,
    replicate: &str,
    particles: usize,
    threads: &str,
    backend: scenario::Backend,
    settle_gpu: u64,
) -> ExitCode {
    use talus::benchmarks::{chute, gas, resident_memory, settled_bed, ChuteModel};
    let fail = |e: String| {
        eprintln!("error: {e}");
        ExitCode::from(2)
    };
    let counts: Option<Vec<usize>> =
        threads.split(',').map(|t| t.trim().parse::<usize>().ok().filter(|&t| t > 0)).collect();
    let Some(counts) = counts else {
        return fail(format!("--threads {threads}: write a number of threads (1 or more) or a list such as 1,2"));
    };
    let most = counts.iter().copied().max().unwrap_or(1);
    if name != "chute" && (source.data.is_some() || source.write.is_some()) {
        return fail(format!("--data and --write-data are the chute deck's; the {name} deck is built in"));
    }
    let mem0 = resident_memory();
    let built = match name {
        "chute" => {
            let model = match model {
                "hooke" => ChuteModel::Hooke,
                "hertz" => ChuteModel::HertzMindlin,
                other => return fail(format!("--model {other}: use hooke or hertz")),
            };
            let Some((nx, ny)) = replicate.split_once('x').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
            else {
                return fail(format!("--replicate {replicate}: write it as NXxNY, e.g. 4x2"));
            };
            if nx == 0 || ny == 0 || nx * ny > 1024 {
                return fail(format!(
                    "--replicate {replicate}: each factor must be 1 or more, the product at most 1024"
                ));
            }
            let deck = match chute_deck(source, nx, ny) {
                Ok(d) => d,
                Err(e) => return fail(e),
            };
            if let Some(path) = &source.write {
                let title = format!("LAMMPS chute deck ({} atoms) written by talus bench chute", deck.atoms.len());
                return match std::fs::write(path, talus::lammps::write(&deck, &title)) {
                    Ok(()) => {
                        println!("Wrote the chute deck, {} atoms, to {}", deck.atoms.len(), path.display());
                        ExitCode::SUCCESS
                    }
                    Err(e) => fail(format!("{}: cannot write: {e}", path.display())),
                };
            }
            chute(&deck, model).map(|s| (s, 0, format!("chute {model:?} {replicate}")))
        }
        "bed" | "gas" => {
            if !(1000..=200_000_000).contains(&particles) {
                return fail(format!("--particles {particles}: use 1000 to 200,000,000"));
            }
            if name == "bed" && backend == scenario::Backend::Gpu {
                #[cfg(feature = "gpu")]
                {
                    // Built straight into the device, without a host copy of the bed.
                    let label = "bed (polydisperse Hertz-Mindlin, size ratio 2, from a loose lattice)";
                    let (mut small, grains) = match talus::benchmarks::lattice_bed_parts(particles, 1) {
                        Ok(x) => x,
                        Err(e) => return fail(e.to_string()),
                    };
                    let make = move |gpu: &talus_gpu::Gpu| {
                        let setup = small.device_setup()?;
                        let state = talus::backend::DeviceState { particles: grains, ..Default::default() };
                        talus_gpu::GpuSim::from_parts(gpu, &setup, state, 0.0, &Default::default())
                    };
                    return bench_gpu(make, label, settle_gpu, steps, mem0);
                }
                #[cfg(not(feature = "gpu"))]
                {
                    let _ = settle_gpu;
                    return fail("this build of talus has no GPU backend (built without the 'gpu' feature)".into());
                }
            } else if name == "bed" {
                // Settling is a run: its failure (a blow-up) is an engine error, exit code 1.
                let (s, b) = match settled_bed(particles, 1, most) {
                    Ok(settled) => settled,
                    Err(e) => {
                        eprintln!("error: {e}");
                        return ExitCode::from(1);
                    }
                };
                let label = if b.tiles == 1 {
                    "bed (polydisperse Hertz-Mindlin, size ratio 2)".to_string()
                } else {
                    format!(
                        "bed (polydisperse Hertz-Mindlin, size ratio 2; {} copies of a settled bed of {}, \
                         relaxed together for {} steps)",
                        b.tiles, b.base, b.relax_steps
                    )
                };
                Ok((s, b.settle_steps, label))
            } else {
                gas(particles, 1).map(|s| (s, 0, "gas (5 % solid fraction, periodic)".to_string()))
            }
        }
        other => return fail(format!("no benchmark '{other}'; available: chute, bed, gas")),
    };
    let (mut sim, settle, label) = match built {
        Ok(x) => x,
        Err(e) => return fail(e.to_string()),
    };
    if let Err(e) = sim.set_threads(most) {
        return fail(format!("--threads: {e}"));
    }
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
        return fail("this build of talus has no GPU backend (built without the 'gpu' feature)".into());
    }
    if let Err(e) = sim.setup() {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    for (round, &threads) in counts.iter().enumerate() {
        if let Err(e) = sim.set_threads(threads) {
            return fail(format!("--threads: {e}"));
        }
        let (t0, r0) = sim.kinetic_energy();
        let before = *sim.timers();
        let builds0 = sim.neighbor_rebuilds();
        let start = Instant::now();
        if let Err(e) = sim.run(steps) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
        let secs = start.elapsed().as_secs_f64();
        let (t1, r1) = sim.kinetic_energy();
        let after = *sim.timers();
        let n = sim.particles().len();
        println!(
            "{label}: {n} spheres, {steps} steps timed{} in {secs:.2} s on {threads} thread{}",
            if round > 0 {
                " after the runs above".to_string()
            } else if settle > 0 {
                format!(" after {settle} settling steps")
            } else {
                String::new()
            },
            if threads == 1 { "" } else { "s" }
        );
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
        let rss = resident_memory();
        talus::benchmarks::release_free_memory();
        if let (Some((rss0, _)), Some((rss, _)), Some((kept, peak))) = (mem0, rss, resident_memory()) {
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
        println!("  kinetic energy: translational {t0:.6e} -> {t1:.6e}, rotational {r0:.6e} -> {r1:.6e}");
    }
    ExitCode::SUCCESS
}

/// `talus bench NAME --backend gpu`: settles (beds) and times the deck on the device, with
/// the time of every kernel.
#[cfg(feature = "gpu")]
fn bench_gpu(
    make: impl FnOnce(&talus_gpu::Gpu) -> Result<talus_gpu::GpuSim, talus_gpu::GpuError>,
    label: &str,
    settle: u64,
    steps: u64,
    mem0: Option<(u64, u64)>,
) -> ExitCode {
    let fail = |e: String| {
        eprintln!("error: {e}");
        ExitCode::from(1)
    };
    let gpu = match talus_gpu::Gpu::new() {
        Ok(g) => g,
        Err(e) => return fail(e.to_string()),
    };
    let t_up = Instant::now();
    let mut dev = match make(&gpu) {
        Ok(d) => d,
        Err(e) => return fail(e.to_string()),
    };
    let upload = t_up.elapsed().as_secs_f64();
    let n = dev.len();
    let t_settle = Instant::now();
    if let Err(e) = dev.run(settle, 0) {
        return fail(e.to_string());
    }
    let settle_s = t_settle.elapsed().as_secs_f64();
    let start = Instant::now();
    if let Err(e) = dev.run(steps, settle) {
        return fail(e.to_string());
    }
    let secs = start.elapsed().as_secs_f64();
    let (rebuilds, nmax, smax) = dev.counters();
    println!("{label}: {n} spheres on {}", gpu.describe());
    println!(
        "  {steps} steps timed in {secs:.2} s after {settle} settling steps ({settle_s:.1} s) and the upload ({upload:.1} s)"
    );
    println!("  {:.3e} particle-steps/s, {rebuilds} neighbour builds in all, most neighbours {nmax}, most history slots {smax}", n as f64 * steps as f64 / secs);
    let reps = 5;
    let _ = dev.request_rebuild();
    match dev.profile(reps) {
        Ok(times) => {
            println!("  time per kernel launch (a rebuild forced; each kernel {reps} times on its own):");
            for (name, t) in times {
                println!("    {name:<14} {:10.1} us", t * 1e6);
            }
        }
        Err(e) => return fail(e.to_string()),
    }
    match dev.kinetic_energy() {
        Ok((t, r)) => println!("  kinetic energy at the end: translational {t:.6e} J, rotational {r:.6e} J"),
        Err(e) => return fail(e.to_string()),
    }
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
    ExitCode::SUCCESS
}

fn cmd_validate(only: &[String], list: bool, quiet: bool) -> ExitCode {
    let cases = talus::validation::cases();
    if list {
        for c in &cases {
            println!("{:<20} {}", c.name, c.description);
        }
        return ExitCode::SUCCESS;
    }
    for name in only {
        if !cases.iter().any(|c| c.name == name) {
            eprintln!("error: no validation case '{name}'; `talus validate --list` shows them");
            return ExitCode::from(2);
        }
    }
    let mut failed = 0;
    let mut total = 0;
    if !quiet {
        println!(
            "{:<44} {:<40} {:>13} {:>13} {:>10} {:>10}  result",
            "case", "quantity", "expected", "measured", "error", "tolerance"
        );
    }
    for case in cases.iter().filter(|c| only.is_empty() || only.iter().any(|o| o == c.name)) {
        let t0 = Instant::now();
        match (case.run)() {
            Ok(checks) => {
                for c in &checks {
                    total += 1;
                    let ok = c.passed();
                    if !ok {
                        failed += 1;
                    }
                    if !quiet || !ok {
                        let (kind, tol) = match c.tolerance {
                            talus::validation::Tolerance::Relative(t) => ("rel", t),
                            talus::validation::Tolerance::Absolute(t) => ("abs", t),
                            talus::validation::Tolerance::AtLeast => ("min", 0.0),
                        };
                        println!(
                            "{:<44} {:<40} {:>13.6e} {:>13.6e} {:>10.3e} {kind} {:>6.0e}  {}",
                            c.case,
                            c.quantity,
                            c.expected,
                            c.measured,
                            c.error(),
                            tol,
                            if ok { "pass" } else { "FAIL" }
                        );
                    }
                }
            }
            Err(e) => {
                total += 1;
                failed += 1;
                println!("{:<44} could not run: {e}", case.name);
            }
        }
        if !quiet {
            println!("  ({} took {:.1} s: {})", case.name, t0.elapsed().as_secs_f64(), case.description);
        }
    }
    println!("{} passed, {} failed", total - failed, failed);
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
