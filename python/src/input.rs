//! Joint and pose vectors from Python: lists, tuples, numpy arrays of any real dtype.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PySequence, PyString};
use sdm_client::ErrorCode;

use crate::errors;

/// The most joints a query may carry (the contract's fixed slot count).
pub(crate) const MAX_JOINTS: usize = sdm_proto::MAX_JOINTS;

/// A vector of up to [`MAX_JOINTS`] numbers, kept on the stack: a query must not allocate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Values {
    buf: [f64; MAX_JOINTS],
    len: usize,
}

impl Values {
    pub(crate) fn as_slice(&self) -> &[f64] {
        &self.buf[..self.len]
    }

    /// Exactly `n` values (a memory's joints), or `wrong-dimension` naming `what`: for calls
    /// that get no answer from the daemon to say so.
    pub(crate) fn exactly(self, py: Python<'_>, n: usize, what: &str) -> PyResult<Self> {
        if self.len == n {
            Ok(self)
        } else {
            Err(errors::invalid_input(
                py,
                ErrorCode::WrongDimension,
                format!(
                    "{what} must have {n} values (the memory's joints), got {}",
                    self.len
                ),
            ))
        }
    }

    /// Exactly six values, or `wrong-dimension` naming `what`.
    pub(crate) fn six(&self, py: Python<'_>, what: &str) -> PyResult<[f64; 6]> {
        <[f64; 6]>::try_from(self.as_slice()).map_err(|_| {
            errors::invalid_input(
                py,
                ErrorCode::WrongDimension,
                format!("{what} must have 6 values, got {}", self.len),
            )
        })
    }

    /// Refuses NaN and infinities, for calls that get no answer from the daemon to say so.
    pub(crate) fn finite(self, py: Python<'_>, what: &str) -> PyResult<Self> {
        match self.as_slice().iter().position(|v| !v.is_finite()) {
            None => Ok(self),
            Some(i) => Err(errors::invalid_input(
                py,
                ErrorCode::InvalidNumber,
                format!("{what}[{i}] is {}, not a finite number", self.buf[i]),
            )),
        }
    }
}

fn too_many(py: Python<'_>, what: &str, given: usize) -> PyErr {
    errors::invalid_input(
        py,
        ErrorCode::WrongDimension,
        format!("{what} has {given} values; the contract carries at most {MAX_JOINTS}"),
    )
}

/// `sdm.InvalidInputError` for a value that is not a vector of numbers.
fn not_a_vector(py: Python<'_>, what: &str, obj: &Bound<'_, PyAny>) -> PyErr {
    errors::invalid_input(
        py,
        ErrorCode::InvalidRequest,
        format!(
            "{what} must be a sequence of numbers (list, tuple or 1-D numpy array), not {}",
            type_name(obj)
        ),
    )
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map_or_else(|_| "?".to_owned(), |n| n.to_string())
}

/// Reads a one-dimensional vector of reals: a list, a tuple, another sequence, or a 1-D
/// numpy array (float64 is read in place, other real dtypes are converted). Each element is
/// read with `float()` semantics, so ints and numpy scalars work too. Anything else — a
/// dict, a string, a set, a 2-D array, an element that is no number — raises
/// `sdm.InvalidInputError`, as does a vector longer than the contract carries (with its
/// true length).
pub(crate) fn values(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Values> {
    let mut out = Values {
        buf: [0.0; MAX_JOINTS],
        len: 0,
    };
    if let Ok(array) = obj.extract::<PyReadonlyArray1<'_, f64>>()
        && let Ok(slice) = array.as_slice()
    {
        if slice.len() > MAX_JOINTS {
            return Err(too_many(py, what, slice.len()));
        }
        out.buf[..slice.len()].copy_from_slice(slice);
        out.len = slice.len();
        return Ok(out);
    }
    // A numpy array of another dtype or layout: one dimension only, read element by element
    // (numpy arrays are no `collections.abc.Sequence`).
    if let Ok(ndim) = obj.getattr("ndim")
        && let Ok(ndim) = ndim.extract::<i64>()
    {
        if ndim != 1 {
            return Err(errors::invalid_input(
                py,
                ErrorCode::WrongDimension,
                format!("{what} must be one-dimensional, got an array of {ndim} dimensions"),
            ));
        }
        let len = obj.len().map_err(|_| not_a_vector(py, what, obj))?;
        if len > MAX_JOINTS {
            return Err(too_many(py, what, len));
        }
        let items = obj.try_iter().map_err(|_| not_a_vector(py, what, obj))?;
        for (i, item) in items.enumerate().take(len) {
            let item = item.map_err(|_| not_a_vector(py, what, obj))?;
            out.buf[i] = number(py, what, i, &item)?;
            out.len = i + 1;
        }
        return Ok(out);
    }
    if obj.is_instance_of::<PyString>()
        || obj.is_instance_of::<PyBytes>()
        || obj.is_instance_of::<PyDict>()
    {
        return Err(not_a_vector(py, what, obj));
    }
    let Ok(sequence) = obj.cast::<PySequence>() else {
        return Err(not_a_vector(py, what, obj));
    };
    let len = sequence.len().map_err(|_| not_a_vector(py, what, obj))?;
    if len > MAX_JOINTS {
        return Err(too_many(py, what, len));
    }
    for i in 0..len {
        let item = sequence
            .get_item(i)
            .map_err(|_| not_a_vector(py, what, obj))?;
        out.buf[i] = number(py, what, i, &item)?;
        out.len = i + 1;
    }
    Ok(out)
}

/// Element `i` of a vector, as a real.
fn number(py: Python<'_>, what: &str, i: usize, item: &Bound<'_, PyAny>) -> PyResult<f64> {
    item.extract::<f64>().map_err(|_| {
        errors::invalid_input(
            py,
            ErrorCode::InvalidRequest,
            format!("{what}[{i}] is a {}, not a number", type_name(item)),
        )
    })
}

/// A pose argument: six numbers, or zeros when `None` (the memory stores the pose with the
/// state but addresses by the joints only).
pub(crate) fn pose(py: Python<'_>, obj: Option<&Bound<'_, PyAny>>) -> PyResult<[f64; 6]> {
    match obj {
        None => Ok([0.0; 6]),
        Some(o) if o.is_none() => Ok([0.0; 6]),
        Some(o) => values(py, o, "pose")?.six(py, "pose"),
    }
}
