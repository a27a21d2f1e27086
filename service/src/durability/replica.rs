//! What a leader hands its followers from its memory directory, and what a follower learns
//! from applying it ([`DurableMemory::apply_frames`](super::DurableMemory::apply_frames)).
//!
//! A follower copies the leader's log records exactly, under the leader's sequence numbers,
//! so its memory after record `n` is the leader's after record `n`, bit for bit: the engine
//! is deterministic (its RNG state is part of the memory). Records travel framed as in the
//! log (length, sequence number, two CRCs, payload), so a follower checks them as recovery
//! does. When the leader's log no longer reaches back far enough, the follower starts again
//! from the leader's newest snapshot
//! ([`create_from_snapshot`](super::DurableMemory::create_from_snapshot)).

use std::io;
use std::path::Path;

use super::error::{ReadLogError, StorageFailure, StorageOp};
use super::format::{
    End, FileKind, check_snapshot, classify, encode_frame, scan_segment, segment_name,
    snapshot_name,
};
use super::storage::Storage;

/// What [`apply_frames`](super::DurableMemory::apply_frames) did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Applied {
    /// Records applied (and logged).
    pub applied: u64,
    /// Records skipped because this memory had applied them already.
    pub skipped: u64,
    /// `Some(next)`: a record beyond `next`, the next one expected, came first; it and the
    /// rest were not applied. Ask the leader for the records from `next` on.
    pub gap: Option<u64>,
}

/// An answer of [`read_log`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogRead {
    /// Consecutive records `first..=last`, framed as in the log; `first > last` if there are
    /// none yet.
    Records {
        /// The first record's sequence number.
        first: u64,
        /// The last record's sequence number.
        last: u64,
        /// The frames, back to back.
        frames: Vec<u8>,
    },
    /// The log no longer holds the first record asked for: the memory's newest snapshot, its
    /// payload ([`Memory::to_bytes`](crate::engine::Memory::to_bytes)) after operation `seq`.
    Snapshot {
        /// The operation the snapshot covers.
        seq: u64,
        /// The memory.
        payload: Vec<u8>,
    },
}

/// Reads records `from..=upto` (at most `max` of them) from the memory in `dir`, as a
/// running [`DurableMemory`](super::DurableMemory) leaves it. `upto` must be durable: the
/// files are read while the memory keeps appending, so a tail being written is not looked
/// at. `from == 0` asks for the snapshot.
///
/// Safe while the memory takes a snapshot: a segment that disappears while it is read makes
/// the answer the newer snapshot.
pub fn read_log<S: Storage>(
    storage: &S,
    dir: &Path,
    from: u64,
    upto: u64,
    max: usize,
) -> Result<LogRead, ReadLogError> {
    if from == 0 {
        return newest_snapshot(storage, dir);
    }
    if from > upto {
        return Ok(LogRead::Records {
            first: from,
            last: from - 1,
            frames: Vec::new(),
        });
    }
    let names = storage
        .list_dir(dir)
        .map_err(|e| StorageFailure::new(StorageOp::ListDir, dir, e))?;
    let mut segments: Vec<u64> = names
        .iter()
        .filter_map(|n| match classify(n) {
            Some(FileKind::Segment(first)) => Some(first),
            _ => None,
        })
        .collect();
    segments.sort_unstable();
    let Some(start) = segments.iter().rposition(|&first| first <= from) else {
        return newest_snapshot(storage, dir);
    };
    let mut frames = Vec::new();
    let mut next = from;
    for &first in &segments[start..] {
        if next > upto || (next - from) as usize >= max {
            break;
        }
        if first > next {
            // A segment between was removed under us by a snapshot.
            return newest_snapshot(storage, dir);
        }
        let path = dir.join(segment_name(first));
        let data = match storage.read(&path) {
            Ok(d) => d,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return newest_snapshot(storage, dir),
            Err(e) => return Err(StorageFailure::new(StorageOp::Read, &path, e).into()),
        };
        let scan = scan_segment(&data, first);
        for found in &scan.records {
            if found.seq < next {
                continue;
            }
            if found.seq > upto || (next - from) as usize >= max {
                break;
            }
            encode_frame(found.seq, &found.record, &mut frames);
            next = found.seq + 1;
        }
        if let End::Corrupt { offset, damage } = scan.end
            && next <= upto
        {
            return Err(ReadLogError::Corrupt {
                file: path,
                offset,
                damage,
            });
        }
    }
    Ok(LogRead::Records {
        first: from,
        last: next - 1,
        frames,
    })
}

/// The newest valid snapshot in `dir`.
fn newest_snapshot<S: Storage>(storage: &S, dir: &Path) -> Result<LogRead, ReadLogError> {
    // A snapshot taken while we look removes the older one: look again.
    for _ in 0..3 {
        let names = storage
            .list_dir(dir)
            .map_err(|e| StorageFailure::new(StorageOp::ListDir, dir, e))?;
        let mut snapshots: Vec<u64> = names
            .iter()
            .filter_map(|n| match classify(n) {
                Some(FileKind::Snapshot(seq)) => Some(seq),
                _ => None,
            })
            .collect();
        snapshots.sort_unstable();
        let mut vanished = false;
        for &seq in snapshots.iter().rev() {
            let path = dir.join(snapshot_name(seq));
            let data = match storage.read(&path) {
                Ok(d) => d,
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    vanished = true;
                    break;
                }
                Err(e) => return Err(StorageFailure::new(StorageOp::Read, &path, e).into()),
            };
            if let Ok((_, payload)) = check_snapshot(&data, seq) {
                return Ok(LogRead::Snapshot {
                    seq,
                    payload: payload.to_vec(),
                });
            }
        }
        if !vanished {
            break;
        }
    }
    Err(ReadLogError::NoSnapshot {
        dir: dir.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::durability::{DurableMemory, SimDisk};
    use crate::engine::{MemoryConfig, Mode, State};

    fn state(seq_id: u32, i: u32) -> State {
        State::new(
            seq_id,
            i,
            [f64::from(i), 10.0, 20.0, 0.0, 30.0, 0.0],
            [0.5, 0.0, 0.8, 0.0, 0.0, 0.0],
        )
    }

    fn leader(disk: &SimDisk) -> DurableMemory<SimDisk> {
        let config = MemoryConfig::builder(Mode::Arithmetic)
            .radius(5.0)
            .build()
            .expect("config");
        DurableMemory::create(disk.clone(), "/l", config).expect("create")
    }

    fn copy_of(leader: &DurableMemory<SimDisk>) -> Vec<u8> {
        leader.memory().to_bytes().expect("encode")
    }

    #[test]
    fn a_follower_fed_from_the_log_equals_the_leader_bit_for_bit() {
        let disk = SimDisk::new();
        let mut l = leader(&disk);
        l.enable_tap();
        let LogRead::Snapshot { seq, payload } =
            read_log(&disk, Path::new("/l"), 0, 0, 10).expect("snapshot")
        else {
            panic!("from 0 is the snapshot");
        };
        let mut f = DurableMemory::create_from_snapshot(disk.clone(), "/f", &payload, seq)
            .expect("follower");
        for i in 0..30 {
            l.observe(&state(1, i)).expect("observe");
            if i % 7 == 6 {
                l.sync().expect("sync");
                let (first, last, frames) = l.take_durable_records().expect("tap");
                assert_eq!(last, l.durable_seq());
                let done = f.apply_frames(first, &frames).expect("apply");
                assert_eq!(done.gap, None);
            }
        }
        l.end_sequence(1).expect("end");
        l.sync().expect("sync");
        // Records read back from the leader's files, some of them applied already.
        let LogRead::Records { first, frames, .. } =
            read_log(&disk, Path::new("/l"), 20, l.durable_seq(), 100).expect("read")
        else {
            panic!("the log has them");
        };
        let done = f.apply_frames(first, &frames).expect("apply");
        assert_eq!(done.skipped, 9);
        assert_eq!(f.applied_seq(), l.applied_seq());
        assert_eq!(f.memory().to_bytes().expect("encode"), copy_of(&l));
        f.sync().expect("sync");
        drop(f);
        let reopened = DurableMemory::open(disk.clone(), "/f").expect("reopen");
        assert_eq!(reopened.applied_seq(), 31);
        assert_eq!(reopened.memory().to_bytes().expect("encode"), copy_of(&l));
    }

    /// DESIGN §14: a replica reproduces the settings its leader derived from the data.
    #[test]
    fn a_follower_derives_the_same_settings_as_its_leader() {
        let disk = SimDisk::new();
        let mut l =
            DurableMemory::create(disk.clone(), "/l", MemoryConfig::defaults(Mode::SumCode))
                .expect("create");
        l.enable_tap();
        let payload = copy_of(&l);
        let mut f =
            DurableMemory::create_from_snapshot(disk.clone(), "/f", &payload, 0).expect("follower");
        for i in 0..60 {
            l.observe(&state(1, i)).expect("observe");
            if i % 25 == 24 {
                // Part of the first take reaches the follower while both still hold it.
                l.sync().expect("sync");
                let (first, _, frames) = l.take_durable_records().expect("tap");
                f.apply_frames(first, &frames).expect("apply");
                assert!(f.memory().awaits_scale());
            }
        }
        l.end_sequence(1).expect("end");
        l.sync().expect("sync");
        let (first, _, frames) = l.take_durable_records().expect("tap");
        f.apply_frames(first, &frames).expect("apply");
        assert!(l.memory().scale().is_some());
        assert_eq!(f.memory().scale(), l.memory().scale());
        assert_eq!(
            f.memory().config().radius.to_bits(),
            l.memory().config().radius.to_bits()
        );
        // The level too: sum-code at its defaults derives it from the same take.
        assert!(l.memory().config().derive.resolution);
        let levels =
            |m: &DurableMemory<SimDisk>| m.memory().config().fields.map(|r| r.resolution.to_bits());
        assert_eq!(levels(&f), levels(&l));
        assert_eq!(f.memory().to_bytes().expect("encode"), copy_of(&l));
    }

    #[test]
    fn a_record_beyond_the_next_stops_at_the_gap() {
        let disk = SimDisk::new();
        let mut l = leader(&disk);
        let payload = copy_of(&l);
        let mut f =
            DurableMemory::create_from_snapshot(disk.clone(), "/f", &payload, 0).expect("follower");
        for i in 0..10 {
            l.observe(&state(1, i)).expect("observe");
        }
        l.sync().expect("sync");
        let LogRead::Records { first, frames, .. } =
            read_log(&disk, Path::new("/l"), 4, 10, 100).expect("read")
        else {
            panic!("the log has them");
        };
        let done = f.apply_frames(first, &frames).expect("apply");
        assert_eq!(
            done,
            Applied {
                applied: 0,
                skipped: 0,
                gap: Some(1)
            }
        );
        assert_eq!(f.applied_seq(), 0);
    }

    #[test]
    fn after_a_snapshot_the_covered_records_come_as_the_snapshot() {
        let disk = SimDisk::new();
        let mut l = leader(&disk);
        for i in 0..10 {
            l.observe(&state(1, i)).expect("observe");
        }
        l.snapshot().expect("snapshot");
        l.observe(&state(1, 10)).expect("observe");
        l.sync().expect("sync");
        let dir = Path::new("/l");
        assert!(matches!(
            read_log(&disk, dir, 3, 11, 100),
            Ok(LogRead::Snapshot { seq: 10, .. })
        ));
        assert!(matches!(
            read_log(&disk, dir, 11, 11, 100),
            Ok(LogRead::Records {
                first: 11,
                last: 11,
                ..
            })
        ));
        // Nothing yet beyond what is durable.
        assert!(matches!(
            read_log(&disk, dir, 12, 11, 100),
            Ok(LogRead::Records {
                first: 12,
                last: 11,
                ..
            })
        ));
    }

    #[test]
    fn damaged_frames_are_refused_and_change_nothing() {
        let disk = SimDisk::new();
        let mut l = leader(&disk);
        l.enable_tap();
        let payload = copy_of(&l);
        let mut f =
            DurableMemory::create_from_snapshot(disk.clone(), "/f", &payload, 0).expect("follower");
        for i in 0..3 {
            l.observe(&state(1, i)).expect("observe");
        }
        l.sync().expect("sync");
        let (first, _, mut frames) = l.take_durable_records().expect("tap");
        let last = frames.len() - 1;
        frames[last] ^= 1;
        assert!(matches!(
            f.apply_frames(first, &frames),
            Err(crate::durability::ApplyError::Damaged(_))
        ));
        assert_eq!(f.applied_seq(), 0);
    }
}
