//! Durability on the simulated disk: what survives crashes, what recovery refuses, what is
//! fatal. Each test names the promise it checks.

// Test helpers outside #[test] functions panic on failure too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "common/durable.rs"]
mod durable;

use std::time::{Duration, Instant};

use durable::{
    OBSERVE_FRAME, SEGMENT_HEADER, bytes, config, dir, feed, model, observes, same, segment,
    snapshot, state,
};
use sdm_service::durability::{
    CrashOptions, CreateError, Damage, DurableMemory, FaultKind, FsyncPolicy, ObserveError,
    OpenError, OpenOrCreateError, Record, SimDisk, SimOp, SnapshotWriteError, Storage, StorageOp,
    SyncError,
};
use sdm_service::engine::{Memory, MemoryConfig, Mode, Observed, State};

type Durable = DurableMemory<SimDisk>;

fn create(disk: &SimDisk) -> Durable {
    DurableMemory::create(disk.clone(), dir(), config(Mode::Arithmetic)).unwrap()
}

fn open(disk: &SimDisk) -> Durable {
    DurableMemory::open(disk.clone(), dir()).unwrap()
}

/// A disk holding a memory with `n` synced observe records in its first segment.
fn with_records(n: u32) -> (SimDisk, Vec<Record>) {
    let disk = SimDisk::new();
    let ops = observes(n);
    let mut m = create(&disk);
    feed(&mut m, &ops);
    assert_eq!(m.sync().unwrap(), u64::from(n));
    (disk, ops)
}

#[test]
fn a_created_memory_that_never_learnt_survives_a_power_loss_with_its_configuration() {
    let disk = SimDisk::new();
    let cfg = MemoryConfig::builder(Mode::SumCode)
        .radius(17.0)
        .seed(3)
        .build()
        .unwrap();
    drop(DurableMemory::create(disk.clone(), dir(), cfg.clone()).unwrap());
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.memory().config(), &cfg);
    assert_eq!(
        (m.applied_seq(), m.durable_seq(), m.snapshot_seq()),
        (0, 0, 0)
    );
    assert!(*m.memory() == Memory::new(cfg).unwrap());
}

#[test]
fn acknowledged_writes_survive_a_power_loss_and_unsynced_ones_are_dropped() {
    let disk = SimDisk::new();
    let ops = observes(30);
    let mut m = create(&disk);
    feed(&mut m, &ops[..20]);
    assert_eq!(m.sync().unwrap(), 20);
    feed(&mut m, &ops[20..25]);
    m.flush().unwrap(); // written to the OS, not synced
    feed(&mut m, &ops[25..]);
    assert_eq!(
        (m.applied_seq(), m.written_seq(), m.durable_seq()),
        (30, 25, 20)
    );
    drop(m);
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 20);
    assert!(same(&m, &ops, 20));
}

#[test]
fn a_process_crash_keeps_what_was_flushed_and_loses_what_was_only_buffered() {
    let disk = SimDisk::new();
    let ops = observes(30);
    let mut m = create(&disk);
    feed(&mut m, &ops[..25]);
    m.flush().unwrap();
    feed(&mut m, &ops[25..]);
    drop(m); // kill -9: the page cache survives
    let m = open(&disk);
    assert_eq!((m.applied_seq(), m.durable_seq()), (25, 25));
    assert!(same(&m, &ops, 25));
}

#[test]
fn recovery_replays_only_the_records_after_the_snapshot_and_writing_continues_identically() {
    let disk = SimDisk::new();
    let ops: Vec<Record> = (0..40u32)
        .map(|i| Record::Observe(state(1 + i % 2, i / 2)))
        .chain([Record::EndSequence(2)])
        .chain((0..10).map(|i| Record::Observe(state(2, 100 + i))))
        .collect();
    let mut m = create(&disk);
    feed(&mut m, &ops[..30]);
    assert_eq!(m.snapshot().unwrap().seq, 30);
    feed(&mut m, &ops[30..]);
    m.sync().unwrap();
    drop(m);
    disk.crash();
    let mut m = open(&disk);
    let report = m.recovery().unwrap().clone();
    assert_eq!(report.snapshot.seq, 30);
    assert_eq!(report.records_replayed, (ops.len() - 30) as u64);
    assert_eq!(report.last_seq, ops.len() as u64);
    assert_eq!(report.bytes_truncated, 0);
    assert!(same(&m, &ops, ops.len()));
    // The RNG and the open sequences were restored: the same further writes give the same
    // memory.
    let mut reference = model(&config(Mode::Arithmetic), &ops, ops.len());
    for i in 0..20 {
        let s = state(3, i);
        assert_eq!(
            m.observe(&s).unwrap().outcome,
            reference.observe(&s).unwrap()
        );
    }
    assert_eq!(bytes(m.memory()), bytes(&reference));
}

#[test]
fn a_torn_tail_is_truncated_durably_and_the_log_continues_after_it() {
    let (disk, ops) = with_records(10);
    let mut m = open(&disk);
    feed(&mut m, &observes(11)[10..]);
    m.flush().unwrap();
    drop(m);
    let seg = segment(&dir(), 1);
    let full = SEGMENT_HEADER + 11 * OBSERVE_FRAME;
    assert_eq!(disk.len(&seg).unwrap() as usize, full);
    // A write interrupted 50 bytes into the last frame.
    disk.truncate(&seg, (full - OBSERVE_FRAME + 50) as u64)
        .unwrap();
    disk.sync_data(&seg).unwrap();
    let m = open(&disk);
    let report = m.recovery().unwrap();
    assert_eq!(report.bytes_truncated, 50);
    assert_eq!(report.truncated_file.as_deref(), Some(seg.as_path()));
    assert_eq!(m.applied_seq(), 10);
    assert!(same(&m, &ops, 10));
    // The cut is durable.
    disk.crash();
    assert_eq!(disk.len(&seg).unwrap() as usize, full - OBSERVE_FRAME);
    drop(m);
    let mut m = open(&disk);
    assert_eq!(m.recovery().unwrap().bytes_truncated, 0);
    let more = observes(12);
    feed(&mut m, &more[10..]);
    m.sync().unwrap();
    drop(m);
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.recovery().unwrap().bytes_truncated, 0);
    assert!(same(&m, &more, 12));
}

#[test]
fn a_torn_tail_left_by_a_power_loss_is_truncated_whatever_the_tear_point() {
    let mut truncated = 0;
    for seed in 0..24 {
        let (disk, _) = with_records(10);
        let ops = observes(13);
        let mut m = open(&disk);
        feed(&mut m, &ops[10..]);
        m.flush().unwrap();
        drop(m);
        disk.crash_with(CrashOptions {
            torn_tails: true,
            metadata_prefix: false,
            seed,
        });
        let m = open(&disk);
        let k = m.applied_seq();
        assert!((10..=13).contains(&k), "seed {seed}: {k}");
        assert!(same(&m, &ops, k as usize), "seed {seed}");
        let cut = m.recovery().unwrap().bytes_truncated;
        assert!(cut < OBSERVE_FRAME as u64);
        truncated += usize::from(cut > 0);
    }
    assert!(
        truncated > 10,
        "most tears fall inside a frame: {truncated}"
    );
}

#[test]
fn a_checksum_failure_of_the_record_that_ends_the_file_is_a_torn_tail() {
    let (disk, ops) = with_records(10);
    let seg = segment(&dir(), 1);
    let last = SEGMENT_HEADER + 9 * OBSERVE_FRAME;
    disk.corrupt(&seg, last + 60, 0x01).unwrap();
    let m = open(&disk);
    assert_eq!(m.recovery().unwrap().bytes_truncated, OBSERVE_FRAME as u64);
    assert_eq!(m.applied_seq(), 9);
    assert!(same(&m, &ops, 9));
}

#[test]
fn corruption_in_the_middle_of_a_segment_is_refused_with_the_file_and_byte_offset() {
    let (disk, _) = with_records(10);
    let seg = segment(&dir(), 1);
    let third = SEGMENT_HEADER + 2 * OBSERVE_FRAME;
    disk.corrupt(&seg, third + 40, 0x80).unwrap();
    let before = disk.image();
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    match &err {
        OpenError::Corrupt {
            file,
            offset,
            damage,
        } => {
            assert_eq!(file, &seg);
            assert_eq!(*offset, third as u64);
            assert_eq!(*damage, Damage::PayloadChecksum);
        }
        other => panic!("expected corruption, got {other:?}"),
    }
    let message = err.to_string();
    assert!(
        message.contains("wal-00000000000000000001.log") && message.contains(&third.to_string()),
        "{message}"
    );
    assert_eq!(disk.image(), before, "a refused recovery changes nothing");
}

#[test]
fn a_damaged_length_field_in_the_middle_is_corruption_not_a_torn_tail() {
    let (disk, _) = with_records(10);
    let seg = segment(&dir(), 1);
    let third = SEGMENT_HEADER + 2 * OBSERVE_FRAME;
    // A length claiming more than the rest of the file would look like an incomplete frame
    // without the header checksum.
    disk.corrupt(&seg, third + 2, 0x40).unwrap();
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    assert!(
        matches!(err, OpenError::Corrupt { offset, damage: Damage::HeaderChecksum, .. } if offset == third as u64),
        "{err:?}"
    );
}

#[test]
fn a_record_out_of_sequence_is_corruption() {
    let (disk, _) = with_records(10);
    let seg = segment(&dir(), 1);
    let data = disk.read(&seg).unwrap();
    let (fourth, fifth) = (
        SEGMENT_HEADER + 3 * OBSERVE_FRAME,
        SEGMENT_HEADER + 4 * OBSERVE_FRAME,
    );
    // Record 5 written where record 4 belongs: valid checksums, wrong number.
    for i in 0..OBSERVE_FRAME {
        disk.corrupt(&seg, fourth + i, data[fourth + i] ^ data[fifth + i])
            .unwrap();
    }
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    assert!(
        matches!(err, OpenError::Corrupt { offset, damage: Damage::Sequence { expected: 4, found: 5 }, .. } if offset == fourth as u64),
        "{err:?}"
    );
}

#[test]
fn a_record_of_an_unknown_type_is_refused_even_at_the_tail() {
    let (disk, _) = with_records(3);
    let seg = segment(&dir(), 1);
    let payload = [99u8, 1, 2, 3];
    let mut frame = Vec::new();
    frame.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    frame.extend_from_slice(&4u64.to_le_bytes());
    let header_crc = crc32fast::hash(&frame);
    frame.extend_from_slice(&header_crc.to_le_bytes());
    frame.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    frame.extend_from_slice(&payload);
    disk.append(&seg, &frame).unwrap();
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    assert!(
        matches!(err, OpenError::Corrupt { offset, damage: Damage::UnknownRecord(99), .. } if offset == (SEGMENT_HEADER + 3 * OBSERVE_FRAME) as u64),
        "{err:?}"
    );
}

#[test]
fn a_damaged_snapshot_is_refused_with_its_file_name() {
    let (disk, _) = with_records(10);
    let mut m = open(&disk);
    assert_eq!(m.snapshot().unwrap().seq, 10);
    feed(&mut m, &observes(12)[10..]);
    m.sync().unwrap();
    drop(m);
    // The snapshot covers the old segment and snapshot 0, which are gone.
    assert!(disk.read(&segment(&dir(), 1)).is_err());
    assert!(disk.read(&snapshot(&dir(), 0)).is_err());
    let snap = snapshot(&dir(), 10);
    disk.corrupt(&snap, 100, 0x04).unwrap();
    let before = disk.image();
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    match &err {
        OpenError::SnapshotDamaged { file, damage } => {
            assert_eq!(file, &snap);
            assert_eq!(*damage, Damage::PayloadChecksum);
        }
        other => panic!("expected a damaged snapshot, got {other:?}"),
    }
    assert!(err.to_string().contains("snap-00000000000000000010.bin"));
    assert_eq!(disk.image(), before);
}

/// Storage operations a snapshot performs before its first removal.
fn operations_before_first_removal() -> u32 {
    let (disk, _) = with_records(10);
    let mut m = open(&disk);
    disk.take_trace();
    m.snapshot().unwrap();
    let trace = disk.take_trace();
    trace
        .iter()
        .take_while(|(op, _)| *op != SimOp::Remove)
        .count() as u32
}

/// A disk where snapshot 10 is durable but the segment and the snapshot it covers were not
/// removed (the removal failed: only logged, the snapshot stands).
fn snapshot_with_covered_files_left() -> (SimDisk, Vec<Record>) {
    let (disk, ops) = with_records(10);
    let mut m = open(&disk);
    disk.inject(FaultKind::Any, operations_before_first_removal());
    let info = m.snapshot().unwrap();
    assert_eq!(info.seq, 10);
    assert!(!disk.fault_pending(), "the removal failed");
    assert!(
        m.poisoned().is_none(),
        "a failed removal does not fail the memory"
    );
    drop(m);
    assert!(disk.read(&segment(&dir(), 1)).is_ok());
    assert!(disk.read(&snapshot(&dir(), 0)).is_ok());
    assert!(disk.read(&snapshot(&dir(), 10)).is_ok());
    (disk, ops)
}

#[test]
fn a_damaged_newest_snapshot_is_skipped_when_an_older_one_and_the_log_cover_it() {
    let (disk, ops) = snapshot_with_covered_files_left();
    disk.crash();
    let snap = snapshot(&dir(), 10);
    disk.corrupt(&snap, 100, 0x04).unwrap();
    let mut m = open(&disk);
    let report = m.recovery().unwrap();
    assert_eq!(report.skipped_snapshot.as_deref(), Some(snap.as_path()));
    assert_eq!(report.snapshot.seq, 0);
    assert_eq!(m.applied_seq(), 10);
    assert!(same(&m, &ops, 10));
    // The next snapshot replaces the damaged file and everything older goes.
    feed(&mut m, &observes(11)[10..]);
    assert_eq!(m.snapshot().unwrap().seq, 11);
    drop(m);
    disk.crash();
    let mut names = disk.list_dir(&dir()).unwrap();
    names.sort();
    assert_eq!(
        names,
        [
            "MANIFEST",
            "snap-00000000000000000011.bin",
            "wal-00000000000000000012.log"
        ]
    );
    assert!(same(&open(&disk), &observes(11), 11));
}

#[test]
fn a_missing_segment_is_refused_as_a_gap() {
    let (disk, _) = snapshot_with_covered_files_left();
    disk.crash();
    // Without snapshot 10 and with segment 1 gone, records 1..=10 are nowhere.
    disk.remove(&snapshot(&dir(), 10)).unwrap();
    disk.remove(&segment(&dir(), 1)).unwrap();
    let err = DurableMemory::open(disk.clone(), dir()).unwrap_err();
    assert!(
        matches!(&err, OpenError::Gap { file, expected: 1, found: 11 } if *file == segment(&dir(), 11)),
        "{err:?}"
    );
}

#[test]
fn an_injected_write_failure_is_fatal_and_poisons_every_later_call() {
    let (disk, _) = with_records(10);
    let mut m = open(&disk);
    feed(&mut m, &observes(15)[10..]);
    disk.inject(FaultKind::Write, 0);
    let err = m.sync().unwrap_err();
    assert!(
        matches!(&err, SyncError::Fatal(f) if f.op == StorageOp::Append),
        "{err:?}"
    );
    assert!(m.poisoned().is_some());
    let stats = disk.stats();
    assert!(matches!(
        m.observe(&state(1, 99)),
        Err(ObserveError::Poisoned(_))
    ));
    assert!(m.end_sequence(1).is_err());
    assert!(matches!(m.flush(), Err(SyncError::Poisoned(_))));
    assert!(matches!(m.sync(), Err(SyncError::Poisoned(_))));
    assert!(matches!(m.snapshot(), Err(SnapshotWriteError::Poisoned(_))));
    assert!(matches!(m.close(), Err(SyncError::Poisoned(_))));
    assert_eq!(
        disk.stats(),
        stats,
        "a poisoned memory touches the disk no more"
    );
    // Half a batch reached the page cache; recovery cuts it.
    let m = open(&disk);
    assert!(m.recovery().unwrap().bytes_truncated > 0);
    let k = m.applied_seq();
    assert!((10..15).contains(&k));
    assert!(same(&m, &observes(15), k as usize));
}

#[test]
fn an_injected_fsync_failure_is_fatal_and_the_fsync_is_never_retried() {
    let (disk, ops) = with_records(10);
    let mut m = open(&disk);
    feed(&mut m, &observes(15)[10..]);
    disk.inject(FaultKind::Sync, 0);
    let err = m.sync().unwrap_err();
    assert!(
        matches!(&err, SyncError::Fatal(f) if f.op == StorageOp::SyncData),
        "{err:?}"
    );
    assert_eq!(m.durable_seq(), 10);
    let syncs = disk.stats().data_syncs;
    assert!(matches!(m.sync(), Err(SyncError::Poisoned(p)) if p.cause().op == StorageOp::SyncData));
    assert_eq!(disk.stats().data_syncs, syncs, "no retry");
    drop(m);
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 10);
    assert!(same(&m, &ops, 10));
}

#[test]
fn a_config_conflict_is_refused_listing_every_difference_and_leaves_the_bytes_unchanged() {
    let (disk, _) = with_records(10);
    // An unsynced torn tail too: a refused open must not even repair it.
    disk.append(&segment(&dir(), 1), &[1, 2, 3]).unwrap();
    let before = disk.image();
    let stored = config(Mode::Arithmetic);
    let mut requested = stored.clone();
    requested.radius = 6.0;
    requested.min_active = 1;
    requested.fields[1].resolution = 0.5;
    let err = DurableMemory::open_or_create(disk.clone(), dir(), requested).unwrap_err();
    let OpenOrCreateError::Conflict(conflict) = &err else {
        panic!("expected a conflict, got {err:?}");
    };
    let settings: Vec<&str> = conflict
        .differences
        .iter()
        .map(|d| d.setting.as_str())
        .collect();
    assert_eq!(settings, ["radius", "min_active", "fields[j2].resolution"]);
    assert_eq!(conflict.differences[0].stored, "4");
    assert_eq!(conflict.differences[0].requested, "6");
    let message = err.to_string();
    assert!(
        message.contains("radius: stored 4, requested 6"),
        "{message}"
    );
    assert_eq!(disk.image(), before);
    let other_mode = config(Mode::SumCode);
    let err = DurableMemory::open_or_create(disk.clone(), dir(), other_mode).unwrap_err();
    assert!(
        err.to_string()
            .contains("mode: stored arithmetic, requested sum-code"),
        "{err}"
    );
    assert_eq!(disk.image(), before);
    // The same configuration opens it.
    let m = DurableMemory::open_or_create(disk.clone(), dir(), stored).unwrap();
    assert_eq!(m.applied_seq(), 10);
}

#[test]
fn open_or_create_creates_a_missing_memory_and_create_refuses_an_existing_one() {
    let disk = SimDisk::new();
    assert!(matches!(
        DurableMemory::open(disk.clone(), dir()),
        Err(OpenError::NoMemory { .. })
    ));
    let m = DurableMemory::open_or_create(disk.clone(), dir(), config(Mode::Binary)).unwrap();
    assert!(m.recovery().is_none());
    drop(m);
    let err = DurableMemory::create(disk.clone(), dir(), config(Mode::Binary)).unwrap_err();
    assert!(matches!(err, CreateError::AlreadyExists { .. }), "{err:?}");
    let m = DurableMemory::open_or_create(disk.clone(), dir(), config(Mode::Binary)).unwrap();
    assert!(m.recovery().is_some());
}

#[test]
fn create_refuses_a_directory_with_log_records_but_no_snapshot() {
    let (disk, _) = with_records(3);
    disk.remove(&snapshot(&dir(), 0)).unwrap();
    let err = DurableMemory::create(disk.clone(), dir(), config(Mode::Arithmetic)).unwrap_err();
    assert!(
        matches!(&err, CreateError::OrphanLog { file } if *file == segment(&dir(), 1)),
        "{err:?}"
    );
    // The manifest still records the memory: its remains are not taken for no memory.
    assert!(matches!(
        DurableMemory::open(disk.clone(), dir()),
        Err(OpenError::MissingSnapshot { .. })
    ));
}

#[test]
fn a_snapshot_removes_covered_segments_only_after_it_is_durable() {
    let (disk, _) = with_records(10);
    let mut m = open(&disk);
    disk.take_trace();
    m.snapshot().unwrap();
    let trace = disk.take_trace();
    let snap = snapshot(&dir(), 10);
    let renamed = trace
        .iter()
        .position(|(op, _)| *op == SimOp::Rename)
        .unwrap();
    let dir_synced = renamed
        + trace[renamed..]
            .iter()
            .position(|(op, p)| *op == SimOp::SyncDir && *p == dir())
            .unwrap();
    let first_removal = trace
        .iter()
        .position(|(op, _)| *op == SimOp::Remove)
        .unwrap();
    assert!(dir_synced < first_removal, "{trace:?}");
    assert!(
        trace[..renamed]
            .iter()
            .any(|(op, p)| *op == SimOp::SyncData && p.extension().is_some_and(|e| e == "tmp"))
    );
    assert_eq!(trace.last().map(|(op, _)| *op), Some(SimOp::SyncDir));
    assert!(disk.read(&snap).is_ok());
    assert_eq!(m.log_segments(), 1);
    assert_eq!(m.records_since_snapshot(), 0);
}

#[test]
fn a_crash_between_the_snapshot_rename_and_the_directory_sync_is_recoverable() {
    let (disk, ops) = with_records(10);
    let mut m = open(&disk);
    // The snapshot's syncs: the temporary file, then the directory after the rename.
    disk.inject(FaultKind::Sync, 1);
    let err = m.snapshot().unwrap_err();
    assert!(
        matches!(&err, SnapshotWriteError::NotWritten(f) if f.op == StorageOp::SyncDir),
        "{err:?}"
    );
    assert!(
        m.poisoned().is_none(),
        "the log is intact: the memory keeps working"
    );
    drop(m);
    assert!(
        disk.read(&segment(&dir(), 1)).is_ok(),
        "nothing removed yet"
    );
    disk.crash();
    let m = open(&disk);
    assert_eq!(
        m.recovery().unwrap().snapshot.seq,
        0,
        "the rename was not durable"
    );
    assert_eq!(m.applied_seq(), 10);
    assert!(same(&m, &ops, 10));
}

#[test]
fn a_crash_at_any_storage_operation_of_a_snapshot_recovers() {
    let ops = observes(16);
    let mut points = 0;
    for n in 0.. {
        for meta in [false, true] {
            let (disk, _) = with_records(10);
            let mut m = open(&disk);
            feed(&mut m, &ops[10..13]);
            m.sync().unwrap();
            feed(&mut m, &ops[13..]);
            disk.inject(FaultKind::Any, n);
            let outcome = m.snapshot();
            let pending = disk.fault_pending();
            disk.clear_faults();
            if pending {
                // The snapshot finished before the fault could trigger: every point is covered.
                assert!(outcome.is_ok());
                assert!(points > 8, "{points}");
                return;
            }
            match &outcome {
                // A failure before the snapshot is durable only fails the snapshot; one of the
                // log's fails the memory; a failed removal afterwards is only logged.
                Err(SnapshotWriteError::NotWritten(_)) | Ok(_) => {
                    assert!(m.poisoned().is_none(), "fault after {n}: {outcome:?}");
                }
                Err(SnapshotWriteError::Fatal(_)) => assert!(m.poisoned().is_some()),
                Err(e) => panic!("fault after {n} operations: {e:?}"),
            }
            drop(m);
            disk.crash_with(CrashOptions {
                torn_tails: true,
                metadata_prefix: meta,
                seed: u64::from(n),
            });
            let m = open(&disk);
            let k = m.applied_seq();
            assert!((13..=16).contains(&k), "fault after {n} operations: {k}");
            assert!(same(&m, &ops, k as usize), "fault after {n} operations");
            points += 1;
        }
    }
}

#[test]
fn a_crash_at_any_storage_operation_of_create_leaves_a_directory_open_or_create_accepts() {
    for n in 0..40 {
        for meta in [false, true] {
            let disk = SimDisk::new();
            disk.inject(FaultKind::Any, n);
            let created = DurableMemory::create(disk.clone(), dir(), config(Mode::Arithmetic));
            let pending = disk.fault_pending();
            disk.clear_faults();
            if pending {
                assert!(created.is_ok());
                assert!(n > 6);
                return;
            }
            assert!(created.is_err());
            disk.crash_with(CrashOptions {
                torn_tails: true,
                metadata_prefix: meta,
                seed: u64::from(n),
            });
            let mut m =
                DurableMemory::open_or_create(disk.clone(), dir(), config(Mode::Arithmetic))
                    .unwrap_or_else(|e| panic!("fault after {n} operations: {e}"));
            feed(&mut m, &observes(3));
            m.sync().unwrap();
            drop(m);
            disk.crash();
            assert!(same(&open(&disk), &observes(3), 3));
        }
    }
    panic!("create never finished");
}

#[test]
fn a_crash_at_any_storage_operation_of_recovery_recovers() {
    let ops = observes(13);
    for n in 0..40 {
        let (disk, _) = with_records(10);
        let mut m = open(&disk);
        feed(&mut m, &ops[10..]);
        m.flush().unwrap();
        drop(m);
        // A torn tail and a leftover temporary snapshot give recovery work to do.
        disk.crash_with(CrashOptions {
            torn_tails: true,
            metadata_prefix: false,
            seed: 3,
        });
        disk.write_file(&dir().join("snap-00000000000000000099.tmp"), b"partial")
            .unwrap();
        disk.inject(FaultKind::Any, n);
        let opened = DurableMemory::open(disk.clone(), dir());
        let pending = disk.fault_pending();
        disk.clear_faults();
        if pending {
            assert!(opened.is_ok());
            assert!(n > 2);
            return;
        }
        assert!(matches!(opened, Err(OpenError::Storage(_))), "{opened:?}");
        disk.crash_with(CrashOptions {
            torn_tails: true,
            metadata_prefix: true,
            seed: u64::from(n),
        });
        let m = open(&disk);
        let k = m.applied_seq();
        assert!((10..=13).contains(&k));
        assert!(same(&m, &ops, k as usize));
    }
    panic!("recovery never finished");
}

#[test]
fn sync_of_many_buffered_records_does_one_write_and_one_fdatasync() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    feed(&mut m, &observes(100));
    assert_eq!(m.buffered_bytes(), 100 * OBSERVE_FRAME);
    let before = disk.stats();
    assert_eq!(m.sync().unwrap(), 100);
    let after = disk.stats();
    assert_eq!(after.appends - before.appends, 1);
    assert_eq!(after.data_syncs - before.data_syncs, 1);
    assert_eq!(
        (after.dir_syncs, after.file_writes),
        (before.dir_syncs, before.file_writes)
    );
    assert_eq!(m.sync().unwrap(), 100);
    assert_eq!(disk.stats(), after, "nothing to sync costs nothing");
    assert_eq!(m.log_bytes(), (SEGMENT_HEADER + 100 * OBSERVE_FRAME) as u64);
}

#[test]
fn the_always_policy_needs_a_sync_as_soon_as_anything_is_buffered() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    assert_eq!(m.fsync_policy(), FsyncPolicy::Always);
    assert!(m.sync_deadline().is_none() && !m.needs_sync(Instant::now()));
    m.observe(&state(1, 0)).unwrap();
    assert!(m.needs_sync(Instant::now()));
    m.flush().unwrap();
    assert!(m.needs_sync(Instant::now()), "flushed is not durable");
    m.sync().unwrap();
    assert!(!m.needs_sync(Instant::now() + Duration::from_secs(3600)));
}

#[test]
fn the_batch_policy_sets_the_deadline_one_window_after_the_oldest_unsynced_record() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    let window = Duration::from_millis(200);
    m.set_fsync_policy(FsyncPolicy::Batch { window });
    let t0 = Instant::now();
    m.observe(&state(1, 0)).unwrap();
    let t1 = Instant::now();
    m.observe(&state(1, 1)).unwrap();
    let deadline = m.sync_deadline().unwrap();
    assert!(deadline >= t0 + window && deadline <= t1 + window);
    assert!(!m.needs_sync(deadline - Duration::from_millis(1)));
    assert!(m.needs_sync(deadline));
    m.sync().unwrap();
    assert!(m.sync_deadline().is_none());
}

#[test]
fn refused_inputs_log_nothing_and_change_nothing() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    m.observe(&state(1, 5)).unwrap();
    let before = bytes(m.memory());
    let mut nan = state(1, 6);
    nan.joints[2] = f64::NAN;
    let mut far = state(1, 6);
    far.pose[0] = 9.0;
    for bad in [nan, far, state(1, 5), state(1, 4)] {
        assert!(matches!(m.observe(&bad), Err(ObserveError::Refused(_))));
    }
    assert_eq!(m.end_sequence(7).unwrap(), None);
    assert_eq!(m.applied_seq(), 1);
    assert_eq!(m.buffered_bytes(), OBSERVE_FRAME);
    assert_eq!(bytes(m.memory()), before);
}

#[test]
fn an_ended_sequence_is_logged_and_replayed() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    m.observe(&state(4, 0)).unwrap();
    assert_eq!(m.end_sequence(4).unwrap(), Some(2));
    assert_eq!(m.observe(&state(4, 1)).unwrap().outcome, Observed::First);
    m.sync().unwrap();
    drop(m);
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 3);
    assert_eq!(m.memory().last_state(4).map(|s: &State| s.index), Some(1));
    assert_eq!(m.memory().history().writes, 0);
}

#[test]
fn records_whose_fsync_failed_in_a_previous_process_are_made_durable_by_recovery() {
    let (disk, _) = with_records(10);
    let ops = observes(15);
    let mut m = open(&disk);
    feed(&mut m, &ops[10..]);
    disk.inject(FaultKind::Sync, 0);
    assert!(matches!(m.sync(), Err(SyncError::Fatal(_))));
    drop(m); // the daemon exits; the machine keeps running
    // The records are still in the page cache, marked clean: recovery sees them...
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 15);
    assert_eq!(m.durable_seq(), 15);
    drop(m);
    // ...and, having written them anew, may call them durable: they survive a power loss.
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 15);
    assert!(same(&m, &ops, 15));
}

#[test]
fn a_snapshot_that_cannot_be_written_is_retried_and_the_memory_keeps_working() {
    let (disk, ops) = with_records(10);
    let mut m = open(&disk);
    // The first write of the snapshot (its temporary file) fails, as on a full disk.
    disk.inject(FaultKind::Any, 1);
    let err = m.snapshot().unwrap_err();
    assert!(matches!(err, SnapshotWriteError::NotWritten(_)), "{err:?}");
    assert!(m.poisoned().is_none());
    disk.clear_faults();
    feed(&mut m, &observes(12)[10..]);
    m.sync().unwrap();
    let info = m.snapshot().unwrap();
    assert_eq!(info.seq, 12, "the retry covers everything since");
    drop(m);
    disk.crash();
    let m = open(&disk);
    assert_eq!(m.applied_seq(), 12);
    let all = observes(12);
    assert!(same(&m, &all, 12));
    let _ = ops;
}

#[test]
fn a_deleted_log_is_refused_not_rolled_back() {
    let (disk, _) = with_records(10);
    let mut m = open(&disk);
    m.snapshot().unwrap();
    feed(&mut m, &observes(14)[10..]);
    m.sync().unwrap();
    drop(m);
    for name in disk.list_dir(&dir()).unwrap() {
        if name.starts_with("wal-") {
            disk.remove(&dir().join(&name)).unwrap();
        }
    }
    // The manifest names the segment that is gone.
    match DurableMemory::open(disk.clone(), dir()) {
        Err(OpenError::MissingSegment {
            file, first: 11, ..
        }) => {
            assert_eq!(file, segment(&dir(), 11));
        }
        other => panic!("expected a missing segment to be refused, got {other:?}"),
    }
    // Without a manifest (a directory of an older version) the snapshot alone says it.
    disk.remove(&dir().join("MANIFEST")).unwrap();
    match DurableMemory::open(disk.clone(), dir()) {
        Err(OpenError::MissingLog { snapshot, .. }) => assert_eq!(snapshot, 10),
        other => panic!("expected a missing log to be refused, got {other:?}"),
    }
}
