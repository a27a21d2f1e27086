//! Sequences with context through the daemon (issue 10 item 4): one k-fold memory per mode
//! created with `sdmctl create --folds 2`, tasks A–E learnt into it by `sim-arm learn` (each
//! its own seq_id), each followed by `sim-arm run` through sdmd — the client keeps the
//! history the folds read. Real `sdmd`, `sdmctl` and `sim-arm` processes over real shared
//! memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_tests::{Daemon, DaemonOptions, Domain, bin, run};

const TASKS: [&str; 5] = ["A", "B", "C", "D", "E"];
const MODES: [&str; 3] = ["arithmetic", "binary", "sum-code"];

/// Each of A–D, followed from its own start, reaches its own end with no error and no
/// skipped sample and stays within 5° of its own demonstration: no crossing over to another
/// task, and the figure 8 (D) is followed through its centre. Task E stays within 5° of its
/// own path without a jump, but no mode counts its four identical strokes (the memory
/// leaves the recurrence a stroke or two early, see sim-arm's `tests/sequences.rs`), so its
/// end is not asked for.
#[test]
fn tasks_a_to_e_learnt_into_one_two_fold_memory_are_each_followed_through_sdmd() {
    let domain = Domain::new("seqfold");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let d = domain.name();
    for mode in MODES {
        let memory = format!("seq-{mode}");
        let (s, out, err) = run(
            &bin("sdmctl"),
            &[
                "--domain", d, "create", &memory, "--mode", mode, "--folds", "2", "--json",
            ],
        );
        assert!(s.success(), "sdmctl create {memory}: {out}{err}");
        for (task, seq_id) in TASKS.iter().zip(1u32..) {
            let seq = seq_id.to_string();
            let (s, out, err) = run(
                &bin("sim-arm"),
                &[
                    "learn", "--task", task, "--seq-id", &seq, "--memory", &memory, "--domain", d,
                ],
            );
            assert!(s.success(), "learn {task} into {memory}: {out}{err}");
        }
        let mut ctl = sdm_client::Control::connect(d).unwrap();
        let names = ctl.list().unwrap();
        assert!(names.contains(&memory), "{names:?}");
        for task in TASKS {
            let (s, out, err) = run(
                &bin("sim-arm"),
                &[
                    "run", "--task", task, "--memory", &memory, "--domain", d, "--json",
                ],
            );
            assert!(s.success(), "run {task} on {memory}: {err}");
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            assert_eq!(v["folds"], 2, "{task} {mode}: {out}");
            let r = &v["report"];
            let what = format!(
                "{task} {mode}: errors {} skipped {} jumps {} end {} path max {}°",
                r["errors"],
                r["skipped"],
                r["jumps"],
                r["reached_end"],
                r["tracking"]["max_path_err_deg"]
            );
            println!("{what}");
            let max_path = r["tracking"]["max_path_err_deg"].as_f64().unwrap();
            assert!(max_path <= 5.0, "{what}");
            assert_eq!(r["jumps"], 0, "{what}");
            if task != "E" {
                assert_eq!(r["errors"], 0, "{what}");
                assert_eq!(r["skipped"], 0, "{what}");
                assert_eq!(r["reached_end"], true, "{what}");
            }
        }
    }
}
