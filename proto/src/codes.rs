//! Numeric codes carried as `u32` on the wire: operations, error codes, memory settings.
//!
//! Every enum here is `#[repr(u32)]`, converts into `u32` with `From`, and back with
//! `TryFrom<u32>`, which fails with [`UnknownCode`] for a value this contract version does not
//! define (the daemon answers such a request with [`ErrorCode::InvalidRequest`]). Codes are
//! never reused: a removed code stays reserved forever.

use core::fmt;

/// A `u32` on the wire that is not a known code of the enum named by `kind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UnknownCode {
    /// The enum the value was meant for, e.g. `"Op"`.
    pub kind: &'static str,
    /// The value that was received.
    pub value: u32,
}

impl fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "unknown {} code {}", self.kind, self.value)
    }
}

impl std::error::Error for UnknownCode {}

/// Generates a `#[repr(u32)]` wire enum with `code`, `name`, `ALL`, `TryFrom<u32>`,
/// `From<Self> for u32` and `Display` (the name).
macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal => $text:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u32)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value ),+
        }

        impl $name {
            /// Every variant, in ascending code order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The `u32` that represents this variant on the wire.
            pub const fn code(self) -> u32 {
                self as u32
            }

            /// A stable lower-case name, for logs, command lines and JSON.
            pub const fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $text),+
                }
            }

            /// The variant whose [`name`](Self::name) is `name`, if any.
            pub fn from_name(name: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|v| v.name() == name)
            }
        }

        impl TryFrom<u32> for $name {
            type Error = UnknownCode;

            fn try_from(value: u32) -> Result<Self, UnknownCode> {
                match value {
                    $($value => Ok(Self::$variant),)+
                    _ => Err(UnknownCode { kind: stringify!($name), value }),
                }
            }
        }

        impl From<$name> for u32 {
            fn from(value: $name) -> u32 {
                value.code()
            }
        }
    };
}

wire_enum! {
    /// The operation a [`Request`](crate::Request) asks for (`Request::op`).
    ///
    /// Control operations (1..=15) are served on the daemon-wide
    /// [`CONTROL`](crate::names::CONTROL) service; memory operations (16..=63) on a memory's own
    /// [`rpc`](crate::names::rpc) service. [`Op::Hello`] is accepted on both. An operation sent
    /// to the wrong service is answered with [`ErrorCode::InvalidRequest`]. 0 is never an
    /// operation, so a zeroed request is refused.
    pub enum Op {
        /// Version handshake. Answers with the daemon's contract version in
        /// `Response::version` and its [`WireInfo`](crate::WireInfo). Accepted on every rpc
        /// service: on [`CONTROL`](crate::names::CONTROL) `Request::memory` is optional (a
        /// name given must exist, else [`ErrorCode::UnknownMemory`]); on a memory's service it
        /// must name that memory, as for every request there ([`ErrorCode::InvalidRequest`]).
        Hello = 1 => "hello",
        /// Daemon status: [`WireInfo`](crate::WireInfo) (uptime, memories, pid, state).
        Status = 2 => "status",
        /// The names of all memories the daemon serves, in `Response::names`.
        ListMemories = 3 => "list-memories",
        /// Create the memory `Request::memory` from `Request::spec`. Answers
        /// [`ErrorCode::AlreadyExists`] when a memory of that name exists (even with the same
        /// settings), [`ErrorCode::ConfigConflict`] when the spec is inconsistent.
        CreateMemory = 4 => "create-memory",
        /// Stop serving the memory `Request::memory` and delete its data directory (snapshots
        /// and log). Answers [`ErrorCode::UnknownMemory`] when there is none. Clients of the
        /// memory lose their service.
        DropMemory = 5 => "drop-memory",
        /// Predict the next state from `Request::state` (its joints are the query address).
        /// Answers with `Response::prediction`.
        Predict = 16 => "predict",
        /// Acknowledged write of one state. The daemon pairs consecutive states of one
        /// `seq_id` (address = previous state's joints, datum = this state); the first state of
        /// a sequence only starts the pairing. The response is sent once the write is applied
        /// and durable.
        Write = 17 => "write",
        /// Memory statistics and its effective settings, in `Response::stats`.
        Stats = 18 => "stats",
        /// Write a snapshot of the memory now; answers once it is on disk, with
        /// `Response::stats` (its `snapshot_seq` says what the snapshot covers).
        Snapshot = 19 => "snapshot",
        /// Wait until every sample published by stream `Request::stream_id` up to and including
        /// `Request::stream_seq` is applied and durable. Answers [`ErrorCode::StreamGap`] if some
        /// of those samples never arrived.
        Flush = 20 => "flush",
        /// Forget the last state of `Request::state.seq_id`, so that the next state of that
        /// sequence starts a new pairing. If `Request::stream_id` is not 0 it is first a
        /// barrier exactly like [`Op::Flush`] (samples of that stream up to `stream_seq` are
        /// applied before the sequence ends). Ending a sequence that is not open (never
        /// started, or ended already by the stream's end flag or an earlier `EndSequence`)
        /// changes nothing and is answered [`ErrorCode::Ok`], with a `message` saying so:
        /// ending is idempotent, so a request resent across a daemon restart is harmless.
        EndSequence = 21 => "end-sequence",
        /// A sequence id no sample of this memory has used (above every stored and open one,
        /// and above every id this daemon handed out before), in `Response::seq_id`, so that
        /// two demonstrations never share one by accident.
        NewSequence = 22 => "new-sequence",
    }
}

/// Which rpc service an [`Op`] is served on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum OpScope {
    /// Only on [`CONTROL`](crate::names::CONTROL).
    Control,
    /// Only on a memory's `sdm/<memory>/rpc`.
    Memory,
    /// On both ([`Op::Hello`]).
    Any,
}

impl Op {
    /// Where this operation is served.
    pub const fn scope(self) -> OpScope {
        match self {
            Op::Hello => OpScope::Any,
            Op::Status | Op::ListMemories | Op::CreateMemory | Op::DropMemory => OpScope::Control,
            Op::Predict
            | Op::Write
            | Op::Stats
            | Op::Snapshot
            | Op::Flush
            | Op::EndSequence
            | Op::NewSequence => OpScope::Memory,
        }
    }

    /// Whether the daemon-wide control service serves this operation.
    pub const fn served_on_control(self) -> bool {
        matches!(self.scope(), OpScope::Control | OpScope::Any)
    }

    /// Whether a memory's rpc service serves this operation.
    pub const fn served_on_memory(self) -> bool {
        matches!(self.scope(), OpScope::Memory | OpScope::Any)
    }

    /// Whether `Request::memory` must hold a valid name for this operation (every memory
    /// operation, and [`Op::CreateMemory`] and [`Op::DropMemory`]).
    pub const fn needs_memory_name(self) -> bool {
        matches!(self.scope(), OpScope::Memory) || matches!(self, Op::CreateMemory | Op::DropMemory)
    }
}

impl fmt::Display for Op {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

wire_enum! {
    /// The outcome of a request (`Response::status`). Every request gets exactly one response:
    /// [`ErrorCode::Ok`], or one of the other codes with a human-readable `Response::message`.
    /// A refused request changed nothing.
    pub enum ErrorCode {
        /// Success.
        Ok = 0 => "ok",
        /// The request's `version` is not this daemon's [`CONTRACT_VERSION`](crate::CONTRACT_VERSION)
        /// (the response carries the daemon's version).
        VersionMismatch = 1 => "version-mismatch",
        /// No memory of that name.
        UnknownMemory = 2 => "unknown-memory",
        /// A NaN or infinite value where a finite number is required.
        InvalidNumber = 3 => "invalid-number",
        /// A value outside its configured range (values are rejected, never clamped): a joint
        /// or pose value outside its field, a setting outside its range, a field's
        /// quantisation that is empty or not whole levels.
        OutOfRange = 4 => "out-of-range",
        /// `joint_count` (or another dimension) does not match the memory, or values lie
        /// where the dimensions say there are none (a joint slot past the memory's joints, a
        /// history entry past `history_len`).
        WrongDimension = 5 => "wrong-dimension",
        /// Malformed request: unknown op or flag, op sent to the wrong service, bad memory
        /// name or another memory's name on a memory's service, nonzero reserved field,
        /// `history_len` above [`MAX_HISTORY`](crate::MAX_HISTORY), unknown enum code or
        /// `present` bit in a spec, or a setting the daemon does not serve
        /// ([`Allocation::Fixed`]).
        InvalidRequest = 6 => "invalid-request",
        /// The memory to create already exists.
        AlreadyExists = 7 => "already-exists",
        /// A state's `index` does not increase within its `seq_id`.
        SequenceNotIncreasing = 8 => "sequence-not-increasing",
        /// The daemon cannot take this request now: too many barriers already wait for their
        /// samples on the memory (64); retry later.
        Busy = 9 => "busy",
        /// Writing the snapshot or write-ahead log failed; the write was not acknowledged.
        StorageFailure = 10 => "storage-failure",
        /// Settings of a spec that contradict each other (binary mode with the mean read,
        /// `min_active` above `capacity`, binary fields wider than 128 bits in all). A single
        /// setting outside its range is [`ErrorCode::OutOfRange`].
        ConfigConflict = 11 => "config-conflict",
        /// The daemon is stopping and accepts no more work.
        ShuttingDown = 12 => "shutting-down",
        /// Stream samples are missing (a gap in `stream_seq`), found by [`Op::Flush`] or
        /// [`Op::EndSequence`].
        StreamGap = 13 => "stream-gap",
        /// A bug in the daemon; the message says more.
        Internal = 14 => "internal",
        /// A fixed limit is reached (e.g. [`MAX_MEMORIES`](crate::MAX_MEMORIES)), or a setting
        /// lies above its documented maximum, or the daemon's memory budget would be exceeded.
        LimitReached = 15 => "limit-reached",
        /// Stream samples arrived but were refused (bad values, wrong order, a sequence open
        /// on another stream), found by [`Op::Flush`] or [`Op::EndSequence`]; the response's
        /// `report` counts them and `message` gives the first reasons.
        SamplesRefused = 16 => "samples-refused",
        /// The memory is a read-only replica; writes go to its leader.
        ReadOnly = 17 => "read-only",
        /// Answer to a barrier ([`Op::Flush`], [`Op::EndSequence`]): this daemon process
        /// joined the stream under way (it restarted) and holds back the stream's samples
        /// until the unconfirmed ones it never received are sent again, from the report's
        /// `next_seq` on, in order, flagged resent. Nothing of the held samples was applied;
        /// send again and repeat the barrier.
        ResendNeeded = 18 => "resend-needed",
    }
}

impl ErrorCode {
    /// `true` for [`ErrorCode::Ok`].
    pub const fn is_ok(self) -> bool {
        matches!(self, ErrorCode::Ok)
    }

    /// A one-line English description.
    pub const fn description(self) -> &'static str {
        match self {
            ErrorCode::Ok => "ok",
            ErrorCode::VersionMismatch => "contract version mismatch",
            ErrorCode::UnknownMemory => "unknown memory",
            ErrorCode::InvalidNumber => "invalid number (NaN or infinite)",
            ErrorCode::OutOfRange => "value out of range",
            ErrorCode::WrongDimension => "wrong dimension",
            ErrorCode::InvalidRequest => "invalid request",
            ErrorCode::AlreadyExists => "already exists",
            ErrorCode::SequenceNotIncreasing => "sequence index not increasing",
            ErrorCode::Busy => "busy, queue full",
            ErrorCode::StorageFailure => "storage failure",
            ErrorCode::ConfigConflict => "configuration conflict",
            ErrorCode::ShuttingDown => "daemon shutting down",
            ErrorCode::StreamGap => "stream gap, samples missing",
            ErrorCode::Internal => "internal error",
            ErrorCode::LimitReached => "limit reached",
            ErrorCode::SamplesRefused => "stream samples refused",
            ErrorCode::ReadOnly => "read-only memory",
            ErrorCode::ResendNeeded => "stream samples must be sent again",
        }
    }
}

impl fmt::Display for ErrorCode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.description())
    }
}

impl std::error::Error for ErrorCode {}

wire_enum! {
    /// How a memory represents addresses and data (`WireMemorySpec::mode`; 0 there means the
    /// daemon's default, arithmetic).
    pub enum Mode {
        /// f64 values, Euclidean distance in degrees, mean read.
        Arithmetic = 1 => "arithmetic",
        /// Quantised levels in natural binary, Hamming distance in bits, per-bit majority.
        Binary = 2 => "binary",
        /// Quantised levels as thermometer (sum) codes, Hamming distance in bits.
        SumCode = 3 => "sum-code",
    }
}

wire_enum! {
    /// How binary and sum-code locations store their datum (`WireMemorySpec::storage`; 0 means
    /// the default, single bit). Ignored in arithmetic mode.
    pub enum Storage {
        /// One bit per datum bit; a write overwrites (the paper's rule).
        SingleBit = 1 => "single-bit",
        /// Kanerva's saturating counters, ±1 per bit.
        Counters = 2 => "counters",
    }
}

wire_enum! {
    /// How the neighbourhood's data are combined into a prediction (`WireMemorySpec::read`;
    /// 0 means the mode's default: mean).
    pub enum ReadRule {
        /// Mean (arithmetic: of values; sum-code: of levels).
        Mean = 1 => "mean",
        /// Per-bit majority (tie → 0), then decode.
        Majority = 2 => "majority",
    }
}

wire_enum! {
    /// What a prediction with an empty neighbourhood answers (`WireMemorySpec::fallback`;
    /// 0 there means the default, [`Fallback::Nearest`]).
    pub enum Fallback {
        /// The datum of the nearest location (`WirePrediction::fell_back` = 1).
        Nearest = 1 => "nearest",
        /// No state; the response says "no neighbours" with the nearest distance.
        None = 2 => "none",
    }
}

wire_enum! {
    /// Which location is reused when a dynamic memory is at capacity
    /// (`WireMemorySpec::reallocation`; 0 means the default, random).
    pub enum Reallocation {
        /// A uniformly random location (from the memory's seeded RNG).
        Random = 1 => "random",
        /// The location least recently activated.
        LeastRecentlyUsed = 2 => "least-recently-used",
    }
}

wire_enum! {
    /// How hard locations come to be (`WireMemorySpec::allocation`; 0 means the default,
    /// dynamic).
    pub enum Allocation {
        /// Start empty; allocate at or near written addresses (Ratitch & Precup).
        Dynamic = 1 => "dynamic",
        /// Kanerva's classical fixed set of `capacity` uniformly random hard locations: in
        /// the engine library only (`sdm_service::engine::KanervaMemory`, over raw bit vectors).
        /// `sdmd` refuses it with [`ErrorCode::InvalidRequest`]: random locations spread over
        /// a six-joint space are almost never within the radius of an arm's path.
        Fixed = 2 => "fixed",
    }
}

wire_enum! {
    /// What a prediction farther than the jump limit from its query does
    /// (`WireMemorySpec::jump`; 0 means the default, [`JumpPolicy::Flag`]).
    pub enum JumpPolicy {
        /// Answer it, flagged (`PREDICTION_FLAG_JUMP`).
        Flag = 1 => "flag",
        /// Flag it and move the answer back to the limit along the predicted step.
        Clamp = 2 => "clamp",
        /// Flag it and answer no state.
        Refuse = 3 => "refuse",
    }
}

wire_enum! {
    /// The health of one memory (`WireStats::state`, `Response::states`).
    pub enum MemoryState {
        /// Serving requests.
        Serving = 1 => "serving",
        /// Its storage failed: nothing more is acknowledged, every request is answered with
        /// [`ErrorCode::StorageFailure`]; the daemon's other memories keep serving. A restart
        /// recovers it from its files.
        Failed = 2 => "failed",
    }
}

wire_enum! {
    /// The daemon's life-cycle state (`WireInfo::state`).
    pub enum DaemonState {
        /// Serving requests.
        Ready = 1 => "ready",
        /// Stopping: new work is refused with [`ErrorCode::ShuttingDown`].
        ShuttingDown = 2 => "shutting-down",
        /// A follower (`sdmd --follow`) that has not heard from its leader for
        /// [`LEADER_SILENT_MS`](crate::replication::LEADER_SILENT_MS), or never since it
        /// started: it answers from its replicas as they are, which may be behind, and
        /// `WireInfo::leader_silent_ms` says for how long.
        NotConnected = 3 => "not-connected",
    }
}

macro_rules! display_by_name {
    ($($name:ident),+) => {
        $(impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        })+
    };
}

display_by_name!(
    Mode,
    Storage,
    ReadRule,
    Fallback,
    Reallocation,
    Allocation,
    JumpPolicy,
    MemoryState,
    DaemonState
);

/// Decodes a `u32` where 0 means "use the default" (most [`WireMemorySpec`](crate::WireMemorySpec)
/// enums): `Ok(None)` for 0, `Ok(Some(v))` for a known code, `Err` otherwise.
pub fn decode_or_default<T: TryFrom<u32, Error = UnknownCode>>(
    value: u32,
) -> Result<Option<T>, UnknownCode> {
    if value == 0 {
        Ok(None)
    } else {
        T::try_from(value).map(Some)
    }
}
