//! The daemon's settings: defaults < TOML file < `SDMD_*` environment < command line.

use std::path::{Path, PathBuf};
use std::time::Duration;

use clap::{Parser, ValueEnum};
use serde::{Deserialize, Serialize};

use crate::engine::{
    ConfigError, Fallback, FieldRange, JumpPolicy, MemoryConfig, MemoryConfigBuilder, Mode,
    POSE_START, Read, Reallocation, Storage,
};

/// How the daemon waits for work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Poll {
    /// Sleep in a WaitSet until a client signals (≈ 0 % CPU when idle).
    #[default]
    Blocking,
    /// Each memory's thread busy-polls its ports: the lowest latency, one core at 100 % per
    /// memory (control requests are still served by a sleeping thread).
    Spin,
}

/// When the write-ahead log is flushed to stable storage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum FsyncMode {
    /// fdatasync before every acknowledgement (group commit): no acknowledged write is lost.
    #[default]
    Always,
    /// fdatasync at least every `batch_window_ms`; acknowledgements do not wait, so a crash
    /// can lose up to one window of acknowledged writes.
    Batch,
}

/// What a memory whose storage failed while serving (a full disk, an I/O error) does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum OnStorageFailure {
    /// The memory refuses work (`storage-failure`) and reopens itself from its files with a
    /// growing wait (1 s doubling to 60 s) until the storage works again; the daemon and its
    /// other memories keep serving.
    #[default]
    Retry,
    /// The daemon exits with status 1, so that its service manager restarts it.
    Exit,
}

/// Durability settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DurabilityConfig {
    /// When the log is synced.
    pub fsync: FsyncMode,
    /// The longest time between syncs in batch mode, in milliseconds.
    pub batch_window_ms: u64,
    /// Snapshot each memory at least this often (seconds; 0 = never on a timer).
    pub snapshot_interval_s: u64,
    /// Snapshot a memory after this many logged operations (0 = never on a count).
    pub snapshot_after_ops: u64,
    /// What a memory whose storage failed does: retry on its own, or make the daemon exit.
    pub on_storage_failure: OnStorageFailure,
}

impl Default for DurabilityConfig {
    fn default() -> Self {
        Self {
            fsync: FsyncMode::Always,
            batch_window_ms: 10,
            snapshot_interval_s: 300,
            snapshot_after_ops: 100_000,
            on_storage_failure: OnStorageFailure::Retry,
        }
    }
}

impl DurabilityConfig {
    /// The batch window as a duration.
    pub fn batch_window(&self) -> Duration {
        Duration::from_millis(self.batch_window_ms)
    }
}

/// The Zenoh session's role (Zenoh's `mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ZenohMode {
    /// Talks to other peers directly (Zenoh's default).
    #[default]
    Peer,
    /// Connects to one router (or peer) given by `connect`.
    Client,
    /// Routes for other sessions.
    Router,
}

impl ZenohMode {
    /// The value of Zenoh's `mode` key.
    pub fn as_str(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        }
    }
}

/// The `[zenoh]` table: serving the memories between hosts (DESIGN.md §12). Off unless
/// `listen` or `connect` names an endpoint; nothing listens on a network by default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints (routers or peers) to connect to.
    pub connect: Vec<String>,
    /// The session's role.
    pub mode: ZenohMode,
    /// Zenoh's multicast scouting (discovering peers on the LAN); off by default.
    pub multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5) read first, for TLS, access control and anything
    /// else of Zenoh's; `listen`, `connect`, `mode` and `multicast_scouting` override it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config: Option<PathBuf>,
}

impl ZenohConfig {
    /// Whether the daemon serves over Zenoh at all.
    pub fn enabled(&self) -> bool {
        !self.listen.is_empty() || !self.connect.is_empty() || self.config.is_some()
    }
}

/// The `[follow]` table: keep read-only replicas of a leader daemon's memories (DESIGN.md
/// §12, `sdmd --follow`). Off unless `leader` names the leader's Zenoh endpoint.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FollowConfig {
    /// The leader's Zenoh endpoint (its `--zenoh-listen`), e.g. `tcp/10.0.0.2:7447`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leader: Option<String>,
    /// The leader's domain; this daemon's own domain when unset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub leader_domain: Option<String>,
}

impl FollowConfig {
    /// Whether this daemon is a follower.
    pub fn enabled(&self) -> bool {
        self.leader.is_some()
    }
}

/// Quantisation overrides of a memory; a field left out keeps its default.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldsSpec {
    /// All six joints (degrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joints: Option<FieldRange>,
    /// x of the tool centre point (metres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub x: Option<FieldRange>,
    /// y of the tool centre point (metres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub y: Option<FieldRange>,
    /// z of the tool centre point (metres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z: Option<FieldRange>,
    /// Roll (degrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub roll: Option<FieldRange>,
    /// Pitch (degrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pitch: Option<FieldRange>,
    /// Yaw (degrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw: Option<FieldRange>,
}

/// One `[[memory]]` table: a name and the engine settings that differ from the defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemorySpec {
    /// The memory's name (`[A-Za-z0-9_-]{1,48}`), used in service names `sdm/<name>/…`.
    pub name: String,
    /// Representation: `arithmetic`, `binary` or `sum-code`.
    pub mode: Mode,
    /// Activation radius in the mode's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Joints of every state, 1..=8 (default 6), fixed for the memory's life.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joints: Option<u32>,
    /// Maximum number of hard locations.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub capacity: Option<u32>,
    /// Minimum number of active locations after a write.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_active: Option<u32>,
    /// Allocate at a write's address when no location is this close; negative = never.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub novelty: Option<f64>,
    /// `random` or `least-recently-used`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reallocation: Option<Reallocation>,
    /// Arithmetic learning rate α.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub learning_rate: Option<f64>,
    /// `single-bit` or `counters`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub storage: Option<Storage>,
    /// `mean` or `majority`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub read: Option<Read>,
    /// `none` or `nearest`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fallback: Option<Fallback>,
    /// Seed of the memory's RNG.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// k of a k-fold memory (1..=8).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub folds: Option<u32>,
    /// κ of the read p = mean(d) + κ·(q − mean(a)); 0 is the paper's read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub read_gain: Option<f64>,
    /// Stream conditioning step (degrees in arithmetic mode, quantisation levels otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub min_step: Option<f64>,
    /// Jump limit in the same unit as `min_step`; absent: derived from the data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_step: Option<f64>,
    /// `flag`, `clamp` or `refuse`: what a jump does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jump: Option<JumpPolicy>,
    /// Quantisation overrides.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fields: Option<FieldsSpec>,
}

impl MemorySpec {
    /// The default memory `arm`: arithmetic, capacity 10000, α = 0.02, and the PA10-fitted
    /// radius 10 and conditioning step 6° stated explicitly — so that a controller streaming
    /// into the built-in memory learns each state at once, without ending a demonstration.
    /// A memory created without a radius or step (`sdmctl create`, `[[memory]]` without
    /// them) derives both from its first take instead (DESIGN §14).
    pub fn default_arm() -> Self {
        let mut config = MemoryConfig::defaults(Mode::Arithmetic);
        config.derive = crate::engine::Derive::NONE;
        Self::from_config("arm", &config)
    }

    /// A spec that states every setting of `config` explicitly — except those it derives
    /// from the data ([`MemoryConfig::derive`]), which it leaves out.
    pub fn from_config(name: &str, config: &MemoryConfig) -> Self {
        let f = &config.fields;
        Self {
            name: name.to_owned(),
            mode: config.mode,
            radius: (!config.derive.radius).then_some(config.radius),
            joints: Some(config.joints),
            capacity: Some(config.capacity),
            min_active: Some(config.min_active),
            novelty: Some(config.novelty.unwrap_or(-1.0)),
            reallocation: Some(config.reallocation),
            learning_rate: Some(config.learning_rate),
            storage: Some(config.storage),
            read: Some(config.read),
            fallback: Some(config.fallback),
            seed: Some(config.seed),
            folds: Some(config.folds),
            read_gain: Some(config.read_gain),
            min_step: (!config.derive.min_step).then_some(config.min_step),
            max_step: config.max_step,
            jump: Some(config.jump),
            fields: Some(FieldsSpec {
                // A level that follows the data is written as the range alone (resolution 0),
                // which reads back the same way.
                joints: Some(if config.derive.resolution {
                    FieldRange::derived(f[0].min, f[0].max)
                } else {
                    f[0]
                }),
                x: Some(f[POSE_START]),
                y: Some(f[POSE_START + 1]),
                z: Some(f[POSE_START + 2]),
                roll: Some(f[POSE_START + 3]),
                pitch: Some(f[POSE_START + 4]),
                yaw: Some(f[POSE_START + 5]),
            }),
        }
    }

    /// The engine configuration: the mode's defaults with this spec's settings applied.
    pub fn to_memory_config(&self) -> Result<MemoryConfig, ConfigError> {
        fn set<T>(
            b: MemoryConfigBuilder,
            v: Option<T>,
            f: fn(MemoryConfigBuilder, T) -> MemoryConfigBuilder,
        ) -> MemoryConfigBuilder {
            match v {
                Some(v) => f(b, v),
                None => b,
            }
        }
        let mut b = MemoryConfig::builder(self.mode);
        if self.mode == Mode::Binary && self.read.is_none() {
            b = b.read(Read::Majority);
        }
        b = set(b, self.radius, MemoryConfigBuilder::radius);
        b = set(b, self.joints, MemoryConfigBuilder::joints);
        b = set(b, self.capacity, MemoryConfigBuilder::capacity);
        b = set(b, self.min_active, MemoryConfigBuilder::min_active);
        if let Some(n) = self.novelty {
            b = b.novelty((n >= 0.0 || n.is_nan()).then_some(n));
        }
        b = set(b, self.reallocation, MemoryConfigBuilder::reallocation);
        b = set(b, self.learning_rate, MemoryConfigBuilder::learning_rate);
        b = set(b, self.storage, MemoryConfigBuilder::storage);
        b = set(b, self.read, MemoryConfigBuilder::read);
        b = set(b, self.fallback, MemoryConfigBuilder::fallback);
        b = set(b, self.seed, MemoryConfigBuilder::seed);
        b = set(b, self.folds, MemoryConfigBuilder::folds);
        b = set(b, self.read_gain, MemoryConfigBuilder::read_gain);
        b = set(b, self.min_step, MemoryConfigBuilder::min_step);
        if let Some(m) = self.max_step {
            b = b.max_step(Some(m));
        }
        b = set(b, self.jump, MemoryConfigBuilder::jump);
        let mut config = b.build()?;
        if let Some(f) = &self.fields {
            if let Some(j) = f.joints {
                for k in 0..config.joint_count() {
                    config.set_joint_field(k, j);
                }
            }
            for (k, v) in [f.x, f.y, f.z, f.roll, f.pitch, f.yaw]
                .into_iter()
                .enumerate()
            {
                if let Some(v) = v {
                    config.fields[POSE_START + k] = v;
                }
            }
            config.validate()?;
        }
        Ok(config)
    }
}

/// The daemon's configuration file (`sdmd.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// The iceoryx2 prefix that isolates this deployment (`[A-Za-z0-9_-]{1,32}`).
    pub domain: String,
    /// Where memories are kept; resolved at start-up when unset (see [`resolve_data_dir`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub data_dir: Option<PathBuf>,
    /// How the main loop waits.
    pub poll: Poll,
    /// A tracing `EnvFilter` directive, e.g. `info` or `sdm_service=debug`.
    pub log_filter: String,
    /// Durability settings.
    pub durability: DurabilityConfig,
    /// How long a stopping daemon keeps answering new requests with `shutting-down`
    /// (0..=10000 ms), so that clients learn at once rather than at their timeout.
    pub shutdown_grace_ms: u64,
    /// Serving between hosts over Zenoh.
    pub zenoh: ZenohConfig,
    /// Following a leader: every memory is then a read-only replica of the leader's.
    pub follow: FollowConfig,
    /// Clients admitted per memory and on `sdm/control` (1..=4096): every `Client` holds a
    /// port on both, `sdmctl` one for a moment. Each slot reserves 128 KiB of shared memory
    /// per service at start (128 slots: 16 MiB per memory and 16 MiB for control, backed by
    /// memory only as responses use it; a file size limit, `LimitFSIZE=`, must allow the
    /// segment). Read at start; a reload does not change it.
    pub max_clients: usize,
    /// Threads that compute one memory's predictions when several clients' requests wait at
    /// once (1..=64; 1: the memory's own thread alone). Writes stay in order on the memory's
    /// thread; the threads are shared by all memories. Read at start.
    pub read_threads: usize,
    /// With read threads: a run of predictions that waited together is split over them
    /// when its estimated work (the memory's recent engine time per prediction × their
    /// number) is at least this many microseconds (0..=1000000; 0 splits every run of two or
    /// more). Read at start.
    pub read_split_us: u64,
    /// Memories to host; when none is configured, the daemon hosts the default `arm`.
    #[serde(rename = "memory")]
    pub memories: Vec<MemorySpec>,
}

impl Default for DaemonConfig {
    fn default() -> Self {
        Self {
            domain: DEFAULT_DOMAIN.to_owned(),
            data_dir: None,
            poll: Poll::Blocking,
            log_filter: "info".to_owned(),
            durability: DurabilityConfig::default(),
            shutdown_grace_ms: 100,
            zenoh: ZenohConfig::default(),
            follow: FollowConfig::default(),
            max_clients: sdm_proto::qos::DEFAULT_MAX_CLIENTS,
            read_threads: DEFAULT_READ_THREADS,
            read_split_us: super::readers::DEFAULT_SPLIT_US,
            memories: Vec::new(),
        }
    }
}

impl DaemonConfig {
    /// The limits the daemon's services are created with (`max_clients`; a value outside
    /// the valid range, which [`validate`] refuses, gives the default).
    pub fn limits(&self) -> sdm_proto::qos::Limits {
        sdm_proto::qos::Limits::new(self.max_clients).unwrap_or_default()
    }
}

/// The domain used when none is given.
pub const DEFAULT_DOMAIN: &str = "sdm";

/// Read threads when none is configured (see [`DaemonConfig::read_threads`]).
pub const DEFAULT_READ_THREADS: usize = 2;

/// The most read threads a daemon starts.
pub const MAX_READ_THREADS: usize = 64;

/// The `sdmd` command line. Every option can also come from an `SDMD_*` variable.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "sdmd",
    version,
    about = "The sdm daemon: sparse distributed memories for robot arms, served over iceoryx2 shared memory (and, with --zenoh-listen, over Zenoh to other hosts).",
    after_help = "Settings: defaults < config file < SDMD_* environment < command line.\n\
Config file: --config, else $XDG_CONFIG_HOME/sdmd/sdmd.toml, else /etc/sdmd/sdmd.toml.\n\
\n\
Zenoh: nothing listens unless --zenoh-listen (or [zenoh] listen/connect) is given; multicast\n\
scouting is off. Keys: sdm/<domain>/control, sdm/<domain>/<memory>/rpc, sdm/<domain>/<memory>/stream,\n\
and for followers sdm/<domain>/<memory>/log and .../catchup.\n\
Restrict access (Zenoh access control, TLS via [zenoh] config) before exposing an endpoint.\n\
\n\
Replicas: --follow ENDPOINT (with --leader-domain) keeps read-only copies of the leader's memories,\n\
served here over shared memory; writes are refused read-only (code 17), sdmctl status shows the lag.\n\
\n\
Signals: SIGTERM/SIGINT stop cleanly (exit 0); SIGHUP reloads the configuration.\n\
\n\
Exit status:\n  0  stopped cleanly\n  1  a failure a retry may cure (IPC, a full disk, a read-only or unreadable data directory)\n  2  bad usage or an invalid configuration\n  3  stored data refused (corruption, a missing log or snapshot, missing log records, or a configuration\n     that conflicts with it); --accept-data-loss starts anyway\n  4  another sdmd holds the data directory or serves the domain\n\n\
A storage failure while running fails only the memory it happened to (its requests are answered\n\
storage-failure, `sdmctl status` shows it FAILED); the daemon and its other memories keep serving.\n\
The memory reopens itself from its files, after 1 s and then waits doubling to 60 s, until the\n\
storage works again, keeping every acknowledged write. With --on-storage-failure exit the daemon\n\
exits 1 instead, for its service manager to restart it."
)]
pub struct Cli {
    /// The configuration file (TOML).
    #[arg(long, env = "SDMD_CONFIG", value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The iceoryx2 domain (prefix) that isolates this deployment.
    #[arg(long, env = "SDMD_DOMAIN", value_name = "NAME")]
    pub domain: Option<String>,
    /// Where memories are kept.
    #[arg(long, env = "SDMD_DATA_DIR", value_name = "DIR")]
    pub data_dir: Option<PathBuf>,
    /// How the main loop waits for work.
    #[arg(long, env = "SDMD_POLL", value_enum)]
    pub poll: Option<Poll>,
    /// Log filter (tracing EnvFilter syntax); RUST_LOG is honoured when this is unset.
    #[arg(long, env = "SDMD_LOG", value_name = "FILTER")]
    pub log_filter: Option<String>,
    /// When the write-ahead log is synced.
    #[arg(long, env = "SDMD_FSYNC", value_enum)]
    pub fsync: Option<FsyncMode>,
    /// The longest time between syncs with `--fsync batch`.
    #[arg(long, env = "SDMD_FSYNC_WINDOW_MS", value_name = "MS")]
    pub fsync_window_ms: Option<u64>,
    /// Snapshot every memory at least this often (0 = only on demand or count).
    #[arg(long, env = "SDMD_SNAPSHOT_INTERVAL_S", value_name = "SECONDS")]
    pub snapshot_interval_s: Option<u64>,
    /// What a memory whose storage fails while serving does (replaces `[durability]
    /// on_storage_failure`): `retry` on its own, or `exit` the daemon (status 1).
    #[arg(long, env = "SDMD_ON_STORAGE_FAILURE", value_enum, value_name = "WHAT")]
    pub on_storage_failure: Option<OnStorageFailure>,
    /// Start even if a memory's log lacks records its manifest says were durable (a deleted
    /// or truncated segment, a deleted log) or has a hole between segments: each memory is
    /// recovered up to its first missing record, the log says how many records are dropped,
    /// segments after the hole are renamed `*.dropped`, and the manifest is rewritten. Without
    /// it such a memory is refused (exit 3). An operator's decision for one start; not a
    /// setting.
    #[arg(long)]
    pub accept_data_loss: bool,
    /// How long a stopping daemon answers new requests with `shutting-down`.
    #[arg(long, env = "SDMD_SHUTDOWN_GRACE_MS", value_name = "MS")]
    pub shutdown_grace_ms: Option<u64>,
    /// Serve every memory and the control operations over Zenoh on this endpoint, e.g.
    /// `tcp/127.0.0.1:7447` (repeatable; replaces `[zenoh] listen`). Key expressions under
    /// `sdm/<domain>/…` (see proto/LAYOUT.md). Anyone who reaches the endpoint can use
    /// the memories: restrict it first (README, "Over Zenoh").
    #[arg(
        long,
        env = "SDMD_ZENOH_LISTEN",
        value_name = "ENDPOINT",
        value_delimiter = ','
    )]
    pub zenoh_listen: Vec<String>,
    /// Connect the daemon's Zenoh session to this router or peer (repeatable; replaces
    /// `[zenoh] connect`).
    #[arg(
        long,
        env = "SDMD_ZENOH_CONNECT",
        value_name = "ENDPOINT",
        value_delimiter = ','
    )]
    pub zenoh_connect: Vec<String>,
    /// The Zenoh session's role.
    #[arg(long, env = "SDMD_ZENOH_MODE", value_enum)]
    pub zenoh_mode: Option<ZenohMode>,
    /// Run as a read-only replica of the leader sdmd serving Zenoh on this endpoint: its
    /// memories appear here, follow its log records, serve predictions over shared memory and
    /// refuse writes (`read-only`). Replaces `[follow] leader`.
    #[arg(long, env = "SDMD_FOLLOW", value_name = "ENDPOINT")]
    pub follow: Option<String>,
    /// The leader's domain (default: this daemon's). Replaces `[follow] leader_domain`.
    #[arg(long, env = "SDMD_LEADER_DOMAIN", value_name = "NAME")]
    pub leader_domain: Option<String>,
    /// Clients admitted per memory and on sdm/control (1..=4096; default 128). Replaces
    /// `max_clients`.
    #[arg(long, env = "SDMD_MAX_CLIENTS", value_name = "N")]
    pub max_clients: Option<usize>,
    /// Threads computing one memory's predictions in parallel when several wait (1..=64;
    /// default 2). Replaces `read_threads`.
    #[arg(long, env = "SDMD_READ_THREADS", value_name = "N")]
    pub read_threads: Option<usize>,
    /// Split a run of waiting predictions over the read threads only when its estimated
    /// work is at least this (µs; default 100; 0: always). Replaces `read_split_us`.
    #[arg(long, env = "SDMD_READ_SPLIT_US", value_name = "US")]
    pub read_split_us: Option<u64>,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}

/// The configuration could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The configuration file could not be read.
    #[error("cannot read the configuration file {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The configuration file is not valid TOML for sdmd.
    #[error("invalid configuration file {path}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A setting has an unusable value.
    #[error("invalid setting: {0}")]
    Invalid(String),
    /// A memory's engine settings make no sense.
    #[error("memory {name}: invalid settings")]
    Memory {
        /// The memory.
        name: String,
        /// The cause.
        #[source]
        source: ConfigError,
    },
}

/// The configuration file that applies: the given one, or the first that exists of
/// `$XDG_CONFIG_HOME/sdmd/sdmd.toml` and `/etc/sdmd/sdmd.toml`.
pub fn config_path(given: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = given {
        return Some(p.to_path_buf());
    }
    let xdg = std::env::var_os("XDG_CONFIG_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".config")));
    let candidates = xdg
        .map(|d| d.join("sdmd/sdmd.toml"))
        .into_iter()
        .chain(std::iter::once(PathBuf::from("/etc/sdmd/sdmd.toml")));
    candidates.into_iter().find(|p| p.is_file())
}

/// Reads and validates the effective configuration for a command line.
pub fn load(cli: &Cli) -> Result<DaemonConfig, LoadError> {
    let mut config = match config_path(cli.config.as_deref()) {
        Some(path) => {
            let text = std::fs::read_to_string(&path).map_err(|source| LoadError::Read {
                path: path.clone(),
                source,
            })?;
            parse(&text).map_err(|source| LoadError::Parse {
                path,
                source: Box::new(source),
            })?
        }
        None => DaemonConfig::default(),
    };
    if let Some(d) = &cli.domain {
        config.domain.clone_from(d);
    }
    if let Some(d) = &cli.data_dir {
        config.data_dir = Some(d.clone());
    }
    if let Some(p) = cli.poll {
        config.poll = p;
    }
    match (&cli.log_filter, std::env::var("RUST_LOG")) {
        (Some(f), _) => config.log_filter.clone_from(f),
        (None, Ok(f)) if !f.is_empty() => config.log_filter = f,
        _ => {}
    }
    if let Some(f) = cli.fsync {
        config.durability.fsync = f;
    }
    if let Some(w) = cli.fsync_window_ms {
        config.durability.batch_window_ms = w;
    }
    if let Some(s) = cli.snapshot_interval_s {
        config.durability.snapshot_interval_s = s;
    }
    if let Some(o) = cli.on_storage_failure {
        config.durability.on_storage_failure = o;
    }
    if let Some(g) = cli.shutdown_grace_ms {
        config.shutdown_grace_ms = g;
    }
    if !cli.zenoh_listen.is_empty() {
        config.zenoh.listen.clone_from(&cli.zenoh_listen);
    }
    if !cli.zenoh_connect.is_empty() {
        config.zenoh.connect.clone_from(&cli.zenoh_connect);
    }
    if let Some(m) = cli.zenoh_mode {
        config.zenoh.mode = m;
    }
    if let Some(e) = &cli.follow {
        config.follow.leader = Some(e.clone());
    }
    if let Some(d) = &cli.leader_domain {
        config.follow.leader_domain = Some(d.clone());
    }
    if let Some(n) = cli.max_clients {
        config.max_clients = n;
    }
    if let Some(n) = cli.read_threads {
        config.read_threads = n;
    }
    if let Some(us) = cli.read_split_us {
        config.read_split_us = us;
    }
    if config.follow.enabled() && !config.memories.is_empty() {
        return Err(LoadError::Invalid(
            "a follower's memories come from its leader: remove the [[memory]] tables or --follow"
                .into(),
        ));
    }
    if config.memories.is_empty() && !config.follow.enabled() {
        config.memories.push(MemorySpec::default_arm());
    }
    validate(&config)?;
    Ok(config)
}

/// Parses a configuration file's text.
pub fn parse(text: &str) -> Result<DaemonConfig, toml::de::Error> {
    toml::from_str(text)
}

/// Checks every setting; memories are checked by building their engine configuration.
pub fn validate(config: &DaemonConfig) -> Result<(), LoadError> {
    if !sdm_proto::names::valid_domain(&config.domain) {
        return Err(LoadError::Invalid(format!(
            "domain {:?}: use 1 to 32 of A-Z a-z 0-9 _ -",
            config.domain
        )));
    }
    if config.shutdown_grace_ms > 10_000 {
        return Err(LoadError::Invalid(format!(
            "shutdown_grace_ms must lie in 0..=10000, got {}",
            config.shutdown_grace_ms
        )));
    }
    if sdm_proto::qos::Limits::new(config.max_clients).is_none() {
        return Err(LoadError::Invalid(format!(
            "max_clients must lie in 1..={}, got {}",
            sdm_proto::qos::MAX_CLIENTS,
            config.max_clients
        )));
    }
    if !(1..=MAX_READ_THREADS).contains(&config.read_threads) {
        return Err(LoadError::Invalid(format!(
            "read_threads must lie in 1..={MAX_READ_THREADS}, got {}",
            config.read_threads
        )));
    }
    if config.read_split_us > 1_000_000 {
        return Err(LoadError::Invalid(format!(
            "read_split_us must lie in 0..=1000000, got {}",
            config.read_split_us
        )));
    }
    if config.durability.fsync == FsyncMode::Batch && config.durability.batch_window_ms == 0 {
        return Err(LoadError::Invalid(
            "batch_window_ms must be at least 1".into(),
        ));
    }
    // Checked here, so that a typo is bad usage (exit 2) in one line, not a failure inside
    // Zenoh; it also keeps quotes out of the JSON5 the endpoints are put in.
    for e in config
        .zenoh
        .listen
        .iter()
        .chain(&config.zenoh.connect)
        .chain(&config.follow.leader)
    {
        sdm_proto::names::check_endpoint(e).map_err(|e| LoadError::Invalid(e.to_string()))?;
    }
    if let Some(d) = &config.follow.leader_domain
        && !sdm_proto::names::valid_domain(d)
    {
        return Err(LoadError::Invalid(format!(
            "leader_domain {d:?}: use 1 to 32 of A-Z a-z 0-9 _ -"
        )));
    }
    if config.follow.enabled() && !cfg!(feature = "zenoh") {
        return Err(LoadError::Invalid(
            "--follow needs Zenoh, but this sdmd was built without the `zenoh` feature".into(),
        ));
    }
    if config.zenoh.enabled() && !cfg!(feature = "zenoh") {
        return Err(LoadError::Invalid(
            "[zenoh] is set, but this sdmd was built without the `zenoh` feature".into(),
        ));
    }
    tracing_subscriber::EnvFilter::try_new(&config.log_filter)
        .map_err(|e| LoadError::Invalid(format!("log_filter {:?}: {e}", config.log_filter)))?;
    let mut names = std::collections::BTreeSet::new();
    for m in &config.memories {
        if !valid_name(&m.name, 48) {
            return Err(LoadError::Invalid(format!(
                "memory name {:?}: use 1 to 48 of A-Z a-z 0-9 _ -",
                m.name
            )));
        }
        if !names.insert(m.name.as_str()) {
            return Err(LoadError::Invalid(format!(
                "memory {} is configured twice",
                m.name
            )));
        }
        m.to_memory_config().map_err(|source| LoadError::Memory {
            name: m.name.clone(),
            source,
        })?;
    }
    Ok(())
}

/// Names of domains and memories: 1 to `max` of `A-Z a-z 0-9 _ -`.
pub fn valid_name(name: &str, max: usize) -> bool {
    (1..=max).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// The data directory: the configured one, else systemd's `$STATE_DIRECTORY`, else
/// `/var/lib/sdmd` for root, else `$XDG_STATE_HOME/sdmd` (`~/.local/state/sdmd`).
pub fn resolve_data_dir(config: &DaemonConfig) -> PathBuf {
    if let Some(d) = &config.data_dir {
        return d.clone();
    }
    if let Some(d) = std::env::var_os("STATE_DIRECTORY") {
        // systemd may pass several colon-separated directories; the first is ours.
        let s = d.to_string_lossy().into_owned();
        if let Some(first) = s.split(':').next().filter(|f| !f.is_empty()) {
            return PathBuf::from(first);
        }
    }
    // SAFETY: geteuid has no preconditions and cannot fail.
    if unsafe { libc::geteuid() } == 0 {
        return PathBuf::from("/var/lib/sdmd");
    }
    let state = std::env::var_os("XDG_STATE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/state")))
        .unwrap_or_else(|| PathBuf::from("."));
    state.join("sdmd")
}

/// The configuration as TOML, memories with every setting explicit (for `--print-config`).
pub fn to_toml(config: &DaemonConfig) -> Result<String, LoadError> {
    let mut explicit = config.clone();
    for m in &mut explicit.memories {
        let c = m.to_memory_config().map_err(|source| LoadError::Memory {
            name: m.name.clone(),
            source,
        })?;
        *m = MemorySpec::from_config(&m.name, &c);
    }
    toml::to_string(&explicit).map_err(|e| LoadError::Invalid(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A memory's settings as a `[[memory]]` table and back are the same settings: every
    /// joint count, with the pose fields where the datum keeps them.
    #[test]
    fn a_memory_spec_states_every_setting_of_its_config() {
        for joints in [1, 6, 7, 8] {
            for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
                let mut c = MemoryConfig::builder(mode)
                    .joints(joints)
                    .joint_range(FieldRange::new(-90.0, 90.0, 0.5))
                    .radius(4.0)
                    .min_step(1.0)
                    .build()
                    .unwrap_or_else(|e| panic!("{e}"));
                c.fields[POSE_START] = FieldRange::new(-0.5, 0.5, 0.001);
                c.fields[POSE_START + 5] = FieldRange::new(-90.0, 90.0, 0.1);
                let spec = MemorySpec::from_config("m", &c);
                assert_eq!(spec.joints, Some(joints));
                let back = spec.to_memory_config().unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(back, c, "{joints} joints, {mode:?}");
            }
        }
        // A range whose level follows the data prints as the range alone and reads back so.
        for mode in [Mode::Binary, Mode::SumCode] {
            let c = MemoryConfig::builder(mode)
                .joint_range(FieldRange::derived(-90.0, 90.0))
                .build()
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(c.derive.resolution);
            let spec = MemorySpec::from_config("m", &c);
            let joints = spec.fields.as_ref().and_then(|f| f.joints);
            assert_eq!(joints, Some(FieldRange::derived(-90.0, 90.0)), "{mode:?}");
            let back = spec.to_memory_config().unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(back, c, "{mode:?}");
        }
        let arm = MemorySpec::default_arm()
            .to_memory_config()
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(arm.fields, crate::engine::DEFAULT_FIELDS);
    }
}
