//! One memory served by the daemon: its durable store, its ports and its request handling.
//!
//! A storage failure never takes the daemon down: the memory it happened to turns *failed*
//! (every request but `Hello` and `Stats` is answered `storage-failure`, stats say so), and
//! the daemon's other memories carry on. A failed memory reopens itself from its files with a
//! growing wait ([`Hosted::revive`]) until the storage works again — or, with
//! `on_storage_failure = "exit"`, the daemon exits for its service manager to restart it. A
//! failed optional snapshot is only counted and retried, because the log still holds
//! everything.

mod barrier;
mod stream;

use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use iceoryx2::identifiers::UniqueClientId;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use sdm_proto::prelude::*;

use super::config::{FsyncMode, OnStorageFailure};
use super::convert::{config_to_spec, state_from_wire, write_refusal};
use super::inbox::Inbox;
use super::pacer::Pacer;
use super::ports::{Incoming, PortError, RpcPorts, StreamPorts};
use super::readers::{Cost, ReadPool, predict_on};
use super::replication::{Feed, FeedEvent, ReplicaLink, offer};
use super::streams::Streams;
use crate::durability::{
    ApplyError, DurableMemory, FsStorage, ObserveError, RecoveryOptions, SnapshotWriteError,
};
use crate::engine::Scratch;

/// Counters that are not part of the memory itself.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct Counters {
    pub(crate) predictions: u64,
    pub(crate) stream_samples: u64,
    pub(crate) stream_gaps: u64,
    pub(crate) stream_lost: u64,
    pub(crate) stream_refused: u64,
    pub(crate) duplicates: u64,
    pub(crate) errors_refused: u64,
    pub(crate) requests: u64,
    pub(crate) snapshot_failures: u64,
}

/// What the daemon knows about itself, for `Hello` answers on a memory's service.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DaemonFacts {
    pub(crate) info: WireInfo,
}

/// A barrier (`Flush`, `EndSequence`) waiting for samples that have not arrived yet.
struct Parked {
    incoming: Incoming,
    request: Request,
    deadline: Instant,
}

/// How long a barrier may wait for its samples at most, whatever the client says.
const MAX_BARRIER_WAIT: Duration = Duration::from_secs(60);
/// Barriers waiting at once per memory; more are answered `busy`.
const MAX_PARKED: usize = 64;
/// Requests taken per round; more wait for the next round.
const MAX_BATCH: usize = 64;

/// What one round of [`Hosted::serve`] does besides taking the requests.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Round {
    /// Sync the log whether or not an answer waits for it (the batch window has passed).
    pub(crate) sync: bool,
    /// Drain the stream even if no request came; it is always drained before a request.
    pub(crate) stream: bool,
    /// Tell the pacer when requests arrived (it is only asked by a thread that sleeps).
    pub(crate) pace: bool,
}

impl Round {
    /// A round that looks at everything.
    pub(crate) const FULL: Round = Round {
        sync: false,
        stream: true,
        pace: true,
    };
}
/// Stream samples applied per round.
const MAX_STREAM_ROUND: usize = 1024;
/// Rounds of [`MAX_STREAM_ROUND`] a barrier drains before it decides what has arrived: every
/// publisher's buffer ([`qos::STREAM_BUFFER`] samples) many times over.
const MAX_BARRIER_DRAIN_ROUNDS: usize = 16;
/// The first retry of a failed snapshot; each further failure doubles it, up to the maximum.
const SNAPSHOT_RETRY_FIRST: Duration = Duration::from_secs(1);
const SNAPSHOT_RETRY_MAX: Duration = Duration::from_secs(300);
/// The first attempt to reopen a failed memory; each further failure doubles the wait, up to
/// the maximum.
const REVIVE_FIRST: Duration = Duration::from_secs(1);
const REVIVE_MAX: Duration = Duration::from_secs(60);

/// Why a snapshot was not written.
#[derive(Debug)]
pub(crate) enum SnapshotFailed {
    /// The snapshot file could not be written; the memory keeps serving and it is retried.
    Retry(String),
    /// The memory failed (its log could not be synced).
    Failed(String),
}

impl std::fmt::Display for SnapshotFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SnapshotFailed::Retry(m) | SnapshotFailed::Failed(m) => f.write_str(m),
        }
    }
}

/// A memory with everything it needs to serve requests.
pub(crate) struct Hosted {
    pub(crate) name: String,
    pub(crate) wire_name: WireName,
    /// Whether an acknowledged write waits for the log to be synced.
    pub(crate) fsync: FsyncMode,
    pub(crate) store: DurableMemory<FsStorage>,
    pub(crate) rpc: RpcPorts,
    pub(crate) stream: StreamPorts,
    pub(crate) counters: Counters,
    streams: Streams,
    /// Answers that must wait until the log is synced (acknowledged writes, flushes).
    deferred: Vec<(Incoming, Response)>,
    /// Barriers waiting for their samples.
    parked: Vec<Parked>,
    /// The requests of the current round (kept to reuse its allocation).
    batch: Vec<Incoming>,
    /// The predictions in a row of the current round (kept to reuse its allocation).
    run: Vec<Incoming>,
    /// The clients' request rhythms: when the next request of a controller is due.
    pub(crate) pacer: Pacer<UniqueClientId>,
    /// Why the memory failed; `None` while it serves.
    pub(crate) failed: Option<String>,
    /// What a storage failure leads to.
    pub(crate) on_failure: OnStorageFailure,
    /// When a failed memory is next reopened, and the wait after that.
    revive_at: Option<(Instant, Duration)>,
    /// The highest sequence id handed out by `NewSequence` in this process.
    handed_out: Option<u32>,
    pub(crate) loaded: Instant,
    pub(crate) last_snapshot: Instant,
    pub(crate) snapshot_unix_ms: u64,
    /// When a failed snapshot is tried again, and the wait after that.
    pub(crate) snapshot_retry: Option<(Instant, Duration)>,
    refused_logged: u64,
    /// Samples held back for owed ones, for rationing the log.
    held_logged: u64,
    /// A leader's feed of durable records to its followers (sdmd serving over Zenoh).
    feed: Option<Feed>,
    /// Requests handed over by the Zenoh bridge (sdmd serving over Zenoh).
    inbox: Option<Inbox>,
    /// A follower's link: the memory is a read-only copy of the leader's.
    replica: Option<ReplicaLink>,
    /// Leader records applied but not yet synced.
    replica_unsynced: bool,
    /// The daemon's read threads (`read_threads` > 1), for runs of predictions.
    pub(crate) readers: Option<Arc<ReadPool>>,
    /// The recent engine time per prediction, which decides whether a run is split.
    cost: Cost,
    /// Whether the log has said that this memory's reads were split.
    split_logged: bool,
    /// This thread's buffers for the predictions it computes alone.
    scratch: Scratch,
    /// The memory's heap bytes as last counted, with the applied record and the location
    /// count they were counted at. Counting walks the search structures (every k-d tree
    /// leaf), and the statistics are published after every round of requests: uncached it
    /// was 7 % of a spinning memory thread's time at 10 000 locations, and it delayed the
    /// next request of a closed loop. Reads change neither key nor the bytes.
    memory_bytes: std::cell::Cell<Option<((u64, usize), u64)>>,
    /// The client ports connected when the statistics were last computed (after every
    /// round of work, and every tick): counting them costs about as much as a receive.
    known_clients: std::cell::Cell<u32>,
}

/// The two wake listeners of a memory, owned apart from it (the WaitSet borrows them).
pub(crate) struct Wakers {
    pub(crate) rpc: Listener<ipc::Service>,
    pub(crate) stream: Listener<ipc::Service>,
}

pub(crate) fn unix_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

impl Hosted {
    /// Opens the ports of a loaded memory.
    pub(crate) fn new(
        node: &Node<ipc::Service>,
        name: &str,
        store: DurableMemory<FsStorage>,
        fsync: FsyncMode,
        limits: qos::Limits,
    ) -> Result<(Self, Wakers), PortError> {
        let services = MemoryServices::new(name)?;
        let (rpc, rpc_wake) = RpcPorts::create(node, &services.rpc, limits)?;
        let (stream, stream_wake) = StreamPorts::create(node, &services, limits)?;
        let now = Instant::now();
        Ok((
            Self {
                name: name.to_owned(),
                wire_name: services.memory,
                fsync,
                store,
                rpc,
                stream,
                counters: Counters::default(),
                streams: Streams::default(),
                deferred: Vec::new(),
                parked: Vec::new(),
                batch: Vec::with_capacity(MAX_BATCH),
                run: Vec::with_capacity(MAX_BATCH),
                pacer: Pacer::default(),
                failed: None,
                on_failure: OnStorageFailure::Retry,
                revive_at: None,
                handed_out: None,
                loaded: now,
                last_snapshot: now,
                snapshot_unix_ms: 0,
                snapshot_retry: None,
                refused_logged: 0,
                held_logged: 0,
                feed: None,
                inbox: None,
                replica: None,
                replica_unsynced: false,
                readers: None,
                cost: Cost::default(),
                split_logged: false,
                scratch: Scratch::default(),
                memory_bytes: std::cell::Cell::new(None),
                known_clients: std::cell::Cell::new(u32::MAX),
            },
            Wakers {
                rpc: rpc_wake,
                stream: stream_wake,
            },
        ))
    }

    /// Makes this memory a leader's: every record, once durable, goes to `feed`.
    pub(crate) fn lead(&mut self, feed: Feed) {
        self.store.enable_tap();
        offer(
            &feed,
            FeedEvent::Serving {
                memory: self.name.clone(),
                dir: self.store.dir().to_path_buf(),
                head: self.store.durable_seq(),
            },
        );
        self.feed = Some(feed);
    }

    /// Also serves the requests that the Zenoh bridge puts into `inbox`.
    pub(crate) fn serve_remote(&mut self, inbox: Inbox) {
        self.inbox = Some(inbox);
    }

    /// Makes this memory a read-only copy that applies the leader's records from `link`.
    pub(crate) fn follow(&mut self, link: ReplicaLink) {
        self.replica = Some(link);
    }

    /// Tells the feed that the memory is no longer served.
    pub(crate) fn leave(&mut self) {
        if let Some(feed) = self.feed.take() {
            offer(
                &feed,
                FeedEvent::Gone {
                    memory: self.name.clone(),
                },
            );
        }
    }

    /// Applies the leader's records that arrived. Returns whether any did.
    fn apply_replicated(&mut self) -> bool {
        // Taken out for the round: failing the memory needs all of it.
        let Some(link) = self.replica.take() else {
            return false;
        };
        let mut busy = false;
        while let Ok(inbound) = link.records.try_recv() {
            busy = true;
            if self.failed.is_some() {
                continue;
            }
            match self.store.apply_frames(inbound.first, &inbound.frames) {
                Ok(done) => {
                    self.replica_unsynced |= done.applied > 0;
                    if let Some(next) = done.gap {
                        tracing::debug!(memory = %self.name, next, first = inbound.first,
                            "leader records beyond the next one; the replication thread asks for the missing ones");
                    }
                }
                Err(ApplyError::Damaged(d)) => {
                    tracing::warn!(memory = %self.name, damage = %d, "damaged leader records dropped; they are asked for again");
                }
                Err(e @ ApplyError::Diverged { .. }) => {
                    tracing::error!(memory = %self.name, error = %e, "this copy is seeded again from the leader's snapshot");
                    link.state
                        .diverged
                        .store(true, std::sync::atomic::Ordering::Relaxed);
                }
                Err(ApplyError::Poisoned(p)) => {
                    self.fail(&format!("its storage failed earlier: {}", p.cause()));
                }
            }
        }
        self.replica = Some(link);
        busy
    }

    /// Serves one round: the requests waiting now and the stream, then the barriers whose
    /// samples have arrived. The stream is drained after the requests are taken and before
    /// any of them but a prediction is handled, so that a write, a flush or an end of
    /// sequence sees every sample sent before it; a round of predictions alone drains it
    /// after answering them. Answers that promise durability are sent
    /// after one sync of the log (group commit). Returns whether anything was done; the
    /// caller repeats while it is.
    pub(crate) fn serve(&mut self, facts: &DaemonFacts, round: Round) -> bool {
        let mut busy = self.apply_replicated();
        // Everything waiting is taken first and answered after: a client has at most a few
        // requests in flight, so each round holds every waiting client once. Answering while
        // receiving would let the clients that iceoryx2 looks at first re-ask before the
        // others are reached, and starve them (measured: 16 responses in 30 s for one of 16
        // clients, 700 000 for another).
        // A client alone can starve nobody: its request is answered at once, without first
        // the receive that finds no other (a quarter of a microsecond of its round trip,
        // measured). The count is the one of the last statistics, which are computed after
        // every round of work: a second client is seen by the round after its first request.
        let mut batch = std::mem::take(&mut self.batch);
        let alone = self.known_clients.get() <= 1 && self.inbox.is_none();
        while batch.len() < MAX_BATCH {
            match self.rpc.server.receive() {
                Ok(Some(incoming)) => {
                    batch.push(Incoming::Local(incoming));
                    if alone {
                        break;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(memory = %self.name, error = ?e, "receiving a request failed");
                    break;
                }
            }
        }
        // Remote requests share the round with the local ones, and its bound.
        while batch.len() < MAX_BATCH
            && let Some(remote) = self.inbox.as_ref().and_then(Inbox::take)
        {
            batch.push(Incoming::Remote(remote));
        }
        busy |= !batch.is_empty();
        // The stream after the requests: a sample sent before a request was in its queue
        // when the request was taken, so it is applied before the request is handled.
        // Drained before the requests were taken, the samples that came between the two
        // were applied after the round's writes (`a_spinning_daemon_learns_and_answers_what_
        // a_sleeping_one_does` caught it). A prediction promises nothing about samples on
        // their way (a client that wants its streamed states read flushes first), so a round
        // of predictions alone is answered first and looks at the stream after, if it is
        // the stream's turn: the look costs a client's round trip about a tenth of a
        // microsecond.
        let ordered = batch
            .iter()
            .any(|incoming| incoming.payload().op != Op::Predict.code());
        if ordered {
            busy |= self.drain_stream();
        }
        if round.pace && !batch.is_empty() {
            let now = Instant::now();
            // Only local clients are anticipated: a remote one's rhythm is the network's.
            for origin in batch.iter().filter_map(Incoming::origin) {
                self.pacer.arrived(origin, now);
            }
        }
        // Predictions in a row (no write between them) read one state of the memory: they
        // may be computed together, by several threads, and answered in order after.
        let mut run = std::mem::take(&mut self.run);
        for incoming in batch.drain(..) {
            if self.readers.is_some() && incoming.payload().op == Op::Predict.code() {
                run.push(incoming);
                continue;
            }
            self.answer_run(&mut run, facts);
            self.handle(incoming, facts, None);
        }
        self.answer_run(&mut run, facts);
        self.run = run;
        self.batch = batch;
        if round.stream && !ordered {
            busy |= self.drain_stream();
        }
        if !self.parked.is_empty() {
            self.check_parked();
        }
        if self.failed.is_some() {
            return busy;
        }
        if !self.deferred.is_empty() || round.sync || self.replica_unsynced {
            self.sync();
        } else if self.store.buffered_bytes() > 0 {
            // Into the page cache at once: a crash of this process (kill -9) then loses
            // nothing it applied; only a power loss can take what is not yet synced.
            if let Err(e) = self.store.flush() {
                self.fail(&format!("writing the write-ahead log failed: {e}"));
            }
        }
        busy
    }

    /// Syncs the log and sends the answers that waited for it; a failure fails the memory.
    pub(crate) fn sync(&mut self) {
        if self.failed.is_some() {
            return;
        }
        let result = self.store.sync();
        let deferred = std::mem::take(&mut self.deferred);
        match result {
            Ok(durable) => {
                self.replica_unsynced = false;
                if let Some(link) = &self.replica {
                    link.state
                        .applied
                        .store(durable, std::sync::atomic::Ordering::Relaxed);
                }
                if let Some(feed) = &self.feed
                    && let Some((first, last, frames)) = self.store.take_durable_records()
                {
                    let memory = self.name.clone();
                    offer(
                        feed,
                        FeedEvent::Records {
                            memory,
                            first,
                            last,
                            frames,
                        },
                    );
                }
                for (incoming, mut response) in deferred {
                    if response.op == Op::Flush.code() {
                        response.stats = self.stats();
                    }
                    self.rpc.answer(incoming, &response);
                }
            }
            Err(e) => {
                self.deferred = deferred;
                self.fail(&format!("the write-ahead log could not be synced: {e}"));
            }
        }
    }

    /// Puts the memory into the failed state: nothing more is acknowledged, waiting answers
    /// get `storage-failure`, the other memories are not affected.
    pub(crate) fn fail(&mut self, detail: &str) {
        if self.failed.is_none() {
            match self.on_failure {
                OnStorageFailure::Retry => {
                    tracing::error!(memory = %self.name, "{detail}; the memory is failed: it refuses all work and reopens itself from its files in {} s, then with a growing wait, until the storage works (its other memories keep serving)", REVIVE_FIRST.as_secs());
                    self.revive_at = Some((Instant::now() + REVIVE_FIRST, REVIVE_FIRST));
                }
                OnStorageFailure::Exit => {
                    tracing::error!(memory = %self.name, "{detail}; the memory is failed and sdmd exits with status 1 (on_storage_failure = \"exit\") for its service manager to restart it");
                }
            }
            self.failed = Some(detail.to_owned());
        }
        let message = format!("memory {} failed: {detail}", self.name);
        for (incoming, _) in std::mem::take(&mut self.deferred) {
            let r = incoming
                .payload()
                .refuse(ErrorCode::StorageFailure, &message);
            self.rpc.answer(incoming, &r);
        }
        for p in std::mem::take(&mut self.parked) {
            let r = p.request.refuse(ErrorCode::StorageFailure, &message);
            self.rpc.answer(p.incoming, &r);
        }
    }

    fn refuse(&mut self, incoming: Incoming, code: ErrorCode, message: &str) {
        self.counters.errors_refused += 1;
        let response = incoming.payload().refuse(code, message);
        self.rpc.answer(incoming, &response);
    }

    /// Answers a run of predictions (see [`Hosted::serve`]): split over the read threads
    /// when that is worth it, in order either way.
    fn answer_run(&mut self, run: &mut Vec<Incoming>, facts: &DaemonFacts) {
        let split = match &self.readers {
            Some(pool) if self.failed.is_none() && pool.worth_splitting(run.len(), self.cost) => {
                Some(Arc::clone(pool))
            }
            _ => None,
        };
        let Some(pool) = split else {
            for incoming in run.drain(..) {
                self.handle(incoming, facts, None);
            }
            return;
        };
        if !self.split_logged {
            self.split_logged = true;
            tracing::info!(
                memory = %self.name,
                threads = pool.threads(),
                waiting = run.len(),
                "several predictions waited at once: computing them on the read threads"
            );
        }
        let requests: Vec<&Request> = run.iter().map(Incoming::payload).collect();
        let answers = pool.predict_all(self.store.memory(), &requests);
        for (incoming, answer) in run.drain(..).zip(answers) {
            self.handle(incoming, facts, Some(answer));
        }
    }

    /// Answers one request; `computed` is a prediction's answer computed beforehand
    /// (by [`Hosted::answer_run`]) from the memory as it is now.
    fn handle(
        &mut self,
        incoming: Incoming,
        facts: &DaemonFacts,
        computed: Option<Result<WirePrediction, Refusal>>,
    ) {
        self.counters.requests += 1;
        // Read where it lies: a prediction needs a few of the request's 18 cache lines, and
        // copying it whole fetched every one from the client's core.
        let request = incoming.payload();
        let op = match request.validate_envelope_on(&self.wire_name) {
            Ok(op) => op,
            Err(r) => return self.refuse(incoming, r.code, &r.message),
        };
        if !op.served_on_memory() {
            let msg = format!(
                "{op} is served on {}, not on a memory's service",
                names::CONTROL
            );
            return self.refuse(incoming, ErrorCode::InvalidRequest, &msg);
        }
        // Hello too: a request that names another memory was meant for another service, and
        // answering it from this one would tell its sender that memory exists.
        if request.memory != self.wire_name {
            let msg = match request.memory.as_str() {
                Ok(other) => format!(
                    "a request for memory {other:?} arrived on the service of {}",
                    self.name
                ),
                Err(_) if request.memory.len == 0 => format!(
                    "{op} names no memory; on the service of {0} every request names {0}",
                    self.name
                ),
                Err(e) => format!("{op}: {e}"),
            };
            return self.refuse(incoming, ErrorCode::InvalidRequest, &msg);
        }
        if let Some(detail) = &self.failed
            && !matches!(op, Op::Hello | Op::Stats)
        {
            let msg = format!("memory {} failed: {detail}", self.name);
            return self.refuse(incoming, ErrorCode::StorageFailure, &msg);
        }
        if self.replica.is_some()
            && matches!(
                op,
                Op::Write | Op::Flush | Op::EndSequence | Op::NewSequence
            )
        {
            let msg = format!(
                "memory {} is a read-only replica (sdmd --follow); write to its leader",
                self.name
            );
            return self.refuse(incoming, ErrorCode::ReadOnly, &msg);
        }
        let mut response = request.reply();
        match op {
            Op::Hello => {
                response.info = facts.info;
                response.stats = self.stats();
            }
            Op::Predict => {
                let answer = match computed {
                    Some(answer) => answer,
                    None => predict_on(self.store.memory(), request, &mut self.scratch),
                };
                match answer {
                    Ok(p) => {
                        self.counters.predictions += 1;
                        self.cost.record(p.engine_ns);
                        response.prediction = p;
                    }
                    Err(r) => return self.refuse(incoming, r.code, &r.message),
                }
            }
            Op::Write => {
                let state = match state_from_wire(&request.state, self.store.memory().joint_count())
                {
                    Ok(s) => s,
                    Err(r) => return self.refuse(incoming, r.code, &r.message),
                };
                // A client resends a write whose answer it lost in a daemon restart; the
                // sequence's last state being exactly this one means it was applied already.
                let duplicate = self.store.memory().last_state(state.seq_id) == Some(&state);
                // The answer says which it was (LAYOUT.md, `Write`): 1 applied, 0 a repeat.
                response.report.applied = u64::from(!duplicate);
                if duplicate {
                    self.counters.duplicates += 1;
                } else {
                    match self.store.observe(&state) {
                        Ok(_) => {}
                        Err(ObserveError::Refused(e)) => {
                            let r = write_refusal(&e);
                            return self.refuse(incoming, r.code, &r.message);
                        }
                        Err(ObserveError::Poisoned(p)) => {
                            let detail = format!("its storage failed earlier: {}", p.cause());
                            self.fail(&detail);
                            return self.refuse(incoming, ErrorCode::StorageFailure, &detail);
                        }
                    }
                }
                if self.fsync == FsyncMode::Always {
                    self.deferred.push((incoming, response));
                    return;
                }
            }
            Op::Stats => response.stats = self.stats(),
            Op::Snapshot => {
                // The snapshot covers everything applied; sync first so that the answer's
                // sequence numbers are all durable.
                self.sync();
                match self.snapshot() {
                    Ok(()) => response.stats = self.stats(),
                    Err(e) => {
                        return self.refuse(incoming, ErrorCode::StorageFailure, &e.to_string());
                    }
                }
            }
            Op::NewSequence => {
                let above = self.store.memory().max_seq_id().max(self.handed_out);
                match above.map_or(Some(1), |s| s.checked_add(1)) {
                    Some(id) => {
                        self.handed_out = Some(id);
                        response.seq_id = id;
                    }
                    None => {
                        return self.refuse(
                            incoming,
                            ErrorCode::LimitReached,
                            "every sequence id up to 4294967295 is taken",
                        );
                    }
                }
            }
            Op::Flush | Op::EndSequence => {
                let request = *request;
                return self.barrier(incoming, request);
            }
            Op::Status | Op::ListMemories | Op::CreateMemory | Op::DropMemory => {
                // Excluded by served_on_memory above; answered rather than dropped regardless.
                response = request.refuse(ErrorCode::InvalidRequest, "not served here");
            }
        }
        self.rpc.answer(incoming, &response);
    }

    /// Writes a snapshot now. A snapshot file that cannot be written is counted and retried
    /// later (with a growing wait); a log that cannot be synced fails the memory.
    pub(crate) fn snapshot(&mut self) -> Result<(), SnapshotFailed> {
        if let Some(detail) = &self.failed {
            return Err(SnapshotFailed::Failed(format!(
                "memory {} failed: {detail}",
                self.name
            )));
        }
        match self.store.snapshot() {
            Ok(_) => {
                self.last_snapshot = Instant::now();
                self.snapshot_unix_ms = unix_ms();
                self.snapshot_retry = None;
                Ok(())
            }
            Err(SnapshotWriteError::NotWritten(f)) => {
                self.counters.snapshot_failures += 1;
                let wait = self.snapshot_retry.map_or(SNAPSHOT_RETRY_FIRST, |(_, w)| {
                    (w * 2).min(SNAPSHOT_RETRY_MAX)
                });
                self.snapshot_retry = Some((Instant::now() + wait, wait));
                let msg = format!(
                    "memory {}: the snapshot could not be written ({f}); the log keeps every write, retrying in {} s",
                    self.name,
                    wait.as_secs()
                );
                tracing::warn!("{msg}");
                Err(SnapshotFailed::Retry(msg))
            }
            Err(SnapshotWriteError::Encode(e)) => {
                self.counters.snapshot_failures += 1;
                Err(SnapshotFailed::Retry(format!(
                    "memory {}: the snapshot could not be encoded: {e}",
                    self.name
                )))
            }
            Err(e) => {
                let detail = format!("writing a snapshot failed: {e}");
                self.fail(&detail);
                Err(SnapshotFailed::Failed(detail))
            }
        }
    }

    /// The memory's state code on the wire.
    pub(crate) fn state_code(&self) -> u32 {
        if self.failed.is_some() {
            MemoryState::Failed.code()
        } else {
            MemoryState::Serving.code()
        }
    }

    /// The memory's heap bytes (locations × [`Memory::bytes_per_location`]), counted again
    /// only when a record was applied since the last count.
    ///
    /// [`Memory::bytes_per_location`]: crate::engine::Memory::bytes_per_location
    fn memory_bytes(&self) -> u64 {
        let memory = self.store.memory();
        let key = (self.store.applied_seq(), memory.len());
        match self.memory_bytes.get() {
            Some((at, bytes)) if at == key => bytes,
            _ => {
                let bytes = (memory.len() * memory.bytes_per_location()) as u64;
                self.memory_bytes.set(Some((key, bytes)));
                bytes
            }
        }
    }

    /// The memory's statistics on the wire.
    pub(crate) fn stats(&self) -> WireStats {
        let memory = self.store.memory();
        let config = memory.config();
        let history = memory.history();
        let mut s = WireStats::zeroed();
        s.locations = memory.len() as u64;
        s.capacity = u64::from(config.capacity);
        s.writes = history.writes;
        s.merged = history.merged;
        s.predictions = self.counters.predictions;
        s.stream_samples = self.counters.stream_samples;
        s.stream_gaps = self.counters.stream_gaps;
        s.stream_lost = self.counters.stream_lost;
        s.stream_refused = self.counters.stream_refused;
        s.duplicates = self.counters.duplicates;
        s.snapshot_failures = self.counters.snapshot_failures;
        s.errors_refused = self.counters.errors_refused;
        s.wal_records = self
            .store
            .applied_seq()
            .saturating_sub(self.store.snapshot_seq());
        s.applied_seq = self.store.applied_seq();
        s.durable_seq = self.store.durable_seq();
        s.snapshot_seq = self.store.snapshot_seq();
        s.snapshot_unix_ms = self.snapshot_unix_ms;
        s.uptime_ms = u64::try_from(self.loaded.elapsed().as_millis()).unwrap_or(u64::MAX);
        s.memory_bytes = self.memory_bytes();
        s.address_bits = match config.mode {
            crate::engine::Mode::Arithmetic => 0,
            _ => config.address_bits(),
        };
        s.streams = u32::try_from(self.streams.len()).unwrap_or(u32::MAX);
        s.clients = self.rpc.clients();
        self.known_clients.set(s.clients);
        s.publishers = self.stream.publishers();
        s.state = self.state_code();
        s.max_step_limit = memory.max_step_limit().unwrap_or(f64::NAN);
        s.spec = config_to_spec(config);
        s.derived = super::convert::derived_bits(config);
        if let Some(scale) = memory.scale() {
            s.scale_seq_id = scale.seq_id;
            s.scale_states = scale.states.max(1);
            s.scale_extent[..scale.extent.len()].copy_from_slice(&scale.extent);
        }
        if let Some(link) = &self.replica {
            link.state.fill(&mut s);
        }
        s
    }

    /// Tries to bring a failed memory back once its wait is over; returns whether it serves
    /// again. The memory is reopened from its files, as at a start: recovery reads the log
    /// back and rewrites its tail into a new, synced file, so records whose `fdatasync`
    /// failed are written anew rather than trusted (a retried `fdatasync` could report
    /// success for pages the kernel dropped). Under `fsync = "always"` it keeps exactly the
    /// acknowledged records (up to the last durable one; the refused ones are dropped); under
    /// `batch`, where writes are acknowledged before they are durable, it keeps every record
    /// it can still read and re-applies those that never reached the file.
    pub(crate) fn revive(&mut self, now: Instant) -> bool {
        let Some((at, wait)) = self.revive_at else {
            return false;
        };
        if self.failed.is_none() || now < at {
            return false;
        }
        let durable = self.store.durable_seq();
        let batch = self.fsync == FsyncMode::Batch;
        let options = RecoveryOptions {
            accept_data_loss: false,
            up_to: (!batch).then_some(durable),
        };
        let dir = self.store.dir().to_path_buf();
        let reopened = DurableMemory::open_with(FsStorage::new(), &dir, options)
            .map_err(|e| e.to_string())
            .and_then(|mut store| {
                if store.applied_seq() < durable {
                    return Err(format!(
                        "its files hold records up to {} only, but {durable} were durable",
                        store.applied_seq()
                    ));
                }
                if batch {
                    let (first, frames) = self.store.unwritten();
                    store
                        .apply_frames(first, frames)
                        .map_err(|e| e.to_string())?;
                    store.sync().map_err(|e| e.to_string())?;
                }
                Ok(store)
            });
        match reopened {
            Ok(mut store) => {
                store.set_fsync_policy(self.store.fsync_policy());
                if self.feed.is_some() {
                    store.enable_tap();
                }
                let failed = self.failed.take().unwrap_or_default();
                self.revive_at = None;
                tracing::info!(memory = %self.name, applied = store.applied_seq(), durable = store.durable_seq(),
                    "the memory serves again: reopened from its files after a storage failure ({failed})");
                self.store = store;
                self.memory_bytes.set(None);
                true
            }
            Err(e) => {
                let next = (wait * 2).min(REVIVE_MAX);
                self.revive_at = Some((now + next, next));
                tracing::warn!(memory = %self.name, "the failed memory could not be reopened yet ({e}); next try in {} s", next.as_secs());
                false
            }
        }
    }

    /// Answers the barriers still waiting, with `code` (the daemon stops, or the memory is
    /// dropped): every request gets its one answer.
    pub(crate) fn refuse_parked(&mut self, code: ErrorCode, message: &str) {
        for p in std::mem::take(&mut self.parked) {
            let r = p.request.refuse(code, message);
            self.rpc.answer(p.incoming, &r);
        }
    }

    /// Answers every request waiting on the service with `code` (the daemon stops, or the
    /// memory is dropped).
    pub(crate) fn refuse_all_with(&mut self, code: ErrorCode, message: &str) {
        while let Ok(Some(incoming)) = self.rpc.server.receive() {
            self.refuse(Incoming::Local(incoming), code, message);
        }
        while let Some(remote) = self.inbox.as_ref().and_then(Inbox::take) {
            self.refuse(Incoming::Remote(remote), code, message);
        }
    }
}
