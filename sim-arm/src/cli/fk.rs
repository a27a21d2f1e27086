//! `sim-arm fk`: the tool pose of a joint vector as JSON.

use anyhow::Context as _;
use clap::Args;
use serde::Serialize;
use sim_arm::JointKind;

use super::{ArmArg, Failure, JointList, parse_joint_list, print_stdout};

#[derive(Debug, Args)]
pub(super) struct FkArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Joint values, comma-separated, one per joint of the arm: degrees (revolute) or
    /// millimetres (prismatic).
    #[arg(long, value_name = "A,B,C,D,E,F", value_parser = parse_joint_list, allow_hyphen_values = true)]
    joints_deg: JointList,
}

pub(super) fn fk(a: &FkArgs) -> Result<(), Failure> {
    let arm = a.arm.load()?;
    let q = &a.joints_deg.0;
    let pose = arm
        .fk(q)
        .with_context(|| format!("the arm {} has {} joints", arm.name(), arm.dof()))
        .map_err(Failure::Input)?;
    // Rounding noise of the transform chain (~1e-16 m) prints as 0.
    let snap = |v: f64| if v.abs() < 1e-12 { 0.0 } else { v };
    #[derive(Serialize)]
    struct FkJson<'a> {
        arm: &'a str,
        /// The joints' names (a URDF's joint names), from the base outwards.
        joint_names: Vec<&'a str>,
        /// Revolute (values in degrees) or prismatic (millimetres), per joint.
        joint_kinds: Vec<JointKind>,
        joints_deg: &'a [f64],
        xyz_m: [f64; 3],
        rpy_deg: [f64; 3],
        within_limits: bool,
    }
    let json = FkJson {
        arm: arm.name(),
        joint_names: arm.joint_names(),
        joint_kinds: arm.joint_kinds(),
        joints_deg: q,
        xyz_m: pose.xyz_m.map(snap),
        rpy_deg: pose.rpy_deg.map(snap),
        within_limits: arm.within_limits(q),
    };
    let text = serde_json::to_string_pretty(&json)
        .context("encoding the pose as JSON")
        .map_err(Failure::Runtime)?;
    print_stdout(&format!("{text}\n"))
}
