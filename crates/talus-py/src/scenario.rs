//! Scenarios from Python: checked by the `talus` command's own reader, so that a bad field
//! raises the message, line and field a command-line user sees.

use std::path::Path;

use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::ScenarioError;

/// Reads `text` (the scenario `label`) as `talus check` does before building it; raises
/// ScenarioError with the located message.
#[pyfunction]
pub fn check_scenario(label: &str, text: &str) -> PyResult<()> {
    talus_cli::scenario::parse(label, text).map(|_| ()).map_err(|e| ScenarioError::new_err(e.to_string()))
}

/// The TOML text of a scenario given as a Python dict (tables as dicts, arrays of tables as
/// lists of dicts), keys in the dict's order.
#[pyfunction]
pub fn toml_of(scenario: &Bound<'_, PyDict>) -> PyResult<String> {
    let table = table_of(scenario, "")?;
    toml::to_string(&table).map_err(|e| PyValueError::new_err(format!("the scenario dict has no TOML form: {e}")))
}

fn table_of(d: &Bound<'_, PyDict>, path: &str) -> PyResult<toml::Table> {
    let mut t = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String =
            k.extract().map_err(|_| PyTypeError::new_err(format!("scenario keys are strings; {path}{k:?} is not")))?;
        let here = format!("{path}{key}");
        t.insert(key, value_of(&v, &here)?);
    }
    Ok(t)
}

fn value_of(v: &Bound<'_, PyAny>, path: &str) -> PyResult<toml::Value> {
    use toml::Value;
    // bool before int: Python's True is an int too.
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(Value::Integer(
            v.extract().map_err(|_| PyValueError::new_err(format!("{path}: {v} is too large")))?,
        ));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return Ok(Value::Table(table_of(d, &format!("{path}."))?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        let values = items.iter().enumerate().map(|(k, x)| value_of(x, &format!("{path}[{k}]")));
        return Ok(Value::Array(values.collect::<PyResult<_>>()?));
    }
    if v.is_none() {
        return Err(PyValueError::new_err(format!("{path} is None, which TOML cannot hold: leave the key out")));
    }
    // NumPy scalars and anything else that is a number.
    if let Ok(x) = v.call_method0("__float__").and_then(|f| f.extract::<f64>()) {
        return Ok(Value::Float(x));
    }
    Err(PyTypeError::new_err(format!("{path}: a {} has no TOML form", v.get_type().name()?)))
}

/// The folder a scenario's relative paths are read from, as a path.
pub fn base_dir(base: Option<&str>) -> &Path {
    Path::new(base.unwrap_or(""))
}
