//! The errors of connecting, requesting and streaming.

use std::time::Duration;

use sdm_proto::ErrorCode;

use crate::types::StreamReport;

/// Why [`ClientBuilder::connect`](crate::ClientBuilder::connect) or
/// [`Control::connect`](crate::Control::connect) failed.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    /// A memory or domain name is not usable.
    #[error("invalid name {name:?}: {reason}")]
    InvalidName {
        /// The name given.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// No daemon serves this domain: its control service does not exist or, over Zenoh, no
    /// daemon answered the handshake within the timeout.
    #[error("no sdmd is running on domain {domain:?}")]
    NoDaemon {
        /// The domain.
        domain: String,
    },
    /// A service that the daemon should have created does not exist.
    #[error("the daemon's service does not exist (is sdmd running on this domain?)")]
    DaemonNotRunning,
    /// The daemon does not serve this memory.
    #[error("the daemon serves no memory named {memory:?}")]
    UnknownMemory {
        /// The memory.
        memory: String,
    },
    /// The daemon speaks another contract version.
    #[error("contract version mismatch: this client speaks {ours}, the daemon {theirs}")]
    VersionMismatch {
        /// Ours.
        ours: u32,
        /// The daemon's.
        theirs: u32,
    },
    /// The daemon's shared memory belongs to another user: iceoryx2 0.10 makes it private to
    /// its creator, so the daemon and its controllers must run as one user.
    #[error(
        "the sdmd of domain {domain:?} runs as uid {owner_uid}, this process as uid {uid}: its shared memory is private to its user; run the controller as the daemon's user"
    )]
    PermissionDenied {
        /// The domain.
        domain: String,
        /// The user the daemon's files belong to.
        owner_uid: u32,
        /// This process's user.
        uid: u32,
    },
    /// The handshake request failed.
    #[error("the handshake failed")]
    Request(#[source] RequestError),
    /// A Zenoh endpoint is not of the form `<protocol>/<address>` (for tcp and the other IP
    /// protocols `host:port`); nothing was opened.
    #[error("{0}")]
    InvalidEndpoint(sdm_proto::names::EndpointError),
    /// The Zenoh session could not be set up (a refused setting).
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// iceoryx2 could not set up a node or port.
    #[error("shared-memory IPC: {0}")]
    Ipc(String),
}

/// Why a request got no successful answer.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RequestError {
    /// No answer within the timeout (the daemon is stopped or overloaded).
    #[error("no answer within {0:?}")]
    Timeout(Duration),
    /// The daemon refused the request; nothing was changed.
    #[error("refused ({code}): {message}")]
    Refused {
        /// The daemon's error code.
        code: ErrorCode,
        /// The daemon's explanation.
        message: String,
    },
    /// A flush (or end of sequence) found that streamed samples never arrived
    /// ([`ErrorCode::StreamGap`]) or were refused ([`ErrorCode::SamplesRefused`]). Each such
    /// event is reported once; the next flush reports only what happened after it.
    #[error("{code}: {}", report.message)]
    Stream {
        /// [`ErrorCode::StreamGap`] or [`ErrorCode::SamplesRefused`].
        code: ErrorCode,
        /// What became of the samples.
        report: StreamReport,
    },
    /// A barrier ([`Client::flush`](crate::Client::flush), an end of sequence) could not
    /// hand every streamed sample to a daemon within the timeout: none is running, or it
    /// stayed paused or full. Nothing is lost yet: the samples stay queued, in order, and go
    /// out when a daemon takes them; flush again.
    #[error(
        "{count} streamed state(s) reached no daemon within {timeout:?}: stream_seq {first_stream_seq}..={last_stream_seq} (sequence {first_seq_id} index {first_index} to sequence {last_seq_id} index {last_index}); they stay queued and are sent once a daemon takes them"
    )]
    NotDelivered {
        /// How many.
        count: usize,
        /// The first's `stream_seq`.
        first_stream_seq: u64,
        /// The last's `stream_seq`.
        last_stream_seq: u64,
        /// The first's sequence id.
        first_seq_id: u32,
        /// The first's index in its sequence.
        first_index: u32,
        /// The last's sequence id.
        last_seq_id: u32,
        /// The last's index in its sequence.
        last_index: u32,
        /// The barrier's timeout.
        timeout: Duration,
    },
    /// The wait was given up because the caller's interrupt check asked for it (see
    /// [`Client::set_interrupt_check`](crate::Client::set_interrupt_check)); a request may
    /// still be answered by the daemon, and streamed samples stay queued.
    #[error("interrupted")]
    Interrupted,
    /// The daemon is stopping ([`ErrorCode::ShuttingDown`]); nothing was changed. A
    /// supervisor restarting it, or another daemon on the domain, will answer again.
    #[error("the daemon is shutting down: {0}")]
    ShuttingDown(String),
    /// The daemon speaks another contract version.
    #[error("contract version mismatch: this client speaks {ours}, the daemon {theirs}")]
    VersionMismatch {
        /// Ours.
        ours: u32,
        /// The daemon's.
        theirs: u32,
    },
    /// The request cannot be expressed (e.g. more joints than the contract carries).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// Too many requests are in flight on this connection.
    #[error("too many requests in flight")]
    Busy,
    /// The exchange broke at the IPC level.
    #[error("shared-memory IPC: {0}")]
    Protocol(String),
}

impl RequestError {
    /// The daemon's error code, for a refused request.
    pub fn code(&self) -> Option<ErrorCode> {
        match self {
            RequestError::Refused { code, .. } | RequestError::Stream { code, .. } => Some(*code),
            RequestError::ShuttingDown(_) => Some(ErrorCode::ShuttingDown),
            RequestError::VersionMismatch { .. } => Some(ErrorCode::VersionMismatch),
            _ => None,
        }
    }
}

/// Why a streamed state was not sent.
#[derive(Debug, Clone, thiserror::Error)]
pub enum StreamError {
    /// Zenoh refused to publish the sample (the session is closed). The sample is kept and
    /// sent again with everything not yet confirmed; [`Client::flush`](crate::Client::flush)
    /// says whether all arrived.
    #[error("stream sample {stream_seq} could not be published")]
    NotDelivered {
        /// The sample's number in the stream.
        stream_seq: u64,
    },
    /// The client holds [`UNCONFIRMED_LIMIT`](crate::UNCONFIRMED_LIMIT) samples that no
    /// flush has confirmed (a daemon away for long, or no flush for long). Nothing was
    /// queued; flush (once a daemon is back), then stream again.
    #[error("{limit} samples are queued unconfirmed; flush before streaming more")]
    Backlog {
        /// How many unconfirmed samples a client keeps.
        limit: usize,
    },
    /// The state cannot be expressed on the wire.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// iceoryx2 could not set up or use the stream.
    #[error("shared-memory IPC: {0}")]
    Ipc(String),
}
