//! `talus render DIR`: the analyses, report and pictures of a finished run.

use std::path::PathBuf;
use std::process::ExitCode;

use crate::report;

/// Analyse a finished run: report, pictures and plots from its frames and time series
#[derive(clap::Args)]
pub struct Args {
    /// The run's output folder
    dir: PathBuf,
}

/// Runs `talus render`.
pub fn main(args: Args, quiet: bool) -> ExitCode {
    let dir = &args.dir;
    match report::render(dir) {
        Ok(r) => {
            if !quiet {
                print!("{}", report::text(&r, None));
                println!("Written to {}: analysis.json, report.md and the pictures.", dir.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
