//! Acceptance tests of DESIGN §8 (issue 9) in one process: the memory at its default
//! settings follows the same motion recorded at the controller rates a robot logs at, and a
//! memory built to jump flags, clamps or refuses the jump.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::{JumpPolicy, Memory, MemoryConfig, Mode, PredictOptions};
use sim_arm::eval::{
    InProcess, MemorySpec, Placement, RunOptions, RunReport, learn, run_from, trajectory_states,
};
use sim_arm::prelude::*;

const TASKS: [TaskId; 3] = [TaskId::A, TaskId::B, TaskId::C];
const MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];
const RATES_HZ: [f64; 3] = [10.0, 100.0, 1000.0];

/// The task recorded at a fixed clock rate with no recorder dead-band: every clock sample,
/// as a controller logs them.
fn recording(task: TaskId, hz: f64) -> Trajectory {
    TaskSpec::new(task)
        .with_seq_id(1)
        .with_rate_hz(hz, hz)
        .with_min_step_deg(0.0)
        .generate(&ArmModel::pa10_6c())
        .unwrap()
}

/// The recording as the evaluation scores it: samples less than `spacing` degrees from the
/// previous scored one, or from the last sample, are left out (the last sample is kept).
/// At 1000 Hz consecutive samples lie 0.09° apart, closer than the 0.1° quantisation of
/// binary and sum-code and than the 0.02° sensor noise summed over six joints; "the sample
/// nearest to the arm" then says nothing about progress, and a memory that stands exactly
/// on the goal may be nearest to a sample a few milliseconds before it. Scoring against the
/// path at a spacing of 0.5° asks the same question as at the paper's rate.
/// The memory learns the full recording; only the scoring uses this.
fn scored(demo: &Trajectory, spacing: f64) -> Trajectory {
    let Some(end) = demo.samples.last().map(|s| s.joints_deg) else {
        return demo.clone();
    };
    let mut samples: Vec<Sample> = Vec::new();
    for (i, s) in demo.samples.iter().enumerate() {
        let last = i + 1 == demo.samples.len();
        let apart = samples
            .last()
            .is_none_or(|p| joint_distance(&p.joints_deg, &s.joints_deg) >= spacing)
            && joint_distance(&end, &s.joints_deg) >= spacing;
        if last || apart {
            // Renumbered: the evaluation measures advances in samples of what it scores.
            samples.push(Sample {
                index: samples.len() as u32,
                ..*s
            });
        }
    }
    Trajectory {
        seq_id: demo.seq_id,
        samples,
    }
}

fn follow(demo: &Trajectory, spec: &MemorySpec) -> (RunReport, Memory) {
    let mut memory = InProcess::new(spec).unwrap();
    learn(&mut memory, demo).unwrap();
    let target = scored(demo, 0.5);
    let start = Placement {
        start_index: 0,
        offset_deg: 0.0,
        seed: 0,
    };
    let report = run_from(
        &mut memory,
        &ArmModel::pa10_6c(),
        &target,
        &start,
        &RunOptions::for_demo(&target),
    )
    .unwrap();
    (report, memory.memory().clone())
}

/// Rate invariance (issue 9, item 1 and 2): tasks A–C recorded at 10, 100 and 1000 Hz, each
/// learnt into a memory at the engine's defaults (only the mode given) and
/// followed from the first sample: the end is reached, at most one error, no jump flagged,
/// and the followed path stays close to the demonstrated one.
///
/// Path bounds (degrees from the nearest point of the demonstrated joint path):
/// - binary and sum-code answer stored data decoded at the centre of 0.1° bins, ≤ 0.05° per
///   joint off a recorded sample (≤ 0.12° Euclidean) plus its sensor noise: max ≤ 0.25°.
/// - arithmetic answers the nearest kept sample's successor (≥ 6° apart), moved by κ = 0.8
///   of the query's offset from that sample: on a curve it cuts inside by up to the sagitta
///   of a chord, and 0.8 of any offset carries to the next step. Bounds mean ≤ 1.5°,
///   max ≤ 4.5°.
///
/// The conditioning is visible and counted: at 100 Hz and above most samples are merged
/// (`History::merged`), and every sample is either written or counted as merged.
#[test]
fn tasks_a_to_c_at_10_100_and_1000_hz_are_followed_to_the_end_at_the_default_settings() {
    let mut failures = Vec::new();
    for task in TASKS {
        for hz in RATES_HZ {
            let demo = recording(task, hz);
            for mode in MODES {
                let (rep, memory) = follow(&demo, &MemorySpec::defaults(mode));
                let t = &rep.tracking;
                let h = memory.history();
                let line = format!(
                    "{task} {hz:>6} Hz {:10} samples {:5} written {:4} merged {:5} steps {:4} \
                     errors {} jumps {} end {} path {:.2}/{:.2}°",
                    mode.as_str(),
                    demo.samples.len(),
                    h.writes,
                    h.merged,
                    rep.steps,
                    rep.errors,
                    rep.jumps,
                    rep.reached_end,
                    t.mean_path_err_deg,
                    t.max_path_err_deg,
                );
                println!("{line}");
                // One write per sample after the first, or a merge: nothing disappears. And
                // one more write when the last sample was held back (closer than min_step to
                // the last kept one): the sequence came to rest, and its last state is
                // written as its own successor.
                let states = trajectory_states(&demo);
                let mut last_kept = states[0].joints;
                let mut held = false;
                for st in &states[1..] {
                    held = memory.step_distance(&last_kept, &st.joints) < memory.config().min_step;
                    if !held {
                        last_kept = st.joints;
                    }
                }
                assert_eq!(
                    h.writes + h.merged + 1,
                    demo.samples.len() as u64 + u64::from(held),
                    "{line}"
                );
                if hz >= 100.0 {
                    assert!(h.merged > h.writes, "{line}");
                }
                let (mean_bound, max_bound) = match mode {
                    Mode::Arithmetic => (1.5, 4.5),
                    Mode::Binary | Mode::SumCode => (0.25, 0.25),
                };
                let ok = rep.reached_end
                    && rep.errors <= 1
                    && rep.jumps == 0
                    && t.mean_path_err_deg <= mean_bound
                    && t.max_path_err_deg <= max_bound;
                if !ok {
                    failures.push(format!("{line}\n{}", rep.trace_text()));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Binary at its defaults writes locally, so no location holds a datum from elsewhere and
/// its read screens nothing by the step held: from every location of a dense take (task B
/// at 1000 Hz), the read with a gain answers the take's next location. A bound at the 99th
/// percentile of the steps written (a bin edge of `Steps`, 107.6 levels here) dropped the
/// six locations whose quantised step (108–110 levels) lay just above it, and the closed
/// loop above then left its path by 0.52° and stalled short of the end.
#[test]
fn binary_at_its_defaults_reads_every_step_of_a_dense_take() {
    let demo = recording(TaskId::B, 1000.0);
    let mut memory = InProcess::new(&MemorySpec::defaults(Mode::Binary)).unwrap();
    learn(&mut memory, &demo).unwrap();
    let mut m = memory.memory().clone();
    assert!(m.config().writes_locally());
    let address = |m: &Memory, i: usize| m.location_address(i).unwrap();
    let mut missed = Vec::new();
    for i in 0..m.len() - 1 {
        let (here, next) = (address(&m, i), address(&m, i + 1));
        let read = m.predict(&here).unwrap().state.unwrap().joints;
        let off = (0..6)
            .map(|j| (read[j] - next[j]).abs())
            .fold(0.0, f64::max);
        if off > 1e-9 {
            missed.push(format!(
                "location {i}: step {:.1} levels, read {off:.3}° off the next",
                m.step_distance(&here, &next)
            ));
        }
    }
    assert!(missed.is_empty(), "{}", missed.join("\n"));
}

/// The paper's memory (κ = 0, no conditioning) on the same dense recordings is what issue 9
/// reported: at 100 Hz arithmetic stalls before the end on every task. The test shows that
/// the defaults above are needed, not that any setting would do.
#[test]
fn the_papers_memory_does_not_follow_a_dense_recording_in_arithmetic_mode() {
    for task in TASKS {
        let demo = recording(task, 100.0);
        let spec = MemorySpec::paper(Mode::Arithmetic, 10.0);
        let (rep, _) = follow(&demo, &spec);
        assert!(!rep.reached_end, "{task}: {}", rep.trace_text());
    }
}

/// A memory built to jump (issue 9, item 4): binary at a radius of 40 bits, which spans
/// codes of levels far apart along the path, learnt from the dense 100 Hz recording of
/// task A without conditioning. Some prediction lands far from its query; the memory flags
/// it beyond the limit, and per setting answers it as read (flag), moved back to the limit
/// along the step (clamp), or not at all (refuse); the evaluation counts the flagged steps
/// as jumps and errors.
#[test]
fn a_jumping_binary_memory_flags_clamps_or_refuses_per_setting() {
    let demo = recording(TaskId::A, 100.0);
    let states = trajectory_states(&demo);
    let build = |jump: JumpPolicy| {
        let config = MemoryConfig::paper_builder(Mode::Binary)
            .radius(40.0)
            .jump(jump)
            .build()
            .unwrap();
        let mut m = Memory::new(config).unwrap();
        for s in &states {
            m.observe(s).unwrap();
        }
        m.end_sequence(demo.seq_id);
        m
    };
    let mut flag = build(JumpPolicy::Flag);
    let mut clamp = build(JumpPolicy::Clamp);
    let mut refuse = build(JumpPolicy::Refuse);
    let limit = flag.max_step_limit().unwrap();
    let mut jumps = 0;
    for s in &states {
        let q = s.joints;
        let f = flag.predict_with(&q, PredictOptions::default()).unwrap();
        let c = clamp.predict_with(&q, PredictOptions::default()).unwrap();
        let r = refuse.predict_with(&q, PredictOptions::default()).unwrap();
        let read = f.state.unwrap();
        let step = flag.step_distance(&q, &read.joints);
        match f.jump {
            None => {
                assert!(step <= limit);
                assert_eq!(c.state, f.state);
                assert_eq!(r.state, f.state);
            }
            Some(j) => {
                jumps += 1;
                assert_eq!(j.action, JumpPolicy::Flag);
                assert!(j.step > j.limit && (j.step - step).abs() < 1e-9 && j.limit == limit);
                let clamped = c.state.unwrap();
                assert_eq!(c.jump.map(|j| j.action), Some(JumpPolicy::Clamp));
                let moved = clamp.step_distance(&q, &clamped.joints);
                assert!((moved - limit).abs() < 1e-6 * limit, "{moved} vs {limit}");
                assert_eq!(r.state, None);
                assert_eq!(r.jump.map(|j| j.action), Some(JumpPolicy::Refuse));
            }
        }
    }
    assert!(jumps > 0, "the memory was built to jump");

    // The closed loop counts the flagged jumps as errors.
    let (rep, _) = follow(&demo, &MemorySpec::paper(Mode::Binary, 40.0));
    assert!(rep.jumps > 0, "{}", rep.trace_text());
    assert!(rep.errors >= rep.jumps);
    assert!(!rep.reached_end);
}
