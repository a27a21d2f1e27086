//! `sdm.Control`: the daemon-wide administration of memories.

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};
use sdm_client::{
    ErrorCode, Fallback, JumpPolicy, MemorySettings, Mode, ReadRule, Reallocation, Storage,
};

use crate::client::{poll, timeout};
use crate::owned::{Owned, connect_detached, detached};
use crate::{dicts, errors};

/// How errors name this class.
const WHAT: &str = "sdm.Control";

/// Administration of a running sdmd: list, create and drop memories, read its status.
///
/// ``Control(domain="sdm", timeout=5.0)`` connects at once and checks the contract version;
/// ``sdm.NoDaemonError`` if no daemon serves ``domain``; ``zenoh_connect="tcp/HOST:PORT"``
/// reaches it over Zenoh (``sdmd --zenoh-listen``). Like :class:`Client`, it belongs to
/// the thread that made it (another thread's call raises ``sdm.Error``), and every call
/// releases the GIL while it waits.
#[pyclass(module = "sdm", name = "Control")]
pub(crate) struct Control {
    inner: Option<Owned<sdm_client::Control>>,
    domain: String,
}

/// Reads an optional enum argument by its contract name (`"sum-code"`, `"counters"`, …).
fn named<T: Copy>(
    py: Python<'_>,
    what: &str,
    value: Option<&str>,
    from_name: fn(&str) -> Option<T>,
    all: &[T],
    name: fn(T) -> &'static str,
) -> PyResult<Option<T>> {
    let Some(v) = value else { return Ok(None) };
    from_name(v).map(Some).ok_or_else(|| {
        let known: Vec<&str> = all.iter().map(|t| name(*t)).collect();
        errors::invalid_input(
            py,
            ErrorCode::InvalidRequest,
            format!("unknown {what} {v:?}; one of: {}", known.join(", ")),
        )
    })
}

impl Control {
    fn inner(&mut self, py: Python<'_>) -> PyResult<&mut Owned<sdm_client::Control>> {
        self.inner
            .as_mut()
            .ok_or_else(|| errors::error(py, "the control connection is closed"))
    }
}

#[allow(
    clippy::needless_pass_by_value,
    reason = "PyO3 extracts owned strings: `&str` arguments need Python >= 3.10 under abi3"
)]
#[pymethods]
impl Control {
    #[new]
    #[pyo3(
        signature = (domain = "sdm".to_owned(), timeout = 5.0, *, poll = "blocking".to_owned(), zenoh_connect = None),
        text_signature = "(domain='sdm', timeout=5.0, *, poll='blocking', zenoh_connect=None)"
    )]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::text)] domain: String,
        #[pyo3(from_py_with = crate::args::real)] timeout: f64,
        #[pyo3(from_py_with = crate::args::text)] poll: String,
        #[pyo3(from_py_with = crate::args::opt_text)] zenoh_connect: Option<String>,
    ) -> PyResult<Self> {
        let after = self::timeout(py, timeout)?;
        let poll = self::poll(py, &poll)?;
        let name = domain.clone();
        let inner = connect_detached(py, move || {
            match zenoh_connect {
                Some(endpoint) => sdm_client::Control::connect_zenoh(&endpoint, &name, after),
                None => sdm_client::Control::connect_with(&name, after, poll),
            }
            .map(|mut c| {
                // Ctrl-C interrupts a call that waits for the daemon.
                c.set_interrupt_check(Some(errors::interrupt_check()));
                c
            })
        })
        .map_err(|e| errors::connect(py, e, &domain))?;
        Ok(Self {
            inner: Some(inner),
            domain,
        })
    }

    /// The daemon's domain.
    #[getter]
    fn domain(&self) -> &str {
        &self.domain
    }

    /// The daemon's version, pid, state, uptime and counters (the keys of ``sdmctl --json
    /// status``' ``daemon``).
    fn status<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let control = self.inner(py)?;
        let info =
            detached(py, control, WHAT, |c| c.status())?.map_err(|e| errors::request(py, &e))?;
        dicts::daemon(py, &info)
    }

    /// The names of the memories the daemon serves.
    fn list(&mut self, py: Python<'_>) -> PyResult<Vec<String>> {
        let control = self.inner(py)?;
        detached(py, control, WHAT, |c| c.list())?.map_err(|e| errors::request(py, &e))
    }

    /// Creates memory ``name``; settings left None take the daemon's defaults. Returns its
    /// statistics (as ``Client.stats()``), whose ``settings`` are the effective ones.
    ///
    /// ``mode``: ``"arithmetic"``, ``"binary"`` or ``"sum-code"``. ``radius``: activation
    /// radius in the mode's unit (degrees, or bits). ``capacity``: most hard locations.
    /// ``min_active``: a write with fewer active locations allocates up to this many.
    /// ``novelty``: allocate at a write's address when no location is this close (negative:
    /// never). ``learning_rate``: arithmetic α. ``storage``: ``"single-bit"`` or
    /// ``"counters"``. ``read``: ``"mean"`` or ``"majority"``. ``fallback``: ``"nearest"`` or
    /// ``"none"``. ``reallocation``: ``"random"`` or ``"least-recently-used"``. ``seed``: the
    /// memory's RNG seed (None: 0, as the daemon's default memory). ``joints``: the joints of
    /// every state, 1 to 8 (None: 6); a 7-joint arm needs a 7-joint memory. ``joint_range``:
    /// ``(min, max, resolution)`` in degrees for every joint; resolution 0 gives the range only
    /// and leaves the level to the data (binary, sum-code). ``per_joint``: a list of such
    /// ranges (or None for the common one), one per joint, e.g. the arm's own limits; at most
    /// ``joints`` of them.
    ///
    /// Beyond the paper: ``folds`` (1..8): k of a k-fold memory, fold j addressed by the
    /// state j − 1 steps back, so that paths which cross or recur are followed (predict with
    /// :meth:`Client.predict_next`). ``read_gain``: κ of the read p = mean(d) + κ·(q −
    /// mean(a)); 0 is the paper's read (daemon default 0.8). ``min_step``: stream
    /// conditioning, a streamed state is kept once the arm moved this far since the last kept
    /// one (degrees in arithmetic mode, quantisation levels otherwise; 0 keeps every state;
    /// daemon defaults 6°, 150 binary levels, 20 sum-code levels); merged states are counted
    /// in ``stats()["merged"]``. ``max_step``: the jump limit in the same unit (None: derived
    /// from the data). ``jump``: what a prediction farther than that does, ``"flag"``,
    /// ``"clamp"`` or ``"refuse"``.
    ///
    /// Raises ``sdm.RefusedError`` with code ``already-exists`` or ``config-conflict``, and
    /// ``sdm.InvalidInputError`` for an unknown mode or other name.
    #[pyo3(signature = (
        name, *, mode = None, radius = None, capacity = None, min_active = None, novelty = None,
        learning_rate = None, storage = None, read = None, fallback = None, reallocation = None,
        seed = None, joints = None, joint_range = None, per_joint = None, folds = None,
        read_gain = None, min_step = None, max_step = None, jump = None
    ))]
    #[allow(
        clippy::too_many_arguments,
        reason = "Python keyword arguments, one per memory setting"
    )]
    #[allow(
        clippy::field_reassign_with_default,
        reason = "settings the client gains later must take their defaults here"
    )]
    fn create<'py>(
        &mut self,
        py: Python<'py>,
        #[pyo3(from_py_with = crate::args::text)] name: String,
        #[pyo3(from_py_with = crate::args::opt_text)] mode: Option<String>,
        #[pyo3(from_py_with = crate::args::opt_real)] radius: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_uint)] capacity: Option<u32>,
        #[pyo3(from_py_with = crate::args::opt_uint)] min_active: Option<u32>,
        #[pyo3(from_py_with = crate::args::opt_real)] novelty: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_real)] learning_rate: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_text)] storage: Option<String>,
        #[pyo3(from_py_with = crate::args::opt_text)] read: Option<String>,
        #[pyo3(from_py_with = crate::args::opt_text)] fallback: Option<String>,
        #[pyo3(from_py_with = crate::args::opt_text)] reallocation: Option<String>,
        #[pyo3(from_py_with = crate::args::opt_u64)] seed: Option<u64>,
        #[pyo3(from_py_with = crate::args::opt_uint)] joints: Option<u32>,
        #[pyo3(from_py_with = crate::args::opt_range)] joint_range: Option<(f64, f64, f64)>,
        #[pyo3(from_py_with = crate::args::opt_ranges)] per_joint: Option<
            Vec<Option<crate::args::Range>>,
        >,
        #[pyo3(from_py_with = crate::args::opt_uint)] folds: Option<u32>,
        #[pyo3(from_py_with = crate::args::opt_real)] read_gain: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_real)] min_step: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_real)] max_step: Option<f64>,
        #[pyo3(from_py_with = crate::args::opt_text)] jump: Option<String>,
    ) -> PyResult<Bound<'py, PyDict>> {
        // Field by field from the defaults, so that settings the client gains later keep
        // the daemon's defaults until they get a keyword here.
        let mut settings = MemorySettings::default();
        settings.mode = named(
            py,
            "mode",
            mode.as_deref(),
            Mode::from_name,
            Mode::ALL,
            Mode::name,
        )?;
        settings.radius = radius;
        settings.capacity = capacity;
        settings.min_active = min_active;
        settings.novelty = novelty;
        settings.learning_rate = learning_rate;
        settings.storage = named(
            py,
            "storage",
            storage.as_deref(),
            Storage::from_name,
            Storage::ALL,
            Storage::name,
        )?;
        settings.read = named(
            py,
            "read rule",
            read.as_deref(),
            ReadRule::from_name,
            ReadRule::ALL,
            ReadRule::name,
        )?;
        settings.fallback = named(
            py,
            "fallback",
            fallback.as_deref(),
            Fallback::from_name,
            Fallback::ALL,
            Fallback::name,
        )?;
        settings.reallocation = named(
            py,
            "reallocation",
            reallocation.as_deref(),
            Reallocation::from_name,
            Reallocation::ALL,
            Reallocation::name,
        )?;
        settings.seed = seed;
        settings.joints = joints;
        settings.joint_range = joint_range;
        settings.per_joint = per_joint.unwrap_or_default();
        settings.folds = folds;
        settings.read_gain = read_gain;
        settings.min_step = min_step;
        settings.max_step = max_step;
        settings.jump = named(
            py,
            "jump policy",
            jump.as_deref(),
            JumpPolicy::from_name,
            JumpPolicy::ALL,
            JumpPolicy::name,
        )?;
        let control = self.inner(py)?;
        let stats = detached(py, control, WHAT, |c| c.create(&name, &settings))?
            .map_err(|e| errors::request(py, &e))?;
        dicts::stats(py, &name, &stats)
    }

    /// Stops serving memory ``name`` and deletes its data (snapshots and log) for good.
    /// ``sdm.RefusedError`` with code ``unknown-memory`` if there is none.
    #[pyo3(name = "drop")]
    fn drop_memory(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::text)] name: String,
    ) -> PyResult<()> {
        let control = self.inner(py)?;
        detached(py, control, WHAT, |c| c.drop_memory(&name))?.map_err(|e| errors::request(py, &e))
    }

    /// Releases the connection's shared-memory ports. Further calls raise ``sdm.Error``.
    fn close(&mut self, py: Python<'_>) -> PyResult<()> {
        if let Some(owned) = self.inner.as_mut() {
            owned.here(py, WHAT)?;
        }
        self.inner = None;
        Ok(())
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (_kind = None, _value = None, _traceback = None))]
    fn __exit__(
        &mut self,
        py: Python<'_>,
        _kind: Option<&Bound<'_, PyType>>,
        _value: Option<&Bound<'_, PyAny>>,
        _traceback: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        self.close(py)?;
        Ok(false)
    }

    fn __repr__(&self) -> String {
        format!(
            "sdm.Control(domain={:?}){}",
            self.domain,
            if self.inner.is_none() {
                " [closed]"
            } else {
                ""
            }
        )
    }
}
