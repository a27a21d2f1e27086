//! The one place where the client's errors become Python exceptions.
//!
//! The classes live in `errors.py` (some have two bases, which PyO3's exception macro cannot
//! express); this module loads them once and raises them. A variant of the client's error
//! enums that this file does not name yet still arrives as `sdm.Error` with its message, so a
//! new variant needs one line here, not a new code path.

use std::ffi::CString;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyModule, PyType};
use sdm_client::{ConnectError, ErrorCode, RequestError, StreamError};

const SOURCE: &str = include_str!("errors.py");

/// The exception classes, loaded from `errors.py` on first use.
struct Classes {
    error: Py<PyType>,
    no_daemon: Py<PyType>,
    timeout: Py<PyType>,
    refused: Py<PyType>,
    invalid_input: Py<PyType>,
    ipc: Py<PyType>,
    not_delivered: Py<PyType>,
}

/// The exported names, in the order [`Classes`] holds them.
const NAMES: [&str; 7] = [
    "Error",
    "NoDaemonError",
    "TimeoutError",
    "RefusedError",
    "InvalidInputError",
    "IpcError",
    "NotDeliveredError",
];

static CLASSES: PyOnceLock<Classes> = PyOnceLock::new();

fn load(py: Python<'_>) -> PyResult<Classes> {
    let code = CString::new(SOURCE)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    let module = PyModule::from_code(py, &code, c"sdm/errors.py", c"sdm._errors")?;
    let get = |name: &str| -> PyResult<Py<PyType>> {
        Ok(module.getattr(name)?.cast_into::<PyType>()?.unbind())
    };
    Ok(Classes {
        error: get(NAMES[0])?,
        no_daemon: get(NAMES[1])?,
        timeout: get(NAMES[2])?,
        refused: get(NAMES[3])?,
        invalid_input: get(NAMES[4])?,
        ipc: get(NAMES[5])?,
        not_delivered: get(NAMES[6])?,
    })
}

fn classes(py: Python<'_>) -> PyResult<&Classes> {
    CLASSES.get_or_try_init(py, || load(py))
}

/// Adds the exception classes to the module `sdm`.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let c = classes(py)?;
    let all = [
        &c.error,
        &c.no_daemon,
        &c.timeout,
        &c.refused,
        &c.invalid_input,
        &c.ipc,
        &c.not_delivered,
    ];
    for (name, class) in NAMES.iter().zip(all) {
        m.add(*name, class.bind(py))?;
    }
    Ok(())
}

/// Instantiates one of the classes; a failure to do so is itself the error raised.
fn raise<'py, A>(py: Python<'py>, pick: fn(&Classes) -> &Py<PyType>, args: A) -> PyErr
where
    A: pyo3::call::PyCallArgs<'py>,
{
    match classes(py).and_then(|c| pick(c).bind(py).call1(args)) {
        Ok(value) => PyErr::from_value(value),
        Err(e) => e,
    }
}

/// `sdm.RefusedError` with the contract's code.
fn refused(py: Python<'_>, code: ErrorCode, message: String) -> PyErr {
    raise(py, |c| &c.refused, (message, code.code(), code.name()))
}

/// `sdm.InvalidInputError`: refused before sending, with the code the daemon would use.
pub(crate) fn invalid_input(py: Python<'_>, code: ErrorCode, message: impl Into<String>) -> PyErr {
    raise(
        py,
        |c| &c.invalid_input,
        (message.into(), code.code(), code.name()),
    )
}

/// `sdm.Error` for a misuse that is no input problem (a closed client).
pub(crate) fn error(py: Python<'_>, message: impl Into<String>) -> PyErr {
    raise(py, |c| &c.error, (message.into(),))
}

/// A failed request. A variant this file does not name yet becomes `sdm.RefusedError` when
/// it carries one of the contract's codes, `sdm.Error` otherwise.
pub(crate) fn request(py: Python<'_>, e: &RequestError) -> PyErr {
    let message = e.to_string();
    #[allow(
        unreachable_patterns,
        reason = "the last arm catches variants the client gains later"
    )]
    match e {
        RequestError::Timeout(after) => raise(py, |c| &c.timeout, (message, after.as_secs_f64())),
        RequestError::Refused { code, .. } => refused(py, *code, message),
        RequestError::VersionMismatch { .. } => refused(py, ErrorCode::VersionMismatch, message),
        RequestError::InvalidInput(_) => invalid_input(py, ErrorCode::InvalidRequest, message),
        RequestError::Busy => refused(py, ErrorCode::Busy, message),
        RequestError::Protocol(_) => raise(py, |c| &c.ipc, (message,)),
        _ => match e.code() {
            Some(code) => refused(py, code, message),
            None => raise(py, |c| &c.error, (message,)),
        },
    }
}

/// A failed connection.
pub(crate) fn connect(py: Python<'_>, e: ConnectError, domain: &str) -> PyErr {
    let message = e.to_string();
    #[allow(
        unreachable_patterns,
        reason = "the last arm catches variants the client gains later"
    )]
    match e {
        ConnectError::NoDaemon { domain } => raise(py, |c| &c.no_daemon, (message, domain)),
        ConnectError::DaemonNotRunning => raise(py, |c| &c.no_daemon, (message, domain.to_owned())),
        ConnectError::InvalidName { .. } => invalid_input(py, ErrorCode::InvalidRequest, message),
        ConnectError::UnknownMemory { .. } => refused(py, ErrorCode::UnknownMemory, message),
        ConnectError::VersionMismatch { .. } => refused(py, ErrorCode::VersionMismatch, message),
        ConnectError::Request(inner) => request(py, &inner),
        ConnectError::Ipc(_) => raise(py, |c| &c.ipc, (message,)),
        _ => raise(py, |c| &c.error, (message,)),
    }
}

/// A failed stream publication.
pub(crate) fn stream(py: Python<'_>, e: &StreamError) -> PyErr {
    let message = e.to_string();
    #[allow(
        unreachable_patterns,
        reason = "the last arm catches variants the client gains later"
    )]
    match e {
        StreamError::NotDelivered { stream_seq } => {
            raise(py, |c| &c.not_delivered, (message, *stream_seq))
        }
        StreamError::InvalidInput(_) => invalid_input(py, ErrorCode::InvalidRequest, message),
        StreamError::Ipc(_) => raise(py, |c| &c.ipc, (message,)),
        _ => raise(py, |c| &c.error, (message,)),
    }
}
