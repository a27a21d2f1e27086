//! The arm and the daemon as separate processes on separate cores, over real shared memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::{Command, Stdio};
use std::time::Duration;

use sdm_client::Client;
use sdm_tests::{Daemon, DaemonOptions, Domain, bin, pin_command};

fn cpus_allowed(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap()
        .lines()
        .find_map(|l| {
            l.strip_prefix("Cpus_allowed_list:")
                .map(|v| v.trim().to_owned())
        })
        .unwrap()
}

/// `sdmd` on CPU 0, `sim-arm` on CPU 1: tasks A, B and C are learnt (one memory per task and
/// mode) and followed from the start and from six perturbed placements (2, 3.5 and 5° off
/// the first sample and off the middle one).
///
/// Bounds, and why:
/// - errors: at r = 10 at most one per run in arithmetic and binary mode (the paper's worst
///   at that radius, Table I), none in sum-code mode; every run reaches the end.
/// - tracking: the followed states lie on the demonstrated joint path (samples joined
///   linearly) within 1° on average — predictions are decoded at 0.1° resolution, and the
///   arithmetic mean lands between samples — and never farther than the 5° the arm was put
///   off it; at the tool, 5° at the PA10's reach of about 0.93 m is at most 81 mm, so the
///   tool may be off by at most 40 mm and 5 mm on average.
#[test]
fn sim_arm_on_one_core_follows_tasks_learnt_by_sdmd_on_the_other() {
    let cpus = std::thread::available_parallelism().map_or(1, usize::from);
    assert!(
        cpus >= 2,
        "this test needs two cores, the machine offers {cpus}"
    );
    let domain = Domain::new("twocore");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(
        domain.name(),
        &dir.path().join("data"),
        &DaemonOptions {
            cpu: Some(0),
            ..DaemonOptions::default()
        },
    );
    assert_eq!(cpus_allowed(daemon.pid()), "0", "sdmd is pinned to CPU 0");

    let out = dir.path().join("plots");
    let mut cmd = Command::new(bin("sim-arm"));
    cmd.args(["demo", "--domain", domain.name(), "--json", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    pin_command(&mut cmd, 1);
    let child = cmd.spawn().unwrap();
    assert_eq!(cpus_allowed(child.id()), "1", "sim-arm is pinned to CPU 1");
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "sim-arm demo: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(v["private_daemon"], false, "it used our daemon");
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 3 * 3 * 7, "3 tasks × 3 modes × 7 placements");
    for r in runs {
        let what = format!("{} {} from {}", r["task"], r["mode"], r["placement"]);
        let errors = r["errors"].as_u64().unwrap();
        let allowed = if r["mode"] == "sum-code" { 0 } else { 1 };
        assert!(errors <= allowed, "{what}: {errors} errors");
        assert_eq!(r["reached_end"], true, "{what}: the end was not reached");
        let f = |k: &str| r[k].as_f64().unwrap();
        assert!(
            f("mean_path_err_deg") <= 1.0,
            "{what}: {}°",
            f("mean_path_err_deg")
        );
        assert!(
            f("max_path_err_deg") <= 5.0 + 1e-9,
            "{what}: {}°",
            f("max_path_err_deg")
        );
        assert!(
            f("mean_tcp_err_mm") <= 5.0,
            "{what}: {} mm",
            f("mean_tcp_err_mm")
        );
        assert!(
            f("max_tcp_err_mm") <= 40.0,
            "{what}: {} mm",
            f("max_tcp_err_mm")
        );
    }
    // Perturbed placements are there, at the start and midway.
    assert!(
        runs.iter()
            .filter(|r| r["offset_deg"].as_f64() > Some(0.0))
            .count()
            >= 5 * 9
    );
    assert!(runs.iter().any(|r| r["start_index"].as_u64() > Some(0)));

    // Each task and mode had its own memory in the daemon, learnt completely.
    let mut control = sdm_client::Control::connect(domain.name()).unwrap();
    let names = control.list().unwrap();
    for task in ["A", "B", "C"] {
        for mode in ["arithmetic", "binary", "sum-code"] {
            let name = format!("demo-{task}-{mode}");
            assert!(names.contains(&name), "{name} in {names:?}");
            let mut c = Client::builder()
                .domain(domain.name())
                .memory(&name)
                .connect()
                .unwrap();
            let s = c.stats().unwrap();
            assert!(
                s.writes >= 30 && s.stream_gaps == 0 && s.errors_refused == 0,
                "{name}: {s:?}"
            );
        }
    }
    let plots = std::fs::read_dir(&out).unwrap().count();
    assert_eq!(plots, 9, "one plot per memory");
}

/// After `sim-arm learn --task A` and a kill -9 of the daemon, the restarted daemon has the
/// same writes and gives identical predictions.
#[test]
fn what_sim_arm_learnt_survives_a_kill_9_of_the_daemon() {
    let domain = Domain::new("learnkill");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let status = Command::new(bin("sim-arm"))
        .args(["learn", "--task", "A", "--domain", domain.name()])
        .status()
        .unwrap();
    assert!(status.success());
    let demo = sim_arm::TaskSpec::new(sim_arm::TaskId::A)
        .with_seq_id(1)
        .generate(&sim_arm::ArmModel::pa10_6c())
        .unwrap();
    let probes: Vec<[f64; 8]> = demo
        .samples
        .iter()
        .map(|s| {
            let mut q = s.joints_deg;
            q[s.index as usize % 6] += 1.5;
            q
        })
        .collect();
    let answers = |client: &mut Client| -> Vec<_> {
        probes
            .iter()
            .map(|q| {
                let p = client.predict(q).unwrap();
                (
                    p.state,
                    p.neighbours,
                    p.nearest,
                    p.second_nearest,
                    p.mean_distance,
                    p.fell_back,
                )
            })
            .collect()
    };
    let mut client = Client::builder()
        .domain(domain.name())
        .timeout(Duration::from_secs(20))
        .connect()
        .unwrap();
    let before = client.stats().unwrap();
    // What the engine's default memory writes of the demonstration (it conditions the
    // stream; the sequence's last sample is written when the sequence ends).
    let mut model = sdm_service::engine::Memory::new(sdm_tests::arm_config()).unwrap();
    for s in sim_arm::eval::trajectory_states(&demo) {
        model.observe(&s).unwrap();
    }
    model.end_sequence(demo.seq_id);
    assert_eq!(before.writes, model.history().writes);
    let expected = answers(&mut client);

    daemon.kill();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let after = client.stats().unwrap();
    assert_eq!(after.writes, before.writes);
    assert_eq!(after.locations, before.locations);
    assert_eq!(answers(&mut client), expected);
}
