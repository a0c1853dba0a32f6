//! `talus validate`: the validation cases against their analytical or published values.

use std::process::ExitCode;
use std::time::Instant;

/// Run the validation cases against their analytical or published values
#[derive(clap::Args)]
pub struct Args {
    /// Run only these cases (see --list)
    #[arg(long)]
    case: Vec<String>,
    /// List the cases and exit
    #[arg(long)]
    list: bool,
}

/// Runs `talus validate`.
pub fn main(args: Args, quiet: bool) -> ExitCode {
    let (only, list) = (&args.case, args.list);
    let cases = talus::validation::cases();
    if list {
        for c in &cases {
            println!("{:<20} {}", c.name, c.description);
        }
        return ExitCode::SUCCESS;
    }
    for name in only {
        if !cases.iter().any(|c| c.name == name) {
            eprintln!("error: no validation case '{name}'; `talus validate --list` shows them");
            return ExitCode::from(2);
        }
    }
    let mut failed = 0;
    let mut total = 0;
    if !quiet {
        println!(
            "{:<44} {:<40} {:>13} {:>13} {:>10} {:>10}  result",
            "case", "quantity", "expected", "measured", "error", "tolerance"
        );
    }
    for case in cases.iter().filter(|c| only.is_empty() || only.iter().any(|o| o == c.name)) {
        let t0 = Instant::now();
        match (case.run)() {
            Ok(checks) => {
                for c in &checks {
                    total += 1;
                    let ok = c.passed();
                    if !ok {
                        failed += 1;
                    }
                    if !quiet || !ok {
                        let (kind, tol) = match c.tolerance {
                            talus::validation::Tolerance::Relative(t) => ("rel", t),
                            talus::validation::Tolerance::Absolute(t) => ("abs", t),
                            talus::validation::Tolerance::AtLeast => ("min", 0.0),
                        };
                        println!(
                            "{:<44} {:<40} {:>13.6e} {:>13.6e} {:>10.3e} {kind} {:>6.0e}  {}",
                            c.case,
                            c.quantity,
                            c.expected,
                            c.measured,
                            c.error(),
                            tol,
                            if ok { "pass" } else { "FAIL" }
                        );
                    }
                }
            }
            Err(e) => {
                total += 1;
                failed += 1;
                println!("{:<44} could not run: {e}", case.name);
            }
        }
        if !quiet {
            println!("  ({} took {:.1} s: {})", case.name, t0.elapsed().as_secs_f64(), case.description);
        }
    }
    println!("{} passed, {} failed", total - failed, failed);
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
