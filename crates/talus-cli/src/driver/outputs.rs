//! A run's files in its output folder while it steps: VTK frames, `series.csv` and
//! `checkpoint.bin`, when each is due, and what the last good state leaves at the end. The
//! same for a serial run and a distributed one ([`RunState`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use talus::checkpoint::Provenance;
use talus::Simulation;

use crate::output::series::{Columns, Row};
use crate::output::{write_atomic, FrameOptions, FrameWriter, Series, Shown};
use crate::scenario::Every;

/// What a run's outputs are written from: one simulation, or a distributed one, whose calls
/// are collective (every rank makes each in the same order; rank 0 writes the shared files).
pub(crate) trait RunState {
    /// The state the frames are written from (in a distributed run, this rank's share).
    fn local(&self) -> &Simulation;
    /// The series row of the whole system now.
    fn row(&self) -> Row;
    /// The whole system's checkpoint, on the rank that writes it (None on the others).
    fn checkpoint(&self, provenance: &Provenance) -> Option<Vec<u8>>;
}

impl RunState for Simulation {
    fn local(&self) -> &Simulation {
        self
    }

    fn row(&self) -> Row {
        Row::of(self)
    }

    fn checkpoint(&self, provenance: &Provenance) -> Option<Vec<u8>> {
        Some(Simulation::checkpoint(self, provenance))
    }
}

/// When the outputs are due: steps between series rows and between checkpoints, the VTK
/// frames' schedule (None: no frames), and the wall-clock seconds after which a checkpoint
/// is written whatever the step (infinite: never).
#[derive(Clone, Copy)]
pub(crate) struct Schedule {
    pub series_every: u64,
    pub checkpoint_every: u64,
    pub frames: Option<Every>,
    pub checkpoint_wall_seconds: f64,
}

impl Schedule {
    /// Steps from `step` to the next output due by step count.
    pub fn steps_to_next(&self, step: u64) -> u64 {
        let n = super::to_next(step, self.series_every).min(super::to_next(step, self.checkpoint_every));
        self.frames.map_or(n, |every| n.min(every.steps_to_next(step)))
    }
}

/// What falls due at a step: a series row, a VTK frame (with the contact network or not), and
/// whether something needs the host's state (a checkpoint, a coarse-grained sample). A
/// backend that keeps its state where it steps (the GPU) can give the row and the frame's
/// state and contacts without it, the rest only the host's simulation gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Due {
    pub row: bool,
    pub frame: bool,
    /// The frame shows the contact network.
    pub contacts: bool,
    pub host: bool,
}

/// What a backend gave at the end of a stretch it kept its state through: the step and time
/// it reached, its series row, its state for a frame and the frame's contact network, when
/// they were due.
pub(crate) struct Given {
    pub step: u64,
    pub time: f64,
    pub row: Option<Row>,
    pub frame: Option<talus::backend::DeviceState>,
    pub contacts: Option<Vec<talus::ContactInfo>>,
}

/// The output files of a run being stepped, and the time spent writing them.
pub(crate) struct Outputs<'p> {
    frames: FrameWriter,
    /// None on the ranks that do not write the shared files.
    series: Option<Series>,
    /// The output folder.
    dir: PathBuf,
    checkpoint_path: PathBuf,
    provenance: &'p Provenance,
    schedule: Schedule,
    /// Step and time of the last checkpoint written.
    last_checkpoint: (u64, f64),
    wall_checkpoint: Instant,
    /// Time spent writing.
    time: Duration,
    /// The coarse-grained averages taken as the run steps.
    coarse_grain: Option<crate::coarse_grain::Sampler>,
}

/// How a run's outputs start: afresh, or continuing a resumed run's files up to its time.
pub(crate) struct Start<'a> {
    pub out: &'a Path,
    pub frames: FrameOptions,
    /// This rank and the number of ranks, in a distributed run.
    pub piece: Option<(usize, usize)>,
    /// Whether this process writes `series.csv`.
    pub writes_series: bool,
    /// Some: resumed at this time, with the rows of `series.csv` the resume keeps.
    pub resumed: Option<(f64, Option<&'a str>)>,
    /// Walls and outlets, the series's columns.
    pub columns: Columns,
}

impl<'p> Outputs<'p> {
    /// Opens the frames' collections and `series.csv` in `start.out` (which exists), for the
    /// state `now`; a fresh run writes its first frame, row and checkpoint at once.
    pub fn open(start: Start, schedule: Schedule, provenance: &'p Provenance, now: &impl RunState) -> Result<Self> {
        let Start { out, frames, piece, writes_series, resumed, columns } = start;
        let mut frames = match resumed {
            // Outputs later than the checkpoint (written before the stop) are dropped.
            Some((t, _)) => FrameWriter::resume(out, frames, t).context("cannot resume the VTK collections")?,
            None => FrameWriter::new(out, frames),
        };
        if let Some((rank, ranks)) = piece {
            frames = frames.pieces(rank, ranks);
        }
        let path = out.join("series.csv");
        let series = match (writes_series, resumed) {
            (false, _) => None,
            (true, Some((_, kept))) => Some(Series::resume(&path, kept, &columns).context("cannot resume series.csv")?),
            (true, None) => Some(Series::create(&path, &columns).context("cannot create series.csv")?),
        };
        let sim = now.local();
        let mut outputs = Outputs {
            frames,
            series,
            dir: out.to_path_buf(),
            checkpoint_path: out.join("checkpoint.bin"),
            provenance,
            schedule,
            last_checkpoint: (sim.step_count(), sim.time()),
            wall_checkpoint: Instant::now(),
            time: Duration::ZERO,
            coarse_grain: None,
        };
        if resumed.is_none() {
            outputs.write_frame(now, "cannot write a VTK frame")?;
            outputs.write_row(now)?;
            outputs.write_checkpoint(now)?;
        }
        Ok(outputs)
    }

    /// Takes the coarse-grained samples of `sampler` as the run steps; a run that starts
    /// afresh takes the first at the state `now` when due (a resumed one took it before its
    /// checkpoint).
    pub fn sample(&mut self, sampler: crate::coarse_grain::Sampler, now: &Simulation, fresh: bool) -> Result<()> {
        let mut sampler = sampler;
        if !sampler.is_empty() {
            if fresh {
                sampler.sample_due(now)?;
            }
            self.coarse_grain = Some(sampler);
        }
        Ok(())
    }

    /// Writes the coarse-grained averages at the end of this invocation (`complete`: the run
    /// reached its end; otherwise the open windows stay open for a resume).
    pub fn finish_coarse_grain(&mut self, complete: bool) -> Result<()> {
        let t0 = Instant::now();
        if let Some(s) = self.coarse_grain.as_mut() {
            s.finish(complete)?;
        }
        self.time += t0.elapsed();
        Ok(())
    }

    /// Steps from `step` to the next output due by step count.
    pub fn steps_to_next(&self, step: u64) -> u64 {
        let n = self.schedule.steps_to_next(step);
        self.coarse_grain.as_ref().map_or(n, |s| n.min(s.steps_to_next(step)))
    }

    /// What falls due at `step`, for a backend that can give a series row or a frame's state
    /// without returning the state to the host (see [`Due`]).
    pub fn due_at(&self, step: u64) -> Due {
        let s = self.schedule;
        let frame = s.frames.is_some_and(|every| every.due(step));
        Due {
            row: step % s.series_every == 0,
            frame,
            contacts: frame && self.frames.shows_contacts(),
            host: self.coarse_grain.as_ref().is_some_and(|cg| cg.due_at(step))
                || step % s.checkpoint_every == 0
                || self.wall_checkpoint.elapsed().as_secs_f64() >= s.checkpoint_wall_seconds,
        }
    }

    /// Writes what a backend gave at the end of a stretch that kept the state where it steps
    /// (see [`Outputs::due_at`]): the series row, and the frame of its state; `sim` is the
    /// host's simulation, behind it, for what it keeps (materials, walls).
    pub fn write_given(&mut self, sim: &Simulation, given: Given) -> Result<()> {
        let t0 = Instant::now();
        if let Some(row) = &given.row {
            self.append_row(row)?;
        }
        if let Some(state) = &given.frame {
            let shown = Shown::device(sim, state, given.contacts, given.time);
            self.frames.write_shown(&shown).context("cannot write a VTK frame")?;
        }
        self.time += t0.elapsed();
        Ok(())
    }

    /// Writes the outputs due at the state's step (a checkpoint also once its wall-clock
    /// interval has passed).
    pub fn write_due(&mut self, now: &impl RunState) -> Result<()> {
        let t0 = Instant::now();
        let step = now.local().step_count();
        let s = self.schedule;
        if step % s.series_every == 0 {
            self.write_row(now)?;
        }
        if s.frames.is_some_and(|every| every.due(step)) {
            self.write_frame(now, "cannot write a VTK frame")?;
        }
        if let Some(cg) = self.coarse_grain.as_mut() {
            cg.sample_due(now.local())?;
        }
        if step % s.checkpoint_every == 0 || self.wall_checkpoint.elapsed().as_secs_f64() >= s.checkpoint_wall_seconds {
            self.write_checkpoint(now)?;
        }
        self.time += t0.elapsed();
        Ok(())
    }

    /// The last good state to the disk: the frame, row and checkpoint of the state's step,
    /// where they were not written already.
    pub fn write_last(&mut self, now: &impl RunState) -> Result<()> {
        let t0 = Instant::now();
        let sim = now.local();
        if self.frames.last_time() != Some(sim.time()) {
            self.write_frame(now, "cannot write the last VTK frame")?;
        }
        if sim.step_count() % self.schedule.series_every != 0 {
            self.write_row(now)?;
        }
        if self.last_checkpoint.0 != sim.step_count() {
            self.write_checkpoint(now)?;
        }
        self.time += t0.elapsed();
        Ok(())
    }

    /// Writes `bytes` into the folder as `name`, counting the time as output's.
    pub fn write_file(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let t0 = Instant::now();
        write_atomic(&self.dir.join(name), bytes).with_context(|| format!("cannot write {name}"))?;
        self.time += t0.elapsed();
        Ok(())
    }

    /// VTK frames written by this invocation, and the time of the last one.
    pub fn frames(&self) -> (usize, Option<f64>) {
        (self.frames.frames(), self.frames.last_time())
    }

    /// Step and time of the last checkpoint written.
    pub fn last_checkpoint(&self) -> (u64, f64) {
        self.last_checkpoint
    }

    /// Time spent writing.
    pub fn time(&self) -> Duration {
        self.time
    }

    fn write_frame(&mut self, now: &impl RunState, failed: &'static str) -> Result<()> {
        if self.schedule.frames.is_some() {
            self.frames.write(now.local()).context(failed)?;
        }
        Ok(())
    }

    fn write_row(&mut self, now: &impl RunState) -> Result<()> {
        // Collective in a distributed run: every rank sums, rank 0 writes.
        self.append_row(&now.row())
    }

    /// Appends `row` to `series.csv`, on the process that writes it.
    fn append_row(&mut self, row: &Row) -> Result<()> {
        if let Some(series) = self.series.as_mut() {
            series.write_row(row).context("cannot write series.csv")?;
        }
        Ok(())
    }

    fn write_checkpoint(&mut self, now: &impl RunState) -> Result<()> {
        if let Some(bytes) = now.checkpoint(self.provenance) {
            write_atomic(&self.checkpoint_path, &bytes)
                .with_context(|| format!("cannot write {}", self.checkpoint_path.display()))?;
        }
        if let Some(cg) = &self.coarse_grain {
            cg.save_partial()?;
        }
        let sim = now.local();
        self.last_checkpoint = (sim.step_count(), sim.time());
        self.wall_checkpoint = Instant::now();
        Ok(())
    }
}
