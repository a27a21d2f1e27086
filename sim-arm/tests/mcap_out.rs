//! Runs and recordings as MCAP, read back with the `mcap` crate: topics, schemas, counts and
//! the values of the run that produced them.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;

use sdm_service::engine::Mode;
use sim_arm::eval::{InProcess, MemorySpec, Placement, RunOptions, learn, run_from};
use sim_arm::mcap_out::{
    self, DEMONSTRATION_JOINTS, DEMONSTRATION_POSE, FOLLOWED_JOINTS, FOLLOWED_POSE,
    PREDICTION_JOINTS, from_cdr, msg,
};
use sim_arm::prelude::*;

/// Every message of a file by topic: (schema name, schema encoding, message encoding, log
/// time, data).
type Messages = BTreeMap<String, Vec<(String, String, String, u64, Vec<u8>)>>;

fn read(path: &std::path::Path) -> Messages {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Messages::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        out.entry(m.channel.topic.clone()).or_default().push((
            schema.name.clone(),
            schema.encoding.clone(),
            m.channel.message_encoding.clone(),
            m.log_time,
            m.data.to_vec(),
        ));
    }
    out
}

fn assert_close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len(), "{a:?} vs {b:?}");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol, "{a:?} vs {b:?}");
    }
}

#[test]
fn a_run_reads_back_with_its_topics_schemas_counts_and_values() {
    let arm = ArmModel::pa10_6c();
    let demo = TaskSpec::new(TaskId::C)
        .with_seq_id(1)
        .generate(&arm)
        .unwrap();
    let mut memory = InProcess::new(&MemorySpec::paper(Mode::Arithmetic, 10.0)).unwrap();
    learn(&mut memory, &demo).unwrap();
    let placement = Placement {
        start_index: 3,
        offset_deg: 2.0,
        seed: 5,
    };
    let report = run_from(
        &mut memory,
        &arm,
        &demo,
        &placement,
        &RunOptions::for_demo(&demo),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let counts = mcap_out::write_run(&path, &arm, &demo, &report).unwrap();

    let all = read(&path);
    let expected: BTreeMap<&str, usize> = [
        (DEMONSTRATION_JOINTS, demo.samples.len()),
        (DEMONSTRATION_POSE, demo.samples.len()),
        (FOLLOWED_JOINTS, report.followed.len()),
        (FOLLOWED_POSE, report.followed.len()),
        (PREDICTION_JOINTS, report.trace.len()),
    ]
    .into_iter()
    .collect();
    assert_eq!(counts, expected);
    let got: BTreeMap<&str, usize> = all.iter().map(|(t, v)| (t.as_str(), v.len())).collect();
    assert_eq!(got, expected);
    for (topic, messages) in &all {
        let (schema, schema_encoding, encoding, ..) = &messages[0];
        let want = if topic.ends_with("tool_pose") {
            "geometry_msgs/msg/PoseStamped"
        } else {
            "sensor_msgs/msg/JointState"
        };
        assert_eq!(schema, want);
        assert_eq!(schema_encoding, "ros2msg");
        assert_eq!(encoding, "cdr");
    }

    // Demonstrated joints in radians, stamped at the sample times.
    let names: Vec<String> = arm.joint_names().iter().map(|s| s.to_string()).collect();
    for (s, (.., log_time, data)) in demo.samples.iter().zip(&all[DEMONSTRATION_JOINTS]) {
        let m: msg::JointState = from_cdr(data).unwrap();
        assert_eq!(m.name, names);
        let rad: Vec<f64> = s.joints_deg[..arm.dof()]
            .iter()
            .map(|q| q.to_radians())
            .collect();
        assert_close(&m.position, &rad, 1e-15);
        let t = s.t_s - demo.samples[0].t_s;
        assert_eq!(*log_time, (t * 1e9).round() as u64);
        let stamp_ns =
            u64::from(m.header.stamp.nanosec) + 1_000_000_000 * m.header.stamp.sec as u64;
        assert_eq!(stamp_ns, *log_time);
    }
    // Followed tool poses by forward kinematics.
    for (q, (.., data)) in report.followed.iter().zip(&all[FOLLOWED_POSE]) {
        let m: msg::PoseStamped = from_cdr(data).unwrap();
        assert_eq!(m.header.frame_id, "base");
        let iso = arm.fk_isometry(q).unwrap();
        let p = iso.translation.vector;
        assert_close(
            &[m.pose.position.x, m.pose.position.y, m.pose.position.z],
            &[p.x, p.y, p.z],
            1e-15,
        );
        let o = m.pose.orientation;
        let norm = (o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w).sqrt();
        assert!((norm - 1.0).abs() < 1e-12);
        assert_close(
            &[o.x, o.y, o.z, o.w],
            &[
                iso.rotation.i,
                iso.rotation.j,
                iso.rotation.k,
                iso.rotation.w,
            ],
            1e-15,
        );
    }
    for (q, (.., data)) in report.followed.iter().zip(&all[FOLLOWED_JOINTS]) {
        let m: msg::JointState = from_cdr(data).unwrap();
        let rad: Vec<f64> = q[..arm.dof()].iter().map(|q| q.to_radians()).collect();
        assert_close(&m.position, &rad, 1e-15);
    }
    // Predictions: the predicted joints and the flags in `effort`.
    let dt = mcap_out::run_interval(&demo);
    for (k, (s, (.., log_time, data))) in
        report.trace.iter().zip(&all[PREDICTION_JOINTS]).enumerate()
    {
        let m: msg::JointState = from_cdr(data).unwrap();
        let rad: Vec<f64> = s.predicted.map_or_else(Vec::new, |p| {
            p[..arm.dof()].iter().map(|q| q.to_radians()).collect()
        });
        assert_close(&m.position, &rad, 1e-15);
        let b = |v: bool| f64::from(u8::from(v));
        let flags = [
            b(s.error),
            b(s.skip),
            b(s.jump),
            b(s.fell_back),
            f64::from(s.neighbours),
            f64::from(s.current_index),
            s.predicted_index.map_or(-1.0, f64::from),
        ];
        assert_eq!(m.effort, flags);
        assert_eq!(*log_time, (k as f64 * dt * 1e9).round() as u64);
    }
}

#[test]
fn a_recording_of_several_demonstrations_follows_one_after_the_other() {
    let arm = ArmModel::pa10_6c();
    let demos = TaskSpec::new(TaskId::E).generate_demos(&arm, 2).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rec.mcap");
    let counts = mcap_out::write_recording(&path, &arm, &demos).unwrap();
    let n: usize = demos.iter().map(|d| d.samples.len()).sum();
    assert_eq!(counts[DEMONSTRATION_JOINTS], n);
    let all = read(&path);
    assert_eq!(
        all.keys().collect::<Vec<_>>(),
        [DEMONSTRATION_JOINTS, DEMONSTRATION_POSE]
    );
    let times: Vec<u64> = all[DEMONSTRATION_POSE].iter().map(|m| m.3).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "times go forward");
    // The second demonstration starts 2 s after the first ends.
    let first = &demos[0].samples;
    let end = first[first.len() - 1].t_s - first[0].t_s;
    let second_start = times[first.len()];
    assert_eq!(second_start, ((end + 2.0) * 1e9).round() as u64);
    // Read back as a bag, the file gives the demonstrations they were: as many, each with
    // its samples, joints and times.
    let options = sim_arm::bag::BagOptions {
        topic: DEMONSTRATION_JOINTS.into(),
        ..Default::default()
    };
    let back = sim_arm::bag::read_bag(&path, &arm, &options).unwrap();
    assert_eq!(back.len(), demos.len());
    for (b, d) in back.iter().zip(&demos) {
        assert_eq!(b.samples.len(), d.samples.len());
        for (x, y) in b.samples.iter().zip(&d.samples) {
            assert!(joint_distance(&x.joints_deg, &y.joints_deg) < 1e-9);
            assert!((x.t_s - (y.t_s - d.samples[0].t_s)).abs() < 1e-6);
        }
    }
}

#[test]
fn a_urdf_arm_is_written_in_ros_units_with_its_names_and_base_link() {
    // Five revolute joints and a prismatic one.
    let mut joints = String::new();
    let links = ["root", "l1", "l2", "l3", "l4", "l5", "l6"];
    for k in 0..6 {
        let (kind, limit) = if k == 5 {
            (
                "prismatic",
                r#"<limit lower="0" upper="0.2" effort="1" velocity="0.1"/>"#,
            )
        } else {
            (
                "revolute",
                r#"<limit lower="-3" upper="3" effort="1" velocity="1"/>"#,
            )
        };
        joints.push_str(&format!(
            r#"<joint name="q{k}" type="{kind}"><parent link="{}"/><child link="{}"/>
               <origin xyz="0 0 0.1" rpy="0.1 0 0"/><axis xyz="0 1 0"/>{limit}</joint>"#,
            links[k],
            links[k + 1]
        ));
    }
    let links: String = links
        .iter()
        .map(|l| format!(r#"<link name="{l}"/>"#))
        .collect();
    let urdf = format!(r#"<robot name="six">{links}{joints}</robot>"#);
    let arm = ArmModel::from_urdf_str(&urdf, &sim_arm::ChainEnds::default()).unwrap();
    let qs: [[f64; 6]; 2] = [
        [10.0, 20.0, 30.0, -40.0, 50.0, 125.0],
        [11.0, 21.0, 31.0, -41.0, 51.0, 130.0],
    ];
    let samples = qs
        .iter()
        .enumerate()
        .map(|(i, q)| Sample::from_joints(&arm, 7, i as u32, f64::NAN, *q).unwrap())
        .collect();
    let t = Trajectory { seq_id: 7, samples };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("six.mcap");
    mcap_out::write_recording(&path, &arm, std::slice::from_ref(&t)).unwrap();
    let all = read(&path);
    for (k, (q, (.., log_time, data))) in qs.iter().zip(&all[DEMONSTRATION_JOINTS]).enumerate() {
        let m: msg::JointState = from_cdr(data).unwrap();
        assert_eq!(m.name, ["q0", "q1", "q2", "q3", "q4", "q5"]);
        let mut want: Vec<f64> = q[..5].iter().map(|v| v.to_radians()).collect();
        want.push(q[5] / 1000.0);
        assert_close(&m.position, &want, 1e-15);
        // No sample times: index × 0.125 s.
        assert_eq!(*log_time, k as u64 * 125_000_000);
    }
    for (.., data) in &all[DEMONSTRATION_POSE] {
        let m: msg::PoseStamped = from_cdr(data).unwrap();
        assert_eq!(m.header.frame_id, "root");
    }
}
