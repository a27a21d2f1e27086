//! `sdm.read_bag`: demonstrations from rosbag2 recordings, read by the same reader as
//! `sim-arm learn --from-bag` ([`sdm_bag`]), so that both name where a bad message is
//! stored.

use std::path::PathBuf;

use pyo3::prelude::*;
use sdm_bag::{BagJoint, BagOptions};
use sdm_client::ErrorCode;

use crate::errors;

/// One take: (seconds from its start, joints) per sample.
type Take = Vec<(f64, Vec<f64>)>;

/// The demonstrations of the bag at ``path`` (a rosbag2 directory with ``metadata.yaml``, or
/// one ``.mcap`` / ``.db3`` file): the ``sensor_msgs/msg/JointState`` messages of ``topic``,
/// ``joints`` picked by name in that order, radians to degrees (metres to millimetres for the
/// names in ``prismatic``), split where every joint stays within ``rest_band`` for longer
/// than ``rest_s`` seconds or no message came for that long. Messages naming none of
/// ``joints`` (another device's on the topic) are skipped. Returns a list of takes, each a
/// list of ``(t_s, [q1, …])``.
///
/// Raises ``sdm.InvalidInputError`` for a missing topic or joint, another message type on
/// the topic, a corrupt or truncated file, or a bad argument; the message names the file,
/// the topic, the message's number and where it is stored (the byte offset of its MCAP
/// record or of the chunk holding it, or its SQLite3 row).
#[pyfunction]
#[allow(
    clippy::needless_pass_by_value,
    reason = "PyO3 hands the arguments over by value"
)]
#[pyo3(signature = (path, joints, *, topic = "/joint_states".to_owned(), rest_s = 1.0, rest_band = 0.05, prismatic = Vec::new()))]
pub(crate) fn read_bag(
    py: Python<'_>,
    #[pyo3(from_py_with = crate::args::path)] path: PathBuf,
    #[pyo3(from_py_with = crate::args::names)] joints: Vec<String>,
    #[pyo3(from_py_with = crate::args::text)] topic: String,
    #[pyo3(from_py_with = crate::args::real)] rest_s: f64,
    #[pyo3(from_py_with = crate::args::real)] rest_band: f64,
    #[pyo3(from_py_with = crate::args::names)] prismatic: Vec<String>,
) -> PyResult<Vec<Take>> {
    if let Some(p) = prismatic.iter().find(|p| !joints.contains(p)) {
        return Err(errors::invalid_input(
            py,
            ErrorCode::InvalidRequest,
            format!("prismatic names {p}, which is not among the joints"),
        ));
    }
    let joints: Vec<BagJoint> = joints
        .into_iter()
        .map(|name| {
            if prismatic.contains(&name) {
                BagJoint::prismatic(name)
            } else {
                BagJoint::revolute(name)
            }
        })
        .collect();
    let options = BagOptions {
        topic,
        rest_s,
        rest_band,
        ..BagOptions::default()
    };
    let takes = py
        .detach(|| sdm_bag::read_bag(&path, &joints, &options))
        .map_err(|e| errors::invalid_input(py, ErrorCode::InvalidRequest, with_causes(&e)))?;
    Ok(takes.into_iter().map(|t| t.samples).collect())
}

/// The error and its causes, one after another (`{:#}` of anyhow).
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}
