//! `sdm-bench kanerva`: the textbook workload on [`KanervaMemory`], our side of the
//! comparison with the `kanervasdm` package (`bench/peer/`).
//!
//! N random hard locations over n-bit addresses, activation radius r (Hamming distance ≤ r),
//! a counter per data bit. Auto-associative: `--writes` random n-bit patterns are each written
//! at themselves (address = datum), then `--reads` reads are made, read k at a cue that is
//! pattern k mod writes with exactly `round(noise × n)` distinct bits flipped (fresh bits per
//! read). Bit accuracy = the fraction of the read's bits that equal the pattern's, averaged
//! over the reads. Every write and read is timed on its own.
//!
//! `--workload-out FILE` writes the patterns and cues as JSON so that the peer runs on the
//! very same data (only the hard locations differ: each library draws its own from its own
//! generator).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context as _;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sdm_service::engine::{KanervaConfig, KanervaMemory, theory};
use serde::Serialize;

use crate::report::{Table, us};
use crate::stats::{Latency, round3};

/// Options of `sdm-bench kanerva`.
#[derive(Debug, Clone, clap::Args)]
pub struct KanervaArgs {
    /// Hard locations N.
    #[arg(long, default_value_t = 10_000)]
    pub locations: u32,
    /// Address (and data) width n in bits.
    #[arg(long, default_value_t = 1000)]
    pub bits: u32,
    /// Activation radius in bits.
    #[arg(long, default_value_t = 451)]
    pub radius: u32,
    /// Patterns written (auto-associatively).
    #[arg(long, default_value_t = 100)]
    pub writes: usize,
    /// Reads at noisy cues.
    #[arg(long, default_value_t = 200)]
    pub reads: usize,
    /// Untimed reads (of the first cues) after the writes and before the timed reads, to warm
    /// the caches; reads do not change the memory.
    #[arg(long, default_value_t = 10)]
    pub warmup: usize,
    /// Fraction of a cue's bits flipped.
    #[arg(long, default_value_t = 0.1)]
    pub noise: f64,
    /// Seed of the hard locations, the patterns and the cues.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write the patterns and cues to this JSON file (for the peer).
    #[arg(long, value_name = "FILE")]
    pub workload_out: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Threads per scan (1 or 2; see `KanervaMemory::set_scan_threads`).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// The result `sdm-bench kanerva --json` prints (one object on one line).
#[derive(Debug, Clone, Serialize)]
pub struct KanervaRow {
    /// Which implementation.
    pub implementation: &'static str,
    /// N.
    pub locations: u32,
    /// n.
    pub bits: u32,
    /// r.
    pub radius: u32,
    /// Patterns written.
    pub writes: usize,
    /// Reads made (timed).
    pub reads: usize,
    /// Untimed warm-up reads before them.
    pub warmup: usize,
    /// Bits flipped per cue.
    pub noise_bits: usize,
    /// Seed.
    pub seed: u64,
    /// Mean time per write, µs.
    pub write_mean_us: f64,
    /// Median time per write, µs.
    pub write_p50_us: f64,
    /// Mean time per read, µs.
    pub read_mean_us: f64,
    /// Median time per read, µs.
    pub read_p50_us: f64,
    /// 99th percentile per read, µs.
    pub read_p99_us: f64,
    /// Median CPU time of this thread per read, µs: the time a read takes when it is not
    /// waiting for a core (on a loaded machine the wall-clock figures also hold the waits
    /// of reads that were descheduled; the peer's reads, 100× longer, are hit far more often).
    /// Includes reading the thread clock itself, a system call (under a microsecond).
    pub read_cpu_p50_us: f64,
    /// Mean CPU time per read, µs.
    pub read_cpu_mean_us: f64,
    /// Mean fraction of correct bits over the reads.
    pub bit_accuracy: f64,
    /// The cues' own accuracy (1 − noise): what a memory must beat to clean a cue up.
    pub cue_accuracy: f64,
    /// Reads that returned the pattern exactly.
    pub perfect_recalls: usize,
    /// Mean locations activated by a write.
    pub mean_activated_write: f64,
    /// Mean locations activated by a read.
    pub mean_activated_read: f64,
    /// Kanerva's p·N: expected locations activated by a random address.
    pub expected_activated: f64,
    /// How a bit is read from its summed counters.
    pub read_rule: &'static str,
    /// Threads per scan.
    pub threads: usize,
}

/// The patterns and cues of one run, as `--workload-out` writes them. A bit vector is a
/// string of `0` and `1`, character k being bit k.
#[derive(Debug, Clone, Serialize)]
pub struct Workload {
    /// n.
    pub bits: u32,
    /// N.
    pub locations: u32,
    /// r.
    pub radius: u32,
    /// Seed.
    pub seed: u64,
    /// Bits flipped per cue.
    pub noise_bits: usize,
    /// Untimed warm-up reads (of the first cues, cycling) before the timed reads.
    pub warmup: usize,
    /// The written patterns (address = datum).
    pub patterns: Vec<String>,
    /// The reads in order.
    pub reads: Vec<Cue>,
}

/// One read.
#[derive(Debug, Clone, Serialize)]
pub struct Cue {
    /// Index of the pattern the cue comes from.
    pub pattern: usize,
    /// The cue.
    pub cue: String,
}

fn random_bits(rng: &mut ChaCha8Rng, bits: u32) -> Vec<u64> {
    let words = bits.div_ceil(64) as usize;
    let mut v: Vec<u64> = (0..words).map(|_| rng.random()).collect();
    if !bits.is_multiple_of(64)
        && let Some(last) = v.last_mut()
    {
        *last &= (1u64 << (bits % 64)) - 1;
    }
    v
}

fn flip_random(rng: &mut ChaCha8Rng, v: &[u64], bits: u32, k: usize) -> Vec<u64> {
    // A partial Fisher–Yates shuffle picks k distinct positions.
    let mut positions: Vec<u32> = (0..bits).collect();
    let mut out = v.to_vec();
    for i in 0..k.min(bits as usize) {
        let j = rng.random_range(i..bits as usize);
        positions.swap(i, j);
        let p = positions[i] as usize;
        out[p / 64] ^= 1 << (p % 64);
    }
    out
}

/// The bits of `v` as a `0`/`1` string, bit 0 first.
pub fn bit_string(v: &[u64], bits: u32) -> String {
    (0..bits as usize)
        .map(|k| {
            if v[k / 64] >> (k % 64) & 1 == 1 {
                '1'
            } else {
                '0'
            }
        })
        .collect()
}

/// The CPU time this thread has used (`CLOCK_THREAD_CPUTIME_ID`), if the clock can be read.
fn thread_cpu() -> Option<std::time::Duration> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes to it.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    let secs = u64::try_from(ts.tv_sec).ok()?;
    let nanos = u32::try_from(ts.tv_nsec).ok()?;
    (rc == 0).then(|| std::time::Duration::new(secs, nanos))
}

fn matching_bits(a: &[u64], b: &[u64]) -> u32 {
    // Counts the padding bits of the last word too (they are zero in both).
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_zeros()).sum()
}

/// Runs the workload; returns the result and the workload.
pub fn measure(args: &KanervaArgs) -> anyhow::Result<(KanervaRow, Workload)> {
    anyhow::ensure!(args.writes > 0, "--writes must be at least 1");
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.noise),
        "--noise must lie in [0, 1]"
    );
    let mut memory = KanervaMemory::new(KanervaConfig {
        locations: args.locations,
        address_bits: args.bits,
        data_bits: args.bits,
        radius: args.radius,
        seed: args.seed,
    })?;
    memory.set_scan_threads(args.threads)?;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(0x9e37_79b9));
    let patterns: Vec<Vec<u64>> = (0..args.writes)
        .map(|_| random_bits(&mut rng, args.bits))
        .collect();
    let noise_bits = (args.noise * f64::from(args.bits)).round() as usize;
    let cues: Vec<(usize, Vec<u64>)> = (0..args.reads)
        .map(|k| {
            let p = k % patterns.len();
            (
                p,
                flip_random(&mut rng, &patterns[p], args.bits, noise_bits),
            )
        })
        .collect();

    let mut write = Latency::new();
    let mut activated_w = 0u64;
    for p in &patterns {
        let t = Instant::now();
        let a = memory.write(p, p)?;
        write.record(t.elapsed());
        activated_w += u64::from(a);
    }
    for (_, cue) in cues.iter().cycle().take(args.warmup) {
        black_box(memory.read(cue)?);
    }
    let mut read = Latency::new();
    let mut read_cpu = Latency::new();
    let mut activated_r = 0u64;
    let mut correct = 0u64;
    let mut perfect = 0usize;
    // The tail word's padding bits always match; count only the n real bits.
    let padding = u64::from(args.bits.div_ceil(64) * 64 - args.bits);
    for (p, cue) in &cues {
        let c = thread_cpu();
        let t = Instant::now();
        let r = memory.read(cue)?;
        read.record(t.elapsed());
        if let (Some(c0), Some(c1)) = (c, thread_cpu()) {
            read_cpu.record(c1.saturating_sub(c0));
        }
        activated_r += u64::from(r.activated);
        let ok = u64::from(matching_bits(&r.data, &patterns[*p])) - padding;
        correct += ok;
        perfect += usize::from(ok == u64::from(args.bits));
        black_box(r);
    }
    let w = write.summary();
    let r = read.summary();
    let reads = cues.len().max(1) as f64;
    let p_act = theory::activation_probability(args.bits, args.radius);
    let row = KanervaRow {
        threads: args.threads,
        implementation: "sdm-engine KanervaMemory",
        locations: args.locations,
        bits: args.bits,
        radius: args.radius,
        writes: patterns.len(),
        reads: cues.len(),
        warmup: args.warmup,
        noise_bits,
        seed: args.seed,
        write_mean_us: w.mean_us,
        write_p50_us: w.p50_us,
        read_mean_us: r.mean_us,
        read_p50_us: r.p50_us,
        read_p99_us: r.p99_us,
        read_cpu_p50_us: read_cpu.percentile_us(50.0),
        read_cpu_mean_us: read_cpu.mean_us(),
        bit_accuracy: correct as f64 / (reads * f64::from(args.bits)),
        cue_accuracy: round3(1.0 - noise_bits as f64 / f64::from(args.bits)),
        perfect_recalls: perfect,
        mean_activated_write: round3(activated_w as f64 / patterns.len() as f64),
        mean_activated_read: round3(activated_r as f64 / reads),
        expected_activated: round3(p_act * f64::from(args.locations)),
        read_rule: "i8 saturating counters; a bit reads 1 when its sum is > 0 (a tie reads 0)",
    };
    let workload = Workload {
        bits: args.bits,
        locations: args.locations,
        radius: args.radius,
        seed: args.seed,
        noise_bits,
        warmup: args.warmup,
        patterns: patterns.iter().map(|p| bit_string(p, args.bits)).collect(),
        reads: cues
            .iter()
            .map(|(p, c)| Cue {
                pattern: *p,
                cue: bit_string(c, args.bits),
            })
            .collect(),
    };
    Ok((row, workload))
}

/// Runs `sdm-bench kanerva`.
pub fn run(args: &KanervaArgs) -> anyhow::Result<()> {
    let (row, workload) = measure(args)?;
    if let Some(path) = &args.workload_out {
        let text = serde_json::to_string(&workload)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if args.json {
        crate::report::print_json_lines(std::slice::from_ref(&row))?;
    } else {
        let mut t = Table::new(["", "value"]);
        t.push([
            "N, n, r".to_owned(),
            format!("{}, {}, {}", row.locations, row.bits, row.radius),
        ]);
        t.push([
            "writes, reads".to_owned(),
            format!("{}, {}", row.writes, row.reads),
        ]);
        t.push(["threads".to_owned(), row.threads.to_string()]);
        t.push([
            "bits flipped per cue".to_owned(),
            row.noise_bits.to_string(),
        ]);
        t.push([
            "write µs (mean, p50)".to_owned(),
            format!("{}, {}", us(row.write_mean_us), us(row.write_p50_us)),
        ]);
        t.push([
            "read µs (mean, p50, p99)".to_owned(),
            format!(
                "{}, {}, {}",
                us(row.read_mean_us),
                us(row.read_p50_us),
                us(row.read_p99_us)
            ),
        ]);
        t.push([
            "read CPU µs (mean, p50)".to_owned(),
            format!("{}, {}", us(row.read_cpu_mean_us), us(row.read_cpu_p50_us)),
        ]);
        t.push([
            "bit accuracy".to_owned(),
            format!("{:.4} (cue: {:.4})", row.bit_accuracy, row.cue_accuracy),
        ]);
        t.push([
            "perfect recalls".to_owned(),
            format!("{} of {}", row.perfect_recalls, row.reads),
        ]);
        t.push([
            "activated (write, read, p·N)".to_owned(),
            format!(
                "{:.1}, {:.1}, {:.1}",
                row.mean_activated_write, row.mean_activated_read, row.expected_activated
            ),
        ]);
        print!("{}", t.render());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;

    #[test]
    fn cues_flip_exactly_the_asked_number_of_bits() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let p = random_bits(&mut rng, 1000);
        let c = flip_random(&mut rng, &p, 1000, 100);
        let differing: u32 = p.iter().zip(&c).map(|(a, b)| (a ^ b).count_ones()).sum();
        assert_eq!(differing, 100);
        assert_eq!(bit_string(&p, 1000).len(), 1000);
        assert_eq!(c[15] >> 40, 0, "no stray bits beyond 1000");
    }

    #[test]
    fn a_noiseless_read_of_one_pattern_is_perfect() {
        let args = KanervaArgs {
            locations: 2000,
            bits: 256,
            radius: 112,
            writes: 1,
            reads: 3,
            warmup: 1,
            noise: 0.0,
            seed: 3,
            workload_out: None,
            json: true,
            threads: 1,
        };
        let (row, workload) = measure(&args).unwrap();
        assert!(row.mean_activated_write > 0.0, "{row:?}");
        assert_eq!(row.perfect_recalls, 3, "{row:?}");
        assert!((row.bit_accuracy - 1.0).abs() < 1e-12);
        assert_eq!(workload.reads.len(), 3);
        assert!(row.read_cpu_p50_us > 0.0, "{row:?}");
        assert_eq!(workload.reads[0].cue, workload.patterns[0]);
    }
}
