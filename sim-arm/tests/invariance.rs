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
fn runs(task: TaskId, f: f64) -> Vec<GeneraliseRun> {
    let plan = GeneralisePlan {
        tasks: vec![task],
        modes: vec![Mode::Arithmetic],
        demos: 7,
        recording: TaskSpec::new(task)
            .with_rate_hz(100.0, 100.0)
            .with_min_step_deg(0.0)
            .with_noise_sigma_deg(TaskSpec::DEFAULT_NOISE_SIGMA_DEG * f)
            .with_variation(Variation::human(0))
            .with_scale(f),
        memory: MemorySpec::defaults(Mode::Arithmetic),
    };
    run_generalise(
        &mut InProcessFactory,
        &ArmModel::pa10_6c(),
        &plan,
        |_, _| {},
    )
    .unwrap()
}

/// Arithmetic at its derived defaults, a hook and an N (two cusps): at every scale from
/// ×0.1 to ×2 every held-out goal is reached without a jump, and the mean normalised DTW is
/// within 15 % of the ×1 figure.
///
/// The quantised modes are not scale invariant, and no test claims it: their resolution
/// (0.1°) is fixed when the memory is created, and their derived step has a floor of a few
/// levels (`scale::SUM_CODE_MIN_STEP_LEVELS`), so a motion of 2–3° is 20–30 levels and a
/// handful of steps. Measured on the hook (this test's recordings, BENCHMARKS.md):
/// binary 9.4 / 2.9 / 1.8 / 1.5 / 1.4 % at ×0.1 / 0.2 / 0.5 / 1 / 2, sum-code 3.9 / 2.3 /
/// 1.7 / 1.4 / 1.5 %.
#[test]
fn arithmetic_follows_a_motion_scaled_tenfold_smaller_or_twice_larger_alike() {
    use sim_arm::PlanarShape::{Hook, N};
    for task in [TaskId::Planar(Hook), TaskId::Planar(N)] {
        let by_scale: Vec<(f64, Vec<GeneraliseRun>)> =
            SCALES.iter().map(|&f| (f, runs(task, f))).collect();
        let mode = Mode::Arithmetic;
        let at = |f: f64| {
            let (_, r) = by_scale.iter().find(|(s, _)| *s == f).unwrap();
            grid_mean(r, Method::Memory(mode)).unwrap()
        };
        let one = at(1.0);
        for (f, r) in &by_scale {
            let m = at(*f);
            println!("{task} ×{f}: {:.3} % (×1 {:.3} %)", 100.0 * m, 100.0 * one);
            for x in r.iter().filter(|x| x.method == Method::Memory(mode)) {
                assert_eq!(x.reached_end, Some(true), "{task} ×{f}: {x:?}");
                assert_eq!(x.jumps, Some(0), "{task} ×{f}: {x:?}");
            }
            assert!(
                (m - one).abs() <= 0.15 * one,
                "{task} ×{f}: {:.3} % against {:.3} % at ×1",
                100.0 * m,
                100.0 * one
            );
        }
    }
}
