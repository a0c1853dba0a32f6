//! Coarse-graining inside a run: samples taken on each plan's schedule from the live state,
//! without writing frames.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use talus::analysis::coarse_grain::{sample_of, Sample};
use talus::Simulation;

use super::{Averager, Plan};
use crate::output::write_atomic;

/// The averages a run takes as it steps.
pub struct Sampler {
    averagers: Vec<Averager>,
    dir: PathBuf,
}

impl Sampler {
    /// The plans of a run writing into `dir`; resumed at time `resumed`, they continue the
    /// averages its folder holds.
    pub fn new(plans: Vec<Plan>, dir: &Path, resumed: Option<f64>) -> Result<Self> {
        let mut averagers: Vec<Averager> = plans.into_iter().map(Averager::new).collect();
        if let Some(t) = resumed {
            for a in &mut averagers {
                a.resume(dir, t)?;
            }
        }
        Ok(Sampler { averagers, dir: dir.to_path_buf() })
    }

    /// Whether there is nothing to sample.
    pub fn is_empty(&self) -> bool {
        self.averagers.is_empty()
    }

    /// Steps from `step` to the next sample of any plan.
    pub fn steps_to_next(&self, step: u64) -> u64 {
        self.averagers.iter().map(|a| a.plan.every.steps_to_next(step)).min().unwrap_or(u64::MAX)
    }

    /// Whether some sample is due at `step`.
    pub fn due_at(&self, step: u64) -> bool {
        self.averagers.iter().any(|a| a.plan.every.due(step))
    }

    /// Takes the samples due at the state's step (the grains and contacts gathered once for
    /// every plan that takes one).
    pub fn sample_due(&mut self, sim: &Simulation) -> Result<()> {
        let (step, t) = (sim.step_count(), sim.time());
        let due = |a: &Averager| a.plan.every.due(step) && a.wants(t);
        if !self.averagers.iter().any(due) {
            return Ok(());
        }
        let (grains, contacts) = sample_of(sim);
        let sample = Sample { grains: &grains, contacts: &contacts };
        for a in self.averagers.iter_mut().filter(|a| due(a)) {
            a.add(&self.dir, t, &sample)?;
        }
        Ok(())
    }

    /// Writes the open windows' sums beside the checkpoint, so that a resume continues them.
    pub fn save_partial(&self) -> Result<()> {
        for a in &self.averagers {
            let path = self.dir.join(format!("cg_{}.partial", a.plan.name));
            match a.partial() {
                Some(bytes) => {
                    write_atomic(&path, &bytes).with_context(|| format!("cannot write {}", path.display()))?
                }
                None => {
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
        Ok(())
    }

    /// Writes every open window, the collections, indexes and plots; `complete`: the run
    /// reached its end, and the windows end with it.
    pub fn finish(&mut self, complete: bool) -> Result<()> {
        for a in &mut self.averagers {
            a.finish(&self.dir, complete)?;
        }
        Ok(())
    }
}
