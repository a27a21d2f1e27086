//! `TaskSpec::with_scale` / `--scale` (issue 22 item 2): a task's path scaled about its
//! goal keeps its timing, and the generalisation benchmark's figures divided by the
//! motion's extent do not depend on the scale.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sim_arm::dtw::{extent, normalised_dtw_per_point};
use sim_arm::prelude::*;
use sim_arm::{TaskError, Variation};

fn joints(t: &Trajectory) -> Vec<[f64; MAX_JOINTS]> {
    t.samples.iter().map(|s| s.joints_deg).collect()
}

/// Without noise a take at ×F is exactly the take at ×1 scaled about its last sample, at
/// the same instants; its extent is F times as large.
#[test]
fn a_scaled_take_is_the_take_scaled_about_its_goal_at_the_same_instants() {
    let arm = ArmModel::pa10_6c();
    for task in [TaskId::A, TaskId::C] {
        let base = TaskSpec::new(task)
            .with_noise_sigma_deg(0.0)
            .with_rate_hz(100.0, 100.0)
            .with_min_step_deg(0.0)
            .with_variation(Variation::new(4));
        let one = base.generate(&arm).unwrap();
        let goal = one.samples.last().unwrap().joints_deg;
        for f in [0.1, 0.2, 0.5] {
            let scaled = base.with_scale(f).generate(&arm).unwrap();
            assert_eq!(scaled.samples.len(), one.samples.len(), "{task} ×{f}");
            for (a, b) in one.samples.iter().zip(&scaled.samples) {
                assert_eq!(a.t_s, b.t_s);
                for ((&q, &g), &got) in a.joints_deg.iter().zip(&goal).zip(&b.joints_deg) {
                    let want = g + f * (q - g);
                    assert!((got - want).abs() < 1e-9, "{task} ×{f}");
                }
            }
            let ratio = extent(&joints(&scaled)) / extent(&joints(&one));
            assert!((ratio - f).abs() < 1e-9, "{task} ×{f}: {ratio}");
        }
    }
}

/// The normalised DTW of two noise-free takes is the same at every scale.
#[test]
fn the_normalised_dtw_does_not_depend_on_the_scale() {
    let arm = ArmModel::pa10_6c();
    let spec = TaskSpec::new(TaskId::B)
        .with_noise_sigma_deg(0.0)
        .with_rate_hz(200.0, 200.0)
        .with_min_step_deg(0.0);
    let at = |f: f64| {
        let d = spec.with_scale(f).generate_demos(&arm, 2).unwrap();
        normalised_dtw_per_point(&joints(&d[0]), &joints(&d[1])).unwrap()
    };
    let one = at(1.0);
    assert!(one > 0.0);
    for f in [0.1, 0.2, 0.5] {
        let s = at(f);
        assert!((s - one).abs() < 1e-6 * one, "×{f}: {s} vs ×1 {one}");
    }
}

#[test]
fn scales_outside_the_range_or_the_limits_are_refused() {
    let arm = ArmModel::pa10_6c();
    for f in [0.0, -1.0, 10.5, f64::NAN, f64::INFINITY] {
        assert!(
            matches!(
                TaskSpec::new(TaskId::C).with_scale(f).generate(&arm),
                Err(TaskError::InvalidScale { .. })
            ),
            "{f}"
        );
    }
    // Task A swings S1 from −95° to 0°: ×2 would take it to −190°, past its 177° limit.
    assert!(matches!(
        TaskSpec::new(TaskId::A).with_scale(2.0).generate(&arm),
        Err(TaskError::ScaledOutOfLimits { .. })
    ));
}
