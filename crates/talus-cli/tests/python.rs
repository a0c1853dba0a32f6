//! The Python package's tests (`crates/talus-py/tests`, pytest) against the package installed
//! in `TALUS_PYTHON`'s environment, which `./test.sh` builds from this checkout and installs
//! first (`pip install ./crates/talus-py`); the `talus` binary of this build beside them,
//! for the bitwise comparison of a Python-driven run with `talus run`.

mod support;

use std::process::Command;

use support::{text, tools};

#[test]
fn the_python_package_passes_its_tests() {
    let python = tools::python();
    let has = |module: &str| {
        Command::new(&python).args(["-c", &format!("import {module}")]).output().is_ok_and(|o| o.status.success())
    };
    if !(has("talus") && has("pytest")) {
        tools::skipped(
            "the Python package's tests",
            "the talus package and pytest",
            "pip install ./crates/talus-py pytest",
        );
        return;
    }
    let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let o = Command::new(&python)
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider", "crates/talus-py/tests"])
        .current_dir(&repo)
        .env("TALUS_BIN", env!("CARGO_BIN_EXE_talus"))
        .output()
        .expect("python runs");
    let out = text(&o);
    eprintln!("{out}");
    assert!(o.status.success(), "pytest failed:\n{out}");
    assert!(out.contains(" passed") && !out.contains(" failed"), "{out}");
}
