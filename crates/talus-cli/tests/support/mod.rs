//! Helpers shared by the CLI's test binaries.

#![allow(dead_code)]

use std::process::{Command, Output};

#[path = "../../../talus/tests/support/tools.rs"]
pub mod tools;

/// Standard output and error of a finished command, together.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// Runs `script` with Python and meshio; `None` (with a message) when they are missing and
/// tools are not required (`tools::required`).
pub fn meshio(script: &str) -> Option<String> {
    let python = tools::python();
    let ok = Command::new(&python).args(["-c", "import meshio"]).output().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        tools::skipped("the independent VTK check", "Python with meshio", "python3 -m pip install meshio");
        return None;
    }
    let o = Command::new(&python).args(["-c", script]).output().expect("python runs");
    assert!(o.status.success(), "meshio script failed:\n{}", text(&o));
    Some(String::from_utf8_lossy(&o.stdout).trim().to_string())
}
