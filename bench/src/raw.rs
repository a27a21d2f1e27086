//! Raw iceoryx2 ports on the wire contract (proto/LAYOUT.md), for the harnesses that must send
//! what the typed `sdm_client::Client` never would ([`crate::fuzz`]) or that need more
//! connections than a `Client` leaves free ([`crate::load`]: every `Client` also holds a port
//! on `sdm/control`, whose 16 client slots would then be gone before the status poller
//! connects). Also the leak counters of a process and a domain.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::client::Client as IpcClient;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::{FileName, SemanticString as _, SignalHandlingMode, ipc};
use sdm_proto::prelude::*;

/// A node in `domain`'s iceoryx2 prefix; signal handling stays with this process.
pub fn node(domain: &str) -> anyhow::Result<Node<ipc::Service>> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(names::domain_prefix(domain).as_bytes())
        .map_err(|e| anyhow!("domain {domain}: {e:?}"))?;
    NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("creating an iceoryx2 node: {e:?}"))
}

/// How a [`RawRpc`] waits for its answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Sleep on the `reply_wake` listener (the request names it in `reply_listener`).
    Listener,
    /// Poll the pending response, yielding the CPU between looks.
    Poll,
    /// Busy-poll the pending response (as `Poll::Spin` clients do).
    Spin,
    /// Busy-poll for this long, then sleep as [`Wait::Listener`] does: the wait of a
    /// `Poll::Blocking` client (see [`sdm_client::SPIN_FIRST`]).
    SpinThenListener(Duration),
}

/// One request-response client port with its wake notifier and reply listener.
pub struct RawRpc {
    client: IpcClient<ipc::Service, Request, (), Response, ()>,
    wake: Notifier<ipc::Service>,
    reply: Listener<ipc::Service>,
}

/// What became of one request.
#[derive(Debug, Clone)]
pub enum Outcome<R = Box<Response>> {
    /// The one answer (or what was read of it, see [`RawRpc::exchange_read`]).
    Answered(R),
    /// iceoryx2 refused to send (too many requests in flight, no memory): nothing reached
    /// the daemon.
    NotSent,
    /// No answer within the wait.
    NoAnswer,
}

impl RawRpc {
    /// Opens `services` (control or a memory's) on `node`.
    pub fn open(node: &Node<ipc::Service>, services: &RpcServices) -> anyhow::Result<Self> {
        let factory = qos::rpc(
            node.service_builder(&services.rpc)
                .request_response::<Request, Response>(),
        )
        .open()
        .map_err(|e| anyhow!("opening {}: {e:?}", services.rpc.as_str()))?;
        let client = factory
            .client_builder()
            .create()
            .map_err(|e| anyhow!("a client port on {}: {e:?}", services.rpc.as_str()))?;
        let wake = qos::wake(node.service_builder(&services.rpc_wake).event())
            .open()
            .map_err(|e| anyhow!("{}: {e:?}", services.rpc_wake.as_str()))?
            .notifier_builder()
            .default_event_id(EventId::new(wake_id::REQUEST))
            .create()
            .map_err(|e| anyhow!("request notifier: {e:?}"))?;
        let reply = qos::wake(node.service_builder(&services.reply_wake).event())
            .open()
            .map_err(|e| anyhow!("{}: {e:?}", services.reply_wake.as_str()))?
            .listener_builder()
            .create()
            .map_err(|e| anyhow!("reply listener: {e:?}"))?;
        Ok(Self {
            client,
            wake,
            reply,
        })
    }

    /// The value a request puts in `reply_listener` to be woken.
    pub fn listener_id(&self) -> u128 {
        self.reply.id().value()
    }

    /// Sends `request` as it is (no field is touched), wakes the daemon and waits at most
    /// `wait` for the answer.
    pub fn exchange(&self, request: &Request, how: Wait, wait: Duration) -> Outcome {
        self.exchange_read(request, how, wait, |r| Box::new(*r))
    }

    /// [`RawRpc::exchange`], taking only what `read` reads of the answer, where it lies in
    /// shared memory.
    pub fn exchange_read<R>(
        &self,
        request: &Request,
        how: Wait,
        wait: Duration,
        read: fn(&Response) -> R,
    ) -> Outcome<R> {
        // Wake-ups of earlier answers: dropped now by a waiter that sleeps at once, before
        // its first sleep by one that spins first (as `sdm_client` does), never by a
        // spinner (nothing wakes it).
        let mut stale_dropped = match how {
            Wait::Listener => {
                let _ = self.reply.try_wait(|_| {});
                true
            }
            Wait::SpinThenListener(_) => false,
            Wait::Poll | Wait::Spin => true,
        };
        let Ok(pending) = self.client.send_copy(*request) else {
            return Outcome::NotSent;
        };
        let _ = self.wake.notify();
        let sent = Instant::now();
        let deadline = sent + wait;
        loop {
            match pending.receive() {
                Ok(Some(r)) => return Outcome::Answered(read(r.payload())),
                Ok(None) => {}
                Err(_) => return Outcome::NoAnswer,
            }
            let now = Instant::now();
            if now >= deadline {
                return Outcome::NoAnswer;
            }
            match how {
                Wait::SpinThenListener(spin) if now.duration_since(sent) < spin => {
                    std::hint::spin_loop();
                }
                Wait::SpinThenListener(_) if !stale_dropped => {
                    // Looked at again before sleeping: this may have taken the wake-up of
                    // this very answer.
                    stale_dropped = true;
                    let _ = self.reply.try_wait(|_| {});
                }
                Wait::Listener | Wait::SpinThenListener(_) => {
                    // A bounded sleep: a request whose reply_listener the daemon cannot wake
                    // is still looked at again.
                    let _ = self
                        .reply
                        .timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(5)));
                }
                Wait::Poll => std::thread::yield_now(),
                Wait::Spin => std::hint::spin_loop(),
            }
        }
    }
}

/// A publisher on a memory's stream with its wake notifier.
pub struct RawStream {
    publisher: Publisher<ipc::Service, StreamSample, ()>,
    wake: Notifier<ipc::Service>,
}

impl RawStream {
    /// Opens (or creates) `memory`'s stream.
    pub fn open(node: &Node<ipc::Service>, services: &MemoryServices) -> anyhow::Result<Self> {
        let factory = qos::stream(
            node.service_builder(&services.stream)
                .publish_subscribe::<StreamSample>(),
        )
        .open()
        .map_err(|e| anyhow!("{}: {e:?}", services.stream.as_str()))?;
        let publisher = factory
            .publisher_builder()
            .backpressure_strategy(qos::STREAM_PUBLISHER_BACKPRESSURE)
            .create()
            .map_err(|e| anyhow!("publisher: {e:?}"))?;
        let wake = qos::wake(node.service_builder(&services.stream_wake).event())
            .open()
            .map_err(|e| anyhow!("{}: {e:?}", services.stream_wake.as_str()))?
            .notifier_builder()
            .default_event_id(EventId::new(wake_id::SAMPLE))
            .create()
            .map_err(|e| anyhow!("stream notifier: {e:?}"))?;
        Ok(Self { publisher, wake })
    }

    /// Publishes one sample and wakes the daemon. Returns how many subscribers took it (0:
    /// the daemon's buffer was full, or no daemon).
    pub fn send(&self, sample: StreamSample) -> anyhow::Result<usize> {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        let _ = self.publisher.update_connections();
        let n = self
            .publisher
            .send_copy(sample)
            .map_err(|e| anyhow!("publishing a sample: {e:?}"))?;
        let _ = self.wake.notify();
        Ok(n)
    }
}

/// Open file descriptors of process `pid` (entries of `/proc/<pid>/fd`).
pub fn fd_count(pid: u32) -> anyhow::Result<u64> {
    let dir = format!("/proc/{pid}/fd");
    let n = std::fs::read_dir(&dir)
        .with_context(|| format!("reading {dir}"))?
        .count();
    Ok(n as u64)
}

/// Resident set size of process `pid` in kB (`VmRSS` of `/proc/<pid>/status`).
pub fn rss_kb(pid: u32) -> anyhow::Result<u64> {
    let path = format!("/proc/{pid}/status");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {path}"))?;
    text.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .ok_or_else(|| anyhow!("no VmRSS in {path}"))
}

/// Entries of `/dev/shm` that belong to `domain` (iceoryx2's shared memory of its prefix).
pub fn shm_entries(domain: &str) -> u64 {
    count_prefixed(Path::new("/dev/shm"), &names::domain_prefix(domain))
}

fn count_prefixed(dir: &Path, prefix: &str) -> u64 {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
            .count() as u64
    })
}

/// Whether process `pid` still exists (and is not a zombie).
pub fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        // The state follows the parenthesised command name: "pid (comm) S ...".
        s.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}
