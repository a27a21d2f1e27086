//! Demonstrations of an arm from rosbag2 recordings (`ros2 bag record /joint_states`): the
//! reader of [`sdm_bag`] (MCAP or SQLite3, `sensor_msgs/msg/JointState` in CDR, split where
//! the arm rests) with the arm's joint names, units and limits, its takes turned into
//! [`Trajectory`]s with the tool pose of every sample.
//!
//! ```no_run
//! use sim_arm::bag::{BagOptions, read_bag};
//! use sim_arm::prelude::*;
//!
//! let arm = ArmModel::pa10_6c();
//! let takes = read_bag("demos/".as_ref(), &arm, &BagOptions::default())?;
//! println!("{} demonstrations", takes.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;

use sdm_bag::{BagJoint, Motion};
pub use sdm_bag::{BagOptions, JOINT_STATE, Place, ReadBagError};

use crate::arm::{ArmModel, JointKind};
use crate::trajectory::{Sample, Trajectory};

/// Reads the demonstrations on `options.topic` of the bag at `path` (a rosbag2 directory or
/// one data file) for `arm`: its joints by name ([`BagOptions::names`], or the arm's own),
/// each within its limits, seq ids 1, 2, … in order.
pub fn read_bag(
    path: &Path,
    arm: &ArmModel,
    options: &BagOptions,
) -> Result<Vec<Trajectory>, ReadBagError> {
    let joints: Vec<BagJoint> = arm
        .joints()
        .iter()
        .zip(arm.joint_kinds())
        .map(|(j, kind)| BagJoint {
            name: j.name.clone(),
            motion: match kind {
                JointKind::Revolute => Motion::Revolute,
                JointKind::Prismatic => Motion::Prismatic,
            },
            limits: Some((j.min_deg, j.max_deg)),
        })
        .collect();
    let mut out = Vec::new();
    for take in sdm_bag::read_bag(path, &joints, options)? {
        let seq_id = u32::try_from(out.len() + 1).unwrap_or(u32::MAX);
        let samples = take
            .samples
            .iter()
            .enumerate()
            .map(|(i, (t, q))| Sample::from_joints(arm, seq_id, i as u32, *t, q))
            .collect::<Result<Vec<_>, _>>()
            // Not expected: the reader gives one value per joint of the arm.
            .map_err(|e| ReadBagError::JointCount {
                given: e.found,
                expected: e.expected,
            })?;
        out.push(Trajectory { seq_id, samples });
    }
    Ok(out)
}
