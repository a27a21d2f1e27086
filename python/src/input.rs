//! Joint and pose vectors from Python: lists, tuples, numpy arrays of any real dtype.

use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyTuple};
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

fn push(py: Python<'_>, out: &mut Values, what: &str, value: f64) -> PyResult<()> {
    if out.len == MAX_JOINTS {
        return Err(too_many(py, what, out.len + 1));
    }
    out.buf[out.len] = value;
    out.len += 1;
    Ok(())
}

/// Reads a one-dimensional vector of reals. A float64 numpy array is read in place; lists,
/// tuples and other iterables are read element by element through `float()` semantics, so
/// ints, numpy scalars and other dtypes work too. Non-numbers raise `TypeError`.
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
    if let Ok(list) = obj.cast::<PyList>() {
        for item in list.iter() {
            push(py, &mut out, what, item.extract::<f64>()?)?;
        }
        return Ok(out);
    }
    if let Ok(tuple) = obj.cast::<PyTuple>() {
        for item in tuple.iter() {
            push(py, &mut out, what, item.extract::<f64>()?)?;
        }
        return Ok(out);
    }
    let items = obj.try_iter().map_err(|_| {
        pyo3::exceptions::PyTypeError::new_err(format!(
            "{what} must be a sequence of numbers (list, tuple or numpy array), not {}",
            obj.get_type()
                .name()
                .map_or_else(|_| "?".to_owned(), |n| n.to_string())
        ))
    })?;
    for item in items {
        push(py, &mut out, what, item?.extract::<f64>()?)?;
    }
    Ok(out)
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
