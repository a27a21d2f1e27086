//! The `sim-arm` binary: output formats and exit codes.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use sim_arm::prelude::*;

mod common;
use common::{bad_input, ok, private_daemon, sim_arm, stderr};

#[test]
fn help_documents_exit_codes() {
    let out = ok(&["--help"]);
    assert!(out.contains("Exit codes:"), "{out}");
    assert!(out.contains("2  usage error or bad input"), "{out}");
    for cmd in [
        "fk",
        "record",
        "run",
        "learn",
        "demo",
        "table1",
        "generalise",
    ] {
        assert!(out.contains(cmd), "{cmd}: {out}");
        ok(&[cmd, "--help"]);
    }
}

#[test]
fn fk_prints_the_zero_pose_as_json() {
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["fk", "--joints-deg", "0,0,0,0,0,0"])).unwrap();
    let xyz: Vec<f64> = serde_json::from_value(v["xyz_m"].clone()).unwrap();
    let rpy: Vec<f64> = serde_json::from_value(v["rpy_deg"].clone()).unwrap();
    assert_eq!(xyz, vec![0.0, 0.0, 1.317]);
    assert_eq!(rpy, vec![0.0, 0.0, 0.0]);
    assert_eq!(v["within_limits"], true);
    assert_eq!(v["arm"], "Mitsubishi PA10-6C");

    // The notes' "hand above the table", with a leading minus sign in the list.
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["fk", "--joints-deg", "-0,45,90,0,45,0"])).unwrap();
    let xyz: Vec<f64> = serde_json::from_value(v["xyz_m"].clone()).unwrap();
    assert!(
        (xyz[1] + 0.658).abs() < 1e-3 && (xyz[2] - 0.226).abs() < 1e-3,
        "{xyz:?}"
    );
}

#[test]
fn fk_with_another_arm_file() {
    let arm = Path::new(env!("CARGO_MANIFEST_DIR")).join("arms/planar-3r.toml");
    let arm = arm.to_str().unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["fk", "--arm", arm, "--joints-deg", "0,0,0"])).unwrap();
    let xyz: Vec<f64> = serde_json::from_value(v["xyz_m"].clone()).unwrap();
    assert!((xyz[0] - 0.8).abs() < 1e-12);
    let err = bad_input(&["fk", "--arm", arm, "--joints-deg", "0,0,0,0,0,0"]);
    assert!(err.contains("expected 3 joint values, got 6"), "{err}");
    let err = bad_input(&[
        "fk",
        "--arm",
        "/nonexistent/arm.toml",
        "--joints-deg",
        "0,0,0",
    ]);
    assert!(err.contains("/nonexistent/arm.toml"), "{err}");
}

#[test]
fn bad_input_exits_2_with_a_message() {
    let err = bad_input(&["fk", "--joints-deg", "0,nan,0,0,0,0"]);
    assert!(
        err.contains("joint 2") && err.contains("not a finite number"),
        "{err}"
    );
    let err = bad_input(&["fk", "--joints-deg", "0,inf,0,0,0,0"]);
    assert!(err.contains("not a finite number"), "{err}");
    let err = bad_input(&["fk", "--joints-deg", "0,x,0,0,0,0"]);
    assert!(err.contains("not a number"), "{err}");
    let err = bad_input(&["fk", "--joints-deg", "0,0,0,0,0"]);
    assert!(err.contains("expected 6 joint values, got 5"), "{err}");
    let err = bad_input(&["record", "--task", "F", "--csv", "/tmp/never-written.csv"]);
    assert!(err.contains("unknown task `F`"), "{err}");
    let err = bad_input(&["run", "--in-process", "--from-csv", "/nonexistent/demo.csv"]);
    assert!(err.contains("cannot open /nonexistent/demo.csv"), "{err}");
    let err = bad_input(&["run", "--in-process", "--task", "A", "--radius", "-1"]);
    assert!(err.contains("--radius"), "{err}");
    let err = bad_input(&["run", "--in-process", "--task", "A", "--start-index", "999"]);
    assert!(err.contains("beyond the demonstration"), "{err}");
    let err = bad_input(&["run", "--in-process", "--task", "A", "--from-csv", "x.csv"]);
    assert!(err.contains("cannot be used with"), "{err}");
    let err = bad_input(&["run", "--in-process"]);
    assert!(err.contains("required"), "{err}");
    // Without --in-process the memory is a daemon's: none runs on this domain.
    let nobody = sdm_service::launch::unique_domain("simarm");
    let o = sim_arm(&[
        "run",
        "--task",
        "A",
        "--domain",
        &nobody,
        "--timeout-ms",
        "300",
    ]);
    sdm_service::launch::remove_domain_files(&nobody);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("no sdmd is running on domain \"{nobody}\"")),
        "{}",
        stderr(&o)
    );
    let err = bad_input(&["fly"]);
    assert!(err.contains("unrecognized subcommand"), "{err}");
}

#[test]
fn malformed_csv_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("bad.csv");
    std::fs::write(&csv, "seq_id,i,j1,j2,j3,j4,j5,j6\n1,0,0,0,nan,0,0,0\n").unwrap();
    let err = bad_input(&["run", "--in-process", "--from-csv", csv.to_str().unwrap()]);
    assert!(err.contains("line 2") && err.contains("j3"), "{err}");
    // Parseable, but outside the memory's ±185° joint range.
    std::fs::write(
        &csv,
        "seq_id,i,j1,j2,j3,j4,j5,j6\n1,0,0,10,90,0,40,0\n1,1,0,10,90,200,40,0\n",
    )
    .unwrap();
    let err = bad_input(&["run", "--in-process", "--from-csv", csv.to_str().unwrap()]);
    assert!(
        err.contains("j4") && err.contains("outside its range"),
        "{err}"
    );
}

#[test]
fn record_writes_the_task_as_csv() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.csv");
    let p = path.to_str().unwrap();
    let o = sim_arm(&[
        "record", "--task", "C", "--csv", p, "--seed", "3", "--seq-id", "7",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("samples"), "{}", stderr(&o));
    let arm = ArmModel::pa10_6c();
    let read = read_csv_file(&path, &arm).unwrap();
    assert_eq!(read.len(), 1);
    let expected = TaskSpec::new(TaskId::C)
        .with_seq_id(7)
        .with_seed(3)
        .generate(&arm)
        .unwrap();
    assert_eq!(read[0].seq_id, 7);
    assert_eq!(read[0].samples.len(), expected.samples.len());
    for (a, b) in read[0].samples.iter().zip(&expected.samples) {
        // Bit for bit, except the time, which CSV does not carry.
        assert_eq!(
            (a.seq_id, a.index, a.joints_deg, a.pose),
            (b.seq_id, b.index, b.joints_deg, b.pose)
        );
        assert!(a.t_s.is_nan());
    }
    // Options change the recording: no noise, another dead-band.
    ok(&[
        "record",
        "--task",
        "C",
        "--csv",
        p,
        "--noise-deg",
        "0",
        "--min-step-deg",
        "0",
    ]);
    let quiet = read_csv_file(&path, &arm).unwrap();
    let again = TaskSpec::new(TaskId::C)
        .with_seq_id(1)
        .with_noise_sigma_deg(0.0)
        .with_min_step_deg(0.0)
        .generate(&arm)
        .unwrap();
    assert_eq!(quiet[0].samples.len(), again.samples.len());
    assert_eq!(quiet[0].samples[5].joints_deg, again.samples[5].joints_deg);
    // A file that cannot be created is a runtime failure.
    let o = sim_arm(&["record", "--task", "C", "--csv", "/nonexistent/dir/c.csv"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("/nonexistent/dir/c.csv"));
}

#[test]
fn table1_in_process_csv_has_the_grid() {
    let out = ok(&["table1", "--in-process", "--csv"]);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], sim_arm::table1::CSV_COLUMNS);
    let header: Vec<&str> = lines[0].split(',').collect();
    for col in [
        "task",
        "mode",
        "radius",
        "dist_closest",
        "dist_second",
        "inc_pct",
        "avg_dist",
        "avg_inc_pct",
        "errors",
        "predict_us",
        "paper_errors",
    ] {
        assert!(header.contains(&col), "{col}");
    }
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines[1..].iter().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 18);
    let mut cells = std::collections::BTreeSet::new();
    for r in &rows {
        assert_eq!(r.len(), header.len(), "{r:?}");
        cells.insert((r[col("task")], r[col("mode")], r[col("radius")]));
        let errors: u32 = r[col("errors")].parse().unwrap();
        assert!(errors <= 30, "{r:?}");
        let paper: u32 = r[col("paper_errors")].parse().unwrap();
        assert!(paper <= 30);
        let us: f64 = r[col("predict_us")].parse().unwrap();
        assert!(us > 0.0 && us < 10_000.0, "{r:?}");
        match (r[col("mode")], r[col("radius")]) {
            ("sum-code", _) => assert_eq!(errors, 0, "{r:?}"),
            (_, "10") => assert!(errors <= 1, "{r:?}"),
            _ => {}
        }
    }
    assert_eq!(cells.len(), 18);
    // Radii and tasks can be chosen.
    let out = ok(&[
        "table1",
        "--in-process",
        "--csv",
        "--radius",
        "20",
        "--tasks",
        "C",
        "--modes",
        "sum-code",
    ]);
    assert_eq!(out.lines().count(), 2);
    assert!(out.lines().nth(1).unwrap().starts_with("C,sum-code,20,"));
    // Markdown by default, with the paper's figures in brackets.
    let md = ok(&["table1", "--in-process", "--tasks", "A", "--radius", "10"]);
    assert!(md.contains("## Activation radius r = 10"), "{md}");
    assert!(md.contains("(11.50)"), "{md}");
}

#[test]
fn run_in_process_reports_json_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("run.png");
    let out = ok(&[
        "run",
        "--in-process",
        "--task",
        "B",
        "--start-index",
        "10",
        "--offset-deg",
        "3",
        "--json",
        "--plot",
        png.to_str().unwrap(),
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["mode"], "arithmetic");
    // The radius in force, derived from task B's size (Euclidean range 150° / 27).
    let radius = v["radius"].as_f64().unwrap();
    assert!((4.0..7.0).contains(&radius), "{radius}");
    assert_eq!(v["placement"]["start_index"], 10);
    let r = &v["report"];
    assert_eq!(r["reached_end"], true);
    assert!(r["errors"].as_u64().unwrap() <= 1);
    let steps = r["steps"].as_u64().unwrap() as usize;
    assert_eq!(r["followed"].as_array().unwrap().len(), steps + 1);
    assert_eq!(r["trace"].as_array().unwrap().len(), steps);
    assert!(r["tracking"]["mean_path_err_deg"].as_f64().unwrap() < 1.0);
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));

    // The same from a recorded CSV, in sum-code mode, human-readable with a trace.
    let csv = dir.path().join("a.csv");
    ok(&["record", "--task", "A", "--csv", csv.to_str().unwrap()]);
    let out = ok(&[
        "run",
        "--in-process",
        "--from-csv",
        csv.to_str().unwrap(),
        "--mode",
        "sum-code",
        "--trace",
    ]);
    assert!(out.contains("sum-code r = "), "{out}");
    assert!(out.contains("0 errors, end reached"), "{out}");
    assert!(out.contains("|NB|"), "{out}");
    let err = bad_input(&[
        "run",
        "--in-process",
        "--from-csv",
        csv.to_str().unwrap(),
        "--seq-id",
        "9",
    ]);
    assert!(err.contains("no sequence 9"), "{err}");
}

fn read(path: &Path) -> Vec<Trajectory> {
    read_csv_file(path, &ArmModel::pa10_6c()).unwrap()
}

#[test]
fn record_several_demonstrations_at_a_controller_rate() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demos.csv");
    let p = path.to_str().unwrap();
    let o = sim_arm(&[
        "record",
        "--task",
        "C",
        "--csv",
        p,
        "--demos",
        "3",
        "--variation",
        "5",
        "--rate-hz",
        "50",
        "--seq-id",
        "10",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("3 demonstrations"), "{}", stderr(&o));
    let demos = read(&path);
    assert_eq!(
        demos.iter().map(|d| d.seq_id).collect::<Vec<_>>(),
        vec![10, 11, 12]
    );
    // At 50 Hz and no dead-band a 5–10 s task has hundreds of samples.
    for d in &demos {
        assert!(
            (250..=600).contains(&d.samples.len()),
            "{}",
            d.samples.len()
        );
    }
    // The demonstrations differ: different lengths or different starts.
    let starts: Vec<[f64; sim_arm::MAX_JOINTS]> =
        demos.iter().map(|d| d.samples[0].joints_deg).collect();
    assert!(joint_distance(&starts[0], &starts[1]) > 0.5);
    // A rate of 0 is bad input.
    let err = bad_input(&["record", "--task", "C", "--csv", p, "--rate-hz", "0"]);
    assert!(err.contains("rate"), "{err}");
}

#[test]
fn run_refuses_memory_flags_without_in_process() {
    for flags in [
        &["--mode", "binary"][..],
        &["--radius", "3"],
        &["--folds", "2"],
        &["--read-gain", "1"],
    ] {
        let mut args = vec!["run", "--task", "C", "--domain", "no-such-domain-sim"];
        args.extend_from_slice(flags);
        let err = bad_input(&args);
        assert!(
            err.contains(flags[0]) && err.contains("--in-process"),
            "{err}"
        );
    }
}

#[test]
fn run_from_given_joints_with_a_step_limit_writes_the_followed_states() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("c.csv");
    ok(&["record", "--task", "C", "--csv", csv.to_str().unwrap()]);
    let demo = &read(&csv)[0];
    let start: Vec<String> = demo.samples[3].joints_deg[..6]
        .iter()
        .map(|v| (v + 1.0).to_string())
        .collect();
    let start = start.join(",");
    let out_csv = dir.path().join("followed.csv");
    let out = ok(&[
        "run",
        "--in-process",
        "--from-csv",
        csv.to_str().unwrap(),
        "--mode",
        "sum-code",
        "--start-joints",
        &start,
        "--max-steps",
        "5",
        "--csv-out",
        out_csv.to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(v["placement"].is_null());
    let steps = v["report"]["steps"].as_u64().unwrap();
    assert_eq!(steps, 5, "stopped by --max-steps");
    assert!(v["report"]["start_index"].as_u64().unwrap() >= 2);
    // The followed states: the start, then one per prediction, with record's columns.
    let text = std::fs::read_to_string(&out_csv).unwrap();
    assert!(text.starts_with(sim_arm::CSV_HEADER));
    let followed = read(&out_csv);
    assert_eq!(followed[0].samples.len() as u64, steps + 1);
    let first = followed[0].samples[0].joints_deg;
    let expect: Vec<f64> = start.split(',').map(|s| s.parse().unwrap()).collect();
    assert_eq!(first[..6].to_vec(), expect);
    // Outside the joint limits, or the wrong count: bad input.
    let err = bad_input(&[
        "run",
        "--in-process",
        "--task",
        "C",
        "--start-joints",
        "0,0,0,0,0,999",
    ]);
    assert!(err.contains("joint limits"), "{err}");
    let err = bad_input(&[
        "run",
        "--in-process",
        "--task",
        "C",
        "--start-joints",
        "1,2",
    ]);
    assert!(err.contains("6 values"), "{err}");
}

#[test]
fn learn_refuses_a_row_outside_the_joint_limits_before_streaming() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("bad.csv");
    let mut text = String::from("seq_id,i,j1,j2,j3,j4,j5,j6\n");
    for i in 0..40 {
        let j1 = if i == 20 { 999.0 } else { f64::from(i) };
        text.push_str(&format!("1,{i},{j1},45,90,0,45,0\n"));
    }
    std::fs::write(&csv, text).unwrap();
    // No daemon runs on this domain: the row is refused before anything connects.
    let err = bad_input(&[
        "learn",
        "--from-csv",
        csv.to_str().unwrap(),
        "--domain",
        "no-such-domain-sim-learn",
    ]);
    assert!(err.contains("i = 20") && err.contains("j1 = 999"), "{err}");
    assert!(err.contains("nothing was streamed"), "{err}");
}

#[test]
fn generalise_scores_every_mode_beside_the_baselines() {
    let md = ok(&["generalise", "--task", "C", "--demos", "3"]);
    for method in [
        "arithmetic",
        "binary",
        "sum-code",
        "nearest replay",
        "arc-aligned mean",
        "time-aligned mean",
    ] {
        assert!(
            md.contains(&format!("| C | {method} | 3 |")),
            "{method}: {md}"
        );
    }
    let csv = ok(&[
        "generalise",
        "--task",
        "C,A",
        "--demos",
        "3",
        "--mode",
        "sum-code",
        "--csv",
    ]);
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines[0].starts_with("task,method,runs,dtw_mean_deg"),
        "{csv}"
    );
    // C and A, then all: six methods each (sum-code and five baselines).
    assert_eq!(lines.len(), 1 + 3 * 6, "{csv}");
    assert!(
        lines.iter().any(|l| l.starts_with("all,sum-code,6,")),
        "{csv}"
    );
    let err = bad_input(&["generalise", "--demos", "1"]);
    assert!(err.contains("demos"), "{err}");
}

/// `learn` creates a missing memory with the flags given, hands every sequence a fresh
/// seq_id, refuses an existing memory with other settings, and a k-fold memory is followed
/// through the daemon (the client sends the history).
#[test]
fn learn_creates_checks_and_picks_fresh_seq_ids_through_a_daemon() {
    let daemon = private_daemon();
    let domain = daemon.domain().to_owned();
    let learn = |task: &str, extra: &[&str]| {
        let mut args = vec![
            "learn", "--task", task, "--domain", &domain, "--memory", "e2",
        ];
        args.extend_from_slice(extra);
        sim_arm(&args)
    };
    let o = learn("C", &["--mode", "sum-code", "--folds", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("created memory e2 (sum-code"), "{err}");
    let first: u32 = err
        .split("as seq_id ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("learn prints the seq_id it used");
    // Followed through the daemon with its two folds (the client sends the history): the
    // path of the same memory in this process.
    let over_ipc = ok(&[
        "run", "--task", "C", "--domain", &domain, "--memory", "e2", "--json",
    ]);
    let local = ok(&[
        "run",
        "--task",
        "C",
        "--in-process",
        "--mode",
        "sum-code",
        "--folds",
        "2",
        "--json",
    ]);
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&over_ipc).unwrap(),
        serde_json::from_str(&local).unwrap(),
    );
    assert_eq!(a["folds"], 2);
    assert_eq!(a["mode"], "sum-code");
    assert_eq!(a["report"]["reached_end"], true, "{over_ipc}");
    // The same path, to rounding (the daemon decodes on its side of the wire).
    let path = |v: &serde_json::Value| -> Vec<Vec<f64>> {
        serde_json::from_value(v["report"]["followed"].clone()).unwrap()
    };
    let (pa, pb) = (path(&a), path(&b));
    assert_eq!(pa.len(), pb.len());
    for (x, y) in pa.iter().zip(&pb) {
        assert!(
            x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-9),
            "{x:?} vs {y:?}"
        );
    }
    // The same memory again, without flags: accepted, under another fresh seq_id.
    let o = learn("C", &["--seed", "1"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("created"), "{}", stderr(&o));
    assert!(stderr(&o).contains("as seq_id "), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains(&format!("as seq_id {first} ")),
        "{}",
        stderr(&o)
    );
    // Other settings than the memory has: refused.
    let o = learn("A", &["--mode", "binary"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("exists with other settings"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn demo_in_process_with_folds_covers_the_sequence_tasks() {
    let dir = tempfile::tempdir().unwrap();
    let out = ok(&[
        "demo",
        "--in-process",
        "--folds",
        "2",
        "--modes",
        "sum-code",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(out.contains("(2 folds)"), "{out}");
    for task in ["A", "B", "C", "D", "E"] {
        assert!(
            out.contains(&format!("| {task} | sum-code |")),
            "{task}: {out}"
        );
        let png = std::fs::read(dir.path().join(format!("{task}-sum-code.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    }
}

#[test]
fn table1_with_folds_in_process() {
    let out = ok(&[
        "table1",
        "--in-process",
        "--csv",
        "--folds",
        "2",
        "--tasks",
        "C",
        "--modes",
        "sum-code",
        "--radius",
        "10",
    ]);
    let row = out.lines().nth(1).unwrap();
    assert!(row.starts_with("C,sum-code,10,"), "{out}");
}
