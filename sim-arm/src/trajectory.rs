//! Samples and trajectories: what the memory learns from.

use crate::arm::ArmModel;
use crate::arm::MAX_JOINTS;
use crate::kinematics::DofMismatchError;
use crate::pose::Pose;

/// One recorded arm state, the paper's vector
/// `⟨j1..j6, x, y, z, roll, pitch, yaw, seq_id, i⟩` plus the time it was taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Which sequence (task recording) this sample belongs to.
    pub seq_id: u32,
    /// Position within the sequence; strictly increasing along a trajectory.
    pub index: u32,
    /// Time since the start of the sequence, in seconds. Not stored in CSV files: samples
    /// read from CSV have `NaN` here.
    pub t_s: f64,
    /// Joint angles in degrees.
    pub joints_deg: [f64; MAX_JOINTS],
    /// Tool pose, normally the forward kinematics of `joints_deg`.
    pub pose: Pose,
}

impl Sample {
    /// A sample whose pose is the forward kinematics of `joints_deg` on `arm`: the arm's
    /// joints, or all [`MAX_JOINTS`] slots with zero past them.
    pub fn from_joints(
        arm: &ArmModel,
        seq_id: u32,
        index: u32,
        t_s: f64,
        joints_deg: impl AsRef<[f64]>,
    ) -> Result<Self, DofMismatchError> {
        let q = joints_deg.as_ref();
        Ok(Self {
            seq_id,
            index,
            t_s,
            pose: arm.fk(q)?,
            joints_deg: joint_slots(q),
        })
    }
}

/// The samples of one sequence, in order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// The sequence id shared by all samples.
    pub seq_id: u32,
    /// The samples, by increasing index.
    pub samples: Vec<Sample>,
}

impl Trajectory {
    /// Euclidean joint-space distances (degrees) between consecutive samples — the quantity
    /// to compare with the memory's activation radius.
    pub fn joint_steps(&self) -> Vec<f64> {
        self.samples
            .windows(2)
            .map(|w| joint_distance(&w[0].joints_deg, &w[1].joints_deg))
            .collect()
    }
}

/// A joint vector in all [`MAX_JOINTS`] slots, zero past the arm's joints: what the task
/// planner, the time law and the variation work in, so that one code path serves every joint
/// count. Zero slots add nothing to a distance, a sum or a scaling.
pub(crate) type Slots = [f64; MAX_JOINTS];

/// Six joint values (the PA10-6C's) in the slots.
pub(crate) const fn six(q: [f64; 6]) -> Slots {
    let mut out = [0.0; MAX_JOINTS];
    let mut i = 0;
    while i < 6 {
        out[i] = q[i];
        i += 1;
    }
    out
}

/// Joint values as a [`Sample`]'s slots: the first [`MAX_JOINTS`] of `joints`, zero after.
pub fn joint_slots(joints: &[f64]) -> [f64; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    for (o, v) in out.iter_mut().zip(joints) {
        *o = *v;
    }
    out
}

/// Euclidean distance between two joint vectors, in degrees (the memory's metric), over the
/// slots both have (unused slots are zero in both and add nothing).
pub fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
