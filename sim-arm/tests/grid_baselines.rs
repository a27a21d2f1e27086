//! The grid's baselines are scale-invariant (issue 22 item 6): on one planar shape logged
//! at 1000 Hz, the decaying replay's and the arc-aligned mean's normalised DTW at ×0.2 and
//! ×1 agree — exactly without sensor noise, within a tolerance with the default noise.
//! Memory modes are not run here: `tests/grid_margins.rs` holds them to these baselines.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::Mode;
use sim_arm::PlanarShape;
use sim_arm::Variation;
use sim_arm::eval::{InProcessFactory, MemorySpec};
use sim_arm::generalise::{GeneralisePlan, Method, grid_mean, run_generalise};
use sim_arm::prelude::*;

/// (decaying replay, decaying arc mean, mean extent of the held-out takes).
fn baselines(scale: f64, noise: f64) -> (f64, f64, f64) {
    let plan = GeneralisePlan {
        tasks: vec![TaskId::Planar(PlanarShape::N)],
        modes: Vec::new(),
        demos: 5,
        recording: TaskSpec::new(TaskId::A)
            .with_rate_hz(1000.0, 1000.0)
            .with_min_step_deg(0.0)
            .with_noise_sigma_deg(noise)
            .with_variation(Variation::human(0))
            .with_scale(scale),
        memory: MemorySpec::new(Mode::SumCode, 10.0),
    };
    let runs = run_generalise(
        &mut InProcessFactory,
        &ArmModel::pa10_6c(),
        &plan,
        |_, _| {},
    )
    .unwrap();
    let extent = runs.iter().map(|r| r.extent_deg).sum::<f64>() / runs.len() as f64;
    (
        grid_mean(&runs, Method::DecayingReplay).unwrap(),
        grid_mean(&runs, Method::DecayingArcMean).unwrap(),
        extent,
    )
}

#[test]
fn the_baselines_normalised_dtw_does_not_depend_on_the_scale() {
    // Without noise the takes at ×0.2 are the takes at ×1 scaled about the goal, and every
    // threshold is a fraction of the extent: the same figures up to rounding.
    let (r1, a1, _) = baselines(1.0, 0.0);
    let (r02, a02, _) = baselines(0.2, 0.0);
    println!("noise-free: replay {r1} / {r02}, arc mean {a1} / {a02}");
    assert!((r1 - r02).abs() <= 1e-6 * r1, "replay {r1} vs {r02}");
    assert!((a1 - a02).abs() <= 1e-6 * a1, "arc mean {a1} vs {a02}");

    // With the default sensor noise (σ = 0.02° per joint, absolute) exact invariance
    // breaks: at ×0.2 the N spans about 6.3° of extent, the noise is a larger part of it,
    // and the thinning spacing is set by the noise (its floor), not by the extent. The bound: for a fixed alignment, noise moves each DTW term
    // by at most the two aligned points' noise displacements, about 2.35σ each on average
    // (the mean norm of 6-D Gaussian noise), so a score in degrees moves by at most about
    // 4.7σ, and its normalised figure by 4.7σ / extent at either scale.
    let sigma = TaskSpec::DEFAULT_NOISE_SIGMA_DEG;
    let (r1, a1, e1) = baselines(1.0, sigma);
    let (r02, a02, e02) = baselines(0.2, sigma);
    let bound = 4.7 * sigma * (1.0 / e02 + 1.0 / e1);
    println!("noisy: replay {r1} / {r02}, arc mean {a1} / {a02}, bound {bound}");
    assert!(
        (r1 - r02).abs() <= bound,
        "replay {r1} vs {r02} (bound {bound})"
    );
    assert!(
        (a1 - a02).abs() <= bound,
        "arc mean {a1} vs {a02} (bound {bound})"
    );
}
