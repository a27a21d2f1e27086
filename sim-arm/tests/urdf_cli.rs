//! `--arm robot.urdf` on the command line: fk for any joint count, learn → run through sdmd
//! for a 6- and a 7-joint URDF, the joint-count refusal, and runs written as MCAP.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

mod common;
use common::{bad_input, ok, private_daemon, sim_arm, stderr};

/// A URDF shipped in `sim-arm/urdf/`.
fn shipped_urdf(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("urdf")
        .join(file)
        .to_str()
        .unwrap()
        .to_owned()
}

fn pa10_urdf() -> String {
    shipped_urdf("pa10_6c.urdf")
}

/// A 7-joint arm (alternating z and y axes, 0.2 m apart) with a hand, written to `dir`.
fn seven_joint_urdf(dir: &Path) -> PathBuf {
    let links = ["l0", "l1", "l2", "l3", "l4", "l5", "l6", "l7"];
    let mut body: String = links
        .iter()
        .map(|l| format!(r#"<link name="{l}"/>"#))
        .collect();
    for k in 0..7 {
        let axis = if k % 2 == 0 { "0 0 1" } else { "0 1 0" };
        body.push_str(&format!(
            r#"<joint name="a{}" type="revolute"><parent link="{}"/><child link="{}"/>
               <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="{axis}"/>
               <limit lower="-2.9" upper="2.9" effort="80" velocity="2.0"/></joint>"#,
            k + 1,
            links[k],
            links[k + 1]
        ));
    }
    let path = dir.join("seven.urdf");
    std::fs::write(
        &path,
        format!(r#"<?xml version="1.0"?><robot name="seven">{body}</robot>"#),
    )
    .unwrap();
    path
}

#[test]
fn fk_of_the_pa10_urdf_shows_its_joint_names_and_the_dh_pose() {
    let urdf = pa10_urdf();
    let a: serde_json::Value = serde_json::from_str(&ok(&[
        "fk",
        "--arm",
        &urdf,
        "--joints-deg",
        "0,45,90,0,45,0",
    ]))
    .unwrap();
    let b: serde_json::Value =
        serde_json::from_str(&ok(&["fk", "--joints-deg", "0,45,90,0,45,0"])).unwrap();
    assert_eq!(
        a["joint_names"],
        serde_json::json!(["S1", "S2", "E1", "E2", "W1", "W2"])
    );
    assert_eq!(b["joint_names"], a["joint_names"]);
    for k in 0..3 {
        let (x, y) = (
            a["xyz_m"][k].as_f64().unwrap(),
            b["xyz_m"][k].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-12, "{a} vs {b}");
    }
}

/// Two takes of a reach with all seven joints moving (minimum-jerk, 80 samples each, the
/// second a few degrees off the first), as the joint-only CSV (`seq_id,i,j1,…,j7`) whose
/// poses sim-arm computes itself.
fn seven_joint_takes(dir: &Path) -> PathBuf {
    let from = [-40.0, 10.0, 20.0, -30.0, 15.0, 40.0, -10.0];
    let to = [35.0, 55.0, -25.0, 40.0, -20.0, -15.0, 30.0];
    let mut csv = String::from("seq_id,i,j1,j2,j3,j4,j5,j6,j7\n");
    for (seq, shift) in [(1, 0.0), (2, 3.0)] {
        for i in 0..80 {
            let s = f64::from(i) / 79.0;
            let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            let row: Vec<String> = (0..7)
                .map(|j| {
                    let off = shift * (1.0 - p) * if j % 2 == 0 { 1.0 } else { -1.0 };
                    (from[j] + p * (to[j] - from[j]) + off).to_string()
                })
                .collect();
            csv.push_str(&format!("{seq},{i},{}\n", row.join(",")));
        }
    }
    let path = dir.join("seven.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

#[test]
fn fk_takes_a_seven_joint_urdf_and_the_tasks_are_carried_over_to_it() {
    let dir = tempfile::tempdir().unwrap();
    let seven = seven_joint_urdf(dir.path());
    let seven = seven.to_str().unwrap();
    let json: serde_json::Value = serde_json::from_str(&ok(&[
        "fk",
        "--arm",
        seven,
        "--joints-deg",
        "0,0,0,0,0,0,0",
    ]))
    .unwrap();
    assert_eq!(json["joint_names"].as_array().unwrap().len(), 7);
    assert!(
        (json["xyz_m"][2].as_f64().unwrap() - 1.4).abs() < 1e-12,
        "{json}"
    );
    assert_eq!(json["within_limits"], true);
    // The built-in tasks are the PA10-6C's, carried over to the seven joints: the U is
    // recorded, learnt and followed from a perturbed start to its end.
    let run: serde_json::Value = serde_json::from_str(&ok(&[
        "run",
        "--in-process",
        "--task",
        "C",
        "--arm",
        seven,
        "--start-index",
        "3",
        "--offset-deg",
        "2",
        "--json",
    ]))
    .unwrap();
    assert_eq!(run["report"]["reached_end"], true, "{}", run["report"]);
    assert_eq!(run["report"]["jumps"], 0);
    assert!(run["report"]["demo_samples"].as_u64().unwrap() > 20);
}

/// DESIGN §16: a 7-joint arm end to end through sdmd. `learn` creates a memory of seven
/// joints from the arm, `run` follows it from a perturbed start to the end of the take and
/// writes the run as CSV (seven joint columns) and MCAP (seven joint names); a six-joint
/// memory refuses the arm before anything is streamed. (Across a daemon restart:
/// `tests/tests/daemon.rs`.)
#[test]
fn a_seven_joint_urdf_learns_and_follows_through_sdmd() {
    let dir = tempfile::tempdir().unwrap();
    let seven = seven_joint_urdf(dir.path());
    let seven = seven.to_str().unwrap();
    let takes = seven_joint_takes(dir.path());
    let takes = takes.to_str().unwrap();
    let daemon = private_daemon();
    let domain = daemon.domain().to_owned();
    let o = sim_arm(&[
        "learn",
        "--arm",
        seven,
        "--from-csv",
        takes,
        "--domain",
        &domain,
        "--memory",
        "u7",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut backend = sim_arm::daemon::DaemonBackend::connect_via(
        &domain,
        None,
        "u7",
        std::time::Duration::from_secs(10),
    )
    .unwrap();
    assert_eq!(backend.joints(), 7);
    assert_eq!(backend.client().settings().joints, Some(7));
    drop(backend);

    let csv = dir.path().join("followed.csv");
    let mcap = dir.path().join("run.mcap");
    let out = ok(&[
        "run",
        "--arm",
        seven,
        "--from-csv",
        takes,
        "--seq-id",
        "1",
        "--domain",
        &domain,
        "--memory",
        "u7",
        "--start-index",
        "3",
        "--offset-deg",
        "2",
        "--json",
        "--csv-out",
        csv.to_str().unwrap(),
        "--mcap",
        mcap.to_str().unwrap(),
    ]);
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    let report = &json["report"];
    assert_eq!(report["reached_end"], true, "{out}");
    let followed = report["followed"].as_array().unwrap();
    assert!(followed.len() > 10, "{out}");
    assert!(
        followed.iter().all(|q| q.as_array().unwrap().len() == 7),
        "every followed state has seven joints: {out}"
    );
    let header = std::fs::read_to_string(&csv).unwrap();
    assert!(
        header.starts_with("seq_id,i,j1,j2,j3,j4,j5,j6,j7,x,y,z,roll,pitch,yaw\n"),
        "{header}"
    );
    let bytes = std::fs::read(&mcap).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/followed/joint_states")
        .collect();
    assert_eq!(messages.len(), followed.len());
    // Each JointState names the seventh joint (CDR strings are stored as they are).
    assert!(
        messages
            .iter()
            .all(|m| m.data.windows(3).any(|w| w == b"a7\0")),
        "every followed JointState carries a7"
    );

    // A memory of six joints refuses the arm, naming both counts, and learns nothing.
    ok(&[
        "learn", "--task", "C", "--domain", &domain, "--memory", "u6", "--mode", "sum-code",
    ]);
    let err = bad_input(&[
        "learn",
        "--arm",
        seven,
        "--from-csv",
        takes,
        "--domain",
        &domain,
        "--memory",
        "u6",
    ]);
    assert!(
        err.contains("the memory u6 has 6 joints and the arm seven has 7"),
        "{err}"
    );
}

#[test]
fn urdf_problems_are_bad_input_with_their_reason() {
    let dir = tempfile::tempdir().unwrap();
    let xacro = dir.path().join("arm.urdf.xacro");
    std::fs::write(
        &xacro,
        r#"<robot name="x" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:include filename="a.xacro"/></robot>"#,
    )
    .unwrap();
    let err = bad_input(&["fk", "--arm", xacro.to_str().unwrap(), "--joints-deg", "0"]);
    assert!(err.contains("does not process xacro"), "{err}");
    let urdf = pa10_urdf();
    let err = bad_input(&[
        "fk",
        "--arm",
        &urdf,
        "--tip-link",
        "nowhere",
        "--joints-deg",
        "0,0,0,0,0,0",
    ]);
    assert!(
        err.contains("the tip link nowhere is not in the URDF"),
        "{err}"
    );
    // A shorter chain by --tip-link: three joints.
    let json: serde_json::Value = serde_json::from_str(&ok(&[
        "fk",
        "--arm",
        &urdf,
        "--tip-link",
        "e1_link",
        "--joints-deg",
        "0,0,0",
    ]))
    .unwrap();
    assert_eq!(json["joint_names"], serde_json::json!(["S1", "S2", "E1"]));
    let toml = Path::new(env!("CARGO_MANIFEST_DIR")).join("arms/pa10-6c.toml");
    let err = bad_input(&[
        "fk",
        "--arm",
        toml.to_str().unwrap(),
        "--base-link",
        "base_link",
        "--joints-deg",
        "0,0,0,0,0,0",
    ]);
    assert!(err.contains("is a TOML arm"), "{err}");
}

/// The PA10-6C's URDF through sdmd: learn creates a memory whose joint ranges are the URDF's
/// limits, joint by joint (±177° … ±255°), run follows it from a perturbed start to the end and writes the run as
/// MCAP.
#[test]
fn a_urdf_arm_learns_and_runs_through_sdmd_and_writes_mcap() {
    let daemon = private_daemon();
    let domain = daemon.domain().to_owned();
    let urdf = pa10_urdf();
    let o = sim_arm(&[
        "learn", "--arm", &urdf, "--task", "C", "--domain", &domain, "--memory", "u6", "--mode",
        "sum-code",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("run.mcap");
    let out = ok(&[
        "run",
        "--arm",
        &urdf,
        "--task",
        "C",
        "--domain",
        &domain,
        "--memory",
        "u6",
        "--start-index",
        "2",
        "--offset-deg",
        "3",
        "--json",
        "--mcap",
        mcap.to_str().unwrap(),
    ]);
    let json: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(json["report"]["reached_end"], true, "{out}");
    let bytes = std::fs::read(&mcap).unwrap();
    let followed = json["report"]["followed"].as_array().unwrap().len();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| m.as_ref().unwrap().channel.topic == "/followed/joint_states")
        .count();
    assert_eq!(n, followed);
    // The memory's joint ranges are the URDF's limits, joint by joint.
    let mut backend = sim_arm::daemon::DaemonBackend::connect_via(
        &domain,
        None,
        "u6",
        std::time::Duration::from_secs(10),
    )
    .unwrap();
    let settings = backend.client().settings();
    let limits = [177.0, 91.0, 137.0, 255.0, 165.0, 255.0];
    let want: Vec<_> = limits.iter().map(|&l| Some((-l, l, 0.1))).collect();
    assert_eq!(settings.per_joint, want);
}

/// DESIGN §16 "tasks for any joint count": on a 7-joint arm that is not the PA10-6C (the
/// Panda's kinematics) every subcommand that takes a task runs: `record` writes seven joint
/// columns and says the task is carried over, `table1` reports seven joint codes and
/// reaches each demonstration's end in some cell, `generalise` follows held-out takes and
/// `demo` plots a run per task and mode.
#[test]
fn the_built_in_tasks_run_on_a_seven_joint_arm_in_every_subcommand() {
    let dir = tempfile::tempdir().unwrap();
    let panda = shipped_urdf("panda_arm.urdf");
    let csv = dir.path().join("e.csv");
    let o = sim_arm(&[
        "record",
        "--arm",
        &panda,
        "--task",
        "E",
        "--csv",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("carried"), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.starts_with("seq_id,i,j1,j2,j3,j4,j5,j6,j7,x,"),
        "{}",
        &text[..80]
    );
    assert!(text.lines().count() > 30);

    let table = ok(&[
        "table1",
        "--in-process",
        "--arm",
        &panda,
        "--tasks",
        "A,C",
        "--radius",
        "10",
    ]);
    assert!(
        table.contains("7 natural-binary joint codes, one per joint's range"),
        "{table}"
    );
    let rows: Vec<&str> = table.lines().filter(|l| l.starts_with("| A |")).collect();
    assert_eq!(rows.len(), 3, "{table}");

    let grid = ok(&["generalise", "--arm", &panda, "--task", "C", "--demos", "3"]);
    let all = grid
        .lines()
        .find(|l| l.starts_with("| C | arithmetic |"))
        .unwrap_or_else(|| panic!("{grid}"));
    // Every held-out take of the U reaches its goal in arithmetic mode.
    assert!(all.contains("| 3/3 |"), "{all}");

    let out = dir.path().join("demo");
    let o = sim_arm(&[
        "demo",
        "--arm",
        &panda,
        "--in-process",
        "--tasks",
        "C",
        "--modes",
        "arithmetic,sum-code",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for mode in ["arithmetic", "sum-code"] {
        let png = out.join(format!("C-{mode}.png"));
        assert!(std::fs::metadata(&png).unwrap().len() > 10_000, "{png:?}");
    }
}
