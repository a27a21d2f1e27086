//! What the daemon answers with: predictions, statistics, daemon information and stream
//! reports.

use std::borrow::Cow;

use iceoryx2::prelude::ZeroCopySend;

use crate::messages::{DAEMON_VERSION_CAPACITY, MAX_JOINTS, WireState, load_text, store_text};
use crate::spec::WireMemorySpec;

/// `WirePrediction::flags` bit 0: the prediction is farther than the memory's jump limit
/// (`max_step`) from the query — a jump.
pub const PREDICTION_FLAG_JUMP: u32 = 1 << 0;
/// `WirePrediction::flags` bit 1: the jump was clamped: `state` lies at the limit, along the
/// step the memory predicted.
pub const PREDICTION_FLAG_CLAMPED: u32 = 1 << 1;
/// `WirePrediction::flags` bit 2: the jump was refused: `has_state` is 0.
pub const PREDICTION_FLAG_REFUSED: u32 = 1 << 2;

/// The answer to [`Op::Predict`](crate::Op::Predict) (192 bytes). Distances to locations are
/// in the memory's unit (degrees for arithmetic, bits for binary and sum-code); `step` and
/// `max_step` in the step metric (degrees for arithmetic, quantisation levels summed over the
/// joints for binary and sum-code); NaN where undefined.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WirePrediction")]
pub struct WirePrediction {
    /// 1 when `state` holds a prediction, 0 when there is none (no neighbours and no
    /// fallback, or a refused jump).
    pub has_state: u32,
    /// 1 when the neighbourhood was empty and `state` is the nearest location's datum.
    pub fell_back: u32,
    /// |NB|: locations within the radius (distance ≤ r), over all folds.
    pub neighbours: u32,
    /// `PREDICTION_FLAG_*` bits.
    pub flags: u32,
    /// The predicted next state (zeroed when `has_state` is 0).
    pub state: WireState,
    /// Distance from the query to the closest location; NaN for an empty memory.
    pub nearest: f64,
    /// Distance to the second closest location; NaN with fewer than two locations.
    pub second_nearest: f64,
    /// Average distance to all locations; NaN for an empty memory, when
    /// [`REQUEST_FLAG_SKIP_MEAN_DISTANCE`](crate::REQUEST_FLAG_SKIP_MEAN_DISTANCE) was set, or
    /// in an arithmetic memory of more than
    /// [`MEAN_DISTANCE_EXACT_LIMIT`](crate::MEAN_DISTANCE_EXACT_LIMIT) locations unless
    /// [`REQUEST_FLAG_MEAN_DISTANCE`](crate::REQUEST_FLAG_MEAN_DISTANCE) was set.
    pub mean_distance: f64,
    /// Time spent in the engine, in nanoseconds.
    pub engine_ns: u64,
    /// Distance from the query to the prediction the memory made (before any clamp), whether
    /// or not it is a jump; NaN when it made none (no neighbours and no fallback).
    pub step: f64,
    /// The jump limit in force; NaN when the memory has none yet (no data to derive it from).
    pub max_step: f64,
}

impl WirePrediction {
    /// All zeros (no state).
    pub const fn zeroed() -> Self {
        Self {
            has_state: 0,
            fell_back: 0,
            neighbours: 0,
            flags: 0,
            state: WireState::zeroed(),
            nearest: 0.0,
            second_nearest: 0.0,
            mean_distance: 0.0,
            engine_ns: 0,
            step: 0.0,
            max_step: 0.0,
        }
    }

    /// The predicted state, if any.
    pub fn state(&self) -> Option<&WireState> {
        (self.has_state != 0).then_some(&self.state)
    }

    /// Whether [`PREDICTION_FLAG_JUMP`] is set.
    pub const fn is_jump(&self) -> bool {
        self.flags & PREDICTION_FLAG_JUMP != 0
    }
}

impl Default for WirePrediction {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// Statistics of one memory (720 bytes), for [`Op::Stats`](crate::Op::Stats),
/// [`Op::Snapshot`](crate::Op::Snapshot), [`Op::Flush`](crate::Op::Flush) and
/// [`Op::CreateMemory`](crate::Op::CreateMemory).
///
/// Log sequence numbers (`applied_seq`, `durable_seq`, `snapshot_seq`) number every operation
/// the memory logged — each state it accepted (from the stream or from a write) and each
/// end of a sequence — 1, 2, 3, …; 0 means none.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireStats")]
pub struct WireStats {
    /// Hard locations in use.
    pub locations: u64,
    /// Most hard locations.
    pub capacity: u64,
    /// Writes (state pairs) applied to the memory.
    pub writes: u64,
    /// Predictions answered.
    pub predictions: u64,
    /// Stream samples received.
    pub stream_samples: u64,
    /// Gaps detected in streams (each a run of missing `stream_seq`s).
    pub stream_gaps: u64,
    /// Stream samples missing in all gaps together.
    pub stream_lost: u64,
    /// Requests and samples refused with an error.
    pub errors_refused: u64,
    /// Write-ahead log records since the last snapshot.
    pub wal_records: u64,
    /// Log sequence number of the last applied operation.
    pub applied_seq: u64,
    /// Log sequence number of the last durable operation (in the write-ahead log, synced).
    pub durable_seq: u64,
    /// Log sequence number covered by the latest snapshot; 0 = no snapshot.
    pub snapshot_seq: u64,
    /// When the latest snapshot was written, ms since the Unix epoch; 0 = never.
    pub snapshot_unix_ms: u64,
    /// Time since the memory was loaded or created, in ms.
    pub uptime_ms: u64,
    /// Approximate memory used by the locations, in bytes.
    pub memory_bytes: u64,
    /// Bits of an address (binary and sum-code, e.g. 22200); 0 for arithmetic.
    pub address_bits: u32,
    /// Streams (stream ids) seen since the memory was loaded.
    pub streams: u32,
    /// Client ports connected to this memory's rpc service.
    pub clients: u32,
    /// Publishers connected to this memory's stream.
    pub publishers: u32,
    /// [`MemoryState`](crate::MemoryState) code: serving, or failed (its storage failed; every
    /// request is answered with `storage-failure`).
    pub state: u32,
    /// [`MEMORY_ROLE_PRIMARY`] (takes writes) or [`MEMORY_ROLE_REPLICA`] (a read-only copy
    /// of a leader's memory, `sdmd --follow`).
    pub role: u32,
    /// States absorbed by conditioning (kept back because the arm had not moved `min_step`
    /// since the last kept state), streamed or written: never lost silently, counted here.
    pub merged: u64,
    /// Re-sent stream samples and repeated [`Op::Write`](crate::Op::Write)s dropped because
    /// they had been applied before (a client re-sending after a daemon restart).
    pub duplicates: u64,
    /// Stream samples refused (bad values, wrong order, another stream's sequence).
    pub stream_refused: u64,
    /// Snapshots that failed (each is retried; the log keeps every acknowledged write).
    pub snapshot_failures: u64,
    /// The jump limit in force, in the step metric (see [`WirePrediction`]); NaN when there
    /// is none yet.
    pub max_step_limit: f64,
    /// A replica: the leader's newest durable log sequence number it knows of (so
    /// `leader_seq - applied_seq` records are still to come); 0 on a primary.
    pub leader_seq: u64,
    /// A replica: when it last heard from its leader (a record or a heartbeat), ms since
    /// the Unix epoch; 0 on a primary or before the first word.
    pub leader_unix_ms: u64,
    /// The effective settings, every default resolved: a derived setting's value is the one
    /// in force, and its `present` bit is clear (see `derived`).
    pub spec: WireMemorySpec,
    /// `SPEC_*` bits of the settings that follow the data instead of being given (radius,
    /// min_step, max_step): their values in `spec` are derived from the take the scale came
    /// from, or provisional while `scale_states` is 0.
    pub derived: u32,
    /// The seq_id of the take the memory's scale came from (meaningful when `scale_states`
    /// is above 0).
    pub scale_seq_id: u32,
    /// States of that take; 0 = the memory has no scale (yet, or it derives nothing).
    pub scale_states: u32,
    /// Zero.
    pub _reserved: u32,
    /// The take's range per joint (largest minus smallest value), degrees, joints 0..8;
    /// zeros beyond the memory's joints and without a scale.
    pub scale_extent: [f64; MAX_JOINTS],
}

/// `WireStats::role`: the memory takes writes.
pub const MEMORY_ROLE_PRIMARY: u32 = 0;
/// `WireStats::role`: the memory is a read-only replica of a leader's.
pub const MEMORY_ROLE_REPLICA: u32 = 1;

impl WireStats {
    /// All zeros.
    pub const fn zeroed() -> Self {
        Self {
            locations: 0,
            capacity: 0,
            writes: 0,
            predictions: 0,
            stream_samples: 0,
            stream_gaps: 0,
            stream_lost: 0,
            errors_refused: 0,
            wal_records: 0,
            applied_seq: 0,
            durable_seq: 0,
            snapshot_seq: 0,
            snapshot_unix_ms: 0,
            uptime_ms: 0,
            memory_bytes: 0,
            address_bits: 0,
            streams: 0,
            clients: 0,
            publishers: 0,
            state: 0,
            role: 0,
            merged: 0,
            duplicates: 0,
            stream_refused: 0,
            snapshot_failures: 0,
            max_step_limit: 0.0,
            leader_seq: 0,
            leader_unix_ms: 0,
            spec: WireMemorySpec::zeroed(),
            derived: 0,
            scale_seq_id: 0,
            scale_states: 0,
            _reserved: 0,
            scale_extent: [0.0; MAX_JOINTS],
        }
    }
}

impl Default for WireStats {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// Daemon information (96 bytes), for [`Op::Hello`](crate::Op::Hello) and
/// [`Op::Status`](crate::Op::Status).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireInfo")]
pub struct WireInfo {
    /// Used bytes of `daemon_version`.
    pub daemon_version_len: u32,
    /// The daemon's process id.
    pub pid: u32,
    /// The daemon's package version, UTF-8 (e.g. `0.1.0`), zero padded.
    pub daemon_version: [u8; DAEMON_VERSION_CAPACITY],
    /// Memories served.
    pub memories: u32,
    /// Most memories this daemon serves ([`MAX_MEMORIES`](crate::MAX_MEMORIES) or fewer).
    pub max_memories: u32,
    /// Time since the daemon started, in ms.
    pub uptime_ms: u64,
    /// When the daemon started, ms since the Unix epoch.
    pub started_unix_ms: u64,
    /// Requests answered (all services, all outcomes).
    pub requests: u64,
    /// Requests and samples refused with an error (all memories).
    pub errors_refused: u64,
    /// Client ports connected (control and all memories).
    pub clients: u32,
    /// [`DaemonState`](crate::DaemonState) code.
    pub state: u32,
    /// Memories in the failed state (their storage failed; the others keep serving).
    pub memories_failed: u32,
    /// A follower: ms since it last heard from its leader, or since it started if it never
    /// has (saturating); 0 on a daemon that follows no leader.
    pub leader_silent_ms: u32,
    /// The daemon's budget for all memories together, bytes at full capacity; a create
    /// that would exceed it is refused with `limit-reached`.
    pub budget_bytes: u64,
    /// Bytes of that budget taken by the memories served (each at its full capacity).
    pub committed_bytes: u64,
}

impl WireInfo {
    /// All zeros.
    pub const fn zeroed() -> Self {
        Self {
            daemon_version_len: 0,
            pid: 0,
            daemon_version: [0; DAEMON_VERSION_CAPACITY],
            memories: 0,
            max_memories: 0,
            uptime_ms: 0,
            started_unix_ms: 0,
            requests: 0,
            errors_refused: 0,
            clients: 0,
            state: 0,
            memories_failed: 0,
            leader_silent_ms: 0,
            budget_bytes: 0,
            committed_bytes: 0,
        }
    }

    /// Stores `version` (truncated at a char boundary to 16 bytes).
    pub fn set_daemon_version(&mut self, version: &str) {
        self.daemon_version_len = store_text(&mut self.daemon_version, version);
    }

    /// The daemon version (invalid UTF-8 replaced, a garbage length clamped).
    pub fn daemon_version_str(&self) -> Cow<'_, str> {
        load_text(&self.daemon_version, self.daemon_version_len)
    }
}

impl Default for WireInfo {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// Missing sample ranges a [`WireStreamReport`] lists at most.
pub const REPORT_RANGES: usize = 8;
/// Refused sample numbers a [`WireStreamReport`] lists at most.
pub const REPORT_REFUSED: usize = 8;

/// What became of a stream's samples (240 bytes): in the answer to
/// [`Op::Flush`](crate::Op::Flush) and [`Op::EndSequence`](crate::Op::EndSequence) with a
/// stream barrier. Counts what happened since the previous report of the same stream (each
/// event is reported once); the first reasons of refusals are in `Response::message`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireStreamReport")]
pub struct WireStreamReport {
    /// The stream this report is about.
    pub stream_id: u64,
    /// The first `stream_seq` of this stream that this daemon process received (after a
    /// daemon restart, a client that finds it above its first unconfirmed sample knows that
    /// the samples in between went to the daemon that stopped, and sends them again).
    pub first_seq: u64,
    /// The `stream_seq` this daemon process expects next: every sample below it arrived (or
    /// is counted missing). With [`ErrorCode::ResendNeeded`](crate::ErrorCode::ResendNeeded),
    /// the first sample to send again.
    pub next_seq: u64,
    /// Samples of the stream that never arrived (in all gaps).
    pub missing: u64,
    /// Samples that arrived and were refused.
    pub refused: u64,
    /// Samples that arrived and were applied (or merged by conditioning).
    pub applied: u64,
    /// Used entries of `ranges`.
    pub ranges_count: u32,
    /// Used entries of `refused_seqs`.
    pub refused_count: u32,
    /// The first missing ranges, `[first, last]` stream_seq inclusive.
    pub ranges: [[u64; 2]; REPORT_RANGES],
    /// The stream_seq of the first refused samples.
    pub refused_seqs: [u64; REPORT_REFUSED],
}

impl WireStreamReport {
    /// All zeros.
    pub const fn zeroed() -> Self {
        Self {
            stream_id: 0,
            first_seq: 0,
            next_seq: 0,
            missing: 0,
            refused: 0,
            applied: 0,
            ranges_count: 0,
            refused_count: 0,
            ranges: [[0; 2]; REPORT_RANGES],
            refused_seqs: [0; REPORT_REFUSED],
        }
    }

    /// The used missing ranges (`ranges_count` clamped).
    pub fn ranges(&self) -> &[[u64; 2]] {
        let n = usize::try_from(self.ranges_count)
            .unwrap_or(REPORT_RANGES)
            .min(REPORT_RANGES);
        &self.ranges[..n]
    }

    /// The used refused sample numbers (`refused_count` clamped).
    pub fn refused_seqs(&self) -> &[u64] {
        let n = usize::try_from(self.refused_count)
            .unwrap_or(REPORT_REFUSED)
            .min(REPORT_REFUSED);
        &self.refused_seqs[..n]
    }

    /// Whether every sample arrived and none was refused.
    pub const fn is_clean(&self) -> bool {
        self.missing == 0 && self.refused == 0
    }
}

impl Default for WireStreamReport {
    fn default() -> Self {
        Self::zeroed()
    }
}
