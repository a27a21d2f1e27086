//! `sdm-bench loop`: a controller's pattern — one predict per tick at a fixed rate, idle in
//! between — against a private sdmd, beside the back-to-back round trip of the same run.
//!
//! A tick is missed when its predict ends past the tick's deadline (the next tick's start).
//! Between ticks the client idles the way a controller does: `--idle sleep` (the default)
//! sleeps until the next tick, `--idle spin` busy-waits for it.

use std::hint::black_box;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::{Args, ValueEnum};
use sdm_client::Client;
use serde::Serialize;

use crate::daemon::{Daemon, DaemonOptions, find_sdmd};
use crate::engine::ModeArg;
use crate::ipc::{PollArg, memory_config_toml, stream_windows};
use crate::report::{Table, print_json_lines, us};
use crate::stats::{Latency, round3};
use crate::workload::Trajectories;

/// How the client idles between ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Idle {
    /// Sleep until the next tick (`clock_nanosleep`).
    Sleep,
    /// Busy-wait for the next tick.
    Spin,
}

/// Options of `sdm-bench loop`.
#[derive(Debug, Args)]
pub struct LoopArgs {
    /// The daemon's `--read-threads` (its default: 2). One client never has its
    /// predictions split; this shows that the read threads cost it nothing.
    #[arg(long, default_value_t = 2)]
    pub read_threads: usize,
    /// Ticks per second.
    #[arg(long, default_value_t = 1000.0)]
    pub rate_hz: f64,
    /// How long the loop runs, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// The memory's mode.
    #[arg(long, value_enum, default_value_t = ModeArg::Arithmetic)]
    pub mode: ModeArg,
    /// Wait strategy of daemon and client.
    #[arg(long, value_enum, default_value_t = PollArg::Blocking)]
    pub poll: PollArg,
    /// How the client idles between ticks.
    #[arg(long, value_enum, default_value_t = Idle::Sleep)]
    pub idle: Idle,
    /// Locations in the memory.
    #[arg(long, default_value_t = 5000)]
    pub locations: usize,
    /// Run the client's loop thread and the daemon under SCHED_FIFO (priority 50); fails
    /// when not permitted.
    #[arg(long)]
    pub fifo: bool,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long)]
    pub sdmd: Option<std::path::PathBuf>,
    /// Seed of the data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The result of one run.
#[derive(Debug, Serialize)]
pub struct LoopRow {
    /// The memory's mode.
    pub mode: &'static str,
    /// Wait strategy.
    pub poll: &'static str,
    /// How the client idled.
    pub idle: &'static str,
    /// Whether both sides ran under SCHED_FIFO.
    pub fifo: bool,
    /// Ticks per second.
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose predict ended past the tick's deadline.
    pub misses: u64,
    /// Of the misses, those whose predict began more than half a period after its tick: the
    /// loop's own wake-up (or a preemption of it) came late, and the memory had less than
    /// half the period left.
    pub late_start_misses: u64,
    /// Predict round trip at the rate, µs.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
    /// The back-to-back round trip of the same run, µs (median).
    pub back_to_back_p50_us: f64,
    /// p50 at the rate over back-to-back p50.
    pub ratio_p50: f64,
    /// The daemon's CPU time during the loop, as a share of one core.
    pub sdmd_cpu_share: f64,
    /// The daemon's CPU share during one idle second with no client.
    pub sdmd_idle_cpu_share: f64,
}

/// CPU time (user + system) of a process so far, from /proc.
fn cpu_time(pid: u32) -> Option<Duration> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    // Fields after the command: state is 0, utime 11, stime 12 (clock ticks).
    let ticks: u64 = fields.get(11)?.parse::<u64>().ok()? + fields.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = u64::try_from(unsafe { libc::sysconf(libc::_SC_CLK_TCK) }).ok()?;
    Some(Duration::from_secs_f64(ticks as f64 / hz.max(1) as f64))
}

/// Puts one thread (0: the calling one) under SCHED_FIFO at priority 50.
fn set_fifo(tid: i32) -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 50 };
    // SAFETY: a valid sched_param; `tid` is a thread of this or a child process.
    if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &raw const param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Every thread of `pid` under SCHED_FIFO.
fn set_fifo_process(pid: u32) -> anyhow::Result<()> {
    for e in std::fs::read_dir(format!("/proc/{pid}/task")).context("listing sdmd's threads")? {
        let tid: i32 = e?.file_name().to_string_lossy().parse()?;
        set_fifo(tid).with_context(|| format!("SCHED_FIFO for sdmd's thread {tid}"))?;
    }
    Ok(())
}

fn poll_name(p: PollArg) -> &'static str {
    p.as_str()
}

/// Runs the harness.
pub fn run(args: &LoopArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rate_hz > 0.0 && args.rate_hz <= 100_000.0,
        "--rate-hz must be in (0, 100000]"
    );
    let daemon = Daemon::start(&DaemonOptions {
        sdmd: find_sdmd(args.sdmd.as_deref())?,
        args: vec![
            "--poll".into(),
            args.poll.as_str().into(),
            "--read-threads".into(),
            args.read_threads.to_string(),
        ],
        config: memory_config_toml(args.mode, args.locations * 2),
        ..DaemonOptions::default()
    })?;
    let result = measure(args, &daemon);
    let stopped = daemon.stop();
    let row = result?;
    stopped.context("stopping the daemon")?;
    if args.json {
        return print_json_lines(&[row]);
    }
    let mut t = Table::new([
        "mode",
        "poll",
        "idle",
        "fifo",
        "rate Hz",
        "ticks",
        "misses",
        "late start",
        "p50",
        "p99",
        "p99.9",
        "max",
        "b2b p50",
        "ratio",
        "sdmd cpu",
        "idle cpu",
    ]);
    t.push([
        row.mode.to_owned(),
        row.poll.to_owned(),
        row.idle.to_owned(),
        row.fifo.to_string(),
        format!("{}", row.rate_hz),
        row.ticks.to_string(),
        row.misses.to_string(),
        row.late_start_misses.to_string(),
        us(row.p50_us),
        us(row.p99_us),
        us(row.p999_us),
        us(row.max_us),
        us(row.back_to_back_p50_us),
        format!("{:.2}", row.ratio_p50),
        format!("{:.1} %", 100.0 * row.sdmd_cpu_share),
        format!("{:.2} %", 100.0 * row.sdmd_idle_cpu_share),
    ]);
    print!("{}", t.render());
    println!(
        "one predict per tick at {} Hz for {} s, idle between ticks ({}); round trips in µs; a miss is a predict that ends past its tick's deadline.",
        args.rate_hz,
        args.seconds,
        match args.idle {
            Idle::Sleep => "sleeping",
            Idle::Spin => "busy-waiting",
        }
    );
    Ok(())
}

fn measure(args: &LoopArgs, daemon: &Daemon) -> anyhow::Result<LoopRow> {
    let mut client = Client::builder()
        .domain(daemon.domain())
        .memory("arm")
        .poll(match args.poll {
            PollArg::Blocking => sdm_client::Poll::Blocking,
            PollArg::Spin => sdm_client::Poll::Spin,
        })
        .timeout(Duration::from_secs(30))
        .connect()
        .context("connecting to the daemon")?;
    let mut data = Trajectories::new(args.seed, 1);
    let mut states = Vec::new();
    let mut stats = client.stats()?;
    while (stats.locations as usize) < args.locations && states.len() < args.locations * 4 + 10_000
    {
        let chunk = data.take_states(2000);
        stats = stream_windows(&mut client, &chunk, 2000)?.stats;
        states.extend(chunk);
    }
    let queries: Vec<[f64; 6]> = states
        .iter()
        .step_by((states.len() / 1000).max(1))
        .map(|s| std::array::from_fn(|j| (s.joints[j] + 0.3).clamp(-180.0, 180.0)))
        .collect();
    anyhow::ensure!(!queries.is_empty(), "no states to query");

    // The daemon alone, nobody asking: what it costs to keep it running.
    std::thread::sleep(Duration::from_millis(300));
    let idle_before = cpu_time(daemon.pid());
    std::thread::sleep(Duration::from_secs(1));
    let idle_cpu = match (idle_before, cpu_time(daemon.pid())) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => f64::NAN,
    };

    if args.fifo {
        set_fifo(0).context("SCHED_FIFO for the loop thread (needs CAP_SYS_NICE)")?;
        set_fifo_process(daemon.pid())?;
    }

    let mut b2b = Latency::new();
    for k in 0..3000 {
        let t = Instant::now();
        black_box(client.predict(&queries[k % queries.len()])?);
        b2b.record(t.elapsed());
    }

    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let ticks = (args.seconds * args.rate_hz).round().max(1.0) as u64;
    let mut at_rate = Latency::new();
    let mut misses = 0;
    let mut late_start_misses = 0;
    let cpu_before = cpu_time(daemon.pid());
    let start = Instant::now() + period;
    for k in 0..ticks {
        let tick = start + period.mul_f64(k as f64);
        let deadline = tick + period;
        match args.idle {
            Idle::Sleep => {
                let now = Instant::now();
                if tick > now {
                    std::thread::sleep(tick - now);
                }
            }
            Idle::Spin => {
                while Instant::now() < tick {
                    std::hint::spin_loop();
                }
            }
        }
        let t = Instant::now();
        black_box(client.predict(&queries[k as usize % queries.len()])?);
        let done = Instant::now();
        at_rate.record(done - t);
        if done > deadline {
            misses += 1;
            if t > tick + period / 2 {
                late_start_misses += 1;
            }
        }
    }
    let loop_s = start.elapsed().as_secs_f64();
    let cpu = match (cpu_before, cpu_time(daemon.pid())) {
        (Some(a), Some(b)) => (b - a).as_secs_f64() / loop_s.max(1e-9),
        _ => f64::NAN,
    };
    let s = at_rate.summary();
    let b = b2b.summary();
    Ok(LoopRow {
        mode: sdm_service::engine::Mode::from(args.mode).as_str(),
        poll: poll_name(args.poll),
        idle: match args.idle {
            Idle::Sleep => "sleep",
            Idle::Spin => "spin",
        },
        fifo: args.fifo,
        rate_hz: args.rate_hz,
        ticks,
        misses,
        late_start_misses,
        p50_us: round3(s.p50_us),
        p99_us: round3(s.p99_us),
        p999_us: round3(s.p999_us),
        max_us: round3(s.max_us),
        back_to_back_p50_us: round3(b.p50_us),
        ratio_p50: round3(s.p50_us / b.p50_us.max(1e-9)),
        sdmd_cpu_share: round3(cpu),
        sdmd_idle_cpu_share: round3(idle_cpu),
    })
}
