//! Criterion benches of the engine: predict (with and without the mean-distance diagnostic)
//! and write per mode at 1k, 10k and 100k hard locations, plus Kanerva's classic read and
//! write (N = 10000, n = 1000 bits, r = 451).
//!
//! Memories are filled through the public API (streamed demonstrations of
//! `sdm_bench::workload`: trajectory-like clusters spread at random over the joint space) to
//! exactly N locations, capacity N, so writes on the full memory reallocate. Bytes per
//! location are printed for every mode and size.
//!
//! Environment:
//! - `SDM_BENCH_SIZES=1000,10000,100000,1000000` — the sizes (default `1000,10000,100000`).
//!   1M works but is slow to fill in binary mode, whose writes scan every location (about
//!   N²/2 Hamming distances); arithmetic and sum-code fill through the index.
//! - `SDM_BENCH_MODES=arithmetic,sum-code` — the modes (default all three).
//!
//! `cargo bench -p sdm-bench --bench engine -- predict` runs only the predict benches
//! (criterion's filter).

use std::hint::black_box;
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion, criterion_group, criterion_main};
use sdm_bench::engine::{ALL_MODES, Filled, default_radius, filled};
use sdm_bench::workload::Trajectories;
use sdm_service::engine::{KanervaConfig, KanervaMemory, MeanDistance, Mode, PredictOptions};

const DEFAULT_SIZES: &[usize] = &[1000, 10_000, 100_000];

fn env_list<T>(name: &str, default: Vec<T>, parse: impl Fn(&str) -> Option<T>) -> Vec<T> {
    let Ok(text) = std::env::var(name) else {
        return default;
    };
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match parse(item) {
            Some(v) => out.push(v),
            None => {
                eprintln!("{name}: cannot use {item:?}");
                std::process::exit(2);
            }
        }
    }
    out
}

fn sizes() -> Vec<usize> {
    env_list("SDM_BENCH_SIZES", DEFAULT_SIZES.to_vec(), |s| {
        s.replace('_', "").parse().ok().filter(|&n| n > 0)
    })
}

fn modes() -> Vec<Mode> {
    env_list("SDM_BENCH_MODES", ALL_MODES.to_vec(), |s| {
        ALL_MODES.into_iter().find(|m| m.as_str() == s)
    })
}

/// Criterion's defaults (100 samples, 5 s) would take hours at 1M: fewer, shorter samples
/// as the memory grows.
fn configure(group: &mut BenchmarkGroup<'_, WallTime>, n: usize) {
    let (samples, measure, warm) = match n {
        0..=10_000 => (50, 3, 1),
        10_001..=100_000 => (20, 5, 1),
        _ => (10, 10, 2),
    };
    group
        .sample_size(samples)
        .measurement_time(Duration::from_secs(measure))
        .warm_up_time(Duration::from_secs(warm));
}

fn engine(c: &mut Criterion) {
    for n in sizes() {
        let mut group = c.benchmark_group(format!("engine/{n}"));
        configure(&mut group, n);
        for mode in modes() {
            let radius = default_radius(mode);
            let Filled {
                mut memory,
                fill,
                queries,
                ..
            } = match filled(mode, n, radius, 1, 1000, |_| {}) {
                Ok(f) => f,
                Err(e) => {
                    eprintln!("{} at {n}: cannot fill: {e:#}", mode.as_str());
                    continue;
                }
            };
            println!(
                "{} N={n} r={radius}: {} bytes per location, filled by {} writes in {:.2} s",
                mode.as_str(),
                memory.bytes_per_location(),
                fill.writes,
                fill.duration.as_secs_f64()
            );
            let mut k = 0usize;
            group.bench_function(BenchmarkId::new("predict", mode.as_str()), |b| {
                b.iter(|| {
                    k = (k + 1) % queries.len();
                    black_box(memory.predict(&queries[k]).ok())
                });
            });
            let no_mean = PredictOptions {
                mean_distance: MeanDistance::Skip,
                fallback: None,
            };
            group.bench_function(BenchmarkId::new("predict_no_mean", mode.as_str()), |b| {
                b.iter(|| {
                    k = (k + 1) % queries.len();
                    black_box(memory.predict_with(&queries[k], no_mean).ok())
                });
            });
            // New demonstrations elsewhere; the memory stays at N locations (reallocation).
            let pairs = Trajectories::new(1001, 1_000_000).take_pairs(10_000);
            let mut w = 0usize;
            group.bench_function(BenchmarkId::new("write", mode.as_str()), |b| {
                b.iter(|| {
                    w = (w + 1) % pairs.len();
                    let (address, datum) = &pairs[w];
                    black_box(memory.write(address, datum).ok())
                });
            });
        }
        group.finish();
    }
}

/// Kanerva's textbook memory: 100 random patterns written auto-associatively, reads at cues
/// with 100 of 1000 bits flipped.
fn kanerva(c: &mut Criterion) {
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    let config = KanervaConfig {
        locations: 10_000,
        address_bits: 1000,
        data_bits: 1000,
        radius: 451,
        seed: 1,
    };
    let mut memory = match KanervaMemory::new(config) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("kanerva: {e}");
            return;
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // 1000 bits in 16 words; the last word holds 40.
    let random_bits = |rng: &mut ChaCha8Rng| -> Vec<u64> {
        let mut v: Vec<u64> = (0..16).map(|_| rng.random()).collect();
        v[15] &= (1u64 << 40) - 1;
        v
    };
    let patterns: Vec<Vec<u64>> = (0..100).map(|_| random_bits(&mut rng)).collect();
    for p in &patterns {
        if let Err(e) = memory.write(p, p) {
            eprintln!("kanerva: {e}");
            return;
        }
    }
    let cues: Vec<Vec<u64>> = patterns
        .iter()
        .map(|p| {
            let mut c = p.clone();
            let mut flipped = 0;
            while flipped < 100 {
                let bit = rng.random_range(0..1000usize);
                let mask = 1u64 << (bit % 64);
                if (c[bit / 64] ^ p[bit / 64]) & mask == 0 {
                    c[bit / 64] ^= mask;
                    flipped += 1;
                }
            }
            c
        })
        .collect();
    let mut group = c.benchmark_group("kanerva/N10000_n1000_r451");
    group
        .sample_size(50)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    let mut k = 0usize;
    group.bench_function("read", |b| {
        b.iter(|| {
            k = (k + 1) % cues.len();
            black_box(memory.read(&cues[k]).ok())
        });
    });
    // Writing keeps adding patterns; the counters saturate at ±127, the cost does not change.
    let mut w = 0usize;
    group.bench_function("write", |b| {
        b.iter(|| {
            w = (w + 1) % patterns.len();
            black_box(memory.write(&patterns[w], &patterns[w]).ok())
        });
    });
    group.finish();
}

criterion_group!(benches, engine, kanerva);
criterion_main!(benches);
