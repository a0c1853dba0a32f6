//! `talus._talus`: the Python extension over the Talus engine (the package `talus` wraps it,
//! `python/talus/`). A [`simulation::Simulation`] steps the CPU engine with the GIL released;
//! its state comes out as NumPy arrays (copies: see [`arrays`]); scenarios are the same TOML
//! the `talus` command reads, checked by the same code, their errors the same messages.

use pyo3::prelude::*;

mod arrays;
mod runs;
mod scenario;
mod simulation;

pyo3::create_exception!(
    _talus,
    TalusError,
    pyo3::exceptions::PyException,
    "An error of the engine: a blow-up, an unstable time step, a bad parameter."
);
pyo3::create_exception!(
    _talus,
    ScenarioError,
    TalusError,
    "A scenario that cannot be read: the message names the file, the line and the field."
);

/// An engine error as a Python exception (its message as the `talus` command prints it).
pub(crate) fn engine_error(e: impl std::fmt::Display) -> PyErr {
    TalusError::new_err(e.to_string())
}

#[pymodule]
fn _talus(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TalusError", m.py().get_type::<TalusError>())?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add("DEFAULT_SCENARIO", talus_cli::scenario::DEFAULT_SCENARIO)?;
    m.add_class::<simulation::Simulation>()?;
    m.add_function(wrap_pyfunction!(scenario::check_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::toml_of, m)?)?;
    m.add_function(wrap_pyfunction!(runs::run, m)?)?;
    m.add_function(wrap_pyfunction!(runs::render, m)?)?;
    m.add_function(wrap_pyfunction!(runs::read_frame, m)?)?;
    Ok(())
}
