//! `sdm-bench engine`: predict and write latency of the in-process engine, per mode and size.
//!
//! For each mode and size N: a memory with capacity N is filled through its public API
//! (streamed demonstrations, [`workload`](crate::workload)) until it holds N locations; then
//! predictions are timed one by one at points near the learnt paths (every k-th filled state,
//! ±0.5° per joint) with the default options, without the mean-distance diagnostic and with
//! it whatever it costs ([`MeanDistance`]: the default skips it in arithmetic memories above
//! [`MEAN_DISTANCE_EXACT_LIMIT`] locations), and then writes of new
//! demonstrations elsewhere in the space (the memory is full, so each write also reallocates).
//! Each operation is timed on its own into an HdrHistogram.

use std::hint::black_box;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::ValueEnum;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sdm_service::engine::{
    MEAN_DISTANCE_EXACT_LIMIT, MeanDistance, Memory, MemoryConfig, Mode, PredictOptions,
};
use serde::Serialize;

use crate::report::{Table, print_json_lines, us};
use crate::stats::{Latency, round3};
use crate::workload::{Trajectories, fill};

/// A memory mode on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// Real values, Euclidean distance.
    Arithmetic,
    /// Natural binary codes, Hamming distance.
    Binary,
    /// Thermometer codes, Hamming (= L1 of levels) distance.
    SumCode,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Arithmetic => Mode::Arithmetic,
            ModeArg::Binary => Mode::Binary,
            ModeArg::SumCode => Mode::SumCode,
        }
    }
}

/// The three modes, in table order.
pub const ALL_MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];

/// The radius a benchmark uses when none is given: arithmetic 10° (the daemon's default),
/// binary 10 bits, sum-code 30 steps (3° of L1 distance over the six joints at 0.1°), so
/// that queries ±0.5° off a learnt path find neighbours in every mode.
pub fn default_radius(mode: Mode) -> f64 {
    match mode {
        Mode::Arithmetic | Mode::Binary => 10.0,
        Mode::SumCode => 30.0,
    }
}

/// Options of `sdm-bench engine`.
#[derive(Debug, Clone, clap::Args)]
pub struct EngineArgs {
    /// Hard locations to fill each memory to; a comma-separated list runs every size.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "10000",
        value_name = "N[,N…]"
    )]
    pub locations: Vec<usize>,
    /// Only this mode (default: all three).
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// Operations timed per measurement (predict, predict without the mean distance, with
    /// it, write).
    #[arg(long, default_value_t = 5000)]
    pub samples: usize,
    /// A measurement stops after this many seconds even with fewer samples (but never
    /// before 100 samples).
    #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
    pub max_seconds: f64,
    /// Activation radius, in the mode's unit (degrees, or bits); default per mode:
    /// arithmetic 10, binary 10, sum-code 30.
    #[arg(long, conflicts_with = "derived")]
    pub radius: Option<f64>,
    /// Memories left at the engine's defaults, their radius, conditioning step and (binary,
    /// sum-code) quantisation derived from the first demonstration (DESIGN §14), writing
    /// locally; every demonstration is ended when the next begins. The read gain is still
    /// `--read-gain` (the defaults' is 0.8). The radius reported is the derived one.
    #[arg(long)]
    pub derived: bool,
    /// Seed of the data and of the memories.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Read gain κ of the memories, or a comma-separated list to compare (0: the paper's
    /// read, p = mean(d); κ > 0: p = mean(d) + κ·(q − mean(a))).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        value_name = "KAPPA[,KAPPA…]"
    )]
    pub read_gain: Vec<f64>,
    /// Folds k of the memories, or a comma-separated list; each fold is filled to
    /// `--locations` and a predict carries a history of k states.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1",
        value_name = "K[,K…]"
    )]
    pub folds: Vec<u32>,
    /// Every predict also carries the state before the query, so that a memory of one
    /// fold with a read gain (κ > 0) applies its heading screen (LAYOUT.md "The arm's
    /// heading"); without it a one-fold predict carries the query alone.
    #[arg(long)]
    pub heading: bool,
    /// Also time a snapshot of each filled memory: `Memory::to_bytes` and
    /// `Memory::from_bytes` (which rebuilds the search structures), in memory, no disk.
    #[arg(long)]
    pub snapshot: bool,
    /// Print JSON Lines (one object per mode and size) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// The read and the folds a benchmarked memory has (everything else: the paper's memory).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variant {
    /// κ.
    pub read_gain: f64,
    /// k.
    pub folds: u32,
    /// Predicts carry at least the state before the query ([`EngineArgs::heading`]).
    pub heading: bool,
    /// The memory's settings follow the data ([`EngineArgs::derived`]).
    pub derived: bool,
}

impl Variant {
    /// The paper's memory: κ = 0, one fold.
    pub const PAPER: Self = Self {
        read_gain: 0.0,
        folds: 1,
        heading: false,
        derived: false,
    };
}

/// One mode at one size: the row `sdm-bench engine --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct EngineRow {
    /// `arithmetic`, `binary` or `sum-code`.
    pub mode: &'static str,
    /// Hard locations in the memory while timing.
    pub locations: usize,
    /// Activation radius (mode's unit) in force: as given, or derived.
    pub radius: f64,
    /// Whether the radius and step were derived from the data (`--derived`).
    pub derived: bool,
    /// Read gain κ.
    pub read_gain: f64,
    /// Folds k.
    pub folds: u32,
    /// `Memory::bytes_per_location()`: heap bytes per hard location.
    pub bytes_per_location: usize,
    /// Seconds to fill the memory through `observe`.
    pub fill_s: f64,
    /// States streamed to fill it.
    pub fill_states: u64,
    /// Writes per second while filling (the memory grows from 0 to N).
    pub fill_writes_per_s: f64,
    /// Whether the default predictions computed the mean-distance diagnostic
    /// (`Memory::mean_distance_by_default`).
    pub mean_distance_by_default: bool,
    /// Predictions timed (with the default options).
    pub predict_samples: u64,
    /// Median predict latency, µs.
    pub predict_p50_us: f64,
    /// 99th percentile predict latency, µs.
    pub predict_p99_us: f64,
    /// 99.9th percentile predict latency, µs.
    pub predict_p999_us: f64,
    /// Mean predict latency, µs.
    pub predict_mean_us: f64,
    /// Median predict latency without the mean-distance diagnostic, µs.
    pub predict_nomean_p50_us: f64,
    /// 99th percentile without the mean-distance diagnostic, µs.
    pub predict_nomean_p99_us: f64,
    /// Median predict latency with the exact mean distance whatever it costs
    /// (`MeanDistance::Always`), µs.
    pub predict_mean_p50_us: f64,
    /// 99th percentile with the exact mean distance, µs.
    pub predict_mean_p99_us: f64,
    /// Writes timed (on the full memory: each may reallocate).
    pub write_samples: u64,
    /// Median write latency, µs.
    pub write_p50_us: f64,
    /// 99th percentile write latency, µs.
    pub write_p99_us: f64,
    /// Mean write latency, µs.
    pub write_mean_us: f64,
    /// Mean |NB| of the timed predictions.
    pub mean_neighbours: f64,
    /// Fraction of the timed predictions that fell back to the nearest location.
    pub fell_back_fraction: f64,
    /// Peak resident memory of the process so far (Linux `VmHWM`), MB, read after the
    /// timings and before any snapshot: with one mode and size per run, what filling and
    /// using that memory took. `None` where `/proc/self/status` does not say.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_mb: Option<f64>,
    /// With `--snapshot`: bytes of the snapshot.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_bytes: Option<u64>,
    /// With `--snapshot`: milliseconds to encode it (`Memory::to_bytes`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_write_ms: Option<f64>,
    /// With `--snapshot`: milliseconds to decode it and rebuild the search structures
    /// (`Memory::from_bytes`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_load_ms: Option<f64>,
    /// With `--snapshot`: predict p50 (default options) of the reloaded memory, µs, each
    /// prediction checked equal to the original memory's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_predict_p50_us: Option<f64>,
    /// With `--snapshot`: [`Memory::bytes_per_location`] of the reloaded memory, whose
    /// search structures were built at their size (the difference to `bytes_per_location`
    /// is what growing them one location at a time left unused).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub snapshot_bytes_per_location: Option<usize>,
}

/// Runs `sdm-bench engine`.
pub fn run(args: &EngineArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        !args.locations.is_empty(),
        "--locations needs at least one size"
    );
    anyhow::ensure!(
        args.locations
            .iter()
            .all(|&n| (1..=u32::MAX as usize).contains(&n)),
        "--locations must lie in 1..=4294967295"
    );
    anyhow::ensure!(args.samples > 0, "--samples must be at least 1");
    let modes: Vec<Mode> = match args.mode {
        Some(m) => vec![m.into()],
        None => ALL_MODES.to_vec(),
    };
    anyhow::ensure!(
        !args.read_gain.is_empty() && !args.folds.is_empty(),
        "--read-gain and --folds need at least one value"
    );
    let mut variants = Vec::new();
    for &folds in &args.folds {
        for &read_gain in &args.read_gain {
            variants.push(Variant {
                read_gain,
                folds,
                heading: args.heading,
                derived: args.derived,
            });
        }
    }
    let mut rows = Vec::new();
    for &n in &args.locations {
        for &mode in &modes {
            for &variant in &variants {
                let row = measure(mode, n, variant, args).with_context(|| {
                    format!(
                        "{} memory of {n} locations, κ {}, k {}",
                        mode.as_str(),
                        variant.read_gain,
                        variant.folds
                    )
                })?;
                if !args.json {
                    eprintln!(
                        "sdm-bench: {} N={n}: predict p50 {} µs, write p50 {} µs",
                        row.mode,
                        us(row.predict_p50_us),
                        us(row.write_p50_us)
                    );
                }
                rows.push(row);
            }
        }
    }
    if args.json {
        print_json_lines(&rows)
    } else {
        print!("{}", table(&rows).render());
        println!(
            "µs per operation, each timed on its own (HdrHistogram). predict = the default options \
             (the mean-distance diagnostic where cheap: not in arithmetic memories above {} \
             locations, mean = \"no\"); no-mean = without it; with-mean = with it whatever it \
             costs; write = on the full memory (reallocating). B/loc = Memory::bytes_per_location().",
            MEAN_DISTANCE_EXACT_LIMIT
        );
        Ok(())
    }
}

/// The table `sdm-bench engine` prints.
pub fn table(rows: &[EngineRow]) -> Table {
    let mut t = Table::new([
        "mode",
        "r",
        "κ",
        "k",
        "locations",
        "B/loc",
        "fill s",
        "predict p50",
        "p99",
        "p99.9",
        "mean",
        "no-mean p50",
        "p99",
        "with-mean p50",
        "p99",
        "write p50",
        "p99",
        "|NB|",
        "RSS MB",
    ]);
    for r in rows {
        t.push([
            r.mode.to_owned(),
            if r.derived {
                format!("{} (derived)", r.radius)
            } else {
                r.radius.to_string()
            },
            r.read_gain.to_string(),
            r.folds.to_string(),
            r.locations.to_string(),
            r.bytes_per_location.to_string(),
            format!("{:.2}", r.fill_s),
            us(r.predict_p50_us),
            us(r.predict_p99_us),
            us(r.predict_p999_us),
            if r.mean_distance_by_default {
                "yes"
            } else {
                "no"
            }
            .to_owned(),
            us(r.predict_nomean_p50_us),
            us(r.predict_nomean_p99_us),
            us(r.predict_mean_p50_us),
            us(r.predict_mean_p99_us),
            us(r.write_p50_us),
            us(r.write_p99_us),
            format!("{:.1}", r.mean_neighbours),
            r.peak_rss_mb
                .map_or_else(|| "-".to_owned(), |m| format!("{m:.0}")),
        ]);
    }
    t
}

/// A filled memory and what filling it took.
pub struct Filled {
    /// The memory, holding `target` locations.
    pub memory: Memory,
    /// Fill statistics.
    pub fill: crate::workload::Fill,
    /// Predict queries near the learnt paths.
    pub queries: Vec<[f64; 6]>,
    /// The same queries with the states before them (a history of `folds` states each,
    /// the query first), for k-fold predictions.
    pub histories: Vec<Vec<[f64; sdm_service::engine::MAX_JOINTS]>>,
}

/// The configuration the benchmarks use for a mode and size: the paper's memory (no stream
/// conditioning, so that every state of the workload is a write and the figures stay those
/// of the search) with capacity N and the given radius and seed.
pub fn config(
    mode: Mode,
    locations: usize,
    radius: f64,
    seed: u64,
) -> anyhow::Result<MemoryConfig> {
    config_variant(mode, locations, radius, seed, Variant::PAPER)
}

/// [`config`] with the read gain and the folds of `variant`.
pub fn config_variant(
    mode: Mode,
    locations: usize,
    radius: f64,
    seed: u64,
    variant: Variant,
) -> anyhow::Result<MemoryConfig> {
    let capacity = u32::try_from(locations).context("too many locations")?;
    let builder = if variant.derived {
        MemoryConfig::builder(mode)
    } else {
        MemoryConfig::paper_builder(mode).radius(radius)
    };
    Ok(builder
        .capacity(capacity)
        .seed(seed)
        .read_gain(variant.read_gain)
        .folds(variant.folds)
        .build()?)
}

/// Fills a memory of `mode` to `locations` locations with [`Trajectories`] of `seed`, and
/// picks `queries` predict queries near the learnt paths (every k-th filled state, ±0.5°).
pub fn filled(
    mode: Mode,
    locations: usize,
    radius: f64,
    seed: u64,
    queries: usize,
    progress: impl FnMut(usize),
) -> anyhow::Result<Filled> {
    filled_variant(
        mode,
        locations,
        radius,
        seed,
        Variant::PAPER,
        queries,
        progress,
    )
}

/// [`filled`] for a memory of `variant`: every fold holds about `locations` (the memory
/// as many times that in all).
pub fn filled_variant(
    mode: Mode,
    locations: usize,
    radius: f64,
    seed: u64,
    variant: Variant,
    queries: usize,
    mut progress: impl FnMut(usize),
) -> anyhow::Result<Filled> {
    let mut memory = Memory::new(config_variant(mode, locations, radius, seed, variant)?)?;
    let mut data = Trajectories::new(seed, 1);
    let k = variant.folds.max(1) as usize;
    let depth = if variant.heading { k.max(2) } else { k };
    let target = locations * k;
    // A derived memory conditions its stream: it keeps a few dozen states of a take.
    let per_location = if variant.derived { 40 } else { 4 };
    let max_states = target as u64 * per_location + 10_000;
    let fill = fill(
        &mut memory,
        &mut data,
        target,
        max_states,
        variant.derived,
        &mut progress,
    )?;
    anyhow::ensure!(
        fill.locations >= target,
        "only {} locations after {} states",
        fill.locations,
        fill.states
    );
    // The same stream again, every k-th state, a little off the path.
    let stride = (fill.states as usize / queries.max(1)).max(1);
    let mut again = Trajectories::new(seed, 1);
    let mut jitter = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut picked = Vec::with_capacity(queries);
    let mut histories = Vec::with_capacity(queries);
    let mut recent: Vec<[f64; sdm_service::engine::MAX_JOINTS]> = Vec::with_capacity(depth);
    for i in 0..fill.states as usize {
        let s = again.next_state();
        let q: [f64; 6] = std::array::from_fn(|j| {
            (s.joints[j] + jitter.random_range(-0.5..=0.5)).clamp(-180.0, 180.0)
        });
        recent.insert(0, sdm_service::engine::slots(q));
        recent.truncate(depth);
        if i % stride == 0 && picked.len() < queries {
            picked.push(q);
            histories.push(recent.clone());
        }
    }
    Ok(Filled {
        memory,
        fill,
        queries: picked,
        histories,
    })
}

fn measure(mode: Mode, n: usize, variant: Variant, args: &EngineArgs) -> anyhow::Result<EngineRow> {
    let loud = n >= 100_000 && !args.json;
    let radius = args.radius.unwrap_or_else(|| default_radius(mode));
    if loud {
        eprintln!(
            "sdm-bench: filling a {} memory to {n} locations (one neighbourhood search per write)…",
            mode.as_str()
        );
    }
    let Filled {
        mut memory,
        fill,
        histories,
        ..
    } = filled_variant(mode, n, radius, args.seed, variant, args.samples, |len| {
        if loud {
            eprintln!("sdm-bench:   {len} locations");
        }
    })?;
    let queries = histories;
    let budget = Duration::from_secs_f64(args.max_seconds.max(0.0));

    // Warm the caches and the branch predictors.
    for q in queries.iter().cycle().take(queries.len().min(50)) {
        black_box(memory.predict_history(q, PredictOptions::default())?);
    }
    let mut predict = Latency::new();
    let mut neighbours = 0u64;
    let mut fell_back = 0u64;
    timed(args.samples, budget, |k| {
        let q = &queries[k % queries.len()];
        let t = Instant::now();
        let p = memory.predict_history(q, PredictOptions::default())?;
        predict.record(t.elapsed());
        neighbours += u64::from(p.diagnostics.neighbours);
        fell_back += u64::from(p.fell_back);
        black_box(p);
        Ok(())
    })?;
    let mut timed_with = |mean_distance| -> anyhow::Result<Latency> {
        let options = PredictOptions {
            mean_distance,
            fallback: None,
        };
        let mut latency = Latency::new();
        timed(args.samples, budget, |k| {
            let q = &queries[k % queries.len()];
            let t = Instant::now();
            let p = memory.predict_history(q, options)?;
            latency.record(t.elapsed());
            black_box(p);
            Ok(())
        })?;
        Ok(latency)
    };
    let predict_nomean = timed_with(MeanDistance::Skip)?;
    let predict_mean = timed_with(MeanDistance::Always)?;
    // New demonstrations elsewhere: the full memory reallocates.
    let pairs = Trajectories::new(args.seed.wrapping_add(1000), 1_000_000).take_pairs(args.samples);
    let mut write = Latency::new();
    timed(args.samples, budget, |k| {
        let (address, datum) = &pairs[k % pairs.len()];
        let t = Instant::now();
        let o = memory.write(address, datum)?;
        write.record(t.elapsed());
        black_box(o);
        Ok(())
    })?;
    let peak_rss_mb = peak_rss_mb();
    let snapshot = if args.snapshot {
        let t = Instant::now();
        let bytes = memory.to_bytes()?;
        let write_ms = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        let mut loaded = Memory::from_bytes(&bytes)?;
        let load_ms = t.elapsed().as_secs_f64() * 1e3;
        anyhow::ensure!(loaded == memory, "the reloaded memory differs");
        // Its search structures were built anew (in bulk, not one location at a time):
        // the same answers, and what they cost.
        let mut reloaded = Latency::new();
        let mut answers = Vec::new();
        timed(args.samples, budget, |k| {
            let q = &queries[k % queries.len()];
            let t = Instant::now();
            let p = loaded.predict_history(q, PredictOptions::default())?;
            reloaded.record(t.elapsed());
            answers.push(p);
            Ok(())
        })?;
        // Compared afterwards, so that the original's searches do not evict the timed one's.
        for (k, p) in answers.iter().enumerate() {
            let q = &queries[k % queries.len()];
            let mut o = memory.predict_history(q, PredictOptions::default())?;
            // Everything but the time it took.
            o.diagnostics.engine_time = p.diagnostics.engine_time;
            anyhow::ensure!(
                *p == o,
                "the reloaded memory predicts differently: {p:?}, the original {o:?}"
            );
        }
        Some((
            bytes.len() as u64,
            round3(write_ms),
            round3(load_ms),
            reloaded.summary().p50_us,
            loaded.bytes_per_location(),
        ))
    } else {
        None
    };
    let p = predict.summary();
    let pn = predict_nomean.summary();
    let pm = predict_mean.summary();
    let w = write.summary();
    let fill_s = fill.duration.as_secs_f64();
    Ok(EngineRow {
        mode: mode.as_str(),
        locations: memory.len(),
        radius: memory.config().radius,
        derived: variant.derived,
        read_gain: variant.read_gain,
        folds: variant.folds,
        bytes_per_location: memory.bytes_per_location(),
        fill_s: round3(fill_s),
        fill_states: fill.states,
        fill_writes_per_s: round3(fill.writes as f64 / fill_s.max(1e-9)),
        mean_distance_by_default: memory.mean_distance_by_default(),
        predict_samples: p.count,
        predict_p50_us: p.p50_us,
        predict_p99_us: p.p99_us,
        predict_p999_us: p.p999_us,
        predict_mean_us: p.mean_us,
        predict_nomean_p50_us: pn.p50_us,
        predict_nomean_p99_us: pn.p99_us,
        predict_mean_p50_us: pm.p50_us,
        predict_mean_p99_us: pm.p99_us,
        write_samples: w.count,
        write_p50_us: w.p50_us,
        write_p99_us: w.p99_us,
        write_mean_us: w.mean_us,
        mean_neighbours: round3(neighbours as f64 / p.count.max(1) as f64),
        fell_back_fraction: round3(fell_back as f64 / p.count.max(1) as f64),
        peak_rss_mb,
        snapshot_bytes: snapshot.map(|s| s.0),
        snapshot_write_ms: snapshot.map(|s| s.1),
        snapshot_load_ms: snapshot.map(|s| s.2),
        snapshot_predict_p50_us: snapshot.map(|s| s.3),
        snapshot_bytes_per_location: snapshot.map(|s| s.4),
    })
}

/// The process's peak resident set so far, MB (`VmHWM` of `/proc/self/status`).
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(round3(kb / 1024.0))
}

/// Calls `op(k)` for k = 0, 1, … until `samples` calls were made or `budget` has passed
/// (but at least `min(samples, 100)` calls).
pub fn timed(
    samples: usize,
    budget: Duration,
    mut op: impl FnMut(usize) -> anyhow::Result<()>,
) -> anyhow::Result<usize> {
    let started = Instant::now();
    let floor = samples.min(100);
    for k in 0..samples {
        if k >= floor && started.elapsed() > budget {
            return Ok(k);
        }
        op(k)?;
    }
    Ok(samples)
}
