//! `talus run`: one scenario, or every variant of a sweep, with outputs and the end-of-run
//! report (the loop itself is `crate::driver`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[cfg(feature = "mpi")]
use super::launcher;
use super::{mpi_rank, mpi_size, parse_backend, read_scenario};
use crate::{driver, report, scenario, sweep};

/// The arguments of `talus run`.
#[derive(clap::Args)]
pub struct Args {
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
    let opts = driver::RunOptions {
        out,
        quiet,
        max_steps: steps,
        scenario_name: name,
        scenario_text: text,
        resume,
        backend: exec.backend,
    };
    #[cfg(feature = "mpi")]
    let result = if launcher().is_some() { crate::mpi_run::run(built, &opts) } else { driver::run(built, &opts) };
    #[cfg(not(feature = "mpi"))]
    let result = driver::run(built, &opts);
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

/// Runs `talus run`.
pub fn main(args: Args, quiet: bool) -> ExitCode {
    let Args { scenario, out, steps, resume, variant, jobs, threads, backend } = args;
    let path = scenario.as_deref();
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
    driver::install_signal_handler();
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
