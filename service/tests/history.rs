//! The engine of DESIGN §8–9: stream conditioning, the read gain κ, the jump guard's
//! derived limit, the bookkeeping of sequences, and k-fold memories.
//!
//! κ = 0 is the paper's read bit for bit in every mode: `tests/reference.rs` checks every
//! mode's answers at κ = 0 against the literal bit-vector reference; here κ > 0 is checked
//! to move the read by exactly κ·(q − mean(a)).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use proptest::prelude::*;
use sdm_service::engine::{
    ConfigError, MAX_CAPACITY, MAX_FOLDS, MAX_MIN_ACTIVE, Memory, MemoryConfig, Mode, Observed,
    PredictOptions, Prediction, State, joint_distance,
};

const MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];

fn same(a: &Prediction, b: &Prediction) -> bool {
    let (mut da, mut db) = (a.diagnostics, b.diagnostics);
    da.engine_time = Default::default();
    db.engine_time = Default::default();
    a.state == b.state && a.fell_back == b.fell_back && a.jump == b.jump && da == db
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Arithmetic),
        Just(Mode::Binary),
        Just(Mode::SumCode)
    ]
}

/// A random walk of `n` states of sequence `seq_id` around a pose, steps up to `step`° per
/// joint (some samples stand still).
fn walk(seq_id: u32, n: usize, step: f64) -> impl Strategy<Value = Vec<State>> {
    proptest::collection::vec(proptest::array::uniform6(-step..=step), n).prop_map(move |deltas| {
        let mut j = [10.0, -20.0, 30.0, 0.0, 45.0, -60.0];
        deltas
            .iter()
            .enumerate()
            .map(|(i, d)| {
                if i % 5 != 3 {
                    for (x, dx) in j.iter_mut().zip(d) {
                        *x = (*x + dx).clamp(-180.0, 180.0);
                    }
                }
                State::new(seq_id, 2 * i as u32 + 1, j, [0.1, 0.2, 0.3, 0.0, 0.0, 0.0])
            })
            .collect()
    })
}

/// Which samples conditioning keeps, computed independently of the engine: a sample is kept
/// once it is at least `min_step` from the last kept one (in `memory`'s step metric), the
/// first always; the last sample, when not kept so, is held back and kept at the end.
/// Returns the samples kept as they come and the held-back last one.
fn kept(memory: &Memory, states: &[State], min_step: f64) -> (Vec<State>, Option<State>) {
    let mut out: Vec<State> = Vec::new();
    for s in states {
        let keep = out
            .last()
            .is_none_or(|k| memory.step_distance(&k.joints, &s.joints) >= min_step);
        if keep {
            out.push(*s);
        }
    }
    let held = states.last().filter(|l| out.last() != Some(l)).copied();
    (out, held)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Conditioning keeps what the model above keeps — so never a sequence's last sample —
    /// and accounts for every other one as merged: the conditioned memory answers exactly
    /// like one conditioned alike but fed only the kept samples (the merged ones change
    /// nothing).
    #[test]
    fn conditioning_never_drops_a_sequences_last_sample(
        mode in mode(),
        folds in 1u32..=3,
        min_step in prop_oneof![Just(0.0), 0.0f64..40.0],
        a in walk(1, 40, 3.0),
        b in walk(2, 25, 3.0),
    ) {
        let base = MemoryConfig::paper_builder(mode).folds(folds).min_active(2).seed(5);
        let mut conditioned = Memory::new(base.clone().min_step(min_step).build().unwrap()).unwrap();
        // Conditioned alike, so that a sequence whose last sample was held back ends at
        // rest in both; fed only the kept samples, it keeps every one of them.
        let mut plain = Memory::new(base.min_step(min_step).build().unwrap()).unwrap();
        let (ka, ha) = kept(&plain, &a, min_step);
        let (kb, hb) = kept(&plain, &b, min_step);
        // The last sample is kept: as it came, or held back and written at the end.
        prop_assert!(ka.last() == a.last() || ha.as_ref() == a.last());
        prop_assert!(kb.last() == b.last() || hb.as_ref() == b.last());
        // Interleaved, as two clients would stream them.
        let interleaved = |x: &[State], y: &[State]| -> Vec<State> {
            (0..x.len().max(y.len()))
                .flat_map(|i| x.get(i).into_iter().chain(y.get(i)).copied())
                .collect()
        };
        for s in interleaved(&a, &b) {
            let o = conditioned.observe(&s).unwrap();
            let is_kept = ka.contains(&s) || kb.contains(&s);
            prop_assert_eq!(matches!(o, Observed::Merged), !is_kept);
        }
        prop_assert!(conditioned.end_sequence(1));
        prop_assert!(conditioned.end_sequence(2));
        for s in interleaved(&a, &b) {
            if ka.contains(&s) || kb.contains(&s) {
                plain.observe(&s).unwrap();
            }
        }
        for (seq, held) in [(1, ha), (2, hb)] {
            if let Some(h) = held {
                plain.observe(&h).unwrap();
            }
            plain.end_sequence(seq);
        }
        let h = conditioned.history();
        let held = usize::from(ha.is_some()) + usize::from(hb.is_some());
        prop_assert_eq!(h.merged, (a.len() - ka.len() + b.len() - kb.len() - held) as u64);
        prop_assert_eq!(h.writes, plain.history().writes);
        prop_assert_eq!(conditioned.fold_lens(), plain.fold_lens());
        for s in a.iter().chain(&b) {
            let p = conditioned.predict_with(&s.joints, PredictOptions::default()).unwrap();
            let q = plain.predict_with(&s.joints, PredictOptions::default()).unwrap();
            prop_assert!(same(&p, &q), "{:?} vs {:?}", p, q);
        }
        prop_assert_eq!(conditioned.seen_index(1), a.last().map(|s| s.index));
        prop_assert_eq!(conditioned.seen_index(2), b.last().map(|s| s.index));
    }

    /// k = 1 is the one-fold memory: fold 1 of a k-fold memory evolves exactly as a one-fold
    /// memory (same locations, same RNG draws), so with a history of one its answers are
    /// the one-fold memory's; and a one-fold memory ignores any history beyond the current
    /// state.
    #[test]
    fn fold_one_of_a_k_fold_memory_is_the_one_fold_memory(
        mode in mode(),
        folds in 2u32..=4,
        capacity in 5u32..60,
        a in walk(1, 50, 6.0),
    ) {
        let base = MemoryConfig::paper_builder(mode).capacity(capacity).min_active(2).seed(9);
        let mut one = Memory::new(base.clone().build().unwrap()).unwrap();
        let mut many = Memory::new(base.folds(folds).build().unwrap()).unwrap();
        for s in &a {
            one.observe(s).unwrap();
            many.observe(s).unwrap();
        }
        prop_assert_eq!(many.fold_lens()[0], one.len());
        prop_assert_eq!(many.fold_lens().len(), folds as usize);
        for w in a.windows(3) {
            let history = [w[2].joints, w[1].joints, w[0].joints];
            let p1 = one.predict_with(&history[0], PredictOptions::default()).unwrap();
            let pk = many.predict_history(&history[..1], PredictOptions::default()).unwrap();
            let ph = one.predict_history(&history, PredictOptions::default()).unwrap();
            prop_assert!(same(&p1, &pk), "{:?} vs {:?}", p1, pk);
            prop_assert!(same(&p1, &ph), "{:?} vs {:?}", p1, ph);
        }
    }

    /// A k-fold memory's snapshot holds all of it: reloaded, it has the same bytes and gives
    /// the same answers from every history, and it learns on identically.
    #[test]
    fn a_k_fold_snapshot_round_trip_is_exact(
        mode in mode(),
        folds in 2u32..=3,
        a in walk(1, 40, 6.0),
        b in walk(2, 20, 6.0),
    ) {
        let config = MemoryConfig::builder(mode).folds(folds).capacity(30).min_active(2).build().unwrap();
        let mut m = Memory::new(config).unwrap();
        for s in &a {
            m.observe(s).unwrap();
        }
        // b stays open (part held back by conditioning), a has ended.
        m.end_sequence(1);
        for s in &b[..10] {
            m.observe(s).unwrap();
        }
        let bytes = m.to_bytes().unwrap();
        let mut r = Memory::from_bytes(&bytes).unwrap();
        prop_assert!(r == m);
        prop_assert_eq!(r.to_bytes().unwrap(), bytes);
        for w in a.windows(3) {
            let history = [w[2].joints, w[1].joints, w[0].joints];
            let p = m.predict_history(&history, PredictOptions::default()).unwrap();
            let q = r.predict_history(&history, PredictOptions::default()).unwrap();
            prop_assert!(same(&p, &q));
        }
        for s in &b[10..] {
            prop_assert_eq!(m.observe(s).unwrap(), r.observe(s).unwrap());
        }
        m.end_sequence(2);
        r.end_sequence(2);
        prop_assert_eq!(m.to_bytes().unwrap(), r.to_bytes().unwrap());
    }

    /// The κ read in arithmetic mode takes each sequence's member nearest to the query and
    /// moves its datum by κ·(q − a), a that member's address (joints only; the pose is the
    /// datum's). One sequence here, so the read is its nearest member's: the same memory
    /// asked at that member's own address reads the datum itself (κ·0).
    #[test]
    fn the_read_gain_moves_the_read_by_kappa_times_the_query_offset(
        kappa in 0.05f64..2.0,
        a in walk(1, 40, 4.0),
        offset in proptest::array::uniform6(-3.0f64..3.0),
    ) {
        let base = MemoryConfig::paper_builder(Mode::Arithmetic).radius(8.0).min_active(2).seed(3);
        let mut gain = Memory::new(base.read_gain(kappa).build().unwrap()).unwrap();
        for s in &a {
            gain.observe(s).unwrap();
        }
        for s in &a {
            let q: [f64; 6] = std::array::from_fn(|f| s.joints[f] + offset[f]);
            let nb = gain.neighbourhood_of(&q).unwrap();
            let Some(&(nearest, _)) = nb
                .iter()
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
            else {
                continue;
            };
            let at = gain.location_address(nearest as usize).unwrap();
            let datum = gain.predict(&at).unwrap().state.unwrap();
            let pk = gain.predict(&q).unwrap().state.unwrap();
            for (f, &qf) in q.iter().enumerate() {
                let want = (datum.joints[f] + kappa * (qf - at[f])).clamp(-185.0, 185.0);
                prop_assert!((pk.joints[f] - want).abs() < 1e-9, "{} vs {}", pk.joints[f], want);
            }
            prop_assert_eq!(pk.pose, datum.pose);
        }
    }
}

#[test]
fn empty_history_is_refused_and_history_beyond_k_is_ignored() {
    let mut m = Memory::new(
        MemoryConfig::builder(Mode::SumCode)
            .folds(2)
            .build()
            .unwrap(),
    )
    .unwrap();
    for s in common::trajectory(1, 30) {
        m.observe(&s).unwrap();
    }
    assert!(m.predict_history(&[], PredictOptions::default()).is_err());
    let t = common::trajectory(1, 30);
    let h3 = [t[5].joints, t[4].joints, t[3].joints];
    let a = m.predict_history(&h3, PredictOptions::default()).unwrap();
    let b = m
        .predict_history(&h3[..2], PredictOptions::default())
        .unwrap();
    assert!(same(&a, &b));
}

#[test]
fn seen_index_and_max_seq_id_cover_open_and_ended_sequences() {
    let mut m = Memory::new(MemoryConfig::builder(Mode::Arithmetic).build().unwrap()).unwrap();
    assert_eq!(m.max_seq_id(), None);
    for s in common::trajectory(7, 12) {
        m.observe(&s).unwrap();
    }
    let last = common::trajectory(7, 12).last().unwrap().index;
    assert_eq!(m.seen_index(7), Some(last));
    assert!(m.end_sequence(7));
    assert_eq!(m.seen_index(7), Some(last));
    assert_eq!(m.max_seq_id(), Some(7));
    m.observe(&common::trajectory(3, 5)[0]).unwrap();
    assert_eq!(m.max_seq_id(), Some(7));
    assert_eq!(m.seen_index(3), Some(common::trajectory(3, 5)[0].index));
    assert_eq!(m.seen_index(4), None);
    let reloaded = Memory::from_bytes(&m.to_bytes().unwrap()).unwrap();
    assert_eq!(reloaded.seen_index(7), Some(last));
}

/// The derived jump limit follows the data: 3 × the 99th percentile of the transition
/// lengths, to within the histogram's quarter octave; a configured limit replaces it.
#[test]
fn the_derived_jump_limit_scales_with_the_transitions_written() {
    for mode in MODES {
        let mut m = Memory::new(MemoryConfig::paper(mode)).unwrap();
        assert_eq!(m.max_step_limit(), None);
        let demo = common::trajectory(1, 60);
        for s in &demo {
            m.observe(s).unwrap();
        }
        let mut lengths: Vec<f64> = demo
            .windows(2)
            .map(|w| m.step_distance(&w[0].joints, &w[1].joints))
            .collect();
        lengths.sort_by(f64::total_cmp);
        let p99 = lengths[(lengths.len() as f64 * 0.99).ceil() as usize - 1];
        let limit = m.max_step_limit().unwrap();
        assert!(
            limit >= 3.0 * p99 && limit <= 3.0 * p99 * 1.19 + 1e-9,
            "{mode:?} {limit} {p99}"
        );
        let fixed = Memory::new(
            MemoryConfig::paper_builder(mode)
                .max_step(Some(2.5))
                .build()
                .unwrap(),
        )
        .unwrap();
        assert_eq!(fixed.max_step_limit(), Some(2.5));
    }
}

#[test]
fn every_new_setting_is_range_checked() {
    let b = || MemoryConfig::builder(Mode::Arithmetic);
    assert_eq!(b().folds(0).build(), Err(ConfigError::Folds(0)));
    assert_eq!(
        b().folds(MAX_FOLDS + 1).build(),
        Err(ConfigError::Folds(MAX_FOLDS + 1))
    );
    assert!(matches!(
        b().read_gain(f64::NAN).build(),
        Err(ConfigError::ReadGain(_))
    ));
    assert_eq!(b().read_gain(2.5).build(), Err(ConfigError::ReadGain(2.5)));
    assert_eq!(b().min_step(-1.0).build(), Err(ConfigError::MinStep(-1.0)));
    assert!(matches!(
        b().min_step(f64::INFINITY).build(),
        Err(ConfigError::MinStep(_))
    ));
    assert!(matches!(
        b().max_step(Some(f64::NAN)).build(),
        Err(ConfigError::MaxStep(_))
    ));
    assert_eq!(b().radius(2.0e6).build(), Err(ConfigError::Radius(2.0e6)));
    assert_eq!(
        b().capacity(MAX_CAPACITY + 1).build(),
        Err(ConfigError::CapacityTooLarge(MAX_CAPACITY + 1))
    );
    assert_eq!(
        b().min_active(MAX_MIN_ACTIVE + 1).build(),
        Err(ConfigError::MinActiveTooLarge(MAX_MIN_ACTIVE + 1))
    );
    assert_eq!(
        b().capacity(3).min_active(4).build(),
        Err(ConfigError::MinActiveAboveCapacity {
            min_active: 4,
            capacity: 3
        })
    );
    assert!(
        b().folds(MAX_FOLDS)
            .read_gain(2.0)
            .min_step(0.0)
            .build()
            .is_ok()
    );
}

/// `max_bytes` is an upper estimate: a memory filled to capacity holds no more, and it
/// grows with the folds.
#[test]
fn max_bytes_bounds_a_full_memory() {
    for mode in MODES {
        let config = MemoryConfig::paper_builder(mode)
            .capacity(40)
            .min_active(3)
            .build()
            .unwrap();
        let mut m = Memory::new(config.clone()).unwrap();
        for seq in 0..20 {
            for s in common::trajectory(seq, 40) {
                m.observe(&s).unwrap();
            }
        }
        assert_eq!(m.len(), 40);
        let used = (m.bytes_per_location() * m.len()) as u64;
        assert!(
            config.max_bytes() >= used,
            "{mode:?}: {} < {used}",
            config.max_bytes()
        );
        let two = MemoryConfig {
            folds: 2,
            ..config.clone()
        };
        assert!(two.max_bytes() > config.max_bytes());
    }
}

/// Conditioning and jumps measure in Euclidean degrees in arithmetic mode, in L1
/// quantisation steps (0.1° at the default fields) in the level modes.
#[test]
fn the_step_metric_is_degrees_or_levels_per_mode() {
    let a = [0.0; 8];
    let b = sdm_service::engine::slots([1.0, 1.0]);
    let arith = Memory::new(MemoryConfig::paper(Mode::Arithmetic)).unwrap();
    assert!((arith.step_distance(&a, &b) - joint_distance(&a, &b)).abs() < 1e-12);
    for mode in [Mode::Binary, Mode::SumCode] {
        let m = Memory::new(MemoryConfig::paper(mode)).unwrap();
        assert!((m.step_distance(&a, &b) - 20.0).abs() < 1e-9);
    }
}

/// A joint vector at the centre of the given levels of the default 0.1° fields.
fn at_levels(levels: [u16; 6]) -> [f64; 6] {
    levels.map(|l| -185.0 + (f64::from(l) + 0.5) * 0.1)
}

/// Hamming distance of two joint vectors' natural-binary codes (12 bits per joint).
fn code_distance(a: [u16; 6], b: [u16; 6]) -> u32 {
    a.iter().zip(&b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// Binary mode at its defaults (κ 0.8) with a radius of one bit given: take 1 moves 30
/// levels per joint per sample; take 2 is take 1's samples 1 and 2 with joint 1's top bit
/// flipped — one bit from them, 204.8° away. Its write at the flipped sample 1 overwrites
/// take 1's location at sample 1 with take 2's continuation (the paper's write), so a query
/// at take 1's sample 1 activates only that location and take 2's. The paper's read answers take 2's continuation, a
/// jump; the read with a gain screens out both (one holds another place's continuation,
/// the other lies beyond the jump limit along the joints) and falls back to the intact
/// location nearest in levels, a step along take 1.
#[test]
fn a_binary_read_with_a_gain_screens_out_data_from_elsewhere_on_the_path() {
    let take1: Vec<[u16; 6]> = (0..5u16).map(|k| [1000 + 30 * k; 6]).collect();
    let flip = |mut l: [u16; 6]| {
        l[0] ^= 2048;
        l
    };
    let take2 = [flip(take1[1]), flip(take1[2])];
    for (i, a) in take1.iter().enumerate() {
        for b in &take1[i + 1..] {
            assert!(
                code_distance(*a, *b) > 10,
                "take 1's samples activate only themselves"
            );
        }
    }
    let learn = |config: MemoryConfig| {
        let mut m = Memory::new(config).unwrap();
        for (seq, take) in [(1u32, take1.as_slice()), (2, take2.as_slice())] {
            for (k, l) in take.iter().enumerate() {
                let s = State::new(seq, k as u32, at_levels(*l), [0.0; 6]);
                m.observe(&s).unwrap();
            }
            m.end_sequence(seq);
        }
        m
    };
    let q = at_levels(take1[1]);
    let mut paper = learn(MemoryConfig::paper(Mode::Binary));
    // A radius given, so that the memory writes as the paper does (a derived one writes
    // locally and leaves take 1's location intact), at the fixed 0.1° levels the codes
    // above are built in.
    let given = MemoryConfig::builder(Mode::Binary)
        .radius(1.0)
        .build()
        .unwrap();
    let mut gain = learn(given);
    assert_eq!(gain.neighbourhood_of(&q).unwrap().len(), 2);

    let p = paper.predict(&q).unwrap();
    assert!(p.jump.is_some(), "the paper's read answers take 2: {p:?}");

    let g = gain.predict(&q).unwrap();
    assert!(g.jump.is_none() && g.fell_back, "{g:?}");
    let s = g.state.unwrap();
    assert_eq!(
        (s.seq_id, s.index),
        (1, 1),
        "take 1's intact transition carries it"
    );
    let step = gain.step_distance(&sdm_service::engine::slots(q), &s.joints);
    assert!(
        step <= 6.0 * 30.0 * 1.8,
        "a step along take 1, not a jump: {step}"
    );
    for (f, (&got, &from)) in s.joints.iter().zip(&q).enumerate() {
        assert!(got > from, "onwards along take 1 in joint {f}: {s:?}");
    }
}

/// The read with a gain in binary mode averages the members' datum levels: two takes whose
/// first samples are 8 bits apart (neither write reaches the other's location at a radius
/// of 6) and the query 4 bits from each, continuing to 2047 and 2048 levels (12 bits apart
/// across a power of two), read their mean, where a per-bit majority of the two codes
/// (their bitwise AND) would read level 0.
#[test]
fn a_binary_read_with_a_gain_averages_the_takes_levels() {
    let config = MemoryConfig::builder(Mode::Binary)
        .radius(6.0)
        .build()
        .unwrap();
    let mut m = Memory::new(config).unwrap();
    let a = [2020u16; 6];
    let b = [2023, 2023, 2023, 2023, 2020, 2020];
    let q = [2021, 2021, 2021, 2021, 2020, 2020];
    assert_eq!(
        (
            code_distance(a, b),
            code_distance(q, a),
            code_distance(q, b)
        ),
        (8, 4, 4)
    );
    for (seq, (start, end)) in (1u32..).zip([(a, [2047u16; 6]), (b, [2048; 6])]) {
        m.observe(&State::new(seq, 0, at_levels(start), [0.0; 6]))
            .unwrap();
        m.observe(&State::new(seq, 1, at_levels(end), [0.0; 6]))
            .unwrap();
        m.end_sequence(seq);
    }
    let q = at_levels(q);
    assert_eq!(
        m.neighbourhood_of(&q).unwrap().len(),
        2,
        "both takes' first samples"
    );
    let s = m.predict(&q).unwrap().state.unwrap();
    for f in 0..6 {
        // Mean datum level 2047.5, moved by κ·(q − mean address): 0.8 × (2021 − 2021.5)
        // in joints 1–4, 0 in joints 5 and 6.
        let level = if f < 4 { 2047.1 } else { 2047.5 };
        let want = -185.0 + (level + 0.5) * 0.1;
        assert!(
            (s.joints[f] - want).abs() < 1e-9,
            "joint {f}: {} vs {want}",
            s.joints[f]
        );
    }
}
