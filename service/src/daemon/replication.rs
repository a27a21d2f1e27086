//! What a memory's thread shares with replication (DESIGN.md §12): a leader's feed of
//! durable log records to its Zenoh bridge, and a follower's link from its replication
//! thread. The Zenoh side lives in `leader.rs` and `follow.rs`; this file has no Zenoh in it,
//! so that a memory's thread is the same with the feature on or off.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError, mpsc};

use sdm_proto::{MEMORY_ROLE_REPLICA, WireStats};

/// What a leader's memory thread tells the Zenoh bridge.
#[derive(Debug)]
pub(crate) enum FeedEvent {
    /// The memory is served from `dir`; its newest durable record is `head`.
    Serving {
        memory: String,
        dir: PathBuf,
        head: u64,
    },
    /// Records `first..=last` became durable, framed as in the log.
    Records {
        memory: String,
        first: u64,
        last: u64,
        frames: Vec<u8>,
    },
    /// The memory is no longer served here.
    Gone { memory: String },
}

/// Records waiting for the bridge, per daemon. When the bridge falls this far behind, a
/// batch is dropped rather than stalling the memory; followers find the gap and ask for the
/// records from the log.
pub(crate) const FEED_CAPACITY: usize = 4096;

/// A memory thread's end of the feed.
pub(crate) type Feed = mpsc::SyncSender<FeedEvent>;

/// Sends without waiting: a full or closed feed loses the event (see [`FEED_CAPACITY`]).
pub(crate) fn offer(feed: &Feed, event: FeedEvent) {
    match feed.try_send(event) {
        Ok(()) => {}
        Err(mpsc::TrySendError::Full(_)) => {
            tracing::debug!("the replication feed is full; followers will catch up from the log");
        }
        Err(mpsc::TrySendError::Disconnected(_)) => {}
    }
}

/// A follower's view of one replica, shared by its memory's thread and the replication
/// thread.
#[derive(Debug, Default)]
pub(crate) struct ReplicaState {
    /// The newest record applied and durable here.
    pub(crate) applied: AtomicU64,
    /// The leader's newest durable record, as last heard.
    pub(crate) leader_seq: AtomicU64,
    /// When the leader was last heard of (ms since the Unix epoch).
    pub(crate) leader_unix_ms: AtomicU64,
    /// The copy can no longer follow the leader's records: it must be seeded again.
    pub(crate) diverged: AtomicBool,
}

impl ReplicaState {
    /// Fills the replica's part of its statistics.
    pub(crate) fn fill(&self, s: &mut WireStats) {
        s.role = MEMORY_ROLE_REPLICA;
        s.leader_seq = self.leader_seq.load(Ordering::Relaxed);
        s.leader_unix_ms = self.leader_unix_ms.load(Ordering::Relaxed);
    }
}

/// Leader records for a replica's thread to apply.
#[derive(Debug)]
pub(crate) struct Inbound {
    pub(crate) first: u64,
    pub(crate) frames: Vec<u8>,
}

/// The memory thread's end of a replica's link.
#[derive(Debug)]
pub(crate) struct ReplicaLink {
    pub(crate) records: mpsc::Receiver<Inbound>,
    pub(crate) state: Arc<ReplicaState>,
}

/// The replication thread's end of a replica's link.
#[derive(Debug, Clone)]
pub(crate) struct ReplicaEnd {
    pub(crate) records: mpsc::Sender<Inbound>,
    pub(crate) state: Arc<ReplicaState>,
}

/// Makes both ends of a replica's link; `applied` is the copy's newest record.
pub(crate) fn link(applied: u64) -> (ReplicaLink, ReplicaEnd) {
    let (tx, rx) = mpsc::channel();
    let state = Arc::new(ReplicaState::default());
    state.applied.store(applied, Ordering::Relaxed);
    (
        ReplicaLink {
            records: rx,
            state: Arc::clone(&state),
        },
        ReplicaEnd { records: tx, state },
    )
}

/// The replicas a follower serves, by name: kept by the control thread, read by the
/// replication thread.
pub(crate) type Registry = Arc<Mutex<HashMap<String, ReplicaEnd>>>;

/// One replica's end, if it is served.
pub(crate) fn lookup(registry: &Registry, memory: &str) -> Option<ReplicaEnd> {
    registry
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .get(memory)
        .cloned()
}

/// What the replication thread asks of the control thread, which owns the memories.
#[derive(Debug)]
pub(crate) enum Command {
    /// Serve `memory` from the leader's snapshot after operation `seq`, replacing any copy.
    Seed {
        memory: String,
        seq: u64,
        payload: Vec<u8>,
    },
    /// The leader no longer has `memory`: drop the copy and its data.
    Drop { memory: String },
}

/// Whether a follower hears its leader, shared by its replication thread (which hears it) and
/// the control thread (which reports it in `Status`, `sdmctl status` and systemd's `STATUS=`).
#[derive(Debug)]
pub(crate) struct LeaderLink {
    /// The leader's endpoint and domain, for messages.
    pub(crate) leader: String,
    pub(crate) domain: String,
    /// When the leader was last heard, ms since the Unix epoch; 0 = never.
    heard_unix_ms: AtomicU64,
    /// When following began.
    since_unix_ms: u64,
}

impl LeaderLink {
    pub(crate) fn new(leader: String, domain: String, since_unix_ms: u64) -> Self {
        Self {
            leader,
            domain,
            heard_unix_ms: AtomicU64::new(0),
            since_unix_ms,
        }
    }

    /// The leader answered or published something just now.
    pub(crate) fn heard(&self, now_unix_ms: u64) {
        self.heard_unix_ms.store(now_unix_ms, Ordering::Relaxed);
    }

    /// When the silence began: the last word from the leader, or the start if it never spoke.
    pub(crate) fn silent_since_unix_ms(&self) -> u64 {
        match self.heard_unix_ms.load(Ordering::Relaxed) {
            0 => self.since_unix_ms,
            t => t,
        }
    }

    /// How long the leader has been silent at `now_unix_ms`.
    pub(crate) fn silent_ms(&self, now_unix_ms: u64) -> u64 {
        now_unix_ms.saturating_sub(self.silent_since_unix_ms())
    }

    /// Whether the leader has been heard within [`LEADER_SILENT_MS`](sdm_proto::replication::LEADER_SILENT_MS).
    pub(crate) fn connected(&self, now_unix_ms: u64) -> bool {
        self.heard_unix_ms.load(Ordering::Relaxed) != 0
            && self.silent_ms(now_unix_ms) < sdm_proto::replication::LEADER_SILENT_MS
    }

    /// One line for `STATUS=` and the log.
    pub(crate) fn describe(&self, now_unix_ms: u64) -> String {
        if self.connected(now_unix_ms) {
            format!(
                "following {} (domain {}): connected",
                self.leader, self.domain
            )
        } else if self.heard_unix_ms.load(Ordering::Relaxed) == 0 {
            format!(
                "following {} (domain {}): not connected since the start, {:.1} s ago",
                self.leader,
                self.domain,
                self.silent_ms(now_unix_ms) as f64 / 1000.0
            )
        } else {
            format!(
                "following {} (domain {}): not connected, last heard {:.1} s ago",
                self.leader,
                self.domain,
                self.silent_ms(now_unix_ms) as f64 / 1000.0
            )
        }
    }
}
