//! `talus run`: the driver loop around `Simulation::step`, with outputs, progress and a
//! clean stop on Ctrl-C or SIGTERM.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};

use crate::output::{final_state_csv, write_atomic, FrameWriter, Series};
use crate::scenario::Built;

static STOP: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C / SIGTERM handler: the run stops after the current step.
pub fn install_signal_handler() {
    // A second installation (tests calling twice) is harmless to ignore.
    let _ = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst));
}

/// What `talus run` was asked to do.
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
}

/// How the run ended.
pub struct Outcome {
    /// True when stopped by a signal.
    pub interrupted: bool,
    /// The engine error that stopped it, if any.
    pub error: Option<talus::TalusError>,
    /// Time of the last VTK frame written.
    pub frame_time: Option<f64>,
    /// Step and time of the last checkpoint written.
    pub checkpoint: (u64, f64),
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
        scenario_hash,
    } = built;
    let out = &opts.out;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create the output folder {}", out.display()))?;
    write_atomic(&out.join("scenario.toml"), opts.scenario_text.as_bytes())
        .with_context(|| format!("cannot write into {}", out.display()))?;

    sim.setup().context("the simulation cannot start")?;
    let walls = sim.walls().len();
    let outlets = sim.outlet_removed().len();
    let (mut frames, mut series) = match &opts.resume {
        Some(ck) => {
            let bytes = std::fs::read(ck).with_context(|| format!("cannot read the checkpoint {}", ck.display()))?;
            sim.restore(&bytes, scenario_hash).map_err(|e| anyhow::anyhow!("{}: refused: {e}", ck.display()))?;
            if !opts.quiet {
                println!("Resuming from {} at step {} (t = {:.6} s).", ck.display(), sim.step_count(), sim.time());
            }
            // Outputs later than the checkpoint (written before the stop) are dropped.
            let frames = FrameWriter::resume(out, scenario.output.contacts, sim.time())
                .context("cannot resume the VTK collections")?;
            let series = Series::resume(&out.join("series.csv"), walls, outlets, sim.time())
                .context("cannot resume series.csv")?;
            (frames, series)
        }
        None => (
            FrameWriter::new(out, scenario.output.contacts),
            Series::create(&out.join("series.csv"), walls, outlets).context("cannot create series.csv")?,
        ),
    };
    let checkpoint_path = out.join("checkpoint.bin");
    let write_checkpoint = |sim: &talus::Simulation| {
        write_atomic(&checkpoint_path, &sim.checkpoint(scenario_hash))
            .with_context(|| format!("cannot write {}", checkpoint_path.display()))
    };
    let mut output_time = Duration::ZERO;
    let t_out = Instant::now();
    if opts.resume.is_none() {
        if scenario.output.vtk {
            frames.write(&sim).context("cannot write a VTK frame")?;
        }
        series.row(&sim).context("cannot write series.csv")?;
        write_checkpoint(&sim)?;
    }
    let mut last_checkpoint = (sim.step_count(), sim.time());
    output_time += t_out.elapsed();

    let first = sim.step_count();
    let last = opts.max_steps.map_or(steps, |m| (first + m).min(steps)).max(first);
    let mut progress = Progress::new(last - first, opts.quiet);
    let started = Instant::now();
    let mut wall_checkpoint = Instant::now();
    let mut particle_steps: u64 = 0;
    let mut error = None;
    STOP.store(false, Ordering::SeqCst);
    // The loop runs on the simulation's own worker thread (`in_pool`), so that with threads
    // no stage hands its work from this thread to the pool at every step.
    let vtk = scenario.output.vtk;
    sim.in_pool(|sim| -> Result<()> {
        while sim.step_count() < last {
            particle_steps += sim.particles().len() as u64;
            if let Err(e) = sim.step() {
                error = Some(e);
                break;
            }
            let step = sim.step_count();
            let t_out = Instant::now();
            if step % series_every == 0 {
                series.row(sim).context("cannot write series.csv")?;
            }
            if vtk && step % frame_every == 0 {
                frames.write(sim).context("cannot write a VTK frame")?;
            }
            if step % checkpoint_every == 0 || wall_checkpoint.elapsed().as_secs_f64() >= checkpoint_wall_seconds {
                write_checkpoint(sim)?;
                last_checkpoint = (step, sim.time());
                wall_checkpoint = Instant::now();
            }
            output_time += t_out.elapsed();
            let done = step - first;
            if done % 64 == 0 {
                let elapsed = started.elapsed().as_secs_f64();
                let rate = particle_steps as f64 / elapsed.max(1e-9);
                let eta = Duration::from_secs_f64(elapsed / done as f64 * (last - step) as f64);
                progress.update(done, last - first, sim.time(), rate, eta);
            }
            if STOP.load(Ordering::SeqCst) {
                break;
            }
        }
        Ok(())
    })?;
    progress.finish();
    let done = sim.step_count() - first;
    let interrupted = STOP.load(Ordering::SeqCst) && sim.step_count() < last;
    let wall = started.elapsed();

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
    let timers = sim.timers();
    let summary = serde_json::json!({
        "talus_version": env!("CARGO_PKG_VERSION"),
        "scenario_file": opts.scenario_name,
        "title": scenario.title,
        "scenario": opts.scenario_text,
        "particles": sim.particles().len(),
        "particles_still_to_pour": pending_pour.saturating_sub(sim.pours().iter().map(|p| p.inserted).sum::<u64>()),
        "lost_particles": sim.lost_particles(),
        "steps": sim.step_count(),
        "steps_this_run": done,
        "steps_planned": steps,
        "resumed_from": opts.resume.as_ref().map(|p| p.display().to_string()),
        "checkpoint": { "file": "checkpoint.bin", "step": last_checkpoint.0, "time": last_checkpoint.1 },
        "dt": sim.config().dt,
        "dt_auto": dt_auto,
        "critical_dt": critical.as_ref().map(|c| c.dt),
        "critical_dt_set_by": critical.as_ref().map(|c| c.limiter.clone()),
        "simulated_time": sim.time(),
        "wall_time_s": wall.as_secs_f64(),
        "particle_steps": particle_steps,
        "particle_steps_per_second": particle_steps as f64 / wall.as_secs_f64().max(1e-9),
        "neighbour_rebuilds": sim.neighbor_rebuilds(),
        "frames": frames.frames(),
        "stage_seconds": {
            "neighbour_build": timers.neighbor.as_secs_f64(),
            "pair_forces": timers.pair_forces.as_secs_f64(),
            "wall_forces": timers.wall_forces.as_secs_f64(),
            "integrate": timers.integrate.as_secs_f64(),
            "output": output_time.as_secs_f64(),
        },
        "interrupted": interrupted,
        "error": error.as_ref().map(|e| e.to_string()),
    });
    write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())
        .context("cannot write summary.json")?;

    if !opts.quiet {
        print_report(out, &sim, done, steps, wall, particle_steps, frames.frames(), interrupted, output_time);
    }
    Ok(Outcome { interrupted, error, frame_time: frames.last_time(), checkpoint: last_checkpoint })
}

#[allow(clippy::too_many_arguments)]
fn print_report(
    out: &Path,
    sim: &talus::Simulation,
    done: u64,
    steps: u64,
    wall: Duration,
    particle_steps: u64,
    frames: usize,
    interrupted: bool,
    output_time: Duration,
) {
    let t = sim.timers();
    let secs = wall.as_secs_f64().max(1e-9);
    if interrupted {
        println!("Interrupted after step {done} of {steps}; everything up to here is written.");
    }
    println!(
        "Ran {done} steps ({:.4} s simulated) with {} particles in {:.1} s: {:.3e} particle-steps/s, {} neighbour rebuilds.",
        sim.time(),
        sim.particles().len(),
        secs,
        particle_steps as f64 / secs,
        sim.neighbor_rebuilds()
    );
    let pct = |d: Duration| 100.0 * d.as_secs_f64() / secs;
    println!(
        "Time went to: pair forces {:.0}%, wall forces {:.0}%, integration {:.0}%, neighbour builds {:.0}%, output {:.0}%.",
        pct(t.pair_forces),
        pct(t.wall_forces),
        pct(t.integrate),
        pct(t.neighbor),
        pct(output_time)
    );
    println!("Wrote to {}:", out.display());
    if frames > 0 {
        println!("  particles.pvd     {frames} frames of particles (open this in ParaView)");
        if out.join("contacts.pvd").exists() {
            println!("  contacts.pvd      the contact network of each frame (lines coloured by normal_force)");
        }
    }
    println!("  series.csv        energies, contacts, coordination, wall forces over time");
    if out.join("final_state.csv").exists() {
        println!("  final_state.csv   every particle at the end");
    }
    println!("  checkpoint.bin    the state to continue from: talus run SCENARIO --resume checkpoint.bin");
    println!("  summary.json      the run in numbers");
    println!(
        "Open it with:  paraview {}   (then Filters > Glyph, Glyph Type Sphere, Scale Array radius, Scale Factor 2)",
        out.join("particles.pvd").display()
    );
}
