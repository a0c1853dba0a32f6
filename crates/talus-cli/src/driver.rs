//! The run driver: the loop around `Simulation::run` of one scenario, with outputs, progress and a
//! clean stop on Ctrl-C or SIGTERM.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use crate::output::{final_state_csv, write_atomic, FrameWriter, Series};
use crate::scenario::{Backend, Built};
use crate::summary::{stages_since, RunSummary};

/// Set by Ctrl-C or SIGTERM, never cleared: once asked, every run of the process stops (a
/// sweep's other variants too).
pub(crate) static STOP: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C / SIGTERM handler: runs stop after their current step (a run stops
/// before its first step when asked during its start-up).
pub fn install_signal_handler() {
    // A second installation (tests calling twice) is harmless to ignore.
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
}

/// Whether a stop was asked for.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// What `talus run` was asked to do.
#[derive(Clone)]
pub struct RunOptions {
    /// Output folder.
    pub out: PathBuf,
    /// No progress, no summary on the terminal.
    pub quiet: bool,
    /// Stop after this many steps instead of the scenario's count.
    pub max_steps: Option<u64>,
    /// Name of the scenario, for messages and the summary.
    pub scenario_name: String,
    /// Scenario text, echoed into the output folder.
    pub scenario_text: String,
    /// Continue from this checkpoint.
    pub resume: Option<PathBuf>,
    /// Backend chosen on the command line (over the scenario's `run.backend`).
    pub backend: Option<Backend>,
    /// The command that continues this run from its checkpoint, as the user would type it.
    pub continue_with: String,
}

/// The GPU side of a run: the device, its copy of the state, and what it did.
#[cfg(feature = "gpu")]
struct GpuRun {
    gpu: talus_gpu::Gpu,
    dev: Option<talus_gpu::GpuSim>,
    opts: talus_gpu::GpuOptions,
    stats: talus_gpu::DriveStats,
}

#[cfg(feature = "gpu")]
impl GpuRun {
    fn new(def: &crate::scenario::GpuDef, sim: &mut talus::Simulation) -> Result<GpuRun> {
        let gpu = talus_gpu::Gpu::new()?;
        let setup = sim.device_setup().context("the simulation cannot start")?;
        talus_gpu::check_supported(&setup)?;
        let opts = talus_gpu::GpuOptions { slots: def.slots, max_neighbors: def.max_neighbors, ..Default::default() };
        Ok(GpuRun { gpu, dev: None, opts, stats: Default::default() })
    }

    /// Advances `n` steps on the device; an engine-style error when it stops.
    fn advance(&mut self, sim: &mut talus::Simulation, n: u64) -> std::result::Result<(), talus::TalusError> {
        talus_gpu::drive(&self.gpu, &mut self.dev, sim, n, &self.opts, &mut self.stats).map_err(|e| match e {
            talus_gpu::GpuError::Host(e) => e,
            talus_gpu::GpuError::BlowUp { step, id, reason } => talus::TalusError::BlowUp {
                step,
                time: sim.time(),
                particle_id: id,
                reason: format!("{reason} (on the GPU)"),
            },
            other => talus::TalusError::Setup(other.to_string()),
        })
    }
}

/// The longest run of CPU steps between two looks at outputs, progress and stop requests.
const CPU_RUN: u64 = 64;

/// Steps from `step` to the next multiple of `every` (`every` = u64::MAX: never).
pub(crate) fn to_next(step: u64, every: u64) -> u64 {
    if every == u64::MAX || every == 0 {
        u64::MAX
    } else {
        every - step % every
    }
}

/// How the run ended.
pub struct Outcome {
    /// True when the checkpoint it was to resume from is of a run already complete: nothing
    /// was run or written.
    pub complete: bool,
    /// True when stopped by a signal.
    pub interrupted: bool,
    /// The engine error that stopped it, if any.
    pub error: Option<talus::TalusError>,
    /// Time of the last VTK frame written.
    pub frame_time: Option<f64>,
    /// Step and time of the last checkpoint written.
    pub checkpoint: (u64, f64),
}

impl Outcome {
    /// The outcome of a resume of a complete run.
    pub(crate) fn complete(sim: &talus::Simulation) -> Self {
        Outcome {
            complete: true,
            interrupted: false,
            error: None,
            frame_time: None,
            checkpoint: (sim.step_count(), sim.time()),
        }
    }
}

/// Prints progress: a bar on a terminal, a line every few seconds otherwise.
struct Progress {
    bar: Option<ProgressBar>,
    plain: bool,
    last: Instant,
}

impl Progress {
    fn new(steps: u64, quiet: bool) -> Self {
        if quiet {
            return Progress { bar: None, plain: false, last: Instant::now() };
        }
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(steps);
            bar.set_style(
                ProgressStyle::with_template("{bar:40.cyan/blue} {percent:>3}% {msg} ETA {eta}")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            Progress { bar: Some(bar), plain: false, last: Instant::now() }
        } else {
            Progress { bar: None, plain: true, last: Instant::now() }
        }
    }

    fn update(&mut self, step: u64, steps: u64, t: f64, rate: f64, eta: Duration) {
        if let Some(bar) = &self.bar {
            bar.set_position(step);
            bar.set_message(format!("t = {t:.4} s, {rate:.3e} particle-steps/s"));
        } else if self.plain && self.last.elapsed() >= Duration::from_secs(5) {
            self.last = Instant::now();
            eprintln!(
                "step {step}/{steps} ({:.0}%), t = {t:.4} s, {rate:.3e} particle-steps/s, ETA {:.0} s",
                100.0 * step as f64 / steps.max(1) as f64,
                eta.as_secs_f64()
            );
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// Restores `opts.resume` (when given) into `sim` and reads the rows of the folder's series
/// that the resume keeps, writing nothing: a refused resume leaves the folder as it was (or
/// absent). `Ok(None)`: the checkpoint is of a run already complete (its `steps`), which is
/// said and left unchanged. A run that does not resume keeps no rows.
pub(crate) fn resume_point(
    sim: &mut talus::Simulation,
    opts: &RunOptions,
    provenance: &talus::checkpoint::Provenance,
    steps: u64,
) -> Result<Option<Option<String>>> {
    let Some(ck) = &opts.resume else { return Ok(Some(None)) };
    let limit = crate::input::available_memory() as u64;
    let bytes = crate::input::read(ck, "checkpoint", limit).map_err(anyhow::Error::msg)?;
    sim.restore(&bytes, provenance).map_err(|e| anyhow::anyhow!("{}: refused: {e}", ck.display()))?;
    if sim.step_count() >= steps {
        if opts.quiet {
            return Ok(None);
        }
        println!(
            "{}: the run is complete, at step {} of {} (t = {:.6} s); nothing to do, and nothing was changed.",
            ck.display(),
            sim.step_count(),
            steps,
            sim.time()
        );
        return Ok(None);
    }
    if !opts.quiet {
        println!("Resuming from {} at step {} (t = {:.6} s).", ck.display(), sim.step_count(), sim.time());
    }
    let kept = Series::kept_rows(&opts.out.join("series.csv"), sim.time()).map_err(anyhow::Error::msg)?;
    Ok(Some(kept))
}

/// Makes `opts.out` ready: for a new run, the files an earlier run left there removed (the
/// folder's contract, `output::folder`), and the scenario text written.
pub(crate) fn prepare_folder(out: &std::path::Path, opts: &RunOptions) -> Result<()> {
    if opts.resume.is_none() {
        let removed = crate::output::folder::clear(out)
            .with_context(|| format!("cannot clear the earlier run's files from {}", out.display()))?;
        if !removed.is_empty() && !opts.quiet {
            println!("Removed the {} files of an earlier run from {}.", removed.len(), out.display());
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create the output folder {}", out.display()))?;
    write_atomic(&out.join("scenario.toml"), opts.scenario_text.as_bytes())
        .with_context(|| format!("cannot write into {}", out.display()))
}

/// Runs a built scenario, writing its outputs into `opts.out`.
pub fn run(built: Built, opts: &RunOptions) -> Result<Outcome> {
    let Built {
        scenario,
        mut sim,
        steps,
        frame_every,
        series_every,
        critical,
        dt_auto,
        pending_pour,
        checkpoint_every,
        checkpoint_wall_seconds,
        provenance,
        ..
    } = built;
    let out = &opts.out;
    sim.setup().context("the simulation cannot start")?;
    let walls = sim.walls().len();
    let outlets = sim.outlet_removed().len();
    // Everything that can refuse the run is done before the folder is touched.
    let Some(kept) = resume_point(&mut sim, opts, &provenance, steps)? else {
        return Ok(Outcome::complete(&sim));
    };
    let mut frames = match &opts.resume {
        // Outputs later than the checkpoint (written before the stop) are dropped.
        Some(_) => FrameWriter::resume(out, scenario.output.frames(), sim.time())
            .context("cannot resume the VTK collections")?,
        None => FrameWriter::new(out, scenario.output.frames()),
    };
    prepare_folder(out, opts)?;
    let series_path = out.join("series.csv");
    let mut series = match &opts.resume {
        Some(_) => Series::resume(&series_path, kept.as_deref(), walls, outlets).context("cannot resume series.csv")?,
        None => Series::create(&series_path, walls, outlets).context("cannot create series.csv")?,
    };
    let checkpoint_path = out.join("checkpoint.bin");
    let write_checkpoint = |sim: &talus::Simulation| {
        write_atomic(&checkpoint_path, &sim.checkpoint(&provenance))
            .with_context(|| format!("cannot write {}", checkpoint_path.display()))
    };
    if opts.resume.is_none() {
        if scenario.output.vtk {
            frames.write(&sim).context("cannot write a VTK frame")?;
        }
        series.row(&sim).context("cannot write series.csv")?;
        write_checkpoint(&sim)?;
    }
    let mut last_checkpoint = (sim.step_count(), sim.time());

    let first = sim.step_count();
    let start = (first, sim.time());
    let last = opts.max_steps.map_or(steps, |m| first.saturating_add(m).min(steps)).max(first);
    if !opts.quiet {
        let n = sim.particles().len() as u64;
        println!("{}", running_line(&opts.scenario_name, &sim, n, pending_pour, (first, last, steps)));
    }
    let mut progress = Progress::new(last - first, opts.quiet);
    // What this invocation does is measured from here: the start-up's outputs and force
    // evaluation are not its steps.
    let (stages_before, rebuilds_before) = (*sim.timers(), sim.neighbor_rebuilds());
    let mut output_time = Duration::ZERO;
    let started = Instant::now();
    let mut wall_checkpoint = Instant::now();
    let mut particle_steps: u64 = 0;
    let mut error = None;
    // The loop runs on the simulation's own worker thread (`in_pool`), so that with threads
    // no stage hands its work from this thread to the pool at every step.
    let vtk = scenario.output.vtk;
    let backend = opts.backend.unwrap_or(scenario.run.backend);
    #[cfg(feature = "gpu")]
    let mut gpu = match backend {
        Backend::Gpu => Some(GpuRun::new(&scenario.gpu, &mut sim).context("the GPU backend cannot start")?),
        Backend::Cpu => None,
    };
    #[cfg(not(feature = "gpu"))]
    if backend == Backend::Gpu {
        anyhow::bail!("this build of talus has no GPU backend (it was built without the 'gpu' feature)");
    }
    #[cfg(feature = "gpu")]
    if let (Some(g), false) = (&gpu, opts.quiet) {
        println!("Backend: GPU, {}", g.gpu.describe());
    }
    sim.in_pool(|sim| -> Result<()> {
        while sim.step_count() < last && !stop_requested() {
            let before = sim.step_count();
            let n0 = sim.particles().len() as u64;
            // Steps to the next output.
            let mut n = (last - before).min(to_next(before, series_every)).min(to_next(before, checkpoint_every));
            if vtk {
                n = n.min(frame_every.steps_to_next(before));
            }
            #[cfg(feature = "gpu")]
            if let Some(g) = gpu.as_mut() {
                // On the device, run to the next output (each brings the state to the host).
                if let Err(e) = g.advance(sim, n) {
                    error = Some(e);
                    break;
                }
            }
            #[cfg(feature = "gpu")]
            let on_cpu = gpu.is_none();
            #[cfg(not(feature = "gpu"))]
            let on_cpu = true;
            if on_cpu {
                // On the CPU in runs of at most 64 steps (a stop request waits for the end of
                // one): inside `Simulation::run` each step's opening pass joins the last
                // step's force stage, one pass over the particles less per step than
                // `Simulation::step`, with the same bits.
                if let Err(e) = sim.run(n.min(CPU_RUN)) {
                    error = Some(e);
                    break;
                }
            }
            particle_steps += n0 * (sim.step_count() - before);
            let step = sim.step_count();
            let t_out = Instant::now();
            if step % series_every == 0 {
                series.row(sim).context("cannot write series.csv")?;
            }
            if vtk && frame_every.due(step) {
                frames.write(sim).context("cannot write a VTK frame")?;
            }
            if step % checkpoint_every == 0 || wall_checkpoint.elapsed().as_secs_f64() >= checkpoint_wall_seconds {
                write_checkpoint(sim)?;
                last_checkpoint = (step, sim.time());
                wall_checkpoint = Instant::now();
            }
            output_time += t_out.elapsed();
            let done = step - first;
            if done % 64 == 0 || step - before > 1 {
                let elapsed = started.elapsed().as_secs_f64();
                let rate = particle_steps as f64 / elapsed.max(1e-9);
                let eta = Duration::from_secs_f64(elapsed / done as f64 * (last - step) as f64);
                progress.update(done, last - first, sim.time(), rate, eta);
            }
        }
        Ok(())
    })?;
    progress.finish();
    let interrupted = stop_requested() && sim.step_count() < last;

    // The last good state always reaches the disk, whatever stopped the run; after a blow-up
    // the state is broken, and the frames and checkpoint already written are the last good ones.
    let t_out = Instant::now();
    if error.is_none() {
        if scenario.output.vtk && frames.last_time() != Some(sim.time()) {
            frames.write(&sim).context("cannot write the last VTK frame")?;
        }
        if sim.step_count() % series_every != 0 {
            series.row(&sim).context("cannot write series.csv")?;
        }
        if last_checkpoint.0 != sim.step_count() {
            write_checkpoint(&sim)?;
            last_checkpoint = (sim.step_count(), sim.time());
        }
        if scenario.output.final_state {
            write_atomic(&out.join("final_state.csv"), &final_state_csv(&sim))
                .context("cannot write final_state.csv")?;
        }
    }
    output_time += t_out.elapsed();
    let still_to_pour = pending_pour.saturating_sub(sim.pours().iter().map(|p| p.inserted).sum::<u64>());
    let summary = RunSummary {
        scenario_file: &opts.scenario_name,
        title: scenario.title.as_deref(),
        scenario_text: &opts.scenario_text,
        out,
        resumed_from: opts.resume.as_deref(),
        continue_with: &opts.continue_with,
        particles: sim.particles().len() as u64,
        still_to_pour,
        lost_by_face: sim.lost_by_face(),
        outlets: sim.outlet_removed().to_vec(),
        start,
        end: (sim.step_count(), sim.time()),
        steps_planned: steps,
        dt: sim.config().dt,
        particle_steps,
        wall: started.elapsed(),
        stages: stages_since(sim.timers(), &stages_before),
        output: output_time,
        rebuilds: sim.neighbor_rebuilds() - rebuilds_before,
        frames: frames.frames(),
        interrupted,
        error: error.as_ref().map(|e| e.to_string()),
        checkpoint: last_checkpoint,
    };
    let mut json = summary.json(
        gpu_summary(
            #[cfg(feature = "gpu")]
            &gpu,
        ),
        None,
    );
    json["dt_auto"] = dt_auto.into();
    json["critical_dt"] = critical.as_ref().map(|c| c.dt).into();
    json["critical_dt_set_by"] = critical.as_ref().map(|c| c.limiter.clone()).into();
    write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&json)?.as_bytes())
        .context("cannot write summary.json")?;
    if !opts.quiet {
        summary.print(1);
    }
    Ok(Outcome { complete: false, interrupted, error, frame_time: frames.last_time(), checkpoint: last_checkpoint })
}

/// "Running …": what is about to run, its particles and its steps.
/// `steps` are this invocation's first and last step and the scenario's step count.
pub(crate) fn running_line(
    name: &str,
    sim: &talus::Simulation,
    particles: u64,
    pending_pour: u64,
    (first, last, steps): (u64, u64, u64),
) -> String {
    let inserted: u64 = sim.pours().iter().map(|p| p.inserted).sum();
    let to_pour = pending_pour.saturating_sub(inserted);
    let pour = if to_pour > 0 { format!(", {to_pour} to pour") } else { String::new() };
    let span = if first == 0 && last == steps {
        format!("{steps} steps")
    } else {
        format!("steps {first} to {last} (of {steps})")
    };
    format!("Running {name}: {particles} particles{pour}; {span}, dt = {:.3e} s.", sim.config().dt)
}

#[cfg(feature = "gpu")]
fn gpu_summary(gpu: &Option<GpuRun>) -> serde_json::Value {
    match gpu {
        None => serde_json::json!({ "kind": "cpu" }),
        Some(g) => serde_json::json!({
            "kind": "gpu",
            "device": g.gpu.describe(),
            "device_steps": g.stats.steps,
            "uploads": g.stats.uploads,
            "device_rebuilds": g.stats.rebuilds,
            "max_neighbors": g.stats.max_neighbors,
            "max_slots_used": g.stats.max_slots,
            "slots": g.opts.slots,
            "device_seconds": g.stats.device_seconds,
            "host_sync_seconds": g.stats.host_seconds,
        }),
    }
}

#[cfg(not(feature = "gpu"))]
fn gpu_summary() -> serde_json::Value {
    serde_json::json!({ "kind": "cpu" })
}
