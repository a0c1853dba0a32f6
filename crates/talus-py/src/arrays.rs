//! The engine's arrays as NumPy arrays and back.
//!
//! Out: always copies. The engine owns its arrays and replaces them when it reorders the
//! particles by cell (every 16th neighbour build) or removes some, so a view into them would
//! outlive its memory after the next step; a copy is one `memcpy` (about 24 MB for the
//! positions of 10⁶ grains). In: C-contiguous float64 arrays, checked for shape.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use talus::glam::{DQuat, DVec3};

// glam's f64 vectors and quaternions are `#[repr(C)]` runs of f64 without padding: x, y, z
// (and w), which the slices below rely on.
const _: () = assert!(std::mem::size_of::<DVec3>() == 24 && std::mem::size_of::<DQuat>() == 32);

/// `(N, 3)` float64 array of vectors.
pub fn vectors<'py>(py: Python<'py>, v: &[DVec3]) -> Bound<'py, PyArray2<f64>> {
    // SAFETY: DVec3 is three f64 in a row (asserted above); the slice lives as long as `v`.
    let flat = unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<f64>(), 3 * v.len()) };
    PyArray1::from_slice(py, flat).reshape([v.len(), 3]).expect("3N values reshape to (N, 3)")
}

/// `(N, 4)` float64 array of quaternions, scalar last (x, y, z, w), as SciPy's `Rotation`.
pub fn quaternions<'py>(py: Python<'py>, q: &[DQuat]) -> Bound<'py, PyArray2<f64>> {
    // SAFETY: DQuat is four f64 in a row, x, y, z, w (asserted above).
    let flat = unsafe { std::slice::from_raw_parts(q.as_ptr().cast::<f64>(), 4 * q.len()) };
    PyArray1::from_slice(py, flat).reshape([q.len(), 4]).expect("4N values reshape to (N, 4)")
}

/// An `(n, 3)` float64 array as vectors, or a ValueError naming `what`.
pub fn vectors_in(a: &Bound<'_, PyAny>, n: usize, what: &str) -> PyResult<Vec<DVec3>> {
    let a: PyReadonlyArray2<f64> =
        a.extract().map_err(|_| PyValueError::new_err(format!("{what} must be a float64 array of shape ({n}, 3)")))?;
    if a.shape() != [n, 3] {
        return Err(PyValueError::new_err(format!("{what} must have shape ({n}, 3), not {:?}", a.shape())));
    }
    let flat = a.as_slice().map_err(|_| PyValueError::new_err(format!("{what} must be C-contiguous")))?;
    Ok(flat.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect())
}

/// A one-dimensional int64 array of particle ids.
pub fn ids_in(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u64>> {
    let a: PyReadonlyArray1<i64> =
        a.extract().map_err(|_| PyValueError::new_err(format!("{what} must be a one-dimensional int64 array")))?;
    let v = a.as_slice().map_err(|_| PyValueError::new_err(format!("{what} must be contiguous")))?;
    v.iter()
        .map(|&id| u64::try_from(id).map_err(|_| PyValueError::new_err(format!("{what}: {id} is not a particle id"))))
        .collect()
}

/// A three-vector from a sequence of three floats.
pub fn vector_in(v: [f64; 3]) -> DVec3 {
    DVec3::from_array(v)
}
