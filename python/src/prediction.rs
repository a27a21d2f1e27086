//! `sdm.Prediction`: the memory's answer with the paper's Table I diagnostics.

use numpy::{PyArray1, PyArrayMethods as _};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// The memory's answer to "where does the arm go next from here?".
///
/// ``joints`` (degrees) and ``pose`` (x, y, z in metres, roll, pitch, yaw in degrees) are
/// read-only numpy float64 arrays of the predicted next state, or None when no location was
/// within the radius and no fallback applied. ``seq_id`` and ``index`` say which sample of
/// which demonstration the state is (None with no state).
///
/// Diagnostics (paper, Table I): ``neighbours`` (locations within the radius),
/// ``nearest``, ``second_nearest`` and ``mean_distance`` (in the memory's unit: degrees in
/// arithmetic mode, bits in binary and sum-code; None when undefined or not computed: see
/// ``Client.predict``),
/// ``fell_back`` (the state is the nearest location's datum), ``engine_time`` (seconds the
/// daemon's engine spent) and ``round_trip`` (seconds the call took, as the Rust client
/// measured it, without Python's own overhead). ``jump`` is None, or a dict ``{"step",
/// "limit", "action"}`` when the answer lay farther from the query than the memory's jump
/// limit (``action``: ``"flag"`` answered as read, ``"clamp"`` moved back to the limit,
/// ``"refuse"`` no state). ``flags`` names the conditions of the answer: ``"fell-back"``,
/// ``"no-neighbours"``, ``"no-state"``, ``"jumped"``.
#[pyclass(module = "sdm", name = "Prediction", frozen)]
pub(crate) struct Prediction {
    joints: Option<Py<PyArray1<f64>>>,
    pose: Option<Py<PyArray1<f64>>>,
    seq_id: Option<u32>,
    index: Option<u32>,
    neighbours: u32,
    nearest: Option<f64>,
    second_nearest: Option<f64>,
    mean_distance: Option<f64>,
    fell_back: bool,
    engine_time: f64,
    round_trip: f64,
    jump: Option<sdm_client::Jump>,
}

/// A numpy array the caller cannot write to by accident: it is the memory's answer.
fn frozen_array(py: Python<'_>, values: &[f64]) -> Py<PyArray1<f64>> {
    let array = PyArray1::from_slice(py, values);
    // A fresh array has no other borrow, so this succeeds; if not, it stays writable.
    if let Ok(writer) = array.try_readwrite() {
        writer.make_nonwriteable();
    }
    array.unbind()
}

impl Prediction {
    pub(crate) fn new(py: Python<'_>, p: &sdm_client::Prediction) -> Self {
        Self {
            joints: p.state.map(|s| frozen_array(py, s.angles())),
            pose: p.state.map(|s| frozen_array(py, &s.pose)),
            seq_id: p.state.map(|s| s.seq_id),
            index: p.state.map(|s| s.index),
            neighbours: p.neighbours,
            nearest: p.nearest,
            second_nearest: p.second_nearest,
            mean_distance: p.mean_distance,
            fell_back: p.fell_back,
            engine_time: p.engine_time.as_secs_f64(),
            round_trip: p.round_trip.as_secs_f64(),
            jump: p.jump,
        }
    }
}

/// A Python-looking optional: the value, or `None`.
fn opt<T: std::fmt::Debug>(v: Option<T>) -> String {
    v.map_or_else(|| "None".to_owned(), |v| format!("{v:?}"))
}

#[pymethods]
impl Prediction {
    /// The predicted joint angles j1..j6 in degrees (read-only float64 array), or None.
    #[getter]
    fn joints(&self, py: Python<'_>) -> Option<Py<PyArray1<f64>>> {
        self.joints.as_ref().map(|a| a.clone_ref(py))
    }

    /// The predicted tool pose: x, y, z (m), roll, pitch, yaw (°), or None.
    #[getter]
    fn pose(&self, py: Python<'_>) -> Option<Py<PyArray1<f64>>> {
        self.pose.as_ref().map(|a| a.clone_ref(py))
    }

    /// The demonstration the predicted state belongs to, or None.
    #[getter]
    fn seq_id(&self) -> Option<u32> {
        self.seq_id
    }

    /// The predicted state's index in its demonstration, or None.
    #[getter]
    fn index(&self) -> Option<u32> {
        self.index
    }

    /// Locations within the activation radius (|NB|).
    #[getter]
    fn neighbours(&self) -> u32 {
        self.neighbours
    }

    /// Distance to the closest location; None in an empty memory.
    #[getter]
    fn nearest(&self) -> Option<f64> {
        self.nearest
    }

    /// Distance to the second closest location; None with fewer than two locations.
    #[getter]
    fn second_nearest(&self) -> Option<f64> {
        self.second_nearest
    }

    /// Average distance to all locations; None if empty, with `mean_distance=False`, or in an
    /// arithmetic memory above `sdm.MEAN_DISTANCE_EXACT_LIMIT` locations unless
    /// `mean_distance=True`.
    #[getter]
    fn mean_distance(&self) -> Option<f64> {
        self.mean_distance
    }

    /// The neighbourhood was empty and the state is the nearest location's datum.
    #[getter]
    fn fell_back(&self) -> bool {
        self.fell_back
    }

    /// Seconds the daemon's engine spent on this prediction.
    #[getter]
    fn engine_time(&self) -> f64 {
        self.engine_time
    }

    /// Seconds from sending the request to decoding the answer, measured in Rust.
    #[getter]
    fn round_trip(&self) -> f64 {
        self.round_trip
    }

    /// The jump the memory detected (keys ``step``, ``limit`` in the unit of ``min_step``,
    /// and ``action``: ``"flag"``, ``"clamp"`` or ``"refuse"``), or None.
    #[getter]
    fn jump<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(j) = self.jump else { return Ok(None) };
        let d = PyDict::new(py);
        d.set_item("step", j.step)?;
        d.set_item("limit", j.limit)?;
        d.set_item("action", j.action.name())?;
        Ok(Some(d))
    }

    /// Names of the answer's conditions: "fell-back", "no-neighbours", "no-state", "jumped".
    #[getter]
    fn flags<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let mut flags = Vec::with_capacity(4);
        if self.fell_back {
            flags.push("fell-back");
        }
        if self.neighbours == 0 {
            flags.push("no-neighbours");
        }
        if self.joints.is_none() {
            flags.push("no-state");
        }
        if self.jump.is_some() {
            flags.push("jumped");
        }
        PyTuple::new(py, flags)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        let joints = match &self.joints {
            Some(a) => format!("{:?}", a.bind(py).to_vec().unwrap_or_default()),
            None => "None".to_owned(),
        };
        format!(
            "Prediction(joints={joints}, seq_id={}, index={}, neighbours={}, nearest={}, \
             fell_back={}, engine_time={:.3e}, round_trip={:.3e})",
            opt(self.seq_id),
            opt(self.index),
            self.neighbours,
            opt(self.nearest),
            if self.fell_back { "True" } else { "False" },
            self.engine_time,
            self.round_trip
        )
    }
}
