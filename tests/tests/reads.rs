//! Reads on more than one core (`sdmd --read-threads`): predictions computed by several
//! threads while states stream in must each equal the prediction of the memory replayed,
//! in one thread, to some prefix of what was streamed — never a torn read.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Duration;

use sdm_client::State;
use sdm_service::engine::{Memory, PredictOptions, Scratch};
use sdm_tests::{Daemon, DaemonOptions, Domain, bits, client, engine_bits, eventually, teach};

/// SplitMix64: a seeded stream of random numbers for the cases.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A random walk of `n` states for sequence `seq_id`, each joint moving up to 8° a step
/// (past the built-in memory's 6° conditioning step, so most states are kept).
fn walk(rng: &mut Rng, seq_id: u32, n: u32) -> Vec<State> {
    let mut joints: [f64; 6] = std::array::from_fn(|_| rng.uniform(-40.0, 40.0));
    (0..n)
        .map(|i| {
            for j in &mut joints {
                *j = (*j + rng.uniform(-8.0, 8.0)).clamp(-60.0, 60.0);
            }
            State::new(
                seq_id,
                i,
                joints,
                [0.004 * f64::from(i), 0.2, 0.3, 0.0, 0.0, 0.0],
            )
        })
        .collect()
}

/// What a reader saw: the query, the answer's bits, and the prefix of the streamed states
/// the memory must have been at (`lo`: covered by a flush that had returned before the
/// request was sent; `hi`: streamed before the answer came).
struct Seen {
    query: [f64; 8],
    bits: Vec<u64>,
    lo: usize,
    hi: usize,
}

/// The bits of an in-process prediction, as [`sdm_tests::bits`] gives them of the daemon's.
fn local_bits(m: &Memory, q: &[f64; 8]) -> Vec<u64> {
    match m.predict_history_in(&[*q], PredictOptions::default(), &mut Scratch::default()) {
        Ok(p) => engine_bits(&p),
        Err(e) => panic!("the model refused a query: {e}"),
    }
}

fn engine_state(s: &State) -> sdm_service::engine::State {
    sdm_service::engine::State::from_slice(s.seq_id, s.index, s.angles(), s.pose).unwrap()
}

fn one_case(seed: u64) {
    let mut rng = Rng(seed);
    let domain = Domain::new(&format!("reads{seed}"));
    let dir = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        // Every run of two or more is split, whatever the predictions cost here.
        args: vec![
            "--read-threads".into(),
            "3".into(),
            "--read-split-us".into(),
            "0".into(),
        ],
        ..DaemonOptions::default()
    };
    let daemon = Daemon::start(domain.name(), dir.path(), &options);
    let base: Vec<Vec<State>> = (1..=12).map(|s| walk(&mut rng, s, 250)).collect();
    let mut teacher = client(daemon.domain(), "arm");
    for take in &base {
        teach(&mut teacher, take);
    }
    // Then more takes stream in while readers ask.
    let streamed: Vec<State> = (13..=16).flat_map(|s| walk(&mut rng, s, 60)).collect();
    let queries: Vec<[f64; 8]> = (0..64)
        .map(|_| {
            let take = &base[(rng.next() % base.len() as u64) as usize];
            let mut q = take[(rng.next() % take.len() as u64) as usize].joints;
            q[(rng.next() % 6) as usize] += rng.uniform(-3.0, 3.0);
            q
        })
        .collect();
    let sent = Arc::new(AtomicUsize::new(0));
    let confirmed = Arc::new(AtomicUsize::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let readers: Vec<_> = (0..6)
        .map(|r| {
            let (domain, sent, confirmed, done) = (
                daemon.domain().to_owned(),
                Arc::clone(&sent),
                Arc::clone(&confirmed),
                Arc::clone(&done),
            );
            let queries = queries.clone();
            std::thread::spawn(move || {
                let mut c = client(&domain, "arm");
                let mut seen = Vec::new();
                let mut k = r;
                while !done.load(Ordering::SeqCst) || seen.len() < 20 {
                    let query = queries[k % queries.len()];
                    k += 7;
                    let lo = confirmed.load(Ordering::SeqCst);
                    let p = c.predict(&query).unwrap();
                    let hi = sent.load(Ordering::SeqCst);
                    seen.push(Seen {
                        query,
                        bits: bits(&p),
                        lo,
                        hi,
                    });
                }
                seen
            })
        })
        .collect();
    let mut seq_ends = Vec::new();
    for (i, s) in streamed.iter().enumerate() {
        let last = streamed.get(i + 1).is_none_or(|n| n.seq_id != s.seq_id);
        sent.fetch_add(1, Ordering::SeqCst);
        if last {
            teacher.stream_last(s).unwrap();
            seq_ends.push(i);
        } else {
            teacher.stream(s).unwrap();
        }
        if i % 8 == 7 || last {
            teacher.flush().unwrap();
            confirmed.store(i + 1, Ordering::SeqCst);
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    teacher.flush().unwrap();
    confirmed.store(streamed.len(), Ordering::SeqCst);
    done.store(true, Ordering::SeqCst);
    let seen: Vec<Seen> = readers
        .into_iter()
        .flat_map(|r| r.join().unwrap())
        .collect();

    // The single-threaded replay: the same states into the engine, one prefix at a time.
    let mut model = Memory::new(sdm_tests::arm_config()).unwrap();
    for take in &base {
        for s in take {
            model.observe(&engine_state(s)).unwrap();
        }
        model.end_sequence(take[0].seq_id);
    }
    let mut matched = vec![false; seen.len()];
    let check = |model: &Memory, k: usize, matched: &mut Vec<bool>| {
        for (i, s) in seen.iter().enumerate() {
            if !matched[i] && s.lo <= k && k <= s.hi && local_bits(model, &s.query) == s.bits {
                matched[i] = true;
            }
        }
    };
    check(&model, 0, &mut matched);
    for (i, s) in streamed.iter().enumerate() {
        model.observe(&engine_state(s)).unwrap();
        check(&model, i + 1, &mut matched);
        if seq_ends.contains(&i) {
            model.end_sequence(s.seq_id);
            check(&model, i + 1, &mut matched);
        }
    }
    if let Some(i) = matched.iter().position(|m| !m) {
        let s = &seen[i];
        panic!(
            "seed {seed}: prediction {i} of {} (query {:?}, streamed states {}..={}) equals the memory at no prefix of the log",
            seen.len(),
            s.query,
            s.lo,
            s.hi
        );
    }
    // The reads were split over the threads (the daemon says so once per memory).
    assert!(
        eventually(Duration::from_secs(2), || daemon
            .log()
            .contains("computing them on the read threads")),
        "seed {seed}: no round of predictions was split: {}",
        daemon.log()
    );
}

#[test]
fn concurrent_reads_during_streamed_writes_each_see_a_prefix_of_the_log() {
    for seed in [1, 2, 3] {
        one_case(seed);
    }
}
