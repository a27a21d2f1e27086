//! `sdm.Client`: one memory of a running sdmd.

use std::time::Duration;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyType};
use sdm_client::{ErrorCode, MeanDistance, Poll, PredictOptions, State};

use crate::input::{pose, values};
use crate::owned::{Owned, connect_detached, detached};
use crate::prediction::Prediction;
use crate::{dicts, errors};

/// How errors name this class.
const WHAT: &str = "sdm.Client";

/// Parses the `timeout` argument (seconds).
pub(crate) fn timeout(py: Python<'_>, seconds: f64) -> PyResult<Duration> {
    Duration::try_from_secs_f64(seconds).map_err(|_| {
        errors::invalid_input(
            py,
            ErrorCode::InvalidRequest,
            format!("timeout must be a finite number of seconds >= 0, got {seconds}"),
        )
    })
}

/// Parses the `poll` argument.
pub(crate) fn poll(py: Python<'_>, name: &str) -> PyResult<Poll> {
    match name {
        "blocking" => Ok(Poll::Blocking),
        "spin" => Ok(Poll::Spin),
        other => Err(errors::invalid_input(
            py,
            ErrorCode::InvalidRequest,
            format!("poll must be \"blocking\" or \"spin\", got {other:?}"),
        )),
    }
}

/// A connection to one memory of a running sdmd.
///
/// ``Client(domain="sdm", memory="arm", timeout=5.0, *, poll="blocking")`` connects at once:
/// it checks that a daemon serves ``domain``, speaks this contract version and has
/// ``memory``, and raises ``sdm.NoDaemonError`` or ``sdm.RefusedError`` (code
/// ``unknown-memory``, ``version-mismatch``) if not.
///
/// Teach by streaming a demonstration with :meth:`stream` (no round trip per state; the
/// daemon pairs consecutive states of one ``seq_id`` into writes), then :meth:`flush` to wait
/// until every state is applied and durable. Follow by calling :meth:`predict` with the arm's
/// current joints and moving to ``prediction.joints``.
///
/// Every call blocks until the daemon answers or ``timeout`` seconds pass
/// (``sdm.TimeoutError``), with the GIL released, so other Python threads run meanwhile. If
/// the daemon restarts while a call waits, the call is sent again to the new daemon within
/// the same timeout. ``poll="spin"`` busy-waits for the lowest latency (one core at 100 %).
///
/// ``zenoh_connect="tcp/HOST:PORT"`` reaches a daemon on another host, served with ``sdmd
/// --zenoh-listen``: the same calls, errors and timeouts as over shared memory (a round trip
/// costs Zenoh's, about 0.1–0.2 ms on loopback instead of a few µs).
///
/// A client belongs to the thread that made it (its shared-memory ports do); a call from
/// another thread raises ``sdm.Error``: give each thread its own client. Use it as a
/// context manager, or call :meth:`close`, to release its shared-memory ports promptly.
///
/// Joints and poses are sequences of six numbers: lists, tuples or numpy arrays (float64 is
/// read in place, other real dtypes are converted). Angles in degrees, positions in metres.
#[pyclass(module = "sdm", name = "Client")]
pub(crate) struct Client {
    inner: Option<Owned<sdm_client::Client>>,
    domain: String,
    memory: String,
    timeout: f64,
}

impl Client {
    fn inner(&mut self, py: Python<'_>) -> PyResult<&mut Owned<sdm_client::Client>> {
        self.inner
            .as_mut()
            .ok_or_else(|| errors::error(py, "the client is closed"))
    }

    fn state(
        py: Python<'_>,
        seq_id: u32,
        index: u32,
        joints: &Bound<'_, PyAny>,
        pose_arg: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<State> {
        let joints = values(py, joints, "joints")?;
        State::from_slice(seq_id, index, joints.as_slice(), pose(py, pose_arg)?)
            .map_err(|e| errors::request(py, &e))
    }
}

/// Reads a sequence of earlier joint vectors (as many numbers each as the memory's joints;
/// the daemon checks the count).
fn history(py: Python<'_>, earlier: &Bound<'_, PyAny>) -> PyResult<Vec<Vec<f64>>> {
    let mut out = Vec::new();
    for item in earlier.try_iter()? {
        let item = item?;
        out.push(
            values(py, &item, "earlier joints")?
                .finite(py, "earlier joints")?
                .as_slice()
                .to_vec(),
        );
    }
    Ok(out)
}

#[allow(
    clippy::needless_pass_by_value,
    reason = "PyO3 extracts owned strings: `&str` arguments need Python >= 3.10 under abi3"
)]
#[pymethods]
impl Client {
    #[new]
    #[pyo3(
        signature = (domain = "sdm".to_owned(), memory = "arm".to_owned(), timeout = 5.0, *, poll = "blocking".to_owned(), zenoh_connect = None, stream_wait = 0.001),
        text_signature = "(domain='sdm', memory='arm', timeout=5.0, *, poll='blocking', zenoh_connect=None, stream_wait=0.001)"
    )]
    fn new(
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::text)] domain: String,
        #[pyo3(from_py_with = crate::args::text)] memory: String,
        #[pyo3(from_py_with = crate::args::real)] timeout: f64,
        #[pyo3(from_py_with = crate::args::text)] poll: String,
        #[pyo3(from_py_with = crate::args::opt_text)] zenoh_connect: Option<String>,
        #[pyo3(from_py_with = crate::args::real)] stream_wait: f64,
    ) -> PyResult<Self> {
        let mut builder = sdm_client::Client::builder()
            .domain(domain.clone())
            .memory(memory.clone())
            .timeout(self::timeout(py, timeout)?)
            .stream_wait(self::timeout(py, stream_wait)?)
            .poll(self::poll(py, &poll)?);
        if let Some(endpoint) = zenoh_connect {
            // Over Zenoh: the same calls, errors and timeouts as over shared memory.
            builder = builder.zenoh_connect(endpoint);
        }
        let inner = connect_detached(py, move || {
            builder.connect().map(|mut c| {
                // Ctrl-C interrupts a call that waits for the daemon.
                c.set_interrupt_check(Some(errors::interrupt_check()));
                c
            })
        })
        .map_err(|e| errors::connect(py, e, &domain))?;
        Ok(Self {
            inner: Some(inner),
            domain,
            memory,
            timeout,
        })
    }

    /// The daemon's domain.
    #[getter]
    fn domain(&self) -> &str {
        &self.domain
    }

    /// The memory's name.
    #[getter]
    fn memory(&self) -> &str {
        &self.memory
    }

    /// Seconds each call waits for its answer; settable, e.g. a short one for a control
    /// loop after a long one for teaching.
    #[getter]
    fn timeout(&self) -> f64 {
        self.timeout
    }

    #[setter(timeout)]
    fn set_timeout(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::real)] seconds: f64,
    ) -> PyResult<()> {
        let after = self::timeout(py, seconds)?;
        self.inner(py)?.here(py, WHAT)?.set_timeout(after);
        self.timeout = seconds;
        Ok(())
    }

    /// True once :meth:`close` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.inner.is_none()
    }

    /// The memory's settings as the daemon reported them when connecting (the keys of
    /// ``sdmctl --json stats``' ``settings``).
    #[getter]
    fn settings<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner(py)?.here(py, WHAT)?.settings().clone();
        dicts::settings(py, &s)
    }

    /// What the daemon said about itself when connecting (the keys of ``sdmctl --json
    /// status``' ``daemon``).
    #[getter]
    fn daemon<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = self.inner(py)?.here(py, WHAT)?.daemon().clone();
        dicts::daemon(py, &d)
    }

    /// Streams one arm state without waiting for an answer.
    ///
    /// ``seq_id`` names the demonstration, ``index`` is the state's index in it (increasing).
    /// ``pose`` defaults to zeros: the memory stores it with the state but addresses by the
    /// joints. ``last=True`` ends the demonstration after this state, so that a new one with
    /// the same ``seq_id`` starts a new pairing. Call :meth:`flush` to wait until everything
    /// streamed is applied and durable.
    ///
    /// A state with a NaN or infinity raises ``sdm.InvalidInputError`` (code
    /// ``invalid-number``) here, since no answer comes back to say so; one the daemon refuses
    /// for another reason (out of range, index not increasing) is counted in
    /// ``stats()["stream_refused"]`` and reported by the next :meth:`flush` — use
    /// :meth:`write` to get such an error raised at once.
    ///
    /// Never blocks a control loop for longer than ``stream_wait`` (1 ms by default): while
    /// no daemon takes the state (it is stopped, restarting, paused or full) it is queued,
    /// and the queue goes out in order with the next call that finds a daemon; ``flush()``
    /// raises ``sdm.NotDeliveredError`` naming the states no daemon took within its timeout.
    /// Across a daemon restart (an orderly stop or a crash) the client sends every state not
    /// yet confirmed by a flush again, and the daemon drops those it had applied: each is
    /// applied exactly once. ``stats()["stream_queue"]`` shows the queue; when it holds
    /// ``limit`` states, streaming raises ``sdm.BacklogError``.
    ///
    /// The memory conditions the stream: a state closer than the memory's ``min_step`` to
    /// the last kept state of its demonstration is merged (counted in ``stats()["merged"]``)
    /// instead of written; the last state of a demonstration is always kept.
    #[pyo3(signature = (seq_id, index, joints, pose = None, *, last = false))]
    fn stream(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::uint)] seq_id: u32,
        #[pyo3(from_py_with = crate::args::uint)] index: u32,
        joints: &Bound<'_, PyAny>,
        pose: Option<&Bound<'_, PyAny>>,
        #[pyo3(from_py_with = crate::args::flag)] last: bool,
    ) -> PyResult<()> {
        let n = self.inner(py)?.here(py, WHAT)?.joint_count();
        let joints = values(py, joints, "joints")?
            .finite(py, "joints")?
            .exactly(py, n, "joints")?;
        let pose = match pose {
            Some(p) if !p.is_none() => {
                values(py, p, "pose")?.finite(py, "pose")?.six(py, "pose")?
            }
            _ => [0.0; 6],
        };
        let state = State::from_slice(seq_id, index, joints.as_slice(), pose)
            .map_err(|e| errors::request(py, &e))?;
        let client = self.inner(py)?.here(py, WHAT)?;
        // Publishing is a copy into shared memory: too short to be worth releasing the GIL.
        let sent = if last {
            client.stream_last(&state)
        } else {
            client.stream(&state)
        };
        sent.map_err(|e| errors::stream(py, &e))
    }

    /// Waits until every state this client streamed is applied and durable; returns the
    /// memory's statistics (as :meth:`stats`). Answers within the timeout: streamed states
    /// the daemon refused raise ``sdm.StreamError`` (code ``samples-refused``, or
    /// ``stream-gap`` for states that never arrived) whose ``report`` says which, each
    /// reported once; states no daemon took raise ``sdm.NotDeliveredError`` (they stay
    /// queued: flush again once the daemon is back); a daemon that does not answer raises
    /// ``sdm.TimeoutError``. After a daemon restart the states it never confirmed are sent
    /// to it again first. Ctrl-C interrupts the wait.
    fn flush<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let client = self.inner(py)?;
        let stats =
            detached(py, client, WHAT, |c| c.flush())?.map_err(|e| errors::request(py, &e))?;
        dicts::stats(py, &self.memory, &stats)
    }

    /// Ends demonstration ``seq_id`` after everything this client streamed so far: the
    /// next state of ``seq_id`` starts a new pairing. Reports lost or refused samples like
    /// :meth:`flush`.
    fn end_sequence(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::uint)] seq_id: u32,
    ) -> PyResult<()> {
        let client = self.inner(py)?;
        detached(py, client, WHAT, |c| c.end_sequence(seq_id))?.map_err(|e| errors::request(py, &e))
    }

    /// Writes one state and waits until the daemon applied it and made it durable.
    ///
    /// Arguments as :meth:`stream`. A refused state raises ``sdm.RefusedError`` with the
    /// contract's code (``invalid-number``, ``out-of-range``, ``sequence-not-increasing``,
    /// …); nothing is changed then.
    #[pyo3(signature = (seq_id, index, joints, pose = None))]
    fn write(
        &mut self,
        py: Python<'_>,
        #[pyo3(from_py_with = crate::args::uint)] seq_id: u32,
        #[pyo3(from_py_with = crate::args::uint)] index: u32,
        joints: &Bound<'_, PyAny>,
        pose: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let state = Self::state(py, seq_id, index, joints, pose)?;
        let client = self.inner(py)?;
        detached(py, client, WHAT, |c| c.write(&state))?.map_err(|e| errors::request(py, &e))
    }

    /// Predicts the next state from the arm's current joint angles (degrees).
    ///
    /// Returns a :class:`Prediction`; its ``joints`` is None when no location is within the
    /// radius and the memory has no fallback (or ``fallback=False``). The average distance to
    /// all locations (a full scan in arithmetic mode) is computed where it is cheap by
    /// default (``mean_distance=None``: always in binary and sum-code memories, in arithmetic
    /// memories up to ``sdm.MEAN_DISTANCE_EXACT_LIMIT`` = 16384 locations),
    /// ``mean_distance=True`` computes it whatever it costs, ``False`` skips it.
    /// A query the daemon refuses (wrong number of joints, NaN, out of range) raises
    /// ``sdm.RefusedError`` with the contract's code.
    #[pyo3(signature = (joints, *, mean_distance = None, fallback = true))]
    fn predict(
        &mut self,
        py: Python<'_>,
        joints: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = crate::args::opt_flag)] mean_distance: Option<bool>,
        #[pyo3(from_py_with = crate::args::flag)] fallback: bool,
    ) -> PyResult<Prediction> {
        let query = values(py, joints, "joints")?;
        let options = PredictOptions {
            mean_distance: mean_distance_option(mean_distance),
            fallback,
        };
        let client = self.inner(py)?;
        let answer = detached(py, client, WHAT, |c| {
            c.predict_with(query.as_slice(), options)
        })?
        .map_err(|e| errors::request(py, &e))?;
        Ok(Prediction::new(py, &answer))
    }

    /// A sequence id no other demonstration of this memory uses, for :meth:`stream`.
    fn new_sequence(&mut self, py: Python<'_>) -> PyResult<u32> {
        let client = self.inner(py)?;
        detached(py, client, WHAT, |c| c.new_sequence())?.map_err(|e| errors::request(py, &e))
    }

    /// Predicts from ``joints`` and the joints of earlier states (``earlier[0]`` one step
    /// back), for a memory with ``folds`` > 1: fold j is addressed by the state j − 1 steps
    /// back. At most 7 earlier states are sent; a memory of k folds uses k − 1.
    #[pyo3(signature = (joints, earlier, *, mean_distance = None, fallback = true))]
    fn predict_with_history(
        &mut self,
        py: Python<'_>,
        joints: &Bound<'_, PyAny>,
        earlier: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = crate::args::opt_flag)] mean_distance: Option<bool>,
        #[pyo3(from_py_with = crate::args::flag)] fallback: bool,
    ) -> PyResult<Prediction> {
        let query = values(py, joints, "joints")?;
        let earlier = history(py, earlier)?;
        let options = PredictOptions {
            mean_distance: mean_distance_option(mean_distance),
            fallback,
        };
        let client = self.inner(py)?;
        let answer = detached(py, client, WHAT, |c| {
            c.predict_with_history(query.as_slice(), &earlier, options)
        })?
        .map_err(|e| errors::request(py, &e))?;
        Ok(Prediction::new(py, &answer))
    }

    /// One step of a closed loop: predicts from ``joints`` with the history this client keeps
    /// (the queries of its previous ``predict_next`` calls, as many as the memory's folds
    /// use and at least one), then remembers ``joints``. Feed each answer's joints back as
    /// the next query. A memory of one fold takes the arm's heading from the query before,
    /// which :meth:`predict` does not send.
    fn predict_next(&mut self, py: Python<'_>, joints: &Bound<'_, PyAny>) -> PyResult<Prediction> {
        let query = values(py, joints, "joints")?;
        let client = self.inner(py)?;
        let answer = detached(py, client, WHAT, |c| c.predict_next(query.as_slice()))?
            .map_err(|e| errors::request(py, &e))?;
        Ok(Prediction::new(py, &answer))
    }

    /// Forgets the history of :meth:`predict_next`: the next call starts a new closed loop.
    fn reset_history(&mut self, py: Python<'_>) -> PyResult<()> {
        self.inner(py)?.here(py, WHAT)?.reset_history();
        Ok(())
    }

    /// Starts the history of :meth:`predict_next` from known earlier joints, most recent
    /// first (e.g. the last samples before the arm was handed to the memory).
    fn seed_history(&mut self, py: Python<'_>, earlier: &Bound<'_, PyAny>) -> PyResult<()> {
        let earlier = history(py, earlier)?;
        let client = self.inner(py)?.here(py, WHAT)?;
        let n = client.joint_count();
        if let Some(bad) = earlier.iter().find(|h| h.len() != n) {
            return Err(errors::invalid_input(
                py,
                ErrorCode::WrongDimension,
                format!(
                    "earlier joints must have {n} values (the memory's joints), got {}",
                    bad.len()
                ),
            ));
        }
        client.seed_history(&earlier);
        Ok(())
    }

    /// The memory's statistics: the keys of ``sdmctl --json stats`` (``effective``: the
    /// radius, ``min_step`` and ``max_step`` in force with their ``source`` — ``set``,
    /// ``derived`` from the data, or ``provisional`` — and the ``scale``), plus
    /// ``stream_queue``, this client's own queue: ``undelivered`` (states no daemon has taken
    /// yet), ``unconfirmed`` (states not yet confirmed by a flush) and ``limit``.
    fn stats<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let client = self.inner(py)?;
        let (stats, queue) = detached(py, client, WHAT, |c| (c.stats(), c.stream_queue()))?;
        let stats = stats.map_err(|e| errors::request(py, &e))?;
        let d = dicts::stats(py, &self.memory, &stats)?;
        let q = PyDict::new(py);
        q.set_item("undelivered", queue.undelivered)?;
        q.set_item("unconfirmed", queue.unconfirmed)?;
        q.set_item("limit", queue.limit)?;
        d.set_item("stream_queue", q)?;
        Ok(d)
    }

    /// Writes a snapshot of the memory now; returns the statistics after it.
    fn snapshot<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let client = self.inner(py)?;
        let stats =
            detached(py, client, WHAT, |c| c.snapshot())?.map_err(|e| errors::request(py, &e))?;
        dicts::stats(py, &self.memory, &stats)
    }

    /// Releases the client's shared-memory ports. Further calls raise ``sdm.Error``.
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
            "sdm.Client(domain={:?}, memory={:?}, timeout={}){}",
            self.domain,
            self.memory,
            self.timeout,
            if self.inner.is_none() {
                " [closed]"
            } else {
                ""
            }
        )
    }
}

/// The keyword ``mean_distance``: None (where cheap), True (always), False (never).
fn mean_distance_option(asked: Option<bool>) -> MeanDistance {
    match asked {
        None => MeanDistance::Auto,
        Some(true) => MeanDistance::Always,
        Some(false) => MeanDistance::Skip,
    }
}
