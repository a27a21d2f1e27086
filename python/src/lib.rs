//! # sdm (Python) — the sdm client for Python robot code
//!
//! A thin PyO3 layer over [`sdm_client`]: `sdm.Client` streams demonstrations and asks for
//! predictions, `sdm.Control` administers memories, `sdm.Prediction` carries the answer with
//! its diagnostics, and the exceptions of `errors.py` carry the contract's error codes. No
//! wire layout is repeated here; every message goes through the Rust client.
//!
//! Every call that waits on the daemon releases the GIL ([`detached`]).

mod client;
mod control;
mod dicts;
mod errors;
mod input;
mod prediction;

use pyo3::prelude::*;

/// A type that holds no Python object but is not `Send`: the client's iceoryx2 ports.
/// Only these may be used inside [`Python::detach`] through [`SameThread`].
trait GilFree {}

impl GilFree for sdm_client::Client {}
impl GilFree for sdm_client::Control {}
impl<T: GilFree> GilFree for &mut T {}
impl<T: GilFree, E: Send> GilFree for Result<T, E> {}

/// Carries a [`GilFree`] value into and out of [`Python::detach`].
///
/// `detach` demands `Send` so that nothing tied to the GIL is used without it, and so that
/// nothing moves to another thread. A `GilFree` value holds nothing tied to the GIL, and
/// `detach` runs its closure on the calling thread before it returns, so the value never
/// leaves this thread either.
struct SameThread<T: GilFree>(T);

// SAFETY: `SameThread` is private to this module's two functions, which move it into
// `Python::detach` (a synchronous call on the current thread) and unwrap it there or right
// after it returns; `T: GilFree` holds no Python object. The value is never used from
// another thread.
unsafe impl<T: GilFree> Send for SameThread<T> {}

impl<T: GilFree> SameThread<T> {
    /// Unwraps by value, so that a closure captures the whole wrapper (not its field).
    fn into_inner(self) -> T {
        self.0
    }
}

/// Calls `f` on `handle` with the GIL released, so that other Python threads run while this
/// one waits on the daemon. Everything else `f` captures must be `Send`, which keeps Python
/// objects out of it.
fn detached<H: GilFree, T: Send>(py: Python<'_>, handle: H, f: impl FnOnce(H) -> T + Send) -> T {
    let handle = SameThread(handle);
    py.detach(move || f(handle.into_inner()))
}

/// Runs `f`, which makes a [`GilFree`] value (a connection), with the GIL released.
fn connect_detached<T: GilFree>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    py.detach(move || SameThread(f())).into_inner()
}

/// The Python module `sdm`.
#[pymodule]
fn sdm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_DOMAIN", sdm_client::DEFAULT_DOMAIN)?;
    m.add("DEFAULT_MEMORY", sdm_client::DEFAULT_MEMORY)?;
    m.add("MAX_JOINTS", input::MAX_JOINTS)?;
    m.add_class::<client::Client>()?;
    m.add_class::<control::Control>()?;
    m.add_class::<prediction::Prediction>()?;
    errors::register(m)?;
    Ok(())
}
