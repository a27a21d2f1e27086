//! The state vector of the paper (eq. 4) and its fields.

use serde::{Deserialize, Serialize};

/// Most joints a memory's states may have (DESIGN §16); the wire has as many slots.
pub const MAX_JOINTS: usize = 8;
/// Joints of a memory that does not say otherwise: the PA10-6C's six.
pub const DEFAULT_JOINTS: usize = 6;
/// Number of real-valued fields of a datum: [`MAX_JOINTS`] joint slots, then x, y, z, roll,
/// pitch, yaw. A memory of fewer joints leaves the slots past its count at zero, and they
/// carry no bits, no distance and no cost in any mode.
pub const DATUM_FIELDS: usize = MAX_JOINTS + 6;
/// Index of x, the first pose field, in a datum.
pub const POSE_START: usize = MAX_JOINTS;

/// Names of the real-valued fields, in datum order (for messages and CSV headers).
pub const FIELD_NAMES: [&str; DATUM_FIELDS] = [
    "j1", "j2", "j3", "j4", "j5", "j6", "j7", "j8", "x", "y", "z", "roll", "pitch", "yaw",
];

/// One arm state: `⟨j1..jn, x, y, z, roll, pitch, yaw, seq_id, i⟩` (paper eq. 4).
///
/// Joint angles are in degrees, the tool centre point in metres and the tool orientation in
/// degrees with R = Rz(yaw)·Ry(pitch)·Rx(roll). `seq_id` names the demonstration and `index`
/// is the sample's position in it. The joint count belongs to the memory (1 to
/// [`MAX_JOINTS`], six by default); the slots past it are zero.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// The demonstration (sequence) this state belongs to.
    pub seq_id: u32,
    /// The index of this sample within its sequence.
    pub index: u32,
    /// Joint angles j1..jn in degrees, zero past the memory's joint count.
    pub joints: [f64; MAX_JOINTS],
    /// Tool pose: x, y, z in metres, then roll, pitch, yaw in degrees.
    pub pose: [f64; 6],
}

/// More joints given than a state holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{given} joints given, a state holds at most {MAX_JOINTS}")]
pub struct TooManyJoints {
    /// The number given.
    pub given: usize,
}

impl State {
    /// A state of `N` joints (checked at compile time: `N` ≤ [`MAX_JOINTS`]).
    pub fn new<const N: usize>(seq_id: u32, index: u32, joints: [f64; N], pose: [f64; 6]) -> Self {
        const { assert!(N <= MAX_JOINTS, "a state holds at most MAX_JOINTS joints") };
        Self {
            seq_id,
            index,
            joints: pad(&joints),
            pose,
        }
    }

    /// A state of as many joints as `joints` holds, for counts known only at run time.
    pub fn from_slice(
        seq_id: u32,
        index: u32,
        joints: &[f64],
        pose: [f64; 6],
    ) -> Result<Self, TooManyJoints> {
        if joints.len() > MAX_JOINTS {
            return Err(TooManyJoints {
                given: joints.len(),
            });
        }
        Ok(Self {
            seq_id,
            index,
            joints: pad(joints),
            pose,
        })
    }

    /// The real-valued fields in datum order (joint slots, then pose).
    pub fn values(&self) -> [f64; DATUM_FIELDS] {
        let mut v = [0.0; DATUM_FIELDS];
        v[..MAX_JOINTS].copy_from_slice(&self.joints);
        v[POSE_START..].copy_from_slice(&self.pose);
        v
    }

    /// The inverse of [`State::values`].
    pub fn from_values(seq_id: u32, index: u32, v: &[f64; DATUM_FIELDS]) -> Self {
        let mut joints = [0.0; MAX_JOINTS];
        let mut pose = [0.0; 6];
        joints.copy_from_slice(&v[..MAX_JOINTS]);
        pose.copy_from_slice(&v[POSE_START..]);
        Self {
            seq_id,
            index,
            joints,
            pose,
        }
    }

    /// The number of joint slots up to the last one that is not zero: a state that fits a
    /// memory of `n` joints has `used_joints() <= n`.
    pub fn used_joints(&self) -> usize {
        used(&self.joints)
    }
}

/// The slots up to the last non-zero one (NaN counts as set).
pub(crate) fn used(joints: &[f64; MAX_JOINTS]) -> usize {
    joints.iter().rposition(|&v| v != 0.0).map_or(0, |k| k + 1)
}

/// `N` joint values as a state's slots, zero past `N` (checked at compile time: `N` ≤
/// [`MAX_JOINTS`]).
pub fn slots<const N: usize>(joints: [f64; N]) -> [f64; MAX_JOINTS] {
    const { assert!(N <= MAX_JOINTS, "a state holds at most MAX_JOINTS joints") };
    pad(&joints)
}

/// `joints` in the first slots, zero after.
pub(crate) fn pad(joints: &[f64]) -> [f64; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    out[..joints.len()].copy_from_slice(joints);
    out
}

/// Euclidean distance between two joint vectors, in degrees, over the slots both have.
/// (Unused slots are zero in both and add exactly nothing, so the distance of a six-joint
/// state is what it always was.)
pub fn joint_distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
