//! Serving the memories between hosts over Zenoh (DESIGN.md §12, `sdmd --zenoh-listen`).
//!
//! A bridge inside the daemon. Each Zenoh query's payload is a [`Request`]:
//! - a memory's is put, on Zenoh's receive thread, into that memory's inbox
//!   ([`Inboxes`](super::inbox::Inboxes)); the memory's thread answers it beside its local
//!   clients, through the same `handle` (validation, barriers, group commit, error codes),
//!   and sends the [`Response`] as the query's reply itself;
//! - a control request is forwarded unchanged (but for the reply listener, which names a
//!   listener of this process) to the daemon's control service, as a local client, by a
//!   forwarding thread, and the response is the reply's payload.
//!
//! Each stream put is a [`StreamSample`], republished on the memory's local stream by a
//! thread of this module, so gap detection is the shared-memory stream's. A barrier waits on
//! the memory's thread for those samples, as a local client's does, without holding up
//! anything else.
//!
//! Why memories' requests skip the forwarder: relayed through the memory's own iceoryx2
//! service, each one woke a forwarder twice more, and on the daemon's core each wake-up is
//! paid in full (`sdm-bench remote`, BENCHMARKS.md "Between hosts").
//!
//! Key expressions (`names::zenoh_*`): `sdm/<domain>/control`, `sdm/<domain>/<memory>/rpc`
//! (queryables) and `sdm/<domain>/<memory>/stream` (subscriber).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::client::Client as IpcClient;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{ServiceName, SignalHandlingMode, ipc, ipc_threadsafe};
use sdm_proto::prelude::*;
use sdm_proto::replication::LeaderId;
use zenoh::Wait as _;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

use super::config::ZenohConfig;
use super::inbox::{Inboxes, RemoteRequest};

/// Why the daemon could not serve over Zenoh.
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// The `[zenoh]` settings (or the Zenoh configuration file) were refused by Zenoh.
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// The session could not be opened (e.g. the listen endpoint is in use).
    #[error("opening the zenoh session: {0}")]
    Open(String),
    /// A queryable or subscriber could not be declared.
    #[error("declaring {key} on zenoh: {detail}")]
    Declare {
        /// The key expression.
        key: String,
        /// Zenoh's error.
        detail: String,
    },
    /// A thread of the bridge could not be started.
    #[error("starting the zenoh bridge's thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// The longest a forwarded request waits for the daemon's answer when it names no timeout.
const DEFAULT_WAIT: Duration = Duration::from_secs(60);
/// Beyond the request's own timeout: a barrier is answered `stream-gap` at that timeout, so
/// the answer comes within this margin.
const WAIT_MARGIN: Duration = Duration::from_millis(200);
/// How long a sample waits for room in the memory's stream buffer before it is dropped
/// (the daemon then reports it missing at the next barrier, as over shared memory).
const STREAM_PATIENCE: Duration = Duration::from_secs(2);

/// The running bridge. Dropping it closes the session and joins its threads.
pub(crate) struct Bridge {
    /// Dropped first: its threads publish on the session.
    leader: Option<super::leader::Leader>,
    /// This daemon's claim to lead its domain on the Zenoh network.
    leadership: Option<super::leader::Leadership>,
    session: zenoh::Session,
    /// Kept: dropping a queryable undeclares it.
    _queryables: Vec<Queryable<()>>,
    router: Arc<Router>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge").finish_non_exhaustive()
    }
}

pub(crate) fn session_config(z: &ZenohConfig) -> Result<zenoh::Config, ZenohError> {
    let mut c = match &z.config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| ZenohError::Config(format!("{}: {e}", path.display())))?,
        None => zenoh::Config::default(),
    };
    let list = |v: &[String]| {
        let quoted: Vec<String> = v.iter().map(|e| format!("\"{e}\"")).collect();
        format!("[{}]", quoted.join(","))
    };
    let mut set = |key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| ZenohError::Config(format!("{key} = {value}: {e}")))
    };
    set("mode", format!("\"{}\"", z.mode.as_str()))?;
    // Always set: a peer without listen endpoints would listen on every interface.
    set("listen/endpoints", list(&z.listen))?;
    set("connect/endpoints", list(&z.connect))?;
    set(
        "scouting/multicast/enabled",
        z.multicast_scouting.to_string(),
    )?;
    Ok(c)
}

/// Opens the session and declares the queryables and the stream subscriber of `domain`.
pub(crate) fn start(
    z: &ZenohConfig,
    domain: &str,
    ipc_config: &iceoryx2::config::Config,
    feed: mpsc::Receiver<super::replication::FeedEvent>,
    inboxes: Inboxes,
    leader_id: LeaderId,
) -> Result<Bridge, ZenohError> {
    let session = zenoh::open(session_config(z)?)
        .wait()
        .map_err(|e| ZenohError::Open(e.to_string()))?;
    let declare = |key: String, e: zenoh::Error| ZenohError::Declare {
        key,
        detail: e.to_string(),
    };
    let prefix = format!("{}/{domain}/", names::ROOT);
    let control_key = names::zenoh_control(domain);
    let own_control_key = names::zenoh_leader_control(domain, &leader_id.to_hex());
    let rpc_key = names::zenoh_rpc(domain, "*");
    let stream_key = names::zenoh_stream(domain, "*");
    let router = Arc::new(Router {
        prefix: prefix.clone(),
        ipc_config: ipc_config.clone(),
        forwarder: Mutex::new(None),
        inboxes,
        waker: Mutex::new(Waker::default()),
        stopping: Arc::new(AtomicBool::new(false)),
        isolated: Arc::new(AtomicBool::new(false)),
        own_control: format!("leaders/{}/control", leader_id.to_hex()),
    });
    // Before any queryable: a second leader must not answer even once.
    let leadership =
        super::leader::claim(&session, domain, leader_id, Arc::clone(&router.isolated))?;
    let mut queryables = Vec::new();
    for key in [&control_key, &own_control_key, &rpc_key] {
        let r = Arc::clone(&router);
        queryables.push(
            session
                .declare_queryable(key.as_str())
                .callback(move |query| r.route(query))
                .wait()
                .map_err(|e| declare(key.clone(), e))?,
        );
    }
    let stream = session
        .declare_subscriber(stream_key.as_str())
        .wait()
        .map_err(|e| declare(stream_key.clone(), e))?;
    let mut threads = Vec::new();
    let ipc_config = ipc_config.clone();
    let stream_prefix = prefix.clone();
    let isolated = Arc::clone(&router.isolated);
    threads.push(
        std::thread::Builder::new()
            .name("sdm-zenoh-stream".into())
            .spawn(move || republish(&stream, &stream_prefix, &ipc_config, &isolated))
            .map_err(ZenohError::Thread)?,
    );
    let leader = super::leader::start(&session, domain, feed, leader_id)?;
    tracing::info!(listen = ?z.listen, connect = ?z.connect, mode = z.mode.as_str(),
        "serving over zenoh on {prefix}…");
    Ok(Bridge {
        leader: Some(leader),
        leadership: Some(leadership),
        session,
        _queryables: queryables,
        router,
        threads,
    })
}

impl Bridge {
    /// The daemon is stopping: control requests still coming over Zenoh are answered
    /// `shutting-down` instead of waiting for the control service.
    pub(crate) fn begin_stop(&self) {
        self.router.stopping.store(true, Ordering::Relaxed);
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.begin_stop();
        drop(self.leader.take());
        drop(self.leadership.take());
        // Closing undeclares the queryables and the subscriber: their channels end, and
        // with them the threads.
        if let Err(e) = self.session.close().wait() {
            tracing::warn!(error = %e, "closing the zenoh session failed");
        }
        for t in self.threads.drain(..) {
            if t.join().is_err() {
                tracing::warn!("a zenoh bridge thread panicked");
            }
        }
        // No query comes any more: ending the channel ends the forwarder after its queue.
        let forwarder = self
            .router
            .forwarder
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some((tx, handle)) = forwarder {
            drop(tx);
            if handle.join().is_err() {
                tracing::warn!("the zenoh forwarder panicked");
            }
        }
    }
}

/// Where a query goes: the control service or one memory's rpc service.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Target {
    Control,
    Memory(String),
}

impl Target {
    /// The target of a key expression under `prefix` (`sdm/<domain>/`).
    fn of(key: &str, prefix: &str) -> Option<Self> {
        let rest = key.strip_prefix(prefix)?;
        if rest == "control" {
            return Some(Target::Control);
        }
        let memory = rest.strip_suffix("/rpc")?;
        names::validate_name(memory).ok()?;
        Some(Target::Memory(memory.to_owned()))
    }
}

/// Hands each query, on Zenoh's receive thread, to where it is answered: a memory's request
/// to that memory's thread (its inbox), a control request to the control service's
/// forwarding thread (started on the first query). Only queues: never waits for the daemon.
struct Router {
    prefix: String,
    ipc_config: iceoryx2::config::Config,
    forwarder: Mutex<Option<Forwarder>>,
    inboxes: Inboxes,
    waker: Mutex<Waker>,
    /// Set when the daemon begins to stop: the forwarder stops waiting for answers that the
    /// stopped control service will never give (a follower's list of memories waited its 60 s
    /// default there, and SIGTERM with it).
    stopping: Arc<AtomicBool>,
    /// Another leader serves the domain on this Zenoh network and this one stepped back
    /// (`leader::claim`): it answers no domain-wide query and takes no remote stream sample,
    /// so that remote clients never alternate between two memories.
    isolated: Arc<AtomicBool>,
    /// `leaders/<id>/control`: this leader's own control key, answered even when isolated
    /// (its followers ask their list of memories there).
    own_control: String,
}

type Forwarder = (mpsc::Sender<Query>, JoinHandle<()>);

impl Router {
    fn route(&self, query: Query) {
        let key = query.key_expr().as_str();
        let own = key.strip_prefix(&self.prefix) == Some(self.own_control.as_str());
        if !own && self.isolated.load(Ordering::Relaxed) {
            // No reply at all: the get completes with the other leader's answer alone.
            return;
        }
        let target = if own {
            Some(Target::Control)
        } else {
            Target::of(key, &self.prefix)
        };
        let Some(target) = target else {
            reply_error(&query, "no sdm service on this key expression");
            return;
        };
        if let Target::Memory(memory) = &target {
            return self.hand_over(memory, query);
        }
        let mut forwarder = self
            .forwarder
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let query = match forwarder.take() {
            Some((tx, handle)) => match tx.send(query) {
                Ok(()) => {
                    *forwarder = Some((tx, handle));
                    return;
                }
                // The forwarder ended (it had no iceoryx2 node): start another.
                Err(mpsc::SendError(q)) => q,
            },
            None => query,
        };
        let (tx, rx) = mpsc::channel();
        let cfg = self.ipc_config.clone();
        let stopping = Arc::clone(&self.stopping);
        let spawned = std::thread::Builder::new()
            .name("sdm-zenoh-fwd".into())
            .spawn(move || forward(&rx, &cfg, &stopping));
        match spawned {
            Ok(handle) => {
                if tx.send(query).is_ok() {
                    *forwarder = Some((tx, handle));
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "starting a zenoh forwarder failed");
                reply_error(
                    &query,
                    "the daemon could not start a thread for this request",
                );
            }
        }
    }
}

impl Router {
    /// Puts a memory's request into its thread's inbox and wakes the thread, which answers
    /// the query itself: one hop fewer each way than through the memory's iceoryx2 service.
    fn hand_over(&self, memory: &str, query: Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned());
        let request = match Request::from_bytes(bytes.as_deref().unwrap_or_default()) {
            Ok(r) => r,
            Err(e) => {
                return reply_error(&query, &format!("the payload is not an sdm request: {e}"));
            }
        };
        let remote = Box::new(RemoteRequest {
            request,
            answer: Box::new(move |response| reply(&query, response)),
        });
        match self.inboxes.deliver(memory, remote) {
            Ok(()) => self
                .waker
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .wake(memory, &self.ipc_config),
            // A stopping daemon's memories are going, not unknown: no answer, and the remote
            // client asks again until its timeout (its successor may answer), as a local
            // client waits for a server across a restart.
            Err(remote) if self.inboxes.stopping() => drop(remote),
            // Over shared memory a client of a memory that is not served cannot even open
            // it; remotely the answer says so with the contract's code.
            Err(remote) => {
                let refusal = remote.request.refuse(
                    ErrorCode::UnknownMemory,
                    &format!("no memory {memory} is served"),
                );
                (remote.answer)(&refusal);
            }
        }
    }
}

/// Sends a response as the query's reply, on a memory's thread (or the control forwarder's).
/// It only queues the reply for Zenoh's transmit thread; it waits only when that
/// connection's queue is full (two 64 KB batches beyond the socket's own buffer: some fifty
/// unread answers, which a client asking one question at a time never leaves), and then at
/// most until Zenoh closes the congested connection
/// (`congestion_control/block/wait_before_close`, 5 s by default).
fn reply(query: &Query, response: &Response) {
    if let Err(e) = query
        .reply(query.key_expr().clone(), response.as_bytes().to_vec())
        .wait()
    {
        tracing::debug!(error = %e, "replying over zenoh failed");
    }
}

/// Wakes memories' threads for the requests put into their inboxes, through the same event
/// a local client notifies. Thread-safe ports: Zenoh calls from several receive threads.
#[derive(Default)]
struct Waker {
    node: Option<Node<ipc_threadsafe::Service>>,
    notifiers: HashMap<String, Notifier<ipc_threadsafe::Service>>,
}

impl Waker {
    fn wake(&mut self, memory: &str, ipc_config: &iceoryx2::config::Config) {
        // A notifier that reached no listener may belong to an earlier memory of that name
        // (dropped and created again since): it is opened once more.
        if let Some(n) = self.notifiers.get(memory)
            && matches!(n.notify(), Ok(reached) if reached > 0)
        {
            return;
        }
        self.notifiers.remove(memory);
        match self.open(memory, ipc_config) {
            Ok(n) => {
                if let Err(e) = n.notify() {
                    tracing::debug!(memory, error = ?e, "waking a memory's thread failed");
                }
                self.notifiers.insert(memory.to_owned(), n);
            }
            // The thread still wakes on its tick (100 ms) and answers then.
            Err(e) => tracing::warn!(memory, error = %e, "no wake-up for a memory's thread"),
        }
    }

    fn open(
        &mut self,
        memory: &str,
        ipc_config: &iceoryx2::config::Config,
    ) -> Result<Notifier<ipc_threadsafe::Service>, String> {
        if self.node.is_none() {
            let node = NodeBuilder::new()
                .config(ipc_config)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc_threadsafe::Service>()
                .map_err(|e| format!("the bridge's iceoryx2 node: {e:?}"))?;
            self.node = Some(node);
        }
        let Some(node) = &self.node else {
            return Err("the bridge has no iceoryx2 node".into());
        };
        let services = RpcServices::memory(memory).map_err(|e| e.to_string())?;
        wake_notifier(node, &services.rpc_wake, wake_id::REQUEST)
    }
}

/// A notifier of the wake event `service`, sending `id` (see `wake_id`).
fn wake_notifier<S: iceoryx2::service::Service>(
    node: &Node<S>,
    service: &ServiceName,
    id: usize,
) -> Result<Notifier<S>, String> {
    qos::wake(node.service_builder(service).event())
        .open()
        .map_err(|e| format!("{}: {e:?}", service.as_str()))?
        .notifier_builder()
        .default_event_id(EventId::new(id))
        .create()
        .map_err(|e| format!("notifier of {}: {e:?}", service.as_str()))
}

fn reply_error(query: &Query, message: &str) {
    if let Err(e) = query.reply_err(message.to_owned()).wait() {
        tracing::debug!(error = %e, "replying an error over zenoh failed");
    }
}

/// A local client of one of the daemon's request-response services.
struct Local {
    client: IpcClient<ipc::Service, Request, (), Response, ()>,
    wake: Notifier<ipc::Service>,
    reply: Listener<ipc::Service>,
}

impl Local {
    fn open(node: &Node<ipc::Service>, services: &RpcServices) -> Result<Self, String> {
        let factory = qos::rpc(
            node.service_builder(&services.rpc)
                .request_response::<Request, Response>(),
        )
        .open()
        .map_err(|e| format!("{}: {e:?}", services.rpc.as_str()))?;
        let client = factory
            .client_builder()
            .create()
            .map_err(|e| format!("client port: {e:?}"))?;
        let wake = wake_notifier(node, &services.rpc_wake, wake_id::REQUEST)?;
        let reply = qos::wake(node.service_builder(&services.reply_wake).event())
            .open()
            .map_err(|e| format!("{}: {e:?}", services.reply_wake.as_str()))?
            .listener_builder()
            .create()
            .map_err(|e| format!("reply listener: {e:?}"))?;
        Ok(Self {
            client,
            wake,
            reply,
        })
    }

    /// Sends `request` to the daemon and waits for its one answer. `None`: the service went
    /// away (the memory was dropped) or did not answer in time.
    fn exchange(&self, request: Request, stopping: &AtomicBool) -> Option<Response> {
        let wait = match request.timeout_ms {
            0 => DEFAULT_WAIT,
            ms => Duration::from_millis(u64::from(ms)).min(DEFAULT_WAIT),
        };
        let deadline = Instant::now() + wait + WAIT_MARGIN;
        let stopped = || request.refuse(ErrorCode::ShuttingDown, "the daemon is stopping");
        let _ = self.reply.try_wait(|_| {});
        let request = request.with_reply_listener(self.reply.id().value());
        let pending = match self.client.send_copy(request) {
            Ok(p) => p,
            Err(e) => {
                tracing::debug!(error = ?e, "forwarding a zenoh request failed");
                return None;
            }
        };
        if let Err(e) = self.wake.notify() {
            tracing::debug!(error = ?e, "waking the daemon failed");
        }
        // No busy-polling: the forwarder shares the daemon's cores with the memory's thread
        // that computes the answer, and spinning 50 µs made the median round trip over Zenoh
        // 312 µs instead of 211–230 µs (sdm-bench remote, pinned, this 2-core VM).
        loop {
            match pending.receive() {
                Ok(Some(response)) => return Some(*response.payload()),
                Ok(None) => {}
                Err(e) => {
                    tracing::debug!(error = ?e, "receiving a forwarded answer failed");
                    return None;
                }
            }
            if !pending.is_connected() || pending.number_of_server_connections() == 0 {
                // An answer that came since the look above is in the queue even after the
                // memory's thread has let go of the request.
                if pending.has_response() {
                    continue;
                }
                return None;
            }
            if stopping.load(Ordering::Relaxed) {
                return Some(stopped());
            }
            let now = Instant::now();
            if now >= deadline {
                return None;
            }
            self.sleep_for_wake((deadline - now).min(Duration::from_millis(20)));
        }
    }

    /// Sleeps until the daemon wakes us or `wait` has passed, to within microseconds (the
    /// pacer's `ppoll`: `Listener::timed_wait` rounds to the scheduler tick), then consumes
    /// the wake-ups so that the next sleep waits for a new one.
    fn sleep_for_wake(&self, wait: Duration) {
        super::ports::wait_precisely(&[&self.reply], wait);
        super::ports::drain(&self.reply);
    }
}

pub(crate) fn local_node(ipc_config: &iceoryx2::config::Config) -> Option<Node<ipc::Service>> {
    match NodeBuilder::new()
        .config(ipc_config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
    {
        Ok(n) => Some(n),
        Err(e) => {
            tracing::warn!(error = ?e, "the zenoh bridge could not create its iceoryx2 node");
            None
        }
    }
}

/// Serves the control queries in order, each through the daemon's own control service.
fn forward(
    queries: &mpsc::Receiver<Query>,
    ipc_config: &iceoryx2::config::Config,
    stopping: &AtomicBool,
) {
    let Some(node) = local_node(ipc_config) else {
        for q in queries {
            reply_error(&q, "the daemon's zenoh bridge has no iceoryx2 node");
        }
        return;
    };
    let mut local: Option<Local> = None;
    for query in queries {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned());
        let request = match Request::from_bytes(bytes.as_deref().unwrap_or_default()) {
            Ok(r) => r,
            Err(e) => {
                reply_error(&query, &format!("the payload is not an sdm request: {e}"));
                continue;
            }
        };
        if local.is_none() {
            local = match RpcServices::control().map_err(|e| e.to_string()) {
                Ok(s) => Local::open(&node, &s).ok(),
                Err(e) => {
                    reply_error(&query, &e);
                    continue;
                }
            };
        }
        let response = match &local {
            Some(l) => l.exchange(request, stopping),
            None => Some(request.refuse(
                ErrorCode::UnknownMemory,
                "the daemon's control service is not there",
            )),
        };
        match response {
            Some(r) => reply(&query, &r),
            // No reply: the remote caller sees no answer and tries again until its own
            // timeout, as a shared-memory client does across a daemon restart.
            None => local = None,
        }
    }
}

/// A notifier that wakes a memory's thread as a stream sample does.
pub(crate) fn stream_wake(
    node: &Node<ipc::Service>,
    services: &MemoryServices,
) -> Result<Notifier<ipc::Service>, String> {
    wake_notifier(node, &services.stream_wake, wake_id::SAMPLE)
}

/// One memory's local stream publisher and its wake notifier.
struct LocalStream {
    publisher: Publisher<ipc::Service, StreamSample, ()>,
    wake: Notifier<ipc::Service>,
}

impl LocalStream {
    fn open(node: &Node<ipc::Service>, services: &MemoryServices) -> Result<Self, String> {
        let factory = qos::stream(
            node.service_builder(&services.stream)
                .publish_subscribe::<StreamSample>(),
        )
        .open()
        .map_err(|e| format!("{}: {e:?}", services.stream.as_str()))?;
        let publisher = factory
            .publisher_builder()
            .backpressure_strategy(qos::STREAM_PUBLISHER_BACKPRESSURE)
            .create()
            .map_err(|e| format!("publisher: {e:?}"))?;
        let wake = stream_wake(node, services)?;
        Ok(Self { publisher, wake })
    }

    /// Publishes one sample, waiting while the memory's buffer is full. Whether it was
    /// taken.
    fn send(&self, sample: StreamSample) -> bool {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        let deadline = Instant::now() + STREAM_PATIENCE;
        loop {
            match self.publisher.send_copy(sample) {
                Ok(n) if n > 0 => {
                    if let Err(e) = self.wake.notify() {
                        tracing::debug!(error = ?e, "waking the memory failed");
                    }
                    return true;
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::debug!(error = ?e, "republishing a zenoh sample failed");
                    return false;
                }
            }
            if let Err(e) = self.publisher.update_connections() {
                tracing::debug!(error = ?e, "connecting the publisher failed");
            }
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// Republishes every remote stream sample on its memory's local stream, in arrival order.
fn republish(
    subscriber: &Subscriber<FifoChannelHandler<Sample>>,
    prefix: &str,
    ipc_config: &iceoryx2::config::Config,
    isolated: &AtomicBool,
) {
    let Some(node) = local_node(ipc_config) else {
        return;
    };
    let mut streams: HashMap<String, LocalStream> = HashMap::new();
    while let Ok(sample) = subscriber.recv() {
        if isolated.load(Ordering::Relaxed) {
            // The other leader takes the remote writers' samples.
            continue;
        }
        let key = sample.key_expr().as_str();
        let Some(memory) = key
            .strip_prefix(prefix)
            .and_then(|r| r.strip_suffix("/stream"))
        else {
            continue;
        };
        let payload = sample.payload().to_bytes();
        let Ok(wire) = StreamSample::from_bytes(&payload) else {
            tracing::debug!(
                key,
                len = payload.len(),
                "a zenoh stream put is not a sample"
            );
            continue;
        };
        if !streams.contains_key(memory) {
            let opened = MemoryServices::new(memory)
                .map_err(|e| e.to_string())
                .and_then(|s| LocalStream::open(&node, &s));
            match opened {
                Ok(s) => {
                    streams.insert(memory.to_owned(), s);
                }
                Err(e) => {
                    // The next barrier reports the sample missing.
                    tracing::debug!(memory, error = %e, "no local stream for a zenoh sample");
                    continue;
                }
            }
        }
        let taken = streams.get(memory).is_some_and(|s| s.send(wire));
        if !taken {
            // A dropped memory's publisher is stale: open it afresh next time.
            streams.remove(memory);
        }
    }
}
