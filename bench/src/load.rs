//! `sdm-bench load`: many controllers against one private `sdmd`, and whether it stays fair.
//!
//! The daemon's memory `arm` is filled by streaming demonstrations (through `sdm_client`).
//! Then one worker process predicts alone for `--lone-seconds` (the reference p99), and then
//! `--clients` worker processes (this binary in its hidden `load-worker` mode) predict at full
//! rate for `--seconds`, while this process streams new demonstrations into `arm` at
//! `--stream-hz` and asks `sdm/control` for `Status` every 100 ms. Each worker records every
//! round trip (send → answer in hand, waiting on its reply listener as a blocking client
//! does) into a file; the figures are computed here from all of them.
//!
//! Workers use raw iceoryx2 ports on `sdm/arm/rpc` only: an `sdm_client::Client` would also
//! hold a port on `sdm/control` (see [`crate::raw`]).
//!
//! `--cycles N` instead connects and drops an `sdm_client::Client` N times (one `predict`
//! each) and reports the same leak counters: the daemon's file descriptors and RSS, and the
//! domain's entries in /dev/shm, before and after.

use std::io::{BufRead as _, BufReader, Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use sdm_client::Client;
use sdm_proto::prelude::*;
use serde::{Deserialize, Serialize};

use crate::daemon::{Daemon, DaemonOptions, find_sdmd};
use crate::engine::ModeArg;
use crate::ipc::{memory_config_toml, stream_windows};
use crate::raw::{self, Outcome, RawRpc, RawStream, Wait};
use crate::report::{Table, print_json_lines, us};
use crate::stats::{Latency, round3};
use crate::workload::{Trajectories, pose_of};

/// How long a request may stay unanswered before it counts as lost.
pub const LOST_AFTER: Duration = Duration::from_secs(5);
/// How often the status poller asks.
pub const STATUS_PERIOD: Duration = Duration::from_millis(100);
/// How long the counters settle after the clients left (iceoryx2 removes a node's files
/// when it is dropped; the daemon notices departed ports on its next cycle).
pub const SETTLE: Duration = Duration::from_millis(500);

/// Options of `sdm-bench load`.
#[derive(Debug, Clone, clap::Args)]
pub struct LoadArgs {
    /// Predicting client processes, one row per value (comma-separated; each at most the
    /// daemon's default client limit).
    #[arg(long, value_delimiter = ',', default_values_t = [16])]
    pub clients: Vec<usize>,
    /// The daemon's `--read-threads`, one daemon per value (comma-separated): the rows of
    /// each value are measured in the same run, for the ratio.
    #[arg(long, value_delimiter = ',', default_values_t = [1, 2])]
    pub read_threads: Vec<usize>,
    /// How long they predict, s.
    #[arg(long, default_value_t = 10)]
    pub seconds: u64,
    /// How long the lone client predicts first, s.
    #[arg(long, default_value_t = 3)]
    pub lone_seconds: u64,
    /// Instead of the load: this many connect/predict/disconnect cycles of a Client.
    #[arg(long)]
    pub cycles: Option<u64>,
    /// Locations in `arm` before the clients start.
    #[arg(long, default_value_t = 5000)]
    pub locations: usize,
    /// States per second the writer streams during the load (0: no writer).
    #[arg(long, default_value_t = 500)]
    pub stream_hz: u32,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long, value_name = "PATH")]
    pub sdmd: Option<PathBuf>,
    /// Parent of the daemon's temporary data directory (default: the system's temp dir).
    #[arg(long, value_name = "DIR")]
    pub data_parent: Option<PathBuf>,
    /// Seed of the data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object (JSON Lines) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Options of the hidden `load-worker` mode (one predicting client process).
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerArgs {
    /// The daemon's domain.
    #[arg(long)]
    pub domain: String,
    /// How long to predict, s.
    #[arg(long)]
    pub seconds: u64,
    /// Seed of the fill (queries are near its paths).
    #[arg(long)]
    pub seed: u64,
    /// Where to write the round trips (u64 nanoseconds, little-endian).
    #[arg(long)]
    pub latencies: PathBuf,
}

/// What one worker reports on stdout when done.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct WorkerReport {
    /// Predictions answered ok.
    pub responses: u64,
    /// Requests never answered (within [`LOST_AFTER`]) or never sent.
    pub lost: u64,
    /// Answers with an error status.
    pub errors: u64,
}

/// The row of `sdm-bench load`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LoadRow {
    /// Predicting clients.
    pub clients: usize,
    /// The daemon's `--read-threads`.
    pub read_threads: usize,
    /// Predictions answered per second, all clients.
    pub answers_per_s: f64,
    /// The median of the clients' own p50 round trips, µs.
    pub client_p50_us: f64,
    /// Seconds they predicted.
    pub seconds: u64,
    /// Locations in the memory when they started.
    pub locations: u64,
    /// Predictions answered ok, all clients.
    pub responses: u64,
    /// Requests unanswered or not sent, all clients (must be 0).
    pub lost: u64,
    /// Answers with an error status, all clients.
    pub errors: u64,
    /// Median round trip, all clients, µs.
    pub p50_us: f64,
    /// 99th percentile, all clients, µs.
    pub p99_us: f64,
    /// Slowest round trip, µs.
    pub max_us: f64,
    /// Fewest responses of one client.
    pub client_min_responses: u64,
    /// Most responses of one client.
    pub client_max_responses: u64,
    /// p99 of the lone client measured first, µs.
    pub lone_p99_us: f64,
    /// Responses per second of the lone client.
    pub lone_per_s: f64,
    /// Highest p99 of one client under load, µs.
    pub client_max_p99_us: f64,
    /// `client_max_p99_us / lone_p99_us` (issue 12 asks for ≤ 10).
    pub p99_ratio: f64,
    /// Status requests sent during the load.
    pub status_requests: u64,
    /// Of those, unanswered within 5 s.
    pub status_lost: u64,
    /// Slowest status answer, ms (issue 12 asks for < 50).
    pub status_max_ms: f64,
    /// Samples the writer published.
    pub writer_sent: u64,
    /// Of those, refused by a full stream buffer at the publisher.
    pub writer_discarded: u64,
    /// Samples the daemon counted missing (`stream_lost` after the run).
    pub stream_lost: u64,
    /// The daemon's RSS before the clients started, kB.
    pub rss_start_kb: u64,
    /// Its RSS after they left, kB.
    pub rss_end_kb: u64,
    /// The daemon's open file descriptors before.
    pub fds_start: u64,
    /// After.
    pub fds_end: u64,
    /// The domain's entries in /dev/shm before.
    pub shm_start: u64,
    /// After.
    pub shm_end: u64,
}

/// The row of `sdm-bench load --cycles`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CyclesRow {
    /// Connect/predict/disconnect cycles.
    pub cycles: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Mean time per cycle, ms.
    pub per_cycle_ms: f64,
    /// The daemon's RSS before, kB.
    pub rss_start_kb: u64,
    /// After, kB.
    pub rss_end_kb: u64,
    /// The daemon's open file descriptors before.
    pub fds_start: u64,
    /// After.
    pub fds_end: u64,
    /// The domain's entries in /dev/shm before.
    pub shm_start: u64,
    /// After.
    pub shm_end: u64,
    /// Whether fds or /dev/shm entries grew.
    pub leaked: bool,
}

/// Leak counters of the daemon and its domain at one moment.
#[derive(Debug, Clone, Copy)]
struct Counters {
    rss_kb: u64,
    fds: u64,
    shm: u64,
}

fn counters(daemon: &Daemon) -> anyhow::Result<Counters> {
    Ok(Counters {
        rss_kb: raw::rss_kb(daemon.pid())?,
        fds: raw::fd_count(daemon.pid())?,
        shm: raw::shm_entries(daemon.domain()),
    })
}

/// Runs `sdm-bench load`.
pub fn run(args: &LoadArgs) -> anyhow::Result<()> {
    let sdmd = find_sdmd(args.sdmd.as_deref())?;
    let start = |read_threads: usize| {
        Daemon::start(&DaemonOptions {
            sdmd: sdmd.clone(),
            args: vec!["--read-threads".into(), read_threads.to_string()],
            data_parent: args.data_parent.clone(),
            config: memory_config_toml(ModeArg::Arithmetic, args.locations.max(1000) * 2),
            ..DaemonOptions::default()
        })
    };
    if let Some(n) = args.cycles {
        let daemon = start(1)?;
        let result = cycles(&daemon, n).and_then(|row| {
            print_cycles(&row, args.json)?;
            anyhow::ensure!(
                !row.leaked,
                "connect/disconnect cycles leaked: fds {} → {}, /dev/shm entries {} → {}",
                row.fds_start,
                row.fds_end,
                row.shm_start,
                row.shm_end
            );
            Ok(())
        });
        return finish(daemon, result);
    }
    let mut rows = Vec::new();
    for &threads in &args.read_threads {
        let daemon = start(threads)?;
        let mut result = fill(&daemon, args);
        for &clients in &args.clients {
            let Ok(locations) = result else { break };
            result = load(&daemon, args, clients, locations).and_then(|mut row| {
                row.read_threads = threads;
                anyhow::ensure!(
                    row.lost == 0 && row.status_lost == 0,
                    "{} predictions and {} status requests lost",
                    row.lost,
                    row.status_lost
                );
                rows.push(row);
                Ok(locations)
            });
        }
        finish(daemon, result.map(|_| ()))?;
    }
    print_load(&rows, args.json)
}

/// Stops the daemon of a run, with its log when the run failed or it died.
fn finish(daemon: Daemon, result: anyhow::Result<()>) -> anyhow::Result<()> {
    let alive = raw::alive(daemon.pid());
    let log = daemon.log_text();
    let stopped = daemon.stop();
    if result.is_err() || !alive {
        eprintln!("--- daemon log ---\n{log}");
    }
    result?;
    anyhow::ensure!(alive, "the daemon died during the run");
    stopped.context("stopping the daemon")?;
    Ok(())
}

fn cycles(daemon: &Daemon, n: u64) -> anyhow::Result<CyclesRow> {
    let query = [10.0, 20.0, 30.0, 0.0, 45.0, 0.0];
    let connect = || {
        Client::builder()
            .domain(daemon.domain())
            .memory("arm")
            .timeout(Duration::from_secs(10))
            .connect()
            .context("connecting a client")
    };
    // One cycle first, so that services created on first use (the wake events) exist in
    // both counts.
    connect()?.predict(&query).context("predict")?;
    std::thread::sleep(SETTLE);
    let before = counters(daemon)?;
    let start = Instant::now();
    for _ in 0..n {
        let mut c = connect()?;
        c.predict(&query).context("predict")?;
    }
    let seconds = start.elapsed().as_secs_f64();
    std::thread::sleep(SETTLE);
    let after = counters(daemon)?;
    Ok(CyclesRow {
        cycles: n,
        seconds: round3(seconds),
        per_cycle_ms: round3(seconds * 1000.0 / n.max(1) as f64),
        rss_start_kb: before.rss_kb,
        rss_end_kb: after.rss_kb,
        fds_start: before.fds,
        fds_end: after.fds,
        shm_start: before.shm,
        shm_end: after.shm,
        leaked: after.fds > before.fds || after.shm > before.shm,
    })
}

fn fill(daemon: &Daemon, args: &LoadArgs) -> anyhow::Result<u64> {
    let mut client = Client::builder()
        .domain(daemon.domain())
        .memory("arm")
        .timeout(Duration::from_secs(30))
        .connect()
        .context("connecting the filler")?;
    let mut data = Trajectories::new(args.seed, 1);
    let mut locations = 0;
    let mut streamed = 0;
    while (locations as usize) < args.locations && streamed < args.locations * 4 + 10_000 {
        let chunk = data.take_states(200);
        streamed += chunk.len();
        locations = stream_windows(&mut client, &chunk, 200)?.stats.locations;
    }
    Ok(locations)
}

/// A running worker process.
struct Worker {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    latencies: PathBuf,
}

impl Worker {
    fn spawn(domain: &str, seconds: u64, seed: u64, latencies: PathBuf) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("finding this executable")?;
        let mut child = Command::new(exe)
            .arg("load-worker")
            .args(["--domain", domain])
            .args(["--seconds", &seconds.to_string()])
            .args(["--seed", &seed.to_string()])
            .arg("--latencies")
            .arg(&latencies)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .context("spawning a load worker")?;
        let stdin = child.stdin.take().ok_or_else(|| anyhow!("worker stdin"))?;
        let stdout = BufReader::new(
            child
                .stdout
                .take()
                .ok_or_else(|| anyhow!("worker stdout"))?,
        );
        let mut w = Self {
            child,
            stdin,
            stdout,
            latencies,
        };
        let line = w.line()?;
        anyhow::ensure!(line == "ready", "a worker said {line:?} instead of ready");
        Ok(w)
    }

    fn line(&mut self) -> anyhow::Result<String> {
        let mut line = String::new();
        self.stdout
            .read_line(&mut line)
            .context("reading a worker")?;
        Ok(line.trim().to_owned())
    }

    fn go(&mut self) -> anyhow::Result<()> {
        self.stdin.write_all(b"go\n")?;
        self.stdin.flush()?;
        Ok(())
    }

    /// Waits for the report and reads the round trips.
    fn finish(mut self) -> anyhow::Result<(WorkerReport, Vec<u64>)> {
        let line = self.line()?;
        let status = self.child.wait()?;
        anyhow::ensure!(status.success(), "a worker failed ({status}): {line}");
        let report: WorkerReport =
            serde_json::from_str(&line).with_context(|| format!("a worker's report {line:?}"))?;
        let mut bytes = Vec::new();
        std::fs::File::open(&self.latencies)?.read_to_end(&mut bytes)?;
        let times = bytes
            .chunks_exact(8)
            .map(|c| {
                let mut b = [0u8; 8];
                b.copy_from_slice(c);
                u64::from_le_bytes(b)
            })
            .collect();
        Ok((report, times))
    }
}

fn run_workers(
    daemon: &Daemon,
    n: usize,
    seconds: u64,
    seed: u64,
    dir: &Path,
    tag: &str,
) -> anyhow::Result<Vec<Worker>> {
    let mut workers = Vec::with_capacity(n);
    for i in 0..n {
        let file = dir.join(format!("{tag}-{i}.bin"));
        workers.push(Worker::spawn(daemon.domain(), seconds, seed, file)?);
    }
    for w in &mut workers {
        w.go()?;
    }
    Ok(workers)
}

fn load(
    daemon: &Daemon,
    args: &LoadArgs,
    clients: usize,
    locations: u64,
) -> anyhow::Result<LoadRow> {
    // The workers, the status poller, the writer and this process's fill client.
    let most = qos::DEFAULT_MAX_CLIENTS - 3;
    anyhow::ensure!(
        (1..=most).contains(&clients),
        "--clients must lie in 1..={most}"
    );
    anyhow::ensure!(args.seconds > 0, "--seconds must be at least 1");
    std::thread::sleep(SETTLE);
    let dir = tempfile::tempdir().context("a directory for the round trips")?;

    let lone = run_workers(
        daemon,
        1,
        args.lone_seconds.max(1),
        args.seed,
        dir.path(),
        "lone",
    )?;
    let mut lone_report = WorkerReport::default();
    let mut lone_lat = Latency::new();
    for w in lone {
        let (report, times) = w.finish()?;
        lone_report = report;
        record_all(&mut [&mut lone_lat], &times);
    }
    std::thread::sleep(SETTLE);
    let before = counters(daemon)?;

    let stop = Arc::new(AtomicBool::new(false));
    let domain = daemon.domain().to_owned();
    let status = {
        let (stop, domain) = (Arc::clone(&stop), domain.clone());
        std::thread::spawn(move || poll_status(&domain, &stop))
    };
    let writer = {
        let (stop, domain, hz, seed) = (Arc::clone(&stop), domain, args.stream_hz, args.seed);
        std::thread::spawn(move || write_stream(&domain, hz, seed, &stop))
    };
    let workers = run_workers(daemon, clients, args.seconds, args.seed, dir.path(), "load");
    let mut results = Vec::new();
    let mut failure = None;
    match workers {
        Ok(ws) => {
            for w in ws {
                match w.finish() {
                    Ok(r) => results.push(r),
                    Err(e) => failure = Some(e),
                }
            }
        }
        Err(e) => failure = Some(e),
    }
    stop.store(true, Ordering::Relaxed);
    let status = status
        .join()
        .map_err(|_| anyhow!("the status poller panicked"))??;
    let (writer_sent, writer_discarded) = writer
        .join()
        .map_err(|_| anyhow!("the writer panicked"))??;
    if let Some(e) = failure {
        return Err(e);
    }
    let stream_lost = memory_stats(daemon)?.stream_lost;
    std::thread::sleep(SETTLE);
    let after = counters(daemon)?;

    let mut all = Latency::new();
    let mut row = LoadRow {
        clients,
        seconds: args.seconds,
        locations,
        lone_p99_us: round3(lone_lat.percentile_us(99.0)),
        lone_per_s: round3(lone_report.responses as f64 / args.lone_seconds.max(1) as f64),
        client_min_responses: u64::MAX,
        status_requests: status.requests,
        status_lost: status.lost,
        status_max_ms: round3(status.max.as_secs_f64() * 1000.0),
        writer_sent,
        writer_discarded,
        stream_lost,
        rss_start_kb: before.rss_kb,
        rss_end_kb: after.rss_kb,
        fds_start: before.fds,
        fds_end: after.fds,
        shm_start: before.shm,
        shm_end: after.shm,
        ..LoadRow::default()
    };
    let mut client_p50s = Vec::with_capacity(results.len());
    for (report, times) in &results {
        let mut lat = Latency::new();
        record_all(&mut [&mut lat, &mut all], times);
        client_p50s.push(lat.percentile_us(50.0));
        row.responses += report.responses;
        row.lost += report.lost;
        row.errors += report.errors;
        row.client_min_responses = row.client_min_responses.min(report.responses);
        row.client_max_responses = row.client_max_responses.max(report.responses);
        row.client_max_p99_us = row.client_max_p99_us.max(round3(lat.percentile_us(99.0)));
    }
    client_p50s.sort_by(f64::total_cmp);
    row.client_p50_us = round3(
        client_p50s
            .get(client_p50s.len() / 2)
            .copied()
            .unwrap_or(0.0),
    );
    row.answers_per_s = round3(row.responses as f64 / args.seconds as f64);
    row.p50_us = round3(all.percentile_us(50.0));
    row.p99_us = round3(all.percentile_us(99.0));
    row.max_us = round3(all.max_us());
    row.p99_ratio = round3(row.client_max_p99_us / row.lone_p99_us);
    Ok(row)
}

/// Records round trips (ns) into every histogram given.
fn record_all(into: &mut [&mut Latency], times_ns: &[u64]) {
    for &ns in times_ns {
        for h in into.iter_mut() {
            h.record(Duration::from_nanos(ns));
        }
    }
}

fn memory_stats(daemon: &Daemon) -> anyhow::Result<WireStats> {
    let node = raw::node(daemon.domain())?;
    let rpc = RawRpc::open(&node, &MemoryServices::new("arm")?.rpc)?;
    let r = Request::stats(1, WireName::new("arm")?).with_reply_listener(rpc.listener_id());
    match rpc.exchange(&r, Wait::Listener, LOST_AFTER) {
        Outcome::Answered(a) if a.is_ok() => Ok(a.stats),
        Outcome::Answered(a) => Err(anyhow!("stats refused: {}", a.message_str())),
        _ => Err(anyhow!("no answer to stats")),
    }
}

struct StatusFigures {
    requests: u64,
    lost: u64,
    max: Duration,
}

fn poll_status(domain: &str, stop: &AtomicBool) -> anyhow::Result<StatusFigures> {
    let node = raw::node(domain)?;
    let rpc = RawRpc::open(&node, &RpcServices::control()?)?;
    let mut figures = StatusFigures {
        requests: 0,
        lost: 0,
        max: Duration::ZERO,
    };
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        figures.requests += 1;
        let r = Request::status(figures.requests).with_reply_listener(rpc.listener_id());
        let t = Instant::now();
        match rpc.exchange(&r, Wait::Listener, LOST_AFTER) {
            Outcome::Answered(a) if a.is_ok() => figures.max = figures.max.max(t.elapsed()),
            _ => figures.lost += 1,
        }
        next += STATUS_PERIOD;
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    Ok(figures)
}

/// Streams fresh demonstrations into `arm` at `hz` until stopped: (sent, discarded).
fn write_stream(domain: &str, hz: u32, seed: u64, stop: &AtomicBool) -> anyhow::Result<(u64, u64)> {
    if hz == 0 {
        return Ok((0, 0));
    }
    let node = raw::node(domain)?;
    let stream = RawStream::open(&node, &MemoryServices::new("arm")?)?;
    let mut data = Trajectories::new(seed.wrapping_add(7000), 1_000_000);
    let stream_id = u64::from(std::process::id()) << 32 | 0x5eed;
    let period = Duration::from_secs_f64(1.0 / f64::from(hz));
    let (mut sent, mut discarded) = (0u64, 0u64);
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let s = data.next_state();
        let state = WireState::six(
            s.seq_id,
            s.index,
            crate::workload::six(&s.joints),
            pose_of(&s.joints),
        );
        if stream.send(StreamSample::new(stream_id, sent, state))? == 0 {
            discarded += 1;
        }
        sent += 1;
        next += period;
        if let Some(wait) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    Ok((sent, discarded))
}

/// The hidden `load-worker` mode: connect, say "ready", wait for "go", predict for the
/// given time, write the round trips, print the report.
pub fn worker(args: &WorkerArgs) -> anyhow::Result<()> {
    let node = raw::node(&args.domain)?;
    let rpc = RawRpc::open(&node, &MemoryServices::new("arm")?.rpc)?;
    let arm = WireName::new("arm")?;
    let queries = Trajectories::new(args.seed, 1).take_queries(4096, 0.5);
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready")?;
    out.flush()?;
    let mut go = String::new();
    std::io::stdin().read_line(&mut go)?;
    anyhow::ensure!(go.trim() == "go", "expected go, got {go:?}");

    let mut report = WorkerReport::default();
    let mut times: Vec<u8> = Vec::with_capacity(1 << 20);
    let until = Instant::now() + Duration::from_secs(args.seconds);
    let mut id = 0u64;
    while Instant::now() < until {
        let q = &queries[(id as usize) % queries.len()];
        id += 1;
        let state = WireState::six(0, 0, *q, pose_of(q));
        let r = Request::predict(id, arm, state)
            .with_reply_listener(rpc.listener_id())
            .with_timeout(LOST_AFTER);
        let t = Instant::now();
        match rpc.exchange(&r, Wait::Listener, LOST_AFTER) {
            Outcome::Answered(a) => {
                let elapsed = u64::try_from(t.elapsed().as_nanos()).unwrap_or(u64::MAX);
                times.extend_from_slice(&elapsed.to_le_bytes());
                if a.is_ok() && a.request_id == id {
                    report.responses += 1;
                } else {
                    report.errors += 1;
                }
            }
            Outcome::NotSent | Outcome::NoAnswer => report.lost += 1,
        }
    }
    std::fs::write(&args.latencies, &times)
        .with_context(|| format!("writing {}", args.latencies.display()))?;
    serde_json::to_writer(&mut out, &report)?;
    writeln!(out)?;
    out.flush()?;
    Ok(())
}

fn print_load(rows: &[LoadRow], json: bool) -> anyhow::Result<()> {
    if json {
        return print_json_lines(rows);
    }
    let mut t = Table::new([
        "read threads",
        "clients",
        "answers/s",
        "lost",
        "p50",
        "client p50",
        "p99",
        "max",
        "per client min–max",
        "lone p99",
        "client max p99",
        "status max ms",
        "rss kB",
        "fds",
        "shm",
    ]);
    for r in rows {
        t.push([
            r.read_threads.to_string(),
            r.clients.to_string(),
            format!("{:.0}", r.answers_per_s),
            r.lost.to_string(),
            us(r.p50_us),
            us(r.client_p50_us),
            us(r.p99_us),
            us(r.max_us),
            format!("{}–{}", r.client_min_responses, r.client_max_responses),
            us(r.lone_p99_us),
            us(r.client_max_p99_us),
            format!("{:.1}", r.status_max_ms),
            format!("{}→{}", r.rss_start_kb, r.rss_end_kb),
            format!("{}→{}", r.fds_start, r.fds_end),
            format!("{}→{}", r.shm_start, r.shm_end),
        ]);
    }
    print!("{}", t.render());
    if let Some(r) = rows.first() {
        println!(
            "Clients predicting for {} s each on {} locations, plus a writer streaming ({} \
             states/s asked) and a status request every 100 ms; one daemon per read-threads \
             value, all in this run; round trips in µs.",
            r.seconds,
            r.locations,
            r.writer_sent / r.seconds.max(1),
        );
    }
    Ok(())
}

fn print_cycles(r: &CyclesRow, json: bool) -> anyhow::Result<()> {
    if json {
        return print_json_lines(std::slice::from_ref(r));
    }
    let mut t = Table::new(["cycles", "s", "ms/cycle", "rss kB", "fds", "shm", "leaked"]);
    t.push([
        r.cycles.to_string(),
        format!("{:.1}", r.seconds),
        format!("{:.2}", r.per_cycle_ms),
        format!("{}→{}", r.rss_start_kb, r.rss_end_kb),
        format!("{}→{}", r.fds_start, r.fds_end),
        format!("{}→{}", r.shm_start, r.shm_end),
        r.leaked.to_string(),
    ]);
    print!("{}", t.render());
    println!("connect, one predict, drop of an sdm_client::Client per cycle; daemon's counters.");
    Ok(())
}
