//! Helpers shared by the CLI's test binaries.

use std::process::{Command, Output};

/// Standard output and error of a finished command, together.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs `script` with python3 and meshio; `None` (with a message) when they are missing
/// outside CI. In CI (`CI` set) a missing meshio is a failure, since `.ci/run` installs it.
pub fn meshio(script: &str) -> Option<String> {
    let ok =
        Command::new("python3").args(["-c", "import meshio"]).output().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var_os("CI").is_none(), "python3 with meshio is required in CI (pip install meshio)");
        eprintln!("SKIPPED the independent VTK check: python3 -m pip install meshio to run it");
        return None;
    }
    let o = Command::new("python3").args(["-c", script]).output().expect("python3 runs");
    assert!(o.status.success(), "meshio script failed:\n{}", text(&o));
    Some(String::from_utf8_lossy(&o.stdout).trim().to_string())
}
