//! Tasks on arms other than the PA10-6C: which arms plan them natively, and how a PA10-6C
//! plan is carried over joint by joint.

use super::plan::Plan;
use crate::arm::{ArmModel, MAX_JOINTS, TASK_JOINTS};

/// Whether the tasks are planned on `arm` as designed: it has six joints and the PA10-6C's
/// forward kinematics (the built-in model, its URDF, or a copy with other limits or names),
/// checked at configurations spread over the joint space. The tasks' targets are places in
/// the PA10-6C's workspace, and its IK seeds are PA10-6C joint values; on another six-joint
/// arm they would be out of reach or reached in some other way.
pub fn has_pa10_kinematics(arm: &ArmModel) -> bool {
    const PROBES: [[f64; 6]; 4] = [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [30.0, -45.0, 100.0, 20.0, 60.0, -90.0],
        [-120.0, 70.0, -30.0, -150.0, -100.0, 170.0],
        [75.0, 15.0, 135.0, 90.0, 25.0, 40.0],
    ];
    let pa10 = ArmModel::pa10_6c();
    arm.dof() == TASK_JOINTS
        && PROBES
            .iter()
            .all(|q| match (arm.fk_isometry(q), pa10.fk_isometry(q)) {
                (Ok(a), Ok(b)) => {
                    (a.translation.vector - b.translation.vector).norm() < 1e-6
                        && a.rotation.angle_to(&b.rotation) < 1e-6
                }
                _ => false,
            })
}

/// Which PA10-6C joint each joint of an arm of `dof` joints follows when a task is carried
/// over (`None`: held still). The PA10-6C's joints are S1 (base turn), S2 (shoulder), E1
/// (elbow), E2 (forearm roll), W1 (wrist bend), W2 (flange roll). Fewer joints keep the ones
/// that move the most: one joint follows S2, two follow S2 and E1 (so the planar family is
/// drawn as on the PA10), three S1, S2 and E1, four add W1, five W2. Seven joints are taken
/// to be the shoulder–elbow–wrist layout of the Franka Panda and the KUKA iiwa: S1, S2, an
/// upper-arm roll held still, E1, E2, W1, W2; an eighth joint is held still too.
fn carried_joints(dof: usize) -> [Option<usize>; MAX_JOINTS] {
    let table: &[Option<usize>] = match dof {
        1 => &[Some(1)],
        2 => &[Some(1), Some(2)],
        3 => &[Some(0), Some(1), Some(2)],
        4 => &[Some(0), Some(1), Some(2), Some(4)],
        5 => &[Some(0), Some(1), Some(2), Some(4), Some(5)],
        6 => &[Some(0), Some(1), Some(2), Some(3), Some(4), Some(5)],
        _ => &[
            Some(0),
            Some(1),
            None,
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            None,
        ],
    };
    let mut out = [None; MAX_JOINTS];
    for (o, t) in out.iter_mut().zip(table).take(dof) {
        *o = *t;
    }
    out
}

/// A PA10-6C plan carried over to `arm`, joint by joint ([`carried_joints`]): each joint
/// goes through the same fraction of its own range (its limits, within what the memory
/// holds: ±185° for a DH arm) as the PA10-6C joint it follows does of the PA10-6C's, and a
/// joint that follows none holds the middle of its range. So the path
/// stays within the arm's limits and keeps its shape in joint space — its corners, its
/// crossings (D), its repeated loops (E) — while the Cartesian meaning of A–D (the table,
/// the bin, the drawing plane) is the PA10-6C's and does not carry over. Corners and time
/// law are kept.
pub(super) fn carry_over(pa10: &ArmModel, arm: &ArmModel, plan: Plan) -> Plan {
    let from = pa10.joints();
    let map = carried_joints(arm.dof());
    let to = arm.usable_ranges();
    let nodes = plan
        .nodes
        .iter()
        .map(|q| {
            let mut out = [0.0; MAX_JOINTS];
            for ((o, &(lo, hi)), source) in out.iter_mut().zip(&to).zip(map) {
                let fraction = source
                    .and_then(|i| Some((q.get(i)?, from.get(i)?)))
                    .map_or(0.5, |(v, p)| (v - p.min_deg) / (p.max_deg - p.min_deg));
                *o = lo + fraction * (hi - lo);
            }
            out
        })
        .collect();
    Plan { nodes, ..plan }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::tasks::plan::{plan_native, plan_task};
    use crate::tasks::{PlanarShape, QUANTISATION_RANGE_DEG, TaskId, TaskSpec};
    use crate::trajectory::six;
    use crate::variation::Variation;

    /// An arm of `dof` joints with asymmetric limits of different widths, so that a joint
    /// carried over from the PA10-6C is stretched and shifted.
    fn arm_of(dof: usize) -> ArmModel {
        arm_with(dof, |k| (-120.0 + 10.0 * k, 60.0 + 15.0 * k))
    }

    /// An arm of `dof` DH joints with the limits `limits(k)` of joint k.
    fn arm_with(dof: usize, limits: impl Fn(f64) -> (f64, f64)) -> ArmModel {
        let joints = (0..dof)
            .map(|k| {
                let x = k as f64;
                crate::arm::Joint {
                    name: format!("J{k}"),
                    theta_offset_deg: 0.0,
                    d_m: 0.0,
                    a_m: 0.2,
                    alpha_deg: if k.is_multiple_of(2) { 90.0 } else { 0.0 },
                    min_deg: limits(x).0,
                    max_deg: limits(x).1,
                    max_speed_deg_s: 90.0,
                }
            })
            .collect();
        ArmModel::new(
            format!("arm{dof}"),
            Pose::default(),
            Pose::default(),
            joints,
        )
        .unwrap()
    }

    #[test]
    fn a_carried_over_task_keeps_each_joints_fraction_of_its_range() {
        let pa10 = ArmModel::pa10_6c();
        for dof in 1..=MAX_JOINTS {
            let arm = arm_of(dof);
            let map = carried_joints(dof);
            for task in [TaskId::A, TaskId::E, TaskId::Planar(PlanarShape::N)] {
                let native = plan_native(&pa10, task).unwrap();
                let carried = plan_task(&arm, task).unwrap();
                assert_eq!(carried.nodes.len(), native.nodes.len());
                assert_eq!(carried.corners, native.corners);
                for (c, n) in carried.nodes.iter().zip(&native.nodes) {
                    for (j, joint) in arm.joints().iter().enumerate() {
                        let f = (c[j] - joint.min_deg) / (joint.max_deg - joint.min_deg);
                        let want = map[j].map_or(0.5, |i| {
                            let p = &pa10.joints()[i];
                            (n[i] - p.min_deg) / (p.max_deg - p.min_deg)
                        });
                        assert!((f - want).abs() < 1e-12, "{dof} joints, {task}, joint {j}");
                    }
                    assert!(c[dof..].iter().all(|&v| v == 0.0));
                }
            }
        }
    }

    #[test]
    fn a_task_carried_over_to_joints_wider_than_the_memory_stays_within_it() {
        // A DH arm with ±360° joints (a UR-style arm described in TOML): its memory keeps
        // the default ±185°, so the task is carried over into that part of the limits.
        for dof in [6, 7] {
            let arm = arm_with(dof, |_| (-360.0, 360.0));
            for task in TaskId::ALL.into_iter().chain(TaskId::planar_family()) {
                let take = TaskSpec::new(task).generate(&arm).unwrap();
                for s in &take.samples {
                    assert!(
                        s.joints_deg
                            .iter()
                            .all(|v| v.abs() <= QUANTISATION_RANGE_DEG),
                        "{task} on {dof} joints: {:?}",
                        s.joints_deg
                    );
                }
            }
            let start = crate::perturb::perturb_joints(&arm, &six([184.0; 6]), 5.0, 1).unwrap();
            assert!(
                start.iter().all(|v| v.abs() <= QUANTISATION_RANGE_DEG),
                "{start:?}"
            );
        }
    }

    #[test]
    fn every_task_records_on_arms_of_one_to_eight_joints() {
        let tasks = TaskId::ALL.into_iter().chain(TaskId::planar_family());
        for task in tasks {
            for dof in 1..=MAX_JOINTS {
                let arm = arm_of(dof);
                for spec in [
                    TaskSpec::new(task),
                    TaskSpec::new(task)
                        .with_rate_hz(100.0, 100.0)
                        .with_min_step_deg(0.0)
                        .with_variation(Variation::human(3)),
                ] {
                    let take = spec.generate(&arm).unwrap();
                    assert!(take.samples.len() >= 3, "{task} on {dof} joints");
                    for s in &take.samples {
                        assert!(arm.within_limits(&s.joints_deg), "{task} on {dof} joints");
                    }
                    // The carried-over path moves: its first and last states differ, or it
                    // is a closed loop (D) that travels.
                    let travel: f64 = take.joint_steps().iter().sum();
                    assert!(travel > 5.0, "{task} on {dof} joints: {travel}");
                }
            }
        }
    }

    #[test]
    fn the_pa10_plans_the_tasks_itself_another_six_joint_arm_carries_them_over() {
        // The PA10-6C's tasks on the PA10-6C are its own plans, not carried over; a
        // six-joint arm of another geometry gets them carried over.
        let pa10 = ArmModel::pa10_6c();
        assert!(has_pa10_kinematics(&pa10));
        for task in [TaskId::A, TaskId::E] {
            let native = plan_native(&pa10, task).unwrap();
            assert_eq!(plan_task(&pa10, task).unwrap().nodes, native.nodes);
        }
        let other = arm_of(6);
        assert!(!has_pa10_kinematics(&other));
        let carried = plan_task(&other, TaskId::A).unwrap();
        assert_eq!(
            carried.nodes,
            carry_over(&pa10, &other, plan_native(&pa10, TaskId::A).unwrap()).nodes
        );
    }
}
