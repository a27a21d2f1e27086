//! `sdm-bench remote`: the predict round trip over Zenoh on loopback beside shared memory, in
//! the same run, against one private `sdmd` serving both (DESIGN.md §12).
//!
//! The daemon (`--zenoh-listen tcp/127.0.0.1:<free port>`, pinned to `--daemon-cpu`) gets one
//! memory of `--locations` locations, filled by streaming over shared memory. Then the same
//! queries are timed through a shared-memory client and a Zenoh client in alternating blocks
//! of 500, so that both see the same machine load. Finally `--stream` states are streamed
//! through each client, `--window` per flush: states applied and durable per second.
//!
//! Then a follower (`sdmd --follow`, its own domain, pinned with the daemon) replicates the
//! memory, and `--lag-samples` acknowledged writes are made to the leader one at a time: the
//! lag is the time from the write's acknowledgement (durable on the leader) until the
//! follower's statistics show it applied, polled over shared memory.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use sdm_client::{Client, PredictOptions};
use serde::Serialize;

use crate::daemon::{Daemon, DaemonOptions, available_cpus, find_sdmd, pin_current_thread};
use crate::engine::ModeArg;
use crate::ipc::{memory_config_toml, stream_windows, to_client};
use crate::report::{Table, count, print_json_lines, us};
use crate::stats::Latency;
use crate::workload::Trajectories;

/// Options of `sdm-bench remote`.
#[derive(Debug, Clone, clap::Args)]
pub struct RemoteArgs {
    /// Predict round trips timed per transport.
    #[arg(long, default_value_t = 10_000)]
    pub samples: usize,
    /// Untimed round trips per transport before timing starts.
    #[arg(long, default_value_t = 500)]
    pub warmup: usize,
    /// Fill the memory to this many locations (its capacity) before timing.
    #[arg(long, default_value_t = 2000)]
    pub locations: usize,
    /// States streamed per transport for the throughput figure.
    #[arg(long, default_value_t = 10_000)]
    pub stream: usize,
    /// States per `flush` while streaming (1–255).
    #[arg(long, default_value_t = 200)]
    pub window: usize,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long, value_name = "PATH")]
    pub sdmd: Option<PathBuf>,
    /// CPU the daemon is pinned to.
    #[arg(long, default_value_t = 0)]
    pub daemon_cpu: usize,
    /// CPU this process (both clients) is pinned to.
    #[arg(long, default_value_t = 1)]
    pub client_cpu: usize,
    /// Do not pin either process.
    #[arg(long)]
    pub no_pin: bool,
    /// Acknowledged writes whose replication lag is timed (0: no follower).
    #[arg(long, default_value_t = 1000)]
    pub lag_samples: usize,
    /// Seed of the data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print JSON Lines (one object per transport) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One transport: the row `sdm-bench remote --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct RemoteRow {
    /// `shm` (iceoryx2 shared memory) or `zenoh` (loopback TCP).
    pub transport: &'static str,
    /// Locations in the memory while timing.
    pub locations: u64,
    /// Round trips timed.
    pub samples: u64,
    /// Median predict round trip (client call → answer decoded), µs.
    pub rt_p50_us: f64,
    /// 99th percentile, µs.
    pub rt_p99_us: f64,
    /// 99.9th percentile, µs.
    pub rt_p999_us: f64,
    /// Slowest, µs.
    pub rt_max_us: f64,
    /// Mean, µs.
    pub rt_mean_us: f64,
    /// Streamed states applied and durable per second.
    pub stream_states_per_s: f64,
    /// Whether the daemon and the client were pinned to their CPUs.
    pub pinned: bool,
}

impl RemoteRow {
    fn new(
        transport: &'static str,
        locations: u64,
        l: &Latency,
        stream_states_per_s: f64,
        pinned: bool,
    ) -> Self {
        Self {
            transport,
            locations,
            samples: l.count(),
            rt_p50_us: l.percentile_us(50.0),
            rt_p99_us: l.percentile_us(99.0),
            rt_p999_us: l.percentile_us(99.9),
            rt_max_us: l.max_us(),
            rt_mean_us: l.mean_us(),
            stream_states_per_s,
            pinned,
        }
    }
}

/// The replication lag: the row after the transports.
#[derive(Debug, Clone, Serialize)]
pub struct LagRow {
    /// `replica`.
    pub transport: &'static str,
    /// Writes timed.
    pub samples: u64,
    /// Median time from the leader's acknowledgement to the follower having applied it, µs.
    pub lag_p50_us: f64,
    /// 99th percentile, µs.
    pub lag_p99_us: f64,
    /// 99.9th percentile, µs.
    pub lag_p999_us: f64,
    /// Slowest, µs.
    pub lag_max_us: f64,
    /// Whether the daemons and the client were pinned to their CPUs.
    pub pinned: bool,
}

/// Block of consecutive round trips per transport before switching to the other.
const BLOCK: usize = 500;

/// Runs `sdm-bench remote`.
pub fn run(args: &RemoteArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.samples > 0, "--samples must be at least 1");
    anyhow::ensure!(
        (1..256).contains(&args.window),
        "--window must lie in 1..=255"
    );
    let sdmd = find_sdmd(args.sdmd.as_deref())?;
    let pin = !args.no_pin && available_cpus() >= 2 && args.daemon_cpu != args.client_cpu;
    let pinned = pin && pin_current_thread(args.client_cpu);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free loopback port")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let daemon = Daemon::start(&DaemonOptions {
        sdmd,
        args: vec!["--zenoh-listen".into(), endpoint.clone()],
        cpu: pinned.then_some(args.daemon_cpu),
        data_parent: None,
        config: memory_config_toml(ModeArg::Arithmetic, args.locations),
    })?;
    let result = measure(args, &daemon, &endpoint, pinned).and_then(|mut rows| {
        rows.push(raw_zenoh(args, pinned)?);
        let lag = if args.lag_samples > 0 {
            Some(replication_lag(args, &daemon, &endpoint, pinned)?)
        } else {
            None
        };
        Ok((rows, lag))
    });
    let stopped = daemon.stop();
    let (rows, lag) = result?;
    stopped.context("stopping the daemon")?;
    if args.json {
        print_json_lines(&rows)?;
        lag.map_or(Ok(()), |l| print_json_lines(&[l]))
    } else {
        let mut t = Table::new([
            "transport",
            "locations",
            "rt p50",
            "p99",
            "p99.9",
            "max",
            "stream states/s",
            "pinned",
        ]);
        for r in &rows {
            t.push([
                r.transport.to_owned(),
                r.locations.to_string(),
                us(r.rt_p50_us),
                us(r.rt_p99_us),
                us(r.rt_p999_us),
                us(r.rt_max_us),
                count(r.stream_states_per_s),
                r.pinned.to_string(),
            ]);
        }
        print!("{}", t.render());
        println!(
            "predict round trip in µs over {} samples per transport, alternating blocks of \
             {BLOCK}; zenoh = loopback TCP to the same daemon.",
            args.samples
        );
        if let Some(l) = lag {
            println!(
                "replication lag (leader ack -> follower applied) over {} writes: p50 {}, \
                 p99 {}, p99.9 {}, max {} µs",
                l.samples,
                us(l.lag_p50_us),
                us(l.lag_p99_us),
                us(l.lag_p999_us),
                us(l.lag_max_us)
            );
        }
        Ok(())
    }
}

/// Options of the hidden `sdm-bench zenoh-echo`.
#[derive(Debug, Clone, clap::Args)]
pub struct EchoArgs {
    /// The endpoint to listen on.
    #[arg(long)]
    pub listen: String,
    /// CPU to pin the process to before Zenoh starts its threads.
    #[arg(long)]
    pub cpu: Option<usize>,
}

fn zenoh_config(listen: &str, connect: &str) -> anyhow::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("listen/endpoints", listen),
        ("connect/endpoints", connect),
        ("scouting/multicast/enabled", "false"),
    ] {
        c.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))?;
    }
    Ok(c)
}

/// A queryable answering each query at once with a `Response`'s worth of bytes, until
/// stdin closes (the parent ended).
pub fn echo(args: &EchoArgs) -> anyhow::Result<()> {
    use zenoh::Wait as _;
    if let Some(cpu) = args.cpu {
        // Zenoh's runtime threads inherit the affinity of the thread that starts them.
        pin_current_thread(cpu);
    }
    let session = zenoh::open(zenoh_config(&format!("[\"{}\"]", args.listen), "[]")?)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening zenoh: {e}"))?;
    let answer = vec![0u8; std::mem::size_of::<sdm_proto::Response>()];
    let _queryable = session
        .declare_queryable("sdm-bench/raw")
        .callback(move |q| {
            let _ = q.reply(q.key_expr().clone(), answer.clone()).wait();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("declaring the queryable: {e}"))?;
    let mut sink = Vec::new();
    let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut sink);
    Ok(())
}

/// Zenoh's own round trip on loopback: an echo queryable in a child process (pinned where
/// the daemon is), asked with a `Request`'s worth of bytes from this process, as many times
/// as the transports above. What the daemon's bridge adds is the difference.
fn raw_zenoh(args: &RemoteArgs, pinned: bool) -> anyhow::Result<RemoteRow> {
    use zenoh::Wait as _;
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("finding a free loopback port")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut cmd =
        std::process::Command::new(std::env::current_exe().context("finding this executable")?);
    cmd.args(["zenoh-echo", "--listen", &endpoint])
        .stdin(std::process::Stdio::piped());
    if pinned {
        cmd.args(["--cpu", &args.daemon_cpu.to_string()]);
    }
    let mut child = cmd.spawn().context("starting the zenoh echo")?;
    let result = (|| {
        let client = zenoh::open(zenoh_config("[]", &format!("[\"{endpoint}\"]"))?)
            .wait()
            .map_err(|e| anyhow::anyhow!("opening zenoh: {e}"))?;
        let question = vec![0u8; std::mem::size_of::<sdm_proto::Request>()];
        let ask = || -> anyhow::Result<()> {
            let replies = client
                .get("sdm-bench/raw")
                .payload(question.clone())
                .consolidation(zenoh::query::ConsolidationMode::None)
                .timeout(Duration::from_secs(10))
                .wait()
                .map_err(|e| anyhow::anyhow!("get: {e}"))?;
            let reply = replies
                .recv()
                .map_err(|e| anyhow::anyhow!("no reply: {e}"))?;
            black_box(
                reply
                    .result()
                    .map_err(|e| anyhow::anyhow!("error reply: {e:?}"))?,
            );
            Ok(())
        };
        // The child starts listening and the connection is made in the background.
        let deadline = Instant::now() + Duration::from_secs(20);
        while ask().is_err() {
            anyhow::ensure!(Instant::now() < deadline, "the zenoh echo never answered");
            std::thread::sleep(Duration::from_millis(50));
        }
        for _ in 0..args.warmup {
            ask()?;
        }
        let mut l = Latency::new();
        for _ in 0..args.samples {
            let t = Instant::now();
            ask()?;
            l.record(t.elapsed());
        }
        Ok(l)
    })();
    drop(child.stdin.take());
    let _ = child.wait();
    Ok(RemoteRow::new("zenoh-raw", 0, &result?, 0.0, pinned))
}

/// Starts a follower of `leader` and times the replication of single acknowledged writes.
fn replication_lag(
    args: &RemoteArgs,
    leader: &Daemon,
    endpoint: &str,
    pinned: bool,
) -> anyhow::Result<LagRow> {
    let follower = Daemon::start(&DaemonOptions {
        sdmd: find_sdmd(args.sdmd.as_deref())?,
        args: vec![
            "--follow".into(),
            endpoint.into(),
            "--leader-domain".into(),
            leader.domain().into(),
        ],
        cpu: pinned.then_some(args.daemon_cpu),
        data_parent: None,
        config: String::new(),
    })?;
    let result = time_lag(args, leader, &follower, pinned);
    let stopped = follower.stop();
    let row = result?;
    stopped.context("stopping the follower")?;
    Ok(row)
}

fn time_lag(
    args: &RemoteArgs,
    leader: &Daemon,
    follower: &Daemon,
    pinned: bool,
) -> anyhow::Result<LagRow> {
    let builder = Client::builder()
        .memory("arm")
        .timeout(Duration::from_secs(30));
    let mut writer = builder
        .clone()
        .domain(leader.domain())
        .connect()
        .context("connecting to the leader")?;
    let target = writer.stats()?.applied_seq;
    // The follower seeds its copy and catches up before anything is timed.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut reader = loop {
        if let Ok(mut c) = builder.clone().domain(follower.domain()).connect()
            && c.stats().is_ok_and(|s| s.applied_seq >= target)
        {
            break c;
        }
        anyhow::ensure!(
            Instant::now() < deadline,
            "the follower did not catch up with the leader within 60 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let states = Trajectories::new(args.seed + 2, 3_000_000).take_states(args.lag_samples);
    let mut lag = Latency::new();
    let mut want = target;
    for state in &states {
        writer.write(&to_client(state))?;
        let acked = Instant::now();
        // A write of a new state is one log record.
        want += 1;
        loop {
            if reader.stats()?.applied_seq >= want {
                break;
            }
            anyhow::ensure!(
                acked.elapsed() < Duration::from_secs(10),
                "a write was not replicated within 10 s"
            );
        }
        lag.record(acked.elapsed());
    }
    Ok(LagRow {
        transport: "replica",
        samples: lag.count(),
        lag_p50_us: lag.percentile_us(50.0),
        lag_p99_us: lag.percentile_us(99.0),
        lag_p999_us: lag.percentile_us(99.9),
        lag_max_us: lag.max_us(),
        pinned,
    })
}

fn measure(
    args: &RemoteArgs,
    daemon: &Daemon,
    endpoint: &str,
    pinned: bool,
) -> anyhow::Result<Vec<RemoteRow>> {
    let builder = Client::builder()
        .domain(daemon.domain())
        .memory("arm")
        .timeout(Duration::from_secs(30));
    let mut shm = builder
        .clone()
        .connect()
        .context("connecting over shared memory")?;
    let mut zenoh = builder
        .zenoh_connect(endpoint)
        .connect()
        .context("connecting over zenoh")?;

    let mut data = Trajectories::new(args.seed, 1);
    let mut fill = Vec::new();
    let mut stats = shm.stats()?;
    while (stats.locations as usize) < args.locations && fill.len() < args.locations * 4 + 10_000 {
        let chunk = data.take_states(args.window);
        stats = stream_windows(&mut shm, &chunk, args.window)?.stats;
        fill.extend(chunk);
    }
    anyhow::ensure!(!fill.is_empty(), "no states to query");
    let queries: Vec<[f64; 6]> = fill
        .iter()
        .map(|s| std::array::from_fn(|j| (s.joints[j] + 0.3).clamp(-180.0, 180.0)))
        .collect();
    let options = PredictOptions::default();
    for k in 0..args.warmup {
        let q = &queries[k % queries.len()];
        black_box(shm.predict_with(q, options)?);
        black_box(zenoh.predict_with(q, options)?);
    }
    let mut lat = [Latency::new(), Latency::new()];
    let mut done = 0;
    while done < args.samples {
        let n = BLOCK.min(args.samples - done);
        for (i, c) in [&mut shm, &mut zenoh].into_iter().enumerate() {
            for k in done..done + n {
                let q = &queries[k % queries.len()];
                let t = Instant::now();
                black_box(c.predict_with(q, options)?);
                lat[i].record(t.elapsed());
            }
        }
        done += n;
    }
    let mut rows = Vec::new();
    for (i, (name, c)) in [("shm", &mut shm), ("zenoh", &mut zenoh)]
        .into_iter()
        .enumerate()
    {
        // Fresh sequences per transport: a sequence left open by one stream is refused on
        // another.
        let first_seq = 1_000_000 * (u32::try_from(i).unwrap_or(0) + 1);
        let states = Trajectories::new(args.seed + 1, first_seq).take_states(args.stream);
        let t = Instant::now();
        stream_windows(c, &states, args.window)
            .with_context(|| format!("streaming over {name}"))?;
        let per_s = states.len() as f64 / t.elapsed().as_secs_f64();
        rows.push(RemoteRow::new(
            name,
            stats.locations,
            &lat[i],
            per_s.round(),
            pinned,
        ));
    }
    Ok(rows)
}
