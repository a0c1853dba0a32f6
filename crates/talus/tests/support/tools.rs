//! The outside tools some tests use (Python with meshio, LAMMPS): where they are, and what a
//! test does without one. `./test.sh` installs them and sets `TALUS_REQUIRE_TOOLS=1`, which
//! makes a missing tool a failure; elsewhere (a plain `cargo test`) such a test says SKIPPED.

#![allow(dead_code)]

use std::path::PathBuf;

/// Whether a missing tool fails the test (`TALUS_REQUIRE_TOOLS=1`, or `CI` set).
pub fn required() -> bool {
    std::env::var("TALUS_REQUIRE_TOOLS").is_ok_and(|v| v == "1") || std::env::var_os("CI").is_some()
}

/// Says that `what` was skipped for want of `tool` (and how to get it), or fails when tools
/// are required.
pub fn skipped(what: &str, tool: &str, how: &str) {
    assert!(!required(), "{what} needs {tool}, which ./test.sh installs ({how})");
    eprintln!("SKIPPED {what}: {tool} not found ({how}, or run ./test.sh)");
}

/// The Python interpreter (`TALUS_PYTHON`, else `python3`).
pub fn python() -> PathBuf {
    std::env::var_os("TALUS_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from)
}

/// LAMMPS's `lmp` (`TALUS_LAMMPS`, else `lmp` on the PATH), when it runs.
pub fn lammps() -> Option<PathBuf> {
    let lmp = std::env::var_os("TALUS_LAMMPS").map_or_else(|| PathBuf::from("lmp"), PathBuf::from);
    let mut c = std::process::Command::new(&lmp);
    c.arg("-h");
    with_library_path(&mut c, &lmp);
    c.output().ok().filter(|o| o.status.success()).map(|_| lmp)
}

/// LAMMPS from PyPI finds its MPI library beside it (`<venv>/lib`) only through
/// `LD_LIBRARY_PATH`.
pub fn with_library_path(c: &mut std::process::Command, lmp: &std::path::Path) {
    if let Some(lib) = lmp.parent().and_then(|bin| bin.parent()).map(|venv| venv.join("lib")) {
        let old = std::env::var_os("LD_LIBRARY_PATH").unwrap_or_default();
        let mut paths = vec![lib];
        paths.extend(std::env::split_paths(&old));
        c.env("LD_LIBRARY_PATH", std::env::join_paths(paths).expect("paths without separators"));
    }
}
