//! Durability on real files (`FsStorage` in a temporary directory).

// Test helpers outside #[test] functions panic on failure too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "common/durable.rs"]
mod durable;

use std::fs::{self, OpenOptions};

use durable::{OBSERVE_FRAME, SEGMENT_HEADER, config, model, observes, segment, state};
use sdm_service::durability::{DurableMemory, FsStorage, OpenError, OpenOrCreateError, Record};
use sdm_service::engine::Mode;

fn names(dir: &std::path::Path) -> Vec<String> {
    let mut n: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    n.sort();
    n
}

#[test]
fn a_memory_round_trips_through_real_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("memories").join("arm");
    let cfg = config(Mode::SumCode);
    let ops: Vec<Record> = observes(60);
    let mut m = DurableMemory::create(FsStorage::new(), &dir, cfg.clone()).unwrap();
    for r in &ops[..40] {
        let Record::Observe(s) = r else {
            unreachable!()
        };
        m.observe(s).unwrap();
    }
    assert_eq!(m.sync().unwrap(), 40);
    assert_eq!(m.snapshot().unwrap().seq, 40);
    for r in &ops[40..] {
        let Record::Observe(s) = r else {
            unreachable!()
        };
        m.observe(s).unwrap();
    }
    assert_eq!(m.close().unwrap(), 60);
    assert_eq!(
        names(&dir),
        [
            "MANIFEST",
            "snap-00000000000000000040.bin",
            "wal-00000000000000000041.log"
        ]
    );
    let mut m = DurableMemory::open(FsStorage::new(), &dir).unwrap();
    assert_eq!(m.recovery().unwrap().records_replayed, 20);
    assert_eq!(
        m.memory().to_bytes().unwrap(),
        model(&cfg, &ops, 60).to_bytes().unwrap()
    );
    // And it keeps going where it stopped.
    m.observe(&state(1, 60)).unwrap();
    assert_eq!(m.sync().unwrap(), 61);
    drop(m);
    let m = DurableMemory::open_or_create(FsStorage::new(), &dir, cfg.clone()).unwrap();
    assert_eq!(m.applied_seq(), 61);
    assert_eq!(
        names(&dir).len(),
        3,
        "no temporary files left: {:?}",
        names(&dir)
    );
}

#[test]
fn a_truncated_file_tail_is_cut_and_the_rest_recovered() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("arm");
    let cfg = config(Mode::Arithmetic);
    let ops = observes(12);
    let mut m = DurableMemory::create(FsStorage::new(), &dir, cfg.clone()).unwrap();
    for r in &ops {
        let Record::Observe(s) = r else {
            unreachable!()
        };
        m.observe(s).unwrap();
    }
    m.sync().unwrap();
    drop(m);
    let seg = segment(&dir, 1);
    let full = (SEGMENT_HEADER + 12 * OBSERVE_FRAME) as u64;
    assert_eq!(fs::metadata(&seg).unwrap().len(), full);
    OpenOptions::new()
        .write(true)
        .open(&seg)
        .unwrap()
        .set_len(full - 30)
        .unwrap();
    let m = DurableMemory::open(FsStorage::new(), &dir).unwrap();
    let report = m.recovery().unwrap();
    assert_eq!(report.bytes_truncated, (OBSERVE_FRAME - 30) as u64);
    assert_eq!(m.applied_seq(), 11);
    assert_eq!(
        m.memory().to_bytes().unwrap(),
        model(&cfg, &ops, 11).to_bytes().unwrap()
    );
    assert_eq!(
        fs::metadata(&seg).unwrap().len(),
        full - OBSERVE_FRAME as u64
    );
}

#[test]
fn corruption_in_a_real_file_is_refused_with_its_path_and_config_conflicts_touch_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("arm");
    let cfg = config(Mode::Binary);
    let mut m = DurableMemory::create(FsStorage::new(), &dir, cfg.clone()).unwrap();
    for i in 0..5 {
        m.observe(&state(2, i)).unwrap();
    }
    m.sync().unwrap();
    drop(m);
    let seg = segment(&dir, 1);
    let before = fs::read(&seg).unwrap();
    let mut other = cfg.clone();
    other.capacity += 1;
    let err = DurableMemory::open_or_create(FsStorage::new(), &dir, other).unwrap_err();
    assert!(
        matches!(&err, OpenOrCreateError::Conflict(c) if c.differences[0].setting == "capacity"),
        "{err}"
    );
    assert_eq!(fs::read(&seg).unwrap(), before);
    let mut bad = before.clone();
    bad[SEGMENT_HEADER + OBSERVE_FRAME + 50] ^= 0xff;
    fs::write(&seg, &bad).unwrap();
    let err = DurableMemory::open(FsStorage::new(), &dir).unwrap_err();
    assert!(
        matches!(&err, OpenError::Corrupt { file, offset, .. } if *file == seg && *offset == (SEGMENT_HEADER + OBSERVE_FRAME) as u64),
        "{err}"
    );
    assert_eq!(fs::read(&seg).unwrap(), bad);
}
