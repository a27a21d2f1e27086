//! The `#[repr(C)]` payloads and their building blocks.
//!
//! The layout of every type is listed field by field in `LAYOUT.md` (and checked by a test).
//! No type has implicit padding: every gap is an explicit `_reserved` field, which must be
//! zero when sent.

use std::borrow::Cow;
use std::fmt;

use iceoryx2::prelude::ZeroCopySend;

use crate::CONTRACT_VERSION;
use crate::answers::{WireInfo, WirePrediction, WireStats, WireStreamReport};
use crate::codes::{ErrorCode, Op, UnknownCode};
use crate::name::WireName;
use crate::spec::{SPEC_PRESENT_KNOWN, WireMemorySpec};

/// Joint slots in a [`WireState`] (`joints_deg`); `joint_count` says how many are used.
pub const MAX_JOINTS: usize = 8;

/// Joint count of the memories served today (a 6-DOF arm).
pub const DEFAULT_JOINT_COUNT: u32 = 6;

/// Values in a [`WireState::pose`]: x, y, z (m), roll, pitch, yaw (degrees).
pub const POSE_LEN: usize = 6;

/// Per-field quantisation settings in a [`WireMemorySpec`]: one per joint slot, then one per
/// pose value (indices as in [`field`](crate::field)).
pub const FIELD_COUNT: usize = MAX_JOINTS + POSE_LEN;

/// Capacity of [`Response::message`] in bytes.
pub const MESSAGE_CAPACITY: usize = 240;

/// Capacity of [`WireInfo::daemon_version`] in bytes.
pub const DAEMON_VERSION_CAPACITY: usize = 16;

/// Capacity of [`Response::names`].
pub const MAX_NAMES: usize = 16;

/// Earlier states a [`Request`] carries for a k-fold prediction (`Request::history`): with
/// the query itself, enough for k ≤ 8 folds.
pub const MAX_HISTORY: usize = 7;

/// The most memories one daemon serves; creating more is refused with
/// [`ErrorCode::LimitReached`]. Equal to [`MAX_NAMES`], so `ListMemories` is never truncated.
pub const MAX_MEMORIES: usize = MAX_NAMES;

/// `Request::flags` bit 0: skip the average-distance diagnostic (`mean_distance` is NaN). In
/// arithmetic mode it costs a scan of every location, which a search index otherwise avoids.
/// Without this bit or [`REQUEST_FLAG_MEAN_DISTANCE`] the daemon computes it where it is
/// cheap: in binary and sum-code memories always, in arithmetic memories while they hold at
/// most [`MEAN_DISTANCE_EXACT_LIMIT`] locations (beyond, NaN).
pub const REQUEST_FLAG_SKIP_MEAN_DISTANCE: u32 = 1 << 0;

/// `Request::flags` bit 2: compute the exact average distance whatever it costs, also in an
/// arithmetic memory holding more than [`MEAN_DISTANCE_EXACT_LIMIT`] locations (a scan of
/// every location: about 1 ns each). Refused with [`ErrorCode::InvalidRequest`] together
/// with [`REQUEST_FLAG_SKIP_MEAN_DISTANCE`].
pub const REQUEST_FLAG_MEAN_DISTANCE: u32 = 1 << 2;

/// Arithmetic memories holding more locations than this answer `mean_distance` NaN unless
/// the request sets [`REQUEST_FLAG_MEAN_DISTANCE`]: beyond, the exact average distance costs
/// more than the rest of a prediction several times over (BENCHMARKS.md).
pub const MEAN_DISTANCE_EXACT_LIMIT: u64 = 16_384;

/// `Request::flags` bit 1: no nearest-location fallback for this prediction, whatever the
/// memory's [`Fallback`](crate::Fallback) setting.
pub const REQUEST_FLAG_NO_FALLBACK: u32 = 1 << 1;

/// Every `Request::flags` bit this contract version defines; any other bit is refused with
/// [`ErrorCode::InvalidRequest`].
pub const REQUEST_FLAGS_KNOWN: u32 =
    REQUEST_FLAG_SKIP_MEAN_DISTANCE | REQUEST_FLAG_NO_FALLBACK | REQUEST_FLAG_MEAN_DISTANCE;

/// `StreamSample::flags` bit 0: this is the last state of its `seq_id`; after applying it the
/// daemon forgets the sequence's last state (like [`Op::EndSequence`], but in order with the
/// stream).
pub const STREAM_FLAG_END_OF_SEQUENCE: u32 = 1 << 0;

/// `StreamSample::flags` bit 1: the sample is sent again after a daemon restart; if the
/// memory has applied it before (its sequence has already seen that index), the daemon drops
/// it and counts a duplicate instead of writing it twice.
pub const STREAM_FLAG_RESENT: u32 = 1 << 1;

/// Every `StreamSample::flags` bit this contract version defines.
pub const STREAM_FLAGS_KNOWN: u32 = STREAM_FLAG_END_OF_SEQUENCE | STREAM_FLAG_RESENT;

/// Returns the longest prefix of `text` that fits in `max_bytes` and ends on a UTF-8
/// character boundary.
pub fn truncate_utf8(text: &str, max_bytes: usize) -> &str {
    if text.len() <= max_bytes {
        return text;
    }
    let mut end = max_bytes;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    &text[..end]
}

/// Copies `text` (truncated at a char boundary) into `dst`, zeroes the rest, returns the
/// stored length.
pub(crate) fn store_text(dst: &mut [u8], text: &str) -> u32 {
    let text = truncate_utf8(text, dst.len());
    dst.fill(0);
    dst[..text.len()].copy_from_slice(text.as_bytes());
    // dst is at most a few hundred bytes long.
    u32::try_from(text.len()).unwrap_or(u32::MAX)
}

/// Reads `len` bytes of `bytes` as UTF-8, clamping `len` and replacing invalid sequences.
pub(crate) fn load_text(bytes: &[u8], len: u32) -> Cow<'_, str> {
    let len = usize::try_from(len).unwrap_or(usize::MAX).min(bytes.len());
    String::from_utf8_lossy(&bytes[..len])
}

/// Why a request or sample is refused before its contents are looked at: the code to answer
/// with and a message for `Response::message`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The error code to answer with.
    pub code: ErrorCode,
    /// A human-readable reason.
    pub message: String,
}

impl Refusal {
    fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

impl std::error::Error for Refusal {}

fn check_version(version: u32) -> Result<(), Refusal> {
    if version == CONTRACT_VERSION {
        Ok(())
    } else {
        Err(Refusal::new(
            ErrorCode::VersionMismatch,
            format!(
                "peer speaks sdm contract version {version}, this side speaks {CONTRACT_VERSION}"
            ),
        ))
    }
}

fn check_reserved(what: &str, value: u32) -> Result<(), Refusal> {
    if value == 0 {
        Ok(())
    } else {
        Err(Refusal::new(
            ErrorCode::InvalidRequest,
            format!("{what} must be zero, is {value:#x}"),
        ))
    }
}

/// More joints given than a [`WireState`] holds ([`MAX_JOINTS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooManyJoints {
    /// How many were given.
    pub given: usize,
}

impl fmt::Display for TooManyJoints {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} joints given, a state holds at most {MAX_JOINTS}",
            self.given
        )
    }
}

impl std::error::Error for TooManyJoints {}

/// One arm state (128 bytes): the paper's state vector ⟨j1..j6, x, y, z, roll, pitch, yaw,
/// seq_id, i⟩.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireState")]
pub struct WireState {
    /// Sequence (demonstration) id.
    pub seq_id: u32,
    /// Index of this sample in its sequence (increasing).
    pub index: u32,
    /// How many of `joints_deg` are used: the memory's joint count, 1..=8 (six by default;
    /// a mismatch is answered with [`ErrorCode::WrongDimension`]).
    pub joint_count: u32,
    /// Padding; must be zero.
    pub _reserved: u32,
    /// Joint angles in degrees; slots at and past `joint_count` must be zero.
    pub joints_deg: [f64; MAX_JOINTS],
    /// Tool centre point: x, y, z in metres, then roll, pitch, yaw in degrees, with
    /// R = Rz(yaw)·Ry(pitch)·Rx(roll).
    pub pose: [f64; POSE_LEN],
}

impl WireState {
    /// All zeros (no joints).
    pub const fn zeroed() -> Self {
        Self {
            seq_id: 0,
            index: 0,
            joint_count: 0,
            _reserved: 0,
            joints_deg: [0.0; MAX_JOINTS],
            pose: [0.0; POSE_LEN],
        }
    }

    /// A state with `joints_deg.len()` joints (at most [`MAX_JOINTS`]).
    pub fn new(
        seq_id: u32,
        index: u32,
        joints_deg: &[f64],
        pose: [f64; POSE_LEN],
    ) -> Result<Self, TooManyJoints> {
        let given = joints_deg.len();
        if given > MAX_JOINTS {
            return Err(TooManyJoints { given });
        }
        let mut state = Self::zeroed();
        state.seq_id = seq_id;
        state.index = index;
        state.joint_count = u32::try_from(given).map_err(|_| TooManyJoints { given })?;
        state.joints_deg[..given].copy_from_slice(joints_deg);
        state.pose = pose;
        Ok(state)
    }

    /// A state of a 6-joint arm.
    pub fn six(seq_id: u32, index: u32, joints_deg: [f64; 6], pose: [f64; POSE_LEN]) -> Self {
        let mut state = Self::zeroed();
        state.seq_id = seq_id;
        state.index = index;
        state.joint_count = 6;
        state.joints_deg[..6].copy_from_slice(&joints_deg);
        state.pose = pose;
        state
    }

    /// The used joint angles: the first `joint_count` slots, clamped to [`MAX_JOINTS`] (never
    /// panics on a garbage `joint_count`).
    pub fn joints(&self) -> &[f64] {
        let n = usize::try_from(self.joint_count)
            .unwrap_or(MAX_JOINTS)
            .min(MAX_JOINTS);
        &self.joints_deg[..n]
    }
}

impl Default for WireState {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// One streamed arm state (160 bytes), published on `sdm/<memory>/stream`.
///
/// `stream_id` is random per publisher instance (never 0); `stream_seq` starts at 0 and
/// increases by exactly 1 per sample of that `stream_id`, so the daemon detects a lost sample
/// as a gap. `confirmed` is where the publisher's unconfirmed samples begin: a daemon that
/// meets the stream for the first time (it restarted) knows from it which earlier samples it
/// must receive before this one, and a stream whose first sample is not 0 (nor
/// `confirmed`) is a gap rather than a stream that silently started late.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::StreamSample")]
pub struct StreamSample {
    /// [`CONTRACT_VERSION`].
    pub version: u32,
    /// `STREAM_FLAG_*` bits; a sample with an unknown bit is refused (it counts as arrived and
    /// refused: the stream's next barrier answers [`ErrorCode::SamplesRefused`]).
    pub flags: u32,
    /// Random id of the publishing stream, nonzero.
    pub stream_id: u64,
    /// Sample number within the stream: 0, 1, 2, … without holes.
    pub stream_seq: u64,
    /// Every sample numbered below this was confirmed by a barrier's `ok` answer (applied
    /// and durable): no daemon needs it again. At most `stream_seq`; 0 for a publisher that
    /// never flushed.
    pub confirmed: u64,
    /// The state.
    pub state: WireState,
}

impl StreamSample {
    /// All zeros (version 0: not sendable as is).
    pub const fn zeroed() -> Self {
        Self {
            version: 0,
            flags: 0,
            stream_id: 0,
            stream_seq: 0,
            confirmed: 0,
            state: WireState::zeroed(),
        }
    }

    /// A sample of the current contract version.
    pub const fn new(stream_id: u64, stream_seq: u64, state: WireState) -> Self {
        Self {
            version: CONTRACT_VERSION,
            flags: 0,
            stream_id,
            stream_seq,
            confirmed: 0,
            state,
        }
    }

    /// Whether [`STREAM_FLAG_END_OF_SEQUENCE`] is set.
    pub const fn ends_sequence(&self) -> bool {
        self.flags & STREAM_FLAG_END_OF_SEQUENCE != 0
    }

    /// Checks version, flags, stream id and reserved fields (not the numbers: that is the
    /// engine's job).
    pub fn validate_envelope(&self) -> Result<(), Refusal> {
        check_version(self.version)?;
        if self.flags & !STREAM_FLAGS_KNOWN != 0 {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                format!(
                    "unknown stream flags {:#x}",
                    self.flags & !STREAM_FLAGS_KNOWN
                ),
            ));
        }
        if self.stream_id == 0 {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                "stream_id must not be 0",
            ));
        }
        if self.confirmed > self.stream_seq {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                format!(
                    "confirmed {} lies above stream_seq {}",
                    self.confirmed, self.stream_seq
                ),
            ));
        }
        check_reserved("state._reserved", self.state._reserved)
    }
}

impl Default for StreamSample {
    /// Zeroed, with `version` = [`CONTRACT_VERSION`].
    fn default() -> Self {
        Self::new(0, 0, WireState::zeroed())
    }
}

/// A request (1144 bytes) on `sdm/<memory>/rpc` or [`CONTROL`](crate::names::CONTROL).
///
/// Which fields an operation reads is documented on [`Op`]; fields an operation does not
/// read are ignored (send zeros), except `_reserved` fields, which must be zero.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::Request")]
pub struct Request {
    /// [`CONTRACT_VERSION`] of the sender; another value is answered with
    /// [`ErrorCode::VersionMismatch`].
    pub version: u32,
    /// [`Op`] code.
    pub op: u32,
    /// Chosen by the client, echoed in the response.
    pub request_id: u64,
    /// The memory: on a memory's rpc service it must name that memory; for
    /// [`Op::CreateMemory`] the memory to create; otherwise empty.
    pub memory: WireName,
    /// [`Op::Predict`]: `REQUEST_FLAG_*` bits; unknown bits are refused. Other ops ignore it.
    pub flags: u32,
    /// How long the client waits for the answer, in ms (0: it does not say). A barrier
    /// ([`Op::Flush`], [`Op::EndSequence`]) waiting for samples not yet arrived is answered
    /// with [`ErrorCode::StreamGap`] once this much time has passed, at most 60 s: a larger
    /// value is not refused, the barrier waits 60 s. Other ops ignore it.
    pub timeout_ms: u32,
    /// [`Op::Flush`] / [`Op::EndSequence`]: the stream to wait for (0 = none).
    pub stream_id: u64,
    /// [`Op::Flush`] / [`Op::EndSequence`]: the last `stream_seq` of `stream_id` to wait for.
    pub stream_seq: u64,
    /// `UniqueListenerId::value()` of the client's listener on `reply_wake`, as
    /// `[low 64 bits, high 64 bits]`; the daemon wakes only that listener once the response
    /// is sent. `[0, 0]`: the client polls, no wake-up.
    pub reply_listener: [u64; 2],
    /// [`Op::Predict`]: the query (its joints are the address); [`Op::Write`]: the state to
    /// write; [`Op::EndSequence`]: `seq_id` names the sequence.
    pub state: WireState,
    /// [`Op::Predict`]: used entries of `history`; more than [`MAX_HISTORY`] is refused with
    /// [`ErrorCode::InvalidRequest`].
    pub history_len: u32,
    /// Padding; must be zero.
    pub _reserved: u32,
    /// [`Op::Predict`] of a k-fold memory: the joints of the states before the query, most
    /// recent first (`history[0]` is one step back), `state.joint_count` values each, the
    /// rest zero. The daemon keeps no per-client state: the history travels with the request.
    /// Fold j needs j − 1 of them; a fold without its history does not take part.
    pub history: [[f64; MAX_JOINTS]; MAX_HISTORY],
    /// [`Op::CreateMemory`]: the new memory's settings.
    pub spec: WireMemorySpec,
}

impl Request {
    /// All zeros (version 0, op 0: refused if sent as is).
    pub const fn zeroed() -> Self {
        Self {
            version: 0,
            op: 0,
            request_id: 0,
            memory: WireName::EMPTY,
            flags: 0,
            timeout_ms: 0,
            stream_id: 0,
            stream_seq: 0,
            reply_listener: [0; 2],
            state: WireState::zeroed(),
            history_len: 0,
            _reserved: 0,
            history: [[0.0; MAX_JOINTS]; MAX_HISTORY],
            spec: WireMemorySpec::zeroed(),
        }
    }

    /// A request of the current contract version for `op`, everything else zero.
    pub const fn new(op: Op, request_id: u64) -> Self {
        let mut r = Self::zeroed();
        r.version = CONTRACT_VERSION;
        r.op = op.code();
        r.request_id = request_id;
        r
    }

    /// Sets `memory`.
    pub const fn with_memory(mut self, memory: WireName) -> Self {
        self.memory = memory;
        self
    }

    /// Sets `state`.
    pub const fn with_state(mut self, state: WireState) -> Self {
        self.state = state;
        self
    }

    /// Sets `flags`.
    pub const fn with_flags(mut self, flags: u32) -> Self {
        self.flags = flags;
        self
    }

    /// Sets `stream_id` and `stream_seq`.
    pub const fn with_stream(mut self, stream_id: u64, stream_seq: u64) -> Self {
        self.stream_id = stream_id;
        self.stream_seq = stream_seq;
        self
    }

    /// Sets `spec`.
    pub const fn with_spec(mut self, spec: WireMemorySpec) -> Self {
        self.spec = spec;
        self
    }

    /// Sets `reply_listener` from a listener id (`listener.id().value()`).
    pub const fn with_reply_listener(mut self, listener_id: u128) -> Self {
        self.set_reply_listener(listener_id);
        self
    }

    /// [`Request::with_reply_listener`] in place (a request is 1144 bytes: not moved).
    pub const fn set_reply_listener(&mut self, listener_id: u128) {
        self.reply_listener = [listener_id as u64, (listener_id >> 64) as u64];
    }

    /// Sets `timeout_ms` (saturating at `u32::MAX` ms).
    pub fn with_timeout(mut self, timeout: std::time::Duration) -> Self {
        self.set_timeout(timeout);
        self
    }

    /// [`Request::with_timeout`] in place.
    pub fn set_timeout(&mut self, timeout: std::time::Duration) {
        self.timeout_ms = u32::try_from(timeout.as_millis()).unwrap_or(u32::MAX);
    }

    /// Sets `history` and `history_len` from the joints of earlier states, most recent first
    /// (at most [`MAX_HISTORY`] of them and [`MAX_JOINTS`] values each are taken).
    pub fn with_history<J: AsRef<[f64]>>(mut self, history: &[J]) -> Self {
        self.set_history(history);
        self
    }

    /// [`Request::with_history`] in place.
    pub fn set_history<J: AsRef<[f64]>>(&mut self, history: &[J]) {
        self.history = [[0.0; MAX_JOINTS]; MAX_HISTORY];
        let n = history.len().min(MAX_HISTORY);
        for (slot, joints) in self.history.iter_mut().zip(&history[..n]) {
            let joints = joints.as_ref();
            let k = joints.len().min(MAX_JOINTS);
            slot[..k].copy_from_slice(&joints[..k]);
        }
        self.history_len = n as u32;
    }

    /// The used history entries (`history_len` clamped to [`MAX_HISTORY`]).
    pub fn history(&self) -> &[[f64; MAX_JOINTS]] {
        let n = usize::try_from(self.history_len)
            .unwrap_or(MAX_HISTORY)
            .min(MAX_HISTORY);
        &self.history[..n]
    }

    /// `reply_listener` as one `u128` (0 = no wake-up wanted).
    pub const fn reply_listener_id(&self) -> u128 {
        (self.reply_listener[0] as u128) | ((self.reply_listener[1] as u128) << 64)
    }

    /// [`Op::Hello`].
    pub const fn hello(request_id: u64) -> Self {
        Self::new(Op::Hello, request_id)
    }

    /// [`Op::Status`].
    pub const fn status(request_id: u64) -> Self {
        Self::new(Op::Status, request_id)
    }

    /// [`Op::ListMemories`].
    pub const fn list_memories(request_id: u64) -> Self {
        Self::new(Op::ListMemories, request_id)
    }

    /// [`Op::DropMemory`].
    pub const fn drop_memory(request_id: u64, memory: WireName) -> Self {
        Self::new(Op::DropMemory, request_id).with_memory(memory)
    }

    /// [`Op::CreateMemory`].
    pub const fn create_memory(request_id: u64, memory: WireName, spec: WireMemorySpec) -> Self {
        Self::new(Op::CreateMemory, request_id)
            .with_memory(memory)
            .with_spec(spec)
    }

    /// [`Op::Predict`] from `query`.
    pub const fn predict(request_id: u64, memory: WireName, query: WireState) -> Self {
        Self::new(Op::Predict, request_id)
            .with_memory(memory)
            .with_state(query)
    }

    /// [`Op::Write`] of `state`.
    pub const fn write(request_id: u64, memory: WireName, state: WireState) -> Self {
        Self::new(Op::Write, request_id)
            .with_memory(memory)
            .with_state(state)
    }

    /// [`Op::Stats`].
    pub const fn stats(request_id: u64, memory: WireName) -> Self {
        Self::new(Op::Stats, request_id).with_memory(memory)
    }

    /// [`Op::Snapshot`].
    pub const fn snapshot(request_id: u64, memory: WireName) -> Self {
        Self::new(Op::Snapshot, request_id).with_memory(memory)
    }

    /// [`Op::Flush`] of `stream_id` up to and including `stream_seq`.
    pub const fn flush(request_id: u64, memory: WireName, stream_id: u64, stream_seq: u64) -> Self {
        Self::new(Op::Flush, request_id)
            .with_memory(memory)
            .with_stream(stream_id, stream_seq)
    }

    /// [`Op::NewSequence`].
    pub const fn new_sequence(request_id: u64, memory: WireName) -> Self {
        Self::new(Op::NewSequence, request_id).with_memory(memory)
    }

    /// [`Op::EndSequence`] of `seq_id` (no stream barrier; add one with
    /// [`with_stream`](Self::with_stream)).
    pub const fn end_sequence(request_id: u64, memory: WireName, seq_id: u32) -> Self {
        let mut r = Self::new(Op::EndSequence, request_id).with_memory(memory);
        r.state.seq_id = seq_id;
        r
    }

    /// The operation, if `op` is a known code.
    pub fn op(&self) -> Result<Op, UnknownCode> {
        Op::try_from(self.op)
    }

    /// Contract-level checks, the same on every service and for every op (LAYOUT.md,
    /// "Which fields are checked"): first the envelope — version
    /// ([`ErrorCode::VersionMismatch`]), op, and every `_reserved` field, `state._reserved`
    /// included ([`ErrorCode::InvalidRequest`]) — then those of the fields the op reads that
    /// need no memory to check: the memory name where the op needs one, and for
    /// [`Op::Predict`] `flags` and `history_len`, for [`Op::CreateMemory`] `spec.present`
    /// (all [`ErrorCode::InvalidRequest`]). A field the op does not read is never looked at,
    /// so that a client may leave in a request whatever it sent in the one before.
    /// Numbers, ranges, dimensions and whether the op belongs on the service it arrived on
    /// are the daemon's to check.
    pub fn validate_envelope(&self) -> Result<Op, Refusal> {
        self.validate_envelope_named(None)
    }

    /// [`Request::validate_envelope`] on the service of one memory, whose name `served` is
    /// known to be valid: a `memory` equal to it byte for byte is valid too, and is not
    /// looked at again (a prediction's path saves checking 64 bytes). The verdict is the
    /// one of [`Request::validate_envelope`].
    pub fn validate_envelope_on(&self, served: &WireName) -> Result<Op, Refusal> {
        self.validate_envelope_named(Some(served))
    }

    fn validate_envelope_named(&self, served: Option<&WireName>) -> Result<Op, Refusal> {
        check_version(self.version)?;
        let op = self
            .op()
            .map_err(|e| Refusal::new(ErrorCode::InvalidRequest, e.to_string()))?;
        check_reserved("_reserved", self._reserved)?;
        check_reserved("state._reserved", self.state._reserved)?;
        if op.needs_memory_name() && served != Some(&self.memory) {
            self.memory
                .as_str()
                .map_err(|e| Refusal::new(ErrorCode::InvalidRequest, format!("{op}: {e}")))?;
        }
        match op {
            Op::Predict => self.check_predict_fields()?,
            Op::CreateMemory if self.spec.present & !SPEC_PRESENT_KNOWN != 0 => {
                return Err(Refusal::new(
                    ErrorCode::InvalidRequest,
                    format!(
                        "unknown spec.present bits {:#x}",
                        self.spec.present & !SPEC_PRESENT_KNOWN
                    ),
                ));
            }
            _ => {}
        }
        Ok(op)
    }

    /// `flags` and `history_len`, which only [`Op::Predict`] reads.
    fn check_predict_fields(&self) -> Result<(), Refusal> {
        if self.flags & !REQUEST_FLAGS_KNOWN != 0 {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                format!(
                    "unknown request flags {:#x}",
                    self.flags & !REQUEST_FLAGS_KNOWN
                ),
            ));
        }
        let both = REQUEST_FLAG_SKIP_MEAN_DISTANCE | REQUEST_FLAG_MEAN_DISTANCE;
        if self.flags & both == both {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                "request flags 0x1 (skip the mean distance) and 0x4 (compute it) contradict",
            ));
        }
        if self.history_len as usize > MAX_HISTORY {
            return Err(Refusal::new(
                ErrorCode::InvalidRequest,
                format!(
                    "history_len {} exceeds the {MAX_HISTORY} states a request carries",
                    self.history_len
                ),
            ));
        }
        Ok(())
    }

    /// An [`ErrorCode::Ok`] response to this request (op and request id echoed).
    pub fn reply(&self) -> Response {
        Response::ok(self.op, self.request_id)
    }

    /// An error response to this request.
    pub fn refuse(&self, code: ErrorCode, message: &str) -> Response {
        Response::error(self.op, self.request_id, code, message)
    }

    /// The error response for a [`Refusal`].
    pub fn refuse_with(&self, refusal: &Refusal) -> Response {
        self.refuse(refusal.code, &refusal.message)
    }
}

impl Default for Request {
    /// Zeroed, with `version` = [`CONTRACT_VERSION`] (op still 0).
    fn default() -> Self {
        let mut r = Self::zeroed();
        r.version = CONTRACT_VERSION;
        r
    }
}

/// A response (2616 bytes): exactly one per request.
///
/// `status` says how to read the rest: on an error `message` is meaningful (and `report` for
/// a stream's flush); on success the part named by the op ([`Op`] docs) is filled and the
/// others are zero.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::Response")]
pub struct Response {
    /// The responder's [`CONTRACT_VERSION`] (also on [`ErrorCode::VersionMismatch`], so the
    /// client learns which version the daemon speaks).
    pub version: u32,
    /// The request's `op`, echoed (even when unknown).
    pub op: u32,
    /// The request's `request_id`, echoed.
    pub request_id: u64,
    /// [`ErrorCode`] code.
    pub status: u32,
    /// Used bytes of `message`.
    pub message_len: u32,
    /// Human-readable detail, UTF-8, truncated at a character boundary, zero padded. Empty
    /// on success unless there is something to say.
    pub message: [u8; MESSAGE_CAPACITY],
    /// [`Op::Predict`]: the prediction and its diagnostics.
    pub prediction: WirePrediction,
    /// [`Op::Stats`], [`Op::Snapshot`], [`Op::CreateMemory`] (the new memory),
    /// [`Op::Flush`]: the memory's statistics.
    pub stats: WireStats,
    /// [`Op::Hello`], [`Op::Status`]: the daemon.
    pub info: WireInfo,
    /// [`Op::Flush`], [`Op::EndSequence`] with a stream barrier (success and
    /// [`ErrorCode::StreamGap`] / [`ErrorCode::SamplesRefused`]): what became of the stream's
    /// samples.
    pub report: WireStreamReport,
    /// [`Op::ListMemories`]: used entries of `names` and `states`.
    pub names_count: u32,
    /// [`Op::NewSequence`]: the fresh sequence id.
    pub seq_id: u32,
    /// [`Op::ListMemories`]: the memories' names (first `names_count`).
    pub names: [WireName; MAX_NAMES],
    /// [`Op::ListMemories`]: each memory's [`MemoryState`](crate::MemoryState) code.
    pub states: [u32; MAX_NAMES],
}

impl Response {
    /// All zeros (version 0).
    pub const fn zeroed() -> Self {
        Self {
            version: 0,
            op: 0,
            request_id: 0,
            status: 0,
            message_len: 0,
            message: [0; MESSAGE_CAPACITY],
            prediction: WirePrediction::zeroed(),
            stats: WireStats::zeroed(),
            info: WireInfo::zeroed(),
            report: WireStreamReport::zeroed(),
            names_count: 0,
            seq_id: 0,
            names: [WireName::EMPTY; MAX_NAMES],
            states: [0; MAX_NAMES],
        }
    }

    /// A success response for `op` (a [`Op`] or a raw code) and `request_id`.
    pub fn ok(op: impl Into<u32>, request_id: u64) -> Self {
        let mut r = Self::zeroed();
        r.version = CONTRACT_VERSION;
        r.op = op.into();
        r.request_id = request_id;
        r
    }

    /// An error response; `message` is truncated at a char boundary to
    /// [`MESSAGE_CAPACITY`] bytes.
    pub fn error(op: impl Into<u32>, request_id: u64, code: ErrorCode, message: &str) -> Self {
        let mut r = Self::ok(op, request_id);
        r.status = code.code();
        r.set_message(message);
        r
    }

    /// Replaces `message` (truncated at a char boundary) and `message_len`.
    pub fn set_message(&mut self, message: &str) {
        self.message_len = store_text(&mut self.message, message);
    }

    /// The message; never panics (a garbage length is clamped, invalid UTF-8 replaced).
    pub fn message_str(&self) -> Cow<'_, str> {
        load_text(&self.message, self.message_len)
    }

    /// The status, if it is a known code.
    pub fn status_code(&self) -> Result<ErrorCode, UnknownCode> {
        ErrorCode::try_from(self.status)
    }

    /// `true` when `status` is [`ErrorCode::Ok`].
    pub const fn is_ok(&self) -> bool {
        self.status == ErrorCode::Ok.code()
    }

    /// Fills `names` and `names_count` with up to [`MAX_NAMES`] names; returns how many were
    /// stored.
    pub fn set_names(&mut self, names: &[WireName]) -> usize {
        let n = names.len().min(MAX_NAMES);
        self.names = [WireName::EMPTY; MAX_NAMES];
        self.names[..n].copy_from_slice(&names[..n]);
        self.names_count = u32::try_from(n).unwrap_or(0);
        n
    }

    /// The used names (`names_count` clamped to [`MAX_NAMES`]).
    pub fn names(&self) -> &[WireName] {
        let n = usize::try_from(self.names_count)
            .unwrap_or(MAX_NAMES)
            .min(MAX_NAMES);
        &self.names[..n]
    }
}

impl Default for Response {
    /// Zeroed, with `version` = [`CONTRACT_VERSION`] (status Ok).
    fn default() -> Self {
        let mut r = Self::zeroed();
        r.version = CONTRACT_VERSION;
        r
    }
}
