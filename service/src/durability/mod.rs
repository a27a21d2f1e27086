//! Durable memories: a write-ahead log and snapshots, so that no acknowledged write is lost to
//! a crash, a `kill -9` or a power cut.
//!
//! An SDM write is not idempotent (replaying it twice moves data twice and may allocate
//! twice, drawing from the memory's RNG), so a memory is recovered by applying exactly the
//! logged operations, in order, exactly once, on top of a snapshot taken at an exact log
//! position. [`DurableMemory`] owns a [`Memory`](crate::engine::Memory) and its log in one
//! directory; every file operation goes through a [`Storage`]: [`FsStorage`] for real files,
//! [`SimDisk`] to test what survives a crash.
//!
//! # On-disk layout
//!
//! One directory per memory:
//!
//! ```text
//! snap-00000000000000000120.bin   the memory after operation 120 (its configuration included)
//! wal-00000000000000000121.log    log segment whose first record is operation 121
//! snap-00000000000000000240.tmp   a snapshot being written (removed by recovery)
//! wal-00000000000000000121.tmp    a segment being rewritten by recovery (removed by recovery)
//! MANIFEST                        the live segments and the durable point (see below)
//! ```
//!
//! Numbers are zero-padded to 20 digits so that names sort like numbers. Operations are
//! numbered 1, 2, 3, … across segments; snapshot 0 is the empty memory, written when the
//! memory is created, so that a memory that never learnt anything is still found (with its
//! configuration) after a restart. Other files in the directory are ignored. All integers are
//! little-endian; CRCs are CRC-32 (IEEE, as computed by `crc32fast`).
//!
//! **Segment header** (20 bytes): `0..4` magic `SDMW` · `4..8` format version (u32, 1) ·
//! `8..16` sequence number of the segment's first record (u64, equals the file name) ·
//! `16..20` CRC of bytes `0..16`.
//!
//! **Record frame** (20 bytes + payload), one per logical operation, back to back after the
//! segment header:
//!
//! | bytes | field |
//! |---|---|
//! | `0..4` | payload length (u32, at most 1 MiB) |
//! | `4..12` | sequence number (u64): the previous record's plus one |
//! | `12..16` | CRC of bytes `0..12`: a damaged length is detected, not mistaken for a tear |
//! | `16..20` | CRC of the payload |
//! | `20..` | payload: a type tag (u8), then the record in that type's layout |
//!
//! Payload types ([`Record`]); a new type or a new layout of an old one gets a new tag, and
//! an unknown tag is refused, not skipped:
//!
//! - tag `1`, *observe v1* (105 bytes): tag · `seq_id` (u32) · `index` (u32) · the twelve
//!   values j1..j6, x, y, z, roll, pitch, yaw as the bits of f64 (u64 each), so replay is
//!   bit-exact. Used for streamed states and acknowledged writes alike.
//! - tag `2`, *end sequence v1* (5 bytes): tag · `seq_id` (u32).
//!
//! An observe record thus takes 125 bytes in the log.
//!
//! **Snapshot** (40 bytes + payload): `0..4` magic `SDMS` · `4..8` format version (u32, 1) ·
//! `8..16` sequence number covered (u64, equals the file name) · `16..24` time written (ms
//! since the Unix epoch) · `24..32` payload length (u64) · `32..36` CRC of the payload ·
//! `36..40` CRC of bytes `0..36` · payload: [`Memory::to_bytes`](crate::engine::Memory::to_bytes)
//! (serde + bincode: configuration, locations, RNG state, open sequences, history).
//!
//! # Writing
//!
//! [`DurableMemory::observe`] and [`DurableMemory::end_sequence`] validate and apply the
//! operation in the engine, then append its record to an in-memory buffer (a refused input
//! changes nothing and logs nothing). [`DurableMemory::sync`] writes the whole buffer with
//! one append and makes it durable with one `fdatasync` (group commit), returning the durable
//! sequence number; acknowledge operations up to it.
//!
//! [`DurableMemory::snapshot`] syncs the log, writes `snap-<seq>.tmp`, syncs it, renames it to
//! `snap-<seq>.bin` and syncs the directory; only then does it start segment
//! `wal-<seq+1>.log` (synced, directory synced) and remove, oldest first, the segments and the
//! snapshot the new one covers (directory synced again). A crash at any point leaves either
//! the old snapshot with its whole log or the new one.
//!
//! # Recovery rules ([`DurableMemory::open`])
//!
//! 1. Take the newest snapshot. If it is damaged (any header, length, CRC or decoding
//!    failure), an older valid snapshot is used instead only if it plus the log reaches at
//!    least the damaged snapshot's position — then the result is the same memory, and
//!    [`RecoveryReport::skipped_snapshot`] names the damaged file. Otherwise recovery is
//!    refused ([`OpenError::SnapshotDamaged`], naming the file): silently going back in time
//!    would lose acknowledged writes.
//! 2. Replay, in order, the records after the snapshot's position, from the segment holding
//!    the next record on. Sequence numbers must be contiguous within and across segments,
//!    and the log must reach back to the snapshot ([`OpenError::Gap`] otherwise).
//! 3. The end of the **last** segment may be torn — an interrupted write that was never
//!    acknowledged: an incomplete segment header or frame, a frame whose payload CRC fails
//!    and which reaches the end of the file, a frame header that fails its CRC and ends the
//!    file, or zeros to the end of the file. It is dropped durably
//!    ([`RecoveryReport::bytes_truncated`]) and the log continues after the last valid record.
//! 4. Anything else damaged — a bad record followed by more data, any damage in a segment
//!    that is not the last, a wrong sequence number, an unknown record type — is corruption:
//!    acknowledged records may lie behind it, so recovery refuses ([`OpenError::Corrupt`],
//!    naming the file and the byte offset) and changes nothing.
//! 5. A logged operation that the engine refuses on replay is refused too
//!    ([`OpenError::Replay`]).
//!
//! Recovery then rewrites the last segment — its header and the valid records after the
//! snapshot, without the torn tail — as `wal-<first>.tmp`, syncs it, renames it over the old
//! one and syncs the directory; it never appends to the old file. The old file's records may
//! exist only in the page cache: written by a process whose `fdatasync` failed, after which
//! Linux marks the pages clean, so that a new `fdatasync` would report success without writing
//! them. Written anew, they are durable for certain, or the rewrite fails loudly. This costs
//! one write of the records since the snapshot, which recovery has just read anyway. Finally
//! recovery removes leftover `.tmp` files and, oldest first, the segments and snapshots the
//! snapshot covers, and returns a [`RecoveryReport`]. A crash at any point of recovery leaves
//! a directory that recovers to the same memory.
//!
//! # Fsync policies and what an acknowledgement promises
//!
//! - [`FsyncPolicy::Always`] (default): acknowledge an operation only after a
//!   [`sync`](DurableMemory::sync) returned a durable sequence number at or above it. No
//!   acknowledged operation is lost to a process crash or a power loss (given a disk that
//!   honours `fdatasync`); at most the unacknowledged ones of the last batch are.
//! - [`FsyncPolicy::Batch`] `{ window }` (like Redis' `appendfsync everysec`): acknowledge at
//!   once, [`flush`](DurableMemory::flush) every loop iteration (one `write`, no sync: a
//!   process crash loses nothing flushed), and sync when [`needs_sync`](DurableMemory::needs_sync)
//!   says so, at most `window` after the oldest unsynced operation. A power loss or kernel
//!   crash loses the acknowledged operations of roughly the last `window` (plus one sync's
//!   duration and the loop's lateness). Either way recovery yields the memory after a prefix
//!   of the operations, never a partial or reordered one.
//!
//! # Failures poison; recovery reopens
//!
//! A failed write, rename or sync of the log or of a snapshot poisons the
//! [`DurableMemory`]: that call returns a `Fatal` error and every later change, sync or
//! snapshot returns [`Poisoned`]. The sync is never retried: after a failed `fsync`, Linux
//! may have dropped the dirty pages and marked them clean, so a second `fsync` reports success
//! for data that is not on disk (the PostgreSQL "fsyncgate" lesson). Instead the memory is
//! reopened from its files ([`DurableMemory::open_with`]) — by a restarted process, or by the
//! daemon in place once the storage works again — and recovery writes the log's tail anew
//! (see above); [`RecoveryOptions::up_to`] keeps exactly the records that were durable, that
//! is acknowledged. Dropping a `DurableMemory` does not sync; call
//! [`close`](DurableMemory::close) on a clean shutdown.
//!
//! # The manifest
//!
//! `MANIFEST` (layout in the `manifest` module: magic `SDMM`, the snapshot's sequence number,
//! the durable point, the live segments' first sequence numbers, a CRC) records what the
//! directory must hold. It is replaced atomically (`MANIFEST.tmp`, fsync, rename, fsync of the
//! directory) when a memory is created, after a snapshot's rotation and before the covered
//! files go, after recovery, at [`close`](DurableMemory::close), and when the daemon calls
//! [`checkpoint`](DurableMemory::checkpoint) (about once a second while the durable point
//! moves) — never per write. Recovery refuses, naming the file and the records lost:
//!
//! - a segment the manifest lists that is gone while no snapshot covers it
//!   ([`OpenError::MissingSegment`]: a deleted only log of a memory that never took a
//!   snapshot, a deleted last segment);
//! - a log that ends before the durable point ([`OpenError::ShortLog`]: a truncated
//!   segment, or one deleted after a checkpoint);
//! - a manifest without any snapshot ([`OpenError::MissingSnapshot`]) or one that does not
//!   decode ([`OpenError::ManifestDamaged`]).
//!
//! A torn tail after the durable point is still only cut (rule 3). A directory without a
//! manifest (written before it existed) is recovered by the rules above alone and gets one.
//! [`RecoveryOptions::accept_data_loss`] (`sdmd --accept-data-loss`) starts anyway: recovery
//! stops at the first missing record, counts what it drops
//! ([`RecoveryReport::records_dropped`]), renames the segments after a hole `*.dropped`, and
//! writes a new manifest.
//!
//! # Example
//!
//! ```
//! use sdm_service::durability::{DurableMemory, SimDisk};
//! use sdm_service::engine::{MemoryConfig, Mode, State};
//!
//! let disk = SimDisk::new();
//! let config = MemoryConfig::builder(Mode::Arithmetic).radius(5.0).build()?;
//! let mut memory = DurableMemory::create(disk.clone(), "/var/lib/sdmd/arm", config)?;
//! let state = |i: u32| State::new(1, i, [f64::from(i), 10.0, 20.0, 0.0, 30.0, 0.0], [0.5, 0.0, 0.8, 0.0, 0.0, 0.0]);
//! for i in 0..20 {
//!     memory.observe(&state(i))?;
//! }
//! assert_eq!(memory.sync()?, 20); // one write, one fdatasync: acknowledge operations 1..=20
//! let acknowledged = memory.memory().to_bytes()?;
//! memory.observe(&state(20))?; // applied, not yet durable
//! drop(memory);
//!
//! disk.crash(); // power loss: everything not synced is gone
//! let recovered = DurableMemory::open(disk.clone(), "/var/lib/sdmd/arm")?;
//! assert_eq!(recovered.applied_seq(), 20);
//! assert_eq!(recovered.memory().to_bytes()?, acknowledged);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config_diff;
mod durable;
mod error;
mod format;
mod log;
mod manifest;
mod recovery;
mod replica;
mod sim;
mod storage;

pub use config_diff::config_differences;
pub use durable::{
    DurableMemory, FsyncPolicy, Logged, RecoveryOptions, RecoveryReport, SnapshotInfo,
};
pub use error::{
    ApplyError, ConfigConflict, ConfigDifference, CreateError, Damage, ObserveError, OpenError,
    OpenOrCreateError, Poisoned, ReadLogError, ReplayFailure, SnapshotWriteError, StorageFailure,
    StorageOp, SyncError,
};
pub use format::Record;
pub use replica::{Applied, LogRead, read_log};
pub use sim::{CrashOptions, DiskImage, FaultKind, SimDisk, SimOp, SimStats};
pub use storage::{DIR_MODE, FILE_MODE, FsStorage, Storage, create_private_dir_all};
