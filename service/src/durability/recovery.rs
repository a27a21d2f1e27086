//! Recovery of a [`DurableMemory`](super::DurableMemory) from its directory: what the
//! snapshots, the manifest and the log segments on disk say, checked against each other and
//! replayed in RAM into a [`Plan`], before anything on disk is changed.

use std::io;
use std::path::{Path, PathBuf};

use crate::engine::Memory;

use super::durable::{RecoveryOptions, SnapshotInfo, at};
use super::error::{Damage, OpenError, ReplayFailure, StorageFailure, StorageOp};
use super::format::{
    End, FileKind, Record, classify, decode_snapshot, scan_segment, segment_name, snapshot_name,
};
use super::log::Segment;
use super::manifest::{MANIFEST_NAME, Manifest};
use super::storage::Storage;

/// The interrupted write dropped from the end of the last segment.
#[derive(Debug)]
pub(super) struct TornTail {
    pub(super) path: PathBuf,
    pub(super) offset: u64,
    pub(super) bytes: u64,
}

/// The last segment as recovery rewrites it.
///
/// Recovery never appends to the old last segment: its records may sit in the page cache
/// only, written by a process whose `fdatasync` failed. Linux then marks those pages clean,
/// and a later `fdatasync` reports success without writing them. Writing the records anew,
/// into a fresh file that is synced and renamed into place, makes them durable for certain
/// (or fails loudly), and drops a torn tail at the same time.
#[derive(Debug)]
pub(super) struct Tail {
    /// The sequence number of its first record.
    pub(super) first: u64,
    /// Its frames, byte for byte from the old segment: the records after the snapshot.
    pub(super) frames: Vec<u8>,
    /// The old last segment, if it had another name (it is then covered and removed).
    pub(super) replaces: Option<PathBuf>,
    pub(super) torn: Option<TornTail>,
}

/// What recovery found, before it changes anything on disk.
#[derive(Debug)]
pub(super) struct Plan {
    pub(super) memory: Memory,
    pub(super) snapshot: SnapshotInfo,
    pub(super) skipped: Option<(u64, PathBuf)>,
    /// Segments before the last, kept as they are.
    pub(super) kept: Vec<Segment>,
    pub(super) tail: Tail,
    /// Temporary files, removed first.
    pub(super) tmps: Vec<PathBuf>,
    /// Segments and snapshots that the snapshot covers, removed oldest first once the new
    /// tail is durable.
    pub(super) obsolete: Vec<PathBuf>,
    /// The last operation of the recovered memory.
    pub(super) applied: u64,
    pub(super) replayed: u64,
    /// The directory had a manifest (else recovery creates one).
    pub(super) manifest_found: bool,
    /// Records known to be logged that the recovered memory lacks (accepted data loss).
    pub(super) dropped: u64,
    /// Segments after a hole, renamed aside (accepted data loss).
    pub(super) set_aside: Vec<PathBuf>,
}

/// The log replayed on top of one snapshot.
#[derive(Debug)]
pub(super) struct Replayed {
    pub(super) memory: Memory,
    pub(super) kept: Vec<Segment>,
    pub(super) covered: Vec<PathBuf>,
    pub(super) tail: Tail,
    pub(super) applied: u64,
    pub(super) replayed: u64,
}

fn apply(memory: &mut Memory, record: &Record) -> Result<(), ReplayFailure> {
    match record {
        Record::Observe(state) => memory
            .observe(state)
            .map(drop)
            .map_err(ReplayFailure::Refused),
        Record::EndSequence(seq_id) => {
            if memory.end_sequence(*seq_id) {
                Ok(())
            } else {
                Err(ReplayFailure::NotOpen(*seq_id))
            }
        }
    }
}

/// Replays the log after snapshot `snap_seq`; `segments` are the first sequence numbers of
/// all segment files, ascending.
fn replay<S: Storage>(
    storage: &S,
    dir: &Path,
    segments: &[u64],
    snap_seq: u64,
    mut memory: Memory,
    options: &RecoveryOptions,
) -> Result<Replayed, OpenError> {
    let seg_path = |first: u64| dir.join(segment_name(first));
    // A snapshot is written only while its log exists, and its covered segments go only
    // after the next segment exists: past the first snapshot a log is never legitimately
    // absent. Without this check a deleted log would silently roll the memory back.
    if segments.is_empty() && snap_seq > 0 && !options.accept_data_loss {
        return Err(OpenError::MissingLog {
            dir: dir.to_path_buf(),
            snapshot: snap_seq,
        });
    }
    // Segments starting at or before the record after the snapshot: only the last of them
    // can hold records the snapshot does not cover.
    let start = match segments.iter().rposition(|&f| f <= snap_seq + 1) {
        Some(i) => i,
        None => match segments.first() {
            Some(&found) => {
                return Err(OpenError::Gap {
                    file: seg_path(found),
                    expected: snap_seq + 1,
                    found,
                });
            }
            None => 0,
        },
    };
    let mut covered: Vec<PathBuf> = segments[..start].iter().map(|&f| seg_path(f)).collect();
    let chain = &segments[start..];
    let mut kept = Vec::new();
    let mut tail = Tail {
        first: snap_seq + 1,
        frames: Vec::new(),
        replaces: None,
        torn: None,
    };
    let mut next: Option<u64> = None;
    let mut replayed = 0;
    for (k, &first) in chain.iter().enumerate() {
        let path = seg_path(first);
        let is_last = k + 1 == chain.len();
        if let Some(expected) = next
            && expected != first
        {
            return Err(OpenError::Gap {
                file: path,
                expected,
                found: first,
            });
        }
        let data = at(storage.read(&path), StorageOp::Read, &path)?;
        let scan = scan_segment(&data, first);
        let mut end = data.len() as u64;
        match scan.end {
            End::Clean => {}
            // Segments before the last were synced whole before the next one was created: a
            // tear there is damage.
            End::Torn { offset, .. } if is_last => {
                tail.torn = Some(TornTail {
                    path: path.clone(),
                    offset,
                    bytes: end - offset,
                });
                end = offset;
            }
            End::Torn { offset, damage } | End::Corrupt { offset, damage } => {
                return Err(OpenError::Corrupt {
                    file: path,
                    offset,
                    damage,
                });
            }
        }
        let mut records = &scan.records[..];
        if is_last
            && let Some(limit) = options.up_to
            && let Some(cut) = records.iter().position(|f| f.seq > limit)
        {
            let offset = records[cut].offset;
            tail.torn = Some(TornTail {
                path: path.clone(),
                offset,
                bytes: data.len() as u64 - offset,
            });
            end = offset;
            records = &records[..cut];
        }
        for found in records {
            if found.seq <= snap_seq {
                continue;
            }
            apply(&mut memory, &found.record).map_err(|failure| OpenError::Replay {
                file: path.clone(),
                offset: found.offset,
                seq: found.seq,
                failure,
            })?;
            replayed += 1;
        }
        let last = records.last().map_or(first.saturating_sub(1), |f| f.seq);
        next = Some(last + 1);
        if is_last {
            // Records the snapshot covers need not be rewritten.
            let keep_from = first.max(snap_seq + 1);
            let from = records
                .iter()
                .find(|f| f.seq >= keep_from)
                .map_or(end, |f| f.offset);
            tail.first = keep_from;
            tail.frames = data[from as usize..end as usize].to_vec();
            tail.replaces = (keep_from != first).then(|| path.clone());
        } else {
            kept.push(Segment {
                first,
                path,
                len: data.len() as u64,
            });
        }
    }
    let log_end = next.map_or(snap_seq, |n| n - 1);
    if log_end < snap_seq {
        // The log stops short of the snapshot (which covers it): start afresh after it.
        covered.extend(kept.drain(..).map(|s| s.path));
        covered.extend(chain.last().map(|&f| seg_path(f)));
        tail = Tail {
            first: snap_seq + 1,
            frames: Vec::new(),
            replaces: None,
            torn: None,
        };
    }
    Ok(Replayed {
        memory,
        kept,
        covered,
        tail,
        applied: log_end.max(snap_seq),
        replayed,
    })
}

/// The manifest, if the directory has one (`present`). A damaged one is refused unless data
/// loss is accepted; it is then ignored (and rewritten by recovery).
fn load_manifest<S: Storage>(
    storage: &S,
    dir: &Path,
    present: bool,
    options: &RecoveryOptions,
) -> Result<Option<Manifest>, OpenError> {
    if !present {
        return Ok(None);
    }
    let file = dir.join(MANIFEST_NAME);
    let data = at(storage.read(&file), StorageOp::Read, &file)?;
    match Manifest::decode(&data) {
        Ok(m) => Ok(Some(m)),
        Err(damage) if options.accept_data_loss => {
            tracing::warn!(file = %file.display(), %damage, "damaged manifest ignored (--accept-data-loss); recovery writes a new one");
            Ok(None)
        }
        Err(damage) => Err(OpenError::ManifestDamaged { file, damage }),
    }
}

/// Refuses a segment the manifest lists that is gone although the newest snapshot does not
/// cover it. A listed segment ends where the next listed one begins; the last listed one
/// where a later segment on disk begins (segments are rotated only after a sync), or at an
/// unknown record if there is none.
fn check_listed(
    dir: &Path,
    manifest: &Manifest,
    segments: &[u64],
    newest_snapshot: u64,
) -> Result<(), OpenError> {
    for (i, &first) in manifest.segments.iter().enumerate() {
        if segments.binary_search(&first).is_ok() {
            continue;
        }
        let end = match manifest.segments.get(i + 1) {
            Some(&next) => Some(next - 1),
            None => segments.iter().find(|&&f| f > first).map(|&f| f - 1),
        };
        if end.is_some_and(|e| e <= newest_snapshot) {
            continue;
        }
        let from = first.max(newest_snapshot + 1);
        return Err(OpenError::MissingSegment {
            file: dir.join(segment_name(first)),
            first: from,
            last: end.or((manifest.durable >= from).then_some(manifest.durable)),
        });
    }
    Ok(())
}

/// Where an operator's `accept_data_loss` cuts the log: the segments up to the first hole
/// are recovered, the ones after it set aside.
pub(super) struct Cut {
    /// Segments kept (a prefix of the list).
    pub(super) keep: usize,
    /// The highest sequence number found in any segment, set-aside ones included.
    pub(super) highest: u64,
}

fn cut_at_hole<S: Storage>(
    storage: &S,
    dir: &Path,
    segments: &[u64],
    snap_seq: u64,
) -> Result<Cut, OpenError> {
    let start = segments.iter().rposition(|&f| f <= snap_seq + 1);
    // No segment holds the record after the snapshot: every one lies beyond a hole.
    let mut keep = if start.is_some() { segments.len() } else { 0 };
    let mut highest = 0;
    let mut next: Option<u64> = None;
    for (k, &first) in segments.iter().enumerate().skip(start.unwrap_or(0)) {
        let path = dir.join(segment_name(first));
        let data = at(storage.read(&path), StorageOp::Read, &path)?;
        let last = scan_segment(&data, first)
            .records
            .last()
            .map_or(first.saturating_sub(1), |f| f.seq);
        highest = highest.max(last);
        if keep == segments.len() && next.is_some_and(|n| n != first) {
            keep = k;
        }
        next = Some(last + 1);
    }
    Ok(Cut { keep, highest })
}

/// Checks a recovery plan against the manifest's durable point: a log that ends before it
/// is refused, unless data loss is accepted, when the dropped records are counted.
fn settle(
    mut plan: Plan,
    dir: &Path,
    manifest: Option<&Manifest>,
    last_segment: Option<u64>,
    highest_seen: u64,
    options: &RecoveryOptions,
) -> Result<Plan, OpenError> {
    let durable = manifest.map_or(0, |m| m.durable);
    if options.accept_data_loss {
        plan.dropped = durable.max(highest_seen).saturating_sub(plan.applied);
    } else if plan.applied < durable {
        return Err(OpenError::ShortLog {
            file: last_segment.map_or_else(|| dir.to_path_buf(), |f| dir.join(segment_name(f))),
            last: plan.applied,
            durable,
        });
    }
    Ok(plan)
}

/// Reads the directory and recovers the memory in RAM, changing nothing on disk.
pub(super) fn analyse<S: Storage>(
    storage: &S,
    dir: &Path,
    options: &RecoveryOptions,
) -> Result<Plan, OpenError> {
    let names = match storage.list_dir(dir) {
        Ok(names) => names,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Err(OpenError::NoMemory {
                dir: dir.to_path_buf(),
            });
        }
        Err(e) => return Err(StorageFailure::new(StorageOp::ListDir, dir, e).into()),
    };
    let mut snapshots = Vec::new();
    let mut segments = Vec::new();
    let mut tmps = Vec::new();
    let has_manifest = names.iter().any(|n| n == MANIFEST_NAME);
    for name in names {
        match classify(&name) {
            Some(FileKind::Snapshot(seq)) => snapshots.push(seq),
            Some(FileKind::Segment(first)) => segments.push(first),
            Some(FileKind::Tmp) => tmps.push(dir.join(name)),
            None => {}
        }
    }
    snapshots.sort_unstable();
    segments.sort_unstable();
    tmps.sort();
    let manifest = load_manifest(storage, dir, has_manifest, options)?;
    let last_segment = segments.last().copied();
    let newest = snapshots.last().copied();
    let mut set_aside = Vec::new();
    let mut highest_seen = 0;
    if options.accept_data_loss {
        let cut = cut_at_hole(storage, dir, &segments, newest.unwrap_or(0))?;
        set_aside = segments
            .split_off(cut.keep)
            .into_iter()
            .map(|f| dir.join(segment_name(f)))
            .collect();
        highest_seen = cut.highest;
    } else if let Some(m) = &manifest {
        let Some(newest) = newest else {
            return Err(OpenError::MissingSnapshot {
                file: dir.join(snapshot_name(m.snapshot)),
            });
        };
        check_listed(dir, m, &segments, newest)?;
    }
    let mut damaged: Option<(u64, PathBuf, Damage)> = None;
    for &seq in snapshots.iter().rev() {
        let file = dir.join(snapshot_name(seq));
        let data = at(storage.read(&file), StorageOp::Read, &file)?;
        let loaded = match decode_snapshot(&data, seq) {
            Ok(loaded) => loaded,
            Err(damage) => {
                tracing::warn!(file = %file.display(), %damage, "damaged snapshot");
                damaged.get_or_insert((seq, file, damage));
                continue;
            }
        };
        let result = replay(storage, dir, &segments, seq, loaded.memory, options);
        let snapshot = SnapshotInfo {
            seq,
            unix_ms: loaded.unix_ms,
            file,
        };
        let (r, skipped, older) = match (result, damaged) {
            (Ok(r), None) => {
                let older: Vec<PathBuf> = snapshots
                    .iter()
                    .filter(|&&s| s < seq)
                    .map(|&s| dir.join(snapshot_name(s)))
                    .collect();
                (r, None, older)
            }
            // An older snapshot stands in for a damaged newer one only if the log brings it at
            // least as far: the result is then the very memory the damaged one would give.
            (Ok(r), Some((newer, file, _))) if r.applied >= newer => {
                tracing::warn!(damaged = %file.display(), using = %snapshot.file.display(),
                    "recovering from an older snapshot and the log");
                (r, Some((newer, file)), Vec::new())
            }
            (Err(e), None) => return Err(e),
            (_, Some((_, file, damage))) => {
                return Err(OpenError::SnapshotDamaged { file, damage });
            }
        };
        let mut obsolete = r.covered;
        obsolete.extend(older);
        let plan = Plan {
            memory: r.memory,
            snapshot,
            skipped,
            kept: r.kept,
            tail: r.tail,
            tmps,
            obsolete,
            applied: r.applied,
            replayed: r.replayed,
            manifest_found: manifest.is_some(),
            dropped: 0,
            set_aside,
        };
        return settle(
            plan,
            dir,
            manifest.as_ref(),
            last_segment,
            highest_seen,
            options,
        );
    }
    match damaged {
        Some((_, file, damage)) => Err(OpenError::SnapshotDamaged { file, damage }),
        None => Err(OpenError::NoMemory {
            dir: dir.to_path_buf(),
        }),
    }
}
