//! Scalar arguments read by hand, so that a wrong Python type is `sdm.InvalidInputError`
//! (an `sdm.Error`) rather than PyO3's bare `TypeError` or `OverflowError`. Used with
//! `#[pyo3(from_py_with = …)]`.

use pyo3::prelude::*;
use sdm_client::ErrorCode;

use crate::errors;

fn convert<'a, 'py, T: FromPyObject<'a, 'py>>(
    obj: &'a Bound<'py, PyAny>,
    expected: &str,
) -> PyResult<T> {
    obj.extract::<T>().map_err(|_| {
        let given = obj
            .repr()
            .map_or_else(|_| "?".to_owned(), |r| r.to_string());
        let kind = obj
            .get_type()
            .name()
            .map_or_else(|_| "?".to_owned(), |n| n.to_string());
        errors::invalid_input(
            obj.py(),
            ErrorCode::InvalidRequest,
            format!("expected {expected}, got {given} ({kind})"),
        )
    })
}

fn optional<'a, 'py, T: FromPyObject<'a, 'py>>(
    obj: &'a Bound<'py, PyAny>,
    expected: &str,
) -> PyResult<Option<T>> {
    if obj.is_none() {
        Ok(None)
    } else {
        convert(obj, expected).map(Some)
    }
}

const UINT: &str = "an int from 0 to 4294967295";
const U64: &str = "an int from 0 to 18446744073709551615";
const REAL: &str = "a real number";
const FLAG: &str = "True or False";
const TEXT: &str = "a str";
const RANGE: &str = "a (min, max, resolution) tuple of real numbers";
const PATH: &str = "a str or os.PathLike path";
const NAMES: &str = "a list of str";
const RANGES: &str = "a list of (min, max, resolution) tuples or None, one per joint";

pub(crate) fn uint(obj: &Bound<'_, PyAny>) -> PyResult<u32> {
    convert(obj, UINT)
}
pub(crate) fn opt_uint(obj: &Bound<'_, PyAny>) -> PyResult<Option<u32>> {
    optional(obj, UINT)
}
pub(crate) fn opt_u64(obj: &Bound<'_, PyAny>) -> PyResult<Option<u64>> {
    optional(obj, U64)
}
pub(crate) fn real(obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    convert(obj, REAL)
}
pub(crate) fn opt_real(obj: &Bound<'_, PyAny>) -> PyResult<Option<f64>> {
    optional(obj, REAL)
}
pub(crate) fn flag(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    convert(obj, FLAG)
}
pub(crate) fn opt_flag(obj: &Bound<'_, PyAny>) -> PyResult<Option<bool>> {
    optional(obj, FLAG)
}
pub(crate) fn text(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    convert(obj, TEXT)
}
pub(crate) fn opt_text(obj: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
    optional(obj, TEXT)
}
pub(crate) fn opt_range(obj: &Bound<'_, PyAny>) -> PyResult<Option<(f64, f64, f64)>> {
    optional(obj, RANGE)
}
/// A joint's quantisation, `(min, max, resolution)`.
pub(crate) type Range = (f64, f64, f64);

/// A str is a sequence too, of one-character strs: never a list of anything this module
/// reads, though PyO3 would take it as one.
fn not_a_str(obj: &Bound<'_, PyAny>, expected: &str) -> PyResult<()> {
    if obj.is_instance_of::<pyo3::types::PyString>() {
        return Err(errors::invalid_input(
            obj.py(),
            ErrorCode::InvalidRequest,
            format!("expected {expected}, got a str"),
        ));
    }
    Ok(())
}

pub(crate) fn opt_ranges(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<Option<Range>>>> {
    not_a_str(obj, RANGES)?;
    optional(obj, RANGES)
}
pub(crate) fn path(obj: &Bound<'_, PyAny>) -> PyResult<std::path::PathBuf> {
    convert(obj, PATH)
}
pub(crate) fn names(obj: &Bound<'_, PyAny>) -> PyResult<Vec<String>> {
    not_a_str(obj, NAMES)?;
    convert(obj, NAMES)
}
