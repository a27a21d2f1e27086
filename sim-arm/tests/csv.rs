//! CSV round trips are exact.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use sim_arm::prelude::*;

/// Any finite f64, from all bit patterns (subnormals, -0.0, huge and tiny exponents).
fn finite() -> impl Strategy<Value = f64> {
    any::<u64>()
        .prop_map(f64::from_bits)
        .prop_filter("finite", |v| v.is_finite())
}

fn sample() -> impl Strategy<Value = ([f64; 6], [f64; 3], [f64; 3])> {
    (
        prop::array::uniform6(finite()),
        prop::array::uniform3(finite()),
        prop::array::uniform3(finite()),
    )
}

fn bits(s: &Sample) -> Vec<u64> {
    s.joints_deg
        .iter()
        .chain(&s.pose.xyz_m)
        .chain(&s.pose.rpy_deg)
        .map(|v| v.to_bits())
        .collect()
}

proptest! {
    #[test]
    fn round_trip_is_bit_exact(
        seqs in prop::collection::vec((any::<u32>(), prop::collection::vec(sample(), 0..20)), 1..4),
    ) {
        let mut trajs: Vec<Trajectory> = Vec::new();
        for (seq_id, rows) in seqs {
            if trajs.iter().any(|t| t.seq_id == seq_id) {
                continue;
            }
            let samples = rows
                .into_iter()
                .enumerate()
                .map(|(k, (j, xyz, rpy))| Sample {
                    seq_id,
                    index: u32::try_from(k * 3).unwrap(),
                    t_s: 0.0,
                    joints_deg: sim_arm::joint_slots(&j),
                    pose: Pose::new(xyz, rpy),
                })
                .collect();
            trajs.push(Trajectory { seq_id, samples });
        }
        let mut buf = Vec::new();
        write_csv(&mut buf, &trajs, &ArmModel::pa10_6c()).unwrap();
        let back = read_csv(buf.as_slice(), &ArmModel::pa10_6c()).unwrap();
        let nonempty: Vec<&Trajectory> = trajs.iter().filter(|t| !t.samples.is_empty()).collect();
        prop_assert_eq!(back.len(), nonempty.len());
        for (a, b) in nonempty.iter().zip(&back) {
            prop_assert_eq!(a.seq_id, b.seq_id);
            prop_assert_eq!(a.samples.len(), b.samples.len());
            for (x, y) in a.samples.iter().zip(&b.samples) {
                prop_assert_eq!(x.index, y.index);
                prop_assert_eq!(bits(x), bits(y));
            }
        }
    }
}

#[test]
fn generated_tasks_round_trip_through_a_file() {
    let arm = ArmModel::pa10_6c();
    let trajs: Vec<Trajectory> = TaskId::ALL
        .iter()
        .zip(1..)
        .map(|(&t, id)| {
            TaskSpec::new(t)
                .with_seq_id(id)
                .with_seed(id.into())
                .generate(&arm)
                .unwrap()
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tasks.csv");
    write_csv_file(&path, &trajs, &arm).unwrap();
    let back = read_csv_file(&path, &arm).unwrap();
    assert_eq!(back.len(), trajs.len());
    for (a, b) in trajs.iter().zip(&back) {
        assert_eq!(a.samples.len(), b.samples.len());
        for (x, y) in a.samples.iter().zip(&b.samples) {
            assert_eq!(bits(x), bits(y));
            assert_eq!((x.seq_id, x.index), (y.seq_id, y.index));
        }
    }
}

#[test]
fn missing_file_is_an_open_error() {
    let err = read_csv_file("/nonexistent/x.csv", &ArmModel::pa10_6c()).unwrap_err();
    assert!(matches!(err, sim_arm::ReadCsvError::Open { .. }));
}
