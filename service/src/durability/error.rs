//! The errors of the durability layer: one enum per operation.

use std::fmt;
use std::io;
use std::path::PathBuf;
use std::sync::Arc;

use crate::engine::{ConfigError, SnapshotError, WriteError};

/// A [`Storage`](super::Storage) operation, named in errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageOp {
    /// Creating a directory.
    CreateDir,
    /// Listing a directory.
    ListDir,
    /// Reading a file.
    Read,
    /// Appending to a file.
    Append,
    /// `fdatasync` of a file.
    SyncData,
    /// Writing a new file.
    WriteFile,
    /// Renaming a file.
    Rename,
    /// Syncing a directory.
    SyncDir,
    /// Removing a file.
    Remove,
    /// Truncating a file.
    Truncate,
}

impl fmt::Display for StorageOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            StorageOp::CreateDir => "create directory",
            StorageOp::ListDir => "list directory",
            StorageOp::Read => "read",
            StorageOp::Append => "append to",
            StorageOp::SyncData => "fdatasync",
            StorageOp::WriteFile => "write",
            StorageOp::Rename => "rename",
            StorageOp::SyncDir => "sync directory",
            StorageOp::Remove => "remove",
            StorageOp::Truncate => "truncate",
        })
    }
}

/// A storage operation that failed, with the file it was applied to.
///
/// The operating system's error is part of the message and deliberately not a `source()`:
/// a storage failure travels to clients as one line, and an error chain printed with `{:#}`
/// would otherwise say it twice.
#[derive(Debug, thiserror::Error)]
#[error("{op} {}: {error}", path.display())]
pub struct StorageFailure {
    /// What was attempted.
    pub op: StorageOp,
    /// The file or directory.
    pub path: PathBuf,
    /// What the operating system (or the simulated disk) said.
    pub error: io::Error,
}

impl StorageFailure {
    /// Whether a retry may cure it (a full disk, a read-only or unavailable file system)
    /// rather than the data being at fault.
    pub fn is_transient(&self) -> bool {
        matches!(
            self.error.raw_os_error(),
            Some(
                libc::ENOSPC
                    | libc::EFBIG
                    | libc::EROFS
                    | libc::EDQUOT
                    | libc::EIO
                    | libc::EACCES
                    | libc::EPERM
                    | libc::EAGAIN
            )
        ) || matches!(
            self.error.kind(),
            io::ErrorKind::PermissionDenied
                | io::ErrorKind::StorageFull
                | io::ErrorKind::ReadOnlyFilesystem
        )
    }
}

impl StorageFailure {
    pub(crate) fn new(op: StorageOp, path: impl Into<PathBuf>, error: io::Error) -> Self {
        Self {
            op,
            path: path.into(),
            error,
        }
    }
}

/// A [`DurableMemory`](super::DurableMemory) that refuses all work because a write or sync
/// of its log or snapshots failed earlier. It must be reopened from its files (see the
/// module docs on why a failed sync is never retried).
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "the memory is unusable after an earlier storage failure ({0}); it must be reopened from its files"
)]
pub struct Poisoned(pub Arc<StorageFailure>);

impl Poisoned {
    /// The failure that poisoned the memory.
    pub fn cause(&self) -> &StorageFailure {
        &self.0
    }
}

/// What is wrong with a damaged log segment, record or snapshot.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Damage {
    /// The file does not start with the expected magic bytes.
    #[error("bad magic bytes")]
    BadMagic,
    /// The file was written in a format this build does not know.
    #[error("unsupported format version {0}")]
    UnsupportedFormat(u32),
    /// The file is shorter than its header.
    #[error("the header is incomplete")]
    IncompleteHeader,
    /// A header's checksum does not match.
    #[error("header checksum mismatch")]
    HeaderChecksum,
    /// A record frame ends beyond the end of its file.
    #[error("the record is incomplete")]
    IncompleteRecord,
    /// A record's or snapshot's payload checksum does not match.
    #[error("payload checksum mismatch")]
    PayloadChecksum,
    /// A length field disagrees with the data.
    #[error("length {found}, expected {expected}")]
    Length {
        /// What the format requires.
        expected: u64,
        /// What was found.
        found: u64,
    },
    /// The sequence number in the file is not the one its position requires.
    #[error("sequence number {found}, expected {expected}")]
    Sequence {
        /// The sequence number the position requires.
        expected: u64,
        /// The one written.
        found: u64,
    },
    /// A record of a type this build does not know (written by a newer version?).
    #[error("unknown record type {0}")]
    UnknownRecord(u8),
    /// The payload is not a memory snapshot.
    #[error("the memory does not decode: {0}")]
    Decode(String),
}

/// Why [`DurableMemory::create`](super::DurableMemory::create) failed. Nothing was
/// acknowledged; the directory holds no memory (or the one that was there already).
#[derive(Debug, thiserror::Error)]
pub enum CreateError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The directory already holds a memory (a snapshot).
    #[error("{} already holds a memory", dir.display())]
    AlreadyExists {
        /// The memory's directory.
        dir: PathBuf,
    },
    /// The directory holds log records but no snapshot: refusing to overwrite them.
    #[error("{} holds log records but no snapshot; refusing to overwrite it", file.display())]
    OrphanLog {
        /// The segment with records.
        file: PathBuf,
    },
    /// A file operation failed.
    #[error(transparent)]
    Storage(#[from] StorageFailure),
    /// The empty memory could not be encoded.
    #[error("the memory could not be encoded: {0}")]
    Encode(#[from] SnapshotError),
    /// The snapshot payload to create it from does not decode
    /// ([`create_from_snapshot`](super::DurableMemory::create_from_snapshot)).
    #[error("the snapshot does not decode: {0}")]
    Decode(SnapshotError),
}

/// Why [`DurableMemory::apply_frames`](super::DurableMemory::apply_frames) stopped.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ApplyError {
    /// The frames are damaged (a checksum, a length, a sequence number out of order):
    /// nothing of them was applied.
    #[error("the leader's records are damaged: {0}")]
    Damaged(Damage),
    /// A record the leader logged cannot be applied here: this memory is no copy of the
    /// leader's any more (the leader's memory was dropped and created anew, say). The records
    /// before it were applied.
    #[error("record {seq} cannot be applied ({why}): this copy has diverged from the leader's")]
    Diverged {
        /// The record's sequence number.
        seq: u64,
        /// What went wrong.
        why: ReplayFailure,
    },
    /// The memory is poisoned by an earlier storage failure.
    #[error(transparent)]
    Poisoned(#[from] Poisoned),
}

/// Why [`read_log`](super::read_log) failed.
#[derive(Debug, thiserror::Error)]
pub enum ReadLogError {
    /// A file could not be listed or read.
    #[error(transparent)]
    Storage(#[from] StorageFailure),
    /// A segment is damaged where the records asked for lie.
    #[error("{} is damaged at byte {offset}: {damage}", file.display())]
    Corrupt {
        /// The segment.
        file: PathBuf,
        /// Where the damage starts.
        offset: u64,
        /// What is wrong.
        damage: Damage,
    },
    /// The directory holds no valid snapshot (no memory, or one being dropped).
    #[error("{} holds no valid snapshot", dir.display())]
    NoSnapshot {
        /// The memory's directory.
        dir: PathBuf,
    },
}

/// How replaying a logged operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayFailure {
    /// The engine refused a logged state (it accepted it when it was logged).
    #[error("the engine refused it: {0}")]
    Refused(WriteError),
    /// A logged end of a sequence that is not open.
    #[error("sequence {0} is not open")]
    NotOpen(u32),
}

/// Why [`DurableMemory::open`](super::DurableMemory::open) refused to recover a memory. The
/// directory is left as it was.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The directory holds no memory (no snapshot), or does not exist.
    #[error("no memory in {}", dir.display())]
    NoMemory {
        /// The directory.
        dir: PathBuf,
    },
    /// A file operation failed.
    #[error(transparent)]
    Storage(#[from] StorageFailure),
    /// The newest snapshot is damaged and no older snapshot plus the log covers as much.
    #[error("snapshot {} is damaged: {damage}", file.display())]
    SnapshotDamaged {
        /// The snapshot.
        file: PathBuf,
        /// What is wrong with it.
        damage: Damage,
    },
    /// A damaged log record followed by more data (or in a segment that is not the last):
    /// acknowledged records may be behind it, so nothing is truncated.
    #[error("write-ahead log {} is corrupt at byte {offset}: {damage}", file.display())]
    Corrupt {
        /// The log segment.
        file: PathBuf,
        /// Byte offset of the damaged header or record in the file.
        offset: u64,
        /// What is wrong.
        damage: Damage,
    },
    /// The snapshot covers operations up to `snapshot` but no log segment exists at all: the
    /// write-ahead log was deleted, and whatever it held after the snapshot is lost.
    #[error("{}: the snapshot covers record {snapshot} but the write-ahead log is missing (deleted?): refusing to roll the memory back silently", dir.display())]
    MissingLog {
        /// The memory's directory.
        dir: PathBuf,
        /// The sequence number the snapshot covers.
        snapshot: u64,
    },
    /// The manifest lists a log segment that is gone, and no snapshot covers its records.
    #[error("write-ahead log {} is missing although the manifest lists it: {}", file.display(), lost(*first, *last))]
    MissingSegment {
        /// The missing segment.
        file: PathBuf,
        /// The first record lost.
        first: u64,
        /// The last record known lost, when the manifest or the next segment says; `None` if
        /// the segment was the last and the manifest's durable point precedes it.
        last: Option<u64>,
    },
    /// The log ends before the durable point the manifest records: synced records are gone
    /// (a truncated or deleted segment).
    #[error("write-ahead log {} ends at record {last} but the manifest records {durable} as durable: records {} to {durable} ({}) are missing", file.display(), last + 1, durable - last)]
    ShortLog {
        /// The last segment (or the directory, if there is none).
        file: PathBuf,
        /// The last record the log holds.
        last: u64,
        /// The manifest's durable point.
        durable: u64,
    },
    /// The manifest records a memory but no snapshot is left (deleted?).
    #[error("snapshot {} is missing although the manifest records it: the memory's data is gone", file.display())]
    MissingSnapshot {
        /// The snapshot the manifest names.
        file: PathBuf,
    },
    /// The manifest does not decode (a flipped bit, a foreign file).
    #[error("manifest {} is damaged: {damage}", file.display())]
    ManifestDamaged {
        /// The manifest.
        file: PathBuf,
        /// What is wrong with it.
        damage: Damage,
    },
    /// Records are missing between the snapshot and the log or between two log segments.
    #[error("write-ahead log {} starts at record {found}, expected {expected}: records are missing", file.display())]
    Gap {
        /// The segment after the gap.
        file: PathBuf,
        /// The sequence number that should come next.
        expected: u64,
        /// The first sequence number of the segment.
        found: u64,
    },
    /// A logged operation does not apply to the memory recovered so far.
    #[error("record {seq} in {} at byte {offset} does not replay: {failure}", file.display())]
    Replay {
        /// The log segment.
        file: PathBuf,
        /// Byte offset of the record.
        offset: u64,
        /// Its sequence number.
        seq: u64,
        /// What went wrong.
        failure: ReplayFailure,
    },
}

/// "records 5 to 9 (5) are lost", or from 5 on when the end is unknown.
fn lost(first: u64, last: Option<u64>) -> String {
    match last {
        Some(last) if last >= first => {
            format!("records {first} to {last} ({}) are lost", last - first + 1)
        }
        _ => format!(
            "the records from {first} on are lost (how many is not known: the manifest's durable point precedes them)"
        ),
    }
}

/// One setting in which a stored memory differs from the requested configuration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigDifference {
    /// The setting, e.g. `radius` or `fields[j3].resolution`.
    pub setting: String,
    /// Its value in the stored memory.
    pub stored: String,
    /// Its requested value.
    pub requested: String,
}

impl fmt::Display for ConfigDifference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: stored {}, requested {}",
            self.setting, self.stored, self.requested
        )
    }
}

/// The stored memory was created with another configuration than the one requested.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the memory in {} was created with a different configuration ({}); its data is left untouched", dir.display(), list(differences))]
pub struct ConfigConflict {
    /// The memory's directory.
    pub dir: PathBuf,
    /// Every differing setting.
    pub differences: Vec<ConfigDifference>,
}

fn list(differences: &[ConfigDifference]) -> String {
    differences
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// Why [`DurableMemory::open_or_create`](super::DurableMemory::open_or_create) failed.
#[derive(Debug, thiserror::Error)]
pub enum OpenOrCreateError {
    /// Recovering the existing memory failed.
    #[error(transparent)]
    Open(#[from] OpenError),
    /// Creating the memory failed.
    #[error(transparent)]
    Create(#[from] CreateError),
    /// The existing memory's configuration differs from the requested one.
    #[error(transparent)]
    Conflict(#[from] ConfigConflict),
}

/// Why [`DurableMemory::observe`](super::DurableMemory::observe) failed.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ObserveError {
    /// The engine refused the state (bad value, index not increasing): nothing changed and
    /// nothing was logged.
    #[error(transparent)]
    Refused(#[from] WriteError),
    /// The memory is poisoned by an earlier storage failure.
    #[error(transparent)]
    Poisoned(#[from] Poisoned),
}

/// Why [`DurableMemory::sync`](super::DurableMemory::sync) or
/// [`DurableMemory::flush`](super::DurableMemory::flush) failed. Both variants are fatal:
/// the memory is poisoned and must be reopened from its files.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SyncError {
    /// Writing or syncing the log failed now; the memory is poisoned from here on.
    #[error("writing the write-ahead log failed (fatal): {0}")]
    Fatal(Arc<StorageFailure>),
    /// The memory was poisoned by an earlier failure.
    #[error(transparent)]
    Poisoned(#[from] Poisoned),
}

/// Why [`DurableMemory::snapshot`](super::DurableMemory::snapshot) failed.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotWriteError {
    /// A write, rename or sync failed now; the memory is poisoned from here on (fatal).
    #[error("writing the snapshot or log failed (fatal): {0}")]
    Fatal(Arc<StorageFailure>),
    /// The memory was poisoned by an earlier failure.
    #[error(transparent)]
    Poisoned(#[from] Poisoned),
    /// The memory could not be encoded; nothing was written and the memory is still usable.
    #[error("the memory could not be encoded: {0}")]
    Encode(#[from] SnapshotError),
    /// The snapshot file could not be written or made durable (a full disk, say). Nothing
    /// the log holds was touched: the memory keeps working, and the snapshot can be retried.
    #[error("the snapshot could not be written (the log is intact; retry later): {0}")]
    NotWritten(StorageFailure),
}
