//! Arms from URDF: the serial chain between a base link and a tip link, read with `urdf-rs`
//! and composed with nalgebra.
//!
//! Revolute, continuous and prismatic joints move; fixed joints are folded into the next
//! joint's origin (or into the tip transform after the last moving joint). `mimic` joints
//! and floating, planar or spherical joints in the chain are refused: sim-arm's joints are
//! independent single-axis joints. Everything that does not shape the chain — visuals,
//! collisions, inertials, meshes, `<transmission>`, `<gazebo>`, unknown elements, links and
//! joints off the chain — is ignored. xacro is not processed: a file that still uses it is
//! refused with the command that expands it.
//!
//! Units: URDF gives radians and metres; the arm's joints are degrees (revolute, continuous)
//! and millimetres (prismatic), see [`crate::Joint`]. A continuous joint gets the limits
//! ±180° (one turn), which keeps it inside the memory's quantisation range.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::arm::{ArmModel, Chain, ChainJoint, InvalidArmError, Joint, JointKind, MAX_JOINTS};

/// Which end of the chain a link name was given for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkRole {
    /// `--base-link`.
    Base,
    /// `--tip-link`.
    Tip,
}

impl std::fmt::Display for LinkRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            LinkRole::Base => "base",
            LinkRole::Tip => "tip",
        })
    }
}

/// Why a URDF did not give an arm.
#[derive(Debug, thiserror::Error)]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read URDF file {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The text uses xacro macros, which sim-arm does not expand.
    #[error(
        "the URDF uses xacro (`<xacro:` found); sim-arm does not process xacro: expand it \
         first with `xacro robot.urdf.xacro > robot.urdf`"
    )]
    Xacro,
    /// The text is not URDF XML (`urdf-rs` refused it).
    #[error("not a valid URDF: {0}")]
    Parse(String),
    /// The URDF has no links.
    #[error("the URDF has no links")]
    NoLinks,
    /// More than one link is no joint's child, so the root is ambiguous.
    #[error("the URDF has several root links ({0}); give --base-link")]
    SeveralRoots(String),
    /// A link is the child of more than one joint (the URDF is not a tree).
    #[error("link {link} is the child of several joints; a URDF must be a tree")]
    SeveralParents {
        /// The link.
        link: String,
    },
    /// A link name given for the base or the tip is not in the URDF.
    #[error("the {role} link {link} is not in the URDF")]
    UnknownLink {
        /// Which end.
        role: LinkRole,
        /// The name given.
        link: String,
    },
    /// The tip link does not lie below the base link.
    #[error("the tip link {tip} does not lie below the base link {base}")]
    TipNotBelowBase {
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
    },
    /// The chain between base and tip has no revolute, continuous or prismatic joint.
    #[error("the chain from {base} to {tip} has no moving joint; give another --tip-link")]
    NoMovingJoints {
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
    },
    /// The chain has more moving joints than an arm may have.
    #[error("the chain from {base} to {tip} has {found} moving joints; at most {MAX_JOINTS}")]
    TooManyJoints {
        /// The base link.
        base: String,
        /// The tip link.
        tip: String,
        /// Its moving joints.
        found: usize,
    },
    /// A joint in the chain copies another joint's motion (`<mimic>`).
    #[error(
        "joint {joint} mimics joint {of}; mimic joints are not supported (the arm's joints \
         move independently)"
    )]
    Mimic {
        /// The mimic joint.
        joint: String,
        /// The joint it follows.
        of: String,
    },
    /// A joint in the chain is of a kind sim-arm does not model.
    #[error(
        "joint {joint} is {kind}; only revolute, continuous, prismatic and fixed joints are \
         supported in the chain"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its URDF type: floating, planar, spherical, …
        kind: &'static str,
    },
    /// A moving joint's axis has length zero.
    #[error("joint {joint}: the axis has length zero")]
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A number of a joint in the chain is NaN or infinite.
    #[error("joint {joint}: {field} is not a finite number")]
    NonFinite {
        /// The joint.
        joint: String,
        /// Which number: origin xyz, origin rpy, axis, limit.
        field: &'static str,
    },
    /// A revolute or prismatic joint's `limit lower` is not below `upper` (or the `<limit>`
    /// element is missing, which reads as 0 and 0).
    #[error("joint {joint}: limit lower {lower} is not below upper {upper}")]
    Limits {
        /// The joint.
        joint: String,
        /// `lower` as given (radians or metres).
        lower: f64,
        /// `upper` as given.
        upper: f64,
    },
    /// A moving joint has no positive `limit velocity`, which sim-arm plans its speeds by.
    #[error("joint {joint}: limit velocity {velocity} is not positive (sim-arm plans with it)")]
    Velocity {
        /// The joint.
        joint: String,
        /// `velocity` as given (rad/s or m/s; 0 when missing).
        velocity: f64,
    },
    /// The joints read do not make a valid arm.
    #[error("the URDF chain is not a valid arm")]
    Invalid(#[from] InvalidArmError),
}

/// Which chain of a URDF to take: `None` picks the default end.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ChainEnds {
    /// The base link [default: the root link].
    pub base: Option<String>,
    /// The tip link [default: the end of the serial chain from the base: the first link
    /// with several children (a hand with fingers) or none].
    pub tip: Option<String>,
}

fn rpy_isometry(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    // URDF rpy: R = Rz(yaw)·Ry(pitch)·Rx(roll), fixed axes; nalgebra's Euler angles are the
    // same convention.
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    )
}

fn finite(joint: &str, field: &'static str, v: &[f64]) -> Result<(), UrdfError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(UrdfError::NonFinite {
            joint: joint.to_owned(),
            field,
        })
    }
}

fn link_exists(robot: &urdf_rs::Robot, role: LinkRole, link: &str) -> Result<(), UrdfError> {
    if robot.links.iter().any(|l| l.name == link) {
        Ok(())
    } else {
        Err(UrdfError::UnknownLink {
            role,
            link: link.to_owned(),
        })
    }
}

/// The root link: the one link that is no joint's child.
fn root_link(
    robot: &urdf_rs::Robot,
    parent_of: &HashMap<&str, usize>,
) -> Result<String, UrdfError> {
    let roots: Vec<&str> = robot
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|l| !parent_of.contains_key(l))
        .collect();
    match roots.as_slice() {
        [] => Err(UrdfError::NoLinks),
        [one] => Ok((*one).to_owned()),
        many => Err(UrdfError::SeveralRoots(many.join(", "))),
    }
}

/// From `base`, the unbranched chain's end: follow the only child joint while there is one.
fn default_tip(robot: &urdf_rs::Robot, base: &str) -> String {
    let mut link = base;
    // A tree has no cycles, but a malformed file might: stop after as many steps as joints.
    for _ in 0..=robot.joints.len() {
        let mut children = robot.joints.iter().filter(|j| j.parent.link == link);
        match (children.next(), children.next()) {
            (Some(only), None) => link = &only.child.link,
            _ => break,
        }
    }
    link.to_owned()
}

fn kind_name(t: &urdf_rs::JointType) -> &'static str {
    match t {
        urdf_rs::JointType::Revolute => "revolute",
        urdf_rs::JointType::Continuous => "continuous",
        urdf_rs::JointType::Prismatic => "prismatic",
        urdf_rs::JointType::Fixed => "fixed",
        urdf_rs::JointType::Floating => "floating",
        urdf_rs::JointType::Planar => "planar",
        urdf_rs::JointType::Spherical => "spherical",
    }
}

/// One moving URDF joint as the arm's joint (names, limits, speed in the arm's units).
fn arm_joint(j: &urdf_rs::Joint, kind: JointKind, continuous: bool) -> Result<Joint, UrdfError> {
    let l = &j.limit;
    // A continuous joint's lower and upper mean nothing (URDF 1.2 leaves them infinite).
    if continuous {
        finite(&j.name, "limit velocity", &[l.velocity])?;
    } else {
        finite(&j.name, "limit", &[l.lower, l.upper, l.velocity])?;
    }
    if !continuous && l.lower >= l.upper {
        return Err(UrdfError::Limits {
            joint: j.name.clone(),
            lower: l.lower,
            upper: l.upper,
        });
    }
    if l.velocity <= 0.0 {
        return Err(UrdfError::Velocity {
            joint: j.name.clone(),
            velocity: l.velocity,
        });
    }
    let unit = |v: f64| match kind {
        JointKind::Revolute => v.to_degrees(),
        JointKind::Prismatic => v * 1000.0,
    };
    // Radians written from whole degrees come back a few ulp off (4.4505895925855405 rad
    // is 255.00000000000003°); rounding to 1e-9 gives the degrees meant, so that the limits
    // and the memory's range derived from them agree exactly.
    let round = |v: f64| (v * 1e9).round() / 1e9;
    let (min, max) = if continuous {
        (-180.0, 180.0)
    } else {
        (round(unit(l.lower)), round(unit(l.upper)))
    };
    Ok(Joint {
        name: j.name.clone(),
        theta_offset_deg: 0.0,
        d_m: 0.0,
        a_m: 0.0,
        alpha_deg: 0.0,
        min_deg: min,
        max_deg: max,
        max_speed_deg_s: unit(l.velocity),
    })
}

impl ArmModel {
    /// The arm of a URDF text: the chain between `ends` (see [`ChainEnds`]).
    pub fn from_urdf_str(text: &str, ends: &ChainEnds) -> Result<Self, UrdfError> {
        if text.contains("<xacro:") {
            return Err(UrdfError::Xacro);
        }
        let robot = urdf_rs::read_from_string(text).map_err(|e| UrdfError::Parse(e.to_string()))?;
        if robot.links.is_empty() {
            return Err(UrdfError::NoLinks);
        }
        let mut parent_of: HashMap<&str, usize> = HashMap::new();
        for (i, j) in robot.joints.iter().enumerate() {
            if parent_of.insert(j.child.link.as_str(), i).is_some() {
                return Err(UrdfError::SeveralParents {
                    link: j.child.link.clone(),
                });
            }
        }
        let base = match &ends.base {
            Some(b) => {
                link_exists(&robot, LinkRole::Base, b)?;
                b.clone()
            }
            None => root_link(&robot, &parent_of)?,
        };
        let tip = match &ends.tip {
            Some(t) => {
                link_exists(&robot, LinkRole::Tip, t)?;
                t.clone()
            }
            None => default_tip(&robot, &base),
        };

        // The joints from the tip up to the base, then turned round.
        let mut path = Vec::new();
        let mut link = tip.as_str();
        while link != base {
            let Some(&i) = parent_of.get(link) else {
                return Err(UrdfError::TipNotBelowBase { base, tip });
            };
            if path.len() > robot.joints.len() {
                return Err(UrdfError::TipNotBelowBase { base, tip });
            }
            path.push(&robot.joints[i]);
            link = &robot.joints[i].parent.link;
        }
        path.reverse();

        let mut joints = Vec::new();
        let mut chain = Vec::new();
        // The fixed transforms since the last moving joint.
        let mut pending = Isometry3::identity();
        for j in path {
            finite(&j.name, "origin xyz", &*j.origin.xyz)?;
            finite(&j.name, "origin rpy", &*j.origin.rpy)?;
            let origin = pending * rpy_isometry(*j.origin.xyz, *j.origin.rpy);
            let (kind, continuous) = match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    pending = origin;
                    continue;
                }
                urdf_rs::JointType::Revolute => (JointKind::Revolute, false),
                urdf_rs::JointType::Continuous => (JointKind::Revolute, true),
                urdf_rs::JointType::Prismatic => (JointKind::Prismatic, false),
                ref other => {
                    return Err(UrdfError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: kind_name(other),
                    });
                }
            };
            if let Some(m) = &j.mimic {
                return Err(UrdfError::Mimic {
                    joint: j.name.clone(),
                    of: m.joint.clone(),
                });
            }
            finite(&j.name, "axis", &*j.axis.xyz)?;
            let axis = Vector3::from(*j.axis.xyz);
            let Some(axis) = Unit::try_new(axis, 1e-12) else {
                return Err(UrdfError::ZeroAxis {
                    joint: j.name.clone(),
                });
            };
            joints.push(arm_joint(j, kind, continuous)?);
            chain.push(ChainJoint { origin, axis, kind });
            pending = Isometry3::identity();
        }
        if chain.is_empty() {
            return Err(UrdfError::NoMovingJoints { base, tip });
        }
        if chain.len() > MAX_JOINTS {
            return Err(UrdfError::TooManyJoints {
                base,
                tip,
                found: chain.len(),
            });
        }
        let chain = Chain {
            joints: chain,
            tip: pending,
            links: (base, tip),
        };
        Ok(Self::with_chain(robot.name, joints, chain)?)
    }

    /// Reads a URDF file and takes the chain between `ends`.
    pub fn from_urdf_file(path: impl AsRef<Path>, ends: &ChainEnds) -> Result<Self, UrdfError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_urdf_str(&text, ends)
    }
}
