//! The relative, human-like variation (`Variation::human`, issue 22 item 3): takes that
//! differ by fractions of the motion, converge onto one goal, last ×0.5–×2 the nominal
//! duration and start and end every stroke at rest.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sim_arm::Variation;
use sim_arm::dtw::extent;
use sim_arm::prelude::*;

fn joints(t: &Trajectory) -> Vec<[f64; MAX_JOINTS]> {
    t.samples.iter().map(|s| s.joints_deg).collect()
}

#[test]
fn human_takes_differ_by_fractions_of_the_motion_and_share_the_goal() {
    let arm = ArmModel::pa10_6c();
    for task in [TaskId::A, TaskId::B, TaskId::C] {
        for scale in [0.2, 1.0] {
            let spec = TaskSpec::new(task)
                .with_noise_sigma_deg(0.0)
                .with_rate_hz(100.0, 100.0)
                .with_min_step_deg(0.0)
                .with_scale(scale)
                .with_variation(Variation::human(5));
            let plain = TaskSpec::new(task)
                .with_noise_sigma_deg(0.0)
                .with_rate_hz(100.0, 100.0)
                .with_min_step_deg(0.0)
                .with_scale(scale)
                .generate(&arm)
                .unwrap();
            let e = extent(&joints(&plain));
            let goal = plain.samples.last().unwrap().joints_deg;
            let start = plain.samples[0].joints_deg;
            let takes = spec.generate_demos(&arm, 7).unwrap();
            let mut durations = Vec::new();
            let mut offsets = Vec::new();
            for t in &takes {
                let s = &t.samples;
                offsets.push(joint_distance(&s[0].joints_deg, &start) / e);
                let end = s.last().unwrap();
                assert!(joint_distance(&end.joints_deg, &goal) < 1e-6 * e, "{task}");
                durations.push(end.t_s);
                for q in s {
                    assert!(arm.within_limits(&q.joints_deg), "{task} ×{scale}");
                }
                // At rest at both ends (minimum-jerk strokes): the first and last steps
                // are tiny against the median step.
                let mut steps: Vec<f64> = s
                    .windows(2)
                    .map(|w| joint_distance(&w[0].joints_deg, &w[1].joints_deg))
                    .collect();
                let (first, last) = (steps[0], steps[steps.len() - 1]);
                steps.sort_by(f64::total_cmp);
                let median = steps[steps.len() / 2];
                assert!(first < 0.05 * median && last < 0.05 * median, "{task}");
            }
            assert!(
                offsets.iter().all(|&o| o <= 0.25 + 1e-9),
                "{task}: {offsets:?}"
            );
            assert!(offsets.iter().any(|&o| o > 0.05), "{task}: {offsets:?}");
            let lo = durations.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = durations.iter().copied().fold(0.0, f64::max);
            assert!(hi > 1.5 * lo, "{task}: durations {durations:?}");
        }
    }
}

/// A scaled take lasts as long as the unscaled one: duration does not follow the size.
#[test]
fn human_takes_keep_their_duration_at_any_scale() {
    let arm = ArmModel::pa10_6c();
    let spec = TaskSpec::new(TaskId::C)
        .with_rate_hz(1000.0, 1000.0)
        .with_min_step_deg(0.0)
        .with_variation(Variation::human(2));
    let a = spec.generate(&arm).unwrap();
    let b = spec.with_scale(0.2).generate(&arm).unwrap();
    assert_eq!(a.samples.len(), b.samples.len());
    assert!(a.samples.len() > 3000, "{}", a.samples.len());
}
