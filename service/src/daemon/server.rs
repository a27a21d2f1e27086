//! The daemon: node, control service, memories, main loop, signals and systemd notifications.

mod control;
mod reload;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{
    CallbackProgression, FileName, SemanticString, SignalHandlingMode, WaitSetBuilder, ipc,
};
use sd_notify::NotifyState;
use sdm_proto::prelude::*;
use std::sync::{Mutex, PoisonError, mpsc};

use super::config::{self, Cli, DaemonConfig, FsyncMode, OnStorageFailure};
use super::datadir::{self, DataDirLock, LockError, read_manifest, write_manifest};
use super::hosted::{DaemonFacts, unix_ms};
use super::inbox::Inboxes;
use super::logging::LogHandle;
use super::ports::{Incoming, PortError, RpcPorts, drain, ipc_error};
use super::readers::ReadPool;
use super::replication::{self, Command, LeaderLink, Registry};
use super::worker::{Settings, SharedFacts, Stop, TICK, Worker};
use crate::durability::{
    CreateError, DurableMemory, FsStorage, FsyncPolicy, OpenError, OpenOrCreateError,
    RecoveryOptions,
};
use crate::engine::MemoryConfig;

/// Why the daemon stopped with an error. Each maps to a documented exit status.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The configuration is invalid (exit 2).
    #[error("invalid configuration")]
    Config(#[from] config::LoadError),
    /// Stored data was refused: corruption, or a configuration that conflicts with it (exit 3).
    #[error("memory {memory}: stored data refused")]
    Stored {
        /// The memory.
        memory: String,
        /// The cause.
        #[source]
        source: Box<OpenOrCreateError>,
    },
    /// A memory's files could not be read or written at start-up (a full disk, a read-only
    /// file system, permissions): a retry may cure it (exit 1).
    #[error("memory {memory}: its storage is unavailable")]
    StorageUnavailable {
        /// The memory.
        memory: String,
        /// The cause.
        #[source]
        source: Box<OpenOrCreateError>,
    },
    /// IPC could not be set up (exit 1).
    #[error("shared-memory IPC")]
    Ipc(#[from] PortError),
    /// The read threads could not be started (exit 1).
    #[error("read threads")]
    ReadThreads(#[from] super::readers::ReadPoolError),
    /// Another daemon holds the data directory (exit 4).
    #[error("data directory {} is in use by another sdmd (pid {pid}); one data directory, one daemon", path.display())]
    DataDirInUse {
        /// The data directory.
        path: PathBuf,
        /// The holder's process id, as it wrote it into the lock file (0 if unreadable).
        pid: u32,
    },
    /// Another daemon serves the domain (exit 4).
    #[error(
        "another sdmd already serves domain {domain:?}{holder}; give this one another --domain"
    )]
    DomainInUse {
        /// The domain.
        domain: String,
        /// ", pid N" when the other daemon answered a status request.
        holder: String,
    },
    /// Serving over Zenoh could not start: a refused `[zenoh]` setting (exit 2) or a session
    /// that could not open, e.g. a listen endpoint in use (exit 1).
    #[cfg(feature = "zenoh")]
    #[error("zenoh")]
    Zenoh(#[from] super::remote::ZenohError),
    /// A memory failed while serving and `on_storage_failure = "exit"` says the daemon exits
    /// (exit 1), for its service manager to restart it.
    #[error(
        "memory {memory} failed (its storage, see the log above); exiting as on_storage_failure = \"exit\" says"
    )]
    MemoryFailed {
        /// The memory.
        memory: String,
    },
    /// The data directory could not be prepared (exit 1).
    #[error("data directory {}", path.display())]
    DataDir {
        /// The directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

impl DaemonError {
    /// The process exit status for this error (see `sdmd --help`).
    pub fn exit_code(&self) -> u8 {
        match self {
            DaemonError::Config(_) => 2,
            DaemonError::Stored { .. } => 3,
            DaemonError::DataDirInUse { .. } | DaemonError::DomainInUse { .. } => 4,
            #[cfg(feature = "zenoh")]
            DaemonError::Zenoh(super::remote::ZenohError::Config(_)) => 2,
            #[cfg(feature = "zenoh")]
            DaemonError::Zenoh(_) => 1,
            DaemonError::Ipc(_)
            | DaemonError::ReadThreads(_)
            | DaemonError::StorageUnavailable { .. }
            | DaemonError::MemoryFailed { .. }
            | DaemonError::DataDir { .. } => 1,
        }
    }
}

/// Signals, recorded by handlers and acted on by the main loop.
#[derive(Debug, Clone, Default)]
struct Signals {
    stop: Arc<AtomicBool>,
    reload: Arc<AtomicBool>,
}

impl Signals {
    fn install() -> Result<Self, std::io::Error> {
        let s = Self::default();
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            signal_hook::flag::register(sig, Arc::clone(&s.stop))?;
        }
        signal_hook::flag::register(signal_hook::consts::SIGHUP, Arc::clone(&s.reload))?;
        Ok(s)
    }
}

/// How often dead peers' resources are reclaimed.
const CLEANUP_EVERY: Duration = Duration::from_secs(2);

/// What the daemon tells systemd; a no-op when `NOTIFY_SOCKET` is unset.
fn notify(states: &[NotifyState<'_>]) {
    if let Err(e) = sd_notify::notify(states) {
        tracing::debug!(error = %e, "sd_notify failed");
    }
}

/// The iceoryx2 configuration of a domain: its own prefix, so deployments never meet.
pub fn ipc_config(domain: &str) -> Result<iceoryx2::config::Config, PortError> {
    let mut c = iceoryx2::config::Config::default();
    c.global.prefix = FileName::new(names::domain_prefix(domain).as_bytes())
        .map_err(|e| ipc_error(format!("domain {domain}"), e))?;
    Ok(c)
}

struct Daemon {
    /// Held for the daemon's life: one data directory, one daemon.
    _lock: DataDirLock,
    cli: Cli,
    config: DaemonConfig,
    data_dir: PathBuf,
    node: Node<ipc::Service>,
    control: RpcPorts,
    /// The memories, each served by its own thread.
    memories: Vec<Worker>,
    /// What every memory's thread needs to know of the daemon's configuration.
    settings: Settings,
    /// The facts `Hello` on a memory's service reports, refreshed by the timers.
    shared_facts: SharedFacts,
    signals: Signals,
    log: LogHandle,
    started: Instant,
    started_unix_ms: u64,
    requests: u64,
    errors_refused: u64,
    state: DaemonState,
    watchdog: Option<Duration>,
    last_watchdog: Instant,
    /// How much longer than asked the main loop's last wait took: a long overrun means the
    /// whole process was not running (a busy control request does not count: it is work,
    /// not waiting).
    overslept: Duration,
    last_cleanup: Instant,
    last_facts: Instant,
    /// Memories whose thread was found ended on its own (logged once).
    lost_logged: Vec<String>,
    /// A follower (`--follow`): its replicas and the replication thread's requests.
    follow: Option<FollowSide>,
}

/// What the control thread of a follower keeps.
struct FollowSide {
    registry: Registry,
    commands: mpsc::Receiver<Command>,
    /// Kept for the replication thread, which starts after the stored replicas are loaded.
    commands_tx: mpsc::Sender<Command>,
    /// Whether the leader is heard (the replication thread's word for it).
    link: Arc<LeaderLink>,
    /// The `STATUS=` last sent for it, so that systemd hears of each change once.
    link_status: Option<bool>,
}

/// Whether an error opening a memory is the storage's (a retry may cure it: exit 1) rather
/// than the stored data's (exit 3).
fn storage_unavailable(e: &OpenOrCreateError) -> bool {
    match e {
        OpenOrCreateError::Open(OpenError::Storage(f))
        | OpenOrCreateError::Create(CreateError::Storage(f)) => f.is_transient(),
        _ => false,
    }
}

/// Runs the daemon until SIGTERM/SIGINT. `log` is the already-installed logger.
pub fn run(cli: Cli, config: DaemonConfig, log: LogHandle) -> Result<(), DaemonError> {
    let data_dir = config::resolve_data_dir(&config);
    let lock = DataDirLock::acquire(&data_dir).map_err(|e| match e {
        LockError::Held(pid) => DaemonError::DataDirInUse {
            path: data_dir.clone(),
            pid,
        },
        LockError::Io(source) => DaemonError::DataDir {
            path: data_dir.clone(),
            source,
        },
    })?;
    let signals = Signals::install().map_err(|source| DaemonError::DataDir {
        path: data_dir.clone(),
        source,
    })?;
    let ipc = ipc_config(&config.domain)?;
    let node = NodeBuilder::new()
        .config(&ipc)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| ipc_error("node", e))?;
    // Resources of processes that died before we started (a crashed daemon, killed clients).
    let cleaned = node.try_cleanup_dead_nodes();
    tracing::debug!(?cleaned, "cleaned up dead nodes");
    let control_services = RpcServices::control().map_err(PortError::from)?;
    let (control, control_wake) = match RpcPorts::create(&node, &control_services, config.limits())
    {
        Ok(ports) => ports,
        Err(PortError::Ipc { detail, .. }) if detail.contains("ExceedsMaxSupportedServers") => {
            return Err(DaemonError::DomainInUse {
                domain: config.domain.clone(),
                holder: String::new(),
            });
        }
        Err(e) => return Err(e.into()),
    };
    let now = Instant::now();
    // Serving over Zenoh, every memory feeds the bridge its durable records, for followers,
    // and takes the bridge's requests from its inbox.
    let (feed, bridge_side) = if config.zenoh.enabled() {
        let (tx, rx) = mpsc::sync_channel(replication::FEED_CAPACITY);
        (Some(tx), Some((rx, Inboxes::default())))
    } else {
        (None, None)
    };
    let follow = config.follow.enabled().then(|| {
        let (commands_tx, commands) = mpsc::channel();
        let leader = config.follow.leader.clone().unwrap_or_default();
        let domain = config
            .follow
            .leader_domain
            .clone()
            .unwrap_or_else(|| config.domain.clone());
        FollowSide {
            registry: Registry::default(),
            commands,
            commands_tx,
            link: Arc::new(LeaderLink::new(leader, domain, unix_ms())),
            link_status: None,
        }
    });
    let settings = Settings {
        ipc,
        durability: config.durability.clone(),
        poll: config.poll,
        shutdown_grace: Duration::from_millis(config.shutdown_grace_ms),
        feed,
        inboxes: bridge_side.as_ref().map(|(_, inboxes)| inboxes.clone()),
        limits: config.limits(),
        readers: ReadPool::start(config.read_threads, config.read_split_us)?.map(Arc::new),
    };
    let mut daemon = Daemon {
        _lock: lock,
        cli,
        data_dir,
        node,
        control,
        memories: Vec::new(),
        settings,
        shared_facts: Arc::new(Mutex::new(DaemonFacts {
            info: WireInfo::zeroed(),
        })),
        signals,
        log,
        started: now,
        started_unix_ms: unix_ms(),
        requests: 0,
        errors_refused: 0,
        state: DaemonState::Ready,
        watchdog: sd_notify::watchdog_enabled(),
        last_watchdog: now,
        overslept: Duration::ZERO,
        last_cleanup: now,
        last_facts: now,
        lost_logged: Vec::new(),
        follow,
        config,
    };
    daemon.load_memories()?;
    // After the memories: a remote request finds its memory's service from the start.
    #[cfg(feature = "zenoh")]
    let bridge = match bridge_side {
        Some((feed, inboxes)) => {
            let id =
                datadir::leader_id(&daemon.data_dir).map_err(|source| DaemonError::DataDir {
                    path: daemon.data_dir.join(datadir::LEADER_ID_FILE),
                    source,
                })?;
            tracing::info!(leader = %id, "this daemon's leader identity");
            Some(super::remote::start(
                &daemon.config.zenoh,
                &daemon.config.domain,
                &daemon.settings.ipc,
                feed,
                inboxes,
                id,
            )?)
        }
        None => None,
    };
    #[cfg(not(feature = "zenoh"))]
    drop(bridge_side);
    #[cfg(feature = "zenoh")]
    let follower = match &daemon.follow {
        Some(side) => Some(super::follow::start(
            &daemon.config,
            &daemon.settings.ipc,
            Arc::clone(&side.registry),
            side.commands_tx.clone(),
            Arc::clone(&side.link),
            super::follow::Pin {
                leader: datadir::followed_leader(&daemon.data_dir).map_err(|source| {
                    DaemonError::DataDir {
                        path: daemon.data_dir.join(datadir::FOLLOWED_FILE),
                        source,
                    }
                })?,
                dir: daemon.data_dir.clone(),
            },
        )?),
        None => None,
    };
    let status = format!(
        "serving {} memor{} on domain {}",
        daemon.memories.len(),
        if daemon.memories.len() == 1 {
            "y"
        } else {
            "ies"
        },
        daemon.config.domain
    );
    tracing::info!(data_dir = %daemon.data_dir.display(), poll = ?daemon.config.poll, "{status}");
    notify(&[NotifyState::Ready, NotifyState::Status(&status)]);
    let result = daemon.main_loop(&control_wake);
    #[cfg(feature = "zenoh")]
    if let Some(b) = &bridge {
        b.begin_stop();
    }
    #[cfg(feature = "zenoh")]
    drop(follower);
    daemon.shutdown(result.is_ok());
    #[cfg(feature = "zenoh")]
    drop(bridge);
    result
}

impl Daemon {
    fn memory_dir(&self, name: &str) -> PathBuf {
        self.data_dir.join("memories").join(name)
    }

    /// Every memory in the data directory, then every configured one not yet there.
    fn load_memories(&mut self) -> Result<(), DaemonError> {
        let mut configured: Vec<(String, MemoryConfig)> = Vec::new();
        for spec in &self.config.memories {
            let c = spec
                .to_memory_config()
                .map_err(|source| config::LoadError::Memory {
                    name: spec.name.clone(),
                    source,
                })?;
            configured.push((spec.name.clone(), c));
        }
        let mut stored: Vec<String> = match std::fs::read_dir(self.data_dir.join("memories")) {
            Ok(entries) => entries
                .filter_map(Result::ok)
                .filter(|e| e.path().is_dir())
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| config::valid_name(n, 48))
                .collect(),
            Err(source) => {
                return Err(DaemonError::DataDir {
                    path: self.data_dir.clone(),
                    source,
                });
            }
        };
        stored.sort();
        let known = read_manifest(&self.data_dir).map_err(|source| DaemonError::DataDir {
            path: self.data_dir.clone(),
            source,
        })?;
        for name in known.iter().filter(|n| !stored.contains(n)) {
            tracing::warn!(memory = %name, dir = %self.memory_dir(name).display(),
                "a memory this daemon served before has no directory any more: its data is gone");
        }
        for name in &stored {
            let requested = configured
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, c)| c.clone());
            let empty = std::fs::read_dir(self.memory_dir(name))
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
            if empty {
                tracing::warn!(memory = %name, dir = %self.memory_dir(name).display(),
                    "the memory's directory is empty: its data is gone{}",
                    if requested.is_some() { "; starting it afresh from the configuration" } else { "; not serving it" });
                if requested.is_none() {
                    continue;
                }
            }
            self.open_memory(name, requested.as_ref())?;
        }
        for (name, c) in &configured {
            if !stored.contains(name) {
                if known.contains(name) {
                    tracing::warn!(memory = %name, "starting a memory this daemon served before afresh");
                }
                self.open_memory(name, Some(c))?;
            }
        }
        self.save_manifest();
        Ok(())
    }

    /// Records the memories served, so that a vanished one is noticed at the next start.
    fn save_manifest(&self) {
        let names: Vec<&str> = self.memories.iter().map(|m| m.name.as_str()).collect();
        if let Err(e) = write_manifest(&self.data_dir, &names) {
            tracing::warn!(error = %e, "the list of memories could not be saved");
        }
    }

    /// The budget for all memories together, in bytes at full capacity: what the memories
    /// configured at start need, and at least half of the machine's RAM.
    fn budget_bytes(&self) -> u64 {
        let configured: u64 = self.memories.iter().map(|m| m.config.max_bytes()).sum();
        configured.max(physical_memory_bytes() / 2)
    }

    fn committed_bytes(&self) -> u64 {
        self.memories.iter().map(|m| m.config.max_bytes()).sum()
    }

    /// Opens (recovering) or creates one memory and its ports.
    fn open_memory(
        &mut self,
        name: &str,
        config: Option<&MemoryConfig>,
    ) -> Result<(), DaemonError> {
        let dir = self.memory_dir(name);
        let started = Instant::now();
        let storage = FsStorage::new();
        let options = RecoveryOptions {
            accept_data_loss: self.cli.accept_data_loss,
            up_to: None,
        };
        let opened = match config {
            Some(c) => DurableMemory::open_or_create_with(storage, &dir, c.clone(), options),
            None => {
                DurableMemory::open_with(storage, &dir, options).map_err(OpenOrCreateError::from)
            }
        };
        let store = opened.map_err(|source| {
            if storage_unavailable(&source) {
                DaemonError::StorageUnavailable {
                    memory: name.to_owned(),
                    source: Box::new(source),
                }
            } else {
                DaemonError::Stored {
                    memory: name.to_owned(),
                    source: Box::new(source),
                }
            }
        })?;
        tracing::info!(
            memory = name,
            locations = store.memory().len(),
            mode = store.memory().config().mode.as_str(),
            recovery = ?store.recovery(),
            elapsed_ms = started.elapsed().as_millis() as u64,
            "memory loaded"
        );
        self.attach(name, store)
    }

    fn attach(
        &mut self,
        name: &str,
        mut store: DurableMemory<FsStorage>,
    ) -> Result<(), DaemonError> {
        let fsync = self.config.durability.fsync;
        store.set_fsync_policy(match fsync {
            FsyncMode::Always => FsyncPolicy::Always,
            FsyncMode::Batch => FsyncPolicy::Batch {
                window: self.config.durability.batch_window(),
            },
        });
        let replica = self.follow.as_ref().map(|side| {
            let (link, end) = replication::link(store.applied_seq());
            side.registry
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .insert(name.to_owned(), end);
            link
        });
        let worker = Worker::spawn(name, store, &self.settings, &self.shared_facts, replica)?;
        self.memories.push(worker);
        self.refresh_facts();
        Ok(())
    }

    /// Recomputes the daemon's facts and hands them to the memories' threads.
    fn refresh_facts(&mut self) {
        let facts = self.facts();
        *self
            .shared_facts
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = facts;
        self.last_facts = Instant::now();
    }

    fn facts(&self) -> DaemonFacts {
        let mut info = WireInfo::zeroed();
        info.set_daemon_version(env!("CARGO_PKG_VERSION"));
        info.pid = std::process::id();
        info.memories = u32::try_from(self.memories.len()).unwrap_or(u32::MAX);
        info.max_memories = MAX_MEMORIES as u32;
        info.uptime_ms = u64::try_from(self.started.elapsed().as_millis()).unwrap_or(u64::MAX);
        info.started_unix_ms = self.started_unix_ms;
        info.requests = self.requests
            + self
                .memories
                .iter()
                .map(|m| m.shared.requests.load(Ordering::Relaxed))
                .sum::<u64>();
        info.errors_refused = self.errors_refused
            + self
                .memories
                .iter()
                .map(|m| m.shared.errors_refused.load(Ordering::Relaxed))
                .sum::<u64>();
        info.clients = self.control.clients()
            + self
                .memories
                .iter()
                .map(|m| m.shared.clients.load(Ordering::Relaxed))
                .sum::<u32>();
        info.state = self.state.code();
        if let Some(side) = &self.follow {
            let now = unix_ms();
            info.leader_silent_ms = u32::try_from(side.link.silent_ms(now)).unwrap_or(u32::MAX);
            if self.state == DaemonState::Ready && !side.link.connected(now) {
                info.state = DaemonState::NotConnected.code();
            }
        }
        info.memories_failed = self
            .memories
            .iter()
            .filter(|m| m.state_code() == MemoryState::Failed.code())
            .count() as u32;
        info.budget_bytes = self.budget_bytes();
        info.committed_bytes = self.committed_bytes();
        DaemonFacts { info }
    }

    /// Serves the control service until SIGTERM/SIGINT. The memories are served by their
    /// own threads; this one sleeps in a WaitSet on the control service's wake listener
    /// whatever the poll mode, because status, list, create and drop need no microseconds.
    fn main_loop(&mut self, control_wake: &Listener<ipc::Service>) -> Result<(), DaemonError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| ipc_error("waitset", e))?;
        let _guard = waitset
            .attach_notification(control_wake)
            .map_err(|e| ipc_error("waitset attachment", e))?;
        while !self.signals.stop.load(Ordering::Relaxed) {
            let timeout = self.next_timeout();
            let slept = Instant::now();
            let outcome = waitset
                .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout);
            self.overslept = slept.elapsed().saturating_sub(timeout);
            if let Err(e) = outcome {
                tracing::warn!(error = ?e, "waiting for work failed");
            }
            drain(control_wake);
            self.cycle()?;
        }
        Ok(())
    }

    /// How long the loop may sleep: until the next timer, at most [`TICK`].
    fn next_timeout(&self) -> Duration {
        let mut t = TICK;
        if let Some(w) = self.watchdog {
            t = t.min((w / 2).saturating_sub(self.last_watchdog.elapsed()));
        }
        t.max(Duration::from_micros(100))
    }

    /// Serves the control requests waiting, then the timers.
    fn cycle(&mut self) -> Result<(), DaemonError> {
        if self.signals.reload.swap(false, Ordering::Relaxed) {
            self.reload();
        }
        self.serve_control()?;
        self.follow_commands();
        self.timers();
        if self.config.durability.on_storage_failure == OnStorageFailure::Exit
            && let Some(m) = self
                .memories
                .iter()
                .find(|m| m.state_code() == MemoryState::Failed.code())
        {
            return Err(DaemonError::MemoryFailed {
                memory: m.name.clone(),
            });
        }
        Ok(())
    }

    /// Carries out what the replication thread asks: seed a replica from the leader's
    /// snapshot, or drop one the leader no longer has.
    fn follow_commands(&mut self) {
        loop {
            let Some(side) = &self.follow else { return };
            let Ok(command) = side.commands.try_recv() else {
                return;
            };
            match command {
                Command::Seed {
                    memory,
                    seq,
                    payload,
                } => {
                    if let Some(i) = self.memories.iter().position(|m| m.name == memory)
                        && let Err(e) = self.drop_memory(i)
                    {
                        tracing::error!(memory = %memory, error = %e, "the old copy could not be removed; not seeding it again");
                        continue;
                    }
                    let dir = self.memory_dir(&memory);
                    if dir.exists()
                        && let Err(e) = std::fs::remove_dir_all(&dir)
                    {
                        tracing::error!(memory = %memory, dir = %dir.display(), error = %e, "a stale copy could not be removed");
                        continue;
                    }
                    let seeded =
                        DurableMemory::create_from_snapshot(FsStorage::new(), &dir, &payload, seq)
                            .map_err(|e| e.to_string())
                            .and_then(|store| {
                                self.attach(&memory, store).map_err(|e| format!("{e:#}"))
                            });
                    match seeded {
                        Ok(()) => {
                            self.save_manifest();
                            tracing::info!(memory = %memory, seq, bytes = payload.len(), "replica seeded from the leader's snapshot");
                        }
                        Err(e) => {
                            tracing::error!(memory = %memory, error = %e, "the replica could not be seeded; the replication thread tries again");
                        }
                    }
                }
                Command::Drop { memory } => {
                    if let Some(i) = self.memories.iter().position(|m| m.name == memory) {
                        match self.drop_memory(i) {
                            Ok(()) => {
                                tracing::info!(memory = %memory, "the leader dropped the memory; so did this replica");
                            }
                            Err(e) => {
                                tracing::error!(memory = %memory, error = %e, "dropping the replica failed");
                            }
                        }
                    }
                }
            }
        }
    }

    /// Stops serving memory `index` and deletes its data.
    fn drop_memory(&mut self, index: usize) -> Result<(), String> {
        let mut worker = self.memories.remove(index);
        if let Some(side) = &self.follow {
            side.registry
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .remove(&worker.name);
        }
        // The thread answers its waiting barriers `unknown-memory`; its ports, and with
        // them the memory's services, end with it.
        worker.request_stop(Stop::Drop);
        worker.join();
        let dir = worker.dir.clone();
        let name = worker.name.clone();
        drop(worker);
        self.refresh_facts();
        self.save_manifest();
        // The memory's manifest goes first: a crash part-way through the removal then leaves
        // files recovery reads as before manifests, not a manifest whose files are gone.
        let _ = std::fs::remove_file(dir.join("MANIFEST"));
        std::fs::remove_dir_all(&dir).map_err(|e| {
            format!(
                "memory {name:?} is no longer served, but {} could not be removed: {e}",
                dir.display()
            )
        })
    }

    fn timers(&mut self) {
        let now = Instant::now();
        if now.duration_since(self.last_facts) >= TICK {
            self.refresh_facts();
            self.report_link();
            for m in &self.memories {
                if m.thread_lost() && !self.lost_logged.contains(&m.name) {
                    tracing::error!(memory = %m.name, "the memory's thread ended unexpectedly; it is failed until sdmd restarts (the other memories keep serving)");
                    self.lost_logged.push(m.name.clone());
                }
            }
        }
        // This thread sleeps at most a TICK at a time; waking much later than asked means the
        // whole process was not running (SIGSTOP, a frozen VM, no CPU), every thread alike.
        let gap = std::mem::take(&mut self.overslept);
        if let Some(w) = self.watchdog {
            if gap >= w / 2 {
                tracing::warn!(
                    paused_ms = gap.as_millis() as u64,
                    "the whole process was paused for {:.1} s (SIGSTOP, a frozen VM, or no CPU for it): every thread was late at once, none is stuck; pinging systemd again",
                    gap.as_secs_f64()
                );
                notify(&[NotifyState::Watchdog]);
                self.last_watchdog = now;
            } else if now.duration_since(self.last_watchdog) >= w / 2 {
                self.watchdog_check(w);
                self.last_watchdog = now;
            }
        }
        if now.duration_since(self.last_cleanup) >= CLEANUP_EVERY {
            let state = self.node.try_cleanup_dead_nodes();
            if state.cleanups > 0 || state.failed_cleanups > 0 {
                tracing::info!(
                    cleaned = state.cleanups,
                    failed = state.failed_cleanups,
                    "reclaimed the resources of dead processes"
                );
            }
            self.last_cleanup = now;
        }
    }

    /// Tells systemd (`STATUS=`) when a follower's leader is reached or lost; the replication
    /// thread logs the same changes.
    fn report_link(&mut self) {
        let memories = self.memories.len();
        let Some(side) = &mut self.follow else { return };
        let now = unix_ms();
        let connected = side.link.connected(now);
        if side.link_status == Some(connected) {
            return;
        }
        side.link_status = Some(connected);
        let status = format!("{}; {memories} replica(s)", side.link.describe(now));
        notify(&[NotifyState::Status(&status)]);
    }

    /// Pings systemd unless a memory's thread is stuck: one that has not gone round its loop
    /// for a whole watchdog period stops the pings, so that systemd restarts the daemon
    /// rather than leaving the memory unanswered. The message names each late thread, how
    /// late it is and what it was doing.
    fn watchdog_check(&self, w: Duration) {
        let stuck: Vec<String> = self
            .memories
            .iter()
            .filter(|m| !m.alive_within(w))
            .map(|m| {
                if m.thread_lost() {
                    format!("thread sdm:{} has ended (it panicked)", m.name)
                } else {
                    format!(
                        "thread sdm:{} has not gone round its loop for {:.1} s, while {}",
                        m.name,
                        m.since_heartbeat().as_secs_f64(),
                        m.activity().describe()
                    )
                }
            })
            .collect();
        if stuck.is_empty() {
            notify(&[NotifyState::Watchdog]);
        } else {
            tracing::error!(
                "a memory is stuck: {} (watchdog period {:.1} s; this thread and the others run); not pinging systemd, so that it restarts sdmd",
                stuck.join("; "),
                w.as_secs_f64()
            );
        }
    }

    /// Answers what is in flight, tells every listening client that the daemon stops
    /// (`SHUTDOWN`), syncs and snapshots every memory, and answers what arrives meanwhile
    /// with `shutting-down`, for at least the configured grace period. The memories' threads
    /// do their part at the same time.
    fn shutdown(&mut self, clean: bool) {
        let stopping = Instant::now();
        self.state = DaemonState::ShuttingDown;
        notify(&[NotifyState::Stopping, NotifyState::Status("stopping")]);
        let why = if clean { Stop::Shutdown } else { Stop::Abort };
        if let Some(inboxes) = &self.settings.inboxes {
            inboxes.stop();
        }
        for m in &self.memories {
            m.request_stop(why);
        }
        if clean {
            // Requests that arrived before the signal still get their answers.
            if let Err(e) = self.serve_control() {
                tracing::error!(error = %format!("{e:#}"), "answering the last requests failed");
            }
        }
        self.control.notify_shutdown();
        let grace = self.settings.shutdown_grace;
        loop {
            while let Ok(Some(incoming)) = self.control.server.receive() {
                let r = incoming
                    .payload()
                    .refuse(ErrorCode::ShuttingDown, "the daemon is stopping");
                self.control.answer(Incoming::Local(incoming), &r);
            }
            if stopping.elapsed() >= grace {
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        for m in &mut self.memories {
            m.join();
        }
        tracing::info!("stopped");
    }
}

/// Physical memory of the machine in bytes (0 if unknown).
fn physical_memory_bytes() -> u64 {
    // SAFETY: sysconf has no preconditions.
    let (pages, size) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    u64::try_from(pages)
        .unwrap_or(0)
        .saturating_mul(u64::try_from(size).unwrap_or(0))
}

fn monotonic_now() -> NotifyState<'static> {
    NotifyState::monotonic_usec_now().unwrap_or(NotifyState::Status("reloading"))
}
