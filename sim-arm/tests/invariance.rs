//! Scale invariance in closed loop at the memory's defaults (issue 22 item 2): the same
//! human demonstrations scaled ×0.1 to ×2 about their goal are followed equally well once
//! path errors are divided by the motion's extent.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::Mode;
use sim_arm::Variation;
use sim_arm::eval::{InProcessFactory, MemorySpec};
use sim_arm::generalise::{GeneralisePlan, GeneraliseRun, Method, grid_mean, run_generalise};
use sim_arm::prelude::*;

const SCALES: [f64; 5] = [0.1, 0.2, 0.5, 1.0, 2.0];

/// Leave-one-out over 7 human takes of `task` at 100 Hz, scaled by `f`, the sensor noise
/// scaled with it (0.02° at ×1): the recordings are the ×1 recordings scaled, so any
/// difference in the normalised figures is the memory's.
fn runs(task: TaskId, mode: Mode, f: f64) -> Vec<GeneraliseRun> {
    let plan = GeneralisePlan {
        tasks: vec![task],
        modes: vec![mode],
        demos: 7,
        recording: TaskSpec::new(task)
            .with_rate_hz(100.0, 100.0)
            .with_min_step_deg(0.0)
            .with_noise_sigma_deg(TaskSpec::DEFAULT_NOISE_SIGMA_DEG * f)
            .with_variation(Variation::human(0))
            .with_scale(f),
        memory: MemorySpec::defaults(mode),
    };
    run_generalise(
        &mut InProcessFactory,
        &ArmModel::pa10_6c(),
        &plan,
        |_, _| {},
    )
    .unwrap()
}

/// Every mode at its derived defaults, a hook and an N (two cusps): at every scale from
/// ×0.1 to ×2 every held-out goal is reached without a jump, and the mean normalised DTW is
/// within 15 % of the ×1 figure.
fn follows_alike_at_every_scale(mode: Mode) {
    use sim_arm::PlanarShape::{Hook, N};
    for task in [TaskId::Planar(Hook), TaskId::Planar(N)] {
        let by_scale: Vec<(f64, Vec<GeneraliseRun>)> =
            SCALES.iter().map(|&f| (f, runs(task, mode, f))).collect();
        let at = |f: f64| {
            let (_, r) = by_scale.iter().find(|(s, _)| *s == f).unwrap();
            grid_mean(r, Method::Memory(mode)).unwrap()
        };
        let one = at(1.0);
        for (f, r) in &by_scale {
            let m = at(*f);
            println!(
                "{mode:?} {task} ×{f}: {:.3} % (×1 {:.3} %)",
                100.0 * m,
                100.0 * one
            );
            for x in r.iter().filter(|x| x.method == Method::Memory(mode)) {
                assert_eq!(x.reached_end, Some(true), "{mode:?} {task} ×{f}: {x:?}");
                assert_eq!(x.jumps, Some(0), "{mode:?} {task} ×{f}: {x:?}");
            }
            assert!(
                (m - one).abs() <= 0.15 * one,
                "{mode:?} {task} ×{f}: {:.3} % against {:.3} % at ×1",
                100.0 * m,
                100.0 * one
            );
        }
    }
}

#[test]
fn arithmetic_follows_a_motion_scaled_tenfold_smaller_or_twice_larger_alike() {
    follows_alike_at_every_scale(Mode::Arithmetic);
}

#[test]
fn binary_follows_a_motion_scaled_tenfold_smaller_or_twice_larger_alike() {
    follows_alike_at_every_scale(Mode::Binary);
}

#[test]
fn sum_code_follows_a_motion_scaled_tenfold_smaller_or_twice_larger_alike() {
    follows_alike_at_every_scale(Mode::SumCode);
}
