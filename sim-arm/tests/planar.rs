//! The planar family (issue 22 item 4): nine shapes drawn in S2 and E1, each spanning
//! 10–30° per joint at scale 1, recorded through the same pipeline (variation, timing,
//! noise, scale) with the common goal.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sim_arm::prelude::*;
use sim_arm::{PlanarShape, Variation};

#[test]
fn every_planar_shape_spans_10_to_30_degrees_in_two_joints() {
    let arm = ArmModel::pa10_6c();
    for task in TaskId::planar_family() {
        let t = TaskSpec::new(task)
            .with_noise_sigma_deg(0.0)
            .with_rate_hz(100.0, 100.0)
            .with_min_step_deg(0.0)
            .generate(&arm)
            .unwrap();
        for j in 0..TASK_JOINTS {
            let (lo, hi) = t
                .samples
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), s| {
                    (l.min(s.joints_deg[j]), h.max(s.joints_deg[j]))
                });
            let range = hi - lo;
            if j == 1 || j == 2 {
                assert!(
                    (10.0..=30.0 + 1e-6).contains(&range),
                    "{task} joint {j}: {range}"
                );
            } else {
                assert!(range < 1e-9, "{task} joint {j} moves {range}");
            }
        }
        assert_eq!(task.to_string().parse::<TaskId>().unwrap(), task);
    }
    assert_eq!(
        TaskId::parse_list("A,planar").unwrap().len(),
        1 + PlanarShape::ALL.len()
    );
    assert_eq!(
        "planar:hook".parse::<TaskId>().unwrap(),
        TaskId::Planar(PlanarShape::Hook)
    );
}

#[test]
fn human_takes_of_a_planar_shape_share_its_goal_and_stay_in_limits() {
    let arm = ArmModel::pa10_6c();
    for task in TaskId::planar_family() {
        for scale in [0.2, 1.0] {
            let takes = TaskSpec::new(task)
                .with_rate_hz(1000.0, 1000.0)
                .with_min_step_deg(0.0)
                .with_noise_sigma_deg(0.0)
                .with_scale(scale)
                .with_variation(Variation::human(1))
                .generate_demos(&arm, 7)
                .unwrap();
            let goal = takes[0].samples.last().unwrap().joints_deg;
            for t in &takes {
                let end = t.samples.last().unwrap().joints_deg;
                assert!(joint_distance(&end, &goal) < 1e-9, "{task}");
                assert!(t.samples.iter().all(|s| arm.within_limits(&s.joints_deg)));
            }
        }
    }
}
