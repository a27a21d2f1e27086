//! Connections that belong to one thread, and waiting on them with the GIL released.
//!
//! The client's iceoryx2 ports may only be used by the thread that opened them, so a Python
//! object holding them must refuse other threads. PyO3's `unsendable` classes do that by
//! panicking, which Python sees as a `PanicException`; [`Owned`] checks the thread itself, so
//! that a misuse is an ordinary `sdm.Error`.

use std::mem::ManuallyDrop;
use std::thread::{self, ThreadId};

use pyo3::prelude::*;

use crate::errors;

/// A value that is only ever touched on the thread that made it.
pub(crate) struct Owned<T> {
    value: ManuallyDrop<T>,
    owner: ThreadId,
}

// SAFETY: the value is reachable only through `get_mut`, which hands it out on the owner
// thread alone, and `Drop` drops it only there (elsewhere it is leaked). Moving or sharing an
// `Owned` between threads therefore never moves or shares the value's use.
unsafe impl<T> Send for Owned<T> {}
// SAFETY: as for `Send`: `&Owned<T>` gives no access to the value at all.
unsafe impl<T> Sync for Owned<T> {}

impl<T> Owned<T> {
    /// Owned by the current thread.
    pub(crate) fn new(value: T) -> Self {
        Self {
            value: ManuallyDrop::new(value),
            owner: thread::current().id(),
        }
    }

    fn is_here(&self) -> bool {
        thread::current().id() == self.owner
    }

    /// The value, on its owner thread only.
    pub(crate) fn get_mut(&mut self) -> Option<&mut T> {
        if self.is_here() {
            Some(&mut self.value)
        } else {
            None
        }
    }

    /// The value, or `sdm.Error` saying that `what` belongs to another thread.
    pub(crate) fn here(&mut self, py: Python<'_>, what: &str) -> PyResult<&mut T> {
        if self.is_here() {
            Ok(&mut self.value)
        } else {
            Err(wrong_thread(py, what))
        }
    }
}

impl<T> Drop for Owned<T> {
    fn drop(&mut self) {
        if self.is_here() {
            // SAFETY: dropped once, here; `value` is never used after `drop`.
            unsafe { ManuallyDrop::drop(&mut self.value) }
        }
        // On another thread (Python collected the object there) the ports are leaked rather
        // than touched from the wrong thread; once this process ends, the daemon's cleanup
        // of dead clients reclaims them.
    }
}

fn wrong_thread(py: Python<'_>, what: &str) -> PyErr {
    errors::error(
        py,
        format!("this {what} was made on another thread; give each thread its own"),
    )
}

/// Calls `f` on the owned value with the GIL released, so that other Python threads run while
/// this one waits on the daemon. `f` must be `Send`, which keeps Python objects out of it;
/// `Python::detach` runs it on this thread, so the value stays with its owner.
pub(crate) fn detached<C, T: Send>(
    py: Python<'_>,
    owned: &mut Owned<C>,
    what: &str,
    f: impl FnOnce(&mut C) -> T + Send,
) -> PyResult<T> {
    py.detach(|| owned.get_mut().map(f))
        .ok_or_else(|| wrong_thread(py, what))
}

/// Opens a connection with the GIL released; it belongs to the current thread.
pub(crate) fn connect_detached<C, E: Send>(
    py: Python<'_>,
    f: impl FnOnce() -> Result<C, E> + Send,
) -> Result<Owned<C>, E> {
    py.detach(|| f().map(Owned::new))
}
