//! Service settings (QoS) that the daemon and every client must agree on.
//!
//! When a process opens a service that another created, iceoryx2 0.10 checks each setting the
//! opener set explicitly: limits (clients, servers, nodes, buffers, listeners, …) must be at
//! least what the opener asks for, and the overflow behaviours must be equal. iceoryx2
//! preallocates shared memory for the worst case these limits allow, so they are modest.
//!
//! The daemon creates its services with [`rpc_with`], [`stream_with`] and [`wake_with`] for
//! its [`Limits`] (how many clients it admits: `sdmd --max-clients`), which set every value
//! explicitly. A client opens them with [`rpc`], [`stream`] and [`wake`]: these require the
//! settings a client relies on (buffer sizes, overflow behaviours, event ids) and none of the
//! limits, so that one client build works with a daemon configured for any number of clients:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use iceoryx2::prelude::*;
//! use sdm_proto::prelude::*;
//!
//! let mut config = Config::default();
//! config.global.prefix = FileName::new(format!("sdm_doc_qos_{}_", std::process::id()).as_bytes())?;
//! let node = NodeBuilder::new().config(&config).create::<ipc::Service>()?;
//! let names = MemoryServices::new("arm")?;
//! let limits = qos::Limits::default();
//! // The daemon's side: every setting, for its limits.
//! let wake = qos::wake_with(node.service_builder(&names.rpc.rpc_wake).event(), limits).create()?;
//! let rpc = qos::rpc_with(
//!     node.service_builder(&names.rpc.rpc).request_response::<Request, Response>(),
//!     limits,
//! )
//! .create()?;
//! // A client's side: what it relies on, whatever the limits.
//! let opened = qos::rpc(node.service_builder(&names.rpc.rpc).request_response::<Request, Response>())
//!     .open()?;
//! assert_eq!(opened.static_config().max_clients(), limits.clients);
//! let stream = qos::stream_with(
//!     node.service_builder(&names.stream).publish_subscribe::<StreamSample>(),
//!     limits,
//! )
//! .create()?;
//! # drop((opened, rpc, wake, stream, node));
//! # // Remove the private domain's node counter from /dev/shm (all its nodes are gone).
//! # let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) };
//! # Ok(())
//! # }
//! ```

use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::event_id::EventId;
use iceoryx2::service::Service;
use iceoryx2::service::builder::{event, publish_subscribe, request_response};

use crate::messages::{Request, Response, StreamSample};

// ---------------------------------------------------------------- request-response (rpc)

/// Client ports per rpc service when the daemon is not told otherwise (`sdmd --max-clients`):
/// every process of a lab's arm (controllers, loggers, monitors, GUIs, scripts) with room to
/// spare. Every `sdm_client::Client` holds one port on its memory's service and one on
/// `sdm/control`; `sdmctl` holds one for a moment.
pub const DEFAULT_MAX_CLIENTS: usize = 128;

/// The most client ports a daemon admits per service. Each slot costs shared memory that
/// iceoryx2 reserves when the service is created, whether a client uses it or not:
/// [`SHM_BYTES_PER_CLIENT`] per memory and as much again for `sdm/control`.
pub const MAX_CLIENTS: usize = 4096;

/// Shared memory reserved per client slot and rpc service: the daemon's server preallocates
/// the responses every client may have pending. Measured with iceoryx2 0.10 on x86-64: the
/// server's data segment is 16.4 MB at 128 slots and 128 MiB at 1024. It is address space
/// in `/dev/shm` (tmpfs): pages are backed by memory only once a response used them, so an
/// idle daemon at 128 slots has a resident set of about 15 MB.
pub const SHM_BYTES_PER_CLIENT: usize = 128 * 1024;

/// Server ports per rpc service: exactly one, the daemon. iceoryx2 delivers a request to
/// every server, so a second server would break "exactly one response per request"; with 1 a
/// second daemon on the same domain fails to create its server instead.
pub const RPC_MAX_SERVERS: usize = 1;

/// Requests one client may have in flight. A blocking client uses 1; a few more allow
/// pipelining. A client that tries more gets `RequestSendError::ExceedsMaxActiveRequests`
/// locally, so the daemon's request buffer (sized from this value) never overflows.
pub const RPC_MAX_ACTIVE_REQUESTS_PER_CLIENT: usize = 4;

/// Responses buffered per pending request. The daemon sends exactly one; 2 leaves slack.
pub const RPC_RESPONSE_BUFFER: usize = 2;

/// Request buffer overflow (iceoryx2 default `true`). Unreachable in practice: the buffer
/// holds `RPC_MAX_ACTIVE_REQUESTS_PER_CLIENT` requests and a client cannot send more.
pub const RPC_SAFE_OVERFLOW_REQUESTS: bool = true;

/// Response buffer overflow: `true`, so that a client that stopped reading can never block
/// the daemon's `send`.
pub const RPC_SAFE_OVERFLOW_RESPONSES: bool = true;

/// Fire-and-forget requests: `true`. A request whose client dropped its pending response
/// (timed out) is still delivered and executed — an [`Op::Write`](crate::Op::Write) happens
/// even though its acknowledgement is not read.
pub const RPC_FIRE_AND_FORGET: bool = true;

// ---------------------------------------------------------------- publish-subscribe (stream)

/// Subscribers per stream service: the daemon, plus one spare (a monitor, or a restarting
/// daemon while the dead one is cleaned up).
pub const STREAM_MAX_SUBSCRIBERS: usize = 2;

/// Samples buffered per publisher→subscriber connection (iceoryx2 default: 2): 25 s of a
/// 10 Hz stream, 0.25 s at 1 kHz, so that a busy daemon (a snapshot, a slow disk) loses
/// nothing. The subscriber should use the full size (`subscriber_builder().buffer_size(..)`
/// defaults to it).
pub const STREAM_BUFFER: usize = 256;

/// Samples the daemon may hold (borrow) at once.
pub const STREAM_MAX_BORROWED: usize = 2;

/// History for late subscribers: none (a sample is applied once, by the daemon that saw it).
pub const STREAM_HISTORY: usize = 0;

/// Stream overflow: `false`. When a subscriber's buffer is full the sample is not delivered
/// rather than silently replacing the oldest one; with [`STREAM_PUBLISHER_BACKPRESSURE`] the
/// publisher sees it (`send` returns 0 recipients) and the daemon sees the hole in
/// `stream_seq`.
pub const STREAM_SAFE_OVERFLOW: bool = false;

/// What a publisher does when the daemon's buffer is full: discard the sample, never block
/// the controller's loop. A port setting (`publisher_builder().backpressure_strategy(..)`),
/// not checked by iceoryx2, but part of the contract.
pub const STREAM_PUBLISHER_BACKPRESSURE: BackpressureStrategy = BackpressureStrategy::DiscardData;

// ---------------------------------------------------------------- limits

/// How many clients a daemon's services admit: the one setting from which every limit in
/// this module follows. Only the creator (the daemon) uses it; clients require none of it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Client ports per rpc service (each memory's and `sdm/control`), and publishers per
    /// stream service (every client may stream; each publisher preallocates about
    /// `STREAM_BUFFER × STREAM_MAX_SUBSCRIBERS` samples of 152 B in its own process's shared
    /// memory): 1..=[`MAX_CLIENTS`].
    pub clients: usize,
}

impl Limits {
    /// [`DEFAULT_MAX_CLIENTS`] clients.
    pub const DEFAULT: Limits = Limits {
        clients: DEFAULT_MAX_CLIENTS,
    };

    /// Limits for `clients` client ports, or `None` outside 1..=[`MAX_CLIENTS`].
    pub const fn new(clients: usize) -> Option<Limits> {
        if clients == 0 || clients > MAX_CLIENTS {
            None
        } else {
            Some(Limits { clients })
        }
    }

    /// Nodes (≈ processes; every `Client` has its own) per rpc service: one per client, the
    /// daemon, and spares for a restarting daemon and tools.
    pub const fn rpc_nodes(self) -> usize {
        self.clients + 4
    }

    /// Nodes per stream service: one per publisher, the subscribers, spares.
    pub const fn stream_nodes(self) -> usize {
        self.clients + STREAM_MAX_SUBSCRIBERS + 2
    }

    /// Listeners and notifiers per wake service: one per client (its listener on
    /// `reply_wake`, its notifier on `rpc_wake` / `stream_wake`), the daemon, a spare.
    pub const fn wake_ports(self) -> usize {
        self.clients + 2
    }

    /// Nodes per wake service: a client's node opens its memory's three wake services and
    /// may stream from another node of its process.
    pub const fn wake_nodes(self) -> usize {
        self.rpc_nodes() + self.clients
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}

// ---------------------------------------------------------------- events (wake-ups)

/// Event ids on the wake services. A listener should treat any event as "look at your port"
/// and drain it (`try_wait`); the ids only say why.
pub mod wake_id {
    /// On `rpc_wake`: a client sent a request.
    pub const REQUEST: usize = 1;
    /// On `reply_wake`: the daemon sent the response the listener's client waits for.
    pub const RESPONSE: usize = 2;
    /// On `stream_wake`: a publisher sent a sample.
    pub const SAMPLE: usize = 3;
    /// On `reply_wake`: the daemon is stopping (sent to every listener).
    pub const SHUTDOWN: usize = 4;
    /// Sent by iceoryx2 itself when a notifier is created (e.g. the daemon started: clients
    /// waiting on `reply_wake` wake up and may resend).
    pub const PEER_CREATED: usize = 5;
    /// Sent by iceoryx2 itself when a notifier is dropped (a peer left cleanly).
    pub const PEER_DROPPED: usize = 6;
    /// Sent by iceoryx2 itself when a dead peer's resources are cleaned up (a crashed client
    /// or daemon).
    pub const PEER_DIED: usize = 7;
    /// The largest event id (`event_id_max_value`).
    pub const MAX: usize = 7;
}

// ---------------------------------------------------------------- builders

/// The request-response builder type for sdm's payloads.
pub type RpcBuilder<S> = request_response::Builder<Request, (), Response, (), S>;

/// The publish-subscribe builder type for the stream.
pub type StreamBuilder<S> = publish_subscribe::Builder<StreamSample, (), S>;

/// The daemon's rpc settings for `limits`: every `RPC_*` setting and the [`Limits`], set explicitly, for a
/// memory's rpc service or for control.
pub fn rpc_with<S: Service>(builder: RpcBuilder<S>, limits: Limits) -> RpcBuilder<S> {
    rpc(builder)
        .max_clients(limits.clients)
        .max_nodes(limits.rpc_nodes())
}

/// What a client requires of an rpc service it opens: one server, its buffers and the
/// overflow behaviours. Not the client or node limits: those are the daemon's to choose, and
/// a client that finds every slot taken is told so when it creates its port.
pub fn rpc<S: Service>(builder: RpcBuilder<S>) -> RpcBuilder<S> {
    builder
        .max_servers(RPC_MAX_SERVERS)
        .max_active_requests_per_client(RPC_MAX_ACTIVE_REQUESTS_PER_CLIENT)
        .max_response_buffer_size(RPC_RESPONSE_BUFFER)
        .enable_safe_overflow_for_requests(RPC_SAFE_OVERFLOW_REQUESTS)
        .enable_safe_overflow_for_responses(RPC_SAFE_OVERFLOW_RESPONSES)
        .enable_fire_and_forget_requests(RPC_FIRE_AND_FORGET)
}

/// The daemon's stream settings for `limits`: every `STREAM_*` service setting and
/// the [`Limits`].
pub fn stream_with<S: Service>(builder: StreamBuilder<S>, limits: Limits) -> StreamBuilder<S> {
    stream(builder)
        .max_publishers(limits.clients)
        .max_subscribers(STREAM_MAX_SUBSCRIBERS)
        .max_nodes(limits.stream_nodes())
}

/// What a publisher requires of a stream service it opens: the buffers, no history and the
/// overflow behaviour; not the publisher or node limits.
pub fn stream<S: Service>(builder: StreamBuilder<S>) -> StreamBuilder<S> {
    builder
        .subscriber_max_buffer_size(STREAM_BUFFER)
        .subscriber_max_borrowed_samples(STREAM_MAX_BORROWED)
        .history_size(STREAM_HISTORY)
        .enable_safe_overflow(STREAM_SAFE_OVERFLOW)
}

/// The daemon's wake-event settings for `limits` (the [`Limits`] and [`wake_id`]);
/// used for all six kinds of wake service.
pub fn wake_with<S: Service>(builder: event::Builder<S>, limits: Limits) -> event::Builder<S> {
    wake(builder)
        .max_listeners(limits.wake_ports())
        .max_notifiers(limits.wake_ports())
        .max_nodes(limits.wake_nodes())
}

/// What a client requires of a wake service it opens: the event ids and no deadline; not the
/// port or node limits.
pub fn wake<S: Service>(builder: event::Builder<S>) -> event::Builder<S> {
    builder
        .event_id_max_value(wake_id::MAX)
        .disable_deadline()
        .notifier_created_event(EventId::new(wake_id::PEER_CREATED))
        .notifier_dropped_event(EventId::new(wake_id::PEER_DROPPED))
        .notifier_dead_event(EventId::new(wake_id::PEER_DIED))
}
