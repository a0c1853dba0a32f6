//! The run driver: the loop around `Simulation::run` of one scenario, with outputs, progress and a
//! clean stop on Ctrl-C or SIGTERM.

pub(crate) mod outputs;
mod progress;
mod stepper;

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};

use crate::output::{final_state_csv, write_atomic, Series};
use crate::scenario::{Backend, Built};
use crate::summary::{stages_since, RunSummary};
pub(crate) use outputs::{Due, Given, Outputs, Schedule, Start};
use progress::Meter;
use stepper::Stepper;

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

/// Asks every run of the process to stop after its current step, as Ctrl-C does (a front end
/// that keeps its own signal handling: Python's KeyboardInterrupt).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Forgets a stop request, for a front end that starts another run in the same process
/// after a stopped one (the command never does: once asked, it stops everything).
pub fn clear_stop() {
    STOP.store(false, Ordering::SeqCst);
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
    sim.restore(&bytes, provenance).map_err(|e| {
        let hint = match &e {
            // Before checkpoints were bound to the scenario's parts, they were bound to its text.
            talus::checkpoint::CheckpointError::OtherScenario { changed, .. }
                if changed.contains("the scenario text is gone") =>
            {
                "; it was written by an earlier version of talus, which bound a checkpoint to the whole scenario \
                 text: resume it with that version"
                    .to_string()
            }
            talus::checkpoint::CheckpointError::OtherScenario { .. } => format!(
                "; a resume may change the run's duration or steps, its outputs, analyses, GPU settings, backend \
                 and title, not the physics. To start this scenario from that state instead, give it \
                 [[insert]] kind = \"state\", file = \"{}\" (relative to the scenario's folder) and run it \
                 without --resume",
                ck.display()
            ),
            _ => String::new(),
        };
        anyhow::anyhow!("{}: refused: {e}{hint}", ck.display())
    })?;
    if sim.step_count() >= steps {
        if opts.quiet {
            return Ok(None);
        }
        println!(
            "{}: the run is complete, at step {} of {} (t = {:.6} s); nothing to do, and nothing was changed. \
             To go further, raise [run] duration (or steps) in the scenario and resume again: a resume accepts \
             another run length, outputs and analyses, not other physics.",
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

/// The output schedule of `built` (`wall_clock`: with its wall-clock checkpoints, which a
/// distributed run, whose ranks would not agree on them, leaves out).
pub(crate) fn schedule_of(built: &Built, wall_clock: bool) -> Schedule {
    Schedule {
        series_every: built.series_every,
        checkpoint_every: built.checkpoint_every,
        frames: built.scenario.output.vtk.then_some(built.frame_every),
        checkpoint_wall_seconds: if wall_clock { built.checkpoint_wall_seconds } else { f64::INFINITY },
    }
}

/// What `--steps` asked beyond the scenario's end, in words (`None` when it asked nothing
/// past the end): the run stops at its end.
pub(crate) fn past_end_note(opts: &RunOptions, first: u64, steps: u64) -> Option<String> {
    let asked = first.saturating_add(opts.max_steps?);
    (asked > steps).then(|| {
        format!(
            "--steps {} would go {} steps past the scenario's end (step {steps}): the run stops there; \
             to go further, raise [run] duration (or steps) and resume from the checkpoint.",
            opts.max_steps.unwrap_or(0),
            asked - steps
        )
    })
}

/// The last step this invocation runs to: the scenario's `steps`, or `max_steps` past the
/// `first`.
pub(crate) fn last_step(opts: &RunOptions, first: u64, steps: u64) -> u64 {
    opts.max_steps.map_or(steps, |m| first.saturating_add(m).min(steps)).max(first)
}

/// Runs a built scenario, writing its outputs into `opts.out`.
pub fn run(built: Built, opts: &RunOptions) -> Result<Outcome> {
    let schedule = schedule_of(&built, true);
    let Built { scenario, mut sim, steps, critical, dt_auto, pending_pour, provenance, coarse_grain, .. } = built;
    let out = &opts.out;
    sim.setup().context("the simulation cannot start")?;
    let columns = crate::output::series::Columns::of(&sim);
    // Everything that can refuse the run is done before the folder is touched.
    let Some(kept) = resume_point(&mut sim, opts, &provenance, steps)? else {
        return Ok(Outcome::complete(&sim));
    };
    let resumed = opts.resume.as_ref().map(|_| (sim.time(), kept.as_deref()));
    let frames = scenario.output.frames();
    let start = Start { out, frames, piece: None, writes_series: true, resumed, columns };
    prepare_folder(out, opts)?;
    let mut outputs = Outputs::open(start, schedule, &provenance, &sim)?;
    let sampler = crate::coarse_grain::Sampler::new(coarse_grain, out, resumed.map(|r| r.0))?;
    outputs.sample(sampler, &sim, resumed.is_none())?;
    let (first, start) = (sim.step_count(), (sim.step_count(), sim.time()));
    let last = last_step(opts, first, steps);
    if !opts.quiet {
        let n = sim.particles().len() as u64;
        println!("{}", running_line(&opts.scenario_name, &sim, n, pending_pour, (first, last, steps)));
        if let Some(note) = past_end_note(opts, first, steps) {
            println!("{note}");
        }
    }
    // What this invocation does is measured from here: the start-up's outputs and force
    // evaluation are not its steps.
    let (stages_before, rebuilds_before) = (*sim.timers(), sim.neighbor_rebuilds());
    let mut meter = Meter::start(first, last, opts.quiet);
    let backend = opts.backend.unwrap_or(scenario.run.backend);
    let mut stepper = Stepper::start(backend, &scenario.gpu, &mut sim, opts.quiet)?;
    // The loop runs on the simulation's own worker thread (`in_pool`), so that with threads
    // no stage hands its work from this thread to the pool at every step.
    let error = sim.in_pool(|sim| step_to(sim, last, &mut stepper, &mut outputs, &mut meter))?;
    meter.finish();
    for w in crate::scenario::servo_chatter(&sim, sim.step_count() - first) {
        eprintln!("warning: {w}");
    }
    let interrupted = stop_requested() && sim.step_count() < last;
    outputs.finish_coarse_grain(error.is_none() && sim.step_count() >= steps)?;
    // The last good state always reaches the disk, whatever stopped the run; after a blow-up
    // the state is broken, and the frames and checkpoint already written are the last good ones.
    if error.is_none() {
        outputs.write_last(&sim)?;
        if scenario.output.final_state {
            outputs.write_file("final_state.csv", &final_state_csv(&sim))?;
        }
    }
    let summary = RunSummary {
        scenario_file: &opts.scenario_name,
        title: scenario.title.as_deref(),
        scenario_text: &opts.scenario_text,
        out,
        resumed_from: opts.resume.as_deref(),
        continue_with: &opts.continue_with,
        particles: sim.particles().len() as u64,
        still_to_pour: pending_pour.saturating_sub(sim.pours().iter().map(|p| p.inserted).sum::<u64>()),
        lost_by_face: sim.lost_by_face(),
        outlets: sim.outlet_removed().to_vec(),
        start,
        end: (sim.step_count(), sim.time()),
        steps_planned: steps,
        dt: sim.config().dt,
        particle_steps: meter.particle_steps(),
        wall: meter.wall(),
        stages: stages_since(sim.timers(), &stages_before),
        output: outputs.time(),
        rebuilds: sim.neighbor_rebuilds() - rebuilds_before,
        frames: outputs.frames().0,
        interrupted,
        error: error.as_ref().map(|e| e.to_string()),
        checkpoint: outputs.last_checkpoint(),
    };
    let mut json = summary.json(stepper.summary(), None);
    json["dt_auto"] = dt_auto.into();
    json["critical_dt"] = critical.as_ref().map(|c| c.dt).into();
    json["critical_dt_set_by"] = critical.as_ref().map(|c| c.limiter.clone()).into();
    write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&json)?.as_bytes())
        .context("cannot write summary.json")?;
    if !opts.quiet {
        summary.print(1);
    }
    let (frame_time, checkpoint) = (outputs.frames().1, outputs.last_checkpoint());
    Ok(Outcome { complete: false, interrupted, error, frame_time, checkpoint })
}

/// Steps `sim` to step `last`, or to a stop request, in stretches up to the next output due,
/// writing each as it falls due; a stretch that ends in a series row or a frame alone (not the
/// run's last, and nothing of it the host's) leaves the state where the backend steps it when
/// the backend can give them (the GPU's observation and snapshot), and the state comes back
/// to `sim` at the end. The engine error that
/// stopped it, if one did.
fn step_to(
    sim: &mut talus::Simulation,
    last: u64,
    stepper: &mut Stepper,
    outputs: &mut Outputs,
    meter: &mut Meter,
) -> Result<Option<talus::TalusError>> {
    loop {
        let before = sim.step_count() + stepper.ahead();
        if before >= last || stop_requested() {
            break;
        }
        // Particle-steps: the device counts its own (pours inside a stretch included); on the
        // CPU a stretch counts the particles at its start.
        let (particles, work_before) = (sim.particles().len() as u64, stepper.device_work());
        let work = |stepper: &Stepper, step: u64| match stepper.device_work() {
            Some(w) => w - work_before.unwrap_or(0),
            None => particles * (step - before),
        };
        let n = (last - before).min(outputs.steps_to_next(before));
        let end = before + n;
        let due = outputs.due_at(end);
        let stepped = if end < last && !due.host {
            stepper.advance_to_outputs(sim, n, due)
        } else {
            stepper.advance(sim, n).map(|()| None)
        };
        match stepped {
            Err(e) => return Ok(Some(e)),
            Ok(Some(given)) => {
                meter.record((given.step, given.time), before, work(stepper, given.step));
                outputs.write_given(sim, given)?;
            }
            Ok(None) => {
                meter.record((sim.step_count(), sim.time()), before, work(stepper, sim.step_count()));
                outputs.write_due(sim)?;
            }
        }
    }
    Ok(stepper.catch_up(sim).err())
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
