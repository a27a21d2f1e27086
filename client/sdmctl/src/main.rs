//! `sdmctl`: the operator's command line for a running `sdmd`. See `sdmctl --help`.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use sdm_client::{
    Client, ConnectError, Control, DaemonInfo, DaemonState, Effective, EffectiveSettings,
    ErrorCode, Fallback, JumpPolicy, MEAN_DISTANCE_EXACT_LIMIT, MeanDistance, MemorySettings,
    MemoryState, Mode, Poll, Prediction, ReadRule, Reallocation, ReplicaStats, RequestError,
    SettingSource, Stats, Storage,
};
use serde_json::{Value, json};

#[derive(Debug, Parser)]
#[command(
    name = "sdmctl",
    version,
    about = "Operate a running sdmd: status, statistics, predictions, snapshots, creating and dropping memories.",
    after_help = "Exit status:\n  0  success\n  1  the daemon refused the request or failed (message on stderr)\n  2  bad usage\n  3  no daemon could be reached (not running on this domain, no answer in time, or it runs as another user)\n  4  a limit is reached (limit-reached): every client slot is taken (raise sdmd --max-clients), 16 memories, or a setting's maximum\n  5  status: the daemon is a follower that has not heard from its leader for 3 s or more (state not-connected); the status is printed all the same\n\nEnvironment: SDM_DOMAIN sets --domain, SDM_ZENOH_CONNECT --zenoh-connect (sdmd reads SDMD_DOMAIN: SDMD_* configure the daemon, SDM_* the clients)."
)]
struct Cli {
    /// The daemon's domain (its --domain).
    #[arg(long, global = true, env = "SDM_DOMAIN", default_value = sdm_client::DEFAULT_DOMAIN)]
    domain: String,
    /// Reach the daemon over Zenoh at this endpoint (its --zenoh-listen, e.g.
    /// tcp/192.0.2.7:7447) instead of shared memory.
    #[arg(
        long,
        global = true,
        env = "SDM_ZENOH_CONNECT",
        value_name = "ENDPOINT"
    )]
    zenoh_connect: Option<String>,
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// How long to wait for each answer, in milliseconds.
    #[arg(long, global = true, default_value_t = 5000, value_name = "MS")]
    timeout_ms: u64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The daemon's version, uptime and memories.
    Status,
    /// A memory's statistics and settings.
    Stats {
        /// The memory.
        #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
        memory: String,
    },
    /// Ask a memory where the arm goes next from the given joints.
    Predict {
        /// The memory.
        #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
        memory: String,
        /// Joint angles in degrees, comma separated.
        #[arg(
            long,
            value_delimiter = ',',
            num_args = 1,
            allow_hyphen_values = true,
            required = true
        )]
        joints: Vec<f64>,
        /// Skip the average-distance diagnostic.
        #[arg(long, conflicts_with = "mean_distance")]
        no_mean_distance: bool,
        /// Compute the exact average distance whatever it costs: an arithmetic memory of
        /// more than 16384 locations skips it otherwise (a scan of every location).
        #[arg(long)]
        mean_distance: bool,
        /// Answer "no neighbours" instead of falling back to the nearest location.
        #[arg(long)]
        no_fallback: bool,
    },
    /// Write a snapshot of a memory now.
    Snapshot {
        /// The memory.
        #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
        memory: String,
    },
    /// Create a memory; unset options take the daemon's defaults.
    Create {
        /// The new memory's name (A-Z a-z 0-9 _ -, at most 48).
        memory: String,
        /// Representation.
        #[arg(long, value_enum)]
        mode: Option<ModeArg>,
        /// Activation radius: degrees (arithmetic) or bits (binary, sum-code).
        #[arg(long)]
        radius: Option<f64>,
        /// Most hard locations.
        #[arg(long)]
        capacity: Option<u32>,
        /// Minimum active locations after a write.
        #[arg(long)]
        min_active: Option<u32>,
        /// Allocate at a write's address when no location is this close (negative: never).
        #[arg(long, allow_hyphen_values = true)]
        novelty: Option<f64>,
        /// Arithmetic learning rate.
        #[arg(long)]
        learning_rate: Option<f64>,
        /// Datum storage (binary, sum-code).
        #[arg(long, value_enum)]
        storage: Option<StorageArg>,
        /// Read rule.
        #[arg(long, value_enum)]
        read: Option<ReadArg>,
        /// Answer to an empty neighbourhood.
        #[arg(long, value_enum)]
        fallback: Option<FallbackArg>,
        /// Reallocation policy of a full memory.
        #[arg(long, value_enum)]
        reallocation: Option<ReallocationArg>,
        /// RNG seed (default 0).
        #[arg(long)]
        seed: Option<u64>,
        /// Joints of every state, 1..=8 (default 6): a 7-joint arm needs a 7-joint memory.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=8))]
        joints: Option<u32>,
        /// Quantisation of every joint: min,max,resolution in degrees, e.g. -185,185,0.1.
        #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true)]
        joint_range: Option<Vec<f64>>,
        /// k of a k-fold memory, 1..=8: follows paths that cross or recur.
        #[arg(long)]
        folds: Option<u32>,
        /// κ of the read p = mean(d) + κ·(q − mean(a)); 0 is the paper's read.
        #[arg(long)]
        read_gain: Option<f64>,
        /// Stream conditioning step (degrees in arithmetic mode, quantisation levels otherwise).
        #[arg(long)]
        min_step: Option<f64>,
        /// Jump limit in the same unit (default: derived from the data).
        #[arg(long)]
        max_step: Option<f64>,
        /// What a jump does.
        #[arg(long, value_enum)]
        jump: Option<JumpArg>,
    },
    /// The memories the daemon serves.
    List,
    /// Stop serving a memory and delete its data for good.
    Drop {
        /// The memory.
        memory: String,
        /// Confirm: the memory's snapshots and log are deleted.
        #[arg(long)]
        yes: bool,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ModeArg {
    Arithmetic,
    Binary,
    SumCode,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum StorageArg {
    SingleBit,
    Counters,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ReadArg {
    Mean,
    Majority,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum FallbackArg {
    Nearest,
    None,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum JumpArg {
    Flag,
    Clamp,
    Refuse,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ReallocationArg {
    Random,
    LeastRecentlyUsed,
}

thread_local! {
    /// Everything sdmctl prints, written to stdout once at the end, so that a closed or
    /// broken stdout is an error with a message, not a panic.
    static OUT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// `println!` into [`OUT`].
macro_rules! outln {
    ($($arg:tt)*) => {
        OUT.with(|o| {
            let mut o = o.borrow_mut();
            o.push_str(&format!($($arg)*));
            o.push('\n');
        })
    };
}

/// Writes what was printed; a stdout that cannot take it is reported on stderr.
fn flush_output() -> Result<(), std::io::Error> {
    use std::io::Write as _;
    let text = OUT.with(|o| std::mem::take(&mut *o.borrow_mut()));
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes())?;
    stdout.flush()
}

/// A failure and the exit status it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
    /// The answer was printed (a status that is not healthy): `--json` prints no error
    /// object after it; the exit status and stderr say the rest.
    answered: bool,
}

impl From<ConnectError> for Failure {
    fn from(e: ConnectError) -> Self {
        let code = match &e {
            ConnectError::NoDaemon { .. }
            | ConnectError::DaemonNotRunning
            | ConnectError::PermissionDenied { .. } => 3,
            ConnectError::Request(RequestError::Timeout(_)) => 3,
            ConnectError::Request(e) if e.code() == Some(ErrorCode::LimitReached) => 4,
            ConnectError::InvalidName { .. } | ConnectError::InvalidEndpoint(_) => 2,
            _ => 1,
        };
        Self {
            code,
            error: anyhow::Error::new(e),
            answered: false,
        }
    }
}

impl From<RequestError> for Failure {
    fn from(e: RequestError) -> Self {
        let code = match &e {
            RequestError::Timeout(_) => 3,
            RequestError::InvalidInput(_) => 2,
            e if e.code() == Some(ErrorCode::LimitReached) => 4,
            _ => 1,
        };
        Self {
            code,
            error: anyhow::Error::new(e),
            answered: false,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = run(&cli);
    if let Err(f) = &result
        && cli.json
        && !f.answered
    {
        let code = f
            .error
            .downcast_ref::<RequestError>()
            .or_else(|| match f.error.downcast_ref::<ConnectError>() {
                Some(ConnectError::Request(e)) => Some(e),
                _ => None,
            })
            .and_then(RequestError::code)
            .map(|c| c.name());
        outln!(
            "{}",
            json!({ "error": format!("{:#}", f.error), "code": code, "exit": f.code })
        );
    }
    if let Err(e) = flush_output() {
        eprintln!("sdmctl: cannot write to stdout: {e}");
        return ExitCode::from(1);
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("sdmctl: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

fn client(cli: &Cli, memory: &str) -> Result<Client, Failure> {
    let mut b = Client::builder()
        .domain(&cli.domain)
        .memory(memory)
        .timeout(Duration::from_millis(cli.timeout_ms));
    if let Some(e) = &cli.zenoh_connect {
        b = b.zenoh_connect(e);
    }
    Ok(b.connect()?)
}

fn control(cli: &Cli) -> Result<Control, Failure> {
    if let Some(e) = &cli.zenoh_connect {
        return Ok(Control::connect_zenoh(
            e,
            &cli.domain,
            Duration::from_millis(cli.timeout_ms),
        )?);
    }
    Ok(Control::connect_with(
        &cli.domain,
        Duration::from_millis(cli.timeout_ms),
        Poll::Blocking,
    )?)
}

fn run(cli: &Cli) -> Result<(), Failure> {
    match &cli.command {
        Command::Status => {
            let mut c = control(cli)?;
            let info = c.status()?;
            let memories = c.memories()?;
            // A follower's memories are replicas: their lag is part of the daemon's status.
            let replicas: Vec<Option<ReplicaStats>> = memories
                .iter()
                .map(|(n, _)| c.memory_stats(n).ok().and_then(|s| s.replica))
                .collect();
            let names: Vec<String> = memories
                .iter()
                .map(|(n, st)| match st {
                    Some(MemoryState::Failed) => format!("{n} (FAILED)"),
                    _ => n.clone(),
                })
                .collect();
            if cli.json {
                let list: Vec<Value> = memories
                    .iter()
                    .zip(&replicas)
                    .map(|((n, st), r)| {
                        let mut m = json!({ "name": n, "state": st.map(|s| s.name()) });
                        if let Some(r) = r {
                            m["replica"] = replica_json(r);
                        }
                        m
                    })
                    .collect();
                outln!(
                    "{}",
                    json!({ "daemon": info_json(&info), "memories": list })
                );
            } else {
                outln!(
                    "sdmd {} (pid {}) on domain {}: {}, up {:.1} s",
                    info.version,
                    info.pid,
                    cli.domain,
                    info.state,
                    info.uptime.as_secs_f64()
                );
                outln!(
                    "requests {}  refused {}  clients {}",
                    info.requests,
                    info.errors_refused,
                    info.clients
                );
                if info.state == DaemonState::NotConnected.name() {
                    outln!("leader: {}", not_connected(&info));
                }
                outln!("memories ({}): {}", names.len(), names.join(", "));
                for ((n, _), r) in memories.iter().zip(&replicas) {
                    if let Some(r) = r {
                        outln!("  {n}: {}", replica_line(r));
                    }
                }
            }
            if info.state == DaemonState::NotConnected.name() {
                return Err(Failure {
                    code: 5,
                    error: anyhow::anyhow!(
                        "this follower is {}; its replicas are not updated",
                        not_connected(&info)
                    ),
                    answered: true,
                });
            }
        }
        Command::List => {
            let names = control(cli)?.list()?;
            if cli.json {
                outln!("{}", json!(names));
            } else {
                for n in names {
                    outln!("{n}");
                }
            }
        }
        Command::Drop { memory, yes } => {
            if !yes {
                return Err(Failure {
                    code: 2,
                    error: anyhow::anyhow!(
                        "dropping {memory} deletes its data for good: add --yes"
                    ),
                    answered: false,
                });
            }
            control(cli)?.drop_memory(memory)?;
            if cli.json {
                outln!("{}", json!({ "dropped": memory }));
            } else {
                outln!("memory {memory} dropped");
            }
        }
        Command::Stats { memory } => {
            let stats = client(cli, memory)?.stats()?;
            print_stats(cli.json, memory, &stats);
        }
        Command::Snapshot { memory } => {
            let stats = client(cli, memory)?.snapshot()?;
            if cli.json {
                outln!("{}", stats_json(memory, &stats));
            } else {
                outln!(
                    "memory {memory}: snapshot written at write {} ({} locations)",
                    stats.snapshot_seq,
                    stats.locations
                );
            }
        }
        Command::Predict {
            memory,
            joints,
            no_mean_distance,
            mean_distance,
            no_fallback,
        } => {
            let mut c = client(cli, memory)?;
            let options = sdm_client::PredictOptions {
                mean_distance: if *no_mean_distance {
                    MeanDistance::Skip
                } else if *mean_distance {
                    MeanDistance::Always
                } else {
                    MeanDistance::Auto
                },
                fallback: !no_fallback,
            };
            let p = c.predict_with(joints, options)?;
            print_prediction(cli.json, &p);
        }
        Command::Create {
            memory,
            mode,
            radius,
            capacity,
            min_active,
            novelty,
            learning_rate,
            storage,
            read,
            fallback,
            reallocation,
            seed,
            joints,
            joint_range,
            folds,
            read_gain,
            min_step,
            max_step,
            jump,
        } => {
            let joint_range = match joint_range.as_deref() {
                None => None,
                Some([a, b, c]) => Some((*a, *b, *c)),
                Some(other) => {
                    return Err(Failure {
                        code: 2,
                        error: anyhow::anyhow!(
                            "--joint-range takes min,max,resolution (three numbers), got {} values",
                            other.len()
                        ),
                        answered: false,
                    });
                }
            };
            let settings = MemorySettings {
                mode: mode.map(|m| match m {
                    ModeArg::Arithmetic => Mode::Arithmetic,
                    ModeArg::Binary => Mode::Binary,
                    ModeArg::SumCode => Mode::SumCode,
                }),
                radius: *radius,
                capacity: *capacity,
                min_active: *min_active,
                novelty: *novelty,
                learning_rate: *learning_rate,
                storage: storage.map(|s| match s {
                    StorageArg::SingleBit => Storage::SingleBit,
                    StorageArg::Counters => Storage::Counters,
                }),
                read: read.map(|r| match r {
                    ReadArg::Mean => ReadRule::Mean,
                    ReadArg::Majority => ReadRule::Majority,
                }),
                fallback: fallback.map(|f| match f {
                    FallbackArg::Nearest => Fallback::Nearest,
                    FallbackArg::None => Fallback::None,
                }),
                reallocation: reallocation.map(|r| match r {
                    ReallocationArg::Random => Reallocation::Random,
                    ReallocationArg::LeastRecentlyUsed => Reallocation::LeastRecentlyUsed,
                }),
                seed: *seed,
                joints: *joints,
                joint_range,
                per_joint: Vec::new(),
                folds: *folds,
                read_gain: *read_gain,
                min_step: *min_step,
                max_step: *max_step,
                jump: jump.map(|j| match j {
                    JumpArg::Flag => JumpPolicy::Flag,
                    JumpArg::Clamp => JumpPolicy::Clamp,
                    JumpArg::Refuse => JumpPolicy::Refuse,
                }),
            };
            let stats = control(cli)?.create(memory, &settings)?;
            if cli.json {
                outln!("{}", stats_json(memory, &stats));
            } else {
                outln!("memory {memory} created");
                print_stats(false, memory, &stats);
            }
        }
    }
    Ok(())
}

fn replica_json(r: &ReplicaStats) -> Value {
    json!({
        "leader_seq": r.leader_seq,
        "behind": r.behind,
        "last_heard_ms": r.last_heard().map(|d| d.as_millis() as u64),
        "connected": r.connected(),
    })
}

fn replica_line(r: &ReplicaStats) -> String {
    let heard = match r.last_heard() {
        Some(d) if r.connected() => format!("heard {} ms ago", d.as_millis()),
        Some(d) => format!(
            "NOT CONNECTED{} ({:.1} s): the count behind is as last heard",
            since(d),
            d.as_secs_f64()
        ),
        None => "not heard from yet".to_owned(),
    };
    format!(
        "read-only replica, {} record(s) behind its leader (leader at {}), {heard}",
        r.behind, r.leader_seq
    )
}

/// "not connected to its leader since `<time>` (`<n>` s)".
fn not_connected(i: &DaemonInfo) -> String {
    format!(
        "not connected to its leader{} ({:.1} s)",
        since(i.leader_silent),
        i.leader_silent.as_secs_f64()
    )
}

/// " since <RFC 3339 time>" for a silence of `d` up to now ("" if that is before 1970).
fn since(d: std::time::Duration) -> String {
    std::time::SystemTime::now()
        .checked_sub(d)
        .map_or_else(String::new, |t| {
            format!(" since {}", humantime::format_rfc3339_seconds(t))
        })
}

fn info_json(i: &DaemonInfo) -> Value {
    json!({
        "version": i.version,
        "pid": i.pid,
        "state": i.state,
        "memories": i.memories,
        "uptime_ms": i.uptime.as_millis() as u64,
        "requests": i.requests,
        "errors_refused": i.errors_refused,
        "clients": i.clients,
        "memories_failed": i.memories_failed,
        "budget_bytes": i.budget_bytes,
        "committed_bytes": i.committed_bytes,
        "leader_silent_ms": i.leader_silent.as_millis() as u64,
    })
}

fn settings_json(s: &MemorySettings) -> Value {
    json!({
        "mode": s.mode.map(|m| m.name()),
        "radius": s.radius,
        "capacity": s.capacity,
        "min_active": s.min_active,
        "novelty": s.novelty,
        "learning_rate": s.learning_rate,
        "storage": s.storage.map(|m| m.name()),
        "read": s.read.map(|m| m.name()),
        "fallback": s.fallback.map(|m| m.name()),
        "reallocation": s.reallocation.map(|m| m.name()),
        "seed": s.seed,
        "joints": s.joints,
        "joint_range": s.joint_range.map(|(a, b, c)| [a, b, c]),
        "per_joint": s.per_joint.iter().map(|r| r.map(|(a, b, c)| [a, b, c])).collect::<Vec<_>>(),
        "folds": s.folds,
        "read_gain": s.read_gain,
        "min_step": s.min_step,
        "max_step": s.max_step,
        "jump": s.jump.map(|j| j.name()),
    })
}

fn stats_json(memory: &str, s: &Stats) -> Value {
    json!({
        "memory": memory,
        "locations": s.locations,
        "capacity": s.capacity,
        "writes": s.writes,
        "predictions": s.predictions,
        "stream_samples": s.stream_samples,
        "stream_gaps": s.stream_gaps,
        "stream_lost": s.stream_lost,
        "errors_refused": s.errors_refused,
        "wal_records": s.wal_records,
        "applied_seq": s.applied_seq,
        "durable_seq": s.durable_seq,
        "snapshot_seq": s.snapshot_seq,
        "memory_bytes": s.memory_bytes,
        "address_bits": s.address_bits,
        "clients": s.clients,
        "publishers": s.publishers,
        "uptime_ms": s.uptime.as_millis() as u64,
        "state": s.state.map(|m| m.name()),
        "merged": s.merged,
        "duplicates": s.duplicates,
        "stream_refused": s.stream_refused,
        "snapshot_failures": s.snapshot_failures,
        "max_step_limit": s.max_step_limit,
        "replica": s.replica.as_ref().map(replica_json),
        "mean_distance_by_default": s.mean_distance_by_default(),
        "mean_distance_exact_limit": MEAN_DISTANCE_EXACT_LIMIT,
        "settings": settings_json(&s.settings),
        "effective": effective_json(&s.effective),
    })
}

fn effective_json(e: &EffectiveSettings) -> Value {
    let one = |x: &Effective| json!({"value": x.value, "source": x.source.name()});
    json!({
        "radius": one(&e.radius),
        "min_step": one(&e.min_step),
        "max_step": one(&e.max_step),
        "resolution": one(&e.resolution),
        "write": e.write_name(),
        "scale": e.scale.as_ref().map(|t| json!({
            "seq_id": t.seq_id,
            "states": t.states,
            "extent_deg": t.extent,
        })),
    })
}

fn effective_line(x: &Effective) -> String {
    match x.value {
        Some(v) => format!("{v} ({})", x.source.name()),
        None => format!("none yet ({})", x.source.name()),
    }
}

fn print_stats(as_json: bool, memory: &str, s: &Stats) {
    if as_json {
        outln!("{}", stats_json(memory, s));
        return;
    }
    let st = &s.settings;
    let e = &s.effective;
    outln!(
        "memory {memory}: {} mode, radius {}, capacity {}",
        st.mode.map_or("?", |m| m.name()),
        effective_line(&e.radius),
        s.capacity
    );
    outln!(
        "  steps           min_step {}  jump limit {}",
        effective_line(&e.min_step),
        effective_line(&e.max_step)
    );
    outln!(
        "  write           {}",
        if e.writes_locally() {
            "local: at the state's own address (the radius is derived, the read's)"
        } else {
            "radius: into every location within the radius (the paper's)"
        }
    );
    if st.mode.is_some_and(|m| m != Mode::Arithmetic) {
        outln!(
            "  levels          resolution {}, degrees per level",
            effective_line(&e.resolution)
        );
    }
    match &e.scale {
        Some(t) => {
            let extent: Vec<String> = t.extent.iter().map(|x| format!("{x:.3}")).collect();
            outln!(
                "  scale           from seq_id {} ({} states): range per joint [{}]°",
                t.seq_id,
                t.states,
                extent.join(", ")
            );
        }
        None if [e.radius.source, e.min_step.source].contains(&SettingSource::Provisional) => {
            outln!("  scale           none yet: states are held until the first sequence ends");
        }
        None => {}
    }
    if s.state == Some(MemoryState::Failed) {
        outln!("  state           FAILED (its storage failed; restart sdmd to recover it)");
    }
    if let Some(r) = &s.replica {
        outln!("  replica         {}", replica_line(r));
    }
    outln!("  locations       {}", s.locations);
    outln!("  writes          {}", s.writes);
    outln!("  predictions     {}", s.predictions);
    outln!(
        "  stream samples  {} (gaps {}, lost {})",
        s.stream_samples,
        s.stream_gaps,
        s.stream_lost
    );
    outln!(
        "  conditioning    {} merged  (resent duplicates dropped {})",
        s.merged,
        s.duplicates
    );
    outln!(
        "  errors refused  {}  (stream samples {})",
        s.errors_refused,
        s.stream_refused
    );
    if s.snapshot_failures > 0 {
        outln!("  snapshots failed {} (retried)", s.snapshot_failures);
    }
    outln!(
        "  log             applied {}  durable {}  snapshot {}  ({} records since)",
        s.applied_seq,
        s.durable_seq,
        s.snapshot_seq,
        s.wal_records
    );
    outln!(
        "  memory          {:.1} KiB",
        s.memory_bytes as f64 / 1024.0
    );
    if st.mode == Some(Mode::Arithmetic) {
        let now = if s.mean_distance_by_default() {
            "computed"
        } else {
            "skipped unless asked (--mean-distance)"
        };
        outln!(
            "  mean distance   {now}: exact by default up to {MEAN_DISTANCE_EXACT_LIMIT} locations"
        );
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or_else(|| "-".to_owned(), |v| format!("{v:.3}"))
}

fn print_prediction(as_json: bool, p: &Prediction) {
    if as_json {
        let state = p.state.map(
            |s| json!({ "seq_id": s.seq_id, "index": s.index, "joints": s.angles(), "pose": s.pose }),
        );
        outln!(
            "{}",
            json!({
                "state": state,
                "fell_back": p.fell_back,
                "neighbours": p.neighbours,
                "nearest": p.nearest,
                "second_nearest": p.second_nearest,
                "mean_distance": p.mean_distance,
                "engine_us": p.engine_time.as_secs_f64() * 1e6,
                "round_trip_us": p.round_trip.as_secs_f64() * 1e6,
                "jump": p.jump.map(|j| json!({ "step": j.step, "limit": j.limit, "action": j.action.name() })),
            })
        );
        return;
    }
    match &p.state {
        Some(s) => {
            let j: Vec<String> = s.angles().iter().map(|v| format!("{v:.2}")).collect();
            outln!(
                "next: joints [{}] deg  (sequence {}, sample {}){}",
                j.join(", "),
                s.seq_id,
                s.index,
                if p.fell_back {
                    "  [nearest location: no neighbours within the radius]"
                } else {
                    ""
                }
            );
            outln!(
                "      tcp ({:.4}, {:.4}, {:.4}) m  rpy ({:.2}, {:.2}, {:.2}) deg",
                s.pose[0],
                s.pose[1],
                s.pose[2],
                s.pose[3],
                s.pose[4],
                s.pose[5]
            );
        }
        None if p.jump.is_some() => outln!("no state: the prediction jumped and was refused"),
        None => outln!("no neighbours within the radius"),
    }
    if let Some(j) = p.jump {
        outln!(
            "JUMP: the memory's answer is {:.2} from the query, beyond its limit {:.2} ({})",
            j.step,
            j.limit,
            j.action.name()
        );
    }
    outln!(
        "neighbours {}  nearest {}  second {}  mean {}  engine {:.1} us  round trip {:.1} us",
        p.neighbours,
        opt(p.nearest),
        opt(p.second_nearest),
        opt(p.mean_distance),
        p.engine_time.as_secs_f64() * 1e6,
        p.round_trip.as_secs_f64() * 1e6
    );
}
