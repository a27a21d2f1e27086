//! `sdm-bench timeouts`: how far past its timeout a call returns when the daemon cannot
//! answer — paused (SIGSTOP), dead (SIGKILL) or absent (never started) — in both wait modes.
//!
//! A 1 kHz controller bounds its tick with the client's timeout, so the figure is the
//! *overrun*: elapsed − timeout, per call. The contract is "within the timeout + 1 ms".

use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::Args;
use sdm_client::{Client, ConnectError, Poll, RequestError};
use serde::Serialize;

use crate::daemon::{Daemon, DaemonOptions, find_sdmd};
use crate::report::{Table, print_json_lines, us};
use crate::stats::{Latency, round3};

/// Options of `sdm-bench timeouts`.
#[derive(Debug, Args)]
pub struct TimeoutArgs {
    /// Calls per condition and wait mode.
    #[arg(long, default_value_t = 2000)]
    pub calls: u32,
    /// The calls' timeout, µs.
    #[arg(long, default_value_t = 1000)]
    pub timeout_us: u64,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long)]
    pub sdmd: Option<std::path::PathBuf>,
    /// Print JSON Lines instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// One condition × wait mode.
#[derive(Debug, Serialize)]
pub struct TimeoutRow {
    /// `paused` (SIGSTOP), `absent` (stopped cleanly, services gone), `dead` (SIGKILL,
    /// ports left behind) — calls of a connected client — or `connect` (connecting with
    /// `wait_for_daemon(timeout)` to a domain nobody serves).
    pub daemon: &'static str,
    /// `blocking` or `spin`.
    pub poll: &'static str,
    /// The timeout, µs.
    pub timeout_us: u64,
    /// Calls made.
    pub calls: u64,
    /// Calls that returned a timeout (the rest are counted as errors below).
    pub timed_out: u64,
    /// Calls that returned anything else (must be 0).
    pub other: u64,
    /// Overrun (elapsed − timeout) percentiles, µs.
    pub overrun_p50_us: f64,
    /// 99th percentile.
    pub overrun_p99_us: f64,
    /// 99.9th percentile.
    pub overrun_p999_us: f64,
    /// Largest.
    pub overrun_max_us: f64,
    /// Calls that returned within the timeout + 1 ms.
    pub within_1ms: u64,
}

fn poll_name(p: Poll) -> &'static str {
    match p {
        Poll::Blocking => "blocking",
        Poll::Spin => "spin",
    }
}

struct Tally {
    overrun: Latency,
    calls: u64,
    timed_out: u64,
    other: u64,
    within: u64,
}

impl Tally {
    fn new() -> Self {
        Self {
            overrun: Latency::new(),
            calls: 0,
            timed_out: 0,
            other: 0,
            within: 0,
        }
    }

    fn record(&mut self, elapsed: Duration, timeout: Duration, timed_out: bool) {
        self.calls += 1;
        if timed_out {
            self.timed_out += 1;
        } else {
            self.other += 1;
        }
        let over = elapsed.saturating_sub(timeout);
        self.overrun.record(over);
        if over <= Duration::from_millis(1) {
            self.within += 1;
        }
    }

    fn row(self, daemon: &'static str, poll: Poll, timeout: Duration) -> TimeoutRow {
        let s = self.overrun.summary();
        TimeoutRow {
            daemon,
            poll: poll_name(poll),
            timeout_us: u64::try_from(timeout.as_micros()).unwrap_or(u64::MAX),
            calls: self.calls,
            timed_out: self.timed_out,
            other: self.other,
            overrun_p50_us: round3(s.p50_us),
            overrun_p99_us: round3(s.p99_us),
            overrun_p999_us: round3(s.p999_us),
            overrun_max_us: round3(s.max_us),
            within_1ms: self.within,
        }
    }
}

/// Predicts `calls` times against a daemon that cannot answer.
fn calls_against(client: &mut Client, calls: u32, timeout: Duration) -> Tally {
    let mut t = Tally::new();
    client.set_timeout(timeout);
    let q = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    for _ in 0..calls {
        let started = Instant::now();
        let r = client.predict(&q);
        t.record(
            started.elapsed(),
            timeout,
            matches!(r, Err(RequestError::Timeout(_))),
        );
    }
    t
}

/// Connects `calls` times with `wait_for_daemon(timeout)` to a domain nobody serves.
fn connects_to_nobody(poll: Poll, calls: u32, timeout: Duration) -> Tally {
    let mut t = Tally::new();
    let domain = format!("bench-absent-{}", std::process::id());
    for _ in 0..calls {
        let started = Instant::now();
        let r = Client::builder()
            .domain(&domain)
            .poll(poll)
            .wait_for_daemon(timeout)
            .connect();
        let timed_out = matches!(
            r,
            Err(ConnectError::NoDaemon { .. } | ConnectError::DaemonNotRunning)
        );
        t.record(started.elapsed(), timeout, timed_out);
    }
    t
}

/// Runs the harness.
pub fn run(args: &TimeoutArgs) -> anyhow::Result<()> {
    let timeout = Duration::from_micros(args.timeout_us.max(1));
    let sdmd = find_sdmd(args.sdmd.as_deref())?;
    let mut rows = Vec::new();
    let start = || {
        Daemon::start(&DaemonOptions {
            sdmd: sdmd.clone(),
            ..DaemonOptions::default()
        })
    };
    for poll in [Poll::Blocking, Poll::Spin] {
        let connect = |daemon: &Daemon| {
            let mut client = Client::builder()
                .domain(daemon.domain())
                .poll(poll)
                .timeout(Duration::from_secs(10))
                .connect()
                .context("connecting to the private sdmd")?;
            client
                .predict(&[0.0; 6])
                .context("a first predict through the private sdmd")?;
            anyhow::Ok(client)
        };
        // Paused, then gone after a clean stop (its services removed).
        let daemon = start()?;
        let mut client = connect(&daemon)?;
        daemon.signal(libc::SIGSTOP);
        // The signal is delivered asynchronously: a call made before the daemon has stopped
        // could still be answered.
        wait_until_stopped(daemon.pid());
        let paused = calls_against(&mut client, args.calls, timeout);
        daemon.signal(libc::SIGCONT);
        rows.push(paused.row("paused", poll, timeout));
        daemon.stop().context("stopping the private sdmd")?;
        let absent = calls_against(&mut client, args.calls, timeout);
        rows.push(absent.row("absent", poll, timeout));
        drop(client);
        // Dead: killed, its ports left behind until somebody cleans them up.
        let mut daemon = start()?;
        let mut client = connect(&daemon)?;
        daemon.kill();
        let dead = calls_against(&mut client, args.calls, timeout);
        rows.push(dead.row("dead", poll, timeout));
        drop(client);
        drop(daemon);
        rows.push(
            connects_to_nobody(poll, args.calls.min(500), timeout).row("connect", poll, timeout),
        );
    }
    if args.json {
        return print_json_lines(&rows);
    }
    let mut table = Table::new([
        "daemon",
        "poll",
        "calls",
        "timed out",
        "other",
        "overrun p50",
        "p99",
        "p99.9",
        "max",
        "within +1 ms",
    ]);
    for r in &rows {
        table.push([
            r.daemon.to_owned(),
            r.poll.to_owned(),
            r.calls.to_string(),
            r.timed_out.to_string(),
            r.other.to_string(),
            us(r.overrun_p50_us),
            us(r.overrun_p99_us),
            us(r.overrun_p999_us),
            us(r.overrun_max_us),
            format!("{}/{}", r.within_1ms, r.calls),
        ]);
    }
    print!("{}", table.render());
    println!(
        "timeout {} µs; overrun = elapsed − timeout, µs. paused: SIGSTOP; absent: stopped cleanly; dead: SIGKILL; connect: Client::builder().wait_for_daemon(timeout).connect() to a domain nobody serves.",
        args.timeout_us
    );
    Ok(())
}

/// Waits (at most a second) until every thread of `pid` is stopped (state `T` in
/// `/proc/<pid>/task/*/stat`), so that the calls that follow meet a paused daemon.
fn wait_until_stopped(pid: u32) {
    let all_stopped = || -> Option<bool> {
        let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
        let mut any = false;
        for task in tasks {
            let stat = std::fs::read_to_string(task.ok()?.path().join("stat")).ok()?;
            // The state follows the parenthesised command name, which may hold spaces.
            let state = stat.rsplit_once(')')?.1.split_whitespace().next()?;
            if state != "T" && state != "t" {
                return Some(false);
            }
            any = true;
        }
        Some(any)
    };
    let deadline = Instant::now() + Duration::from_secs(1);
    while Instant::now() < deadline && all_stopped() != Some(true) {
        std::thread::sleep(Duration::from_millis(1));
    }
}
