//! The search structures (k-d tree, level sums, popcount scan, recency order) give exactly
//! the answers of the brute-force scans they replace (issue: performance), across
//! allocation, reallocation at capacity, snapshot reload and cloning.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use proptest::prelude::*;
use sdm_service::engine::{
    DEFAULT_JOINT_RANGE, Fallback, FieldRange, MeanDistance, Memory, MemoryConfig, Mode,
    PredictOptions, Prediction, Read, Reallocation, State, Storage, joint_distance,
};

/// Every prediction field but the engine time.
fn key(p: &Prediction) -> Prediction {
    let mut p = *p;
    p.diagnostics.engine_time = Default::default();
    p
}

const OPTIONS: [PredictOptions; 4] = [
    PredictOptions {
        mean_distance: MeanDistance::Always,
        fallback: None,
    },
    PredictOptions {
        mean_distance: MeanDistance::Skip,
        fallback: None,
    },
    PredictOptions {
        mean_distance: MeanDistance::Always,
        fallback: Some(Fallback::None),
    },
    PredictOptions {
        mean_distance: MeanDistance::Always,
        fallback: Some(Fallback::Nearest),
    },
];

/// Asserts that `fast` (its search structures) and `oracle` (exhaustive scans) answer every
/// query identically: predictions with every option, and the neighbourhood.
fn assert_same_answers(fast: &mut Memory, oracle: &mut Memory, queries: &[[f64; 6]], at: &str) {
    assert!(!fast.is_exhaustive() && oracle.is_exhaustive());
    for q in queries {
        for options in OPTIONS {
            let a = fast.predict_with(q, options).unwrap();
            let b = oracle.predict_with(q, options).unwrap();
            assert_eq!(key(&a), key(&b), "{at}: query {q:?}, {options:?}");
        }
        assert_eq!(
            fast.neighbourhood_of(q).unwrap(),
            oracle.neighbourhood_of(q).unwrap(),
            "{at}: neighbourhood of {q:?}"
        );
    }
}

fn datum(i: usize, joints: [f64; 6]) -> State {
    let t = (i % 100) as f64 / 100.0;
    State::new(
        (i % 3) as u32,
        i as u32,
        joints,
        [0.5 * t, -0.3, 1.0 - t, 90.0 * t, -45.0, 10.0],
    )
}

#[derive(Debug, Clone)]
struct Case {
    config: MemoryConfig,
    addresses: Vec<[f64; 6]>,
    queries: Vec<[f64; 6]>,
}

/// Addresses: a clustered path (a random walk on a coarse grid, so that distances tie and
/// repeat), uniform points (on the grid or not), and repeats of earlier addresses.
fn addresses() -> impl Strategy<Value = Vec<[f64; 6]>> {
    let step = proptest::array::uniform6(-2i32..=2);
    let walk = (
        proptest::array::uniform6(-40i32..=40),
        proptest::collection::vec(step, 1..120),
    )
        .prop_map(|(start, steps)| {
            let mut p = start.map(|x| f64::from(x) * 0.5);
            let mut out = vec![p];
            for s in steps {
                for f in 0..6 {
                    p[f] = (p[f] + f64::from(s[f]) * 0.5).clamp(-185.0, 185.0);
                }
                out.push(p);
            }
            out
        });
    let grid = proptest::collection::vec(proptest::array::uniform6(-20i32..=20), 1..120)
        .prop_map(|v| v.into_iter().map(|a| a.map(f64::from)).collect::<Vec<_>>());
    let uniform = proptest::collection::vec(proptest::array::uniform6(-185.0f64..=185.0), 1..120);
    let base = prop_oneof![walk, grid, uniform];
    (
        base,
        proptest::collection::vec(any::<prop::sample::Index>(), 0..30),
    )
        .prop_map(|(mut v, repeats)| {
            for r in repeats {
                let a = v[r.index(v.len())];
                v.push(a);
            }
            v
        })
}

fn case() -> impl Strategy<Value = Case> {
    let mode = prop_oneof![
        Just(Mode::Arithmetic),
        Just(Mode::Binary),
        Just(Mode::SumCode)
    ];
    let policy = prop_oneof![
        Just(Reallocation::Random),
        Just(Reallocation::LeastRecentlyUsed)
    ];
    (
        mode,
        policy,
        prop_oneof![3u32..40, Just(1000u32)],
        1u32..5,
        any::<bool>(),
        any::<bool>(),
        any::<u64>(),
        addresses(),
        proptest::collection::vec(proptest::array::uniform6(-1i32..=1), 1..8),
        (
            any::<prop::sample::Index>(),
            any::<prop::sample::Index>(),
            0u32..5,
            0.0f64..1.0,
        ),
        any::<bool>(),
    )
        .prop_map(
            |(
                mode,
                policy,
                capacity,
                min_active,
                novelty,
                counters,
                seed,
                mut addresses,
                offsets,
                r,
                small,
            )| {
                let (ia, iq, kind, scale) = r;
                // A small joint range (±64° at 0.5°): the tree's split planes (0, ±32, ±16,
                // …; in levels 128, 64, …) then carry grid points, so that locations lie
                // exactly on cell boundaries; binary addresses fit one 64-bit word.
                let range = if small {
                    FieldRange::new(-64.0, 64.0, 0.5)
                } else {
                    DEFAULT_JOINT_RANGE
                };
                let clamp = |a: [f64; 6]| a.map(|x| x.clamp(range.min, range.max));
                for a in &mut addresses {
                    *a = clamp(*a);
                }
                // Queries: stored addresses (d = 0), addresses moved by grid steps, and far points.
                let mut queries: Vec<[f64; 6]> = Vec::new();
                for (k, o) in offsets.iter().enumerate() {
                    let a = addresses[(k * 7) % addresses.len()];
                    queries.push(a);
                    queries.push(clamp(std::array::from_fn(|f| a[f] + f64::from(o[f]) * 0.5)));
                }
                queries.push(clamp([100.0, -100.0, 50.0, 170.0, -170.0, 0.0]));
                // A radius that some location lies at exactly (from a query to an address),
                // zero (duplicates from random placement), or arbitrary.
                let exact = joint_distance(
                    &addresses[ia.index(addresses.len())],
                    &queries[iq.index(queries.len())],
                );
                let radius = match (mode, kind) {
                    (Mode::Arithmetic, 0) => 0.0,
                    (Mode::Arithmetic, 1 | 2) => exact,
                    (Mode::Arithmetic, _) => 20.0 * scale,
                    (Mode::Binary, _) => (24.0 * scale).floor(),
                    (Mode::SumCode, 0) => 0.0,
                    // In levels of 0.1°: L1 distances between grid points are multiples of 5.
                    (Mode::SumCode, 1 | 2) => (exact / range.resolution).round(),
                    (Mode::SumCode, _) => (600.0 * scale).floor(),
                };
                let storage = if counters {
                    Storage::Counters
                } else {
                    Storage::SingleBit
                };
                let config = MemoryConfig::builder(mode)
                    .joint_range(range)
                    .radius(radius)
                    .capacity(capacity)
                    .min_active(min_active.min(capacity))
                    .novelty(novelty.then_some(0.0))
                    .reallocation(policy)
                    .read(Read::Majority)
                    .storage(storage)
                    .seed(seed)
                    .build()
                    .unwrap();
                Case {
                    config,
                    addresses,
                    queries,
                }
            },
        )
}

fn oracle_of(config: &MemoryConfig) -> Memory {
    let mut m = Memory::new(config.clone()).unwrap();
    m.set_exhaustive(true);
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn indexed_answers_equal_the_brute_force_scans_through_allocation_reallocation_and_reload(case in case()) {
        let mut fast = Memory::new(case.config.clone()).unwrap();
        let mut oracle = oracle_of(&case.config);
        let n = case.addresses.len();
        for (i, a) in case.addresses.iter().enumerate() {
            let d = datum(i, *a);
            prop_assert_eq!(fast.write(a, &d).unwrap(), oracle.write(a, &d).unwrap(), "write {}", i);
            if i % 9 == 0 || i + 1 == n {
                assert_same_answers(&mut fast, &mut oracle, &case.queries, &format!("after write {i}"));
            }
        }
        // The write path (neighbourhoods, victims, RNG draws) is the oracle's, bit for bit.
        let bytes = fast.to_bytes().unwrap();
        prop_assert_eq!(&bytes, &oracle.to_bytes().unwrap());

        // A reloaded memory rebuilds its structures; a clone carries them.
        let mut reloaded = Memory::from_bytes(&bytes).unwrap();
        let mut cloned = fast.clone();
        assert_same_answers(&mut reloaded, &mut oracle, &case.queries, "reloaded");
        assert_same_answers(&mut cloned, &mut oracle, &case.queries, "cloned");
        // And keeps learning exactly like the oracle (more reallocation if full).
        for (i, a) in case.addresses.iter().rev().enumerate() {
            let range = case.config.fields[0];
            let shifted: [f64; 6] = std::array::from_fn(|f| (a[f] + 1.5).clamp(range.min, range.max));
            let d = datum(n + i, shifted);
            let want = oracle.write(&shifted, &d).unwrap();
            prop_assert_eq!(reloaded.write(&shifted, &d).unwrap(), want);
            prop_assert_eq!(cloned.write(&shifted, &d).unwrap(), want);
        }
        assert_same_answers(&mut reloaded, &mut oracle, &case.queries, "reloaded, after more writes");
        assert_same_answers(&mut cloned, &mut oracle, &case.queries, "cloned, after more writes");
        let want = oracle.to_bytes().unwrap();
        prop_assert_eq!(reloaded.to_bytes().unwrap(), want.clone());
        prop_assert_eq!(cloned.to_bytes().unwrap(), want);
    }

    /// Random queries anywhere in the joint range against a memory of random locations.
    #[test]
    fn random_queries_anywhere_get_the_brute_force_answers(
        mode in prop_oneof![Just(Mode::Arithmetic), Just(Mode::Binary), Just(Mode::SumCode)],
        addresses in proptest::collection::vec(proptest::array::uniform6(-185.0f64..=185.0), 1..400),
        queries in proptest::collection::vec(proptest::array::uniform6(-185.0f64..=185.0), 1..30),
        scale in 0.0f64..1.0,
    ) {
        let radius = match mode {
            Mode::Arithmetic => 300.0 * scale,
            Mode::Binary => (40.0 * scale).floor(),
            Mode::SumCode => (8000.0 * scale).floor(),
        };
        let config = MemoryConfig::builder(mode).radius(radius).read(Read::Majority).build().unwrap();
        let mut fast = Memory::new(config.clone()).unwrap();
        let mut oracle = oracle_of(&config);
        for (i, a) in addresses.iter().enumerate() {
            fast.write(a, &datum(i, *a)).unwrap();
            oracle.write(a, &datum(i, *a)).unwrap();
        }
        assert_same_answers(&mut fast, &mut oracle, &queries, "uniform");
    }
}

/// Smooth 6-joint paths of `len` samples, `count` of them, through a common workspace.
fn paths(count: usize, len: usize, seed: u64) -> Vec<Vec<[f64; 6]>> {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let s: [f64; 6] = std::array::from_fn(|_| rng.random_range(-60.0..60.0));
            let e: [f64; 6] = std::array::from_fn(|_| rng.random_range(-60.0..60.0));
            let a: [f64; 6] = std::array::from_fn(|_| rng.random_range(-15.0..15.0));
            (0..len)
                .map(|i| {
                    let t = i as f64 / (len - 1) as f64;
                    std::array::from_fn(|f| {
                        s[f] + (e[f] - s[f]) * t + a[f] * (std::f64::consts::PI * t).sin()
                    })
                })
                .collect()
        })
        .collect()
}

/// Thousands of locations along crossing trajectories (a deep tree), filled past capacity so
/// that reallocation moves locations around the tree, for every mode and policy.
#[test]
fn large_clustered_memories_at_capacity_match_the_oracle() {
    let paths = paths(40, 150, 3);
    let mut queries: Vec<[f64; 6]> = Vec::new();
    for (k, p) in paths.iter().enumerate().step_by(3) {
        let a = p[(k * 13) % p.len()];
        queries.push(a);
        queries.push(common::offset(&a, 0.7));
        queries.push(common::offset(&a, 6.0));
    }
    queries.push([150.0, -150.0, 150.0, -150.0, 150.0, -150.0]);
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        for policy in [Reallocation::Random, Reallocation::LeastRecentlyUsed] {
            let radius = match mode {
                Mode::Arithmetic => 3.0,
                Mode::Binary => 4.0,
                Mode::SumCode => 30.0,
            };
            let config = MemoryConfig::builder(mode)
                .radius(radius)
                .capacity(2500)
                .min_active(2)
                .reallocation(policy)
                .read(Read::Majority)
                .seed(9)
                .build()
                .unwrap();
            let mut fast = Memory::new(config.clone()).unwrap();
            let mut oracle = oracle_of(&config);
            let mut i = 0;
            for (round, p) in paths.iter().enumerate() {
                for a in p {
                    let d = datum(i, *a);
                    assert_eq!(fast.write(a, &d).unwrap(), oracle.write(a, &d).unwrap());
                    i += 1;
                }
                if round % 10 == 9 {
                    let at = format!("{mode:?} {policy:?} after {i} writes");
                    assert_same_answers(&mut fast, &mut oracle, &queries, &at);
                }
            }
            assert_eq!(fast.len(), 2500);
            assert!(fast.history().reallocations > 1000, "{:?}", fast.history());
            assert_eq!(fast.to_bytes().unwrap(), oracle.to_bytes().unwrap());
            let mut reloaded = Memory::from_bytes(&fast.to_bytes().unwrap()).unwrap();
            assert_same_answers(&mut reloaded, &mut oracle, &queries, "reloaded");
        }
    }
}

/// A damaged snapshot may hold arithmetic addresses outside the joint range or not finite;
/// such a memory keeps answering, exactly as the scan does.
#[test]
fn a_snapshot_with_addresses_outside_the_range_still_answers_like_the_scan() {
    let config = MemoryConfig::builder(Mode::Arithmetic)
        .radius(400.0)
        .build()
        .unwrap();
    let mut m = Memory::new(config).unwrap();
    let marker = [12.345_678_9, 1.0, 2.0, 3.0, 4.0, 5.0];
    for i in 0..40 {
        let a = common::offset(&marker, f64::from(i) * 0.37);
        m.write(&a, &datum(i as usize, a)).unwrap();
    }
    m.write(&marker, &datum(99, marker)).unwrap();
    let bytes = m.to_bytes().unwrap();
    let needle = marker[0].to_le_bytes();
    let at = bytes
        .windows(8)
        .position(|w| w == needle)
        .expect("the address is in the snapshot");
    for replacement in [400.0, -1e300, f64::NAN, f64::INFINITY] {
        let mut damaged = bytes.clone();
        damaged[at..at + 8].copy_from_slice(&f64::to_le_bytes(replacement));
        let Ok(mut fast) = Memory::from_bytes(&damaged) else {
            continue;
        };
        let mut oracle = Memory::from_bytes(&damaged).unwrap();
        oracle.set_exhaustive(true);
        let queries = [marker, [0.0; 6], [180.0, -180.0, 0.0, 0.0, 0.0, 0.0]];
        for q in &queries {
            for options in OPTIONS {
                let a = fast.predict_with(q, options).unwrap();
                let b = oracle.predict_with(q, options).unwrap();
                // NaN distances do not compare equal to themselves: compare the bits.
                assert_eq!(
                    format!("{:?}", key(&a)),
                    format!("{:?}", key(&b)),
                    "{replacement}"
                );
            }
        }
        // It keeps learning like the scan, too.
        let a = [1.0; 6];
        assert_eq!(
            fast.write(&a, &datum(1, a)).unwrap(),
            oracle.write(&a, &datum(1, a)).unwrap()
        );
        assert_eq!(fast.to_bytes().unwrap(), oracle.to_bytes().unwrap());
    }
}

/// The exhaustive switch is not part of the memory: it neither changes the snapshot nor
/// survives a reload.
#[test]
fn the_exhaustive_switch_is_not_saved() {
    let config = MemoryConfig::builder(Mode::SumCode).build().unwrap();
    let mut a = Memory::new(config).unwrap();
    common::learn(&mut a, &common::trajectory(1, 50));
    let before = a.to_bytes().unwrap();
    a.set_exhaustive(true);
    assert_eq!(a.to_bytes().unwrap(), before);
    assert!(!Memory::from_bytes(&before).unwrap().is_exhaustive());
    assert!(a.clone().is_exhaustive());
}

/// Locations on a full grid around the tree's first split planes, queried from grid points
/// at radii that are exact grid distances: many locations lie exactly on a cell boundary and
/// exactly at the radius, where a pruning bound that rounds up or a `≥` test loses them.
#[test]
fn locations_on_cell_boundaries_at_exactly_the_radius_are_found() {
    let range = FieldRange::new(-64.0, 64.0, 0.5);
    let mut grid: Vec<[f64; 6]> = Vec::new();
    for k in 0..729u32 {
        let mut v = k;
        grid.push(std::array::from_fn(|_| {
            let x = f64::from(v % 3) - 1.0;
            v /= 3;
            x
        }));
    }
    let mut queries: Vec<[f64; 6]> = Vec::new();
    for k in 0..160u32 {
        let mut v = k.wrapping_mul(2_654_435_761);
        queries.push(std::array::from_fn(|_| {
            let x = f64::from(v % 5) - 2.0;
            v /= 5;
            x
        }));
    }
    for mode in [Mode::Arithmetic, Mode::SumCode, Mode::Binary] {
        for k in 0..=6u32 {
            let radius = match mode {
                Mode::Arithmetic => f64::from(k).sqrt(),
                // One degree is two levels of 0.5°; L1 over the grid is a whole number of
                // degrees.
                Mode::SumCode => f64::from(2 * k),
                Mode::Binary => f64::from(k),
            };
            let config = MemoryConfig::builder(mode)
                .joint_range(range)
                .radius(radius)
                .read(Read::Majority)
                .build()
                .unwrap();
            let mut fast = Memory::new(config.clone()).unwrap();
            let mut oracle = oracle_of(&config);
            for (i, a) in grid.iter().enumerate() {
                fast.write(a, &datum(i, *a)).unwrap();
                oracle.write(a, &datum(i, *a)).unwrap();
            }
            assert_eq!(fast.len(), 729);
            assert_same_answers(
                &mut fast,
                &mut oracle,
                &queries,
                &format!("{mode:?} r={radius}"),
            );
            assert_eq!(fast.to_bytes().unwrap(), oracle.to_bytes().unwrap());
        }
    }
}
