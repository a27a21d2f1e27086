//! The manifest (issue 27) on the simulated disk: a deleted or shortened log is refused with
//! the file and the records lost, a torn tail after the durable point is still only cut, the
//! operator's override counts what it drops, and a memory failed by a full disk reopens with
//! every acknowledged record.

// Test helpers outside #[test] functions panic on failure too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "common/durable.rs"]
mod durable;

use durable::{
    OBSERVE_FRAME, SEGMENT_HEADER, config, dir, feed, observes, same, segment, snapshot,
};
use sdm_service::durability::{
    DurableMemory, FsyncPolicy, ObserveError, OpenError, OpenOrCreateError, Record,
    RecoveryOptions, SimDisk, Storage, SyncError,
};
use sdm_service::engine::Mode;

type Durable = DurableMemory<SimDisk>;

fn manifest() -> std::path::PathBuf {
    dir().join("MANIFEST")
}

fn create(disk: &SimDisk) -> Durable {
    DurableMemory::create(disk.clone(), dir(), config(Mode::Arithmetic)).unwrap()
}

fn open(disk: &SimDisk) -> Result<Durable, OpenError> {
    DurableMemory::open(disk.clone(), dir())
}

fn accepting(disk: &SimDisk) -> Durable {
    let options = RecoveryOptions {
        accept_data_loss: true,
        ..RecoveryOptions::default()
    };
    DurableMemory::open_with(disk.clone(), dir(), options).unwrap()
}

/// A memory that never took a snapshot, with `n` synced records in `wal-1`, which the
/// manifest records as durable (a checkpoint).
fn never_snapshotted_checkpointed(n: u32) -> (SimDisk, Vec<Record>) {
    let disk = SimDisk::new();
    let ops = observes(n);
    let mut m = create(&disk);
    feed(&mut m, &ops);
    assert_eq!(m.sync().unwrap(), u64::from(n));
    assert!(m.checkpoint().unwrap());
    drop(m);
    (disk, ops)
}

#[test]
fn the_only_log_of_a_never_snapshotted_memory_deleted_is_refused_with_the_records_lost() {
    let (disk, _) = never_snapshotted_checkpointed(600);
    disk.remove(&segment(&dir(), 1)).unwrap();
    let before = disk.image();
    let err = open(&disk).expect_err("refused");
    assert!(
        matches!(&err, OpenError::MissingSegment { file, first: 1, last: Some(600) } if *file == segment(&dir(), 1)),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(text.contains("wal-00000000000000000001.log"), "{text}");
    assert!(text.contains("records 1 to 600 (600) are lost"), "{text}");
    assert_eq!(disk.image(), before, "a refusal changes nothing");
    // open_or_create must not mistake it for a new memory either.
    let err = DurableMemory::open_or_create(disk.clone(), dir(), config(Mode::Arithmetic))
        .expect_err("refused");
    assert!(
        matches!(
            err,
            OpenOrCreateError::Open(OpenError::MissingSegment { .. })
        ),
        "{err:?}"
    );
}

#[test]
fn a_deleted_log_before_any_checkpoint_is_refused_with_its_first_lost_record() {
    let disk = SimDisk::new();
    let mut m = create(&disk);
    feed(&mut m, &observes(600));
    m.sync().unwrap();
    // A crash before the manifest recorded more than the creation.
    drop(m);
    disk.crash();
    disk.remove(&segment(&dir(), 1)).unwrap();
    let err = open(&disk).expect_err("refused");
    assert!(
        matches!(
            &err,
            OpenError::MissingSegment {
                first: 1,
                last: None,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string().contains("records from 1 on are lost"),
        "{err}"
    );
}

#[test]
fn a_deleted_last_segment_is_refused_naming_it_and_its_records() {
    let disk = SimDisk::new();
    let ops = observes(20);
    let mut m = create(&disk);
    feed(&mut m, &ops[..10]);
    m.snapshot().unwrap();
    feed(&mut m, &ops[10..]);
    m.sync().unwrap();
    m.checkpoint().unwrap();
    drop(m);
    disk.remove(&segment(&dir(), 11)).unwrap();
    let err = open(&disk).expect_err("refused");
    assert!(
        matches!(&err, OpenError::MissingSegment { file, first: 11, last: Some(20) } if *file == segment(&dir(), 11)),
        "{err:?}"
    );
}

#[test]
fn a_log_truncated_to_before_the_durable_point_is_refused_with_the_count() {
    let (disk, _) = never_snapshotted_checkpointed(600);
    let wal = segment(&dir(), 1);
    disk.truncate(&wal, (SEGMENT_HEADER + 300 * OBSERVE_FRAME) as u64)
        .unwrap();
    disk.sync_data(&wal).unwrap();
    let err = open(&disk).expect_err("refused");
    assert!(
        matches!(&err, OpenError::ShortLog { file, last: 300, durable: 600 } if *file == wal),
        "{err:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("records 301 to 600 (300) are missing"),
        "{text}"
    );
    // Cut inside a record: the same refusal, not a torn tail.
    disk.truncate(&wal, (SEGMENT_HEADER + 200 * OBSERVE_FRAME + 60) as u64)
        .unwrap();
    assert!(matches!(
        open(&disk),
        Err(OpenError::ShortLog { last: 200, .. })
    ));
}

#[test]
fn a_torn_tail_after_the_durable_point_is_still_cut() {
    let (disk, ops) = never_snapshotted_checkpointed(600);
    let mut m = open(&disk).unwrap();
    let more = observes(605);
    feed(&mut m, &more[600..]);
    m.flush().unwrap();
    drop(m);
    let wal = segment(&dir(), 1);
    let len = disk.len(&wal).unwrap();
    disk.truncate(&wal, len - 30).unwrap();
    let m = open(&disk).unwrap();
    let report = m.recovery().unwrap();
    assert!(report.bytes_truncated > 0, "{report:?}");
    assert_eq!(m.applied_seq(), 604);
    assert!(same(&m, &more, 604));
    let _ = ops;
}

#[test]
fn the_operator_override_starts_and_counts_the_dropped_records() {
    // A truncated log: the 300 records it holds, 300 dropped.
    let (disk, ops) = never_snapshotted_checkpointed(600);
    let wal = segment(&dir(), 1);
    disk.truncate(&wal, (SEGMENT_HEADER + 300 * OBSERVE_FRAME) as u64)
        .unwrap();
    disk.sync_data(&wal).unwrap();
    let m = accepting(&disk);
    assert_eq!(m.recovery().unwrap().records_dropped, 300);
    assert_eq!(m.applied_seq(), 300);
    assert!(same(&m, &ops, 300));
    drop(m);
    // The manifest was rewritten: the next plain start accepts the shorter log.
    let m = open(&disk).unwrap();
    assert_eq!(m.applied_seq(), 300);
    assert_eq!(m.recovery().unwrap().records_dropped, 0);

    // A deleted only log: an empty memory, all 600 dropped, a fresh segment.
    let (disk, _) = never_snapshotted_checkpointed(600);
    disk.remove(&segment(&dir(), 1)).unwrap();
    let mut m = accepting(&disk);
    assert_eq!(m.recovery().unwrap().records_dropped, 600);
    assert_eq!(m.applied_seq(), 0);
    feed(&mut m, &ops[..5]);
    assert_eq!(m.sync().unwrap(), 5);
    drop(m);
    assert_eq!(open(&disk).unwrap().applied_seq(), 5);
}

#[test]
fn the_override_sets_aside_the_segments_after_a_hole() {
    // Three segments, 1..=10, 11..=20 and 21..=30, cut by hand from one (the daemon rotates
    // only at snapshots, but recovery reads any chain).
    let (disk, ops) = never_snapshotted_checkpointed(30);
    let wal = segment(&dir(), 1);
    let data = disk.read(&wal).unwrap();
    let frames = &data[SEGMENT_HEADER..];
    let header = |first: u64| {
        let mut h = Vec::new();
        h.extend_from_slice(b"SDMW");
        h.extend_from_slice(&1u32.to_le_bytes());
        h.extend_from_slice(&first.to_le_bytes());
        let crc = crc32fast::hash(&h);
        h.extend_from_slice(&crc.to_le_bytes());
        h
    };
    for (k, first) in [1u64, 11, 21].into_iter().enumerate() {
        let mut file = header(first);
        file.extend_from_slice(&frames[k * 10 * OBSERVE_FRAME..(k + 1) * 10 * OBSERVE_FRAME]);
        let path = segment(&dir(), first);
        disk.write_file(&path, &file).unwrap();
        disk.sync_data(&path).unwrap();
    }
    disk.sync_dir(&dir()).unwrap();
    assert_eq!(
        open(&disk).unwrap().applied_seq(),
        30,
        "three segments read"
    );
    disk.remove(&segment(&dir(), 11)).unwrap();
    // The recovery just done listed all three in the manifest.
    assert!(matches!(
        open(&disk),
        Err(OpenError::MissingSegment {
            first: 11,
            last: Some(20),
            ..
        })
    ));
    let m = accepting(&disk);
    let report = m.recovery().unwrap();
    assert_eq!(m.applied_seq(), 10);
    assert_eq!(report.records_dropped, 20);
    assert_eq!(report.files_set_aside, [segment(&dir(), 21)]);
    assert!(same(&m, &ops, 10));
    drop(m);
    let aside = dir().join("wal-00000000000000000021.log.dropped");
    assert!(disk.read(&aside).is_ok(), "set aside, not deleted");
    assert_eq!(open(&disk).unwrap().applied_seq(), 10);
}

#[test]
fn a_directory_without_a_manifest_opens_and_gets_one() {
    let (disk, ops) = never_snapshotted_checkpointed(50);
    disk.remove(&manifest()).unwrap();
    disk.sync_dir(&dir()).unwrap();
    let m = open(&disk).unwrap();
    assert!(m.recovery().unwrap().manifest_created);
    assert!(same(&m, &ops, 50));
    drop(m);
    let m = open(&disk).unwrap();
    assert!(!m.recovery().unwrap().manifest_created, "created once");
    drop(m);
    // And from then on it guards the log.
    disk.remove(&segment(&dir(), 1)).unwrap();
    assert!(matches!(
        open(&disk),
        Err(OpenError::MissingSegment { last: Some(50), .. })
    ));
}

#[test]
fn a_damaged_manifest_or_a_missing_snapshot_is_refused() {
    let (disk, _) = never_snapshotted_checkpointed(10);
    disk.corrupt(&manifest(), 17, 0x01).unwrap();
    let err = open(&disk).expect_err("refused");
    assert!(matches!(&err, OpenError::ManifestDamaged { .. }), "{err:?}");
    assert!(err.to_string().contains("MANIFEST"), "{err}");
    assert_eq!(
        accepting(&disk).applied_seq(),
        10,
        "the override ignores it"
    );

    let (disk, _) = never_snapshotted_checkpointed(10);
    disk.remove(&snapshot(&dir(), 0)).unwrap();
    let err = DurableMemory::open_or_create(disk.clone(), dir(), config(Mode::Arithmetic))
        .expect_err("not created afresh over a memory's remains");
    assert!(
        matches!(
            err,
            OpenOrCreateError::Open(OpenError::MissingSnapshot { .. })
        ),
        "{err:?}"
    );
}

#[test]
fn the_manifest_is_written_at_snapshots_and_checkpoints_not_per_write() {
    let (disk, _) = never_snapshotted_checkpointed(10);
    let mut m = open(&disk).unwrap();
    let writes = disk.stats().file_writes;
    feed(&mut m, &observes(40)[10..]);
    for _ in 0..3 {
        m.sync().unwrap();
    }
    assert_eq!(disk.stats().file_writes, writes, "syncs write no manifest");
    assert!(m.checkpoint().unwrap());
    assert!(!m.checkpoint().unwrap(), "nothing new: nothing written");
    assert_eq!(disk.stats().file_writes, writes + 1);
}

/// A memory with 10 acknowledged records and 5 more applied when the disk fills.
fn failed_on_a_full_disk(policy: FsyncPolicy) -> (SimDisk, Durable, Vec<Record>) {
    let (disk, _) = never_snapshotted_checkpointed(10);
    let ops = observes(15);
    let mut m = open(&disk).unwrap();
    m.set_fsync_policy(policy);
    feed(&mut m, &ops[10..]);
    disk.set_full(true);
    let err = m.sync().expect_err("the append fails");
    let SyncError::Fatal(f) = &err else {
        panic!("{err:?}")
    };
    assert!(f.is_transient(), "ENOSPC may clear: {f}");
    assert!(matches!(
        m.observe(&durable::state(1, 99)),
        Err(ObserveError::Poisoned(_))
    ));
    (disk, m, ops)
}

#[test]
fn a_memory_failed_by_a_full_disk_reopens_with_exactly_what_it_acknowledged() {
    let (disk, failed, ops) = failed_on_a_full_disk(FsyncPolicy::Always);
    let options = RecoveryOptions {
        up_to: Some(failed.durable_seq()),
        ..RecoveryOptions::default()
    };
    // Still full: the reopening fails and changes nothing it needs.
    assert!(DurableMemory::open_with(disk.clone(), dir(), options).is_err());
    disk.set_full(false);
    let mut m = DurableMemory::open_with(disk.clone(), dir(), options).unwrap();
    assert_eq!(m.applied_seq(), 10, "the 5 refused records are not kept");
    assert!(same(&m, &ops, 10));
    // It serves again: the refused writes, sent again, are taken, and survive a crash.
    feed(&mut m, &ops[10..]);
    assert_eq!(m.sync().unwrap(), 15);
    drop(m);
    drop(failed);
    disk.crash();
    let m = open(&disk).unwrap();
    assert_eq!(m.applied_seq(), 15);
    assert!(same(&m, &ops, 15));
}

#[test]
fn a_batch_memory_failed_by_a_full_disk_keeps_what_it_applied() {
    let window = std::time::Duration::from_millis(10);
    let (disk, failed, ops) = failed_on_a_full_disk(FsyncPolicy::Batch { window });
    disk.set_full(false);
    let mut m = open(&disk).unwrap();
    let (first, frames) = failed.unwritten();
    assert_eq!(first, 11);
    // Half the failed append reached the file: recovery kept its whole records, the rest
    // come from what the failed memory still held.
    let applied = m.apply_frames(first, frames).unwrap();
    assert_eq!(applied.skipped + applied.applied, 5);
    assert!(applied.applied > 0);
    assert_eq!(m.sync().unwrap(), 15);
    drop(m);
    disk.crash();
    let m = open(&disk).unwrap();
    assert!(same(&m, &ops, 15));
}
