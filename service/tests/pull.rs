//! A start far from every take (LAYOUT.md "Jumps"): the read with a gain pulls the arm
//! towards the takes, and a pull longer than the jump limit is capped at the limit without
//! being a jump; a take whose own step exceeds the limit still is one.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::{JumpPolicy, Memory, MemoryConfig, Mode, State};

/// One take up j1 from 0° to 20° in steps of `step`, the jump limit `limit` (degrees).
fn memory(step: f64, limit: f64) -> Memory {
    let config = MemoryConfig::builder(Mode::Arithmetic)
        .radius(2.0)
        .min_step(0.0)
        .max_step(Some(limit))
        .jump(JumpPolicy::Flag)
        .build()
        .unwrap();
    let mut m = Memory::new(config).unwrap();
    let n = (20.0 / step) as u32;
    for i in 0..=n {
        let q = [f64::from(i) * step, 0.0, 90.0, 0.0, 45.0, 0.0];
        m.observe(&State::new(1, i, q, [0.0; 6])).unwrap();
    }
    m.end_sequence(1);
    m
}

#[test]
fn a_pull_towards_a_far_take_is_capped_at_the_limit_and_no_jump() {
    let mut m = memory(1.0, 3.0);
    // 30° beside the take: the read keeps κ = 0.8 of the offset, a pull of 6°.
    let far = [10.0, 30.0, 90.0, 0.0, 45.0, 0.0];
    let p = m.predict(&far).unwrap();
    assert!(p.jump.is_none(), "{:?}", p.jump);
    let s = p.state.unwrap();
    let step = m.step_distance(&sdm_service::engine::slots(far), &s.joints);
    assert!((step - 3.0).abs() < 1e-9, "capped at the limit: {step}");
    assert!(s.joints[1] < far[1], "towards the take: {:?}", s.joints);
}

#[test]
fn a_take_whose_own_step_exceeds_the_limit_is_still_a_jump() {
    // Steps of 4° against a limit of 3°: on the take itself the continuation is a jump.
    let mut m = memory(4.0, 3.0);
    let on = [8.0, 0.0, 90.0, 0.0, 45.0, 0.0];
    let p = m.predict(&on).unwrap();
    let jump = p.jump.expect("a jump");
    assert!(jump.step > 3.0 && jump.limit == 3.0, "{jump:?}");
}
