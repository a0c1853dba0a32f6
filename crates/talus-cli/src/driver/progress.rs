//! What a run shows and counts while it steps: the progress bar (or a line every few seconds
//! when the terminal is not a terminal), and the particle-steps and wall-clock time of this
//! invocation.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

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

/// This invocation's steps from `first` to `last`: the particle-steps run, the wall-clock
/// time since it started, and the progress shown.
pub(crate) struct Meter {
    progress: Progress,
    started: Instant,
    particle_steps: u64,
    first: u64,
    last: u64,
}

impl Meter {
    /// Starts the clock for steps `first` to `last`.
    pub fn start(first: u64, last: u64, quiet: bool) -> Meter {
        Meter { progress: Progress::new(last - first, quiet), started: Instant::now(), particle_steps: 0, first, last }
    }

    /// Counts a stretch of steps from `before` to `step` (at `time`) that took `work`
    /// particle-steps, and shows the progress.
    pub fn record(&mut self, (step, time): (u64, f64), before: u64, work: u64) {
        self.particle_steps += work;
        let done = step - self.first;
        if done % 64 == 0 || step - before > 1 {
            let elapsed = self.started.elapsed().as_secs_f64();
            let rate = self.particle_steps as f64 / elapsed.max(1e-9);
            let eta = Duration::from_secs_f64(elapsed / done as f64 * (self.last - step) as f64);
            self.progress.update(done, self.last - self.first, time, rate, eta);
        }
    }

    /// Takes the progress bar off the terminal.
    pub fn finish(&self) {
        self.progress.finish();
    }

    /// Particle-steps run.
    pub fn particle_steps(&self) -> u64 {
        self.particle_steps
    }

    /// Wall-clock time since the start.
    pub fn wall(&self) -> Duration {
        self.started.elapsed()
    }
}
