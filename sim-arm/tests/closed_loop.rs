//! Acceptance tests of the arm and the memory together, in one process: the paper's three
//! modes learn tasks A–C and follow them in closed loop, from the start and from perturbed
//! placements, with the paper's error definition (a prediction whose nearest demonstrated
//! sample is not ahead of the current state's) — and Table I's tendency with the radius.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::Mode;
use sim_arm::eval::{
    InProcess, MemorySpec, Placement, RunOptions, RunReport, learn, run_from, standard_placements,
};
use sim_arm::prelude::*;

const TASKS: [TaskId; 3] = [TaskId::A, TaskId::B, TaskId::C];
const MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];

fn arm() -> ArmModel {
    ArmModel::pa10_6c()
}

fn demo(task: TaskId, seed: u64) -> Trajectory {
    TaskSpec::new(task)
        .with_seq_id(1)
        .with_seed(seed)
        .generate(&arm())
        .unwrap()
}

/// One memory per task and mode: learn the demonstration once, then follow it from every
/// placement (predictions do not change the memory).
fn follow_all(
    demo: &Trajectory,
    mode: Mode,
    radius: f64,
    placements: &[Placement],
    options: &RunOptions,
) -> Vec<(Placement, RunReport)> {
    let arm = arm();
    let mut memory = InProcess::new(&MemorySpec::paper(mode, radius)).unwrap();
    learn(&mut memory, demo).unwrap();
    placements
        .iter()
        .map(|p| (*p, run_from(&mut memory, &arm, demo, p, options).unwrap()))
        .collect()
}

fn line(task: TaskId, mode: Mode, r: f64, p: &Placement, rep: &RunReport) -> String {
    let t = &rep.tracking;
    format!(
        "{task} {:10} r={r:<3} {:16} errors {} end {} steps {:3} skipped {:2} (max jump {:2}) \
         path {:.2}/{:.2}° TCP {:.1}/{:.1} mm | sample {:.2}/{:.2}° TCP {:.1}/{:.1} mm",
        mode.as_str(),
        p.label(),
        rep.errors,
        rep.reached_end,
        rep.steps,
        rep.skipped,
        rep.max_advance,
        t.mean_path_err_deg,
        t.max_path_err_deg,
        t.mean_path_tcp_err_mm,
        t.max_path_tcp_err_mm,
        t.mean_joint_err_deg,
        t.max_joint_err_deg,
        t.mean_tcp_err_mm,
        t.max_tcp_err_mm,
    )
}

/// The acceptance test of the project for the arm: at r = 10, in every mode, from the exact
/// start and from six perturbed placements (2, 3.5 and 5° off sample 0 and off the middle
/// sample), each memory follows its task to the end with at most one error (arithmetic and
/// binary) or none (sum-code), close to the demonstrated path.
///
/// Tracking bounds:
/// - binary and sum-code predict stored data, decoded at the centre of their 0.1° bins:
///   every joint within 0.05° of a recorded sample, so ≤ 0.05·√6 = 0.12° from it (plus the
///   0.02° sensor noise of the recording, which the stored sample carries). Bound 0.2°; at
///   the PA10's ≤ 0.93 m reach that is ≤ 3.3 mm at the tool, bound 3.5 mm.
/// - arithmetic predicts the mean of the 2–3 next states within 10°: on a straight stretch
///   a point of the demonstrated path (typically halfway between two samples, hence ~4° from
///   the nearest sample), on a curve inside it by the sagitta of a 2-step chord (steps
///   ≤ 10°, joint-space blend radii ≥ ~7°). Bounds: off the path mean ≤ 1°, max ≤ 4°;
///   nearest sample max ≤ 6° (half the largest 10° step plus the sagitta); TCP off the path
///   mean ≤ 15 mm (1° at 0.93 m ≈ 16 mm), max ≤ 50 mm (4° ≈ 65 mm, the lever is rarely the
///   full reach).
/// - arithmetic and sum-code follow sample by sample (never jump more than 2 samples in one
///   prediction). Binary may jump ahead: its Hamming distance is not monotonic in the joint
///   angles, so the nearest location to a perturbed start (or the per-bit majority of a
///   neighbourhood) can lie far along the path. An advance beyond the skip limit
///   (`FollowOptions::max_advance`) is an error of the evaluation and spoils "end reached".
#[test]
fn every_mode_follows_tasks_a_to_c_at_radius_10() {
    let mut lines = Vec::new();
    for task in TASKS {
        let demo = demo(task, 0);
        let placements = standard_placements(demo.samples.len());
        assert!(placements.len() >= 6);
        assert!(placements.iter().filter(|p| p.offset_deg > 0.0).count() >= 5);
        for mode in MODES {
            let runs = follow_all(&demo, mode, 10.0, &placements, &RunOptions::for_demo(&demo));
            for (p, rep) in &runs {
                let l = line(task, mode, 10.0, p, rep);
                println!("{l}");
                lines.push(l.clone());
                assert!(rep.reached_end, "{l}\n{}", rep.trace_text());
                let max_errors = if mode == Mode::SumCode { 0 } else { 1 };
                assert!(rep.errors <= max_errors, "{l}\n{}", rep.trace_text());
                let t = &rep.tracking;
                match mode {
                    Mode::Arithmetic => {
                        assert!(t.mean_path_err_deg <= 1.0, "{l}");
                        assert!(t.max_path_err_deg <= 4.0, "{l}");
                        assert!(t.max_joint_err_deg <= 6.0, "{l}");
                        assert!(t.mean_path_tcp_err_mm <= 15.0, "{l}");
                        assert!(t.max_path_tcp_err_mm <= 50.0, "{l}");
                    }
                    Mode::Binary | Mode::SumCode => {
                        assert!(t.max_joint_err_deg <= 0.2, "{l}");
                        assert!(t.max_path_err_deg <= 0.2, "{l}");
                        assert!(t.max_tcp_err_mm <= 3.5, "{l}");
                    }
                }
                if mode != Mode::Binary {
                    assert!(rep.max_advance <= 2, "{l}\n{}", rep.trace_text());
                }
                // From the start, arithmetic and sum-code replay the demonstration sample by
                // sample: one prediction per sample, give or take a jump of two.
                if p.start_index == 0 && mode != Mode::Binary {
                    assert!(rep.steps + 3 >= demo.samples.len(), "{l}");
                }
            }
        }
    }
    assert_eq!(lines.len(), 3 * 3 * 7);
}

/// Table I's protocol: 30 predictions from the first sample, not stopping at errors or at
/// the end.
fn table1_errors(task: TaskId, mode: Mode, radius: f64) -> u32 {
    let demo = demo(task, 0);
    let runs = follow_all(
        &demo,
        mode,
        radius,
        &[Placement::EXACT_START],
        &RunOptions::table1(30),
    );
    let (_, rep) = &runs[0];
    assert_eq!(rep.steps, 30, "30 predictions are always made");
    rep.errors
}

/// The paper's tendency (Table I, section V): a larger radius makes arithmetic and binary
/// predictions more error-prone; sum-code stays error-free.
///
/// Under Table I's protocol a memory that stalls (arithmetic: the mean of ~7 neighbours
/// lags behind) or jumps to the end (binary: the majority of many codes) keeps erring for
/// the rest of its 30 predictions, as on the paper's robot.
#[test]
fn a_larger_radius_does_not_reduce_errors() {
    for mode in [Mode::Arithmetic, Mode::Binary] {
        let r10: u32 = TASKS.iter().map(|&t| table1_errors(t, mode, 10.0)).sum();
        let r30: u32 = TASKS.iter().map(|&t| table1_errors(t, mode, 30.0)).sum();
        println!("{mode:?}: errors over A–C, r = 10: {r10}, r = 30: {r30}");
        assert!(r30 >= r10, "{mode:?}: {r10} at r = 10, {r30} at r = 30");
        // Indeed far more: the paper has 1 → 20 (arithmetic) and 0 → 59 (binary).
        assert!(
            r30 >= r10 + 10,
            "{mode:?}: {r10} at r = 10, {r30} at r = 30"
        );
        assert!(r10 <= 3, "{mode:?}: {r10} at r = 10");
    }
    for task in TASKS {
        assert_eq!(table1_errors(task, Mode::SumCode, 30.0), 0, "{task}");
        assert_eq!(table1_errors(task, Mode::SumCode, 10.0), 0, "{task}");
    }
}

/// Sum-code at r = 30 (3° of summed joint steps, less than one sample step) still replays
/// every task from every placement without an error.
#[test]
fn sum_code_stays_error_free_at_radius_30() {
    for task in TASKS {
        let demo = demo(task, 0);
        let placements = standard_placements(demo.samples.len());
        for (p, rep) in follow_all(
            &demo,
            Mode::SumCode,
            30.0,
            &placements,
            &RunOptions::for_demo(&demo),
        ) {
            let l = line(task, Mode::SumCode, 30.0, &p, &rep);
            assert!(
                rep.reached_end && rep.errors == 0,
                "{l}\n{}",
                rep.trace_text()
            );
        }
    }
}

/// Not a lucky recording: four more recordings of each task (other jitter and noise) meet
/// the same bounds, except that binary's first prediction from a perturbed start may skip
/// ahead or jump (an error; it then arrives at the end without another). The one exception the
/// error definition itself allows: from a perturbed
/// start the sum-code memory picks the location nearest in L1 (its distance), while the
/// error is judged by the sample nearest in L2; when the offset points at the next sample
/// the two can differ, making the *first* prediction an error. After it, none.
#[test]
fn following_holds_for_other_recordings() {
    for seed in 1..=4 {
        for task in TASKS {
            let demo = demo(task, seed);
            let placements = standard_placements(demo.samples.len());
            for mode in MODES {
                for (p, rep) in
                    follow_all(&demo, mode, 10.0, &placements, &RunOptions::for_demo(&demo))
                {
                    let l = format!("seed {seed}: {}", line(task, mode, 10.0, &p, &rep));
                    assert!(rep.arrived, "{l}\n{}", rep.trace_text());
                    assert!(rep.errors <= 1, "{l}\n{}", rep.trace_text());
                    // Binary's fallback from a perturbed start may land several samples
                    // away (see the acceptance test): a skip ahead, or a step back that the
                    // memory flags as a jump; either spoils "end reached". Every later step
                    // follows.
                    let first_skipped = rep.trace.first().is_some_and(|s| s.skip || s.jump);
                    assert!(
                        rep.reached_end || (mode == Mode::Binary && first_skipped),
                        "{l}\n{}",
                        rep.trace_text()
                    );
                    if mode == Mode::SumCode {
                        assert!(
                            rep.trace.iter().skip(1).all(|s| !s.error),
                            "{l}\n{}",
                            rep.trace_text()
                        );
                    }
                }
            }
        }
    }
}

/// A memory built to jump — binary at r = 30 with the paper's read, whose per-bit majority
/// over many codes lands far along the path — is flagged by the engine, and the evaluation
/// counts every flagged prediction as an error and never calls the end reached; clamping
/// keeps the arm within the jump limit, refusing stops the run at the first jump. (At the
/// default read, with a gain, the same memory does not jump: it leaves out members farther
/// along the joints than the jump limit.)
#[test]
fn the_evaluation_counts_a_memory_that_jumps() {
    use sdm_service::engine::JumpPolicy;
    let arm = arm();
    let demo = demo(TaskId::A, 0);
    let options = RunOptions::for_demo(&demo);
    let run = |policy: JumpPolicy| {
        let spec = MemorySpec {
            jump: Some(policy),
            ..MemorySpec::paper(Mode::Binary, 30.0)
        };
        let mut memory = InProcess::new(&spec).unwrap();
        learn(&mut memory, &demo).unwrap();
        let limit = memory.memory().max_step_limit();
        let rep = run_from(&mut memory, &arm, &demo, &Placement::EXACT_START, &options).unwrap();
        (rep, limit)
    };
    let (flag, limit) = run(JumpPolicy::Flag);
    let l = line(
        TaskId::A,
        Mode::Binary,
        30.0,
        &Placement::EXACT_START,
        &flag,
    );
    assert!(limit.is_some(), "a limit derived from the data");
    assert!(flag.jumps >= 1, "{l}\n{}", flag.trace_text());
    assert!(flag.errors >= flag.jumps, "{l}");
    assert!(!flag.reached_end, "{l}\n{}", flag.trace_text());
    assert_eq!(
        flag.trace.iter().filter(|s| s.jump).count() as u32,
        flag.jumps
    );
    assert!(flag.trace.iter().filter(|s| s.jump).all(|s| s.error));

    let (refuse, _) = run(JumpPolicy::Refuse);
    assert_eq!(refuse.jumps, 1, "{}", refuse.trace_text());
    assert!(
        refuse
            .trace
            .last()
            .is_some_and(|s| s.jump && s.predicted.is_none())
    );
    assert!(!refuse.reached_end);

    let (clamp, _) = run(JumpPolicy::Clamp);
    assert!(clamp.jumps >= 1, "{}", clamp.trace_text());
    assert!(!clamp.reached_end);

    let mut screened = InProcess::new(&MemorySpec::new(Mode::Binary, 30.0)).unwrap();
    learn(&mut screened, &demo).unwrap();
    let rep = run_from(
        &mut screened,
        &arm,
        &demo,
        &Placement::EXACT_START,
        &options,
    )
    .unwrap();
    assert_eq!(rep.jumps, 0, "{}", rep.trace_text());
}
