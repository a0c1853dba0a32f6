//! `talus render DIR`: the analyses, report and pictures of a finished run.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::report::{self, FrameChoice};

/// The arguments of `talus render`.
#[derive(clap::Args)]
pub struct Args {
    /// The run's output folder
    dir: PathBuf,
    /// Analyse this frame (counted from 0) instead of the scenario's `analysis.at` or the
    /// last frame that holds particles
    #[arg(long, conflicts_with = "time")]
    frame: Option<usize>,
    /// Analyse the frame nearest to this simulated time (s)
    #[arg(long)]
    time: Option<f64>,
}

/// Runs `talus render`.
pub fn main(args: Args, quiet: bool) -> ExitCode {
    let choice = match (args.frame, args.time) {
        (Some(k), _) => FrameChoice::Index(k),
        (None, Some(t)) if t.is_finite() => FrameChoice::Time(t),
        (None, Some(t)) => {
            eprintln!("error: --time {t}: give a finite time in seconds");
            return ExitCode::from(2);
        }
        (None, None) => FrameChoice::Scenario,
    };
    match report::render(&args.dir, choice) {
        Ok(r) => {
            if !quiet {
                print!("{}", report::text(&r));
                println!("Written to {}: analysis.json, report.md and the pictures.", args.dir.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
