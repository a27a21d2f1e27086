//! # sdm-client — embed an sdm memory in a robot controller
//!
//! A typed, blocking client of the `sdmd` daemon over iceoryx2 shared memory, and the
//! operator's CLI `sdmctl`. A controller streams its arm states while a task is demonstrated,
//! then asks, many times a second, where the arm goes next. No iceoryx2 type appears in this
//! API; the wire contract is [`sdm_proto`].
//!
//! ```
//! use std::time::Duration;
//! use sdm_client::{Client, ConnectError, State};
//!
//! let connected = Client::builder()
//!     .domain("docs")
//!     .memory("arm")
//!     .timeout(Duration::from_secs(2))
//!     .connect();
//! let mut client = match connected {
//!     Ok(client) => client,
//!     // Run `sdmd --domain docs --data-dir /tmp/sdm-docs` and this example does the rest.
//!     Err(ConnectError::NoDaemon { domain }) => {
//!         println!("no sdmd on domain {domain}");
//!         return Ok(());
//!     }
//!     Err(e) => return Err(e.into()),
//! };
//!
//! // Teach: stream a demonstration (no round trip per sample) …
//! for i in 0..100u32 {
//!     let t = f64::from(i);
//!     let joints = [t, 45.0, 90.0, 0.0, 45.0, 0.0];
//!     client.stream(&State::new(1, i, joints, [0.0, -0.6, 0.2, 180.0, 0.0, 90.0]))?;
//! }
//! // … and make sure every sample is applied and durable.
//! client.flush()?;
//!
//! // Follow: ask the memory where to go from here.
//! let next = client.predict(&[10.0, 45.0, 90.0, 0.0, 45.0, 0.0])?;
//! if let Some(state) = next.state {
//!     println!("go to {:?} (sample {} of sequence {})", state.joints, state.index, state.seq_id);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Every call blocks until the daemon answers or the timeout passes. When the daemon restarts
//! while a request is in flight, the request is sent again to the new daemon within the same
//! timeout, so a controller carries on across a restart. A [`Client`] is `Send`: build it in
//! `main` and move it into the control thread. It is not `Sync` (every call takes
//! `&mut self`); give each thread its own.

mod control;
mod error;
#[cfg(feature = "zenoh")]
mod remote;
mod rpc;
mod types;

pub use control::Control;
pub use error::{ConnectError, RequestError, StreamError};
pub use sdm_proto::{ErrorCode, MEAN_DISTANCE_EXACT_LIMIT};
pub use types::{
    DaemonInfo, Fallback, Jump, JumpPolicy, MeanDistance, MemorySettings, MemoryState, Mode, Poll,
    PredictOptions, Prediction, ReadRule, Reallocation, ReplicaStats, State, Stats, Storage,
    StreamReport,
};

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniqueSubscriberId;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::prelude::ipc_threadsafe;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as StreamFactory;
use sdm_proto::prelude::*;

use control::Link;
use rpc::{Rpc, RpcClient, node};

/// The domain used when none is given (the daemon's default too).
pub const DEFAULT_DOMAIN: &str = "sdm";
/// The memory used when none is given (the daemon's default memory).
pub const DEFAULT_MEMORY: &str = "arm";
/// How long a call waits for the daemon by default.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(5);

/// Options of a [`Client`]; [`ClientBuilder::connect`] makes one.
#[derive(Debug, Clone)]
#[must_use]
pub struct ClientBuilder {
    domain: String,
    memory: String,
    timeout: Duration,
    poll: Poll,
    wait: Duration,
    /// Zenoh endpoints of the daemon; empty: shared memory.
    #[cfg(feature = "zenoh")]
    zenoh: Vec<String>,
}

impl Default for ClientBuilder {
    fn default() -> Self {
        Self {
            domain: DEFAULT_DOMAIN.to_owned(),
            memory: DEFAULT_MEMORY.to_owned(),
            timeout: DEFAULT_TIMEOUT,
            poll: Poll::Blocking,
            wait: Duration::ZERO,
            #[cfg(feature = "zenoh")]
            zenoh: Vec::new(),
        }
    }
}

impl ClientBuilder {
    /// The daemon's domain (its `--domain`).
    pub fn domain(mut self, domain: impl Into<String>) -> Self {
        self.domain = domain.into();
        self
    }
    /// The memory to use.
    pub fn memory(mut self, memory: impl Into<String>) -> Self {
        self.memory = memory.into();
        self
    }
    /// How long each call waits for its answer (including a daemon restart in between).
    pub fn timeout(mut self, timeout: Duration) -> Self {
        self.timeout = timeout;
        self
    }
    /// Sleep until the answer arrives (default) or busy-poll for the lowest latency.
    pub fn poll(mut self, poll: Poll) -> Self {
        self.poll = poll;
        self
    }

    /// Reach the daemon over Zenoh at `endpoint` (its `--zenoh-listen`, e.g.
    /// `tcp/192.0.2.7:7447`; repeatable) instead of shared memory. Every call behaves as
    /// over shared memory: the same requests and answers, errors, timeout and flush
    /// semantics. [`poll`](Self::poll) does not apply.
    #[cfg(feature = "zenoh")]
    pub fn zenoh_connect(mut self, endpoint: impl Into<String>) -> Self {
        self.zenoh.push(endpoint.into());
        self
    }

    /// Let [`connect`](Self::connect) wait up to `wait` for a daemon that is not running yet
    /// (or does not serve the memory yet), like rclcpp's `wait_for_service`: a controller
    /// started before the daemon connects once it is up. Default: no waiting.
    pub fn wait_for_daemon(mut self, wait: Duration) -> Self {
        self.wait = wait;
        self
    }

    /// Connects: checks that the daemon runs, speaks this contract version and serves the
    /// memory, then opens the memory's services. Waits for the daemon as set by
    /// [`wait_for_daemon`](Self::wait_for_daemon).
    pub fn connect(self) -> Result<Client, ConnectError> {
        let deadline = Instant::now() + self.wait;
        loop {
            match self.clone().connect_once() {
                Err(
                    ConnectError::NoDaemon { .. }
                    | ConnectError::DaemonNotRunning
                    | ConnectError::UnknownMemory { .. },
                ) if Instant::now() < deadline => {
                    // Never past the deadline: wait_for_daemon(1 ms) returns after one try.
                    let left = deadline.saturating_duration_since(Instant::now());
                    std::thread::sleep(left.min(Duration::from_millis(20)));
                }
                result => return result,
            }
        }
    }

    fn connect_once(self) -> Result<Client, ConnectError> {
        let memory = WireName::new(&self.memory).map_err(|e| ConnectError::InvalidName {
            name: self.memory.clone(),
            reason: e.to_string(),
        })?;
        let mut control = self.control()?;
        let hello = control.hello(Some(&self.memory))?;
        let services =
            MemoryServices::new(&self.memory).map_err(|e| ConnectError::InvalidName {
                name: self.memory.clone(),
                reason: e.to_string(),
            })?;
        let rpc = match control.link() {
            Link::Shm(node) => Rpc::Shm(RpcClient::open(node, &services.rpc, self.poll)?),
            #[cfg(feature = "zenoh")]
            Link::Zenoh(remote) => Rpc::Zenoh(remote.memory(&self.memory)),
        };
        Ok(Client {
            memory,
            name: self.memory,
            rpc,
            stream: None,
            services,
            timeout: self.timeout,
            settings: hello.1,
            daemon: hello.0,
            control,
            history: VecDeque::new(),
        })
    }
}

impl ClientBuilder {
    fn control(&self) -> Result<Control, ConnectError> {
        #[cfg(feature = "zenoh")]
        if !self.zenoh.is_empty() {
            return Control::with_zenoh(&self.zenoh, &self.domain, self.timeout);
        }
        let node = node(&self.domain)?;
        Control::with_node(node, &self.domain, self.timeout, self.poll)
    }
}

/// Samples a client keeps for re-sending until a flush confirms them.
pub const UNCONFIRMED_LIMIT: usize = 1 << 16;

/// The publisher of a client's stream, created on the first [`Client::stream`].
struct Stream {
    ports: Option<StreamPorts>,
    id: u64,
    /// Sequence number of the next sample.
    next: u64,
    /// Samples since the last successful flush, oldest first: what a daemon restart may have
    /// taken, sent again (flagged as resent) to the daemon that comes back.
    unconfirmed: VecDeque<StreamSample>,
    /// The stream's publisher over Zenoh, created on the first sample.
    #[cfg(feature = "zenoh")]
    remote: Option<remote::RemoteStream>,
}

struct StreamPorts {
    factory: StreamFactory<ipc_threadsafe::Service, StreamSample, ()>,
    publisher: Publisher<ipc_threadsafe::Service, StreamSample, ()>,
    wake: Notifier<ipc_threadsafe::Service>,
    /// The daemon subscribers the stream delivered to last: when they change, the daemon
    /// restarted and what it had not confirmed is sent again before anything new.
    subscribers: Vec<UniqueSubscriberId>,
}

impl StreamPorts {
    fn current_subscribers(&self) -> Vec<UniqueSubscriberId> {
        let mut ids = Vec::with_capacity(2);
        self.factory.dynamic_config().list_subscribers(|d| {
            ids.push(d.subscriber_id);
            CallbackProgression::Continue
        });
        ids
    }
}

/// A connection to one memory of a running `sdmd`. See the [crate docs](crate).
pub struct Client {
    memory: WireName,
    name: String,
    control: Control,
    rpc: Rpc,
    stream: Option<Stream>,
    services: MemoryServices,
    timeout: Duration,
    settings: MemorySettings,
    daemon: DaemonInfo,
    /// The joints of the last queries of [`Client::predict_next`], most recent first.
    history: VecDeque<[f64; 6]>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("memory", &self.name)
            .field("timeout", &self.timeout)
            .finish_non_exhaustive()
    }
}

impl Client {
    /// Options, starting from domain `sdm`, memory `arm`, a 5 s timeout, blocking waits.
    pub fn builder() -> ClientBuilder {
        ClientBuilder::default()
    }

    /// The memory's name.
    pub fn memory(&self) -> &str {
        &self.name
    }

    /// The memory's settings, as the daemon reported them when connecting.
    pub fn settings(&self) -> &MemorySettings {
        &self.settings
    }

    /// What the daemon said about itself when connecting.
    pub fn daemon(&self) -> &DaemonInfo {
        &self.daemon
    }

    /// The daemon-wide control connection (status, list and create memories).
    pub fn control(&mut self) -> &mut Control {
        &mut self.control
    }

    /// Sets how long each call waits for its answer from now on.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
        self.control.set_timeout(timeout);
    }

    /// How long each call waits for its answer.
    pub fn timeout(&self) -> Duration {
        self.timeout
    }

    /// Streams one state, without waiting for an answer. The daemon pairs it with the
    /// previous state of its sequence and writes the transition. Samples are applied in
    /// order; [`Client::flush`] returns once all are applied and durable, and reports every
    /// sample the daemon refused (NaN, out of range, a sequence open on another stream) or
    /// never received.
    ///
    /// Every sample is kept until a flush confirms it. If the daemon restarts in between,
    /// the client opens the stream again and re-sends what is unconfirmed (flagged, so that
    /// the daemon drops what it had applied already): nothing is lost silently. Flush at
    /// least every [`UNCONFIRMED_LIMIT`] samples.
    pub fn stream(&mut self, state: &State) -> Result<(), StreamError> {
        self.publish(state, 0)
    }

    /// Streams the last state of a sequence: the daemon forgets the sequence afterwards, so
    /// a new demonstration with the same `seq_id` starts a new pairing.
    pub fn stream_last(&mut self, state: &State) -> Result<(), StreamError> {
        self.publish(state, STREAM_FLAG_END_OF_SEQUENCE)
    }

    fn publish(&mut self, state: &State, flags: u32) -> Result<(), StreamError> {
        let wire = state.to_wire();
        let stream = self.stream.get_or_insert_with(|| Stream {
            ports: None,
            id: rpc::random_stream_id(),
            next: 0,
            unconfirmed: VecDeque::new(),
            #[cfg(feature = "zenoh")]
            remote: None,
        });
        if stream.unconfirmed.len() >= UNCONFIRMED_LIMIT {
            return Err(StreamError::Backlog {
                limit: UNCONFIRMED_LIMIT,
            });
        }
        let mut sample = StreamSample::new(stream.id, stream.next, wire);
        sample.flags = flags;
        // The number is used even if the sample is not delivered, so that the daemon sees
        // the hole instead of a silently shorter demonstration.
        stream.next += 1;
        stream.unconfirmed.push_back(sample);
        let deadline = Instant::now() + self.timeout;
        deliver(&self.control, &self.services, stream, sample, deadline)
    }

    /// A sequence id no other demonstration of this memory uses (nor was handed out
    /// before by this daemon), for [`State::seq_id`].
    pub fn new_sequence(&mut self) -> Result<u32, RequestError> {
        let r = self.call(Request::new_sequence(0, self.memory))?;
        Ok(r.seq_id)
    }
    /// Writes one state and waits until the daemon has applied it and made it durable.
    pub fn write(&mut self, state: &State) -> Result<(), RequestError> {
        let wire = state.to_wire();
        self.call(Request::write(0, self.memory, wire)).map(drop)
    }

    /// Predicts the next state from the arm's current joints (degrees), with the memory's
    /// default options.
    pub fn predict(&mut self, joints: &[f64]) -> Result<Prediction, RequestError> {
        self.predict_with(joints, PredictOptions::default())
    }

    /// Predicts the next state with explicit options.
    pub fn predict_with(
        &mut self,
        joints: &[f64],
        options: PredictOptions,
    ) -> Result<Prediction, RequestError> {
        let query = types::query(joints)?;
        let flags = types::predict_flags(options);
        let started = Instant::now();
        let response = self.call(Request::predict(0, self.memory, query).with_flags(flags))?;
        Ok(Prediction::from_wire(
            &response.prediction,
            started.elapsed(),
        ))
    }

    /// The memory's statistics.
    pub fn stats(&mut self) -> Result<Stats, RequestError> {
        let r = self.call(Request::stats(0, self.memory))?;
        Ok(Stats::from_wire(&r.stats))
    }

    /// Writes a snapshot of the memory now; returns the statistics after it.
    pub fn snapshot(&mut self) -> Result<Stats, RequestError> {
        let r = self.call(Request::snapshot(0, self.memory))?;
        Ok(Stats::from_wire(&r.stats))
    }

    /// Predicts the next state from the current joints and the joints of earlier states
    /// (`earlier[0]` one step back), for a k-fold memory: fold j is addressed by the state
    /// j − 1 steps back. At most 7 earlier states are sent; a memory with k folds uses k − 1.
    pub fn predict_with_history(
        &mut self,
        joints: &[f64],
        earlier: &[[f64; 6]],
        options: PredictOptions,
    ) -> Result<Prediction, RequestError> {
        let query = types::query(joints)?;
        let earlier: Vec<&[f64]> = earlier.iter().map(|h| &h[..]).collect();
        let request = Request::predict(0, self.memory, query)
            .with_flags(types::predict_flags(options))
            .with_history(&earlier);
        let started = Instant::now();
        let response = self.call(request)?;
        Ok(Prediction::from_wire(
            &response.prediction,
            started.elapsed(),
        ))
    }

    /// Closed loop on a k-fold memory: predicts from `joints` with the history this client
    /// keeps (the queries of its previous `predict_next` calls), then remembers `joints` as
    /// the newest history entry. Feed each answer's joints back as the next query. A memory
    /// of one fold needs no history, and this is then [`Client::predict`].
    pub fn predict_next(&mut self, joints: &[f64]) -> Result<Prediction, RequestError> {
        let depth = self.history_depth();
        let earlier: Vec<[f64; 6]> = self.history.iter().take(depth).copied().collect();
        let p = self.predict_with_history(joints, &earlier, PredictOptions::default())?;
        if depth > 0
            && let Ok(j) = <[f64; 6]>::try_from(joints)
        {
            self.history.push_front(j);
            self.history.truncate(depth);
        }
        Ok(p)
    }

    /// Forgets the history of [`Client::predict_next`] (start a new closed loop).
    pub fn reset_history(&mut self) {
        self.history.clear();
    }

    /// Starts the history of [`Client::predict_next`] from known earlier states (most recent
    /// first), e.g. the last samples before the arm was handed to the memory.
    pub fn seed_history(&mut self, earlier: &[[f64; 6]]) {
        self.history = earlier.iter().copied().take(self.history_depth()).collect();
    }

    /// How many earlier states the memory's folds use.
    fn history_depth(&self) -> usize {
        let folds = self.settings.folds.unwrap_or(1).clamp(1, 8);
        (folds as usize - 1).min(MAX_HISTORY)
    }

    /// Returns once everything this client streamed so far is applied and durable. A sample
    /// that never arrived or that the daemon refused is reported as
    /// [`RequestError::Stream`] (each once). Across a daemon restart, samples the new daemon
    /// did not see are sent again first.
    pub fn flush(&mut self) -> Result<Stats, RequestError> {
        let r = self.barrier(Request::flush(0, self.memory, 0, 0))?;
        Ok(Stats::from_wire(&r.stats))
    }

    /// Ends a sequence after every sample this client streamed so far: the next state of
    /// `seq_id` starts a new demonstration. Reports lost or refused samples like
    /// [`Client::flush`].
    pub fn end_sequence(&mut self, seq_id: u32) -> Result<(), RequestError> {
        let request = Request::end_sequence(0, self.memory, seq_id);
        if self.stream.as_ref().is_some_and(|s| s.next > 0) {
            self.barrier(request).map(drop)
        } else {
            self.call(request).map(drop)
        }
    }

    /// A barrier request for this client's stream: confirms the unconfirmed samples, or
    /// first sends again those a restarted daemon never received.
    fn barrier(&mut self, request: Request) -> Result<Response, RequestError> {
        let deadline = Instant::now() + self.timeout;
        for _ in 0..3 {
            let Some(stream) = self.stream.as_ref() else {
                return self.call(request);
            };
            let last = stream.next.saturating_sub(1);
            let first_unconfirmed = stream.unconfirmed.front().map(|x| x.stream_seq);
            let result = self.call(request.with_stream(stream.id, last));
            let report = match &result {
                Ok(r) => Some(r.report),
                Err(_) => None,
            };
            // A daemon that came up after the samples were sent saw the stream only from
            // `first_seq` on: the ones before went to its predecessor. Send them again.
            if let (Some(rep), Some(first)) = (report, first_unconfirmed)
                && rep.first_seq > first
                && Instant::now() < deadline
            {
                tracing::info!(
                    missed = rep.first_seq - first,
                    "the daemon restarted under the stream; sending its unconfirmed samples again"
                );
                if let Some(stream) = self.stream.as_mut() {
                    resend(&self.control, &self.services, stream, deadline)
                        .map_err(|e| RequestError::Protocol(e.to_string()))?;
                }
                continue;
            }
            if result.is_ok()
                && let Some(stream) = self.stream.as_mut()
            {
                stream.unconfirmed.retain(|x| x.stream_seq > last);
            }
            return result;
        }
        Err(RequestError::Timeout(self.timeout))
    }

    fn call(&mut self, request: Request) -> Result<Response, RequestError> {
        self.rpc.call(request, self.timeout)
    }
}

/// Hands one sample to the daemon, waiting (up to `deadline`) while its buffer is full or no
/// daemon is there. When the daemon's subscriber changed since the last sample — it
/// restarted, and may have taken unapplied samples with it — every unconfirmed sample, this
/// one last, is sent again flagged as resent: the daemon drops those it had applied. A full
/// buffer alone only waits: re-sending on it would repeat the whole backlog for nothing.
fn deliver(
    control: &Control,
    services: &MemoryServices,
    stream: &mut Stream,
    sample: StreamSample,
    deadline: Instant,
) -> Result<(), StreamError> {
    #[cfg(feature = "zenoh")]
    if let Link::Zenoh(r) = control.link() {
        // Zenoh delivers in order and blocks rather than drops (congestion control
        // `Block`); a daemon that restarted in between says so at the next barrier, which
        // then re-sends (see `Client::barrier`).
        let _ = deadline;
        return remote_stream(r, services, &mut stream.remote)?.send(&sample);
    }
    loop {
        if stream.ports.is_none() {
            stream.ports = Some(open_stream(control, services)?);
        }
        let Some(ports) = stream.ports.as_mut() else {
            continue;
        };
        let now = ports.current_subscribers();
        let restarted = !ports.subscribers.is_empty() && now != ports.subscribers;
        ports.subscribers = now;
        if restarted {
            return resend(control, services, stream, deadline);
        }
        if send(ports, sample)? > 0 {
            return Ok(());
        }
        // Connects the subscriber of a daemon that started since the last send.
        if let Err(e) = ports.publisher.update_connections() {
            tracing::debug!(error = ?e, "connecting the publisher failed");
        }
        let now = Instant::now();
        if now >= deadline {
            return Err(StreamError::NotDelivered {
                stream_seq: sample.stream_seq,
            });
        }
        std::thread::sleep((deadline - now).min(Duration::from_micros(200)));
    }
}

/// Sends one sample and wakes the daemon; returns how many subscribers took it.
fn send(ports: &StreamPorts, sample: StreamSample) -> Result<usize, StreamError> {
    let delivered = ports
        .publisher
        .send_copy(sample)
        .map_err(|e| StreamError::Ipc(format!("{e:?}")))?;
    if let Err(e) = ports.wake.notify() {
        tracing::debug!(error = ?e, "waking the daemon failed");
    }
    Ok(delivered)
}

/// Sends every unconfirmed sample again, flagged as resent, waiting (up to `deadline`) for
/// a daemon to take each.
fn resend(
    control: &Control,
    services: &MemoryServices,
    stream: &mut Stream,
    deadline: Instant,
) -> Result<(), StreamError> {
    #[cfg(feature = "zenoh")]
    if let Link::Zenoh(r) = control.link() {
        let publisher = remote_stream(r, services, &mut stream.remote)?;
        for s in &stream.unconfirmed {
            let mut again = *s;
            again.flags |= STREAM_FLAG_RESENT;
            publisher.send(&again)?;
        }
        return Ok(());
    }
    let ports = match stream.ports.take() {
        Some(p) => p,
        None => open_stream(control, services)?,
    };
    let result = resend_on(&ports, &stream.unconfirmed, deadline);
    let mut ports = ports;
    ports.subscribers = ports.current_subscribers();
    stream.ports = Some(ports);
    result
}

fn resend_on(
    ports: &StreamPorts,
    unconfirmed: &VecDeque<StreamSample>,
    deadline: Instant,
) -> Result<(), StreamError> {
    for s in unconfirmed {
        let mut again = *s;
        again.flags |= STREAM_FLAG_RESENT;
        loop {
            // Connects the subscriber of a daemon that started since the last send.
            if let Err(e) = ports.publisher.update_connections() {
                tracing::debug!(error = ?e, "connecting the publisher failed");
            }
            if send(ports, again)? > 0 {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(StreamError::NotDelivered {
                    stream_seq: again.stream_seq,
                });
            }
            std::thread::sleep((deadline - now).min(Duration::from_micros(200)));
        }
    }
    Ok(())
}

/// A [`Client`] can move to the thread that runs the control loop.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<Client>();
    assert_send::<Control>();
};

/// The stream's Zenoh publisher, declared on first use.
#[cfg(feature = "zenoh")]
fn remote_stream<'a>(
    remote: &remote::Remote,
    services: &MemoryServices,
    slot: &'a mut Option<remote::RemoteStream>,
) -> Result<&'a remote::RemoteStream, StreamError> {
    if slot.is_none() {
        let name = services
            .memory
            .as_str()
            .map_err(|e| StreamError::Ipc(e.to_string()))?;
        *slot = Some(remote.stream(name)?);
    }
    slot.as_ref()
        .ok_or_else(|| StreamError::Ipc("zenoh publisher".into()))
}

fn open_stream(control: &Control, services: &MemoryServices) -> Result<StreamPorts, StreamError> {
    // A single arm without the `zenoh` feature.
    #[allow(clippy::infallible_destructuring_match)]
    let node = match control.link() {
        Link::Shm(node) => node,
        #[cfg(feature = "zenoh")]
        Link::Zenoh(_) => {
            return Err(StreamError::Ipc(
                "no shared-memory stream over zenoh".into(),
            ));
        }
    };
    let factory = qos::stream(
        node.service_builder(&services.stream)
            .publish_subscribe::<StreamSample>(),
    )
    .open_or_create()
    .map_err(|e| StreamError::Ipc(format!("{}: {e:?}", services.stream.as_str())))?;
    let publisher = factory
        .publisher_builder()
        .backpressure_strategy(qos::STREAM_PUBLISHER_BACKPRESSURE)
        .create()
        .map_err(|e| StreamError::Ipc(format!("publisher: {e:?}")))?;
    if let Err(e) = publisher.update_connections() {
        tracing::debug!(error = ?e, "connecting the publisher failed");
    }
    let wake = qos::wake(node.service_builder(&services.stream_wake).event())
        .open_or_create()
        .map_err(|e| StreamError::Ipc(format!("{}: {e:?}", services.stream_wake.as_str())))?
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::SAMPLE))
        .create()
        .map_err(|e| StreamError::Ipc(format!("stream notifier: {e:?}")))?;
    let mut ports = StreamPorts {
        factory,
        publisher,
        wake,
        subscribers: Vec::new(),
    };
    ports.subscribers = ports.current_subscribers();
    Ok(ports)
}
