//! Acceptance tests of DESIGN §9 (issue 10) in one process: a k-fold memory follows a path
//! through its crossings (task D, the figure 8), several tasks learnt into one memory are
//! each followed to their own end, and what an exact recurrence (task E) does.
//!
//! All at the engine's defaults except the number of folds, recorded at the paper's rate,
//! judged as DESIGN §8's evaluation judges (skips and jumps are errors, progress matched
//! monotonically so that a recurring path is judged where the arm is along it).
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

/// Task D crosses its centre twice. With two folds every mode follows it through from its
/// start. (Binary mode needed three until a context fold's single-bit write stopped
/// overwriting the data of its other active locations: the second pass through the centre
/// lies within 10 bits of the first one step before the crossing, and overwrote fold 2's
/// context there.)
#[test]
fn the_figure_8_is_followed_through_its_crossings_with_two_folds() {
    let d = demo(TaskId::D, 1);
    for mode in MODES {
        let r = run(&mut memory(mode, 2, std::slice::from_ref(&d)), &d);
        let l = line(TaskId::D, mode, 2, &r);
        println!("{l}");
        assert!(followed_through(&r), "{l}\n{}", r.trace_text());
    }
}

/// Without folds the same memory loses the figure 8 at its centre in binary mode (the
/// first pass's locations at the centre were overwritten by the second pass, and the loop
/// skips to it): the folds are what makes the test above pass. (Arithmetic and sum-code
/// follow it alone with one fold: their read at the centre is each demonstration's nearest
/// sample, on the branch the arm is on; in one memory with other tasks arithmetic loses it
/// without folds, see below.)
#[test]
fn without_folds_the_figure_8_is_lost_at_its_crossing() {
    let d = demo(TaskId::D, 1);
    let r = run(&mut memory(Mode::Binary, 1, std::slice::from_ref(&d)), &d);
    let l = line(TaskId::D, Mode::Binary, 1, &r);
    println!("{l}");
    assert!(!followed_through(&r), "{l}");
    assert!(r.skips >= 1, "{l}");
}

/// Issue 10 item 4: tasks A–E learnt into one memory (own seq_ids) with k = 2. Each of A–D
/// followed from its own start reaches its own end without an error or a skip and stays
/// within 5° of its own demonstration — no crossing over to another task. Task E stays
/// within 5° of its own path too, but leaves its strokes early (the next test). With k = 1
/// arithmetic mode loses tasks C and D in the same memory (C crosses over, D stalls at its
/// centre).
#[test]
fn tasks_a_to_e_in_one_memory_are_each_followed_on_their_own_path() {
    let tasks = [TaskId::A, TaskId::B, TaskId::C, TaskId::D, TaskId::E];
    let demos: Vec<Trajectory> = tasks
        .iter()
        .zip(1u32..)
        .map(|(&t, seq)| demo(t, seq))
        .collect();
    for mode in MODES {
        let mut m = memory(mode, 2, &demos);
        for (task, d) in tasks.iter().zip(&demos) {
            let r = run(&mut m, d);
            let l = line(*task, mode, 2, &r);
            println!("all {l}");
            assert!(
                r.tracking.max_path_err_deg <= 5.0,
                "{l}\n{}",
                r.trace_text()
            );
            assert_eq!(r.jumps, 0, "{l}");
            if *task != TaskId::E {
                assert!(followed_through(&r), "{l}\n{}", r.trace_text());
            }
        }
    }
    let mut flat = memory(Mode::Arithmetic, 1, &demos);
    for d in &demos[2..4] {
        let r = run(&mut flat, d);
        assert!(
            !followed_through(&r),
            "{}",
            line(TaskId::C, Mode::Arithmetic, 1, &r)
        );
    }
}

/// What an exact recurrence does. Task E repeats the same stroke four times, then lowers
/// the hand: the same states with different continuations (another stroke, or the
/// ending). No context shorter than a stroke tells the repetitions apart: at the stroke's
/// end every fold holds the next strokes' starts and the ending's first step near the same
/// addresses, votes for all of them and reads them together (see
/// `Memory::predict_history`). Measured with two folds, progress matched monotonically
/// (the evaluation's [`FollowOptions::monotone`]: a stroke really traversed is not a
/// skip): every mode traces the stroke faithfully (within 5° of the demonstration, no
/// jump) but none counts to four. Arithmetic leaves after the second stroke (29 of 71
/// samples skipped), sum-code after the third (15), binary at its third prediction, from
/// sample 3 to the last one (66; at κ 0 and 100 levels, its earlier defaults, it skipped
/// about a stroke, 27, and stalled between its strokes' kept samples; why it now leaves
/// that early is not analysed — its read with a gain keeps one member per sequence, and
/// the four strokes are one sequence). Issue 10's "at most 15 % of E skipped" is not
/// met: it needs a context that counts strokes (e.g. the sample index carried with the
/// history), which the contract's joint-only history does not have.
///
/// [`FollowOptions::monotone`]: sdm_service::engine::follow::FollowOptions::monotone
#[test]
fn an_exact_recurrence_keeps_the_strokes_shape_but_not_their_count() {
    let e = demo(TaskId::E, 1);
    // One stroke of the recording: the samples between two returns to the raised pose.
    let stroke = 14;
    for mode in MODES {
        let r = run(&mut memory(mode, 2, std::slice::from_ref(&e)), &e);
        let l = line(TaskId::E, mode, 2, &r);
        println!("{l}");
        assert!(r.tracking.max_path_err_deg <= 5.0, "{l}");
        assert_eq!(r.jumps, 0, "{l}");
        assert!(
            r.skips >= 1 && r.skipped >= stroke,
            "{l}\n{}",
            r.trace_text()
        );
        assert!(!r.reached_end, "{l}");
    }
}
