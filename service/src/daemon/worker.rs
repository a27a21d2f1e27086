//! One thread per memory: each memory is served by its own thread, with its own iceoryx2
//! node, ports and WaitSet, so that a slow memory (a snapshot of a million locations, a large
//! neighbourhood) never delays status, list, create or another memory's predictions.
//!
//! The control thread keeps a [`Worker`] per memory: the memory's immutable facts, the
//! thread's handle and the [`Shared`] state through which the thread publishes what status
//! and list report (counters, state, statistics) and through which it is told to stop. The
//! predict path takes no lock: statistics are published after a burst of work, and the
//! daemon's own facts are refreshed into the thread at most every [`TICK`].

use std::sync::atomic::{AtomicU8, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock, PoisonError, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::node::NodeBuilder;
use iceoryx2::prelude::{CallbackProgression, SignalHandlingMode, WaitSetBuilder, ipc};
use sdm_proto::prelude::*;

use super::config::{DurabilityConfig, FsyncMode, OnStorageFailure, Poll};
use super::hosted::{DaemonFacts, Hosted, Round, Wakers};
use super::inbox::Inboxes;
use super::ports::{PortError, drain, ipc_error, wait_precisely};
use super::readers::ReadPool;
use super::replication::{Feed, ReplicaLink};
use crate::durability::{DurableMemory, FsStorage};
use crate::engine::MemoryConfig;

/// The longest a memory's thread sleeps, so that a stop, a timer or new daemon facts are
/// seen promptly while nobody asks (one wake-up per tick: well under 1 % CPU).
pub(crate) const TICK: Duration = Duration::from_millis(100);
/// How long a thread keeps polling after its last request before it sleeps again: a
/// controller asks again within its control period, and the next request then does not pay
/// for a wake-up (at most LINGER of CPU per request; an idle memory sleeps).
const LINGER: Duration = Duration::from_micros(50);
/// How long statistics may lag behind a memory that is busy without a pause.
const PUBLISH_EVERY: Duration = Duration::from_millis(5);
/// How long a memory is quiet before its statistics are published: longer than a client's
/// turn between an answer and its next request, so that the publication (several hundred
/// nanoseconds) is not in the way of a client that asks back to back.
const PUBLISH_QUIET: Duration = Duration::from_micros(20);
/// A spinning thread drains the stream every this many rounds when no request came, and in
/// every round with a request other than a prediction: a look at a port is about a tenth of
/// a microsecond, and a request waits on average half a round before it is seen.
const SPIN_STREAM_EVERY: u32 = 4;
/// A spinning thread reads the clock and runs its timers every this many idle rounds (a
/// few microseconds; the timers count in milliseconds), and after every round of work.
const SPIN_TIMERS_EVERY: u32 = 16;
/// How long a new memory's thread may take to open its ports.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How often the manifest records the durable point while it moves (one small synced file
/// and a rename; see `DurableMemory::checkpoint`), and how long a busy memory may put it off.
const CHECKPOINT_EVERY: Duration = Duration::from_secs(1);
const CHECKPOINT_LATEST: Duration = Duration::from_secs(5);

/// What a memory's thread is doing, for the watchdog's message when it is late.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum Activity {
    /// Waiting for requests.
    Waiting = 0,
    /// Serving a round of requests and samples (syncing its log included).
    Serving = 1,
    /// Writing a snapshot.
    Snapshot = 2,
    /// Reopening itself from its files after a storage failure.
    Reopening = 3,
    /// Recording the durable point in the manifest.
    Checkpoint = 4,
}

impl Activity {
    fn from_u8(v: u8) -> Self {
        match v {
            1 => Activity::Serving,
            2 => Activity::Snapshot,
            3 => Activity::Reopening,
            4 => Activity::Checkpoint,
            _ => Activity::Waiting,
        }
    }

    /// What the thread was doing, as the watchdog's message says it.
    pub(crate) fn describe(self) -> &'static str {
        match self {
            Activity::Waiting => "waiting for requests (its wait did not return)",
            Activity::Serving => "serving requests (an fdatasync of its log may hang)",
            Activity::Snapshot => "writing a snapshot",
            Activity::Reopening => "reopening itself from its files after a storage failure",
            Activity::Checkpoint => "updating its manifest",
        }
    }
}

/// What the control thread asks of a memory's thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum Stop {
    /// Keep serving.
    Run = 0,
    /// The memory is dropped: answer waiting barriers `unknown-memory` and end.
    Drop = 1,
    /// The daemon stops after a signal: answer what is in flight, sync, snapshot, then
    /// answer `shutting-down` for the grace period.
    Shutdown = 2,
    /// The daemon stops after an error: no final cycle, no snapshot.
    Abort = 3,
}

impl Stop {
    fn from_u8(v: u8) -> Self {
        match v {
            1 => Stop::Drop,
            2 => Stop::Shutdown,
            3 => Stop::Abort,
            _ => Stop::Run,
        }
    }
}

/// Milliseconds since the first call in this process: a clock that fits an atomic.
fn now_ms() -> u64 {
    ms_at(Instant::now())
}

/// [`now_ms`] as of `at`.
fn ms_at(at: Instant) -> u64 {
    static BASE: OnceLock<Instant> = OnceLock::new();
    let base = *BASE.get_or_init(Instant::now);
    u64::try_from(at.saturating_duration_since(base).as_millis()).unwrap_or(u64::MAX)
}

/// What a memory's thread and the control thread share.
#[derive(Debug)]
pub(crate) struct Shared {
    stop: AtomicU8,
    /// Requests served by the memory.
    pub(crate) requests: AtomicU64,
    /// Requests and samples refused by the memory.
    pub(crate) errors_refused: AtomicU64,
    /// Client ports connected to the memory's service.
    pub(crate) clients: AtomicU32,
    /// The memory's state code on the wire ([`MemoryState`]).
    pub(crate) state: AtomicU32,
    /// When the thread last went round its loop ([`now_ms`]).
    heartbeat_ms: AtomicU64,
    /// What the thread is doing ([`Activity`]).
    activity: AtomicU8,
    /// The statistics as of the last publication.
    stats: Mutex<WireStats>,
}

impl Shared {
    fn new() -> Self {
        Self {
            stop: AtomicU8::new(Stop::Run as u8),
            requests: AtomicU64::new(0),
            errors_refused: AtomicU64::new(0),
            clients: AtomicU32::new(0),
            state: AtomicU32::new(MemoryState::Serving.code()),
            heartbeat_ms: AtomicU64::new(now_ms()),
            activity: AtomicU8::new(Activity::Waiting as u8),
            stats: Mutex::new(WireStats::zeroed()),
        }
    }

    fn stop(&self) -> Stop {
        Stop::from_u8(self.stop.load(Ordering::Acquire))
    }

    fn doing(&self, activity: Activity) {
        self.activity.store(activity as u8, Ordering::Relaxed);
    }

    /// The statistics as last published by the memory's thread.
    pub(crate) fn stats(&self) -> WireStats {
        *self.stats.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn publish(&self, hosted: &Hosted) {
        self.requests
            .store(hosted.counters.requests, Ordering::Relaxed);
        self.errors_refused
            .store(hosted.counters.errors_refused, Ordering::Relaxed);
        self.state.store(hosted.state_code(), Ordering::Relaxed);
        let stats = hosted.stats();
        self.clients.store(stats.clients, Ordering::Relaxed);
        *self.stats.lock().unwrap_or_else(PoisonError::into_inner) = stats;
    }
}

/// The daemon's settings that every memory's thread needs.
#[derive(Debug, Clone)]
pub(crate) struct Settings {
    /// The domain's iceoryx2 configuration (each thread opens its own node with it).
    pub(crate) ipc: iceoryx2::config::Config,
    pub(crate) durability: DurabilityConfig,
    pub(crate) poll: Poll,
    pub(crate) shutdown_grace: Duration,
    /// Serving over Zenoh: every memory feeds its durable records to the bridge, for
    /// followers.
    pub(crate) feed: Option<Feed>,
    /// Serving over Zenoh: each memory opens an inbox here for the bridge's requests.
    pub(crate) inboxes: Option<Inboxes>,
    /// The limits every memory's services are created with.
    pub(crate) limits: sdm_proto::qos::Limits,
    /// The read threads shared by every memory (`read_threads` > 1).
    pub(crate) readers: Option<Arc<ReadPool>>,
}

/// The daemon's facts as the control thread last computed them, for `Hello` on a memory.
pub(crate) type SharedFacts = Arc<Mutex<DaemonFacts>>;

/// A memory as the control thread sees it.
pub(crate) struct Worker {
    pub(crate) name: String,
    pub(crate) wire_name: WireName,
    /// The memory's configuration (it never changes while the memory lives).
    pub(crate) config: MemoryConfig,
    pub(crate) dir: std::path::PathBuf,
    pub(crate) shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the thread that serves `store`; returns once its ports are open, so that a
    /// client may connect as soon as create is answered.
    pub(crate) fn spawn(
        name: &str,
        store: DurableMemory<FsStorage>,
        settings: &Settings,
        facts: &SharedFacts,
        replica: Option<ReplicaLink>,
    ) -> Result<Self, PortError> {
        let config = store.memory().config().clone();
        let dir = store.dir().to_path_buf();
        let shared = Arc::new(Shared::new());
        let (ready_tx, ready_rx) = mpsc::sync_channel(1);
        let thread = {
            let (name, settings, facts, shared) = (
                name.to_owned(),
                settings.clone(),
                Arc::clone(facts),
                Arc::clone(&shared),
            );
            std::thread::Builder::new()
                .name(format!("sdm:{name}"))
                .spawn(move || {
                    serve_memory(&name, store, &settings, &facts, &shared, &ready_tx, replica);
                })
                .map_err(|e| ipc_error("a memory's thread", e))?
        };
        let ready = ready_rx.recv_timeout(START_TIMEOUT);
        let wire_name = match ready {
            Ok(Ok(wire_name)) => wire_name,
            Ok(Err(e)) => {
                let _ = thread.join();
                return Err(e);
            }
            Err(e) => {
                return Err(ipc_error(
                    format!("memory {name}"),
                    format!("its thread did not open its ports: {e}"),
                ));
            }
        };
        Ok(Self {
            name: name.to_owned(),
            wire_name,
            config,
            dir,
            shared,
            thread: Some(thread),
        })
    }

    /// The memory's state code, `failed` as well when its thread ended on its own.
    pub(crate) fn state_code(&self) -> u32 {
        if self.thread_lost() {
            MemoryState::Failed.code()
        } else {
            self.shared.state.load(Ordering::Relaxed)
        }
    }

    /// Whether the memory's thread ended without being asked to (it panicked).
    pub(crate) fn thread_lost(&self) -> bool {
        self.shared.stop() == Stop::Run && self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Whether the thread went round its loop within `within` (for the systemd watchdog).
    pub(crate) fn alive_within(&self, within: Duration) -> bool {
        !self.thread_lost() && self.since_heartbeat() <= within
    }

    /// How long ago the thread last went round its loop.
    pub(crate) fn since_heartbeat(&self) -> Duration {
        let last = self.shared.heartbeat_ms.load(Ordering::Relaxed);
        Duration::from_millis(now_ms().saturating_sub(last))
    }

    /// What the thread is doing (or was, when it last said).
    pub(crate) fn activity(&self) -> Activity {
        Activity::from_u8(self.shared.activity.load(Ordering::Relaxed))
    }

    /// Asks the thread to stop; [`Worker::join`] waits for it.
    pub(crate) fn request_stop(&self, why: Stop) {
        self.shared.stop.store(why as u8, Ordering::Release);
    }

    /// Waits for the thread to end (it sees a stop within one [`TICK`]).
    pub(crate) fn join(&mut self) {
        if let Some(t) = self.thread.take()
            && t.join().is_err()
        {
            tracing::error!(memory = %self.name, "the memory's thread panicked");
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        if self.thread.is_some() {
            if self.shared.stop() == Stop::Run {
                self.request_stop(Stop::Abort);
            }
            self.join();
        }
    }
}

/// The body of a memory's thread.
fn serve_memory(
    name: &str,
    store: DurableMemory<FsStorage>,
    settings: &Settings,
    facts: &SharedFacts,
    shared: &Shared,
    ready: &mpsc::SyncSender<Result<WireName, PortError>>,
    replica: Option<ReplicaLink>,
) {
    let _span = tracing::info_span!("memory", memory = name).entered();
    let node = match NodeBuilder::new()
        .config(&settings.ipc)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
    {
        Ok(node) => node,
        Err(e) => {
            let _ = ready.send(Err(ipc_error(format!("node of memory {name}"), e)));
            return;
        }
    };
    let fsync = settings.durability.fsync;
    let (mut hosted, wakers) = match Hosted::new(&node, name, store, fsync, settings.limits) {
        Ok(h) => h,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    if let Some(feed) = &settings.feed {
        hosted.lead(feed.clone());
    }
    if let Some(inboxes) = &settings.inboxes {
        hosted.serve_remote(inboxes.open(name));
    }
    if let Some(link) = replica {
        hosted.follow(link);
    }
    hosted.on_failure = settings.durability.on_storage_failure;
    hosted.readers = settings.readers.clone();
    let mut serving = Serving {
        facts: *facts.lock().unwrap_or_else(PoisonError::into_inner),
        hosted,
        settings,
        shared_facts: facts,
        shared,
        last_sync: Instant::now(),
        last_facts: Instant::now(),
        last_publish: Instant::now(),
        last_busy: Instant::now(),
        last_checkpoint: Instant::now(),
        dirty: false,
    };
    shared.publish(&serving.hosted);
    if ready.send(Ok(serving.hosted.wire_name)).is_err() {
        // The control thread gave up waiting; nobody will ever ask this memory anything.
        return;
    }
    match settings.poll {
        Poll::Blocking => serving.run_blocking(&wakers),
        Poll::Spin => serving.run_spin(&wakers),
    }
    serving.finish(shared.stop());
    serving.hosted.leave();
}

struct Serving<'a> {
    hosted: Hosted,
    settings: &'a Settings,
    shared_facts: &'a SharedFacts,
    shared: &'a Shared,
    /// The daemon's facts as last copied from the control thread.
    facts: DaemonFacts,
    last_sync: Instant,
    last_facts: Instant,
    last_publish: Instant,
    /// When a round last did work.
    last_busy: Instant,
    last_checkpoint: Instant,
    /// Work was done since the statistics were last published.
    dirty: bool,
}

impl Serving<'_> {
    fn stopping(&self) -> bool {
        self.shared.stop() != Stop::Run
    }

    /// Sleeps in a WaitSet on the memory's two wake listeners until a client signals, then
    /// serves until the memory has been quiet for [`LINGER`].
    fn run_blocking(&mut self, wakers: &Wakers) {
        let waitset = match WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
        {
            Ok(w) => w,
            Err(e) => {
                tracing::error!(error = ?e, "no WaitSet for the memory; it polls every millisecond instead");
                return self.run_polling();
            }
        };
        let mut guards = Vec::with_capacity(2);
        for listener in [&wakers.rpc, &wakers.stream] {
            match waitset.attach_notification(listener) {
                Ok(g) => guards.push(g),
                Err(e) => {
                    tracing::error!(error = ?e, "a wake listener could not be attached; the memory polls every millisecond instead");
                    drop(guards);
                    return self.run_polling();
                }
            }
        }
        while !self.stopping() {
            let timeout = self.next_timeout();
            match self.hosted.pacer.sleep_limit(Instant::now()) {
                // A controller's request is due: be awake for it (see `pacer`), with a
                // sleep that keeps microseconds.
                Some(limit) if limit < timeout => {
                    let slept = Instant::now();
                    wait_precisely(&[&wakers.rpc, &wakers.stream], limit);
                    let woke = slept.elapsed();
                    if woke >= limit {
                        self.hosted.pacer.overslept(woke - limit);
                    }
                }
                _ => {
                    if let Err(e) = waitset.wait_and_process_once_with_timeout(
                        |_| CallbackProgression::Continue,
                        timeout,
                    ) {
                        tracing::warn!(error = ?e, "waiting for work failed");
                    }
                }
            }
            drain(&wakers.rpc);
            drain(&wakers.stream);
            let mut last_work = Instant::now();
            loop {
                if self.cycle(true, true) {
                    last_work = Instant::now();
                }
                if self.stopping() {
                    break;
                }
                if last_work.elapsed() >= LINGER && !self.hosted.pacer.expecting(Instant::now()) {
                    break;
                }
                // Yielding, not spinning: on a daemon pinned to one core, the threads that
                // carry this memory's answers (Zenoh's transmit thread) wait for that core.
                // Spinning held them off: the remote round trip was 111-135 µs at p50
                // against 101-107 µs yielding, shared memory unchanged (sdm-bench remote,
                // alternating builds, this project's 2-core VM).
                std::thread::yield_now();
            }
        }
    }

    /// The fallback when no WaitSet can be had: serve, then sleep a millisecond.
    fn run_polling(&mut self) {
        while !self.stopping() {
            if !self.cycle(true, true) {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }

    /// Busy-polls the memory's ports: the lowest latency at the price of one core.
    fn run_spin(&mut self, wakers: &Wakers) {
        let mut last_drain = Instant::now();
        let mut rounds: u32 = 0;
        while !self.stopping() {
            rounds = rounds.wrapping_add(1);
            let busy = self.spin_round(rounds);
            if rounds.is_multiple_of(1024) && last_drain.elapsed() > Duration::from_millis(50) {
                // Clients still notify; keep their events from piling up.
                drain(&wakers.rpc);
                drain(&wakers.stream);
                last_drain = Instant::now();
            }
            if !busy {
                std::hint::spin_loop();
            }
        }
    }

    /// Round `rounds` of a spinning thread. A request waits on average half a round before
    /// it is seen, so most rounds only look at the requests: the stream every
    /// [`SPIN_STREAM_EVERY`] rounds (and before any request but a prediction), the clock and
    /// the timers every [`SPIN_TIMERS_EVERY`] and after work. Nothing waits for the pacer.
    fn spin_round(&mut self, rounds: u32) -> bool {
        let stream = rounds.is_multiple_of(SPIN_STREAM_EVERY);
        if rounds.is_multiple_of(SPIN_TIMERS_EVERY) {
            return self.cycle(stream, false);
        }
        let round = Round {
            sync: false,
            stream,
            pace: false,
        };
        let busy = self.hosted.serve(&self.facts, round);
        if busy {
            self.dirty = true;
            self.timers(Instant::now(), true);
        }
        busy
    }

    /// How long the thread may sleep: until its next timer, at most [`TICK`].
    fn next_timeout(&self) -> Duration {
        let mut t = TICK;
        if self.hosted.has_parked() {
            // A barrier waits for samples: look at its deadline often.
            t = t.min(Duration::from_millis(2));
        }
        if self.settings.durability.fsync == FsyncMode::Batch {
            let window = self.settings.durability.batch_window();
            t = t.min(window.saturating_sub(self.last_sync.elapsed()));
        }
        t.max(Duration::from_micros(100))
    }

    /// One round of requests and samples (the stream before any request but a prediction,
    /// and in any case when `stream`), then the timers. Returns whether work was done.
    fn cycle(&mut self, stream: bool, pace: bool) -> bool {
        // One clock reading serves the whole round: a spinning thread goes round in a few
        // hundred nanoseconds, and each reading is tens of them.
        let now = Instant::now();
        let sync_due =
            now.duration_since(self.last_sync) >= self.settings.durability.batch_window();
        self.shared.doing(Activity::Serving);
        let round = Round {
            sync: sync_due,
            stream,
            pace,
        };
        let busy = self.hosted.serve(&self.facts, round);
        if sync_due {
            self.last_sync = now;
        }
        self.dirty |= busy;
        self.timers(now, busy);
        busy
    }

    fn timers(&mut self, now: Instant, busy: bool) {
        self.shared
            .heartbeat_ms
            .store(ms_at(now), Ordering::Relaxed);
        if busy {
            self.last_busy = now;
        }
        let quiet = !busy && now.duration_since(self.last_busy) >= PUBLISH_QUIET;
        if self.dirty && (quiet || now.duration_since(self.last_publish) >= PUBLISH_EVERY) {
            self.shared.publish(&self.hosted);
            self.dirty = false;
            self.last_publish = now;
        }
        if now.duration_since(self.last_facts) >= TICK {
            if let Ok(f) = self.shared_facts.try_lock() {
                self.facts = *f;
            }
            self.last_facts = now;
            // Clients come and go without a request: keep their count fresh for status.
            self.dirty = true;
        }
        let m = &mut self.hosted;
        if m.failed.is_some() {
            if self.settings.durability.on_storage_failure == OnStorageFailure::Retry {
                self.shared.doing(Activity::Reopening);
                if m.revive(now) {
                    self.last_checkpoint = now;
                    self.dirty = true;
                }
            }
            self.shared.doing(Activity::Waiting);
            return;
        }
        let since = now.duration_since(self.last_checkpoint);
        if since >= CHECKPOINT_LATEST || (since >= CHECKPOINT_EVERY && !busy) {
            self.shared.doing(Activity::Checkpoint);
            if let Err(failure) = m.store.checkpoint() {
                tracing::warn!(%failure, "the manifest could not record the durable point; it is tried again, the log is intact");
            }
            self.last_checkpoint = now;
        }
        let d = &self.settings.durability;
        let pending = m.store.applied_seq().saturating_sub(m.store.snapshot_seq());
        let due = match m.snapshot_retry {
            Some((at, _)) => now >= at,
            None => {
                let by_time = d.snapshot_interval_s > 0
                    && m.last_snapshot.elapsed() >= Duration::from_secs(d.snapshot_interval_s);
                let by_count = d.snapshot_after_ops > 0 && pending >= d.snapshot_after_ops;
                (by_time && pending > 0) || by_count
            }
        };
        if due {
            self.shared.doing(Activity::Snapshot);
            m.sync();
            // A failure is counted, logged and retried by the memory itself.
            if m.snapshot().is_ok() {
                tracing::info!(covered = pending, "snapshot written");
            }
            self.dirty = true;
        }
        self.shared.doing(Activity::Waiting);
    }

    /// The thread's last work, by why it stops.
    fn finish(&mut self, why: Stop) {
        match why {
            Stop::Run => {}
            Stop::Abort => {
                self.hosted.rpc.notify_shutdown();
                self.hosted
                    .refuse_parked(ErrorCode::ShuttingDown, "the daemon is stopping");
                self.hosted.sync();
            }
            Stop::Drop => {
                let message = format!("memory {:?} was dropped", self.hosted.name);
                self.hosted
                    .refuse_parked(ErrorCode::UnknownMemory, &message);
                self.hosted
                    .refuse_all_with(ErrorCode::UnknownMemory, &message);
            }
            Stop::Shutdown => self.shut_down(),
        }
        self.shared.publish(&self.hosted);
    }

    /// Answers what is in flight, tells the memory's listening clients that the daemon stops
    /// (`SHUTDOWN`), syncs and snapshots, and answers what arrives meanwhile with
    /// `shutting-down` for the grace period.
    fn shut_down(&mut self) {
        let stopping = Instant::now();
        // Requests that arrived before the signal still get their answers.
        let round = Round {
            sync: true,
            ..Round::FULL
        };
        while self.hosted.serve(&self.facts, round) {}
        self.hosted.rpc.notify_shutdown();
        self.hosted
            .refuse_parked(ErrorCode::ShuttingDown, "the daemon is stopping");
        let m = &mut self.hosted;
        let pending = m.store.applied_seq().saturating_sub(m.store.snapshot_seq());
        m.sync();
        if pending > 0
            && let Err(e) = m.snapshot()
        {
            tracing::error!(error = %e, "final snapshot failed; the log still holds every acknowledged write");
        }
        loop {
            self.hosted
                .refuse_all_with(ErrorCode::ShuttingDown, "the daemon is stopping");
            if stopping.elapsed() >= self.settings.shutdown_grace {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
