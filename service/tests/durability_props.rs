//! Property: over random operation sequences with crashes at random points, the recovered
//! memory is, bit for bit, the model after k operations with (last synced) ≤ k ≤ (applied),
//! exactly the last synced one when nothing torn or unsynced could survive, and writing on
//! after recovery gives what the model gives — for memories of one, two and three folds.

// Test helpers outside #[test] functions panic on failure too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "common/durable.rs"]
mod durable;

use durable::{config, dir, model, state};
use proptest::prelude::*;
use sdm_service::durability::{
    CrashOptions, DurableMemory, FaultKind, ObserveError, Record, SimDisk, SnapshotWriteError,
    SyncError,
};
use sdm_service::engine::{Memory, MemoryConfig, Mode};

#[derive(Debug, Clone)]
enum Op {
    /// Sample `last index + step` of a sequence; step 0 repeats an index (refused while the
    /// sequence is open).
    Observe {
        seq: u32,
        step: u32,
    },
    /// A state with a NaN or out-of-range value.
    Invalid {
        seq: u32,
        nan: bool,
    },
    End {
        seq: u32,
    },
    Flush,
    Sync,
    Snapshot,
    /// Makes a later storage operation fail.
    Fault {
        kind: u8,
        after: u32,
    },
    /// `kill -9`: the page cache survives.
    ProcessCrash,
    /// Power loss.
    PowerCrash {
        torn: bool,
        meta: bool,
        seed: u64,
    },
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        40 => (1u32..=3, prop_oneof![1 => Just(0u32), 6 => Just(1), 2 => Just(2)])
            .prop_map(|(seq, step)| Op::Observe { seq, step }),
        3 => (1u32..=3, any::<bool>()).prop_map(|(seq, nan)| Op::Invalid { seq, nan }),
        3 => (1u32..=3).prop_map(|seq| Op::End { seq }),
        6 => Just(Op::Flush),
        6 => Just(Op::Sync),
        2 => Just(Op::Snapshot),
        1 => (0u8..3, 0u32..8).prop_map(|(kind, after)| Op::Fault { kind, after }),
        1 => Just(Op::ProcessCrash),
        3 => (any::<bool>(), any::<bool>(), any::<u64>())
            .prop_map(|(torn, meta, seed)| Op::PowerCrash { torn, meta, seed }),
    ]
}

struct Harness {
    disk: SimDisk,
    cfg: MemoryConfig,
    memory: Option<DurableMemory<SimDisk>>,
    /// Every operation logged and not lost, in order: operation k has sequence number k + 1.
    logged: Vec<Record>,
    model: Memory,
    last_index: [u32; 4],
    poisoned: bool,
}

fn bytes(m: &Memory) -> Vec<u8> {
    m.to_bytes().unwrap()
}

impl Harness {
    fn new(mode: Mode, folds: u32) -> Self {
        let disk = SimDisk::new();
        let cfg = MemoryConfig {
            folds,
            ..config(mode)
        };
        let memory = DurableMemory::create(disk.clone(), dir(), cfg.clone()).unwrap();
        Self {
            disk,
            model: Memory::new(cfg.clone()).unwrap(),
            cfg,
            memory: Some(memory),
            logged: Vec::new(),
            last_index: [0; 4],
            poisoned: false,
        }
    }

    fn m(&mut self) -> &mut DurableMemory<SimDisk> {
        self.memory.as_mut().unwrap()
    }

    fn fatal(&mut self, fatal: bool) {
        assert!(fatal, "only an injected fault is fatal");
        assert!(self.m().poisoned().is_some());
        self.poisoned = true;
    }

    fn run(&mut self, op: &Op) {
        let applied = self.logged.len() as u64;
        match *op {
            Op::Observe { seq, step } => {
                let index = self.last_index[seq as usize] + step;
                self.last_index[seq as usize] = index;
                let s = state(seq, index);
                if self.poisoned {
                    assert!(matches!(
                        self.m().observe(&s),
                        Err(ObserveError::Poisoned(_))
                    ));
                    return;
                }
                let expected = self.model.observe(&s);
                let got = self.m().observe(&s);
                match (expected, got) {
                    (Ok(a), Ok(b)) => {
                        assert_eq!(a, b.outcome);
                        assert_eq!(b.seq, applied + 1);
                        self.logged.push(Record::Observe(s));
                    }
                    (Err(a), Err(ObserveError::Refused(b))) => assert_eq!(a, b),
                    (a, b) => panic!("model {a:?}, durable {b:?}"),
                }
            }
            Op::Invalid { seq, nan } => {
                let mut s = state(seq, self.last_index[seq as usize] + 1);
                if nan {
                    s.joints[4] = f64::NAN;
                } else {
                    s.pose[2] = 7.5;
                }
                let poisoned = self.poisoned;
                match self.m().observe(&s) {
                    Err(ObserveError::Refused(_)) => assert!(!poisoned),
                    Err(ObserveError::Poisoned(_)) => assert!(poisoned),
                    Ok(o) => panic!("accepted an invalid state: {o:?}"),
                }
            }
            Op::End { seq } => {
                if self.poisoned {
                    assert!(self.m().end_sequence(seq).is_err());
                    return;
                }
                let open = self.model.end_sequence(seq);
                let got = self.m().end_sequence(seq).unwrap();
                assert_eq!(got, open.then_some(applied + 1));
                if open {
                    self.logged.push(Record::EndSequence(seq));
                }
            }
            Op::Flush | Op::Sync => {
                let result = if matches!(op, Op::Flush) {
                    self.m().flush()
                } else {
                    self.m().sync()
                };
                match result {
                    Ok(seq) => {
                        assert!(!self.poisoned);
                        assert_eq!(seq, applied);
                    }
                    Err(SyncError::Poisoned(_)) => assert!(self.poisoned),
                    Err(SyncError::Fatal(_)) => {
                        let first = !self.poisoned;
                        self.fatal(first);
                    }
                }
            }
            Op::Snapshot => match self.m().snapshot() {
                Ok(info) => {
                    assert!(!self.poisoned);
                    assert_eq!(info.seq, applied);
                    assert_eq!(self.m().durable_seq(), applied);
                }
                Err(SnapshotWriteError::Poisoned(_)) => assert!(self.poisoned),
                // The snapshot file failed; the log was synced first and stays in use.
                Err(SnapshotWriteError::NotWritten(_)) => {
                    assert!(!self.poisoned);
                    assert!(self.m().poisoned().is_none());
                    assert_eq!(self.m().durable_seq(), applied);
                }
                Err(SnapshotWriteError::Fatal(_)) => {
                    let first = !self.poisoned;
                    self.fatal(first);
                }
                Err(e) => panic!("{e}"),
            },
            Op::Fault { kind, after } => {
                let kind = [FaultKind::Write, FaultKind::Sync, FaultKind::Any][kind as usize];
                self.disk.inject(kind, after);
            }
            // A failed append may have written part of its batch, complete records included:
            // after a fault, anything up to the applied operations may come back.
            Op::ProcessCrash => {
                let (durable, written) = (self.m().durable_seq(), self.m().written_seq());
                if self.poisoned {
                    self.reopen(durable, applied);
                } else {
                    self.reopen(written, written);
                }
            }
            Op::PowerCrash { torn, meta, seed } => {
                let (durable, written) = (self.m().durable_seq(), self.m().written_seq());
                self.memory = None;
                self.disk.crash_with(CrashOptions {
                    torn_tails: torn,
                    metadata_prefix: meta,
                    seed,
                });
                let hi = match (torn, self.poisoned) {
                    (false, _) => durable,
                    (true, false) => written,
                    (true, true) => applied,
                };
                self.reopen(durable, hi);
            }
        }
        if !self.poisoned {
            assert_eq!(self.m().applied_seq(), self.logged.len() as u64);
        }
    }

    /// Recovers and checks the result lies in `lo..=hi` operations and equals the model there.
    fn reopen(&mut self, lo: u64, hi: u64) {
        self.memory = None;
        self.disk.clear_faults();
        let mut m = DurableMemory::open(self.disk.clone(), dir())
            .unwrap_or_else(|e| panic!("recovery refused: {e}"));
        let k = m.applied_seq();
        assert!(lo <= k && k <= hi, "recovered {k}, expected {lo}..={hi}");
        assert!(k as usize <= self.logged.len());
        assert_eq!(m.durable_seq(), k);
        self.logged.truncate(k as usize);
        self.model = model(&self.cfg, &self.logged, self.logged.len());
        assert_eq!(
            bytes(m.memory()),
            bytes(&self.model),
            "recovered memory differs after {k} operations"
        );
        // Writing on gives what the model gives: RNG and open sequences were restored.
        let mut a = m.memory().clone();
        let mut b = self.model.clone();
        for i in 0..4 {
            let s = state(1 + i % 3, 500 + i);
            assert_eq!(a.observe(&s), b.observe(&s));
        }
        assert_eq!(bytes(&a), bytes(&b));
        let _ = m.memory_mut().predict(&state(1, 3).joints).unwrap();
        self.memory = Some(m);
        self.poisoned = false;
    }

    fn finish(mut self) {
        if self.poisoned {
            let lo = self.m().durable_seq();
            self.reopen(lo, self.logged.len() as u64);
        }
        assert_eq!(bytes(self.m().memory()), bytes(&self.model));
        self.disk.clear_faults();
        let applied = self.logged.len() as u64;
        assert_eq!(self.m().sync().unwrap(), applied);
        self.memory = None;
        self.disk.crash();
        self.reopen(applied, applied);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn recovery_after_random_crashes_equals_the_model_after_an_acknowledged_prefix(
        mode in prop_oneof![Just(Mode::Arithmetic), Just(Mode::Binary), Just(Mode::SumCode)],
        folds in prop_oneof![Just(1u32), Just(2u32), Just(3u32)],
        ops in proptest::collection::vec(op(), 1..120),
    ) {
        let mut h = Harness::new(mode, folds);
        for op in &ops {
            h.run(op);
        }
        h.finish();
    }
}
