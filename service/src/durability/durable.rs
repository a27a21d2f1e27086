//! [`DurableMemory`]: a memory, its write-ahead log and its snapshots in one directory.

use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime};

use crate::engine::{Memory, MemoryConfig, Observed, State};

use super::config_diff::config_differences;
use super::error::{
    ApplyError, ConfigConflict, CreateError, ObserveError, OpenError, OpenOrCreateError, Poisoned,
    ReplayFailure, SnapshotWriteError, StorageFailure, StorageOp, SyncError,
};
use super::format::{
    End, FileKind, Record, SEGMENT_HEADER_LEN, classify, encode_snapshot, scan_segment,
    segment_header, segment_name, segment_tmp_name, snapshot_name, snapshot_tmp_name,
};
use super::log::{Log, Segment, create_segment};
use super::manifest::{Manifest, write_manifest};
use super::recovery::{Plan, analyse};
use super::replica::Applied;
use super::storage::Storage;

/// When the write-ahead log is synced, and so what an acknowledgement promises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FsyncPolicy {
    /// Sync before acknowledging (default): call [`DurableMemory::sync`] after a batch of
    /// operations and acknowledge them once it returns. No acknowledged operation is lost to
    /// a process crash or a power loss (on a disk that honours `fdatasync`). Operations that
    /// arrive together share one sync (group commit).
    #[default]
    Always,
    /// Acknowledge at once; sync at least every `window` (like Redis' `appendfsync
    /// everysec`). Call [`DurableMemory::flush`] at the end of every loop iteration, so
    /// that a crash of the process loses nothing acknowledged, and [`DurableMemory::sync`]
    /// whenever [`DurableMemory::needs_sync`] says so. A power loss or kernel crash loses the
    /// operations appended since the last completed sync: at most those of the last `window`
    /// plus the time one sync takes and the loop's lateness. Recovery still yields the memory
    /// after a prefix of the operations, never a torn or reordered one.
    Batch {
        /// Longest time an operation may wait in memory or in the page cache before its sync
        /// starts.
        window: Duration,
    },
}

/// Where the latest snapshot stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SnapshotInfo {
    /// The last operation (log sequence number) it covers; 0 for the empty memory.
    pub seq: u64,
    /// When it was written, in milliseconds since the Unix epoch.
    pub unix_ms: u64,
    /// Its file.
    pub file: PathBuf,
}

/// What [`DurableMemory::open`] found and did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    /// The snapshot recovery started from.
    pub snapshot: SnapshotInfo,
    /// A newer snapshot that was damaged and skipped because the older one plus the log
    /// covers everything it held.
    pub skipped_snapshot: Option<PathBuf>,
    /// Log records applied on top of the snapshot.
    pub records_replayed: u64,
    /// The last operation in the recovered memory (its applied and durable sequence number).
    pub last_seq: u64,
    /// Bytes cut from the end of the log: an interrupted, never acknowledged write.
    pub bytes_truncated: u64,
    /// The segment that was cut.
    pub truncated_file: Option<PathBuf>,
    /// Files removed: leftover temporary snapshots, snapshots and segments that a newer
    /// snapshot covers.
    pub files_removed: usize,
    /// Records known to have been logged (by the manifest or a segment) that the recovered
    /// memory does not hold: non-zero only with [`RecoveryOptions::accept_data_loss`].
    pub records_dropped: u64,
    /// Segments after missing records, renamed `*.dropped` and ignored from now on (only with
    /// [`RecoveryOptions::accept_data_loss`]).
    pub files_set_aside: Vec<PathBuf>,
    /// The directory had no manifest (written by an older version): one was created from the
    /// files present.
    pub manifest_created: bool,
    /// Time taken.
    pub duration: Duration,
}

/// How [`DurableMemory::open_with`] treats a log that lacks records it should hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecoveryOptions {
    /// Start anyway when the manifest names a segment that is missing, when the log ends
    /// before the manifest's durable point, when the log is missing, or when records are
    /// missing between segments: recover what is there up to the first missing record, report
    /// how many records are dropped ([`RecoveryReport::records_dropped`]), set the segments
    /// after the hole aside, and rewrite the manifest. An operator's decision, never a
    /// default. Corruption inside a segment is still refused.
    pub accept_data_loss: bool,
    /// Recover no record after this one, as if the log ended there (later records are dropped
    /// like a torn tail): a memory that comes back after a storage failure keeps exactly
    /// what it acknowledged, not the records it refused.
    pub up_to: Option<u64>,
}

/// An operation's result and its log sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Logged<T> {
    /// What the engine did.
    pub outcome: T,
    /// The operation's sequence number: it is durable once [`DurableMemory::durable_seq`]
    /// reaches this.
    pub seq: u64,
}

/// A [`Memory`] whose every change is logged before it is acknowledged, in a directory of
/// its own (see the [module docs](super) for the layout and the rules).
///
/// Changes go through [`observe`](Self::observe) and [`end_sequence`](Self::end_sequence),
/// which apply them and buffer a log record; [`sync`](Self::sync) makes them durable.
/// Predictions go through [`memory_mut`](Self::memory_mut).
///
/// A failed write or sync of the log or of a snapshot poisons the memory: that call and
/// every later change, sync or snapshot fail ([`Poisoned`]). Retrying the sync could report
/// success for data the kernel has already dropped; instead the memory is reopened from its
/// files ([`open_with`](Self::open_with), which rewrites the log's tail into a new file), by a
/// new process or in place.
#[derive(Debug)]
pub struct DurableMemory<S: Storage> {
    storage: S,
    dir: PathBuf,
    memory: Memory,
    log: Log,
    policy: FsyncPolicy,
    snapshot: SnapshotInfo,
    /// Snapshot files other than the current one (a damaged newer one kept by recovery).
    other_snapshots: Vec<(u64, PathBuf)>,
    recovery: Option<RecoveryReport>,
    poison: Option<Arc<StorageFailure>>,
    /// The durable point the manifest on disk records.
    manifest_durable: u64,
}

pub(super) fn at<T>(
    result: io::Result<T>,
    op: StorageOp,
    path: &Path,
) -> Result<T, StorageFailure> {
    result.map_err(|e| StorageFailure::new(op, path, e))
}

fn now_unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The directory holding `dir` (`.` for a bare name).
fn parent_of(dir: &Path) -> PathBuf {
    match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Writes `snap-<seq>.tmp`, syncs it and renames it to `snap-<seq>.bin`. The caller syncs
/// the directory, after which the snapshot is durable.
fn write_snapshot_file<S: Storage>(
    storage: &S,
    dir: &Path,
    seq: u64,
    unix_ms: u64,
    payload: &[u8],
) -> Result<PathBuf, StorageFailure> {
    let tmp = dir.join(snapshot_tmp_name(seq));
    let file = dir.join(snapshot_name(seq));
    let bytes = encode_snapshot(seq, unix_ms, payload);
    at(storage.write_file(&tmp, &bytes), StorageOp::WriteFile, &tmp)?;
    at(storage.sync_data(&tmp), StorageOp::SyncData, &tmp)?;
    at(storage.rename(&tmp, &file), StorageOp::Rename, &tmp)?;
    Ok(file)
}

impl<S: Storage> DurableMemory<S> {
    /// Creates an empty memory in `dir` (created if missing) and makes it durable: snapshot 0
    /// holds its configuration, so a restart finds it even if it never learns anything.
    ///
    /// Refuses a directory that holds a memory already, or log records without a snapshot.
    /// Leftovers of an interrupted creation (a temporary snapshot, an empty segment) are
    /// removed. The parent of every directory created here (and of `dir`) is synced, so that
    /// the directory itself survives a crash.
    pub fn create(
        storage: S,
        dir: impl Into<PathBuf>,
        config: MemoryConfig,
    ) -> Result<Self, CreateError> {
        Self::create_at(storage, dir.into(), Memory::new(config)?, 0)
    }

    /// Creates a memory in `dir` from another memory's snapshot payload
    /// ([`Memory::to_bytes`]) taken after its operation `seq`: a follower's copy of its
    /// leader's memory. Its log continues at `seq + 1`, so that the follower's sequence
    /// numbers are the leader's. The same rules as [`create`](Self::create) apply to `dir`.
    pub fn create_from_snapshot(
        storage: S,
        dir: impl Into<PathBuf>,
        payload: &[u8],
        seq: u64,
    ) -> Result<Self, CreateError> {
        let memory = Memory::from_bytes(payload).map_err(CreateError::Decode)?;
        Self::create_at(storage, dir.into(), memory, seq)
    }

    /// Writes `memory` as snapshot `seq` and starts segment `seq + 1`.
    fn create_at(storage: S, dir: PathBuf, memory: Memory, seq: u64) -> Result<Self, CreateError> {
        let payload = memory.to_bytes()?;
        // Every directory made here is an entry of its parent, durable once the parent is
        // synced.
        let mut missing = Vec::new();
        for d in dir.ancestors().filter(|d| !d.as_os_str().is_empty()) {
            match storage.list_dir(d) {
                Ok(_) => break,
                Err(e) if e.kind() == io::ErrorKind::NotFound => missing.push(d.to_path_buf()),
                Err(e) => return Err(StorageFailure::new(StorageOp::ListDir, d, e).into()),
            }
        }
        at(storage.create_dir_all(&dir), StorageOp::CreateDir, &dir)?;
        if missing.is_empty() {
            missing.push(dir.clone());
        }
        for d in &missing {
            let parent = parent_of(d);
            at(storage.sync_dir(&parent), StorageOp::SyncDir, &parent)?;
        }
        let names = at(storage.list_dir(&dir), StorageOp::ListDir, &dir)?;
        let kinds: Vec<(PathBuf, FileKind)> = names
            .iter()
            .filter_map(|n| classify(n).map(|k| (dir.join(n), k)))
            .collect();
        if kinds
            .iter()
            .any(|(_, k)| matches!(k, FileKind::Snapshot(_)))
        {
            return Err(CreateError::AlreadyExists { dir });
        }
        let mut leftovers = Vec::new();
        for (path, kind) in kinds {
            if matches!(kind, FileKind::Segment(_))
                && at(storage.len(&path), StorageOp::Read, &path)? > SEGMENT_HEADER_LEN as u64
            {
                return Err(CreateError::OrphanLog { file: path });
            }
            leftovers.push(path);
        }
        for path in &leftovers {
            at(storage.remove(path), StorageOp::Remove, path)?;
        }
        let unix_ms = now_unix_ms();
        let file = write_snapshot_file(&storage, &dir, seq, unix_ms, &payload)?;
        let segment = create_segment(&storage, &dir, seq + 1)?;
        // One directory sync makes the snapshot, the segment and the removals durable.
        at(storage.sync_dir(&dir), StorageOp::SyncDir, &dir)?;
        // Only once they are durable may a manifest name them.
        write_manifest(
            &storage,
            &dir,
            &Manifest {
                snapshot: seq,
                durable: seq,
                segments: vec![seq + 1],
            },
        )?;
        tracing::info!(dir = %dir.display(), mode = memory.config().mode.as_str(), "created memory");
        Ok(Self {
            log: Log::new(dir.clone(), vec![segment], seq),
            storage,
            dir,
            memory,
            policy: FsyncPolicy::default(),
            snapshot: SnapshotInfo { seq, unix_ms, file },
            other_snapshots: Vec::new(),
            recovery: None,
            poison: None,
            manifest_durable: seq,
        })
    }

    /// Recovers the memory in `dir`: the newest valid snapshot, then the log after it (see
    /// the [module docs](super) for the rules). A torn tail is cut durably; corruption,
    /// missing records or a damaged snapshot are refused with the file named, leaving the
    /// directory as it was.
    pub fn open(storage: S, dir: impl Into<PathBuf>) -> Result<Self, OpenError> {
        Self::open_with(storage, dir, RecoveryOptions::default())
    }

    /// [`open`](Self::open) with options: an operator's acceptance of data loss, or a limit
    /// on the records recovered.
    pub fn open_with(
        storage: S,
        dir: impl Into<PathBuf>,
        options: RecoveryOptions,
    ) -> Result<Self, OpenError> {
        let started = Instant::now();
        let dir = dir.into();
        let plan = analyse(&storage, &dir, &options)?;
        Ok(Self::finish(storage, dir, plan, started)?)
    }

    /// Opens the memory in `dir`, or creates it with `config` if there is none. An existing
    /// memory of another configuration is refused with every differing setting listed
    /// ([`ConfigConflict`]), before anything on disk is touched.
    pub fn open_or_create(
        storage: S,
        dir: impl Into<PathBuf>,
        config: MemoryConfig,
    ) -> Result<Self, OpenOrCreateError> {
        Self::open_or_create_with(storage, dir, config, RecoveryOptions::default())
    }

    /// [`open_or_create`](Self::open_or_create) with [`RecoveryOptions`] for the opening.
    pub fn open_or_create_with(
        storage: S,
        dir: impl Into<PathBuf>,
        config: MemoryConfig,
        options: RecoveryOptions,
    ) -> Result<Self, OpenOrCreateError> {
        let started = Instant::now();
        let dir = dir.into();
        config.validate().map_err(CreateError::Config)?;
        match analyse(&storage, &dir, &options) {
            Ok(plan) => {
                let differences = config_differences(plan.memory.config(), &config);
                if !differences.is_empty() {
                    return Err(ConfigConflict { dir, differences }.into());
                }
                Ok(Self::finish(storage, dir, plan, started).map_err(OpenError::from)?)
            }
            Err(OpenError::NoMemory { .. }) => Ok(Self::create(storage, dir, config)?),
            Err(e) => Err(e.into()),
        }
    }

    /// Carries out a recovery plan: rewrites the last segment durably (without a torn tail),
    /// then removes what the snapshot covers.
    fn finish(
        storage: S,
        dir: PathBuf,
        plan: Plan,
        started: Instant,
    ) -> Result<Self, StorageFailure> {
        let Plan {
            memory,
            snapshot,
            skipped,
            mut kept,
            tail,
            tmps,
            mut obsolete,
            applied,
            replayed,
            manifest_found,
            dropped,
            set_aside,
        } = plan;
        if let Some(t) = &tail.torn {
            tracing::warn!(file = %t.path.display(), offset = t.offset, bytes = t.bytes,
                "dropping an interrupted write from the end of the log");
        }
        if dropped > 0 || !set_aside.is_empty() {
            tracing::warn!(dir = %dir.display(), records_dropped = dropped, last_seq = applied,
                set_aside = ?set_aside, "accepting data loss (--accept-data-loss): starting from what the log holds");
        }
        // Renamed before the new tail is written: a set-aside segment's name could otherwise
        // be reused by the log as it grows again.
        for path in &set_aside {
            let mut aside = path.clone().into_os_string();
            aside.push(".dropped");
            at(
                storage.rename(path, Path::new(&aside)),
                StorageOp::Rename,
                path,
            )?;
        }
        for path in &tmps {
            at(storage.remove(path), StorageOp::Remove, path)?;
        }
        let path = dir.join(segment_name(tail.first));
        let tmp = dir.join(segment_tmp_name(tail.first));
        let mut image = segment_header(tail.first).to_vec();
        image.extend_from_slice(&tail.frames);
        at(storage.write_file(&tmp, &image), StorageOp::WriteFile, &tmp)?;
        at(storage.sync_data(&tmp), StorageOp::SyncData, &tmp)?;
        at(storage.rename(&tmp, &path), StorageOp::Rename, &tmp)?;
        // Also makes the names recovery relied on (the snapshot, the kept segments) durable
        // before anything is removed or appended.
        at(storage.sync_dir(&dir), StorageOp::SyncDir, &dir)?;
        // Before anything is removed: a crash then leaves a manifest that names only files
        // present, or the old one, whose segments the removals do not touch until now.
        let mut firsts: Vec<u64> = kept.iter().map(|s| s.first).collect();
        firsts.push(tail.first);
        write_manifest(
            &storage,
            &dir,
            &Manifest {
                snapshot: snapshot.seq,
                durable: applied,
                segments: firsts,
            },
        )?;
        if !manifest_found {
            tracing::info!(dir = %dir.display(), "no manifest (a directory of an older sdmd, or the manifest was removed): created one from the files present");
        }
        obsolete.extend(tail.replaces);
        for path in &obsolete {
            at(storage.remove(path), StorageOp::Remove, path)?;
        }
        if !obsolete.is_empty() {
            at(storage.sync_dir(&dir), StorageOp::SyncDir, &dir)?;
        }
        kept.push(Segment {
            first: tail.first,
            path,
            len: image.len() as u64,
        });
        let report = RecoveryReport {
            snapshot: snapshot.clone(),
            skipped_snapshot: skipped.as_ref().map(|(_, p)| p.clone()),
            records_replayed: replayed,
            last_seq: applied,
            bytes_truncated: tail.torn.as_ref().map_or(0, |t| t.bytes),
            truncated_file: tail.torn.map(|t| t.path),
            files_removed: tmps.len() + obsolete.len(),
            records_dropped: dropped,
            files_set_aside: set_aside,
            manifest_created: !manifest_found,
            duration: started.elapsed(),
        };
        tracing::info!(dir = %dir.display(), snapshot = snapshot.seq, replayed,
            last_seq = applied, truncated = report.bytes_truncated,
            ms = report.duration.as_millis() as u64, "recovered memory");
        Ok(Self {
            log: Log::new(dir.clone(), kept, applied),
            storage,
            dir,
            memory,
            policy: FsyncPolicy::default(),
            snapshot,
            other_snapshots: skipped.into_iter().collect(),
            recovery: Some(report),
            poison: None,
            manifest_durable: applied,
        })
    }

    fn check(&self) -> Result<(), Poisoned> {
        match &self.poison {
            Some(cause) => Err(Poisoned(cause.clone())),
            None => Ok(()),
        }
    }

    fn poison(&mut self, failure: StorageFailure) -> Arc<StorageFailure> {
        tracing::error!(dir = %self.dir.display(), %failure,
            "storage failure: this copy of the memory takes no more changes; it must be reopened from its files");
        let failure = Arc::new(failure);
        self.poison = Some(failure.clone());
        failure
    }

    /// Streams one state into the memory ([`Memory::observe`]) and buffers its log record.
    /// A refused state changes nothing and logs nothing. The operation is durable after the
    /// next [`sync`](Self::sync); no I/O happens here.
    pub fn observe(&mut self, state: &State) -> Result<Logged<Observed>, ObserveError> {
        self.check()?;
        let outcome = self.memory.observe(state)?;
        let seq = self.log.append(&Record::Observe(*state));
        Ok(Logged { outcome, seq })
    }

    /// Ends a sequence ([`Memory::end_sequence`]). Returns the operation's sequence number, or
    /// `None` if the sequence was not open (nothing changed, nothing logged).
    pub fn end_sequence(&mut self, seq_id: u32) -> Result<Option<u64>, Poisoned> {
        self.check()?;
        Ok(self
            .memory
            .end_sequence(seq_id)
            .then(|| self.log.append(&Record::EndSequence(seq_id))))
    }

    /// Hands the buffered records to the operating system without syncing (one write): they
    /// survive a crash of this process, not of the machine. Returns the written sequence
    /// number. A failure is fatal.
    pub fn flush(&mut self) -> Result<u64, SyncError> {
        self.check()?;
        self.log
            .flush(&self.storage)
            .map_err(|f| SyncError::Fatal(self.poison(f)))
    }

    /// Group commit: writes every buffered record in one append and syncs the segment with
    /// one `fdatasync`; returns the durable sequence number. Nothing to do costs nothing. A
    /// failure is fatal: the memory is poisoned and the sync is never retried.
    pub fn sync(&mut self) -> Result<u64, SyncError> {
        self.check()?;
        self.log
            .sync(&self.storage)
            .map_err(|f| SyncError::Fatal(self.poison(f)))
    }

    /// Syncs the log, then writes a snapshot at the current position (`snap-<seq>.tmp`,
    /// fsync, rename, fsync of the directory), starts a new log segment, and only then removes
    /// the segments and the snapshot it covers. Does nothing if the latest snapshot is already
    /// at this position.
    ///
    /// A failure to sync the log, or to start the new segment, is fatal (the memory is
    /// poisoned). A failure while the snapshot file itself is written
    /// ([`SnapshotWriteError::NotWritten`]) is not: nothing the log holds was touched, the
    /// memory keeps working and the snapshot can be tried again later. Stale files that
    /// cannot be removed after a good snapshot are only logged; recovery ignores them.
    pub fn snapshot(&mut self) -> Result<SnapshotInfo, SnapshotWriteError> {
        self.check()?;
        let seq = self
            .log
            .sync(&self.storage)
            .map_err(|f| SnapshotWriteError::Fatal(self.poison(f)))?;
        if seq == self.snapshot.seq {
            return Ok(self.snapshot.clone());
        }
        let payload = self.memory.to_bytes()?;
        let unix_ms = now_unix_ms();
        let file = match write_snapshot_file(&self.storage, &self.dir, seq, unix_ms, &payload)
            .and_then(|file| {
                at(
                    self.storage.sync_dir(&self.dir),
                    StorageOp::SyncDir,
                    &self.dir,
                )
                .map(|()| file)
            }) {
            Ok(file) => file,
            Err(failure) => {
                // Best effort: a leftover temporary file is ignored by recovery anyway.
                let _ = self.storage.remove(&self.dir.join(snapshot_tmp_name(seq)));
                return Err(SnapshotWriteError::NotWritten(failure));
            }
        };
        // The snapshot is durable: what it covers may go.
        self.log
            .rotate(&self.storage, seq + 1)
            .map_err(|f| SnapshotWriteError::Fatal(self.poison(f)))?;
        let manifest_written = self.write_manifest_at(seq);
        let mut stale: Vec<(u64, PathBuf)> = std::mem::take(&mut self.other_snapshots);
        stale.push((self.snapshot.seq, self.snapshot.file.clone()));
        stale.retain(|(s, _)| *s != seq);
        stale.sort();
        self.snapshot = SnapshotInfo { seq, unix_ms, file };
        if !manifest_written {
            self.other_snapshots = stale;
            return Ok(self.snapshot.clone());
        }
        let removed = self.log.remove_inactive(&self.storage).and_then(|_| {
            for (_, path) in &stale {
                at(self.storage.remove(path), StorageOp::Remove, path)?;
            }
            at(
                self.storage.sync_dir(&self.dir),
                StorageOp::SyncDir,
                &self.dir,
            )
        });
        if let Err(failure) = removed {
            tracing::warn!(dir = %self.dir.display(), %failure, "files covered by the new snapshot could not be removed; they are ignored");
        }
        tracing::info!(dir = %self.dir.display(), seq, bytes = payload.len(), "snapshot written");
        Ok(self.snapshot.clone())
    }

    /// Applies a leader's records, framed as in its log (a follower's copy, see
    /// [`read_log`](super::read_log)): records this memory has applied already are skipped,
    /// the next ones are applied and logged under the leader's sequence numbers, and the
    /// first record beyond the next expected one stops it ([`Applied::gap`]). Durable after
    /// the next [`sync`](Self::sync).
    ///
    /// A record the engine refuses, or an end of a sequence that is not open, means that
    /// this memory is not a copy of the leader's any more ([`ApplyError::Diverged`]);
    /// nothing after it is applied.
    pub fn apply_frames(&mut self, first: u64, frames: &[u8]) -> Result<Applied, ApplyError> {
        self.check()?;
        let mut image = segment_header(first).to_vec();
        image.extend_from_slice(frames);
        let scan = scan_segment(&image, first);
        if let End::Torn { damage, .. } | End::Corrupt { damage, .. } = scan.end {
            return Err(ApplyError::Damaged(damage));
        }
        let mut done = Applied::default();
        for found in scan.records {
            let next = self.log.applied_seq() + 1;
            if found.seq < next {
                done.skipped += 1;
                continue;
            }
            if found.seq > next {
                done.gap = Some(next);
                break;
            }
            match found.record {
                Record::Observe(state) => match self.observe(&state) {
                    Ok(_) => {}
                    Err(ObserveError::Refused(e)) => {
                        return Err(ApplyError::Diverged {
                            seq: found.seq,
                            why: ReplayFailure::Refused(e),
                        });
                    }
                    Err(ObserveError::Poisoned(p)) => return Err(p.into()),
                },
                Record::EndSequence(seq_id) => {
                    if self.end_sequence(seq_id)?.is_none() {
                        return Err(ApplyError::Diverged {
                            seq: found.seq,
                            why: ReplayFailure::NotOpen(seq_id),
                        });
                    }
                }
            }
            done.applied += 1;
        }
        Ok(done)
    }

    /// Keeps a copy of every record written to the log from now on, for
    /// [`take_durable_records`](Self::take_durable_records): a leader's feed to its followers.
    pub fn enable_tap(&mut self) {
        self.log.enable_tap();
    }

    /// The records written since the last call, framed as in the log, once every one of them
    /// is durable: `(first seq, last seq, frames)`. `None` while there are none, or while some
    /// are written but not yet synced (they come with the next call after the sync).
    pub fn take_durable_records(&mut self) -> Option<(u64, u64, Vec<u8>)> {
        self.log.take_tap()
    }

    /// Syncs and closes the memory, recording the durable point in the manifest; returns the
    /// durable sequence number.
    pub fn close(mut self) -> Result<u64, SyncError> {
        let durable = self.sync()?;
        if let Err(failure) = self.checkpoint() {
            tracing::warn!(dir = %self.dir.display(), %failure, "the manifest could not be updated at close; the log holds everything");
        }
        Ok(durable)
    }

    /// Records the current durable point in the manifest, if it moved since the manifest was
    /// last written: a log found shorter than that at the next start is refused. Returns
    /// whether it wrote. Cheap enough to call every second or so (one small file written and
    /// synced, one rename, one directory sync), never per write. A failure changes nothing
    /// else: the log is untouched and the old manifest stays valid.
    pub fn checkpoint(&mut self) -> Result<bool, StorageFailure> {
        let durable = self.log.durable_seq();
        if self.poison.is_some() || durable <= self.manifest_durable {
            return Ok(false);
        }
        let manifest = Manifest {
            snapshot: self.snapshot.seq,
            durable,
            segments: self.log.firsts(),
        };
        write_manifest(&self.storage, &self.dir, &manifest)?;
        self.manifest_durable = durable;
        Ok(true)
    }

    /// After a rotation at snapshot `seq`: the manifest names the new segment alone. A
    /// failure is only logged — the old manifest's segments are removed only if this one is
    /// written, so it never names a file that is gone without a snapshot covering it.
    fn write_manifest_at(&mut self, seq: u64) -> bool {
        let manifest = Manifest {
            snapshot: seq,
            durable: seq,
            segments: vec![seq + 1],
        };
        match write_manifest(&self.storage, &self.dir, &manifest) {
            Ok(()) => {
                self.manifest_durable = seq;
                true
            }
            Err(failure) => {
                tracing::warn!(dir = %self.dir.display(), %failure, "the manifest could not be updated after a snapshot; covered files are kept until the next one");
                false
            }
        }
    }

    /// The memory, for reading. After a storage failure it still holds operations that may
    /// not be durable; check [`poisoned`](Self::poisoned).
    pub fn memory(&self) -> &Memory {
        &self.memory
    }

    /// The memory, for predictions ([`Memory::predict`] needs `&mut` for its scratch
    /// buffers). Writing through it ([`Memory::observe`], [`Memory::write`],
    /// [`Memory::end_sequence`]) would bypass the log and break recovery: don't.
    pub fn memory_mut(&mut self) -> &mut Memory {
        &mut self.memory
    }

    /// The storage.
    pub fn storage(&self) -> &S {
        &self.storage
    }

    /// The memory's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The fsync policy (default [`FsyncPolicy::Always`]).
    pub fn fsync_policy(&self) -> FsyncPolicy {
        self.policy
    }

    /// Changes the fsync policy (it only informs [`needs_sync`](Self::needs_sync) and
    /// [`sync_deadline`](Self::sync_deadline)).
    pub fn set_fsync_policy(&mut self, policy: FsyncPolicy) {
        self.policy = policy;
    }

    /// When the log must be synced by the policy: `None` if everything is durable; under
    /// [`FsyncPolicy::Always`] the moment the oldest unsynced operation was appended (that
    /// is, now); under [`FsyncPolicy::Batch`] that moment plus the window.
    pub fn sync_deadline(&self) -> Option<Instant> {
        let since = self.log.unsynced_since()?;
        Some(match self.policy {
            FsyncPolicy::Always => since,
            FsyncPolicy::Batch { window } => since.checked_add(window).unwrap_or(since),
        })
    }

    /// True when the policy requires a [`sync`](Self::sync) at `now`.
    pub fn needs_sync(&self, now: Instant) -> bool {
        self.sync_deadline().is_some_and(|d| now >= d)
    }

    /// Sequence number of the last operation applied (and logged, maybe only in memory).
    pub fn applied_seq(&self) -> u64 {
        self.log.applied_seq()
    }

    /// Sequence number of the last operation handed to the operating system.
    pub fn written_seq(&self) -> u64 {
        self.log.written_seq()
    }

    /// Sequence number of the last durable operation: everything up to it survives a crash.
    pub fn durable_seq(&self) -> u64 {
        self.log.durable_seq()
    }

    /// The latest snapshot.
    pub fn last_snapshot(&self) -> &SnapshotInfo {
        &self.snapshot
    }

    /// Sequence number the latest snapshot covers.
    pub fn snapshot_seq(&self) -> u64 {
        self.snapshot.seq
    }

    /// Operations logged since the latest snapshot (what a restart would replay).
    pub fn records_since_snapshot(&self) -> u64 {
        self.applied_seq() - self.snapshot.seq
    }

    /// Bytes of the live log segments handed to the storage (headers included).
    pub fn log_bytes(&self) -> u64 {
        self.log.bytes()
    }

    /// Bytes of log records buffered in memory, not yet written.
    pub fn buffered_bytes(&self) -> usize {
        self.log.buffered_bytes()
    }

    /// The records applied but not yet handed to the storage, framed as in the log: the first
    /// one's sequence number and their frames. After a storage failure they exist only here;
    /// [`apply_frames`](Self::apply_frames) on a reopened copy brings them back.
    pub fn unwritten(&self) -> (u64, &[u8]) {
        self.log.unwritten()
    }

    /// Number of live log segments.
    pub fn log_segments(&self) -> usize {
        self.log.segments()
    }

    /// What recovery found, if the memory was opened rather than created.
    pub fn recovery(&self) -> Option<&RecoveryReport> {
        self.recovery.as_ref()
    }

    /// The failure that poisoned the memory, if any.
    pub fn poisoned(&self) -> Option<Poisoned> {
        self.poison.clone().map(Poisoned)
    }
}
