//! Whole runs and finished runs' folders: `talus.run` does exactly what `talus run` does;
//! `talus.render` analyses a folder as `talus render` does; `talus.read_frame` reads a VTK
//! frame back into arrays.

use std::path::{Path, PathBuf};
use std::time::Duration;

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use talus_cli::cmd::run::Request;

use crate::engine_error;

/// Runs a scenario into `out` as `talus run` does (frames, series, checkpoints, report) and
/// returns its exit code (0 done, 1 failed, 2 refused input). Ctrl-C stops it after the
/// current step, its outputs written, and raises KeyboardInterrupt.
#[pyfunction]
#[pyo3(signature = (label, text, out, base_dir=None, path=None, threads=1, steps=None, seed=None, resume=None, variant=None, jobs=1, quiet=true))]
#[allow(clippy::too_many_arguments)]
pub fn run(
    py: Python<'_>,
    label: String,
    text: String,
    out: PathBuf,
    base_dir: Option<&str>,
    path: Option<PathBuf>,
    threads: usize,
    steps: Option<u64>,
    seed: Option<u64>,
    resume: Option<PathBuf>,
    variant: Option<String>,
    jobs: usize,
    quiet: bool,
) -> PyResult<i32> {
    let request = Request {
        name: label,
        text,
        path,
        base_dir: crate::scenario::base_dir(base_dir).to_path_buf(),
        out,
        steps,
        resume,
        variant,
        jobs,
        threads,
        backend: None,
        seed,
        quiet,
    };
    talus_cli::driver::clear_stop();
    let worker = std::thread::spawn(move || talus_cli::cmd::run::run(&request));
    // The run goes on in its own thread; this one waits without the GIL and looks for
    // Ctrl-C between waits.
    let mut interrupted = None;
    while !worker.is_finished() {
        py.detach(|| std::thread::sleep(Duration::from_millis(20)));
        if let Err(e) = py.check_signals() {
            talus_cli::driver::request_stop();
            interrupted = Some(e);
            break;
        }
    }
    let code = py.detach(|| worker.join()).map_err(|_| engine_error("the run panicked"))?;
    talus_cli::driver::clear_stop();
    match interrupted {
        Some(e) => Err(e),
        None => Ok(exit_code_number(code)),
    }
}

/// The number of an exit code (`ExitCode` keeps it opaque).
fn exit_code_number(code: std::process::ExitCode) -> i32 {
    [0u8, 1, 2, 130].into_iter().find(|&k| std::process::ExitCode::from(k) == code).map_or(1, i32::from)
}

/// Analyses the finished run in `dir` as `talus render` does (report.md, analysis.json,
/// pictures) and returns analysis.json's text.
#[pyfunction]
pub fn render(py: Python<'_>, dir: PathBuf) -> PyResult<String> {
    py.detach(|| talus_cli::report::render(&dir, talus_cli::report::FrameChoice::default()))
        .map_err(|e| engine_error(format!("{e:#}")))?;
    std::fs::read_to_string(dir.join("analysis.json"))
        .map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("{}: {e}", dir.join("analysis.json").display())))
}

/// A VTK frame (`.vtu`, or a distributed run's `.pvtu`) as a dict: `points` `(N, 3)` and every
/// array by name (`(N,)` or `(N, components)`), with the grid's field data under `field_data`.
#[pyfunction]
pub fn read_frame<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let frame = talus_cli::vtk::read::read(Path::new(&path)).map_err(|e| engine_error(format!("{e:#}")))?;
    let d = PyDict::new(py);
    let flat: Vec<f64> = frame.points.iter().flatten().copied().collect();
    d.set_item("points", PyArray1::from_vec(py, flat).reshape([frame.points.len(), 3])?)?;
    let mut names: Vec<&String> = frame.fields.keys().collect();
    names.sort();
    for name in names {
        let f = &frame.fields[name];
        let a = PyArray1::from_slice(py, &f.values);
        if f.components == 1 {
            d.set_item(name, a)?;
        } else {
            d.set_item(name, a.reshape([f.values.len() / f.components, f.components])?)?;
        }
    }
    let field_data = PyDict::new(py);
    for (k, v) in &frame.field_data {
        field_data.set_item(k, v)?;
    }
    d.set_item("field_data", field_data)?;
    Ok(d)
}
