//! # sdm (Python) — the sdm client for Python robot code
//!
//! A thin PyO3 layer over [`sdm_client`]: `sdm.Client` streams demonstrations and asks for
//! predictions, `sdm.Control` administers memories, `sdm.Prediction` carries the answer with
//! its diagnostics, and the exceptions of `errors.py` carry the contract's error codes. No
//! wire layout is repeated here; every message goes through the Rust client.
//!
//! Every call that waits on the daemon releases the GIL (`owned::detached`), and a
//! connection refuses threads other than its own (`owned::Owned`).

mod args;
mod bags;
mod client;
mod control;
mod dicts;
mod errors;
mod input;
mod owned;
mod prediction;

use pyo3::prelude::*;

/// The Python module `sdm`.
#[pymodule]
fn sdm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_DOMAIN", sdm_client::DEFAULT_DOMAIN)?;
    m.add("DEFAULT_MEMORY", sdm_client::DEFAULT_MEMORY)?;
    m.add("MAX_JOINTS", input::MAX_JOINTS)?;
    m.add("UNCONFIRMED_LIMIT", sdm_client::UNCONFIRMED_LIMIT)?;
    m.add(
        "MEAN_DISTANCE_EXACT_LIMIT",
        sdm_client::MEAN_DISTANCE_EXACT_LIMIT,
    )?;
    m.add_class::<client::Client>()?;
    m.add_class::<control::Control>()?;
    m.add_class::<prediction::Prediction>()?;
    errors::register(m)?;
    m.add_function(wrap_pyfunction!(bags::read_bag, m)?)?;
    Ok(())
}
