//! The issue-22 grid (DESIGN §14) in closed loop, the memory at its defaults against the
//! baselines computed in the same run on the same recordings: scales ×0.2 and ×1, 10, 100
//! and 1000 Hz, tasks A–C and the planar family, 7 human takes each, leave-one-out.
//!
//! What holds, and is asserted, for every mode: over the grid the mean normalised DTW is at
//! most `GRID_REPLAY_MARGIN` (0.9) × the decaying replay's, no prediction is a jump, every
//! held-out goal is reached, and in every cell the mean is at most the arc-aligned mean's
//! (against the decaying replay's 2.28 %: arithmetic 2.02 %, 0.883×; sum-code, writing
//! locally with its radius at 1.2 of its step (`scale::SUM_CODE_RADIUS_PER_STEP`), its step
//! L1 / 32 and its noise floor measured as the median over the joints, 1.96 %, 0.857×;
//! binary, writing locally with its read screened to `scale::BINARY_LOCAL_REACH_STEPS` along
//! the joints, 1.98 %, 0.867×; against the nearest-take replay's 2.51 % 0.80×, 0.78× and
//! 0.79×). For arithmetic and sum-code also the other per-cell margin: in every cell
//! at most the nearest-take replay (arithmetic since its read looks past a turn,
//! `Memory::look_past_turn`, and turns with the takes where they turn, `arrived_along`;
//! sum-code since its noise floor stopped counting a 10 Hz take's motion as noise). What
//! does not hold yet, and is printed (`generalise::margins`): that margin in binary on the
//! zigzag at ×0.2 and 1000 Hz (1.2 % above the nearest replay: of its seven held-out takes
//! the one whose start lies among the other takes' return strokes, with no take sharing its
//! first stroke, scores 6.3 % against the replay's 3.7 %, as arithmetic's does); against
//! the decaying bars also the hook and the L, where the decaying arc mean (every take
//! averaged by phase, then shifted onto the start) is closer.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::Mode;
use sim_arm::Variation;
use sim_arm::eval::{InProcessFactory, MemorySpec};
use sim_arm::generalise::{
    Cell, GRID_REPLAY_MARGIN, GeneralisePlan, GeneraliseRun, Method, cell_mean, cells, grid_mean,
    margins, run_generalise,
};
use sim_arm::prelude::*;

fn grid(mode: Mode) -> Vec<GeneraliseRun> {
    let mut tasks = vec![TaskId::A, TaskId::B, TaskId::C];
    tasks.extend(sim_arm::PlanarShape::ALL.map(TaskId::Planar));
    let mut runs = Vec::new();
    for scale in [0.2, 1.0] {
        for hz in [10.0, 100.0, 1000.0] {
            let plan = GeneralisePlan {
                tasks: tasks.clone(),
                modes: vec![mode],
                demos: 7,
                recording: TaskSpec::new(TaskId::A)
                    .with_rate_hz(hz, hz)
                    .with_min_step_deg(0.0)
                    .with_variation(Variation::human(0))
                    .with_scale(scale),
                memory: MemorySpec::defaults(mode),
            };
            runs.extend(
                run_generalise(
                    &mut InProcessFactory,
                    &ArmModel::pa10_6c(),
                    &plan,
                    |_, _| {},
                )
                .unwrap(),
            );
        }
    }
    runs
}

/// The cells where `mode`'s mean normalised DTW is above `bar`'s, computed in the same run.
fn cells_above(runs: &[GeneraliseRun], mode: Mode, bar: Method) -> Vec<(Cell, f64)> {
    cells(runs)
        .into_iter()
        .filter_map(|cell| {
            let memory = cell_mean(runs, &cell, Method::Memory(mode))?;
            let bar = cell_mean(runs, &cell, bar)?;
            (memory > bar).then_some((cell, memory / bar))
        })
        .collect()
}

/// What [`judged`] measured of one mode's grid.
struct Judged {
    /// Grid means of the memory and of the bar.
    memory: f64,
    bar: f64,
    goals: usize,
    runs: usize,
    jumps: u32,
    /// Cells above the nearest-take replay, and above the arc-aligned mean (the issue's
    /// per-cell bars), with the ratio.
    above_replay: Vec<(Cell, f64)>,
    above_arc_mean: Vec<(Cell, f64)>,
}

/// The grid's runs of `mode` with their figures printed: the grid means of the memory and
/// of `bar`, the goals reached, the jumps and the cells above the per-cell bars.
fn judged(mode: Mode, bar: Method) -> Judged {
    let runs = grid(mode);
    let memory = grid_mean(&runs, Method::Memory(mode)).unwrap();
    let baseline = grid_mean(&runs, bar).unwrap();
    let of_mode: Vec<&GeneraliseRun> = runs
        .iter()
        .filter(|r| r.method == Method::Memory(mode))
        .collect();
    assert_eq!(of_mode.len(), 2 * 3 * 12 * 7);
    let goals = of_mode
        .iter()
        .filter(|r| r.reached_end == Some(true))
        .count();
    let jumps: u32 = of_mode.iter().filter_map(|r| r.jumps).sum();
    let violations = margins(&runs);
    println!(
        "{mode:?} {:.3} % against {bar:?}'s {:.3} % ({:.3}x), goals {goals}/{}, jumps {jumps}, \
         per-cell margins violated: {}",
        100.0 * memory,
        100.0 * baseline,
        memory / baseline,
        of_mode.len(),
        violations.len()
    );
    for v in &violations {
        println!("  {}", serde_json::to_string(v).unwrap());
    }
    let above_replay = cells_above(&runs, mode, Method::NearestReplay);
    let above_arc_mean = cells_above(&runs, mode, Method::ArcAlignedMean);
    println!("  above the nearest replay: {above_replay:?}");
    println!("  above the arc-aligned mean: {above_arc_mean:?}");
    Judged {
        memory,
        bar: baseline,
        goals,
        runs: of_mode.len(),
        jumps,
        above_replay,
        above_arc_mean,
    }
}

/// Every mode is at or under the arc-aligned mean in every cell (binary since its heading
/// is measured over the joints the takes move, `Memory::heading_joints`: before, the zigzag
/// at ×0.2 and 1000 Hz was 1.06× it), and arithmetic and sum-code also at or under the
/// nearest-take replay: arithmetic since its read looks past a turn
/// (`Memory::look_past_turn`; before it, the zigzag at 10 Hz, ×0.2 and ×1, was 1.20× and
/// 1.11× the replay), sum-code since its noise floor is the median over the joints (before,
/// the zigzag at ×0.2 was 1.48× the replay at 10 Hz and 1.17× at 1000 Hz).
#[test]
fn every_mode_at_its_defaults_reaches_every_goal_a_tenth_closer_than_replay_over_the_grid() {
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        let j = judged(mode, Method::DecayingReplay);
        assert!(
            j.memory <= GRID_REPLAY_MARGIN * j.bar,
            "{mode:?}: {} > {GRID_REPLAY_MARGIN} × {}",
            j.memory,
            j.bar
        );
        assert_eq!(j.jumps, 0, "{mode:?}");
        assert_eq!(j.goals, j.runs, "{mode:?}: {} of {} goals", j.goals, j.runs);
        assert!(j.above_arc_mean.is_empty(), "{:?}", j.above_arc_mean);
        if mode != Mode::Binary {
            assert!(j.above_replay.is_empty(), "{:?}", j.above_replay);
        }
    }
}

/// A k-fold read of binary at its defaults takes every fold's members along the joints, as
/// the one-fold read with a gain does (`Memory::vote_reach`): from the folds' Hamming balls,
/// which do not follow the joints, two folds over the planar family at 1000 Hz jumped 105
/// times, reached 26 of 63 goals and came to 2.57× the nearest-take replay (the whole grid:
/// 2.42×, 197 of 504 goals missed; one fold 0.81×). Now 0 jumps, 63 goals, 0.85×.
#[test]
fn binary_with_two_folds_at_its_defaults_follows_the_planar_family_without_a_jump() {
    let mode = Mode::Binary;
    let plan = GeneralisePlan {
        tasks: sim_arm::PlanarShape::ALL.map(TaskId::Planar).to_vec(),
        modes: vec![mode],
        demos: 7,
        recording: TaskSpec::new(TaskId::A)
            .with_rate_hz(1000.0, 1000.0)
            .with_min_step_deg(0.0)
            .with_variation(Variation::human(0)),
        memory: MemorySpec::defaults(mode).with_folds(2),
    };
    let runs = run_generalise(
        &mut InProcessFactory,
        &ArmModel::pa10_6c(),
        &plan,
        |_, _| {},
    )
    .unwrap();
    let memory = grid_mean(&runs, Method::Memory(mode)).unwrap();
    let replay = grid_mean(&runs, Method::NearestReplay).unwrap();
    let of_mode: Vec<&GeneraliseRun> = runs
        .iter()
        .filter(|r| r.method == Method::Memory(mode))
        .collect();
    assert_eq!(of_mode.len(), 9 * 7);
    let goals = of_mode
        .iter()
        .filter(|r| r.reached_end == Some(true))
        .count();
    let jumps: u32 = of_mode.iter().filter_map(|r| r.jumps).sum();
    println!(
        "two folds: {memory} against the nearest replay's {replay}, goals {goals}, jumps {jumps}"
    );
    assert_eq!(jumps, 0);
    assert_eq!(goals, of_mode.len());
    assert!(memory <= replay, "{memory} > {replay}");
}
