//! Shared helpers of the engine's integration tests.
#![allow(dead_code, unreachable_pub, clippy::expect_used)]

use sdm_service::engine::follow::{FollowOptions, FollowReport, follow, nearest_index};
use sdm_service::engine::{MAX_JOINTS, Memory, Prediction, State, joint_distance};

/// A smooth, non-self-intersecting 6-joint path of `n` samples (about 1° per sample).
pub fn trajectory(seq_id: u32, n: usize) -> Vec<State> {
    (0..n)
        .map(|i| {
            let t = i as f64 / (n - 1) as f64;
            let tau = std::f64::consts::TAU;
            let joints = [
                -60.0 + 120.0 * t,
                20.0 + 30.0 * (std::f64::consts::PI * t).sin(),
                60.0 + 40.0 * t * t,
                25.0 * (tau * t).sin(),
                45.0 - 30.0 * t,
                90.0 * t - 20.0,
            ];
            let pose = [
                0.3 + 0.2 * t,
                -0.5 + 0.3 * t,
                0.4 + 0.1 * (tau * t).sin(),
                170.0 * t - 85.0,
                10.0 * (tau * t).cos(),
                -30.0 + 60.0 * t,
            ];
            State::new(seq_id, i as u32, joints, pose)
        })
        .collect()
}

/// Streams a demonstration into the memory.
pub fn learn(memory: &mut Memory, demo: &[State]) {
    for s in demo {
        memory
            .observe(s)
            .expect("a valid demonstration is accepted");
    }
}

/// Follows the demonstration in closed loop from `start`.
pub fn run(
    memory: &mut Memory,
    demo: &[State],
    start: &[f64; MAX_JOINTS],
) -> FollowReport<Prediction> {
    follow(demo, start, FollowOptions::for_demo(demo.len()), |q| {
        memory.predict(q).map(|p| (p.state, p))
    })
    .expect("valid queries are answered")
}

/// `joints` moved by `degrees` along a fixed diagonal direction.
pub fn offset<const N: usize>(joints: &[f64; N], degrees: f64) -> [f64; N] {
    let dir = [1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 0.0, 0.0];
    let norm = (6.0f64).sqrt();
    std::array::from_fn(|k| joints[k] + degrees * dir[k] / norm)
}

/// Distance from `joints` to the nearest demonstrated sample.
pub fn distance_to_path(demo: &[State], joints: &[f64; MAX_JOINTS]) -> f64 {
    let i = nearest_index(demo, joints).expect("non-empty demo") as usize;
    joint_distance(&demo[i].joints, joints)
}

/// Joint values as a state's slots, zero past them.
pub fn slots_of(q: &[f64]) -> [f64; MAX_JOINTS] {
    let mut out = [0.0; MAX_JOINTS];
    out[..q.len()].copy_from_slice(q);
    out
}
