//! The write-ahead log's writer: buffered appends, group commit, segment rotation.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::error::{StorageFailure, StorageOp};
use super::format::{Record, SEGMENT_HEADER_LEN, encode_frame, segment_header, segment_name};
use super::storage::Storage;

/// A live log segment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Segment {
    pub(crate) first: u64,
    pub(crate) path: PathBuf,
    /// Bytes handed to the storage (written, maybe not yet synced).
    pub(crate) len: u64,
}

/// Creates an empty segment and syncs its content; its name becomes durable with the next
/// sync of the directory, which the caller owes.
pub(crate) fn create_segment<S: Storage>(
    storage: &S,
    dir: &Path,
    first: u64,
) -> Result<Segment, StorageFailure> {
    let path = dir.join(segment_name(first));
    storage
        .write_file(&path, &segment_header(first))
        .map_err(|e| StorageFailure::new(StorageOp::WriteFile, &path, e))?;
    storage
        .sync_data(&path)
        .map_err(|e| StorageFailure::new(StorageOp::SyncData, &path, e))?;
    Ok(Segment {
        first,
        path,
        len: SEGMENT_HEADER_LEN as u64,
    })
}

/// The writer's state. Records are numbered 1, 2, 3, …; 0 is "none".
#[derive(Debug)]
pub(crate) struct Log {
    dir: PathBuf,
    /// Live segments in order; the last one is appended to. Never empty.
    segments: Vec<Segment>,
    buffer: Vec<u8>,
    next_seq: u64,
    written_seq: u64,
    durable_seq: u64,
    /// When the oldest record not yet durable was appended.
    unsynced_since: Option<Instant>,
    /// A copy of the frames written since the tap was last emptied, for followers; `None`
    /// unless [`enable_tap`](Self::enable_tap) was called. The first number is the first
    /// frame's sequence number.
    tap: Option<(u64, Vec<u8>)>,
}

impl Log {
    /// A writer continuing after record `last_seq`, which is durable, in `segments`.
    pub(crate) fn new(dir: PathBuf, segments: Vec<Segment>, last_seq: u64) -> Self {
        Self {
            dir,
            segments,
            buffer: Vec::new(),
            next_seq: last_seq + 1,
            written_seq: last_seq,
            durable_seq: last_seq,
            unsynced_since: None,
            tap: None,
        }
    }

    /// Buffers a record; returns its sequence number. No I/O.
    pub(crate) fn append(&mut self, record: &Record) -> u64 {
        let seq = self.next_seq;
        encode_frame(seq, record, &mut self.buffer);
        self.next_seq += 1;
        if self.unsynced_since.is_none() {
            self.unsynced_since = Some(Instant::now());
        }
        seq
    }

    fn active(&self) -> Option<&Segment> {
        self.segments.last()
    }

    /// Hands the buffered records to the storage in one append (no sync).
    pub(crate) fn flush<S: Storage>(&mut self, storage: &S) -> Result<u64, StorageFailure> {
        if self.buffer.is_empty() {
            return Ok(self.written_seq);
        }
        let Some(segment) = self.segments.last_mut() else {
            return Ok(self.written_seq);
        };
        storage
            .append(&segment.path, &self.buffer)
            .map_err(|e| StorageFailure::new(StorageOp::Append, &segment.path, e))?;
        segment.len += self.buffer.len() as u64;
        if let Some((first, tap)) = &mut self.tap {
            if tap.is_empty() {
                *first = self.written_seq + 1;
            }
            tap.extend_from_slice(&self.buffer);
        }
        self.buffer.clear();
        self.written_seq = self.next_seq - 1;
        Ok(self.written_seq)
    }

    /// Group commit: one append of everything buffered, then one `fdatasync`.
    pub(crate) fn sync<S: Storage>(&mut self, storage: &S) -> Result<u64, StorageFailure> {
        self.flush(storage)?;
        if self.durable_seq < self.written_seq
            && let Some(segment) = self.active()
        {
            storage
                .sync_data(&segment.path)
                .map_err(|e| StorageFailure::new(StorageOp::SyncData, &segment.path, e))?;
            self.durable_seq = self.written_seq;
        }
        self.unsynced_since = None;
        Ok(self.durable_seq)
    }

    /// Starts a new segment at `first` (the next record's number) and makes it durable. The
    /// log must be synced.
    pub(crate) fn rotate<S: Storage>(
        &mut self,
        storage: &S,
        first: u64,
    ) -> Result<(), StorageFailure> {
        debug_assert!(self.buffer.is_empty() && self.durable_seq == self.written_seq);
        if self.active().is_some_and(|s| s.first == first) {
            return Ok(());
        }
        let segment = create_segment(storage, &self.dir, first)?;
        storage
            .sync_dir(&self.dir)
            .map_err(|e| StorageFailure::new(StorageOp::SyncDir, &self.dir, e))?;
        self.segments.push(segment);
        Ok(())
    }

    /// Removes every segment before the active one, oldest first (so that a crash part-way
    /// leaves a contiguous log). The caller syncs the directory.
    pub(crate) fn remove_inactive<S: Storage>(
        &mut self,
        storage: &S,
    ) -> Result<usize, StorageFailure> {
        let keep = self.segments.len().saturating_sub(1);
        let mut removed = 0;
        for segment in &self.segments[..keep] {
            storage
                .remove(&segment.path)
                .map_err(|e| StorageFailure::new(StorageOp::Remove, &segment.path, e))?;
            removed += 1;
        }
        self.segments.drain(..removed);
        Ok(removed)
    }

    /// Keeps a copy of every frame written from now on, until taken.
    pub(crate) fn enable_tap(&mut self) {
        if self.tap.is_none() {
            self.tap = Some((self.written_seq + 1, Vec::new()));
        }
    }

    /// The frames written since the last call, once all of them are durable: `(first seq,
    /// last seq, frames)`. `None` if there are none, or some are written but not yet synced.
    pub(crate) fn take_tap(&mut self) -> Option<(u64, u64, Vec<u8>)> {
        let (first, tap) = self.tap.as_mut()?;
        if tap.is_empty() || self.durable_seq < self.written_seq {
            return None;
        }
        let first = *first;
        Some((first, self.durable_seq, std::mem::take(tap)))
    }

    pub(crate) fn applied_seq(&self) -> u64 {
        self.next_seq - 1
    }

    pub(crate) fn written_seq(&self) -> u64 {
        self.written_seq
    }

    pub(crate) fn durable_seq(&self) -> u64 {
        self.durable_seq
    }

    pub(crate) fn unsynced_since(&self) -> Option<Instant> {
        self.unsynced_since
    }

    /// The records not yet handed to the storage: the first one's sequence number and their
    /// frames.
    pub(crate) fn unwritten(&self) -> (u64, &[u8]) {
        (self.written_seq + 1, &self.buffer)
    }

    pub(crate) fn buffered_bytes(&self) -> usize {
        self.buffer.len()
    }

    /// Bytes of all live segments handed to the storage.
    pub(crate) fn bytes(&self) -> u64 {
        self.segments.iter().map(|s| s.len).sum()
    }

    /// The first sequence numbers of the live segments, ascending.
    pub(crate) fn firsts(&self) -> Vec<u64> {
        self.segments.iter().map(|s| s.first).collect()
    }

    pub(crate) fn segments(&self) -> usize {
        self.segments.len()
    }
}
