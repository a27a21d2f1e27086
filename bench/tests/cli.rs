#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! The harness works end to end: each subcommand runs on a small workload and prints the
//! documented JSON keys. No timing is asserted (machines are shared and noisy).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn sdm_bench(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sdm-bench"))
        .args(args)
        .env_remove("SDM_BENCH_SDMD")
        .output()
        .expect("run sdm-bench")
}

fn ok_stdout(args: &[&str]) -> String {
    let out = sdm_bench(args);
    assert!(
        out.status.success(),
        "sdm-bench {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

fn json_lines(text: &str) -> Vec<Value> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON ({e}): {l}")))
        .collect()
}

fn has_keys(row: &Value, keys: &[&str]) {
    for k in keys {
        assert!(row.get(k).is_some(), "key {k} missing in {row}");
    }
}

/// The sdmd binary of this build, next to the test's target profile directory
/// (`cargo test --workspace` builds it; `cargo test -p sdm-bench` alone does not).
fn sdmd() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    // target/<profile>/deps/<test> → target/<profile>/sdmd
    let path = exe.parent().and_then(Path::parent).unwrap().join("sdmd");
    assert!(
        path.is_file(),
        "{} is missing: run the tests with cargo test --workspace, which builds it",
        path.display()
    );
    path
}

#[test]
fn engine_json_has_the_documented_keys_for_every_mode() {
    let out = ok_stdout(&[
        "engine",
        "--locations",
        "1000",
        "--json",
        "--samples",
        "200",
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 3, "{out}");
    let modes: Vec<&str> = rows.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    assert_eq!(modes, ["arithmetic", "binary", "sum-code"]);
    for r in &rows {
        has_keys(
            r,
            &[
                "mode",
                "locations",
                "predict_p50_us",
                "predict_p99_us",
                "predict_p999_us",
                "predict_nomean_p50_us",
                "write_p50_us",
                "write_p99_us",
                "bytes_per_location",
                "fill_s",
            ],
        );
        assert_eq!(r["locations"], 1000, "{r}");
        assert!(r["predict_p50_us"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["bytes_per_location"].as_u64().unwrap() > 0, "{r}");
        assert!(r["predict_samples"].as_u64().unwrap() >= 100, "{r}");
    }
}

/// `--snapshot` reloads every memory, rebuilding its search structures in bulk; the run fails
/// if a reloaded memory predicts anything differently from the original.
#[test]
fn engine_snapshot_reloads_every_mode_to_the_same_predictions() {
    let out = ok_stdout(&[
        "engine",
        "--locations",
        "3000",
        "--json",
        "--samples",
        "200",
        "--snapshot",
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 3, "{out}");
    for r in &rows {
        has_keys(
            r,
            &[
                "snapshot_bytes",
                "snapshot_write_ms",
                "snapshot_load_ms",
                "snapshot_predict_p50_us",
                "snapshot_bytes_per_location",
            ],
        );
        assert!(r["snapshot_predict_p50_us"].as_f64().unwrap() > 0.0, "{r}");
        let reloaded = r["snapshot_bytes_per_location"].as_u64().unwrap();
        assert!(
            reloaded > 0 && reloaded <= r["bytes_per_location"].as_u64().unwrap(),
            "{r}"
        );
    }
}

/// `--derived` times memories left at their defaults: each reports the radius it derived
/// from its first demonstration (not the benchmark's default), and is filled all the same.
#[test]
fn engine_derived_reports_the_radius_each_memory_derived() {
    let args = |extra: &[&'static str]| {
        let mut a = vec![
            "engine",
            "--locations",
            "1000",
            "--json",
            "--samples",
            "200",
            "--read-gain",
            "0.8",
        ];
        a.extend_from_slice(extra);
        a
    };
    let given = json_lines(&ok_stdout(&args(&[])));
    let derived = json_lines(&ok_stdout(&args(&["--derived"])));
    assert_eq!((given.len(), derived.len()), (3, 3));
    for (g, d) in given.iter().zip(&derived) {
        assert_eq!(g["mode"], d["mode"]);
        assert_eq!(
            (g["derived"].as_bool(), d["derived"].as_bool()),
            (Some(false), Some(true))
        );
        assert_eq!(d["locations"], 1000, "{d}");
        let (rg, rd) = (g["radius"].as_f64().unwrap(), d["radius"].as_f64().unwrap());
        assert!(
            rd > 0.0 && rd != rg,
            "{}: derived radius {rd}, given {rg}",
            d["mode"]
        );
        assert!(d["predict_p50_us"].as_f64().unwrap() > 0.0, "{d}");
    }
    // A radius and --derived contradict each other.
    let out = sdm_bench(&["engine", "--derived", "--radius", "5"]);
    assert!(!out.status.success());
}

#[test]
fn engine_prints_a_table_by_default() {
    let out = ok_stdout(&[
        "engine",
        "--locations",
        "500",
        "--mode",
        "sum-code",
        "--samples",
        "100",
    ]);
    let mut lines = out.lines();
    let machine = lines.next().unwrap();
    assert!(
        machine.starts_with("# cpu: ") && machine.contains("; simd: "),
        "{out}"
    );
    let header = lines.next().unwrap();
    assert!(header.starts_with("mode"), "{out}");
    assert!(header.contains("predict p50"), "{out}");
    assert!(out.lines().any(|l| l.starts_with("sum-code")), "{out}");
}

#[test]
fn ipc_runs_end_to_end_against_a_real_daemon() {
    let sdmd = sdmd();
    let out = ok_stdout(&[
        "ipc",
        "--samples",
        "200",
        "--warmup",
        "20",
        "--locations",
        "500",
        "--stream",
        "500",
        "--json",
        "--sdmd",
        sdmd.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    let polls: Vec<&str> = rows.iter().map(|r| r["poll"].as_str().unwrap()).collect();
    assert_eq!(polls, ["blocking", "spin"], "{out}");
    for r in &rows {
        has_keys(
            r,
            &[
                "rt_p50_us",
                "rt_p99_us",
                "rt_p999_us",
                "engine_p50_us",
                "overhead_p50_us",
                "stream_states_per_s",
                "pinned",
                "bare_rt_p50_us",
                "bare_rt_p99_us",
                "overhead_to_bare_p50",
            ],
        );
        assert_eq!(r["samples"], 200, "{r}");
        // The bare iceoryx2 floor was measured as often, in turns with the daemon (an echo
        // server answered every request).
        assert_eq!(r["bare_samples"], 200, "{r}");
        let bare = r["bare_rt_p50_us"].as_f64().unwrap();
        assert!(
            bare > 0.0 && bare <= r["bare_rt_p99_us"].as_f64().unwrap(),
            "{r}"
        );
        let ratio = r["overhead_to_bare_p50"].as_f64().unwrap();
        let overhead = r["overhead_p50_us"].as_f64().unwrap();
        assert!(
            (ratio - overhead / bare).abs() <= 0.01 * ratio.max(1.0),
            "{r}"
        );
        assert!(r["locations"].as_u64().unwrap() >= 500, "{r}");
        assert!(r["stream_states_per_s"].as_f64().unwrap() > 0.0, "{r}");
        let p50 = r["rt_p50_us"].as_f64().unwrap();
        let p99 = r["rt_p99_us"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50 <= p99, "{r}");
    }
}

#[test]
fn ipc_times_predicts_that_carry_history_on_a_k_fold_memory() {
    let sdmd = sdmd();
    let out = ok_stdout(&[
        "ipc",
        "--samples",
        "100",
        "--warmup",
        "10",
        "--locations",
        "500",
        "--stream",
        "300",
        "--folds",
        "3",
        "--poll",
        "blocking",
        "--json",
        "--sdmd",
        sdmd.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 1, "{out}");
    assert_eq!(rows[0]["folds"], 3, "{out}");
    assert_eq!(rows[0]["samples"], 100, "{out}");
    assert!(rows[0]["engine_p50_us"].as_f64().unwrap() > 0.0, "{out}");

    // More folds than a request's history can address are refused by the parser.
    let out = sdm_bench(&["ipc", "--folds", "9"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--folds"));
}

#[test]
fn durability_writes_and_recovery_run_on_a_small_memory() {
    let sdmd = sdmd();
    let out = ok_stdout(&[
        "durability",
        "--ops",
        "40",
        "--sizes",
        "1000",
        "--tail",
        "100",
        "--repeats",
        "1",
        "--json",
        "--sdmd",
        sdmd.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    let writes: Vec<&Value> = rows.iter().filter(|r| r["kind"] == "write").collect();
    let recoveries: Vec<&Value> = rows.iter().filter(|r| r["kind"] == "recovery").collect();
    let kinds: Vec<(String, String)> = writes
        .iter()
        .map(|r| (r["path"].to_string(), r["fsync"].to_string()))
        .collect();
    assert_eq!(kinds.len(), 4, "{out}");
    for r in &writes {
        has_keys(r, &["ops_per_s", "p50_us", "p99_us", "dir_bytes", "fs"]);
        assert_eq!(r["ops"], 40, "{r}");
    }
    assert_eq!(recoveries.len(), 1, "{out}");
    let r = recoveries[0];
    has_keys(
        r,
        &[
            "open_snapshot_ms",
            "open_with_tail_ms",
            "snapshot_bytes",
            "log_bytes",
        ],
    );
    assert_eq!(r["locations"], 1000, "{r}");
    assert_eq!(r["tail_records"], 100, "{r}");
    assert!(r["snapshot_bytes"].as_u64().unwrap() > 0, "{r}");
}

#[test]
fn kanerva_json_and_its_workload_file() {
    let dir = tempfile::tempdir().unwrap();
    let workload = dir.path().join("workload.json");
    let out = ok_stdout(&[
        "kanerva",
        "--json",
        "--reads",
        "20",
        "--writes",
        "10",
        "--workload-out",
        workload.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 1, "{out}");
    let r = &rows[0];
    has_keys(
        r,
        &[
            "read_mean_us",
            "read_p50_us",
            "write_mean_us",
            "bit_accuracy",
            "mean_activated_read",
        ],
    );
    assert_eq!(r["locations"], 10_000);
    assert_eq!(r["bits"], 1000);
    assert_eq!(r["radius"], 451);
    assert_eq!(r["noise_bits"], 100);
    let accuracy = r["bit_accuracy"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&accuracy), "{r}");
    let w: Value = serde_json::from_str(&std::fs::read_to_string(&workload).unwrap()).unwrap();
    assert_eq!(w["patterns"].as_array().unwrap().len(), 10);
    assert_eq!(w["reads"].as_array().unwrap().len(), 20);
    let p = w["patterns"][0].as_str().unwrap();
    assert_eq!(p.len(), 1000);
    assert!(p.chars().all(|c| c == '0' || c == '1'));
}

#[test]
fn usage_errors_exit_2_and_failures_exit_1_with_the_cause() {
    let out = sdm_bench(&["engine", "--no-such-option"]);
    assert_eq!(out.status.code(), Some(2));
    let out = sdm_bench(&["ipc", "--sdmd", "/nonexistent/sdmd", "--samples", "10"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/sdmd"), "{err}");
    let out = sdm_bench(&["ipc", "--window", "300"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--window"));
}

#[test]
fn load_runs_clients_writer_and_status_poller_and_loses_nothing() {
    let d = sdmd();
    let out = ok_stdout(&[
        "load",
        "--clients",
        "2",
        "--seconds",
        "1",
        "--lone-seconds",
        "1",
        "--locations",
        "500",
        "--read-threads",
        "1,2",
        "--json",
        "--sdmd",
        d.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 2, "one row per read-threads value: {out}");
    assert_eq!(rows[0]["read_threads"], 1);
    assert_eq!(rows[1]["read_threads"], 2);
    for r in &rows {
        assert!(r["answers_per_s"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["client_p50_us"].as_f64().unwrap() > 0.0, "{r}");
    }
    let r = &rows[1];
    has_keys(
        r,
        &[
            "responses",
            "lost",
            "p50_us",
            "p99_us",
            "max_us",
            "client_min_responses",
            "client_max_responses",
            "lone_p99_us",
            "client_max_p99_us",
            "status_max_ms",
            "rss_start_kb",
            "rss_end_kb",
            "fds_start",
            "fds_end",
            "shm_start",
            "shm_end",
        ],
    );
    assert_eq!(r["clients"], 2);
    assert_eq!(r["lost"], 0, "{r}");
    assert!(r["client_min_responses"].as_u64().unwrap() > 0, "{r}");
    assert!(r["status_requests"].as_u64().unwrap() > 0, "{r}");
    assert!(r["writer_sent"].as_u64().unwrap() > 0, "{r}");
    assert!(r["rss_start_kb"].as_u64().unwrap() > 0, "{r}");
}

#[test]
fn load_cycles_report_the_leak_counters() {
    let d = sdmd();
    let out = ok_stdout(&[
        "load",
        "--cycles",
        "20",
        "--json",
        "--sdmd",
        d.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 1, "{out}");
    let r = &rows[0];
    has_keys(
        r,
        &[
            "cycles",
            "per_cycle_ms",
            "fds_start",
            "fds_end",
            "shm_start",
            "shm_end",
        ],
    );
    assert_eq!(r["cycles"], 20);
    assert_eq!(r["leaked"], false, "{r}");
    assert!(r["fds_start"].as_u64().unwrap() > 0, "{r}");
}

#[test]
fn timeouts_reports_every_condition_and_every_call_times_out() {
    let d = sdmd();
    let out = ok_stdout(&[
        "timeouts",
        "--calls",
        "20",
        "--json",
        "--sdmd",
        d.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 8, "{out}");
    for r in &rows {
        has_keys(
            r,
            &[
                "daemon",
                "poll",
                "timeout_us",
                "calls",
                "timed_out",
                "other",
                "overrun_p50_us",
                "overrun_p99_us",
                "overrun_p999_us",
                "overrun_max_us",
                "within_1ms",
            ],
        );
        assert_eq!(r["other"], 0, "{r}");
        assert_eq!(r["timed_out"], r["calls"], "{r}");
    }
    let conditions: Vec<&str> = rows.iter().filter_map(|r| r["daemon"].as_str()).collect();
    for c in ["paused", "absent", "dead", "connect"] {
        assert_eq!(
            conditions.iter().filter(|&&x| x == c).count(),
            2,
            "{c}: {out}"
        );
    }
}

#[test]
fn loop_runs_ticks_at_a_rate_and_reports_the_back_to_back_figure_beside() {
    let d = sdmd();
    let out = ok_stdout(&[
        "loop",
        "--rate-hz",
        "500",
        "--seconds",
        "0.5",
        "--locations",
        "500",
        "--json",
        "--sdmd",
        d.to_str().unwrap(),
    ]);
    let rows = json_lines(&out);
    assert_eq!(rows.len(), 1, "{out}");
    let r = &rows[0];
    has_keys(
        r,
        &[
            "ticks",
            "misses",
            "late_start_misses",
            "p50_us",
            "p99_us",
            "p999_us",
            "max_us",
            "back_to_back_p50_us",
            "ratio_p50",
            "sdmd_cpu_share",
            "sdmd_idle_cpu_share",
        ],
    );
    assert_eq!(r["ticks"], 250, "{r}");
    assert!(
        r["late_start_misses"].as_u64().unwrap() <= r["misses"].as_u64().unwrap(),
        "{r}"
    );
    assert!(r["p50_us"].as_f64().unwrap() > 0.0, "{r}");
    assert!(r["back_to_back_p50_us"].as_f64().unwrap() > 0.0, "{r}");
}

/// `sdm-bench engine` on a small binary memory with `SDM_SIMD` set to `env` (or unset) and
/// these extra arguments: its JSON rows.
fn engine_rows_at(env: Option<&str>, extra: &[&str]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sdm-bench"));
    cmd.args([
        "engine",
        "--locations",
        "300",
        "--mode",
        "binary",
        "--samples",
        "50",
        "--json",
    ])
    .args(extra)
    .env_remove("SDM_SIMD");
    if let Some(v) = env {
        cmd.env("SDM_SIMD", v);
    }
    cmd.output().expect("run sdm-bench")
}

fn levels_of(out: &Output) -> Vec<(String, String)> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = json_lines(&String::from_utf8_lossy(&out.stdout));
    assert!(!rows.is_empty());
    rows.iter()
        .map(|r| {
            has_keys(r, &["cpu_model", "simd_level", "simd_detected"]);
            (
                r["simd_level"].as_str().unwrap().to_owned(),
                r["simd_detected"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

#[test]
fn the_simd_cap_changes_the_reported_dispatch_level() {
    let free = levels_of(&engine_rows_at(None, &[]));
    let detected = free[0].1.clone();
    assert!(
        free.iter().all(|(l, d)| *l == detected && *d == detected),
        "{free:?}"
    );
    // The flag and the environment variable cap alike; never above what the CPU has.
    let order = ["scalar", "avx2", "avx512"];
    let rank = |l: &str| order.iter().position(|&o| o == l).unwrap();
    for cap in order {
        let want = order[rank(cap).min(rank(&detected))];
        for out in [
            engine_rows_at(None, &["--simd", cap]),
            engine_rows_at(Some(cap), &[]),
        ] {
            let got = levels_of(&out);
            assert!(
                got.iter().all(|(l, d)| l == want && *d == detected),
                "cap {cap}: {got:?}"
            );
        }
    }
    // The flag wins over the environment; the table's header names the level too.
    let got = levels_of(&engine_rows_at(Some("avx512"), &["--simd", "scalar"]));
    assert!(got.iter().all(|(l, _)| l == "scalar"), "{got:?}");
    let table = Command::new(env!("CARGO_BIN_EXE_sdm-bench"))
        .args([
            "--simd",
            "scalar",
            "engine",
            "--locations",
            "300",
            "--mode",
            "binary",
        ])
        .args(["--samples", "50"])
        .env_remove("SDM_SIMD")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.lines()
            .next()
            .unwrap()
            .ends_with(&format!("simd: scalar (detected {detected})")),
        "{text}"
    );
    // A misspelt level is refused with the cause, not silently ignored.
    let bad = engine_rows_at(Some("avx3"), &[]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("SDM_SIMD"));
    assert_eq!(
        engine_rows_at(None, &["--simd", "avx3"]).status.code(),
        Some(2)
    );
}
