//! `mpirun -np N talus run scenario.toml`: the run loop of [`crate::driver`] over a
//! [`talus_mpi::Distributed`] system (built with the `mpi` feature; docs/distributed.md).
//!
//! Every rank builds the scenario, rank 0 writes the shared files: `series.csv` (sums over the
//! ranks), `checkpoint.bin` (the whole system, gathered: it restarts on any number of ranks,
//! or serially), `summary.json`; VTK frames are written in pieces, one `.vtu` per rank and
//! a `.pvtu` per frame that joins them, listed by `particles.pvd`.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use talus_mpi::mpi::traits::*;
use talus_mpi::{Balance, Distributed, Totals};

use crate::driver::{to_next, Outcome, RunOptions, STOP};
use crate::output::series::Row;
use crate::output::{final_state_csv, write_atomic, FrameWriter, Series};
use crate::scenario::{Backend, Built};
use crate::summary::{stages_since, RunSummary};

fn row(t: &Totals, time: f64, step: u64) -> Row {
    Row {
        time,
        step,
        particles: t.particles,
        kinetic: (t.kinetic_translational, t.kinetic_rotational),
        potential: t.potential_gravity,
        elastic: t.elastic,
        contacts: t.contacts,
        coordination: t.coordination(),
        max_overlap_ratio: t.max_overlap_ratio,
        lost: t.lost,
        wall_forces: t.wall_forces.clone(),
        wall_torques: t.wall_torques.clone(),
        outlets: t.outlets.clone(),
    }
}

/// Runs a built scenario distributed over the ranks of `mpirun`.
pub fn run(built: Built, opts: &RunOptions) -> Result<Outcome> {
    let universe = talus_mpi::mpi::initialize().context("MPI cannot start (or was started twice)")?;
    let world = universe.world();
    let (rank, size) = (world.rank() as usize, world.size() as usize);
    let Built {
        scenario, mut sim, steps, frame_every, series_every, checkpoint_every, provenance, pending_pour, ..
    } = built;
    if opts.backend.unwrap_or(scenario.run.backend) == Backend::Gpu {
        anyhow::bail!("a distributed run (mpirun) steps on the CPU: the GPU backend runs on one process only");
    }
    let out = &opts.out;
    let quiet = opts.quiet || rank != 0;
    let here = RunOptions { quiet, ..opts.clone() };
    // Every rank restores the whole checkpoint (Distributed::new then keeps its share); all
    // that can refuse the run is done before the folder is touched.
    let Some(kept) = crate::driver::resume_point(&mut sim, &here, &provenance, steps)? else {
        return Ok(Outcome::complete(&sim));
    };
    if rank == 0 {
        crate::driver::prepare_folder(out, &here)?;
    }
    world.barrier();
    let walls = sim.walls().len();
    let outlets = sim.outlet_removed().len();
    let balance = scenario.run.balance.then_some(Balance::default());
    // For final_state.csv: the gathered state is applied to a copy of the whole system.
    let template = (rank == 0 && scenario.output.final_state).then(|| sim.clone());
    let mut d = Distributed::new(world, sim, balance).context("the simulation cannot start")?;
    if !quiet {
        let dec = d.decomposition();
        println!(
            "Distributed over {size} processes: a {}x{}x{} grid of sub-domains, ghosts within {:.4e} m{}.",
            dec.dims[0],
            dec.dims[1],
            dec.dims[2],
            d.ghost_cutoff(),
            if balance.is_some() { ", cuts balanced by particle count" } else { "" }
        );
    }
    let t_now = d.share().time();
    let (mut frames, mut series) = if opts.resume.is_some() {
        let frames =
            FrameWriter::resume(out, scenario.output.frames(), t_now).context("cannot resume the VTK collections")?;
        let series = if rank == 0 {
            Some(
                Series::resume(&out.join("series.csv"), kept.as_deref(), walls, outlets)
                    .context("cannot resume series.csv")?,
            )
        } else {
            None
        };
        (frames.pieces(rank, size), series)
    } else {
        let series = if rank == 0 {
            Some(Series::create(&out.join("series.csv"), walls, outlets).context("cannot create series.csv")?)
        } else {
            None
        };
        (FrameWriter::new(out, scenario.output.frames()).pieces(rank, size), series)
    };
    let checkpoint_path = out.join("checkpoint.bin");
    let write_checkpoint = |d: &Distributed| -> Result<()> {
        if let Some(bytes) = d.checkpoint(&provenance) {
            write_atomic(&checkpoint_path, &bytes)
                .with_context(|| format!("cannot write {}", checkpoint_path.display()))?;
        }
        Ok(())
    };
    let write_row = |d: &Distributed, series: &mut Option<Series>| -> Result<()> {
        let t = d.totals();
        if let Some(s) = series.as_mut() {
            s.write_row(&row(&t, d.share().time(), d.share().step_count())).context("cannot write series.csv")?;
        }
        Ok(())
    };
    let vtk = scenario.output.vtk;
    if opts.resume.is_none() {
        if vtk {
            frames.write(d.share()).context("cannot write a VTK frame")?;
        }
        write_row(&d, &mut series)?;
        write_checkpoint(&d)?;
    }
    let mut last_checkpoint = (d.share().step_count(), d.share().time());

    let first = d.share().step_count();
    let start = (first, d.share().time());
    let last = opts.max_steps.map_or(steps, |m| first.saturating_add(m).min(steps)).max(first);
    // Collective: every rank sums.
    let total = d.totals().particles;
    if !quiet {
        let span = (first, last, steps);
        println!("{}", crate::driver::running_line(&opts.scenario_name, d.share(), total, pending_pour, span));
    }
    let (stages_before, rebuilds_before) = (*d.share().timers(), d.stats.rebuilds);
    let mut output_time = Duration::ZERO;
    let started = Instant::now();
    let mut particle_steps: u64 = 0;
    let mut error = None;
    let mut stop = false;
    let mut last_report = Instant::now();
    while d.share().step_count() < last && !stop {
        // Steps run in stretches up to the next output or signal check, so that the closing
        // half kick of each step but the last is fused into the next step's drift.
        let before = d.share().step_count();
        let mut n = (last - before)
            .min(to_next(before, series_every))
            .min(to_next(before, checkpoint_every))
            .min(to_next(before, 16));
        if vtk {
            n = n.min(frame_every.steps_to_next(before));
        }
        let n0 = d.share().owned_count() as u64;
        if let Err(e) = d.run(n) {
            error = Some(e);
            break;
        }
        // Particles at the start of the stretch (a pour inside it adds from its batch on).
        particle_steps += n0 * n;
        let step = d.share().step_count();
        let t_out = Instant::now();
        if step % series_every == 0 {
            write_row(&d, &mut series)?;
        }
        if vtk && frame_every.due(step) {
            frames.write(d.share()).context("cannot write a VTK frame")?;
        }
        if step % checkpoint_every == 0 {
            write_checkpoint(&d)?;
            last_checkpoint = (step, d.share().time());
        }
        output_time += t_out.elapsed();
        // A signal reaches the ranks at different steps: they stop together at the next
        // multiple of 16 steps after any saw it.
        if step % 16 == 0 {
            let mine = STOP.load(Ordering::SeqCst) as i32;
            let mut any = 0i32;
            d.world().all_reduce_into(&mine, &mut any, talus_mpi::mpi::collective::SystemOperation::max());
            stop = any != 0;
        }
        if !quiet && last_report.elapsed() >= Duration::from_secs(5) {
            last_report = Instant::now();
            let rate = particle_steps as f64 / started.elapsed().as_secs_f64().max(1e-9);
            eprintln!("step {step}/{last}, t = {:.4} s, {rate:.3e} particle-steps/s", d.share().time());
        }
    }
    if error.is_none() {
        if let Err(e) = d.check() {
            error = Some(e);
        }
    }
    let interrupted = stop && d.share().step_count() < last;
    let t_out = Instant::now();
    if error.is_none() {
        if vtk && frames.last_time() != Some(d.share().time()) {
            frames.write(d.share()).context("cannot write the last VTK frame")?;
        }
        if d.share().step_count() % series_every != 0 {
            write_row(&d, &mut series)?;
        }
        if last_checkpoint.0 != d.share().step_count() {
            write_checkpoint(&d)?;
            last_checkpoint = (d.share().step_count(), d.share().time());
        }
        if scenario.output.final_state {
            // The gathered state as a serial simulation's, for the same CSV.
            if let (Some(state), Some(mut whole)) = (d.gather_state(), template) {
                whole.apply_state(state).map_err(|e| anyhow::anyhow!("cannot gather the final state: {e}"))?;
                write_atomic(&out.join("final_state.csv"), &final_state_csv(&whole))
                    .context("cannot write final_state.csv")?;
            }
        }
    }
    output_time += t_out.elapsed();
    let totals = d.totals();
    let counts = d.counts();
    let particle_steps = talus_mpi::all_gather_f64(d.world(), &[particle_steps as f64]).iter().sum::<f64>() as u64;
    let stats = d.stats.clone();
    let comm: Vec<f64> = talus_mpi::all_gather_f64(
        d.world(),
        &[
            stats.step_comm.as_secs_f64(),
            stats.rebuild_time.as_secs_f64(),
            stats.step_bytes as f64,
            stats.ghosts as f64,
        ],
    );
    if rank == 0 {
        let s = d.share();
        let dec = d.decomposition();
        let summary = RunSummary {
            scenario_file: &opts.scenario_name,
            title: scenario.title.as_deref(),
            scenario_text: &opts.scenario_text,
            out,
            resumed_from: opts.resume.as_deref(),
            continue_with: &opts.continue_with,
            particles: totals.particles,
            // Every rank draws every pour's batches, so each counts all that were inserted.
            still_to_pour: pending_pour.saturating_sub(s.pours().iter().map(|p| p.inserted).sum::<u64>()),
            lost_by_face: totals.lost_by_face,
            outlets: totals.outlets.clone(),
            start,
            end: (s.step_count(), s.time()),
            steps_planned: steps,
            dt: s.config().dt,
            particle_steps,
            wall: started.elapsed(),
            // Rank 0's stages (the others' are alike; the exchanges are in `mpi`).
            stages: stages_since(s.timers(), &stages_before),
            output: output_time,
            rebuilds: stats.rebuilds - rebuilds_before,
            frames: frames.frames(),
            interrupted,
            error: error.as_ref().map(|e| e.to_string()),
            checkpoint: last_checkpoint,
        };
        let mpi = serde_json::json!({
            "ranks": size,
            "grid": dec.dims,
            "cuts": [&dec.cuts[0], &dec.cuts[1], &dec.cuts[2]],
            "particles_per_rank": counts,
            "rebuilds": stats.rebuilds,
            "balances": stats.balances,
            "exchange_seconds_per_rank": comm.chunks(4).map(|c| c[0]).collect::<Vec<_>>(),
            "rebuild_seconds_per_rank": comm.chunks(4).map(|c| c[1]).collect::<Vec<_>>(),
            "exchange_bytes_per_rank": comm.chunks(4).map(|c| c[2]).collect::<Vec<_>>(),
            "ghosts_per_rank": comm.chunks(4).map(|c| c[3]).collect::<Vec<_>>(),
        });
        let json = summary.json(serde_json::json!({ "kind": "cpu" }), Some(("mpi", mpi)));
        write_atomic(&out.join("summary.json"), serde_json::to_string_pretty(&json)?.as_bytes())
            .context("cannot write summary.json")?;
        if !quiet {
            summary.print(size);
            println!("Particles per process now: {counts:?}; each frame is a .pvtu joining one piece per process.");
        }
    }
    drop(d);
    drop(universe);
    Ok(Outcome { complete: false, interrupted, error, frame_time: frames.last_time(), checkpoint: last_checkpoint })
}
