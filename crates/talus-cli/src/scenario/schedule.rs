//! `[run]` and `[output]`: the time step, the step count, and when outputs are written.

use talus::{Simulation, TalusError};

use super::error::{ScenarioError, Source};
use super::placement::{self, Origins};
use super::schema::{DtDef, Scenario};

/// The time step chosen, and the critical step it was checked against.
pub struct TimeStep {
    pub dt: f64,
    pub auto: bool,
    pub critical: Option<talus::CriticalStep>,
}

/// Sets the time step of `sim` from `run.dt` (seconds, or "auto": a fraction of the critical
/// step), refusing one above the safety fraction unless `allow_unstable_dt`.
pub fn time_step(src: &Source, scn: &Scenario, sim: &mut Simulation) -> Result<TimeStep, ScenarioError> {
    let critical = sim.critical_step().map_err(|e| src.engine("contact", e))?;
    let (dt, dt_auto) = match scn.run.dt {
        DtDef::Seconds(dt) => {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(src.error("run.dt", format!("{dt} is invalid: must be > 0 (s) or \"auto\"")));
            }
            if scn.run.dt_fraction.is_some() {
                return Err(src.error("run.dt_fraction", "only used with dt = \"auto\""));
            }
            (dt, false)
        }
        DtDef::Auto(_) => {
            let f = scn.run.dt_fraction.unwrap_or(0.1);
            if !(f > 0.0 && f <= talus::timestep::SAFETY_FRACTION) {
                return Err(src.error(
                    "run.dt_fraction",
                    format!("{f} is invalid: must be in (0, {}]", talus::timestep::SAFETY_FRACTION),
                ));
            }
            let c = critical
                .as_ref()
                .ok_or_else(|| src.error("insert", "dt = \"auto\" needs particles to size the step"))?;
            (f * c.dt, true)
        }
    };
    if let Some(c) = &critical {
        let max = talus::timestep::SAFETY_FRACTION * c.dt;
        if dt > max && !scn.run.allow_unstable_dt {
            return Err(src.error(
                "run.dt",
                format!(
                    "{dt:.4e} s exceeds {} x the critical step {:.4e} s set by {}; use at most {max:.4e} s, \"auto\", or allow_unstable_dt = true",
                    talus::timestep::SAFETY_FRACTION,
                    c.dt,
                    c.limiter
                ),
            ));
        }
    }
    sim.set_dt(dt).map_err(|e| src.engine("run", e))?;
    Ok(TimeStep { dt, auto: dt_auto, critical })
}

/// Starts `sim`: everything the engine checks at start (periodic lengths, cohesion
/// calibration, the first neighbour list and forces) fails here, before any output is written.
pub fn start(src: &Source, sim: &mut Simulation, origins: &Origins) -> Result<(), ScenarioError> {
    let Err(e) = sim.setup() else { return Ok(()) };
    Err(match &e {
        TalusError::InvalidParameter { object, .. } if object == "domain" => src.engine("domain", e),
        TalusError::InvalidParameter { object, .. } if object == "shear" => src.engine("domain.shear", e),
        // The first force evaluation found overlaps beyond the blow-up limit: an input error.
        TalusError::BlowUp { particle_id, reason, .. } => placement::overlap_error(src, sim, origins, *particle_id)
            .unwrap_or_else(|| {
                src.error(
                    "insert",
                    format!(
                        "particles overlap at the start: particle id {particle_id}: {reason}; initial overlaps \
                         above run.max_overlap_fraction are refused (place the insertions apart)"
                    ),
                )
            }),
        _ => src.error("run", e.to_string()),
    })
}

/// When something recurs: every so many steps, or (an interval given in seconds) at the step
/// nearest each multiple of the interval, so that the phase never drifts: the frames of a
/// shaken bed written once a period all catch the same phase, to half a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Every {
    /// Every `n` steps.
    Steps(u64),
    /// At the steps nearest to k × `every` (s), with steps of `dt`.
    Seconds { every: f64, dt: f64 },
}

impl Every {
    /// The step nearest to the `k`-th time.
    fn step_of(every: f64, dt: f64, k: u64) -> u64 {
        (k as f64 * every / dt).round() as u64
    }

    /// Whether `step` is one of them.
    pub fn due(self, step: u64) -> bool {
        match self {
            Every::Steps(n) => step % n == 0,
            Every::Seconds { every, dt } => {
                let k = (step as f64 * dt / every).round() as u64;
                Every::step_of(every, dt, k) == step
            }
        }
    }

    /// Steps from `step` to the next one (at least 1).
    pub fn steps_to_next(self, step: u64) -> u64 {
        match self {
            Every::Steps(n) => n - step % n,
            Every::Seconds { every, dt } => {
                let mut k = (step as f64 * dt / every).floor() as u64;
                while Every::step_of(every, dt, k) <= step {
                    k += 1;
                }
                Every::step_of(every, dt, k) - step
            }
        }
    }

    /// How many in `steps` steps, the first at step 0 included.
    pub fn count(self, steps: u64) -> u64 {
        match self {
            Every::Steps(n) => steps / n + 1,
            Every::Seconds { every, dt } => (steps as f64 * dt / every + 0.5).floor() as u64 + 1,
        }
    }

    /// The interval in steps, on average.
    pub fn mean_steps(self) -> f64 {
        match self {
            Every::Steps(n) => n as f64,
            Every::Seconds { every, dt } => every / dt,
        }
    }
}

/// When a run writes what, in steps.
pub struct Schedule {
    /// Steps to run.
    pub steps: u64,
    /// When VTK frames are written.
    pub frame_every: Every,
    /// Steps between time-series rows.
    pub series_every: u64,
    /// Steps between checkpoints (`u64::MAX`: only at the start, the end and on a stop).
    pub checkpoint_every: u64,
    /// Wall-clock seconds between checkpoints.
    pub checkpoint_wall_seconds: f64,
}

/// The run's length and its output intervals, in steps of `dt`.
pub fn schedule(src: &Source, scn: &Scenario, dt: f64) -> Result<Schedule, ScenarioError> {
    const MOST_STEPS: f64 = 1e12;
    let (steps, field) = match (scn.run.duration, scn.run.steps) {
        (Some(d), None) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(src.error("run.duration", format!("{d} is invalid: must be > 0 (s)")));
            }
            ((d / dt).ceil(), "run.duration")
        }
        (None, Some(n)) => {
            if n == 0 {
                return Err(src.error("run.steps", "must be at least 1"));
            }
            (n as f64, "run.steps")
        }
        _ => return Err(src.error("run", "give exactly one of `duration` (s) and `steps`")),
    };
    // Compared before any conversion to a count, which would saturate.
    if steps > MOST_STEPS {
        return Err(src.error(
            field,
            format!("the run would need {steps:.3e} steps of {dt:.3e} s; more than 10^12 steps is refused (check the particle sizes)"),
        ));
    }
    let steps = steps as u64;
    let total_time = steps as f64 * dt;
    let to_steps = |path: &str, secs: Option<f64>, default: f64| -> Result<u64, ScenarioError> {
        let s = secs.unwrap_or(default);
        if !(s.is_finite() && s > 0.0) {
            return Err(src.error(path, format!("{s} is invalid: must be > 0 (s)")));
        }
        Ok(((s / dt).round() as u64).max(1))
    };
    let o = &scn.output;
    let interval =
        |secs_path: &str, secs: Option<f64>, steps_path: &str, steps: Option<u64>, default: f64| match (secs, steps) {
            (Some(_), Some(_)) => {
                Err(src.error(steps_path, format!("give either `{secs_path}` (s) or `{steps_path}`, not both")))
            }
            (None, Some(0)) => Err(src.error(steps_path, "must be at least 1")),
            (None, Some(n)) => Ok(n),
            (secs, None) => to_steps(secs_path, secs, default),
        };
    let frame_steps = interval("output.every", o.every, "output.every_steps", o.every_steps, total_time / 50.0)?;
    // Frames given in seconds keep their phase (see Every).
    let frame_every = match o.every {
        Some(every) if (every / dt).round() >= 1.0 => Every::Seconds { every, dt },
        _ => Every::Steps(frame_steps),
    };
    let series_every = interval(
        "output.series_every",
        o.series_every,
        "output.series_every_steps",
        o.series_every_steps,
        frame_steps as f64 * dt / 10.0,
    )?;
    let checkpoint_every = match (o.checkpoint_every, o.checkpoint_every_steps) {
        (None, None) => u64::MAX,
        _ => interval(
            "output.checkpoint_every",
            o.checkpoint_every,
            "output.checkpoint_every_steps",
            o.checkpoint_every_steps,
            1.0,
        )?,
    };
    let checkpoint_wall_seconds = o.checkpoint_wall_seconds.unwrap_or(600.0);
    if checkpoint_wall_seconds.is_nan() || checkpoint_wall_seconds <= 0.0 {
        return Err(src.error(
            "output.checkpoint_wall_seconds",
            format!("{checkpoint_wall_seconds} is invalid: must be > 0 (s)"),
        ));
    }
    Ok(Schedule { steps, frame_every, series_every, checkpoint_every, checkpoint_wall_seconds })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An interval of 2.5 steps falls on steps 0, 3, 5, 8, 10, … (round half away from zero),
    /// never drifting as multiples of a rounded step count would (0, 3, 6, 9, …).
    #[test]
    fn intervals_in_seconds_keep_their_phase() {
        let e = Every::Seconds { every: 2.5e-3, dt: 1e-3 };
        let due: Vec<u64> = (0..=20).filter(|&s| e.due(s)).collect();
        assert_eq!(due, vec![0, 3, 5, 8, 10, 13, 15, 18, 20]);
        let mut s = 0;
        let mut walked = vec![0];
        while s < 20 {
            s += e.steps_to_next(s);
            walked.push(s);
        }
        assert_eq!(walked, due);
        assert_eq!(e.count(20), 9);
        // A million periods later the phase is still right to half a step.
        let big = 1_000_000 * 25;
        assert!(Every::Seconds { every: 2.5e-3, dt: 1e-4 }.due(big));
        assert_eq!(Every::Steps(4).steps_to_next(9), 3);
    }
}
