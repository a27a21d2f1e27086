//! Every mode learns a smooth trajectory and follows it in closed loop (issue: engine).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{distance_to_path, learn, offset, run, trajectory};
use sdm_service::engine::{Memory, MemoryConfig, Mode, Read, Storage};

fn configs() -> Vec<(&'static str, MemoryConfig)> {
    let b = |mode| MemoryConfig::paper_builder(mode);
    vec![
        (
            "arithmetic r=0.5",
            b(Mode::Arithmetic).radius(0.5).build().unwrap(),
        ),
        (
            "binary single-bit r=3",
            b(Mode::Binary)
                .radius(3.0)
                .read(Read::Majority)
                .build()
                .unwrap(),
        ),
        (
            "binary counters r=3",
            b(Mode::Binary)
                .radius(3.0)
                .read(Read::Majority)
                .storage(Storage::Counters)
                .build()
                .unwrap(),
        ),
        (
            "sum-code mean r=10",
            b(Mode::SumCode).radius(10.0).build().unwrap(),
        ),
        (
            "sum-code majority r=10",
            b(Mode::SumCode)
                .radius(10.0)
                .read(Read::Majority)
                .build()
                .unwrap(),
        ),
        (
            "sum-code counters r=10",
            b(Mode::SumCode)
                .radius(10.0)
                .storage(Storage::Counters)
                .build()
                .unwrap(),
        ),
    ]
}

#[test]
fn every_mode_follows_a_learnt_path_from_its_first_sample_without_errors() {
    let demo = trajectory(3, 200);
    for (name, config) in configs() {
        let mut memory = Memory::new(config).unwrap();
        learn(&mut memory, &demo);
        let report = run(&mut memory, &demo, &demo[0].joints);
        assert_eq!(
            report.errors,
            0,
            "{name}: errors in {:?}",
            report
                .steps
                .iter()
                .filter(|s| s.error)
                .map(|s| s.current_index)
                .collect::<Vec<_>>()
        );
        assert!(
            report.reached_end,
            "{name}: did not reach the end after {} steps",
            report.steps.len()
        );
        let seq = report
            .steps
            .iter()
            .filter_map(|s| s.predicted)
            .all(|s| s.seq_id == 3);
        assert!(seq, "{name}: predictions carry the sequence id");
    }
}

#[test]
fn every_mode_converges_onto_the_path_from_a_perturbed_start() {
    let demo = trajectory(3, 200);
    for (name, config) in configs() {
        let mut memory = Memory::new(config).unwrap();
        learn(&mut memory, &demo);
        for (k, deg) in [(0usize, 3.0), (60, 4.0), (120, -3.0)] {
            let start = offset(&demo[k].joints, deg);
            assert!(
                distance_to_path(&demo, &start) > 2.0,
                "the start is off the path"
            );
            let report = run(&mut memory, &demo, &start);
            assert!(
                report.reached_end,
                "{name}: from sample {k} + {deg}° the end was not reached"
            );
            // After a few steps every query lies on the learnt path (within quantisation).
            let late = report.steps.iter().skip(5);
            for step in late {
                let d = distance_to_path(&demo, &step.query);
                assert!(
                    d < 0.5,
                    "{name}: from {k}: {d}° off the path at sample {}",
                    step.current_index
                );
            }
        }
    }
}
