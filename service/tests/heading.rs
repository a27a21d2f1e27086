//! The read with a gain takes the arm's heading from the state before the query (LAYOUT.md
//! "The arm's heading"): beside a stroke going the other way, it follows its own.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::{Memory, MemoryConfig, Mode, PredictOptions, State, slots};

/// Up j1 from 0° to 20° (seq 1) and, 3° beside it in j2, back down (seq 2): the two
/// strokes of a cusp, farther apart than the radius (a write of one does not reach the
/// other's locations) and both within it of a query between them.
fn two_strokes(mode: Mode, read_gain: Option<f64>) -> Memory {
    strokes_apart(mode, read_gain, 3.0)
}

/// A memory of radius 2° and conditioning step 1° (sum-code: 20 and 10 levels of 0.1°).
fn memory(mode: Mode, read_gain: Option<f64>) -> Memory {
    let mut config = MemoryConfig::builder(mode)
        .radius(match mode {
            Mode::Arithmetic => 2.0,
            _ => 20.0,
        })
        .min_step(match mode {
            Mode::Arithmetic => 1.0,
            _ => 10.0,
        });
    if let Some(kappa) = read_gain {
        config = config.read_gain(kappa);
    }
    Memory::new(config.build().unwrap()).unwrap()
}

/// [`two_strokes`] with the stroke going down `apart` degrees beside the one going up.
fn strokes_apart(mode: Mode, read_gain: Option<f64>, apart: f64) -> Memory {
    let mut m = memory(mode, read_gain);
    for i in 0..=20u32 {
        let up = [f64::from(i), 0.0, 90.0, 0.0, 45.0, 0.0];
        m.observe(&State::new(1, i, up, [0.0; 6])).unwrap();
    }
    m.end_sequence(1);
    for i in 0..=20u32 {
        let down = [f64::from(20 - i), apart, 90.0, 0.0, 45.0, 0.0];
        m.observe(&State::new(2, i, down, [0.0; 6])).unwrap();
    }
    m.end_sequence(2);
    m
}

#[test]
fn beside_a_stroke_going_back_the_arm_keeps_its_heading() {
    // Binary's Hamming distance does not follow the joints (strokes 3° apart can be bits
    // apart), so its heading is judged on the grid.
    for mode in [Mode::Arithmetic, Mode::SumCode] {
        let mut m = two_strokes(mode, None);
        let here = [10.0, 1.5, 90.0, 0.0, 45.0, 0.0];
        let before = [9.0, 1.5, 90.0, 0.0, 45.0, 0.0];
        // Without history both strokes are read: their steps cancel.
        let blind = m.predict(&here).unwrap().state.unwrap();
        // Coming up j1, the stroke going down is left out.
        let p = m
            .predict_history(&[slots(here), slots(before)], PredictOptions::default())
            .unwrap()
            .state
            .unwrap();
        assert_eq!(p.seq_id, 1, "{mode:?}: read the stroke the arm is on");
        assert!(
            p.joints[0] > here[0] + 0.5,
            "{mode:?}: moves on up, {:?}",
            p.joints
        );
        assert!(
            (blind.joints[0] - here[0]).abs() < p.joints[0] - here[0],
            "{mode:?}: without a heading the strokes average out ({:?})",
            blind.joints
        );
        // Coming down, the stroke going up is left out.
        let above = [11.0, 1.5, 90.0, 0.0, 45.0, 0.0];
        let p = m
            .predict_history(&[slots(here), slots(above)], PredictOptions::default())
            .unwrap()
            .state
            .unwrap();
        assert_eq!(p.seq_id, 2, "{mode:?}");
        assert!(
            p.joints[0] < here[0] - 0.5,
            "{mode:?}: moves on down, {:?}",
            p.joints
        );
    }
}

/// Where every member within the radius turns back (only the stroke going down lies within
/// it), the read looks 1.5 radii along the joints (LAYOUT.md "The arm's heading") and goes
/// on with the stroke the arm came along, 2.5° away: before, the arm turned down with the
/// other stroke.
#[test]
fn where_every_member_turns_back_the_read_goes_on_with_a_stroke_just_beyond_its_reach() {
    for mode in [Mode::Arithmetic, Mode::SumCode] {
        // Radius 2° (sum-code: 20 levels of 0.1°); the query 2.5° from the stroke going up
        // (beyond the radius, within 1.5 of it) and 0.5° from the one going down.
        let mut m = strokes_apart(mode, None, 3.0);
        let here = [10.0, 2.5, 90.0, 0.0, 45.0, 0.0];
        let before = [9.0, 2.5, 90.0, 0.0, 45.0, 0.0];
        let p = m
            .predict_history(&[slots(here), slots(before)], PredictOptions::default())
            .unwrap();
        let state = p.state.unwrap();
        assert_eq!(
            state.seq_id, 1,
            "{mode:?}: read the stroke the arm came along"
        );
        assert!(
            state.joints[0] > here[0] + 0.5,
            "{mode:?}: goes on up, {:?}",
            state.joints
        );
        assert!(p.jump.is_none(), "{mode:?}: {:?}", p.jump);
        // Coming down, the stroke going down is within the radius and along the heading: the
        // read stays with it.
        let above = [11.0, 2.5, 90.0, 0.0, 45.0, 0.0];
        let state = m
            .predict_history(&[slots(here), slots(above)], PredictOptions::default())
            .unwrap()
            .state
            .unwrap();
        assert_eq!(state.seq_id, 2, "{mode:?}");
        assert!(
            state.joints[0] < here[0] - 0.5,
            "{mode:?}: {:?}",
            state.joints
        );
    }
}

#[test]
fn the_paper_read_takes_no_heading() {
    let mut m = two_strokes(Mode::Arithmetic, Some(0.0));
    let here = [10.0, 1.5, 90.0, 0.0, 45.0, 0.0];
    let before = [9.0, 1.5, 90.0, 0.0, 45.0, 0.0];
    let plain = m.predict(&here).unwrap().state.unwrap();
    let with = m
        .predict_history(&[slots(here), slots(before)], PredictOptions::default())
        .unwrap()
        .state
        .unwrap();
    assert_eq!(plain, with);
}

/// Where the takes turn at the point the arm has come to, the read turns with them, though
/// a stroke just beyond its reach goes on: seq 1 comes up j1 to 10° and goes back down a
/// diagonal (a cusp, as an N's apex); seq 2, 2.5° beside it in j2 (beyond the radius of
/// 2°, within 1.5 of it), goes on up to 14°. Its member within reach came along the arm's
/// heading, so the takes turn here; a member that came the other way would be another
/// take's return stroke (see the test above).
#[test]
fn where_the_takes_turn_here_the_read_turns_with_them() {
    for mode in [Mode::Arithmetic, Mode::SumCode] {
        let mut m = memory(mode, None);
        let apex = (0..=10u32).map(|i| [f64::from(i), 0.0]);
        let back = (1..=8u32).map(|i| [10.0 - f64::from(i), f64::from(i)]);
        for (i, [a, b]) in apex.chain(back).enumerate() {
            let q = [a, b, 90.0, 0.0, 45.0, 0.0];
            m.observe(&State::new(1, i as u32, q, [0.0; 6])).unwrap();
        }
        m.end_sequence(1);
        for i in 0..=14u32 {
            let up = [f64::from(i), -2.5, 90.0, 0.0, 45.0, 0.0];
            m.observe(&State::new(2, i, up, [0.0; 6])).unwrap();
        }
        m.end_sequence(2);
        let here = [10.0, 0.0, 90.0, 0.0, 45.0, 0.0];
        let before = [9.0, 0.0, 90.0, 0.0, 45.0, 0.0];
        let state = m
            .predict_history(&[slots(here), slots(before)], PredictOptions::default())
            .unwrap()
            .state
            .unwrap();
        assert_eq!(
            state.seq_id, 1,
            "{mode:?}: turned with the take that turns here"
        );
        assert!(
            state.joints[0] < here[0] && state.joints[1] > here[1],
            "{mode:?}: down the diagonal, {:?}",
            state.joints
        );
    }
}
