//! The end of a run, for the serial and the distributed driver alike: `summary.json` and the
//! report on the terminal (what was run, where the particles went, where the time went, what
//! was written, and the command that continues the run).

use std::path::Path;
use std::time::Duration;

use talus::{StageTimers, DOMAIN_FACES};

/// What a run did, from its first step of this invocation to its end.
pub struct RunSummary<'a> {
    /// The scenario's name for messages (its file, or a variant's label).
    pub scenario_file: &'a str,
    /// The scenario's title.
    pub title: Option<&'a str>,
    /// The scenario's text.
    pub scenario_text: &'a str,
    /// The output folder.
    pub out: &'a Path,
    /// The checkpoint this run resumed from.
    pub resumed_from: Option<&'a Path>,
    /// The command that continues the run from its checkpoint.
    pub continue_with: &'a str,
    /// Particles now.
    pub particles: u64,
    /// Particles that pours have still to insert.
    pub still_to_pour: u64,
    /// Particles removed for leaving the domain, by face (`talus::DOMAIN_FACES`), since the
    /// run began (its first invocation).
    pub lost_by_face: [u64; 6],
    /// Per outlet: particles removed and their mass (kg), since the run began.
    pub outlets: Vec<(u64, f64)>,
    /// The step and time at which this invocation started.
    pub start: (u64, f64),
    /// The step and time at which it stopped.
    pub end: (u64, f64),
    /// The scenario's step count.
    pub steps_planned: u64,
    /// Time step (s).
    pub dt: f64,
    /// Particle-steps computed in this invocation.
    pub particle_steps: u64,
    /// Wall-clock time of this invocation's steps and outputs.
    pub wall: Duration,
    /// Time in each engine stage during it.
    pub stages: StageTimers,
    /// Time spent writing outputs during it.
    pub output: Duration,
    /// Neighbour-list builds during it.
    pub rebuilds: u64,
    /// VTK frames in the collection.
    pub frames: usize,
    /// Stopped by a signal before its last step.
    pub interrupted: bool,
    /// The engine error that stopped it.
    pub error: Option<String>,
    /// Step and time of the last checkpoint written.
    pub checkpoint: (u64, f64),
}

impl RunSummary<'_> {
    /// Steps taken in this invocation.
    pub fn steps_done(&self) -> u64 {
        self.end.0 - self.start.0
    }

    /// Particle-steps per second of this invocation (0 when it took no step).
    fn rate(&self) -> f64 {
        if self.particle_steps == 0 {
            0.0
        } else {
            self.particle_steps as f64 / self.wall.as_secs_f64().max(1e-9)
        }
    }

    /// `summary.json`'s fields; `backend` and `extra` (the distributed run's `mpi` table) are
    /// the driver's own.
    pub fn json(&self, backend: serde_json::Value, extra: Option<(&str, serde_json::Value)>) -> serde_json::Value {
        let lost: u64 = self.lost_by_face.iter().sum();
        let by_face: serde_json::Map<String, serde_json::Value> = DOMAIN_FACES
            .iter()
            .zip(self.lost_by_face)
            .filter(|(_, n)| *n > 0)
            .map(|(f, n)| (f.to_string(), n.into()))
            .collect();
        let mut v = serde_json::json!({
            "talus_version": env!("CARGO_PKG_VERSION"),
            "scenario_file": self.scenario_file,
            "title": self.title,
            "scenario": self.scenario_text,
            "particles": self.particles,
            "particles_still_to_pour": self.still_to_pour,
            "lost_particles": lost,
            "lost_by_face": by_face,
            "outlets": self.outlets.iter().map(|(n, m)| serde_json::json!({ "particles": n, "mass_kg": m })).collect::<Vec<_>>(),
            "steps": self.end.0,
            "steps_this_run": self.steps_done(),
            "first_step_this_run": self.start.0,
            "steps_planned": self.steps_planned,
            "resumed_from": self.resumed_from.map(|p| p.display().to_string()),
            "checkpoint": { "file": "checkpoint.bin", "step": self.checkpoint.0, "time": self.checkpoint.1 },
            "continue_with": self.continue_with,
            "dt": self.dt,
            "simulated_time": self.end.1,
            "simulated_time_this_run": self.end.1 - self.start.1,
            "wall_time_s": self.wall.as_secs_f64(),
            "particle_steps": self.particle_steps,
            "particle_steps_per_second": self.rate(),
            "neighbour_rebuilds": self.rebuilds,
            "frames": self.frames,
            "stage_seconds": stage_seconds(&self.stages, self.output),
            "interrupted": self.interrupted,
            "error": self.error,
            "backend": backend,
            "host_memory": self.host_memory().map(|(peak, per)| serde_json::json!({
                "peak_bytes": peak,
                "peak_bytes_per_particle": per,
            })),
        });
        if let (Some((key, value)), Some(map)) = (extra, v.as_object_mut()) {
            map.insert(key.to_string(), value);
        }
        v
    }

    /// The report on the terminal. `processes` is the number of MPI ranks (1: serial).
    pub fn print(&self, processes: usize) {
        let done = self.steps_done();
        if self.interrupted {
            println!("Interrupted at step {} of {}; everything up to here is written.", self.end.0, self.steps_planned);
        }
        println!("{}", self.steps_line(processes));
        if let Some(line) = self.particles_line() {
            println!("{line}");
        }
        if done > 0 {
            println!("{}", self.time_line());
        }
        if let Some((peak, per)) = self.host_memory() {
            println!("Host memory: {:.1} MB at its peak, {per:.0} B per particle.", peak as f64 / 1e6);
        }
        self.print_files();
    }

    /// This process's peak resident memory (bytes) and that over the particles now: the
    /// host's share of a run (on a CPU Vulkan device, the device's buffers too); None where
    /// the system does not say.
    fn host_memory(&self) -> Option<(u64, f64)> {
        let (_, peak) = talus::benchmarks::resident_memory()?;
        Some((peak, peak as f64 / self.particles.max(1) as f64))
    }

    /// "Ran N steps …": this invocation's steps and the simulated time they covered.
    fn steps_line(&self, processes: usize) -> String {
        let done = self.steps_done();
        let on = if processes > 1 { format!(" on {processes} processes") } else { String::new() };
        if done == 0 {
            return format!(
                "Ran no steps: the run was at step {} of {} (t = {:.6} s).",
                self.end.0, self.steps_planned, self.end.1
            );
        }
        let span = if self.start.0 == 0 {
            format!("t = 0 to {:.6} s", self.end.1)
        } else {
            format!("steps {} to {}, t = {:.6} to {:.6} s", self.start.0, self.end.0, self.start.1, self.end.1)
        };
        format!(
            "Ran {done} steps ({span}){on} in {:.1} s: {:.3e} particle-steps/s, {} neighbour rebuilds.",
            self.wall.as_secs_f64(),
            self.rate(),
            self.rebuilds
        )
    }

    /// Where the particles are: how many now, how many left and where; `None` when none left
    /// and none are still to come.
    fn particles_line(&self) -> Option<String> {
        let mut gone: Vec<String> = DOMAIN_FACES
            .iter()
            .zip(self.lost_by_face)
            .filter(|(_, n)| *n > 0)
            .map(|(face, n)| format!("{n} left the domain through its {face} face"))
            .collect();
        gone.extend(
            self.outlets
                .iter()
                .enumerate()
                .filter(|(_, (n, _))| *n > 0)
                .map(|(k, (n, m))| format!("{n} ({m:.4e} kg) went out through outlet[{k}]")),
        );
        let mut line = format!("Particles: {} now", self.particles);
        if !gone.is_empty() {
            line.push_str(&format!("; since the start {}", gone.join(", ")));
        }
        if self.still_to_pour > 0 {
            line.push_str(&format!("; {} still to pour", self.still_to_pour));
        }
        (!gone.is_empty() || self.still_to_pour > 0 || self.particles == 0).then(|| line + ".")
    }

    /// "Time went to: …": shares of this invocation's wall-clock time.
    fn time_line(&self) -> String {
        let secs = self.wall.as_secs_f64().max(1e-9);
        let pct = |d: Duration| 100.0 * d.as_secs_f64() / secs;
        let t = &self.stages;
        format!(
            "Time went to: pair forces {:.0}%, wall forces {:.0}%, integration {:.0}%, neighbour builds {:.0}%, output {:.0}%.",
            pct(t.pair_forces),
            pct(t.wall_forces),
            pct(t.integrate),
            pct(t.neighbor),
            pct(self.output)
        )
    }

    fn print_files(&self) {
        let out = self.out;
        println!("Wrote to {}:", out.display());
        if self.frames > 0 {
            println!("  particles.pvd     {} frames of particles (open this in ParaView)", self.frames);
            if out.join("contacts.pvd").exists() {
                println!("  contacts.pvd      the contact network of each frame (lines coloured by normal_force)");
            }
            if out.join("walls.pvd").exists() {
                println!("  walls.pvd         the walls of each frame, where they were");
            }
        }
        println!(
            "  series.csv        energies, contacts, coordination, wall forces over time (units: series_units.csv)"
        );
        if out.join("final_state.csv").exists() {
            println!("  final_state.csv   every particle at the end");
        }
        println!("  checkpoint.bin    the state at step {}, to continue from", self.checkpoint.0);
        println!("  summary.json      the run in numbers");
        if self.end.0 < self.steps_planned {
            println!("Continue with:  {}", self.continue_with);
        }
        if self.frames > 0 {
            println!(
                "Open it with:  paraview {}   (then Filters > Glyph, Glyph Type Sphere, Scale Array radius, Scale Factor 2)",
                out.join("particles.pvd").display()
            );
        }
    }
}

/// The time in each stage, for summary.json.
pub fn stage_seconds(timers: &StageTimers, output: Duration) -> serde_json::Value {
    serde_json::json!({
        "neighbour_build": timers.neighbor.as_secs_f64(),
        "pair_forces": timers.pair_forces.as_secs_f64(),
        "wall_forces": timers.wall_forces.as_secs_f64(),
        "integrate": timers.integrate.as_secs_f64(),
        "output": output.as_secs_f64(),
    })
}

/// `timers` minus `before`: the time of each stage between two readings.
pub fn stages_since(timers: &StageTimers, before: &StageTimers) -> StageTimers {
    StageTimers {
        neighbor: timers.neighbor.saturating_sub(before.neighbor),
        pair_forces: timers.pair_forces.saturating_sub(before.pair_forces),
        wall_forces: timers.wall_forces.saturating_sub(before.wall_forces),
        integrate: timers.integrate.saturating_sub(before.integrate),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary<'a>() -> RunSummary<'a> {
        RunSummary {
            scenario_file: "s.toml",
            title: None,
            scenario_text: "",
            out: Path::new("out/s"),
            resumed_from: None,
            continue_with: "talus run s.toml --resume /abs/out/s/checkpoint.bin --out /abs/out/s",
            particles: 28,
            still_to_pour: 0,
            lost_by_face: [0, 0, 0, 0, 972, 0],
            outlets: vec![(0, 0.0)],
            start: (0, 0.0),
            end: (1000, 0.01),
            steps_planned: 1000,
            dt: 1e-5,
            particle_steps: 1_000_000,
            wall: Duration::from_secs(2),
            stages: StageTimers { pair_forces: Duration::from_secs(1), ..Default::default() },
            output: Duration::from_millis(500),
            rebuilds: 3,
            frames: 11,
            interrupted: false,
            error: None,
            checkpoint: (1000, 0.01),
        }
    }

    #[test]
    fn lines_say_what_ran_where_particles_went_and_where_time_went() {
        let s = summary();
        assert_eq!(
            s.steps_line(1),
            "Ran 1000 steps (t = 0 to 0.010000 s) in 2.0 s: 5.000e5 particle-steps/s, 3 neighbour rebuilds."
        );
        assert_eq!(
            s.particles_line().unwrap(),
            "Particles: 28 now; since the start 972 left the domain through its z min face."
        );
        assert_eq!(
            s.time_line(),
            "Time went to: pair forces 50%, wall forces 0%, integration 0%, neighbour builds 0%, output 25%."
        );
    }

    #[test]
    fn a_resumed_run_names_its_own_steps_and_times() {
        let s = RunSummary { start: (60000, 0.4), end: (70000, 0.4395), steps_planned: 80000, ..summary() };
        assert_eq!(
            s.steps_line(2),
            "Ran 10000 steps (steps 60000 to 70000, t = 0.400000 to 0.439500 s) on 2 processes in 2.0 s: 5.000e5 \
             particle-steps/s, 3 neighbour rebuilds."
        );
    }

    #[test]
    fn a_run_of_no_steps_prints_no_rates_or_shares() {
        let s = RunSummary { start: (1000, 0.01), particle_steps: 0, wall: Duration::from_micros(3), ..summary() };
        assert_eq!(s.steps_line(1), "Ran no steps: the run was at step 1000 of 1000 (t = 0.010000 s).");
        assert_eq!(s.rate(), 0.0);
        assert_eq!(s.json(serde_json::json!({}), None)["particle_steps_per_second"], 0.0);
    }

    #[test]
    fn outlets_and_pours_are_named() {
        let s = RunSummary {
            particles: 0,
            lost_by_face: [0; 6],
            outlets: vec![(0, 0.0), (2990, 1.25)],
            still_to_pour: 10,
            ..summary()
        };
        assert_eq!(
            s.particles_line().unwrap(),
            "Particles: 0 now; since the start 2990 (1.2500e0 kg) went out through outlet[1]; 10 still to pour."
        );
        let nothing = RunSummary { lost_by_face: [0; 6], ..summary() };
        assert_eq!(nothing.particles_line(), None);
    }
}
