//! Statistics, settings and daemon status as Python dicts, with the keys and values of
//! `sdmctl --json` so that a script and the CLI can be read side by side.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use sdm_client::{DaemonInfo, EffectiveSettings, MemorySettings, Stats};

fn millis(d: std::time::Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

/// The keys of `sdmctl --json stats`' `settings`.
pub(crate) fn settings<'py>(py: Python<'py>, s: &MemorySettings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("mode", s.mode.map(|m| m.name()))?;
    d.set_item("radius", s.radius)?;
    d.set_item("capacity", s.capacity)?;
    d.set_item("min_active", s.min_active)?;
    d.set_item("novelty", s.novelty)?;
    d.set_item("learning_rate", s.learning_rate)?;
    d.set_item("storage", s.storage.map(|m| m.name()))?;
    d.set_item("read", s.read.map(|m| m.name()))?;
    d.set_item("fallback", s.fallback.map(|m| m.name()))?;
    d.set_item("reallocation", s.reallocation.map(|m| m.name()))?;
    d.set_item("seed", s.seed)?;
    d.set_item("joints", s.joints)?;
    d.set_item("joint_range", s.joint_range)?;
    d.set_item("per_joint", s.per_joint.clone())?;
    d.set_item("folds", s.folds)?;
    d.set_item("read_gain", s.read_gain)?;
    d.set_item("min_step", s.min_step)?;
    d.set_item("max_step", s.max_step)?;
    d.set_item("jump", s.jump.map(|j| j.name()))?;
    Ok(d)
}

/// The keys of `sdmctl --json stats MEMORY`.
pub(crate) fn stats<'py>(py: Python<'py>, memory: &str, s: &Stats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("memory", memory)?;
    d.set_item("locations", s.locations)?;
    d.set_item("capacity", s.capacity)?;
    d.set_item("writes", s.writes)?;
    d.set_item("predictions", s.predictions)?;
    d.set_item("stream_samples", s.stream_samples)?;
    d.set_item("stream_gaps", s.stream_gaps)?;
    d.set_item("stream_lost", s.stream_lost)?;
    d.set_item("errors_refused", s.errors_refused)?;
    d.set_item("wal_records", s.wal_records)?;
    d.set_item("applied_seq", s.applied_seq)?;
    d.set_item("durable_seq", s.durable_seq)?;
    d.set_item("snapshot_seq", s.snapshot_seq)?;
    d.set_item("memory_bytes", s.memory_bytes)?;
    d.set_item("address_bits", s.address_bits)?;
    d.set_item("clients", s.clients)?;
    d.set_item("publishers", s.publishers)?;
    d.set_item("uptime_ms", millis(s.uptime))?;
    d.set_item("state", s.state.map(|m| m.name()))?;
    d.set_item("merged", s.merged)?;
    d.set_item("duplicates", s.duplicates)?;
    d.set_item("stream_refused", s.stream_refused)?;
    d.set_item("snapshot_failures", s.snapshot_failures)?;
    d.set_item("max_step_limit", s.max_step_limit)?;
    // As sdmctl: None on a primary, the lag on a replica (`sdmd --follow`).
    match &s.replica {
        Some(r) => {
            let rd = PyDict::new(py);
            rd.set_item("leader_seq", r.leader_seq)?;
            rd.set_item("behind", r.behind)?;
            rd.set_item(
                "last_heard_ms",
                r.last_heard().map(|d| d.as_millis() as u64),
            )?;
            d.set_item("replica", rd)?;
        }
        None => d.set_item("replica", py.None())?,
    }
    d.set_item("mean_distance_by_default", s.mean_distance_by_default())?;
    d.set_item(
        "mean_distance_exact_limit",
        sdm_client::MEAN_DISTANCE_EXACT_LIMIT,
    )?;
    d.set_item("settings", settings(py, &s.settings)?)?;
    d.set_item("effective", effective(py, &s.effective)?)?;
    Ok(d)
}

/// The keys of `sdmctl --json stats MEMORY`'s `effective`: each scale-dependent setting's
/// value in force and its source (`set`, `derived`, `provisional`), the write (`local` or
/// `radius`) and the scale.
fn effective<'py>(py: Python<'py>, e: &EffectiveSettings) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, x) in [
        ("radius", &e.radius),
        ("min_step", &e.min_step),
        ("max_step", &e.max_step),
        ("resolution", &e.resolution),
    ] {
        let one = PyDict::new(py);
        one.set_item("value", x.value)?;
        one.set_item("source", x.source.name())?;
        d.set_item(name, one)?;
    }
    d.set_item("write", e.write_name())?;
    match &e.scale {
        Some(t) => {
            let sd = PyDict::new(py);
            sd.set_item("seq_id", t.seq_id)?;
            sd.set_item("states", t.states)?;
            sd.set_item("extent_deg", t.extent.clone())?;
            d.set_item("scale", sd)?;
        }
        None => d.set_item("scale", py.None())?,
    }
    Ok(d)
}

/// The keys of `sdmctl --json status`' `daemon`.
pub(crate) fn daemon<'py>(py: Python<'py>, i: &DaemonInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("version", &i.version)?;
    d.set_item("pid", i.pid)?;
    d.set_item("state", &i.state)?;
    d.set_item("memories", i.memories)?;
    d.set_item("uptime_ms", millis(i.uptime))?;
    d.set_item("requests", i.requests)?;
    d.set_item("errors_refused", i.errors_refused)?;
    d.set_item("clients", i.clients)?;
    d.set_item("memories_failed", i.memories_failed)?;
    d.set_item("budget_bytes", i.budget_bytes)?;
    d.set_item("committed_bytes", i.committed_bytes)?;
    d.set_item("leader_silent_ms", millis(i.leader_silent))?;
    Ok(d)
}
