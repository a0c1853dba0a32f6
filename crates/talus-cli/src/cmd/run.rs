//! `talus run`: one scenario, or every variant of a sweep, with outputs and the end-of-run
//! report (the loop itself is `crate::driver`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[cfg(feature = "mpi")]
use super::launcher;
use super::{mpi_rank, mpi_size, parse_backend, read_scenario, shell_word, talus_command};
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
    #[arg(long, short, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    jobs: u64,
    /// Threads of one run (default 1). Results are bitwise the same for any number; the
    /// speed-up on the machine at hand is what `talus bench chute --threads 1,2` shows
    #[arg(long)]
    threads: Option<usize>,
    /// Where the steps run: `cpu` (the f64 engine) or `gpu` (the f32 wgpu backend, see
    /// docs/gpu.md); default: the scenario's `run.backend`, else cpu
    #[arg(long, value_parser = parse_backend)]
    backend: Option<scenario::Backend>,
    /// Replace the scenario's `seed` (every random choice: packs, pours), for a run of the
    /// same scenario with other grains; also written into the run folder's scenario.toml
    #[arg(long)]
    seed: Option<u64>,
}

/// One run: a scenario text into a folder.
struct Job {
    /// The scenario's name in messages.
    label: String,
    text: String,
    out: PathBuf,
    /// The variant of a sweep it is.
    variant: Option<String>,
}

/// The outcome of one run: its exit code and, when it finished and the scenario has an
/// `[analysis]` table, its report.
type Outcome = (ExitCode, Option<report::Report>);

/// The command that continues `job` from the checkpoint in its folder, as a user would
/// paste it: absolute paths for the checkpoint and the folder.
fn continue_command(inv: &Request, job: &Job) -> String {
    let out = std::path::absolute(&job.out).unwrap_or_else(|_| job.out.clone());
    let mut words = vec![talus_command(), "run".to_string()];
    words.extend(inv.path.as_ref().map(|p| shell_word(&p.display().to_string())));
    if let Some(v) = &job.variant {
        words.push(format!("--variant {}", shell_word(v)));
    }
    words.push(format!("--resume {}", shell_word(&out.join("checkpoint.bin").display().to_string())));
    words.push(format!("--out {}", shell_word(&out.display().to_string())));
    if let Some(b) = inv.backend {
        words.push(format!("--backend {}", b.name()));
    }
    if let Some(seed) = inv.seed {
        words.push(format!("--seed {seed}"));
    }
    words.join(" ")
}

/// Runs one scenario text into its folder.
fn run_one(inv: &Request, job: Job) -> Outcome {
    let mut built = match scenario::build_in(&job.label, &inv.base_dir, &job.text) {
        Ok(b) => b,
        Err(_) if driver::stop_requested() => {
            eprintln!("Stopped during the start-up of {} (placing its particles): nothing was written.", job.label);
            return (ExitCode::from(130), None);
        }
        Err(e) => {
            eprintln!("error: {e}");
            return (ExitCode::from(2), None);
        }
    };
    if mpi_rank() == 0 {
        for n in built.notes.iter().filter(|_| !inv.quiet) {
            eprintln!("{n}");
        }
        for w in &built.warnings {
            eprintln!("warning: {w}");
        }
    }
    if let Err(e) = built.sim.set_threads(inv.threads.max(1)) {
        eprintln!("error: --threads: {e}");
        return (ExitCode::from(2), None);
    }
    let analyse = built.scenario.analysis.is_some();
    let opts = driver::RunOptions {
        continue_with: continue_command(inv, &job),
        out: job.out,
        quiet: inv.quiet,
        max_steps: inv.steps,
        scenario_name: job.label,
        scenario_text: job.text,
        resume: inv.resume.clone(),
        backend: inv.backend,
    };
    #[cfg(feature = "mpi")]
    let result = if launcher().is_some() { crate::mpi_run::run(built, &opts) } else { driver::run(built, &opts) };
    #[cfg(not(feature = "mpi"))]
    let result = driver::run(built, &opts);
    let outcome = match result {
        Ok(outcome) => outcome,
        Err(e) => {
            eprintln!("error: {e:#}");
            return (ExitCode::from(1), None);
        }
    };
    if outcome.complete {
        return (ExitCode::SUCCESS, None);
    }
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
    // Under mpirun the first process analyses what all wrote; a stopped run is not analysed.
    if !analyse || mpi_rank() > 0 || outcome.interrupted {
        return (code, None);
    }
    match report::render(&opts.out, report::FrameChoice::default()) {
        Ok(r) => {
            if !inv.quiet {
                println!();
                print!("{}", report::text(&r));
            }
            (code, Some(r))
        }
        Err(e) => {
            eprintln!("error: the run finished but its analysis failed: {e:#}");
            (ExitCode::from(1), None)
        }
    }
}

/// Fails with exit code 2 and the message.
fn usage(message: String) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// Runs `talus run`.
pub fn main(args: Args, quiet: bool) -> ExitCode {
    let Args { scenario, out, steps, resume, variant, jobs, threads, backend, seed } = args;
    // From here on a stop request (Ctrl-C, SIGTERM) stops the run, whenever it comes.
    driver::install_signal_handler();
    let path = scenario.as_deref();
    let (name, text) = match read_scenario(path) {
        Ok(x) => x,
        Err(e) => return usage(e),
    };
    let stem = path.and_then(|p| p.file_stem()).map_or("default".into(), |s| s.to_string_lossy().to_string());
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(stem));
    let base_dir = path.and_then(|p| p.parent()).unwrap_or(Path::new("")).to_path_buf();
    let request = Request {
        name,
        text,
        path: scenario.clone(),
        base_dir,
        out,
        steps,
        resume,
        variant,
        jobs: jobs as usize,
        threads: threads.unwrap_or(1),
        backend,
        seed,
        quiet,
    };
    run(&request)
}

/// One `talus run`, from wherever its scenario text came (a file, or a front end's string).
#[derive(Clone)]
pub struct Request {
    /// The scenario's name in messages (its file's path).
    pub name: String,
    /// The scenario text.
    pub text: String,
    /// The scenario file, when there is one (for the command that continues the run).
    pub path: Option<PathBuf>,
    /// The folder its relative paths (meshes, saved states) are read from.
    pub base_dir: PathBuf,
    /// The output folder (a sweep's variants go into its subfolders).
    pub out: PathBuf,
    /// `--steps`: stop after this many.
    pub steps: Option<u64>,
    /// `--resume`: continue from this checkpoint.
    pub resume: Option<PathBuf>,
    /// `--variant`: of a sweep, only this one.
    pub variant: Option<String>,
    /// `--jobs`: a sweep's variants at once.
    pub jobs: usize,
    /// `--threads` of one run.
    pub threads: usize,
    /// `--backend`.
    pub backend: Option<scenario::Backend>,
    /// `--seed`.
    pub seed: Option<u64>,
    /// `--quiet`.
    pub quiet: bool,
}

/// Runs a scenario (or every chosen variant of a sweep) as `talus run` does, and returns its
/// exit code: 0 done, 1 failed (the error printed), 2 refused input, 130 stopped.
pub fn run(r: &Request) -> ExitCode {
    let text = match r.seed {
        Some(s) => match with_seed(&r.name, &r.text, s) {
            Ok(t) => t,
            Err(e) => return usage(e),
        },
        None => r.text.clone(),
    };
    let (name, out, variant) = (r.name.clone(), r.out.clone(), r.variant.clone());
    if mpi_size() > 1 && !cfg!(feature = "mpi") {
        return usage(format!(
            "started by mpirun on {} processes, but this build of talus has no MPI support: \
             build it with `cargo build --release -p talus-cli --features mpi` (docs/distributed.md)",
            mpi_size()
        ));
    }
    let vars = match sweep::variants(&name, &text) {
        Ok(v) => v,
        Err(e) => return usage(e.to_string()),
    };
    if vars.is_empty() {
        if let Some(v) = variant {
            return usage(format!("{name} has no [[variant]] tables, so --variant {v} means nothing"));
        }
        return run_one(r, Job { label: name, text, out, variant: None }).0;
    }
    if mpi_size() > 1 && (variant.is_none() || r.jobs > 1) {
        return usage("under mpirun a sweep runs one variant at a time: name it with --variant".into());
    }
    let chosen: Vec<sweep::Variant> = match &variant {
        Some(v) => match vars.iter().find(|x| &x.name == v) {
            Some(x) => vec![x.clone()],
            None => {
                let names: Vec<&str> = vars.iter().map(|x| x.name.as_str()).collect();
                return usage(format!("{name} has no variant `{v}`; it has {}", names.join(", ")));
            }
        },
        None => vars,
    };
    if r.resume.is_some() && chosen.len() != 1 {
        return usage("--resume continues one run: name it with --variant".into());
    }
    // Every variant is checked before any runs.
    for x in &chosen {
        if let Err(e) = scenario::parse(&variant_label(&name, &x.name), &x.text) {
            return usage(e.to_string());
        }
    }
    run_sweep(r, &name, &text, &out, &chosen, r.jobs.max(1))
}

/// The scenario text with its top-level `seed` set to `seed`, the rest as written.
fn with_seed(name: &str, text: &str, seed: u64) -> Result<String, String> {
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e| format!("{name}: {e}"))?;
    doc["seed"] = toml_edit::value(i64::try_from(seed).map_err(|_| format!("--seed {seed}: at most {}", i64::MAX))?);
    Ok(doc.to_string())
}

/// A variant's name in messages.
fn variant_label(scenario: &str, variant: &str) -> String {
    format!("{scenario} (variant {variant}, as rewritten)")
}

/// Runs the chosen variants of a sweep, `jobs` at a time, each into `out/<variant>`, then
/// compares them (`sweep.md`, `sweep.json`). A stop request (Ctrl-C, SIGTERM) stops the
/// variants running and starts no other.
fn run_sweep(inv: &Request, name: &str, text: &str, out: &Path, chosen: &[sweep::Variant], jobs: usize) -> ExitCode {
    if !inv.quiet {
        println!("Sweep of {} variants from {name} into {}.", chosen.len(), out.display());
    }
    let results = run_variants(inv, name, out, chosen, jobs);
    let mut code = ExitCode::SUCCESS;
    let mut done = Vec::new();
    for (x, result) in chosen.iter().zip(&results) {
        match result {
            Some((c, r)) => {
                if *c != ExitCode::SUCCESS {
                    code = *c;
                }
                if let Some(r) = r {
                    done.push((x.name.clone(), x.set.clone(), r.clone()));
                }
            }
            None => code = ExitCode::from(130),
        }
    }
    if driver::stop_requested() {
        print_stopped_sweep(chosen, &results);
        return ExitCode::from(130);
    }
    if !done.is_empty() {
        let title = scenario::parse(name, text).ok().and_then(|s| s.title).unwrap_or_else(|| name.to_string());
        match sweep::summarise(out, &title, &done) {
            Ok(s) => {
                if !inv.quiet {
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

/// Runs the variants on `jobs` threads; `None` for a variant a stop request kept from
/// starting.
fn run_variants(inv: &Request, name: &str, out: &Path, chosen: &[sweep::Variant], jobs: usize) -> Vec<Option<Outcome>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<Outcome>>> = chosen.iter().map(|_| std::sync::Mutex::new(None)).collect();
    let loud = jobs > 1 && !inv.quiet;
    let inv = Request { quiet: inv.quiet || jobs > 1, ..inv.clone() };
    std::thread::scope(|s| {
        for _ in 0..jobs.min(chosen.len()) {
            s.spawn(|| loop {
                if driver::stop_requested() {
                    break;
                }
                let k = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                let Some(x) = chosen.get(k) else { break };
                if loud {
                    println!("  variant {}: started", x.name);
                }
                let job = Job {
                    label: variant_label(name, &x.name),
                    text: x.text.clone(),
                    out: out.join(&x.name),
                    variant: Some(x.name.clone()),
                };
                let r = run_one(&inv, job);
                if loud {
                    println!(
                        "  variant {}: {}",
                        x.name,
                        if r.0 == ExitCode::from(130) { "stopped" } else { "finished" }
                    );
                }
                *slots[k].lock().expect("no panic") = Some(r);
            });
        }
    });
    slots.into_iter().map(|m| m.into_inner().expect("no panic")).collect()
}

/// After a stop request: which variants finished, which were stopped, which never started.
fn print_stopped_sweep(chosen: &[sweep::Variant], results: &[Option<Outcome>]) {
    let names = |keep: &dyn Fn(&Option<Outcome>) -> bool| -> String {
        let v: Vec<&str> = chosen.iter().zip(results).filter(|(_, r)| keep(r)).map(|(x, _)| x.name.as_str()).collect();
        if v.is_empty() {
            "none".to_string()
        } else {
            v.join(", ")
        }
    };
    let stopped = ExitCode::from(130);
    eprintln!(
        "Sweep stopped: finished {}; stopped {}; not started {}.",
        names(&|r| r.as_ref().is_some_and(|(c, _)| *c != stopped)),
        names(&|r| r.as_ref().is_some_and(|(c, _)| *c == stopped)),
        names(&|r| r.is_none())
    );
}
