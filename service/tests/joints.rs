//! The joint count is a memory's setting (DESIGN §16): 1 to 8 joints, fixed at creation,
//! kept in snapshots and the log; a state with another count is a wrong dimension; and the
//! slots past a memory's count carry nothing, so a six-joint memory is what it always was.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use sdm_service::durability::{DurableMemory, SimDisk};
use sdm_service::engine::{
    MAX_JOINTS, Memory, MemoryConfig, Mode, PredictError, Prediction, State, Storage, WriteError,
};

/// A smooth path of `n` samples in `joints` joints (about 1.5° per sample in each).
fn path(seq_id: u32, joints: usize, n: u32) -> Vec<State> {
    (0..n)
        .map(|i| {
            let t = f64::from(i) / f64::from(n - 1);
            let q: Vec<f64> = (0..joints)
                .map(|j| {
                    let phase = j as f64 * 0.7;
                    -50.0 + 90.0 * t + 15.0 * (std::f64::consts::PI * t + phase).sin()
                })
                .collect();
            let pose = [0.3 + 0.2 * t, -0.4, 0.5, 10.0, 20.0 * t, 30.0];
            State::from_slice(seq_id, i, &q, pose).unwrap()
        })
        .collect()
}

/// Streams a take and ends it (a memory at its defaults sets its scale from its first take).
fn learn(m: &mut Memory, take: &[State]) {
    common::learn(m, take);
    assert!(m.end_sequence(take[0].seq_id));
}

fn memory(mode: Mode, joints: u32, storage: Storage) -> Memory {
    let config = MemoryConfig::builder(mode)
        .joints(joints)
        .storage(storage)
        .build()
        .unwrap();
    Memory::new(config).unwrap()
}

#[test]
fn a_memory_of_each_joint_count_learns_and_follows_its_path() {
    for joints in 1..=MAX_JOINTS as u32 {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            for storage in [Storage::SingleBit, Storage::Counters] {
                if mode == Mode::Arithmetic && storage == Storage::Counters {
                    continue;
                }
                let demo = path(1, joints as usize, 60);
                let mut m = memory(mode, joints, storage);
                learn(&mut m, &demo);
                assert_eq!(m.joint_count(), joints as usize);
                let start = common::offset(&demo[0].joints, 1.0);
                let start: Vec<f64> = start[..joints as usize].to_vec();
                let report = common::run(&mut m, &demo, &common::slots_of(&start));
                assert!(
                    report.reached_end,
                    "{joints} joints, {mode:?}, {storage:?}: {report:?}"
                );
                // Every prediction has the memory's joints and nothing past them.
                let p = m.predict(&demo[10].joints).unwrap().state.unwrap();
                assert!(p.used_joints() <= joints as usize, "{p:?}");
            }
        }
    }
}

#[test]
fn a_state_of_another_joint_count_is_a_wrong_dimension_and_changes_nothing() {
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        let mut six = memory(mode, 6, Storage::SingleBit);
        learn(&mut six, &path(1, 6, 20));
        let before = six.to_bytes().unwrap();
        let seven = path(2, 7, 3);
        assert!(
            matches!(
                six.observe(&seven[0]),
                Err(WriteError::WrongDimension {
                    expected: 6,
                    got: 7
                })
            ),
            "{mode:?}"
        );
        assert!(matches!(
            six.write(&seven[0].joints[..6], &seven[1]),
            Err(WriteError::WrongDimension { expected: 6, .. })
        ));
        assert!(matches!(
            six.predict(&seven[0].joints[..7]),
            Err(PredictError::WrongDimension {
                expected: 6,
                got: 7
            })
        ));
        // All eight slots are accepted as a state's joints when the ones past six are zero,
        // and refused when one is not.
        assert!(six.predict(&path(3, 6, 2)[0].joints).is_ok());
        assert!(matches!(
            six.predict(&seven[0].joints),
            Err(PredictError::WrongDimension { expected: 6, .. })
        ));
        assert!(matches!(
            six.predict_history(
                &[path(3, 6, 2)[0].joints, seven[0].joints],
                Default::default()
            ),
            Err(PredictError::WrongDimension {
                expected: 6,
                got: 7
            })
        ));
        assert_eq!(six.to_bytes().unwrap(), before, "{mode:?}: nothing changed");

        let mut seven_memory = memory(mode, 7, Storage::SingleBit);
        assert!(matches!(
            seven_memory.predict(&[0.0; 6]),
            Err(PredictError::WrongDimension {
                expected: 7,
                got: 6
            })
        ));
        assert!(seven_memory.observe(&seven[0]).is_ok());
    }
}

#[test]
fn the_joint_count_is_checked_when_the_memory_is_configured() {
    for joints in [0, 9, 100] {
        assert!(
            MemoryConfig::builder(Mode::SumCode)
                .joints(joints)
                .build()
                .is_err(),
            "{joints}"
        );
    }
    let c = MemoryConfig::builder(Mode::SumCode)
        .joints(7)
        .build()
        .unwrap();
    assert_eq!(c.address_bits(), 7 * 3700);
    assert_eq!(MemoryConfig::defaults(Mode::SumCode).joint_count(), 6);
}

/// The same answer over the first six joints; the two more joints of `b` at 0 (in the
/// level modes at the centre of 0's level, half a resolution away).
fn same(a: &Prediction, b: &Prediction) -> bool {
    let states = match (a.state, b.state) {
        (Some(x), Some(y)) => {
            (x.seq_id, x.index, x.pose, &x.joints[..6])
                == (y.seq_id, y.index, y.pose, &y.joints[..6])
                && y.joints[6..].iter().all(|v| v.abs() <= 0.05 + 1e-9)
        }
        (None, None) => true,
        _ => false,
    };
    states
        && a.fell_back == b.fell_back
        && a.diagnostics.neighbours == b.diagnostics.neighbours
        && a.diagnostics.nearest == b.diagnostics.nearest
}

/// The slots past a memory's joints add nothing: a memory of eight joints whose last two
/// never move answers as the memory of six joints does, bit for bit in the six, in every
/// mode (same neighbourhoods, same distances, same derived settings).
#[test]
fn joints_that_never_move_change_no_answer() {
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        let demo = path(1, 6, 80);
        let mut six = memory(mode, 6, Storage::SingleBit);
        let mut eight = memory(mode, 8, Storage::SingleBit);
        learn(&mut six, &demo);
        let still: Vec<State> = demo
            .iter()
            .map(|s| {
                let mut q = s.joints;
                q[6] = 0.0;
                q[7] = 0.0;
                State::new(s.seq_id, s.index, q, s.pose)
            })
            .collect();
        learn(&mut eight, &still);
        assert_eq!(six.config().radius, eight.config().radius, "{mode:?}");
        assert_eq!(six.config().min_step, eight.config().min_step, "{mode:?}");
        for s in demo.iter().step_by(3) {
            let q = common::offset(&s.joints, 0.8);
            let a = six.predict(&q[..6]).unwrap();
            let b = eight.predict(&q).unwrap();
            assert!(same(&a, &b), "{mode:?} at {q:?}: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn a_seven_joint_memory_keeps_its_joints_in_snapshots_and_the_log() {
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        let demo = path(1, 7, 40);
        let mut m = memory(mode, 7, Storage::SingleBit);
        learn(&mut m, &demo);
        let loaded = Memory::from_bytes(&m.to_bytes().unwrap()).unwrap();
        assert_eq!(loaded.joint_count(), 7);
        assert!(loaded == m, "{mode:?}: the snapshot is the memory");

        // The log: states of seven joints, replayed by a reopened memory.
        let disk = SimDisk::new();
        let dir = std::path::PathBuf::from("/var/lib/sdmd/seven");
        let config = m.config().clone();
        let mut durable = DurableMemory::create(disk.clone(), &dir, config).unwrap();
        for s in &demo {
            durable.observe(s).unwrap();
        }
        durable.end_sequence(1).unwrap().unwrap();
        durable.sync().unwrap();
        drop(durable);
        let reopened = DurableMemory::open(disk, &dir).unwrap();
        assert_eq!(reopened.memory().joint_count(), 7);
        let mut plain = Memory::new(m.config().clone()).unwrap();
        learn(&mut plain, &demo);
        assert!(
            reopened.memory().to_bytes().unwrap() == plain.to_bytes().unwrap(),
            "{mode:?}: the log replays to the memory"
        );
        let q = demo[12].joints;
        assert_eq!(
            reopened.memory().clone().predict(&q).unwrap().state,
            plain.predict(&q).unwrap().state
        );
    }
}
