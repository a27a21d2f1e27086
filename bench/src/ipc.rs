//! `sdm-bench ipc`: predict round trips and streamed-write throughput through a real `sdmd`.
//!
//! Per wait strategy (`blocking`: daemon `--poll blocking`, client `Poll::Blocking`; `spin`:
//! both busy-poll) a private daemon is started (temporary data directory, unique domain,
//! pinned to `--daemon-cpu`), and this process's thread is pinned to `--client-cpu`. The
//! daemon's memory `arm` is filled by streaming demonstrations (windows of `--window` states,
//! each followed by `flush`) until it holds `--locations` locations; then `--samples`
//! predictions near the learnt paths are timed one by one (after `--warmup` untimed ones),
//! in blocks of 1000 that alternate with blocks of the bare iceoryx2 round trip
//! ([`crate::bare`]; the server not measured is paused), and finally `--stream` new states
//! are streamed, `--window` at a time, each window ended by a `flush` (which returns once
//! every state is applied and durable): states per second.
//!
//! The stream has a buffer of 256 samples and the publisher discards when it is full (it
//! never blocks a controller), so a window must stay below 256: that is the flow control.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::ValueEnum;
use sdm_client::{Client, ErrorCode, Poll, PredictOptions, State};
use serde::Serialize;

use crate::daemon::{Daemon, DaemonOptions, available_cpus, find_sdmd, pin_current_thread};
use crate::engine::ModeArg;
use crate::report::{Table, count, print_json_lines, us};
use crate::stats::{Latency, round3};
use crate::workload::Trajectories;

/// Round trips in a row before the daemon and the bare server trade places.
const BLOCK: usize = 1000;
/// Untimed round trips after a server is resumed (its caches and the core's are cold).
const RESUMED_WARMUP: usize = 100;

/// A wait strategy on both sides of the IPC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PollArg {
    /// Daemon `--poll blocking`, client `Poll::Blocking`: event + WaitSet, no busy core.
    Blocking,
    /// Daemon `--poll spin`, client `Poll::Spin`: both busy-poll.
    Spin,
}

impl PollArg {
    /// The name used on the daemon's command line and in the output.
    pub fn as_str(self) -> &'static str {
        match self {
            PollArg::Blocking => "blocking",
            PollArg::Spin => "spin",
        }
    }

    fn client(self) -> Poll {
        match self {
            PollArg::Blocking => Poll::Blocking,
            PollArg::Spin => Poll::Spin,
        }
    }
}

/// Options of `sdm-bench ipc`.
#[derive(Debug, Clone, clap::Args)]
pub struct IpcArgs {
    /// The daemon's `--read-threads` (its default: 2). One client never has its
    /// predictions split; this shows that the read threads cost it nothing.
    #[arg(long, default_value_t = 2)]
    pub read_threads: usize,
    /// Predict round trips timed per wait strategy.
    #[arg(long, default_value_t = 20_000)]
    pub samples: usize,
    /// Untimed round trips before timing starts.
    #[arg(long, default_value_t = 1000)]
    pub warmup: usize,
    /// Fill the daemon's memory to this many locations (its capacity) before timing.
    #[arg(long, default_value_t = 10_000)]
    pub locations: usize,
    /// The memory's mode.
    #[arg(long, value_enum, default_value = "arithmetic")]
    pub mode: ModeArg,
    /// Folds of the memory (1–8). With k > 1 every predict carries the k − 1 earlier states
    /// of its query's path (the request's history), as a closed loop on a k-fold memory does.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=8))]
    pub folds: u32,
    /// States streamed for the throughput figure.
    #[arg(long, default_value_t = 20_000)]
    pub stream: usize,
    /// States per `flush` while streaming (1–255; the stream buffer holds 256).
    #[arg(long, default_value_t = 200)]
    pub window: usize,
    /// Wait strategies to measure, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "blocking,spin"
    )]
    pub poll: Vec<PollArg>,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long, value_name = "PATH")]
    pub sdmd: Option<PathBuf>,
    /// CPU the daemon is pinned to.
    #[arg(long, default_value_t = 0)]
    pub daemon_cpu: usize,
    /// CPU this process (the client) is pinned to.
    #[arg(long, default_value_t = 1)]
    pub client_cpu: usize,
    /// Do not pin either process.
    #[arg(long)]
    pub no_pin: bool,
    /// Parent of the daemon's temporary data directory (default: the system's temp dir).
    #[arg(long, value_name = "DIR")]
    pub data_parent: Option<PathBuf>,
    /// Seed of the data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print JSON Lines (one object per wait strategy) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One wait strategy: the row `sdm-bench ipc --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct IpcRow {
    /// `blocking` or `spin`.
    pub poll: &'static str,
    /// Mode of the daemon's memory.
    pub mode: &'static str,
    /// Folds of the memory; each predict carried `folds − 1` earlier states.
    pub folds: u32,
    /// Locations in the memory while timing.
    pub locations: u64,
    /// Round trips timed.
    pub samples: u64,
    /// Median predict round trip (client send → answer decoded), µs.
    pub rt_p50_us: f64,
    /// 99th percentile round trip, µs.
    pub rt_p99_us: f64,
    /// 99.9th percentile round trip, µs.
    pub rt_p999_us: f64,
    /// Slowest round trip, µs.
    pub rt_max_us: f64,
    /// Mean round trip, µs.
    pub rt_mean_us: f64,
    /// Median engine time the daemon reported, µs.
    pub engine_p50_us: f64,
    /// 99th percentile engine time, µs.
    pub engine_p99_us: f64,
    /// Median of round trip − engine time: the IPC and daemon overhead, µs.
    pub overhead_p50_us: f64,
    /// 99th percentile of round trip − engine time, µs.
    pub overhead_p99_us: f64,
    /// States streamed for the throughput figure.
    pub stream_states: u64,
    /// States per flush.
    pub stream_window: usize,
    /// Streamed states applied and durable per second.
    pub stream_states_per_s: f64,
    /// Seconds to fill the memory by streaming.
    pub fill_s: f64,
    /// Flushes refused with `StreamGap` before the daemon had drained the stream, repeated
    /// successfully (nothing was lost; see [`stream_windows`]).
    pub early_flush_refusals: u64,
    /// Whether the daemon and the client were pinned to their CPUs.
    pub pinned: bool,
    /// Median bare iceoryx2 round trip (same payloads, wake events, pinning and wait
    /// strategy, an echo server in place of the daemon; see [`crate::bare`]), µs.
    pub bare_rt_p50_us: f64,
    /// 99th percentile bare round trip, µs.
    pub bare_rt_p99_us: f64,
    /// Bare round trips timed: as many as the daemon's, in the same blocks' turns.
    pub bare_samples: u64,
    /// `overhead_p50_us / bare_rt_p50_us`: our overhead in units of the IPC floor (the
    /// issue's goal is at most 1.2).
    pub overhead_to_bare_p50: f64,
}

/// Runs `sdm-bench ipc`.
pub fn run(args: &IpcArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.samples > 0, "--samples must be at least 1");
    anyhow::ensure!(
        (1..256).contains(&args.window),
        "--window must lie in 1..=255 (the stream buffer holds 256 samples)"
    );
    anyhow::ensure!(args.locations > 0, "--locations must be at least 1");
    anyhow::ensure!(!args.poll.is_empty(), "--poll needs at least one strategy");
    let sdmd = find_sdmd(args.sdmd.as_deref())?;
    let pin = !args.no_pin && available_cpus() >= 2 && args.daemon_cpu != args.client_cpu;
    let pinned = pin && pin_current_thread(args.client_cpu);
    if !args.no_pin && !pinned {
        eprintln!(
            "sdm-bench: not pinned (CPUs available: {}; daemon {}, client {})",
            available_cpus(),
            args.daemon_cpu,
            args.client_cpu
        );
    }
    let mut rows = Vec::new();
    for &poll in &args.poll {
        let row = measure(args, &sdmd, poll, pinned)
            .with_context(|| format!("ipc benchmark, {} mode", poll.as_str()))?;
        rows.push(row);
    }
    if args.json {
        print_json_lines(&rows)
    } else {
        print!("{}", table(&rows).render());
        println!(
            "predict round trip in µs (client send → answer), over {} samples; engine = the \
             daemon's engine time; overhead = round trip − engine; bare = a bare iceoryx2 \
             round trip (same payloads, wake events, pinning and wait strategy, an echo \
             server in place of sdmd, taking turns with it in blocks of {BLOCK}), \
             overhead/bare its ratio. stream = states/s streamed \
             {} per flush (applied and durable, fsync always).",
            args.samples, args.window
        );
        Ok(())
    }
}

/// The table `sdm-bench ipc` prints.
pub fn table(rows: &[IpcRow]) -> Table {
    let mut t = Table::new([
        "poll",
        "folds",
        "locations",
        "rt p50",
        "p99",
        "p99.9",
        "max",
        "engine p50",
        "overhead p50",
        "p99",
        "bare p50",
        "overhead/bare",
        "stream states/s",
        "pinned",
    ]);
    for r in rows {
        t.push([
            r.poll.to_owned(),
            r.folds.to_string(),
            r.locations.to_string(),
            us(r.rt_p50_us),
            us(r.rt_p99_us),
            us(r.rt_p999_us),
            us(r.rt_max_us),
            us(r.engine_p50_us),
            us(r.overhead_p50_us),
            us(r.overhead_p99_us),
            us(r.bare_rt_p50_us),
            format!("{:.2}", r.overhead_to_bare_p50),
            count(r.stream_states_per_s),
            r.pinned.to_string(),
        ]);
    }
    t
}

/// The daemon configuration of the benchmarks: one memory `arm` of `mode` and `capacity`,
/// with the provisional radius and step given — a benchmark times states learnt as they
/// stream, which a memory deriving its settings holds until its first take ends.
pub fn memory_config_toml(mode: ModeArg, capacity: usize) -> String {
    memory_config_toml_folds(mode, capacity, 1)
}

/// [`memory_config_toml`] with `folds` folds (each of `capacity` locations).
pub fn memory_config_toml_folds(mode: ModeArg, capacity: usize, folds: u32) -> String {
    let mode: sdm_service::engine::Mode = mode.into();
    let step = sdm_service::engine::MemoryConfig::defaults(mode).min_step;
    format!(
        "# written by sdm-bench\n[durability]\nsnapshot_interval_s = 0\nsnapshot_after_ops = 0\n\n\
         [[memory]]\nname = \"arm\"\nmode = \"{}\"\ncapacity = {capacity}\nfolds = {folds}\n\
         radius = 10.0\nmin_step = {step:?}\n",
        mode.as_str()
    )
}

pub(crate) fn to_client(s: &sdm_service::engine::State) -> State {
    State::new(s.seq_id, s.index, s.joints, s.pose)
}

/// What streaming in windows found.
#[derive(Debug, Clone)]
pub struct Streamed {
    /// The statistics the last flush returned.
    pub stats: sdm_client::Stats,
    /// Flushes the daemon refused with `StreamGap` although its stream counters showed no
    /// gap, and that succeeded when repeated (see [`stream_windows`]).
    pub early_refusals: u64,
}

/// How often a flush refused with `StreamGap` is repeated before the gap counts as real.
pub const FLUSH_RETRIES: u32 = 5;

/// Streams `states` in windows of `window`, each ended by a flush.
///
/// The daemon drains its stream and then answers requests; a flush that arrives while the
/// window's last samples are still in the stream buffer (the daemon looked at the stream just
/// before they arrived) is refused with `StreamGap`, although nothing was lost. Such a flush
/// is repeated (up to [`FLUSH_RETRIES`] times, 1 ms apart): it succeeds once the daemon has
/// drained the buffer, and it is counted in [`Streamed::early_refusals`]. A real loss shows in
/// the daemon's gap counter and fails the run.
pub fn stream_windows(
    client: &mut Client,
    states: &[sdm_service::engine::State],
    window: usize,
) -> anyhow::Result<Streamed> {
    let mut last = None;
    let mut early_refusals = 0;
    for chunk in states.chunks(window.max(1)) {
        for s in chunk {
            client.stream(&to_client(s)).context("streaming a state")?;
        }
        let mut attempt = 0;
        let stats = loop {
            match client.flush() {
                Ok(stats) => break stats,
                Err(e) if e.code() == Some(ErrorCode::StreamGap) && attempt < FLUSH_RETRIES => {
                    let gaps = client.stats().context("stats after a refused flush")?;
                    if gaps.stream_gaps > 0 {
                        return Err(anyhow::Error::new(e).context(format!(
                            "the daemon lost {} streamed samples",
                            gaps.stream_lost
                        )));
                    }
                    attempt += 1;
                    early_refusals += 1;
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(anyhow::Error::new(e).context("flushing the stream")),
            }
        };
        last = Some(stats);
    }
    let stats = match last {
        Some(s) => s,
        None => client.stats()?,
    };
    Ok(Streamed {
        stats,
        early_refusals,
    })
}

fn measure(
    args: &IpcArgs,
    sdmd: &std::path::Path,
    poll: PollArg,
    pinned: bool,
) -> anyhow::Result<IpcRow> {
    let daemon = Daemon::start(&DaemonOptions {
        sdmd: sdmd.to_path_buf(),
        args: vec![
            "--poll".into(),
            poll.as_str().into(),
            "--fsync".into(),
            "always".into(),
            "--read-threads".into(),
            args.read_threads.to_string(),
        ],
        cpu: pinned.then_some(args.daemon_cpu),
        data_parent: args.data_parent.clone(),
        config: memory_config_toml_folds(args.mode, args.locations, args.folds),
    })?;
    let result = crate::bare::BareServer::start(poll, pinned.then_some(args.daemon_cpu))
        .with_context(|| format!("the bare iceoryx2 server, {} mode", poll.as_str()))
        .and_then(|bare| measure_with(args, &daemon, &bare, poll, pinned));
    // A daemon left paused by a failed block would not see its SIGTERM.
    daemon.signal(libc::SIGCONT);
    let stopped = daemon.stop();
    let row = result?;
    stopped.context("stopping the daemon")?;
    Ok(row)
}

fn measure_with(
    args: &IpcArgs,
    daemon: &Daemon,
    bare: &crate::bare::BareServer,
    poll: PollArg,
    pinned: bool,
) -> anyhow::Result<IpcRow> {
    let mut client = Client::builder()
        .domain(daemon.domain())
        .memory("arm")
        .poll(poll.client())
        .timeout(Duration::from_secs(30))
        .connect()
        .context("connecting to the daemon")?;

    // Fill by streaming demonstrations until the memory is full.
    let started = Instant::now();
    let mut data = Trajectories::new(args.seed, 1);
    let mut fill_states = Vec::new();
    let mut stats = client.stats()?;
    let mut early_refusals = 0;
    let max_states = args.locations * 4 + 10_000;
    while (stats.locations as usize) < args.locations && fill_states.len() < max_states {
        let chunk = data.take_states(args.window);
        let streamed = stream_windows(&mut client, &chunk, args.window)?;
        stats = streamed.stats;
        early_refusals += streamed.early_refusals;
        fill_states.extend(chunk);
    }
    let fill_s = started.elapsed().as_secs_f64();
    anyhow::ensure!(
        stats.stream_gaps == 0,
        "the daemon saw {} gaps in the stream while filling",
        stats.stream_gaps
    );

    // Queries near the learnt paths, each with the earlier states of its path (most recent
    // first) that a k-fold memory's closed loop would send along.
    let near = |s: &sdm_service::engine::State| -> [f64; 6] {
        std::array::from_fn(|j| (s.joints[j] + 0.3).clamp(-180.0, 180.0))
    };
    let depth = args.folds as usize - 1;
    let stride = (fill_states.len() / args.samples.max(1)).max(1);
    let queries: Vec<([f64; 6], Vec<[f64; 6]>)> = (depth..fill_states.len())
        .step_by(stride)
        .map(|i| {
            let earlier = (1..=depth)
                .map(|back| near(&fill_states[i - back]))
                .collect();
            (near(&fill_states[i]), earlier)
        })
        .collect();
    anyhow::ensure!(!queries.is_empty(), "no states to query");
    let options = PredictOptions::default();
    let mut predict = |k: usize| -> anyhow::Result<(Duration, Duration)> {
        let (q, earlier) = &queries[k % queries.len()];
        let t = Instant::now();
        let p = client
            .predict_with_history(q, earlier, options)
            .context("predict")?;
        Ok((t.elapsed(), p.engine_time))
    };
    let mut rt = Latency::new();
    let mut engine = Latency::new();
    let mut overhead = Latency::new();
    let mut bare_rt = Latency::new();
    // The daemon and the bare server take turns, in blocks, so that both meet the same
    // machine: on a VM the floor moves by 2x over tens of seconds (1.8 against 3.7 µs
    // spinning, in two runs minutes apart), which a daemon-then-bare order reads as ours.
    // The one not measured is stopped (SIGSTOP), so that a spinning server leaves the
    // shared core to the other.
    bare.signal(libc::SIGSTOP);
    let blocks = args.samples.div_ceil(BLOCK);
    let mut k = 0;
    let timed = (|| -> anyhow::Result<()> {
        for _ in 0..args.warmup {
            predict(k)?;
            k += 1;
        }
        for b in 0..blocks {
            let n = BLOCK.min(args.samples - b * BLOCK);
            for _ in 0..n {
                let (elapsed, engine_time) = predict(k)?;
                k += 1;
                rt.record(elapsed);
                engine.record(engine_time);
                overhead.record(elapsed.saturating_sub(engine_time));
            }
            daemon.signal(libc::SIGSTOP);
            bare.signal(libc::SIGCONT);
            for _ in 0..RESUMED_WARMUP {
                bare.ask()?;
            }
            bare.time(n, &mut bare_rt)?;
            bare.signal(libc::SIGSTOP);
            daemon.signal(libc::SIGCONT);
            for _ in 0..RESUMED_WARMUP {
                predict(k)?;
                k += 1;
            }
        }
        Ok(())
    })();
    daemon.signal(libc::SIGCONT);
    timed?;

    // Streamed writes into the full memory.
    let states =
        Trajectories::new(args.seed.wrapping_add(2000), 2_000_000).take_states(args.stream);
    let started = Instant::now();
    let streamed = stream_windows(&mut client, &states, args.window)?;
    let stream_s = started.elapsed().as_secs_f64();
    let after = streamed.stats;
    early_refusals += streamed.early_refusals;
    if early_refusals > 0 {
        eprintln!(
            "sdm-bench: {}: the daemon refused {early_refusals} flushes with StreamGap while \
             their samples were still in the stream buffer (repeated, nothing lost)",
            poll.as_str()
        );
    }
    anyhow::ensure!(
        after.stream_gaps == 0,
        "the daemon saw {} gaps in the stream ({} samples lost): lower --window",
        after.stream_gaps,
        after.stream_lost
    );
    drop(client);

    let r = rt.summary();
    let e = engine.summary();
    let o = overhead.summary();
    let b = bare_rt.summary();
    Ok(IpcRow {
        poll: poll.as_str(),
        mode: sdm_service::engine::Mode::from(args.mode).as_str(),
        folds: args.folds,
        locations: stats.locations,
        samples: r.count,
        rt_p50_us: r.p50_us,
        rt_p99_us: r.p99_us,
        rt_p999_us: r.p999_us,
        rt_max_us: r.max_us,
        rt_mean_us: r.mean_us,
        engine_p50_us: e.p50_us,
        engine_p99_us: e.p99_us,
        overhead_p50_us: o.p50_us,
        overhead_p99_us: o.p99_us,
        stream_states: states.len() as u64,
        stream_window: args.window,
        stream_states_per_s: round3(states.len() as f64 / stream_s.max(1e-9)),
        fill_s: round3(fill_s),
        early_flush_refusals: early_refusals,
        pinned,
        bare_rt_p50_us: b.p50_us,
        bare_rt_p99_us: b.p99_us,
        bare_samples: b.count,
        overhead_to_bare_p50: round3(o.p50_us / b.p50_us.max(1e-9)),
    })
}
