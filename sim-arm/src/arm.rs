//! The arm model as data: DH rows or a URDF chain, joint limits, speeds, base and tool
//! transforms.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Unit, Vector3};
use serde::{Deserialize, Serialize};

use crate::pose::Pose;

/// One joint: its standard Denavit–Hartenberg row, position limits and speed limit.
///
/// The link transform is `T_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)` with
/// `θ_i = q_i + theta_offset_deg`, so the joint value `q_i` is what the controller (and the
/// memory) sees and the offset only adapts the DH convention to the arm's zero position.
///
/// In an arm loaded from URDF ([`ArmModel::from_urdf_str`]) the geometry is the URDF chain
/// and the four DH numbers are 0; names, limits and speeds are the URDF's. Values of a
/// [`JointKind::Prismatic`] joint are millimetres (limits in mm, speed in mm/s) wherever
/// this crate says degrees, so that the memory's 0.1-step quantisation is 0.1 mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Human-readable joint name, e.g. `"S1"`.
    pub name: String,
    /// Constant added to the joint value to get the DH θ, in degrees.
    pub theta_offset_deg: f64,
    /// DH link offset `d` along the previous z axis, in metres.
    pub d_m: f64,
    /// DH link length `a` along the new x axis, in metres.
    pub a_m: f64,
    /// DH link twist `α` about the new x axis, in degrees.
    pub alpha_deg: f64,
    /// Lowest allowed joint value, in degrees.
    pub min_deg: f64,
    /// Highest allowed joint value, in degrees.
    pub max_deg: f64,
    /// Largest allowed joint speed magnitude, in degrees per second.
    pub max_speed_deg_s: f64,
}

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointKind {
    /// Turns about its axis; values in degrees (URDF `revolute` and `continuous`).
    Revolute,
    /// Slides along its axis; values in millimetres (URDF `prismatic`).
    Prismatic,
}

/// One moving joint of a URDF chain: where it sits on its parent and how it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// From the previous moving joint's frame (or the base link) to this joint's frame at
    /// joint value 0: its `origin`, with the fixed joints in between folded in.
    pub origin: Isometry3<f64>,
    /// The joint axis in its own frame, unit length.
    pub axis: Unit<Vector3<f64>>,
    /// Turns or slides.
    pub kind: JointKind,
}

/// A serial chain of moving joints as URDF describes it (origins and axes, not DH rows).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The moving joints from the base link outwards, one per [`Joint`] of the arm.
    pub joints: Vec<ChainJoint>,
    /// From the last moving joint's frame to the tip link (the fixed joints after it).
    pub tip: Isometry3<f64>,
    /// The links the chain was taken between: (base, tip).
    pub links: (String, String),
}

/// The geometry of an arm: DH rows in its [`Joint`]s, or a URDF chain.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Geometry {
    Dh,
    Chain(Chain),
}

/// A serial arm, validated on construction.
///
/// The full transform is `base · T_1 ⋯ T_n · tool` for DH rows, and
/// `O_1·M_1(q_1) ⋯ O_n·M_n(q_n)·tip` for a URDF chain (`O` a joint's origin, `M` its motion
/// about or along its axis). Arms of 1 to [`MAX_JOINTS`] joints load, run kinematics, learn
/// and follow; the built-in tasks are the PA10-6C's, carried over to other arms
/// ([`crate::TaskId`], "Other arms").
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmModel {
    name: String,
    base: Pose,
    tool: Pose,
    joints: Vec<Joint>,
    #[serde(skip)]
    geometry: Geometry,
}

/// The most joints an arm may have (the wire's joint slots).
pub const MAX_JOINTS: usize = 8;

/// The joint count the built-in tasks are designed for (the PA10-6C's), and of a memory that
/// does not say otherwise.
pub const TASK_JOINTS: usize = 6;

/// The shape of an arm TOML file, before validation.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    name: String,
    #[serde(default)]
    base: Pose,
    #[serde(default)]
    tool: Pose,
    joints: Vec<Joint>,
}

/// Why a set of joints, base and tool is not a valid arm.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidArmError {
    /// The arm has no joints.
    #[error("the arm has no joints")]
    NoJoints,
    /// The arm has more joints than [`MAX_JOINTS`].
    #[error("the arm has {found} joints; at most {MAX_JOINTS} are supported")]
    TooManyJoints {
        /// The joint count given.
        found: usize,
    },
    /// A number is NaN or infinite.
    #[error("{field} is not a finite number")]
    NonFinite {
        /// Which number, e.g. `joints[2].d_m` or `tool.rpy_deg`.
        field: String,
    },
    /// A joint's lower limit is not below its upper limit.
    #[error("joint {joint} ({name}): min_deg {min} is not below max_deg {max}")]
    LimitOrder {
        /// Index of the joint, from 0.
        joint: usize,
        /// Name of the joint.
        name: String,
        /// The lower limit given.
        min: f64,
        /// The upper limit given.
        max: f64,
    },
    /// A joint's speed limit is zero or negative.
    #[error("joint {joint} ({name}): max_speed_deg_s {speed} is not positive")]
    NonPositiveSpeed {
        /// Index of the joint, from 0.
        joint: usize,
        /// Name of the joint.
        name: String,
        /// The speed given.
        speed: f64,
    },
}

/// Why an arm file could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadArmError {
    /// The file could not be read.
    #[error("cannot read arm file {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text is not TOML of the expected shape (unknown or missing keys, wrong types).
    #[error("arm file is not valid")]
    Parse(#[from] toml::de::Error),
    /// The numbers do not describe a valid arm.
    #[error("arm file describes an invalid arm")]
    Invalid(#[from] InvalidArmError),
}

/// The arm could not be written as TOML.
#[derive(Debug, thiserror::Error)]
pub enum ArmToTomlError {
    /// The serialiser failed.
    #[error("cannot serialise the arm as TOML")]
    Toml(#[from] toml::ser::Error),
    /// The arm is a URDF chain, which has no DH rows to write.
    #[error("the arm {0} is a URDF chain, not DH rows; keep its URDF")]
    NotDh(String),
}

fn check_finite(field: impl FnOnce() -> String, values: &[f64]) -> Result<(), InvalidArmError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(InvalidArmError::NonFinite { field: field() })
    }
}

impl ArmModel {
    /// Builds an arm from its parts, checking every number.
    pub fn new(
        name: impl Into<String>,
        base: Pose,
        tool: Pose,
        joints: Vec<Joint>,
    ) -> Result<Self, InvalidArmError> {
        if joints.is_empty() {
            return Err(InvalidArmError::NoJoints);
        }
        if joints.len() > MAX_JOINTS {
            return Err(InvalidArmError::TooManyJoints {
                found: joints.len(),
            });
        }
        check_finite(|| "base.xyz_m".into(), &base.xyz_m)?;
        check_finite(|| "base.rpy_deg".into(), &base.rpy_deg)?;
        check_finite(|| "tool.xyz_m".into(), &tool.xyz_m)?;
        check_finite(|| "tool.rpy_deg".into(), &tool.rpy_deg)?;
        for (i, j) in joints.iter().enumerate() {
            let fields = [
                ("theta_offset_deg", j.theta_offset_deg),
                ("d_m", j.d_m),
                ("a_m", j.a_m),
                ("alpha_deg", j.alpha_deg),
                ("min_deg", j.min_deg),
                ("max_deg", j.max_deg),
                ("max_speed_deg_s", j.max_speed_deg_s),
            ];
            for (field, v) in fields {
                check_finite(|| format!("joints[{i}].{field}"), &[v])?;
            }
            if j.min_deg >= j.max_deg {
                return Err(InvalidArmError::LimitOrder {
                    joint: i,
                    name: j.name.clone(),
                    min: j.min_deg,
                    max: j.max_deg,
                });
            }
            if j.max_speed_deg_s <= 0.0 {
                return Err(InvalidArmError::NonPositiveSpeed {
                    joint: i,
                    name: j.name.clone(),
                    speed: j.max_speed_deg_s,
                });
            }
        }
        Ok(Self {
            name: name.into(),
            base,
            tool,
            joints,
            geometry: Geometry::Dh,
        })
    }

    /// An arm whose geometry is a URDF chain: `joints` give names, limits and speeds (DH
    /// numbers 0), `chain` one entry per joint. Built by [`ArmModel::from_urdf_str`].
    pub(crate) fn with_chain(
        name: impl Into<String>,
        joints: Vec<Joint>,
        chain: Chain,
    ) -> Result<Self, InvalidArmError> {
        let tool = Pose::from_isometry(&chain.tip);
        let mut arm = Self::new(name, Pose::IDENTITY, tool, joints)?;
        arm.geometry = Geometry::Chain(chain);
        Ok(arm)
    }

    /// The Mitsubishi PA10-6C (see the crate docs and `arms/pa10-6c.toml`).
    ///
    /// Link lengths 0.317 / 0.450 / 0.480 / 0.070 m, tool frame = DH frame 6 turned by
    /// Rz(+90°) so that at all joints zero the tool frame is aligned with the base frame and
    /// the flange sits at (0, 0, 1.317) m. Speed limits are a simulation choice (about 1 rad/s
    /// for S1/S2 and 2 rad/s for the rest); no reliable public figure exists.
    pub fn pa10_6c() -> Self {
        let j = |name: &str, off: f64, d: f64, a: f64, alpha: f64, lim: f64, speed: f64| Joint {
            name: name.into(),
            theta_offset_deg: off,
            d_m: d,
            a_m: a,
            alpha_deg: alpha,
            min_deg: -lim,
            max_deg: lim,
            max_speed_deg_s: speed,
        };
        Self {
            name: "Mitsubishi PA10-6C".into(),
            geometry: Geometry::Dh,
            base: Pose::IDENTITY,
            tool: Pose::new([0.0; 3], [0.0, 0.0, 90.0]),
            joints: vec![
                j("S1", 90.0, 0.317, 0.0, 90.0, 177.0, 57.0),
                j("S2", 90.0, 0.0, 0.450, 0.0, 91.0, 57.0),
                j("E1", 90.0, 0.0, 0.0, 90.0, 137.0, 114.0),
                j("E2", 0.0, 0.480, 0.0, -90.0, 255.0, 114.0),
                j("W1", 0.0, 0.0, 0.0, 90.0, 165.0, 114.0),
                j("W2", 0.0, 0.070, 0.0, 0.0, 255.0, 114.0),
            ],
        }
    }

    /// Parses and validates an arm from TOML text.
    ///
    /// Keys: `name`, optional `[base]` and `[tool]` tables (`xyz_m`, `rpy_deg`; identity when
    /// left out) and one `[[joints]]` table per joint with every field of [`Joint`]. Unknown
    /// keys are errors, so a misspelt key cannot silently default.
    pub fn from_toml_str(text: &str) -> Result<Self, LoadArmError> {
        let f: ArmFile = toml::from_str(text)?;
        Ok(Self::new(f.name, f.base, f.tool, f.joints)?)
    }

    /// Reads, parses and validates an arm TOML file.
    pub fn from_toml_file(path: impl AsRef<Path>) -> Result<Self, LoadArmError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| LoadArmError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The arm as TOML text that [`ArmModel::from_toml_str`] reads back to an equal model.
    /// A URDF arm has no DH rows and is refused.
    pub fn to_toml_string(&self) -> Result<String, ArmToTomlError> {
        if self.chain().is_some() {
            return Err(ArmToTomlError::NotDh(self.name.clone()));
        }
        Ok(toml::to_string_pretty(self)?)
    }

    /// The arm's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The transform from the world to the first joint's base frame.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// The transform from the last DH frame (URDF: the last moving joint's frame) to the
    /// tool frame (URDF: the tip link).
    pub fn tool(&self) -> &Pose {
        &self.tool
    }

    /// The URDF chain, for an arm loaded from URDF.
    pub fn chain(&self) -> Option<&Chain> {
        match &self.geometry {
            Geometry::Dh => None,
            Geometry::Chain(c) => Some(c),
        }
    }

    pub(crate) fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// How each joint moves (all revolute for DH rows).
    pub fn joint_kinds(&self) -> Vec<JointKind> {
        match &self.geometry {
            Geometry::Dh => vec![JointKind::Revolute; self.joints.len()],
            Geometry::Chain(c) => c.joints.iter().map(|j| j.kind).collect(),
        }
    }

    /// The joint names, from the base outwards.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The quantisation range `(min, max)` of each joint of a memory of this arm, in the
    /// joints' units: for a URDF arm each joint's limits, widened to whole units; `None` for
    /// DH arms, which keep the engine's default (±185°) so that the PA10-6C's memories and
    /// figures stay as they were. A joint's own range rather than one span for all keeps a
    /// sum-code address short (one bit per 0.1° of each joint's travel) and refuses a state
    /// outside the joint's limits as out of range.
    pub fn memory_joint_ranges(&self) -> Option<Vec<(f64, f64)>> {
        self.chain()?;
        Some(
            self.joints
                .iter()
                .map(|j| (j.min_deg.floor(), j.max_deg.ceil()))
                .collect(),
        )
    }

    /// Each joint's range a memory of this arm takes: [`ArmModel::memory_joint_ranges`], or
    /// the engine's default ±185° for a DH arm.
    pub(crate) fn memory_ranges_or_default(&self) -> Vec<(f64, f64)> {
        let default = crate::tasks::QUANTISATION_RANGE_DEG;
        self.memory_joint_ranges()
            .unwrap_or_else(|| vec![(-default, default); self.dof()])
    }

    /// Each joint's range where the arm may go and its memory can hold a state: its limits
    /// within [`ArmModel::memory_ranges_or_default`]. Where the two do not overlap (a DH
    /// joint entirely beyond ±185°), the limits: a state there is refused by the memory,
    /// with its own error, rather than moved.
    pub(crate) fn usable_ranges(&self) -> Vec<(f64, f64)> {
        self.joints
            .iter()
            .zip(self.memory_ranges_or_default())
            .map(|(j, (lo, hi))| {
                let (a, b) = (j.min_deg.max(lo), j.max_deg.min(hi));
                if a <= b {
                    (a, b)
                } else {
                    (j.min_deg, j.max_deg)
                }
            })
            .collect()
    }

    /// The joints, from the base outwards.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Whether every joint value lies within its limits (and the count matches).
    pub fn within_limits(&self, joints_deg: &[f64]) -> bool {
        self.used_joints(joints_deg).is_ok()
            && self
                .joints
                .iter()
                .zip(joints_deg)
                .all(|(j, &q)| q >= j.min_deg && q <= j.max_deg)
    }

    /// Clamps each joint value into its limits, in place (extra values are left alone).
    pub fn clamp_to_limits(&self, joints_deg: &mut [f64]) {
        for (j, q) in self.joints.iter().zip(joints_deg.iter_mut()) {
            *q = q.clamp(j.min_deg, j.max_deg);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PA10_TOML: &str = include_str!("../arms/pa10-6c.toml");

    #[test]
    fn shipped_file_matches_built_in() {
        let loaded = ArmModel::from_toml_str(PA10_TOML).unwrap();
        assert_eq!(loaded, ArmModel::pa10_6c());
    }

    #[test]
    fn toml_round_trip() {
        let arm = ArmModel::pa10_6c();
        let text = arm.to_toml_string().unwrap();
        assert_eq!(ArmModel::from_toml_str(&text).unwrap(), arm);
    }

    fn with_first_joint(edit: &str, replacement: &str) -> String {
        assert!(PA10_TOML.contains(edit), "{edit}");
        PA10_TOML.replacen(edit, replacement, 1)
    }

    #[test]
    fn rejects_unknown_keys() {
        let text = with_first_joint("d_m = 0.317", "d_m = 0.317\nlength = 3.0");
        assert!(matches!(
            ArmModel::from_toml_str(&text),
            Err(LoadArmError::Parse(_))
        ));
    }

    #[test]
    fn rejects_bad_limits_and_speeds() {
        let text = with_first_joint("min_deg = -177.0", "min_deg = 177.0");
        assert!(matches!(
            ArmModel::from_toml_str(&text),
            Err(LoadArmError::Invalid(InvalidArmError::LimitOrder {
                joint: 0,
                ..
            }))
        ));
        let text = with_first_joint("max_speed_deg_s = 57.0", "max_speed_deg_s = 0.0");
        assert!(matches!(
            ArmModel::from_toml_str(&text),
            Err(LoadArmError::Invalid(InvalidArmError::NonPositiveSpeed {
                joint: 0,
                ..
            }))
        ));
        let text = with_first_joint("d_m = 0.317", "d_m = nan");
        match ArmModel::from_toml_str(&text) {
            Err(LoadArmError::Invalid(InvalidArmError::NonFinite { field })) => {
                assert_eq!(field, "joints[0].d_m");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn rejects_empty_arm() {
        let text = "name = \"nothing\"\njoints = []\n";
        assert!(matches!(
            ArmModel::from_toml_str(text),
            Err(LoadArmError::Invalid(InvalidArmError::NoJoints))
        ));
    }

    #[test]
    fn missing_file_is_io_error() {
        let err = ArmModel::from_toml_file("/nonexistent/arm.toml").unwrap_err();
        assert!(matches!(err, LoadArmError::Io { .. }));
    }
}
