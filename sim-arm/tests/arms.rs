//! The shipped arm files.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sim_arm::prelude::*;

fn arms_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("arms")
}

#[test]
fn pa10_file_equals_built_in() {
    let arm = ArmModel::from_toml_file(arms_dir().join("pa10-6c.toml")).unwrap();
    assert_eq!(arm, ArmModel::pa10_6c());
}

#[test]
fn other_joint_counts_load_and_run_kinematics() {
    let arm = ArmModel::from_toml_file(arms_dir().join("planar-3r.toml")).unwrap();
    assert_eq!(arm.dof(), 3);
    let p = arm.fk(&[0.0, 0.0, 0.0]).unwrap();
    assert!((p.xyz_m[0] - 0.8).abs() < 1e-12);
    let p = arm.fk(&[90.0, 0.0, 0.0]).unwrap();
    assert!((p.xyz_m[1] - 0.8).abs() < 1e-12 && (p.rpy_deg[2] - 90.0).abs() < 1e-9);
    assert_eq!(arm.jacobian(&[10.0, 20.0, 30.0]).unwrap().ncols(), 3);
    // The tasks are carried over to its three joints (S1, S2, E1), within their limits.
    let take = TaskSpec::new(TaskId::A).generate(&arm).unwrap();
    assert!(take.samples.len() > 20);
    assert!(
        take.samples
            .iter()
            .all(|s| arm.within_limits(&s.joints_deg))
    );
    assert!(
        take.samples
            .iter()
            .all(|s| s.joints_deg[3..].iter().all(|&v| v == 0.0))
    );
    assert!(!sim_arm::has_pa10_kinematics(&arm));
    // A three-joint start moves by exactly the offset, in its three joints only.
    let start = sim_arm::joint_slots(&[10.0, 20.0, 30.0]);
    let moved = sim_arm::perturb_joints(&arm, &start, 1.0, 0).unwrap();
    assert!((sim_arm::joint_distance(&moved, &start) - 1.0).abs() < 1e-9);
    assert!(moved[3..].iter().all(|&v| v == 0.0), "{moved:?}");
}

#[test]
fn every_shipped_file_loads() {
    for entry in std::fs::read_dir(arms_dir()).unwrap() {
        let path = entry.unwrap().path();
        ArmModel::from_toml_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}
