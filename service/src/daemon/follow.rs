//! A follower's replication thread (`sdmd --follow ENDPOINT`, DESIGN.md §12).
//!
//! It listens to the leader's log records and heartbeats, hands each replica's thread the
//! records that come next, and asks the leader for what it missed: at start (the copy on disk
//! may be behind), on a gap, when a replica makes no progress towards the leader's head, and
//! after the leader restarts. When the leader's log no longer holds what is missing, or the
//! copy has diverged, the control thread seeds the replica again from the leader's snapshot.
//! Every half second it compares the memories with the leader's list, so that a memory
//! created there appears here and one dropped there disappears.
//!
//! The replicas apply the records through their own write-ahead log under the leader's
//! sequence numbers, so a follower restarted after `kill -9` recovers its copy and asks only
//! for the records after it.

use std::collections::{HashMap, HashSet};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::ipc;
use sdm_proto::prelude::*;
use sdm_proto::replication::{CatchUp, LeaderId, ReplicaKind, ReplicaMessage};
use zenoh::Wait as _;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::query::ConsolidationMode;
use zenoh::sample::Sample;

use super::config::{DaemonConfig, ZenohConfig, ZenohMode};
use super::remote::{ZenohError, local_node, session_config};
use super::replication::{Command, Inbound, LeaderLink, Registry, ReplicaEnd, lookup};

/// How long a question to the leader waits for its answer.
const ASK_TIMEOUT: Duration = Duration::from_secs(2);
/// How often the memories are compared with the leader's list.
const LIST_EVERY: Duration = Duration::from_millis(500);
/// A replica behind the leader's head that has not moved for this long asks for the rest.
const STALL: Duration = Duration::from_millis(300);
/// How long a seed asked for is waited for before it is asked again.
const SEED_PATIENCE: Duration = Duration::from_secs(3);
/// Catch-up answers taken in one go before the thread looks at new records again.
const CATCH_UP_ROUNDS: usize = 64;
/// How often the log repeats that the leader is still not reached.
const WARN_EVERY: Duration = Duration::from_secs(30);

/// The running replication thread. Dropping it stops the thread and closes its session.
pub(crate) struct Follower {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    session: zenoh::Session,
}

impl Drop for Follower {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::warn!("the replication thread panicked");
        }
        if let Err(e) = self.session.close().wait() {
            tracing::warn!(error = %e, "closing the follower's zenoh session failed");
        }
    }
}

/// Connects to the leader and starts following it.
pub(crate) fn start(
    config: &DaemonConfig,
    ipc_config: &iceoryx2::config::Config,
    registry: Registry,
    commands: mpsc::Sender<Command>,
    link: Arc<LeaderLink>,
    pin: Pin,
) -> Result<Follower, ZenohError> {
    let leader = config.follow.leader.clone().unwrap_or_default();
    let leader_domain = config
        .follow
        .leader_domain
        .clone()
        .unwrap_or_else(|| config.domain.clone());
    let z = ZenohConfig {
        listen: Vec::new(),
        connect: vec![leader.clone()],
        mode: ZenohMode::Peer,
        multicast_scouting: false,
        config: config.zenoh.config.clone(),
    };
    let session = zenoh::open(session_config(&z)?)
        .wait()
        .map_err(|e| ZenohError::Open(e.to_string()))?;
    let key = names::zenoh_log(&leader_domain, "*");
    let subscriber = session
        .declare_subscriber(key.as_str())
        .wait()
        .map_err(|e| ZenohError::Declare {
            key: key.clone(),
            detail: e.to_string(),
        })?;
    let stop = Arc::new(AtomicBool::new(false));
    let thread = {
        let stop = Arc::clone(&stop);
        let (session, domain, ipc_config) =
            (session.clone(), leader_domain.clone(), ipc_config.clone());
        std::thread::Builder::new()
            .name("sdm-follow".into())
            .spawn(move || {
                // iceoryx2 ports are not Send: the node is made on the thread that uses it.
                let mut follow = Following {
                    session,
                    prefix: format!("{}/{domain}/", names::ROOT),
                    domain,
                    registry,
                    commands,
                    node: local_node(&ipc_config),
                    tracks: HashMap::new(),
                    request_id: 0,
                    link,
                    was_connected: false,
                    last_warning: None,
                    pin,
                    other_warned: None,
                };
                follow.run(&subscriber, &stop);
            })
            .map_err(ZenohError::Thread)?
    };
    tracing::info!(leader = %leader, leader_domain = %leader_domain, "following the leader's memories");
    Ok(Follower {
        stop,
        thread: Some(thread),
        session,
    })
}

/// What the thread knows of one memory of the leader.
#[derive(Default)]
struct Track {
    /// The leader's newest durable record, as last heard.
    head: u64,
    /// The newest record handed to the replica's thread.
    sent: u64,
    /// The replica's newest durable record when the thread last looked, and when it moved.
    applied: u64,
    moved: Option<Instant>,
    /// When a seed was last asked for.
    seeding: Option<Instant>,
    /// Wakes the replica's thread.
    wake: Option<Notifier<ipc::Service>>,
}

struct Following {
    session: zenoh::Session,
    /// `sdm/<leader domain>/`.
    prefix: String,
    domain: String,
    registry: Registry,
    commands: mpsc::Sender<Command>,
    node: Option<Node<ipc::Service>>,
    tracks: HashMap<String, Track>,
    request_id: u64,
    /// Whether the leader is heard, for the daemon's status.
    link: Arc<LeaderLink>,
    /// What the log last said of the link, so that each change is logged once.
    was_connected: bool,
    last_warning: Option<Instant>,
    /// The leader this follower follows, by identity.
    pin: Pin,
    /// When another leader's words were last logged as ignored.
    other_warned: Option<Instant>,
}

/// The leader a follower follows: pinned to the first one it hears and kept in its data
/// directory, so that another daemon answering for the domain (a second leader, a leader
/// restored from elsewhere) can never make it delete or re-seed its copies.
pub(crate) struct Pin {
    pub(crate) leader: Option<LeaderId>,
    /// The data directory, where the pin is kept.
    pub(crate) dir: PathBuf,
}

impl Following {
    fn run(&mut self, subscriber: &Subscriber<FifoChannelHandler<Sample>>, stop: &AtomicBool) {
        let mut last_list: Option<Instant> = None;
        let mut last_check = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            match subscriber.recv_timeout(Duration::from_millis(20)) {
                Ok(Some(sample)) => self.on_sample(&sample),
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!(error = %e, "the leader's records can no longer be received");
                    return;
                }
            }
            if last_list.is_none_or(|t| t.elapsed() >= LIST_EVERY) {
                self.compare_lists();
                last_list = Some(Instant::now());
            }
            if last_check.elapsed() >= Duration::from_millis(50) {
                self.check_progress();
                self.log_link();
                last_check = Instant::now();
            }
        }
    }

    /// Logs the leader reached, lost, or not reached yet (at once after the first
    /// [`LEADER_SILENT_MS`](sdm_proto::replication::LEADER_SILENT_MS), then every
    /// [`WARN_EVERY`]): a follower that cannot reach its leader serves stale copies, and the
    /// operator must hear of it without asking.
    fn log_link(&mut self) {
        let now = super::hosted::unix_ms();
        let connected = self.link.connected(now);
        if connected {
            if !self.was_connected {
                tracing::info!(leader = %self.link.leader, leader_domain = %self.link.domain, "connected to the leader");
            }
            self.was_connected = true;
            self.last_warning = None;
            return;
        }
        let silent = self.link.silent_ms(now);
        if silent < sdm_proto::replication::LEADER_SILENT_MS {
            return;
        }
        if self.was_connected || self.last_warning.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
            tracing::warn!(
                leader = %self.link.leader,
                leader_domain = %self.link.domain,
                silent_ms = silent,
                "{}: the replicas are not updated (is the leader running with --zenoh-listen at that endpoint, and is its domain the --leader-domain given here?)",
                self.link.describe(now)
            );
            self.was_connected = false;
            self.last_warning = Some(Instant::now());
        }
    }

    fn on_sample(&mut self, sample: &Sample) {
        let key = sample.key_expr().as_str();
        let Some(memory) = key
            .strip_prefix(&self.prefix)
            .and_then(|r| r.strip_suffix("/log"))
        else {
            return;
        };
        let memory = memory.to_owned();
        let message = match ReplicaMessage::from_bytes(&sample.payload().to_bytes()) {
            Ok(m) if m.kind == ReplicaKind::Records => m,
            Ok(_) => return,
            Err(e) => {
                tracing::warn!(memory = %memory, error = %e, "a log publication from the leader is not understood");
                return;
            }
        };
        if !self.is_ours(message.leader) {
            return;
        }
        self.link.heard(super::hosted::unix_ms());
        let Some(end) = lookup(&self.registry, &memory) else {
            self.seed(&memory);
            return;
        };
        end.state
            .leader_unix_ms
            .store(super::hosted::unix_ms(), Ordering::Relaxed);
        let track = self.tracks.entry(memory.clone()).or_default();
        track.head = if message.first > message.last {
            // A heartbeat names the head exactly (lower than before only if the leader lost
            // records or its memory is new: then this copy has diverged).
            message.last
        } else {
            track.head.max(message.last)
        };
        end.state.leader_seq.store(track.head, Ordering::Relaxed);
        let applied = end.state.applied.load(Ordering::Relaxed);
        if applied > track.head {
            tracing::warn!(memory = %memory, applied, leader = track.head,
                "this copy is ahead of its leader (the leader lost records, or its memory is new); seeding it again");
            self.seed(&memory);
            return;
        }
        if message.first > message.last {
            return;
        }
        let expected = applied.max(track.sent) + 1;
        if message.first <= expected && message.last >= expected {
            track.sent = message.last;
            self.hand(&memory, &end, message.first, message.data);
        } else if message.first > expected {
            self.catch_up(&memory, &end, expected);
        }
    }

    /// Gives the replica's thread records and wakes it.
    fn hand(&mut self, memory: &str, end: &ReplicaEnd, first: u64, frames: Vec<u8>) {
        if end.records.send(Inbound { first, frames }).is_err() {
            return;
        }
        let track = self.tracks.entry(memory.to_owned()).or_default();
        if track.wake.is_none()
            && let Some(node) = &self.node
        {
            track.wake = MemoryServices::new(memory)
                .map_err(|e| e.to_string())
                .and_then(|s| super::remote::stream_wake(node, &s))
                .map_err(
                    |e| tracing::debug!(memory, error = %e, "no wake notifier for the replica"),
                )
                .ok();
        }
        if let Some(w) = &track.wake
            && w.notify().is_err()
        {
            track.wake = None;
        }
    }

    /// Asks the leader for the records from `from` on and hands them over, until the head.
    fn catch_up(&mut self, memory: &str, end: &ReplicaEnd, mut from: u64) {
        for _ in 0..CATCH_UP_ROUNDS {
            let Some(message) = self.ask(memory, from) else {
                return;
            };
            match message.kind {
                ReplicaKind::Records if message.first <= message.last => {
                    let track = self.tracks.entry(memory.to_owned()).or_default();
                    track.sent = track.sent.max(message.last);
                    track.moved = Some(Instant::now());
                    let last = message.last;
                    self.hand(memory, end, message.first, message.data);
                    from = last + 1;
                    let head = self.tracks.get(memory).map_or(0, |t| t.head);
                    if last >= head {
                        return;
                    }
                }
                ReplicaKind::Records => return,
                ReplicaKind::Snapshot => {
                    self.send_seed(memory, message.first, message.data);
                    return;
                }
                ReplicaKind::Error => {
                    tracing::warn!(
                        memory,
                        "the leader could not answer a catch-up: {}",
                        String::from_utf8_lossy(&message.data)
                    );
                    return;
                }
            }
        }
    }

    /// Whether a message comes from the followed leader. Another's is logged (at most every
    /// 30 s) and ignored; so is everything before a leader is pinned (by its token, see
    /// [`pin_a_serving_leader`](Self::pin_a_serving_leader): an isolated leader publishes
    /// too, and must not be the one pinned).
    fn is_ours(&mut self, leader: LeaderId) -> bool {
        match self.pin.leader {
            Some(ours) if ours == leader => true,
            Some(ours) => {
                if self
                    .other_warned
                    .is_none_or(|t| t.elapsed() >= Duration::from_secs(30))
                {
                    tracing::error!(
                        followed = %ours,
                        other = %leader,
                        leader_domain = %self.domain,
                        "another leader ({leader}) publishes domain {}: ignored, this follower follows {ours} and keeps its copies; to follow the other, stop sdmd, remove {} and start it again",
                        self.domain,
                        self.pin.dir.join(super::datadir::FOLLOWED_FILE).display()
                    );
                    self.other_warned = Some(Instant::now());
                }
                false
            }
            None => false,
        }
    }

    fn pin_to(&mut self, leader: LeaderId) {
        self.pin.leader = Some(leader);
        tracing::info!(leader = %leader, leader_domain = %self.domain, "following leader {leader}");
        if let Err(e) = super::datadir::write_followed_leader(&self.pin.dir, leader) {
            tracing::warn!(error = %e, "the followed leader's identity could not be kept on disk; it is pinned until sdmd stops");
        }
    }

    /// One catch-up question; `None` when the followed leader did not answer (another
    /// leader's answer is not taken).
    fn ask(&mut self, memory: &str, from: u64) -> Option<ReplicaMessage> {
        let key = names::zenoh_catchup(&self.domain, memory);
        let replies = self
            .session
            .get(key.as_str())
            .payload(CatchUp { from }.to_bytes().to_vec())
            .consolidation(ConsolidationMode::None)
            .timeout(ASK_TIMEOUT)
            .wait()
            .map_err(|e| tracing::debug!(memory, error = %e, "asking the leader failed"))
            .ok()?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply
                .result()
                .map_err(|e| tracing::debug!(memory, error = ?e, "the leader answered an error"))
            else {
                continue;
            };
            let Ok(message) = ReplicaMessage::from_bytes(&sample.payload().to_bytes()).map_err(
                |e| tracing::warn!(memory, error = %e, "a catch-up answer is not understood"),
            ) else {
                continue;
            };
            if self.is_ours(message.leader) {
                return Some(message);
            }
        }
        None
    }

    /// Asks the leader for its snapshot of `memory` and the control thread to serve it.
    fn seed(&mut self, memory: &str) {
        let track = self.tracks.entry(memory.to_owned()).or_default();
        if track.seeding.is_some_and(|t| t.elapsed() < SEED_PATIENCE) {
            return;
        }
        track.seeding = Some(Instant::now());
        match self.ask(memory, 0) {
            Some(m) if m.kind == ReplicaKind::Snapshot => self.send_seed(memory, m.first, m.data),
            Some(m) => {
                tracing::debug!(memory, kind = ?m.kind, "the leader sent no snapshot");
            }
            None => {}
        }
    }

    fn send_seed(&mut self, memory: &str, seq: u64, payload: Vec<u8>) {
        let track = self.tracks.entry(memory.to_owned()).or_default();
        track.seeding = Some(Instant::now());
        track.sent = seq;
        track.applied = seq;
        track.moved = Some(Instant::now());
        // The seeded memory gets new services: a notifier of the old ones wakes nobody.
        track.wake = None;
        let command = Command::Seed {
            memory: memory.to_owned(),
            seq,
            payload,
        };
        if self.commands.send(command).is_err() {
            tracing::debug!(memory, "the daemon is stopping; no seed");
        }
    }

    /// Replicas behind the leader that stopped moving ask for the rest; diverged ones are
    /// seeded again.
    fn check_progress(&mut self) {
        let ends: Vec<(String, ReplicaEnd)> = self
            .registry
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .iter()
            .map(|(m, e)| (m.clone(), e.clone()))
            .collect();
        for (memory, end) in ends {
            if end.state.diverged.swap(false, Ordering::Relaxed) {
                self.tracks.entry(memory.clone()).or_default().seeding = None;
                self.seed(&memory);
                continue;
            }
            let applied = end.state.applied.load(Ordering::Relaxed);
            let track = self.tracks.entry(memory.clone()).or_default();
            if applied != track.applied || track.moved.is_none() {
                track.applied = applied;
                track.moved = Some(Instant::now());
            }
            let stalled = track.moved.is_some_and(|t| t.elapsed() >= STALL);
            if track.head > applied && stalled {
                track.sent = applied;
                track.moved = Some(Instant::now());
                self.catch_up(&memory, &end, applied + 1);
            }
        }
    }

    /// Seeds the leader's memories that are not here and drops the ones it no longer has.
    fn compare_lists(&mut self) {
        let Some(theirs) = self.leader_memories() else {
            return;
        };
        let ours: Vec<String> = self
            .registry
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .keys()
            .cloned()
            .collect();
        for memory in &theirs {
            if !ours.contains(memory) {
                self.seed(memory);
            }
        }
        for memory in ours {
            if !theirs.contains(&memory) {
                self.tracks.remove(&memory);
                if self.commands.send(Command::Drop { memory }).is_err() {
                    return;
                }
            }
        }
    }

    /// Pins the one leader that serves the domain, when none is pinned yet: a leader with no
    /// memory publishes nothing to be pinned by. Two serving at once pin neither.
    fn pin_a_serving_leader(&mut self) {
        let pattern = names::zenoh_leader(&self.domain, "*");
        let Ok(replies) = self
            .session
            .liveliness()
            .get(pattern.as_str())
            .timeout(ASK_TIMEOUT)
            .wait()
        else {
            return;
        };
        let mut serving = HashSet::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Some(id) = LeaderId::from_token_key(&self.domain, sample.key_expr().as_str())
            {
                serving.insert(id);
            }
        }
        match serving.len() {
            0 => {}
            1 => {
                if let Some(id) = serving.into_iter().next() {
                    self.pin_to(id);
                }
            }
            n => {
                tracing::error!(leader_domain = %self.domain, "{n} leaders serve domain {}: this follower follows none of them until one is left", self.domain);
            }
        }
    }

    /// The followed leader's memories, or `None` if it did not answer (or none is pinned).
    fn leader_memories(&mut self) -> Option<HashSet<String>> {
        if self.pin.leader.is_none() {
            self.pin_a_serving_leader();
        }
        let ours = self.pin.leader?;
        self.request_id += 1;
        let mut request = Request::new(Op::ListMemories, self.request_id);
        // Not the daemon's 60 s default: an answer later than the question's own wait is
        // no use to anyone, and the leader's forwarder would hold it that long.
        request.timeout_ms = u32::try_from(ASK_TIMEOUT.as_millis()).unwrap_or(u32::MAX);
        // Its own key: only that leader answers there.
        let key = names::zenoh_leader_control(&self.domain, &ours.to_hex());
        let replies = self
            .session
            .get(key.as_str())
            .payload(request.as_bytes().to_vec())
            .consolidation(ConsolidationMode::None)
            .timeout(ASK_TIMEOUT)
            .wait()
            .ok()?;
        let reply = replies.recv().ok()?;
        let sample = reply.result().ok()?;
        let response = Response::from_bytes(&sample.payload().to_bytes()).ok()?;
        if response.status_code() != Ok(ErrorCode::Ok) {
            return None;
        }
        self.link.heard(super::hosted::unix_ms());
        Some(
            response
                .names()
                .iter()
                .filter_map(|n| n.as_str().ok().map(str::to_owned))
                .collect(),
        )
    }
}
