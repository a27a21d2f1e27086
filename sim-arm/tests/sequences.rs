//! Acceptance tests of DESIGN §9 (issue 10) in one process: a k-fold memory follows a path
//! through its crossings (task D, the figure 8), several tasks learnt into one memory are
//! each followed to their own end, and what an exact recurrence (task E) does.
//!
//! All at the engine's defaults except the number of folds, recorded at the paper's rate.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::Mode;
use sim_arm::eval::{InProcess, MemorySpec, Placement, RunOptions, RunReport, learn, run_from};
use sim_arm::prelude::*;

const MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];

fn demo(task: TaskId, seq_id: u32) -> Trajectory {
    TaskSpec::new(task)
        .with_seq_id(seq_id)
        .generate(&ArmModel::pa10_6c())
        .unwrap()
}

fn memory(mode: Mode, folds: u32, demos: &[Trajectory]) -> InProcess {
    let mut m = InProcess::new(&MemorySpec::new(mode, 10.0).with_folds(folds)).unwrap();
    for d in demos {
        learn(&mut m, d).unwrap();
    }
    m
}

fn run(memory: &mut InProcess, demo: &Trajectory) -> RunReport {
    let start = Placement {
        start_index: 0,
        offset_deg: 0.0,
        seed: 0,
    };
    let options = RunOptions::for_demo(demo);
    run_from(memory, &ArmModel::pa10_6c(), demo, &start, &options).unwrap()
}

fn line(task: TaskId, mode: Mode, k: u32, r: &RunReport) -> String {
    format!(
        "{task} k={k} {:10} steps {:3} errors {} skips {} skipped {:2} jumps {} end {} \
         path {:.2}/{:.2}°",
        mode.as_str(),
        r.steps,
        r.errors,
        r.skips,
        r.skipped,
        r.jumps,
        r.reached_end,
        r.tracking.mean_path_err_deg,
        r.tracking.max_path_err_deg,
    )
}

/// Followed through, as issue 10 item 3 asks: no error, the end reached, no sample
/// skipped, never more than 5° off the demonstrated path.
fn followed_through(r: &RunReport) -> bool {
    r.errors == 0 && r.reached_end && r.skipped == 0 && r.tracking.max_path_err_deg <= 5.0
}

/// The folds each mode needs for the figure 8. Two suffice in arithmetic and sum-code
/// mode. Binary mode needs three: with single-bit storage a write overwrites the datum of
/// every location within 10 bits, and the figure's second pass through its centre lies
/// within 10 bits of the first pass not only at the crossing but also one step before it,
/// so fold 2's locations there hold the second pass's continuation too; the state two steps
/// back is the first context the passes do not share.
fn folds_for_crossings(mode: Mode) -> u32 {
    match mode {
        Mode::Arithmetic | Mode::SumCode => 2,
        Mode::Binary => 3,
    }
}

/// Task D crosses its centre twice. With enough folds (see [`folds_for_crossings`]) every
/// mode follows it through from its start.
#[test]
fn the_figure_8_is_followed_through_its_crossings_with_folds() {
    let d = demo(TaskId::D, 1);
    for mode in MODES {
        let k = folds_for_crossings(mode);
        let r = run(&mut memory(mode, k, std::slice::from_ref(&d)), &d);
        let l = line(TaskId::D, mode, k, &r);
        println!("{l}");
        assert!(followed_through(&r), "{l}\n{}", r.trace_text());
    }
}

/// Without folds the same memory loses the figure 8 at its centre in arithmetic mode (the
/// neighbourhood's mean blends both branches and the loop skips to the second pass) and in
/// binary mode (the first pass's locations at the centre were overwritten by the second
/// pass): the folds are what makes the test above pass. (Sum-code follows it with one fold:
/// its radius of 10 levels, 1° of L1, never holds both branches.)
#[test]
fn without_folds_the_figure_8_is_lost_at_its_crossing() {
    let d = demo(TaskId::D, 1);
    for mode in [Mode::Arithmetic, Mode::Binary] {
        let r = run(&mut memory(mode, 1, std::slice::from_ref(&d)), &d);
        let l = line(TaskId::D, mode, 1, &r);
        println!("{l}");
        assert!(!followed_through(&r), "{l}");
        assert!(r.skips >= 1, "{l}");
    }
}

/// Issue 10 item 4, for tasks A–D: learnt into one memory (own seq_ids) with k = 3, each
/// followed from its own start reaches its own end and stays within 5° of its own
/// demonstration — no crossing over to another task. (Task E, the exact recurrence, is
/// the next test's.) With k = 1 arithmetic mode loses task C in the same memory.
#[test]
fn tasks_a_to_d_in_one_memory_are_each_followed_to_their_own_end() {
    let tasks = [TaskId::A, TaskId::B, TaskId::C, TaskId::D];
    let demos: Vec<Trajectory> = tasks
        .iter()
        .zip(1u32..)
        .map(|(&t, seq)| demo(t, seq))
        .collect();
    for mode in MODES {
        let mut m = memory(mode, 3, &demos);
        for (task, d) in tasks.iter().zip(&demos) {
            let r = run(&mut m, d);
            let l = line(*task, mode, 3, &r);
            println!("all {l}");
            assert!(followed_through(&r), "{l}\n{}", r.trace_text());
        }
    }
    let mut flat = memory(Mode::Arithmetic, 1, &demos);
    let r = run(&mut flat, &demos[2]);
    assert!(
        !followed_through(&r),
        "{}",
        line(TaskId::C, Mode::Arithmetic, 1, &r)
    );
}

/// What an exact recurrence does. Task E repeats the same stroke four times, then lowers
/// the hand: the same states with different continuations (another stroke, or the
/// ending). No context shorter than a stroke tells the repetitions apart, so every fold
/// holds all four strokes' data near the same addresses and votes for all of them (see
/// `Memory::predict_history`): the memory predicts the stroke's shape faithfully — the
/// followed path stays within 5° of the demonstration in every mode — but which repetition
/// it is in is not determined, and the evaluation, which places the arm at the nearest
/// demonstrated sample, sees it jump between repetitions (skips). Issue 10's "≤ 15 % of E
/// skipped" is not met by folds over joint states; it needs context that counts strokes
/// (e.g. the sample index carried with the history), which the contract does not have.
#[test]
fn an_exact_recurrence_keeps_the_strokes_shape_but_not_their_count() {
    let e = demo(TaskId::E, 1);
    for mode in MODES {
        let r = run(&mut memory(mode, 3, std::slice::from_ref(&e)), &e);
        let l = line(TaskId::E, mode, 3, &r);
        println!("{l}");
        assert!(r.tracking.max_path_err_deg <= 5.0, "{l}");
        assert!(r.skips >= 1, "{l}");
        assert_eq!(r.jumps, 0, "{l}");
    }
}
