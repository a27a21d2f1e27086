//! The IPC contract between `sdmd` (the sparse distributed memory daemon) and the robot
//! controllers that use it over iceoryx2 shared memory: message layouts, service names, QoS,
//! the contract version and the error codes. Nothing else — no IPC logic, no engine.
//!
//! * Arm states are **streamed** as [`StreamSample`]s on `sdm/<memory>/stream`
//!   (publish-subscribe, no round trip; `stream_id` + gap-free `stream_seq` make a lost sample
//!   visible).
//! * Everything else is **request-response** of [`Request`] / [`Response`] on
//!   `sdm/<memory>/rpc` (predict, acknowledged write, stats, snapshot, flush, end sequence) or
//!   on [`names::CONTROL`] (hello, status, list and create memories). Every request gets
//!   exactly one response: [`ErrorCode::Ok`] or an error code with a message.
//! * Blocking instead of spinning uses **wake events** beside each service ([`names`],
//!   [`qos::wake_id`]): the client notifies `rpc_wake` after sending, the daemon notifies the
//!   client's own listener on `reply_wake` (its id is in [`Request::reply_listener`]).
//!
//! # Layout and versions
//!
//! Every payload is `#[repr(C)]`, fixed size, 8-byte aligned, without implicit padding, in
//! native byte order (little-endian on x86-64 and aarch64), with an explicit iceoryx2 type
//! name `sdm::v3::<Type>`. The offsets, sizes, types and units of every field are listed in
//! [`layout`] (the file `proto/LAYOUT.md`; a test checks it against the code), enough to
//! mirror the types with C structs or Python `ctypes.Structure`.
//!
//! iceoryx2 only compares type name, size and alignment when a service is opened, not the
//! fields. Two layers guard against a peer of another contract version:
//! 1. the type names carry the version (`sdm::v3::…`): a peer whose names or sizes differ
//!    cannot open the service at all (`IncompatibleRequestOrResponseType`);
//! 2. every message starts with `version: u32` = [`CONTRACT_VERSION`]; a request of another
//!    version that gets through (a hand-written mirror, a bug) is answered with
//!    [`ErrorCode::VersionMismatch`] and the daemon's version in [`Response::version`].
//!
//! # Example
//!
//! ```
//! use sdm_proto::prelude::*;
//!
//! // A controller asks memory "arm" where to go from here.
//! let memory = WireName::new("arm")?;
//! let here = WireState::six(7, 0, [0.0, 30.0, -45.0, 0.0, 60.0, 0.0], [0.4, 0.0, 0.6, 180.0, 0.0, 0.0]);
//! let request = Request::predict(1, memory, here).with_flags(REQUEST_FLAG_SKIP_MEAN_DISTANCE);
//! assert_eq!(names::rpc(memory.as_str()?), "sdm/arm/rpc");
//!
//! // The daemon checks the envelope before it looks at the numbers…
//! assert_eq!(request.validate_envelope(), Ok(Op::Predict));
//! // …and refuses a request of another contract version.
//! let mut old = request;
//! old.version = CONTRACT_VERSION + 1;
//! let refusal = old.validate_envelope().unwrap_err();
//! let response = old.refuse_with(&refusal);
//! assert_eq!(response.status_code(), Ok(ErrorCode::VersionMismatch));
//! assert_eq!(response.version, CONTRACT_VERSION);
//! assert_eq!(response.request_id, 1);
//! println!("{}", response.message_str());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod answers;
mod bytes;
mod codes;
#[doc = include_str!("../LAYOUT.md")]
pub mod layout {}
mod messages;
mod name;
pub mod names;
pub mod qos;
pub mod replication;
mod spec;

pub use answers::{
    MEMORY_ROLE_PRIMARY, MEMORY_ROLE_REPLICA, PREDICTION_FLAG_CLAMPED, PREDICTION_FLAG_JUMP,
    PREDICTION_FLAG_REFUSED, REPORT_RANGES, REPORT_REFUSED, WireInfo, WirePrediction, WireStats,
    WireStreamReport,
};
pub use bytes::{WireBytes, WrongSize};
pub use codes::{
    Allocation, DaemonState, ErrorCode, Fallback, JumpPolicy, MemoryState, Mode, Op, OpScope,
    ReadRule, Reallocation, Storage, UnknownCode, decode_or_default,
};
pub use messages::{
    DAEMON_VERSION_CAPACITY, DEFAULT_JOINT_COUNT, FIELD_COUNT, MAX_HISTORY, MAX_JOINTS,
    MAX_MEMORIES, MAX_NAMES, MEAN_DISTANCE_EXACT_LIMIT, MESSAGE_CAPACITY, POSE_LEN,
    REQUEST_FLAG_MEAN_DISTANCE, REQUEST_FLAG_NO_FALLBACK, REQUEST_FLAG_SKIP_MEAN_DISTANCE,
    REQUEST_FLAGS_KNOWN, Refusal, Request, Response, STREAM_FLAG_END_OF_SEQUENCE,
    STREAM_FLAG_RESENT, STREAM_FLAGS_KNOWN, StreamSample, TooManyJoints, WireState, truncate_utf8,
};
pub use name::{NAME_CAPACITY, NAME_MAX_LEN, NameError, WireName, validate_name};
pub use spec::{
    DERIVED_RESOLUTION, SPEC_CAPACITY, SPEC_FOLDS, SPEC_JOINT_COUNT, SPEC_LEARNING_RATE,
    SPEC_MAX_STEP, SPEC_MIN_ACTIVE, SPEC_MIN_STEP, SPEC_NOVELTY, SPEC_PRESENT_KNOWN, SPEC_RADIUS,
    SPEC_READ_GAIN, SPEC_SEED, WireField, WireMemorySpec, field,
};

/// The version of this contract, carried as the first field of every message. Bump it (and
/// the `sdm::vN::` type names) whenever a layout or a meaning changes.
pub const CONTRACT_VERSION: u32 = 3;

/// The common imports: every message type, code, name helper and constant a client or the
/// daemon needs.
pub mod prelude {
    pub use crate::names::{self, MemoryServices, RpcServices};
    pub use crate::qos::{self, wake_id};
    pub use crate::{
        Allocation, CONTRACT_VERSION, DERIVED_RESOLUTION, DaemonState, ErrorCode, FIELD_COUNT,
        Fallback, JumpPolicy, MAX_HISTORY, MAX_JOINTS, MAX_MEMORIES, MAX_NAMES,
        MEAN_DISTANCE_EXACT_LIMIT, MEMORY_ROLE_PRIMARY, MEMORY_ROLE_REPLICA, MESSAGE_CAPACITY,
        MemoryState, Mode, NAME_MAX_LEN, NameError, Op, OpScope, POSE_LEN, PREDICTION_FLAG_CLAMPED,
        PREDICTION_FLAG_JUMP, PREDICTION_FLAG_REFUSED, REQUEST_FLAG_MEAN_DISTANCE,
        REQUEST_FLAG_NO_FALLBACK, REQUEST_FLAG_SKIP_MEAN_DISTANCE, ReadRule, Reallocation, Refusal,
        Request, Response, SPEC_CAPACITY, SPEC_FOLDS, SPEC_JOINT_COUNT, SPEC_LEARNING_RATE,
        SPEC_MAX_STEP, SPEC_MIN_ACTIVE, SPEC_MIN_STEP, SPEC_NOVELTY, SPEC_RADIUS, SPEC_READ_GAIN,
        SPEC_SEED, STREAM_FLAG_END_OF_SEQUENCE, STREAM_FLAG_RESENT, Storage, StreamSample,
        UnknownCode, WireBytes, WireField, WireInfo, WireMemorySpec, WireName, WirePrediction,
        WireState, WireStats, WireStreamReport, WrongSize, field,
    };
}
