//! The one place where the client's errors become Python exceptions.
//!
//! The classes live in `errors.py` (some have two bases, which PyO3's exception macro cannot
//! express); this module loads them once and raises them. A variant of the client's error
//! enums that this file does not name yet still arrives as `sdm.Error` with its message, so a
//! new variant needs one line here, not a new code path.

use std::cell::RefCell;
use std::ffi::CString;
use std::sync::Arc;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyModule, PyType};
use sdm_client::{
    ConnectError, ErrorCode, InterruptCheck, RequestError, StreamError, StreamReport,
};

thread_local! {
    /// The exception a signal handler raised while a call waited (Ctrl-C's
    /// `KeyboardInterrupt`), raised in place of the call's result.
    static INTERRUPTED: RefCell<Option<PyErr>> = const { RefCell::new(None) };
}

/// The check a waiting call asks every few milliseconds: runs Python's signal handlers
/// (with the GIL taken back for a moment), and gives the call up when one raised. Only the
/// main thread runs them, as in Python itself.
pub(crate) fn interrupt_check() -> InterruptCheck {
    Arc::new(|| {
        Python::attach(|py| match py.check_signals() {
            Ok(()) => false,
            Err(e) => {
                INTERRUPTED.with(|c| *c.borrow_mut() = Some(e));
                true
            }
        })
    })
}

const SOURCE: &str = include_str!("errors.py");

/// The exception classes, loaded from `errors.py` on first use.
struct Classes {
    error: Py<PyType>,
    no_daemon: Py<PyType>,
    timeout: Py<PyType>,
    refused: Py<PyType>,
    stream: Py<PyType>,
    shutting_down: Py<PyType>,
    invalid_input: Py<PyType>,
    ipc: Py<PyType>,
    not_delivered: Py<PyType>,
    backlog: Py<PyType>,
    permission_denied: Py<PyType>,
    limit_reached: Py<PyType>,
}

/// The exported names, in the order [`Classes`] holds them.
const NAMES: [&str; 12] = [
    "Error",
    "NoDaemonError",
    "TimeoutError",
    "RefusedError",
    "StreamError",
    "ShuttingDownError",
    "InvalidInputError",
    "IpcError",
    "NotDeliveredError",
    "BacklogError",
    "PermissionDeniedError",
    "LimitReachedError",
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
        stream: get(NAMES[4])?,
        shutting_down: get(NAMES[5])?,
        invalid_input: get(NAMES[6])?,
        ipc: get(NAMES[7])?,
        not_delivered: get(NAMES[8])?,
        backlog: get(NAMES[9])?,
        permission_denied: get(NAMES[10])?,
        limit_reached: get(NAMES[11])?,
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
        &c.stream,
        &c.shutting_down,
        &c.invalid_input,
        &c.ipc,
        &c.not_delivered,
        &c.backlog,
        &c.permission_denied,
        &c.limit_reached,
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

/// `sdm.RefusedError` with the contract's code (`sdm.LimitReachedError` for
/// `limit-reached`).
fn refused(py: Python<'_>, code: ErrorCode, message: String) -> PyErr {
    let pick: fn(&Classes) -> &Py<PyType> = if code == ErrorCode::LimitReached {
        |c| &c.limit_reached
    } else {
        |c| &c.refused
    };
    raise(py, pick, (message, code.code(), code.name()))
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
        RequestError::Stream { code, report } => match stream_report(py, report) {
            Ok(report) => raise(
                py,
                |c| &c.stream,
                (message, code.code(), code.name(), report),
            ),
            Err(e) => e,
        },
        RequestError::ShuttingDown(_) => {
            let code = ErrorCode::ShuttingDown;
            raise(
                py,
                |c| &c.shutting_down,
                (message, code.code(), code.name()),
            )
        }
        RequestError::VersionMismatch { .. } => refused(py, ErrorCode::VersionMismatch, message),
        RequestError::InvalidInput(_) => invalid_input(py, ErrorCode::InvalidRequest, message),
        RequestError::Busy => refused(py, ErrorCode::Busy, message),
        RequestError::Protocol(_) => raise(py, |c| &c.ipc, (message,)),
        RequestError::NotDelivered {
            count,
            first_stream_seq,
            ..
        } => raise(
            py,
            |c| &c.not_delivered,
            (message, *first_stream_seq, *count),
        ),
        RequestError::Interrupted => INTERRUPTED
            .with(|c| c.borrow_mut().take())
            .unwrap_or_else(|| pyo3::exceptions::PyKeyboardInterrupt::new_err(message)),
        _ => match e.code() {
            Some(code) => refused(py, code, message),
            None => raise(py, |c| &c.error, (message,)),
        },
    }
}

/// The `report` of `sdm.StreamError`: a dict with the fields of [`StreamReport`].
fn stream_report<'py>(py: Python<'py>, r: &StreamReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("missing", r.missing)?;
    d.set_item("missing_ranges", r.missing_ranges.clone())?;
    d.set_item("refused", r.refused)?;
    d.set_item("refused_samples", r.refused_samples.clone())?;
    d.set_item("applied", r.applied)?;
    d.set_item("next_seq", r.next_seq)?;
    d.set_item("message", &r.message)?;
    Ok(d)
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
        ConnectError::InvalidName { .. } | ConnectError::InvalidEndpoint(_) => {
            invalid_input(py, ErrorCode::InvalidRequest, message)
        }
        ConnectError::UnknownMemory { .. } => refused(py, ErrorCode::UnknownMemory, message),
        ConnectError::VersionMismatch { .. } => refused(py, ErrorCode::VersionMismatch, message),
        ConnectError::PermissionDenied {
            domain,
            owner_uid,
            uid,
        } => raise(
            py,
            |c| &c.permission_denied,
            (message, domain, owner_uid, uid),
        ),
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
        StreamError::Backlog { limit } => raise(py, |c| &c.backlog, (message, *limit)),
        StreamError::InvalidInput(_) => invalid_input(py, ErrorCode::InvalidRequest, message),
        StreamError::Ipc(_) => raise(py, |c| &c.ipc, (message,)),
        _ => raise(py, |c| &c.error, (message,)),
    }
}
