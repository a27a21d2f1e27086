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
mod stream;
mod types;

pub use control::Control;
pub use error::{ConnectError, RequestError, StreamError};
pub use rpc::SPIN_FIRST;
pub use sdm_proto::{DaemonState, ErrorCode, MEAN_DISTANCE_EXACT_LIMIT};
pub use stream::{DEFAULT_STREAM_WAIT, UNCONFIRMED_LIMIT};
pub use types::{
    DaemonInfo, Effective, EffectiveSettings, Fallback, Jump, JumpPolicy, MeanDistance,
    MemorySettings, MemoryState, Mode, Poll, PredictOptions, Prediction, ReadRule, Reallocation,
    ReplicaStats, SettingSource, State, Stats, Storage, StreamQueue, StreamReport, TakeScale,
};

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use sdm_proto::prelude::*;

use control::Link;
use rpc::{Rpc, RpcClient, node};
use stream::Stream;

/// Asked every few milliseconds while a call waits for the daemon; `true` gives the call up
/// with [`RequestError::Interrupted`]. A Python binding checks for Ctrl-C here.
pub type InterruptCheck = std::sync::Arc<dyn Fn() -> bool + Send + Sync>;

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
    stream_wait: Duration,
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
            stream_wait: DEFAULT_STREAM_WAIT,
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
    /// The longest [`Client::stream`] waits for a daemon to take a sample before it leaves
    /// it queued (default [`DEFAULT_STREAM_WAIT`], 1 ms): while no daemon serves the memory
    /// (stopped, restarting, paused) or its buffer is full, a control loop goes on and the
    /// samples go out in order once one takes them.
    pub fn stream_wait(mut self, wait: Duration) -> Self {
        self.stream_wait = wait;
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
        let start = Instant::now();
        let mut control = self.control()?;
        let hello = control.hello(Some(&self.memory), start)?;
        let services =
            MemoryServices::new(&self.memory).map_err(|e| ConnectError::InvalidName {
                name: self.memory.clone(),
                reason: e.to_string(),
            })?;
        let link = control.link_for_client(&self.domain)?;
        let rpc = match &link {
            Link::Shm(node) => Rpc::Shm(RpcClient::open(node, &services.rpc, self.poll)?),
            #[cfg(feature = "zenoh")]
            Link::Zenoh(remote) => Rpc::Zenoh(remote.memory(&self.memory)),
        };
        Ok(Client {
            memory,
            name: self.memory,
            rpc,
            link,
            stream: None,
            services,
            timeout: self.timeout,
            stream_wait: self.stream_wait,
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

/// A connection to one memory of a running `sdmd`. See the [crate docs](crate).
pub struct Client {
    memory: WireName,
    name: String,
    control: Control,
    rpc: Rpc,
    stream: Option<Stream>,
    /// What `rpc` and `stream` were made from, apart from `control`'s (see the `Send` below).
    link: Link,
    services: MemoryServices,
    timeout: Duration,
    stream_wait: Duration,
    settings: MemorySettings,
    daemon: DaemonInfo,
    /// The joints of the last queries of [`Client::predict_next`], most recent first.
    history: VecDeque<[f64; MAX_JOINTS]>,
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
    /// sample the daemon refused (NaN, out of range, a sequence open on another stream).
    /// A [`Client::write`] sees every sample streamed before it; a prediction may not yet
    /// (flush first to read what was just streamed).
    ///
    /// Never blocks for longer than the builder's
    /// [`stream_wait`](ClientBuilder::stream_wait) (1 ms by default): when no daemon takes
    /// the sample in that time (none is running, it restarts, it is paused, its buffer is
    /// full) it stays queued and goes out, in order, with the next call that finds a daemon
    /// — at the latest with the next flush, which says what could not be delivered.
    ///
    /// Every sample is kept until a flush confirms it. If the daemon restarts in between
    /// (an orderly stop, a crash), the client sends what is unconfirmed again, in order and
    /// flagged, so that the daemon drops what it had applied already: each state is applied
    /// exactly once, or the flush names the ones that were not. At most
    /// [`UNCONFIRMED_LIMIT`] samples are held ([`StreamError::Backlog`] beyond): flush
    /// regularly.
    pub fn stream(&mut self, state: &State) -> Result<(), StreamError> {
        self.publish(state, 0)
    }

    /// What the stream holds back: samples no daemon has taken yet, and samples not yet
    /// confirmed by a flush.
    pub fn stream_queue(&self) -> StreamQueue {
        self.stream
            .as_ref()
            .map(Stream::queue)
            .unwrap_or(StreamQueue {
                undelivered: 0,
                unconfirmed: 0,
                limit: UNCONFIRMED_LIMIT,
            })
    }

    /// Installs a check that a waiting call asks every few milliseconds; when it returns
    /// `true` the call gives up with [`RequestError::Interrupted`]. `None` removes it.
    /// It applies to this client's [`control`](Self::control) connection too.
    pub fn set_interrupt_check(&mut self, check: Option<InterruptCheck>) {
        self.control.set_interrupt_check(check.clone());
        self.rpc.set_interrupt_check(check);
    }

    /// Streams the last state of a sequence: the daemon forgets the sequence afterwards, so
    /// a new demonstration with the same `seq_id` starts a new pairing.
    pub fn stream_last(&mut self, state: &State) -> Result<(), StreamError> {
        self.publish(state, STREAM_FLAG_END_OF_SEQUENCE)
    }

    fn publish(&mut self, state: &State, flags: u32) -> Result<(), StreamError> {
        let wire = self.fit(state).to_wire();
        let stream = self.stream.get_or_insert_with(Stream::new);
        stream.push(wire, flags)?;
        let deadline = Instant::now() + self.stream_wait;
        // Not taken within the bound: it stays queued, in order, for the next call.
        stream.pump(&self.link, &self.services, deadline).map(drop)
    }

    /// A sequence id no other demonstration of this memory uses (nor was handed out
    /// before by this daemon), for [`State::seq_id`].
    pub fn new_sequence(&mut self) -> Result<u32, RequestError> {
        let r = self.call(Request::new_sequence(0, self.memory))?;
        Ok(r.seq_id)
    }
    /// Writes one state and waits until the daemon has applied it and made it durable.
    pub fn write(&mut self, state: &State) -> Result<(), RequestError> {
        let wire = self.fit(state).to_wire();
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
        const NO_HISTORY: &[[f64; MAX_JOINTS]] = &[];
        self.predict_with_history(joints, NO_HISTORY, options)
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
    pub fn predict_with_history<J: AsRef<[f64]>>(
        &mut self,
        joints: &[f64],
        earlier: &[J],
        options: PredictOptions,
    ) -> Result<Prediction, RequestError> {
        let query = types::query(self.used_joints(joints))?;
        let mut request =
            Request::predict(0, self.memory, query).with_flags(types::predict_flags(options));
        request.set_history(earlier);
        let (wire, round_trip) = self
            .rpc
            .call_with(&mut request, self.timeout, |r| r.prediction)?;
        Ok(Prediction::from_wire(&wire, round_trip))
    }

    /// Closed loop on a k-fold memory: predicts from `joints` with the history this client
    /// keeps (the queries of its previous `predict_next` calls), then remembers `joints` as
    /// the newest history entry. Feed each answer's joints back as the next query. A memory
    /// of one fold gets the one state before: its read with a gain takes the arm's heading
    /// from it (LAYOUT.md "The arm's heading"), which [`Client::predict`] cannot.
    pub fn predict_next(&mut self, joints: &[f64]) -> Result<Prediction, RequestError> {
        let depth = self.history_depth();
        // On the stack: a closed loop calls this every control period.
        let mut earlier = [[0.0; MAX_JOINTS]; MAX_HISTORY];
        let mut n = 0;
        for (slot, h) in earlier.iter_mut().zip(self.history.iter().take(depth)) {
            *slot = *h;
            n += 1;
        }
        let p = self.predict_with_history(joints, &earlier[..n], PredictOptions::default())?;
        if depth > 0 && joints.len() <= MAX_JOINTS {
            let mut j = [0.0; MAX_JOINTS];
            j[..joints.len()].copy_from_slice(joints);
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
    pub fn seed_history<J: AsRef<[f64]>>(&mut self, earlier: &[J]) {
        self.history = earlier
            .iter()
            .take(self.history_depth())
            .map(|h| {
                let mut j = [0.0; MAX_JOINTS];
                for (slot, v) in j.iter_mut().zip(h.as_ref()) {
                    *slot = *v;
                }
                j
            })
            .collect();
    }

    /// The memory's joint count, as the daemon reported it when connecting.
    pub fn joint_count(&self) -> usize {
        self.settings
            .joints
            .map_or(sdm_proto::DEFAULT_JOINT_COUNT as usize, |n| n as usize)
    }

    /// A state made from all [`MAX_JOINTS`] slots (an engine state's joints, say) with zero
    /// past the memory's count, as a state of the memory's count; any other as given.
    fn fit(&self, state: &State) -> State {
        let mut s = *state;
        if s.joint_count == MAX_JOINTS {
            s.joint_count = self.used_joints(&s.joints).len();
        }
        s
    }

    /// `joints` as the memory's joints: a [`State`]'s `joints` (every slot, zero past the
    /// memory's count) is cut to the count; anything else goes as given, for the daemon to
    /// judge.
    fn used_joints<'a>(&self, joints: &'a [f64]) -> &'a [f64] {
        let n = self.joint_count();
        match joints.get(n..) {
            Some(rest) if joints.len() == MAX_JOINTS && rest.iter().all(|&v| v == 0.0) => {
                &joints[..n]
            }
            _ => joints,
        }
    }

    /// How many earlier states the memory's folds use.
    fn history_depth(&self) -> usize {
        // Always one step back: a one-fold memory's read with a gain takes the arm's
        // heading from it.
        let folds = self.settings.folds.unwrap_or(1).clamp(1, 8);
        (folds as usize - 1).clamp(1, MAX_HISTORY)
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

    /// A barrier request for this client's stream: hands every queued sample to the daemon,
    /// then asks it to confirm them all; sends again what a restarted daemon says it owes.
    /// Answers within the timeout.
    fn barrier(&mut self, request: Request) -> Result<Response, RequestError> {
        let deadline = Instant::now() + self.timeout;
        if !self.stream.as_ref().is_some_and(Stream::has_unconfirmed) {
            // Everything streamed is confirmed already: a plain barrier (durability, and an
            // end of sequence in order with it).
            return self.call(request);
        }
        loop {
            let Some(stream) = self.stream.as_mut() else {
                return self.call(request);
            };
            let delivered = stream
                .pump(&self.link, &self.services, deadline)
                .map_err(|e| RequestError::Protocol(e.to_string()))?;
            if !delivered {
                return Err(not_delivered(stream, self.timeout));
            }
            let last = stream.next.saturating_sub(1);
            let first = stream.first_unconfirmed();
            let id = stream.id;
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(RequestError::Timeout(self.timeout));
            }
            // The daemon waits for the samples at most half of what is left, so that a
            // restart found late leaves time to send them again and ask once more.
            let asked = request.with_stream(id, last).with_timeout(left / 2);
            let result = self.rpc.call(asked, left);
            let Some(stream) = self.stream.as_mut() else {
                return result;
            };
            match &result {
                // A daemon that joined the stream under way (Zenoh: no subscriber to watch)
                // saw it from `first_seq` on: the ones before went to its predecessor.
                Ok(r) if r.report.first_seq > first => {
                    tracing::info!(
                        missed = r.report.first_seq - first,
                        "the daemon restarted under the stream; sending its unconfirmed samples again"
                    );
                    stream.redeliver_from(first);
                }
                Ok(_) => {
                    stream.confirm(last);
                    return result;
                }
                Err(RequestError::Stream {
                    code: ErrorCode::ResendNeeded,
                    report,
                }) => {
                    tracing::info!(
                        from = report.next_seq.max(first),
                        "the daemon restarted under the stream; sending its unconfirmed samples again"
                    );
                    stream.redeliver_from(report.next_seq);
                }
                Err(RequestError::Stream { .. }) if stream.daemon_changed() => {
                    // Asked a daemon other than the one the samples went to: send again.
                }
                Err(RequestError::Stream { .. }) => {
                    // Reported (each event once): the samples are accounted for.
                    stream.confirm(last);
                    return result;
                }
                Err(_) => return result,
            }
            if Instant::now() >= deadline {
                return Err(RequestError::Timeout(self.timeout));
            }
        }
    }

    fn call(&mut self, request: Request) -> Result<Response, RequestError> {
        self.rpc.call(request, self.timeout)
    }
}

/// The barrier's error for samples no daemon took.
fn not_delivered(stream: &Stream, timeout: Duration) -> RequestError {
    match stream.undelivered() {
        Some((count, first, last)) => RequestError::NotDelivered {
            count,
            first_stream_seq: first.stream_seq,
            last_stream_seq: last.stream_seq,
            first_seq_id: first.state.seq_id,
            first_index: first.state.index,
            last_seq_id: last.state.seq_id,
            last_index: last.state.index,
            timeout,
        },
        None => RequestError::Timeout(timeout),
    }
}

// SAFETY: a client's shared-memory ports are iceoryx2's single-threaded kind (`ipc`), which
// share their node's state through `Rc`s: neither `Send` nor `Sync`. Every one of those
// handles (node, port factories, ports, a pending answer) is made from the node in `link`
// and kept inside this value, none is handed out, and a pending answer lives within one call.
// `control` has a node of its own: it is handed out as `&mut` and may be swapped away, with
// all of its handles (`Control`'s own `Send`). Moving the whole value moves every `Rc` of its
// node together, so no reference count is ever touched from two threads. The value stays
// `!Sync` (its fields are), so two threads can never use it at once. iceoryx2 keeps no
// thread-bound state in these ports (no thread ids, thread-locals or thread-owned locks).
// The mutex-protected kind (`ipc_threadsafe`) would make this automatic at the price of a
// lock around every port operation (leaving it, with four fewer clock readings per call,
// took 0.27 us off a spinning round trip of 2.4 us: BENCHMARKS.md, "The IPC floor,
// profiled").
unsafe impl Send for Client {}

/// A [`Client`] can move to the thread that runs the control loop.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<Client>();
    assert_send::<Control>();
};
