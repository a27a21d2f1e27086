//! The Rust side of `python/bench/predict_latency.py`: the same predict loop as the Python
//! one, through `sdm-client` directly, against the same daemon, memory and queries.
//!
//! ```text
//! predict_loop --domain D --memory M --queries FILE --samples N [--warmup W] [--poll spin]
//! ```
//!
//! `FILE` holds one query per line, comma-separated joint angles in degrees; query `i` is
//! line `i mod lines`, as in the Python loop. Prints one JSON object: the percentiles of the
//! round trips in nanoseconds, timed around each `predict_with` call as the Python loop times
//! each `Client.predict` call.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use sdm_client::{Client, MeanDistance, Poll, PredictOptions};

struct Args {
    domain: String,
    memory: String,
    queries: String,
    samples: usize,
    warmup: usize,
    poll: Poll,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        domain: "sdm".into(),
        memory: "arm".into(),
        queries: String::new(),
        samples: 10_000,
        warmup: 1000,
        poll: Poll::Blocking,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--domain" => a.domain = value()?,
            "--memory" => a.memory = value()?,
            "--queries" => a.queries = value()?,
            "--samples" => a.samples = value()?.parse().map_err(|e| format!("--samples: {e}"))?,
            "--warmup" => a.warmup = value()?.parse().map_err(|e| format!("--warmup: {e}"))?,
            "--poll" => {
                a.poll = match value()?.as_str() {
                    "blocking" => Poll::Blocking,
                    "spin" => Poll::Spin,
                    other => return Err(format!("--poll: blocking or spin, not {other:?}")),
                }
            }
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if a.queries.is_empty() {
        return Err("--queries FILE is required".into());
    }
    Ok(a)
}

fn queries(path: &str) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut out = Vec::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let q: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        out.push(q.map_err(|e| format!("{path}:{}: {e}", n + 1))?);
    }
    if out.is_empty() {
        return Err(format!("{path}: no query"));
    }
    Ok(out)
}

/// The `p`-th percentile (0–100) of sorted nanoseconds, nearest rank.
fn percentile(sorted: &[u64], p: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (p / 100.0 * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

fn run(a: &Args) -> Result<String, String> {
    let queries = queries(&a.queries)?;
    let mut client = Client::builder()
        .domain(a.domain.clone())
        .memory(a.memory.clone())
        .poll(a.poll)
        .connect()
        .map_err(|e| e.to_string())?;
    let options = PredictOptions {
        mean_distance: MeanDistance::Skip,
        fallback: true,
    };
    let mut wall = Vec::with_capacity(a.samples);
    for i in 0..a.warmup + a.samples {
        let q = &queries[i % queries.len()];
        let started = Instant::now();
        let p = client.predict_with(q, options).map_err(|e| e.to_string())?;
        let took = started.elapsed();
        std::hint::black_box(p);
        if i >= a.warmup {
            wall.push(nanos(took));
        }
    }
    wall.sort_unstable();
    Ok(format!(
        "{{\"samples\": {}, \"p50_ns\": {}, \"p90_ns\": {}, \"p99_ns\": {}, \"p999_ns\": {}, \"max_ns\": {}}}",
        wall.len(),
        percentile(&wall, 50.0),
        percentile(&wall, 90.0),
        percentile(&wall, 99.0),
        percentile(&wall, 99.9),
        wall.last().copied().unwrap_or(0)
    ))
}

fn main() -> ExitCode {
    match parse().and_then(|a| run(&a)) {
        Ok(json) => {
            println!("{json}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("predict_loop: {e}");
            ExitCode::FAILURE
        }
    }
}
