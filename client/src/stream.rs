//! A client's stream: the samples it has streamed and not yet seen confirmed, handed in order
//! to whichever daemon serves the memory.
//!
//! The rules (LAYOUT.md, "Where a stream starts" and "Restarts"): every sample stays queued
//! until a barrier's `ok` confirms it; samples go out strictly in order, so a daemon never
//! gets a sample before the ones it owes; a daemon that is not the one the queue was handed
//! to (it restarted) gets every unconfirmed sample again, flagged resent, before anything new.
//! Waiting for a daemon is bounded by the caller: `stream()` waits at most its short bound and
//! leaves the rest queued, a barrier waits up to its timeout.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniqueSubscriberId;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::CallbackProgression;
use iceoryx2::prelude::ipc;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as StreamFactory;
use sdm_proto::prelude::*;

use crate::control::Link;
use crate::error::StreamError;
use crate::types::StreamQueue;

/// Samples a client keeps queued (undelivered or unconfirmed) at most; one more is
/// [`StreamError::Backlog`]. About 10 MB of samples.
pub const UNCONFIRMED_LIMIT: usize = 1 << 16;

/// How long [`Client::stream`](crate::Client::stream) waits for a daemon to take a sample by
/// default before it leaves it queued: a control loop must not stall on an absent, paused
/// or busy daemon.
pub const DEFAULT_STREAM_WAIT: Duration = Duration::from_millis(1);

/// How long a wait for a daemon sleeps between looks.
const NAP: Duration = Duration::from_micros(100);

/// One publisher's samples, numbered 0, 1, 2, … (`stream_seq`).
pub(crate) struct Stream {
    pub(crate) id: u64,
    /// `stream_seq` of the next sample.
    pub(crate) next: u64,
    /// Every sample below this is confirmed (a barrier answered `ok` after it).
    confirmed: u64,
    /// The samples from `confirmed` to `next`, oldest first.
    unconfirmed: VecDeque<StreamSample>,
    /// How many of `unconfirmed`, from the front, the current daemon has taken.
    delivered: usize,
    /// Every sample below this was handed to some daemon before: sent again, it is flagged
    /// resent so that a daemon that applied it drops it.
    sent_below: u64,
    ports: Option<StreamPorts>,
    #[cfg(feature = "zenoh")]
    remote: Option<crate::remote::RemoteStream>,
}

impl Stream {
    pub(crate) fn new() -> Self {
        Self {
            id: crate::rpc::random_stream_id(),
            next: 0,
            confirmed: 0,
            unconfirmed: VecDeque::new(),
            delivered: 0,
            sent_below: 0,
            ports: None,
            #[cfg(feature = "zenoh")]
            remote: None,
        }
    }

    /// Queues `state` as the next sample.
    pub(crate) fn push(&mut self, state: WireState, flags: u32) -> Result<(), StreamError> {
        if self.unconfirmed.len() >= UNCONFIRMED_LIMIT {
            return Err(StreamError::Backlog {
                limit: UNCONFIRMED_LIMIT,
            });
        }
        let mut sample = StreamSample::new(self.id, self.next, state);
        sample.flags = flags;
        self.next += 1;
        self.unconfirmed.push_back(sample);
        Ok(())
    }

    /// Whether anything streamed is not yet confirmed.
    pub(crate) fn has_unconfirmed(&self) -> bool {
        !self.unconfirmed.is_empty()
    }

    /// The first unconfirmed sample's number (`next` when none is).
    pub(crate) fn first_unconfirmed(&self) -> u64 {
        self.confirmed
    }

    /// What is queued, for [`Client::stream_queue`](crate::Client::stream_queue).
    pub(crate) fn queue(&self) -> StreamQueue {
        StreamQueue {
            undelivered: self.unconfirmed.len() - self.delivered,
            unconfirmed: self.unconfirmed.len(),
            limit: UNCONFIRMED_LIMIT,
        }
    }

    /// The samples not yet taken by a daemon: (count, first, last).
    pub(crate) fn undelivered(&self) -> Option<(usize, StreamSample, StreamSample)> {
        let first = self.unconfirmed.get(self.delivered)?;
        let last = self.unconfirmed.back()?;
        Some((self.unconfirmed.len() - self.delivered, *first, *last))
    }

    /// The samples up to `last` are confirmed: forget them.
    pub(crate) fn confirm(&mut self, last: u64) {
        while self
            .unconfirmed
            .front()
            .is_some_and(|s| s.stream_seq <= last)
        {
            self.unconfirmed.pop_front();
            self.delivered = self.delivered.saturating_sub(1);
        }
        self.confirmed = self.confirmed.max(last.saturating_add(1)).min(self.next);
    }

    /// The daemon needs the samples from `from` on again (it said so, or it is not the one
    /// they went to).
    pub(crate) fn redeliver_from(&mut self, from: u64) {
        let from = from.max(self.confirmed);
        let keep = usize::try_from(from - self.confirmed).unwrap_or(usize::MAX);
        self.delivered = self.delivered.min(keep);
    }

    /// Whether the daemon serving the stream now is not the one the queue went to (shared
    /// memory only; over Zenoh a barrier tells).
    pub(crate) fn daemon_changed(&self) -> bool {
        self.ports
            .as_ref()
            .is_some_and(|p| !p.subscribers.is_empty() && p.current_subscribers() != p.subscribers)
    }

    /// The sample as it goes out now: where the confirmed part ends, and whether it was
    /// handed out before.
    fn outgoing(&self, i: usize) -> Option<StreamSample> {
        let mut s = *self.unconfirmed.get(i)?;
        s.confirmed = self.confirmed.min(s.stream_seq);
        if s.stream_seq < self.sent_below {
            s.flags |= STREAM_FLAG_RESENT;
        }
        Some(s)
    }

    fn mark_delivered(&mut self, seq: u64) {
        self.delivered += 1;
        self.sent_below = self.sent_below.max(seq + 1);
    }

    /// Hands every queued sample to the daemon, in order, waiting for one until `deadline`.
    /// Returns whether all were taken; what was not stays queued.
    pub(crate) fn pump(
        &mut self,
        link: &Link,
        services: &MemoryServices,
        deadline: Instant,
    ) -> Result<bool, StreamError> {
        #[cfg(feature = "zenoh")]
        if let Link::Zenoh(r) = link {
            // Zenoh takes every sample (congestion control `Block`); whether a daemon got
            // them, and which it owes, the next barrier says.
            let _ = deadline;
            while self.delivered < self.unconfirmed.len() {
                let Some(s) = self.outgoing(self.delivered) else {
                    break;
                };
                remote_stream(r, services, &mut self.remote)?.send(&s)?;
                self.mark_delivered(s.stream_seq);
            }
            return Ok(true);
        }
        loop {
            if self.delivered == self.unconfirmed.len() {
                return Ok(true);
            }
            if self.ports.is_none() {
                // No stream service: no daemon serves the memory now; the samples wait.
                self.ports = open_stream(link, services)?;
                if self.ports.is_none() {
                    let now = Instant::now();
                    if now >= deadline {
                        return Ok(false);
                    }
                    std::thread::sleep((deadline - now).min(NAP));
                    continue;
                }
            }
            let Some(ports) = self.ports.as_mut() else {
                continue;
            };
            let now = ports.current_subscribers();
            if !now.is_empty() && now != ports.subscribers {
                // Another daemon than the one the queue went to: it has none of it.
                if self.delivered > 0 || !ports.subscribers.is_empty() {
                    tracing::info!(
                        unconfirmed = self.unconfirmed.len(),
                        "the daemon changed under the stream; sending its unconfirmed samples again"
                    );
                }
                self.delivered = 0;
                ports.subscribers = now;
                connect(&ports.publisher);
            }
            let mut taken = 0;
            if !ports.subscribers.is_empty() {
                while self.delivered < self.unconfirmed.len() {
                    let Some(s) = self.outgoing(self.delivered) else {
                        break;
                    };
                    let Some(ports) = self.ports.as_ref() else {
                        break;
                    };
                    if send(ports, s)? == 0 {
                        break;
                    }
                    self.mark_delivered(s.stream_seq);
                    taken += 1;
                }
            }
            if self.delivered == self.unconfirmed.len() {
                return Ok(true);
            }
            if let Some(ports) = self.ports.as_ref() {
                connect(&ports.publisher);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            if taken == 0 {
                std::thread::sleep((deadline - now).min(NAP));
            }
        }
    }
}

struct StreamPorts {
    factory: StreamFactory<ipc::Service, StreamSample, ()>,
    publisher: Publisher<ipc::Service, StreamSample, ()>,
    wake: Notifier<ipc::Service>,
    /// The daemon subscribers the queue was handed to: when they change, the daemon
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

/// Connects the subscriber of a daemon that started since the last send.
fn connect(publisher: &Publisher<ipc::Service, StreamSample, ()>) {
    if let Err(e) = publisher.update_connections() {
        tracing::debug!(error = ?e, "connecting the publisher failed");
    }
}

/// Sends one sample and wakes the daemon; returns how many subscribers took it (0: none is
/// connected, or its buffer is full).
fn send(ports: &StreamPorts, sample: StreamSample) -> Result<usize, StreamError> {
    let delivered = ports
        .publisher
        .send_copy(sample)
        .map_err(|e| StreamError::Ipc(format!("{e:?}")))?;
    if delivered > 0
        && let Err(e) = ports.wake.notify()
    {
        tracing::debug!(error = ?e, "waking the daemon failed");
    }
    Ok(delivered)
}

/// The stream's Zenoh publisher, declared on first use.
#[cfg(feature = "zenoh")]
fn remote_stream<'a>(
    remote: &crate::remote::Remote,
    services: &MemoryServices,
    slot: &'a mut Option<crate::remote::RemoteStream>,
) -> Result<&'a crate::remote::RemoteStream, StreamError> {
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

/// The stream's ports, or `None` while the daemon's stream service does not exist (it
/// creates it; a client never does).
fn open_stream(link: &Link, services: &MemoryServices) -> Result<Option<StreamPorts>, StreamError> {
    // A single arm without the `zenoh` feature.
    #[allow(clippy::infallible_destructuring_match)]
    let node = match link {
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
    .open();
    let factory = match factory {
        Ok(f) => f,
        Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
        Err(e) => {
            return Err(StreamError::Ipc(format!(
                "{}: {e:?}",
                services.stream.as_str()
            )));
        }
    };
    let publisher = factory
        .publisher_builder()
        .backpressure_strategy(qos::STREAM_PUBLISHER_BACKPRESSURE)
        .create()
        .map_err(|e| match format!("{e:?}") {
            s if s.contains("ExceedsMaxSupportedPublishers") => StreamError::Ipc(format!(
                "{} admits {} streaming clients and all are streaming; raise the daemon's limit: sdmd --max-clients N (SDMD_MAX_CLIENTS)",
                services.stream.as_str(),
                factory.static_config().max_publishers()
            )),
            s => StreamError::Ipc(format!("publisher: {s}")),
        })?;
    connect(&publisher);
    let wake = match qos::wake(node.service_builder(&services.stream_wake).event()).open() {
        Ok(w) => w,
        Err(EventOpenError::DoesNotExist) => return Ok(None),
        Err(e) => {
            return Err(StreamError::Ipc(format!(
                "{}: {e:?}",
                services.stream_wake.as_str()
            )));
        }
    };
    let wake = wake
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::SAMPLE))
        .create()
        .map_err(|e| StreamError::Ipc(format!("stream notifier: {e:?}")))?;
    let ports = StreamPorts {
        factory,
        publisher,
        wake,
        subscribers: Vec::new(),
    };
    Ok(Some(ports))
}
